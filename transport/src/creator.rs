//! Whether the process named in an iceoryx2 `UniqueSystemId` (a node's,
//! a port's, a service's id) is still alive: the ids carry their creator's
//! process id and creation time (monotonic clock).
//!
//! A process id is reused once the kernel's counter wraps (`pid_max` may be
//! as low as 32768), so a live process with the id's pid is the creator only
//! if it started before the id was made; else the creator is gone.

use std::time::Duration;

use iceoryx2_bb_posix::clock::{ClockType, Time};
use iceoryx2_bb_posix::process::Process;
use iceoryx2_bb_posix::unique_system_id::UniqueSystemId;

/// The process id in a `UniqueSystemId`.
pub(crate) fn pid_of(id: u128) -> i32 {
    UniqueSystemId::from(id).pid().value()
}

/// Whether the process ids in ids are ours to check: iceoryx2 writes the
/// first process id of `/proc/self/status`'s `NSpid`, which is not the one
/// `kill` takes inside a nested PID namespace.
pub(crate) fn pids_are_checkable() -> bool {
    i64::from(Process::self_host_pid().value()) == i64::from(std::process::id())
}

/// Whether the process that made `id` may still be at work on it: it
/// exists (or we may not signal it), or the id is younger than `bound`.
pub(crate) fn creator_may_be_at_work(id: u128, bound: Duration) -> bool {
    let system_id = UniqueSystemId::from(id);
    !creator_is_gone(id) || age(&system_id.creation_time()).is_none_or(|age| age < bound)
}

/// Whether the process that made `id` has ended: no process has its pid,
/// or the one that has it started after the id was made (a reused pid).
/// One we may not signal counts as alive.
pub(crate) fn creator_is_gone(id: u128) -> bool {
    let pid = pid_of(id);
    if pid <= 0 {
        return false;
    }
    // SAFETY: signal 0 only checks for existence and permission.
    let signalled = unsafe { libc::kill(pid, 0) } == 0;
    if !signalled && std::io::Error::last_os_error().raw_os_error() == Some(libc::ESRCH) {
        return true;
    }
    signalled && started_after(pid, &UniqueSystemId::from(id).creation_time())
}

/// How long ago `time` was, on its own clock; `None` if it cannot be told.
/// A time ahead of now (an id from an earlier boot) counts as old.
pub(crate) fn age(time: &Time) -> Option<Duration> {
    let now = Time::now_with_clock(time.clock_type()).ok()?;
    Some(
        now.as_duration()
            .checked_sub(time.as_duration())
            .unwrap_or(Duration::MAX),
    )
}

/// Whether process `pid` provably started after `time` (a monotonic
/// clock's): its start in `/proc/<pid>/stat` (clock ticks since boot, on
/// the boot-time clock, which runs ahead of the monotonic one by the time
/// suspended) is later by more than a tick. `false` whenever it cannot be told.
fn started_after(pid: i32, time: &Time) -> bool {
    if time.clock_type() != ClockType::Monotonic {
        return false;
    }
    let Some(start_ticks) = start_ticks(pid) else {
        return false;
    };
    // SAFETY: sysconf has no preconditions.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) };
    let (Some(boot), Some(monotonic)) = (
        clock_s(libc::CLOCK_BOOTTIME),
        clock_s(libc::CLOCK_MONOTONIC),
    ) else {
        return false;
    };
    if hz <= 0 {
        return false;
    }
    let suspended_s = (boot - monotonic).max(0.0);
    let tick_s = 1.0 / hz as f64;
    let started_monotonic_s = start_ticks as f64 * tick_s - suspended_s;
    started_monotonic_s > time.as_duration().as_secs_f64() + tick_s
}

/// Field 22 of `/proc/<pid>/stat`, the start time in clock ticks since boot.
fn start_ticks(pid: i32) -> Option<u64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // The command name (field 2) is in parentheses and may hold spaces.
    let after_name = &stat[stat.rfind(')')? + 1..];
    after_name.split_whitespace().nth(19)?.parse().ok()
}

fn clock_s(clock: libc::clockid_t) -> Option<f64> {
    let mut now = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `now` is a valid timespec to write.
    let ok = unsafe { libc::clock_gettime(clock, &mut now) } == 0;
    ok.then_some(now.tv_sec as f64 + now.tv_nsec as f64 * 1e-9)
}

#[cfg(test)]
mod tests {
    use super::*;
    use iceoryx2_bb_posix::clock::TimeBuilder;

    /// An id of this process's pid made at `seconds` on the monotonic clock.
    fn id_at(seconds: u64) -> u128 {
        let pid = u128::from(std::process::id());
        u128::from(seconds as u32) | (pid << 64)
    }

    #[test]
    fn a_pid_taken_by_a_later_process_is_a_gone_creator() {
        let id = UniqueSystemId::new().unwrap().value();
        assert!(!creator_is_gone(id), "this process made the id");
        let now = Time::now_with_clock(ClockType::Monotonic).unwrap();
        assert!(!started_after(std::process::id() as i32, &now));
        // Made at boot by a process of this pid: not this process, which
        // started later (the machine has been up for more than a tick).
        let at_boot = TimeBuilder::new().clock_type(ClockType::Monotonic).create();
        assert!(started_after(std::process::id() as i32, &at_boot));
        assert!(creator_is_gone(id_at(0)));
        assert!(!creator_may_be_at_work(id_at(0), Duration::from_secs(1)));
        // A process that does not exist (beyond any pid_max).
        assert!(creator_is_gone(u128::from(0x7fff_fff0u32) << 64));
    }
}
