//! The real-time mode of the cycle processes (`planner`, `vehicle-sim`):
//! SCHED_FIFO for the thread that runs the cycle, memory locked, CPU
//! affinity. Each is opt-in and each refusal is an error that names its
//! flag and what the kernel needs, never a silent downgrade.
//!
//! Linux applies the scheduling policy and the affinity to the calling
//! thread, and threads it starts later inherit them: call [`apply`] from
//! the thread that runs the loop, once its iceoryx2 resources exist (so
//! that locking covers their shared memory too).

/// What the real-time mode asks for (the `--rt-priority`, `--lock-memory`
/// and `--cpus` flags).
#[derive(Debug, Clone, Default, PartialEq, Eq, clap::Args)]
pub struct RealtimeArgs {
    /// Run the cycle thread under SCHED_FIFO at this priority, in [1, 99]
    /// (needs root, CAP_SYS_NICE or an RLIMIT_RTPRIO at least this high).
    /// A FIFO thread runs before every normal process, so busy neighbours
    /// no longer delay a cycle.
    #[arg(long, value_name = "PRIORITY")]
    pub rt_priority: Option<u8>,
    /// Lock all current and future memory (mlockall), so that no page
    /// fault stalls a cycle (needs CAP_IPC_LOCK or a large enough
    /// `ulimit -l`).
    #[arg(long)]
    pub lock_memory: bool,
    /// Run only on these CPUs (comma-separated indices, e.g. `1` or `0,1`).
    #[arg(long, value_name = "LIST", value_delimiter = ',')]
    pub cpus: Vec<usize>,
}

/// A real-time setting the kernel refused, or one out of range.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum RealtimeError {
    #[error("--rt-priority {priority}: must be in [1, 99]")]
    PriorityOutOfRange { priority: u8 },
    #[error("--rt-priority {priority}: SCHED_FIFO refused ({reason}); it needs root, CAP_SYS_NICE or an RLIMIT_RTPRIO of at least {priority}")]
    PriorityRefused { priority: u8, reason: String },
    #[error("--lock-memory: mlockall refused ({reason}); it needs CAP_IPC_LOCK or a larger RLIMIT_MEMLOCK (ulimit -l)")]
    LockRefused { reason: String },
    #[error("--cpus {cpu}: this machine has CPUs 0 to {last}")]
    NoSuchCpu { cpu: usize, last: usize },
    #[error("--cpus {list}: sched_setaffinity refused ({reason})")]
    AffinityRefused { list: String, reason: String },
}

impl RealtimeArgs {
    /// Whether any real-time setting is asked for.
    pub fn any(&self) -> bool {
        self.rt_priority.is_some() || self.lock_memory || !self.cpus.is_empty()
    }

    /// Checks the values without applying them (before a process touches
    /// its outputs).
    pub fn check(&self) -> Result<(), RealtimeError> {
        if let Some(priority) = self.rt_priority {
            if !(1..=99).contains(&priority) {
                return Err(RealtimeError::PriorityOutOfRange { priority });
            }
        }
        let available = std::thread::available_parallelism().map_or(1, |n| n.get());
        let limit = available.min(libc::CPU_SETSIZE as usize);
        if let Some(&cpu) = self.cpus.iter().find(|&&cpu| cpu >= limit) {
            return Err(RealtimeError::NoSuchCpu {
                cpu,
                last: limit - 1,
            });
        }
        Ok(())
    }

    /// Applies the settings to the calling thread (and the process's memory).
    pub fn apply(&self) -> Result<(), RealtimeError> {
        self.check()?;
        if !self.cpus.is_empty() {
            set_affinity(&self.cpus)?;
        }
        if self.lock_memory {
            lock_memory()?;
        }
        if let Some(priority) = self.rt_priority {
            set_fifo(priority)?;
        }
        if self.any() {
            tracing::info!(
                rt_priority = self.rt_priority,
                lock_memory = self.lock_memory,
                cpus = ?self.cpus,
                "real-time mode"
            );
        }
        Ok(())
    }
}

fn last_os_error() -> String {
    std::io::Error::last_os_error().to_string()
}

fn set_fifo(priority: u8) -> Result<(), RealtimeError> {
    let param = libc::sched_param {
        sched_priority: i32::from(priority),
    };
    // SAFETY: `param` is a valid sched_param; pid 0 is the calling thread.
    let result = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
    if result == 0 {
        Ok(())
    } else {
        Err(RealtimeError::PriorityRefused {
            priority,
            reason: last_os_error(),
        })
    }
}

fn lock_memory() -> Result<(), RealtimeError> {
    // SAFETY: mlockall takes flags only.
    let result = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
    if result == 0 {
        Ok(())
    } else {
        Err(RealtimeError::LockRefused {
            reason: last_os_error(),
        })
    }
}

fn set_affinity(cpus: &[usize]) -> Result<(), RealtimeError> {
    // SAFETY: a zeroed cpu_set_t is the empty set; CPU_SET is given
    // indices below CPU_SETSIZE (checked by `check`).
    let result = unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        for &cpu in cpus {
            libc::CPU_SET(cpu, &mut set);
        }
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set)
    };
    if result == 0 {
        Ok(())
    } else {
        let list = cpus
            .iter()
            .map(usize::to_string)
            .collect::<Vec<_>>()
            .join(",");
        Err(RealtimeError::AffinityRefused {
            list,
            reason: last_os_error(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn out_of_range_values_name_the_flag() {
        let args = RealtimeArgs {
            rt_priority: Some(0),
            ..RealtimeArgs::default()
        };
        let error = args.check().unwrap_err().to_string();
        assert!(error.starts_with("--rt-priority 0"), "{error}");
        let args = RealtimeArgs {
            cpus: vec![0, 4096],
            ..RealtimeArgs::default()
        };
        let error = args.check().unwrap_err().to_string();
        assert!(error.starts_with("--cpus 4096"), "{error}");
    }

    #[test]
    fn nothing_asked_is_nothing_applied() {
        let args = RealtimeArgs::default();
        assert!(!args.any());
        assert_eq!(args.apply(), Ok(()));
    }

    #[test]
    fn affinity_to_the_first_cpu_applies_to_this_thread() {
        // In a thread of its own: the test harness's threads keep theirs.
        std::thread::spawn(|| {
            let args = RealtimeArgs {
                cpus: vec![0],
                ..RealtimeArgs::default()
            };
            args.apply().expect("CPU 0 exists");
            // SAFETY: reads the calling thread's affinity into a zeroed set.
            let only_cpu_0 = unsafe {
                let mut set: libc::cpu_set_t = std::mem::zeroed();
                let size = std::mem::size_of::<libc::cpu_set_t>();
                assert_eq!(libc::sched_getaffinity(0, size, &mut set), 0);
                libc::CPU_ISSET(0, &set) && libc::CPU_COUNT(&set) == 1
            };
            assert!(only_cpu_0);
        })
        .join()
        .unwrap();
    }
}
