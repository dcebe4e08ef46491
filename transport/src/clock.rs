//! The host-wide clock of the message stamps.

/// `CLOCK_MONOTONIC` in ns: the same clock in every process on the host.
pub fn monotonic_ns() -> u64 {
    let t = rustix::time::clock_gettime(rustix::time::ClockId::Monotonic);
    t.tv_sec as u64 * 1_000_000_000 + t.tv_nsec as u64
}
