//! The vehicle simulator's library: the plant, free of any transport.

pub mod plant;
