//! Arbitration between the local planner and remote peers. Remote commands
//! come on their own topic (`cis/remote-command`, from the bridge); the sim
//! applies one only while no local planner publishes on `cis/command`, and
//! echoes each one it applied on `cis/remote-command/applied` so that remote
//! monitors see what steered the car. Every source is counted.

use std::time::{Duration, Instant};

use cis_core::wire::CommandMsg;
use cis_transport::{services, Receiver, Sender, TransportError};
use iceoryx2::prelude::*;

/// Commands by source, for the sim's report.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct SourceCounts {
    /// Commands of the local planner applied.
    pub local_applied: u64,
    /// Remote commands that arrived (valid and in order).
    pub remote_received: u64,
    /// Remote commands applied (no local planner was alive).
    pub remote_applied: u64,
    /// Remote commands refused because a local planner was alive.
    pub remote_refused: u64,
}

/// Where an applied command came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Source {
    Local,
    Remote,
}

/// A local planner that sent nothing for this long may be dead: then the
/// sim asks iceoryx2 to clean up dead nodes before it believes the
/// planner's publisher is still there.
const LOCAL_SILENCE: Duration = Duration::from_millis(500);

pub struct RemoteLane {
    applied: Sender<CommandMsg>,
    pub counts: SourceCounts,
    last_local: Option<Instant>,
}

impl RemoteLane {
    pub fn new(node: &Node<ipc::Service>, publisher_id: u32) -> Result<Self, TransportError> {
        Ok(Self {
            applied: Sender::new(node, services::REMOTE_APPLIED, publisher_id)?,
            counts: SourceCounts::default(),
            last_local: None,
        })
    }

    /// A local command arrived.
    pub fn local_seen(&mut self) {
        self.last_local = Some(Instant::now());
    }

    /// Whether a remote command may steer now: no local planner alive.
    /// Counts and logs a refusal.
    pub fn admit(&mut self, command: &CommandMsg, local: &Receiver<CommandMsg>) -> bool {
        self.counts.remote_received += 1;
        let mut planner = local.publishers() > 0;
        let silent = self.last_local.is_none_or(|t| t.elapsed() > LOCAL_SILENCE);
        if planner && silent {
            // A killed planner's publisher stays until its node is cleaned up.
            let _ = cis_transport::cleanup_dead_nodes();
            planner = local.publishers() > 0;
        }
        if planner {
            self.counts.remote_refused += 1;
            tracing::warn!(
                remote_sequence = command.header.sequence,
                refused = self.counts.remote_refused,
                "refused a remote command: a local planner publishes on {}",
                services::COMMAND
            );
        }
        !planner
    }

    /// Counts an applied command; echoes a remote one for the monitors.
    pub fn applied(&mut self, command: &CommandMsg, source: Source) -> Result<(), TransportError> {
        match source {
            Source::Local => self.counts.local_applied += 1,
            Source::Remote => {
                self.counts.remote_applied += 1;
                let echo = CommandMsg {
                    header: self.applied.next_header(),
                    ..*command
                };
                self.applied.send(&echo)?;
            }
        }
        Ok(())
    }
}
