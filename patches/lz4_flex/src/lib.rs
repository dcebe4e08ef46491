//! lz4_flex 0.10's API, served by the patched 0.11.6 (see Cargo.toml).
pub use upstream::*;
