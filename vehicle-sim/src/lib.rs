//! The vehicle simulator's library, free of any transport (the plant itself is
//! `cis_core::plant`, shared with in-process loops): the command line, the
//! plant file, the real-time command schedule.

// Index loops mirror the per-axis notation of the numerics.
#![allow(clippy::needless_range_loop)]

pub mod args;
pub mod config;
pub mod plant_file;
pub mod schedule;
