//! See the module list in `bus`.
