//! The vehicle simulator's library: the plant, free of any transport.

// Index loops mirror the per-axis notation of the numerics.
#![allow(clippy::needless_range_loop)]

pub mod plant;
pub mod schedule;
