//! srx-drives' integration tests: every message survives encode -> decode
//! for any node and any field value, and the error names are the vendor's.

mod odrive_roundtrip;
