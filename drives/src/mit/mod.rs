//! MIT mode (CubeMars AK series): the packed 8-byte command, the reply, and the per-model limits.
