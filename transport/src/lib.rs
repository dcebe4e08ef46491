//! iceoryx2 transport for the CIS processes on one host.
//!
//! Every topic is a publish-subscribe service of `postcard` bytes (see
//! `cis_core::wire` for why) plus an event service: a [`Sender`] notifies
//! after each send, and a [`Receiver`]'s listener wakes the subscriber's
//! WaitSet. Nothing here polls.

pub mod clock;
mod creator;
pub mod realtime;
pub mod receiver;
pub mod recovery;
pub mod sender;
pub mod services;
pub mod stale_nodes;
pub mod unsized_segments;

pub use clock::monotonic_ns;
pub use receiver::Receiver;
pub use sender::Sender;

use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;

/// A transport failure, with the iceoryx2 error as text.
#[derive(Debug, thiserror::Error)]
pub enum TransportError {
    #[error("iceoryx2 {operation} failed for {service}: {reason}")]
    Ipc {
        operation: &'static str,
        service: String,
        reason: String,
    },
    /// Every topic has one publisher (iceoryx2's limit on the service): a
    /// second planner, sim or perception-stub in one namespace is refused.
    #[error("{service} already has its one publisher, {holder}; stop it first or use another namespace (CIS_IPC_NAMESPACE)")]
    TopicTaken { service: String, holder: String },
    #[error("message for {service} does not fit: {reason}")]
    Encode { service: String, reason: String },
}

impl TransportError {
    pub(crate) fn ipc(
        operation: &'static str,
        service: &str,
        reason: impl std::fmt::Debug,
    ) -> Self {
        Self::Ipc {
            operation,
            service: service.to_owned(),
            reason: format!("{reason:?}"),
        }
    }
}

/// Installs iceoryx2's SIGINT and SIGTERM handlers now. Call it first in
/// `main`, before any iceoryx2 resource exists: until then those signals
/// kill by their default action, which leaves half-created resources behind.
/// Afterwards a signal only sets a flag, and the WaitSet's next wait returns
/// `TerminationRequest`, so the process ends normally and drops what it made.
/// Returns whether a termination was requested while installing (then exit
/// at once: nothing has been created).
pub fn install_signal_handlers() -> bool {
    // The handler is a lazily created singleton: querying it installs it.
    iceoryx2_bb_posix::signal::SignalHandler::termination_requested()
}

/// How often a waiting process re-checks for SIGINT and SIGTERM.
pub const TERMINATION_RECHECK: std::time::Duration = std::time::Duration::from_millis(200);

/// A tick on `waitset` every [`TERMINATION_RECHECK`]. iceoryx2 0.10's
/// WaitSet checks the termination flag, then blocks: a signal that lands in
/// between only sets the flag, and a process with no further events would
/// wait for ever (a planner once ignored a SIGTERM that way). Each tick
/// ends the wait, and the next one sees the flag. A tick dispatches no
/// attachment of the caller's, so callbacks that check their attachments
/// ignore it.
pub fn attach_termination_recheck(
    waitset: &iceoryx2::waitset::WaitSet<ipc::Service>,
) -> Result<iceoryx2::waitset::WaitSetGuard<'_, 'static, ipc::Service>, TransportError> {
    waitset
        .attach_interval(TERMINATION_RECHECK)
        .map_err(|e| TransportError::Ipc {
            operation: "attach interval",
            service: "waitset".into(),
            reason: format!("{e:?}"),
        })
}

/// Creates this process's iceoryx2 node. Creation also removes the stale
/// resources of dead nodes (iceoryx2's `cleanup_dead_nodes_on_creation`),
/// so a process restarted after `kill -9` finds its services usable; then
/// [`stale_nodes::remove_stale_nodes`] removes what that cleanup leaves of
/// processes killed during their start-up, and logs what it removed.
pub fn create_node(name: &str) -> Result<Node<ipc::Service>, TransportError> {
    let name = &node_name(name);
    let node_name: NodeName = name
        .as_str()
        .try_into()
        .map_err(|e| TransportError::ipc("node name", name, e))?;
    // Before the node: its creation's cleanup of dead nodes is what hangs
    // on an empty segment.
    let unsized_segments_removed =
        unsized_segments::remove_unsized_segments(Config::global_config());
    let node = NodeBuilder::new()
        .name(&node_name)
        .create::<ipc::Service>()
        .map_err(|e| TransportError::ipc("node creation", name, e))?;
    // A failed cleanup leaves files behind but does not stop this process.
    let report =
        stale_nodes::remove_stale_nodes(node.config()).map(|report| stale_nodes::StaleNodeReport {
            unsized_segments_removed,
            ..report
        });
    match report {
        Ok(report) if report.is_news() => tracing::info!(
            dead_nodes_removed = report.dead_nodes_removed,
            dead_nodes_failed = report.dead_nodes_failed,
            unfinished_nodes_removed = report.unfinished_nodes_removed,
            unfinished_nodes_kept = report.unfinished_nodes_kept,
            orphaned_events_removed = report.orphaned_events_removed,
            unsized_segments_removed = report.unsized_segments_removed,
            files_removed = report.files_removed,
            "{STALE_NODES_LOG}"
        ),
        // Nodes other processes are creating right now: nothing to report.
        Ok(report) => tracing::debug!(
            unfinished_nodes_kept = report.unfinished_nodes_kept,
            "no stale iceoryx2 nodes"
        ),
        Err(error) => tracing::warn!(%error, "could not look for stale iceoryx2 nodes"),
    }
    Ok(node)
}

/// The message of the log line that counts what [`create_node`]'s cleanup
/// of stale nodes removed.
pub const STALE_NODES_LOG: &str = "removed stale iceoryx2 node files";

/// The node name in this run's namespace: `name@namespace`.
pub fn node_name(name: &str) -> String {
    match std::env::var(services::NAMESPACE_ENV) {
        Ok(namespace) if !namespace.is_empty() => format!("{name}@{namespace}"),
        _ => name.to_owned(),
    }
}

/// Names of the nodes of `namespace` on this host, alive (`true`) or dead.
pub fn list_nodes(namespace: &str) -> Result<Vec<(String, bool)>, TransportError> {
    let suffix = format!("@{namespace}");
    let mut nodes = Vec::new();
    Node::<ipc::Service>::list(Config::global_config(), |state| {
        let (details, alive) = match &state {
            NodeState::Alive(view) => (view.details().clone(), true),
            NodeState::Dead(view) => (view.details().clone(), false),
            _ => (None, false),
        };
        if let Some(details) = details {
            let name = details.name().to_string();
            if name.ends_with(&suffix) {
                nodes.push((name, alive));
            }
        }
        CallbackProgression::Continue
    })
    .map_err(|e| TransportError::ipc("node listing", "*", e))?;
    Ok(nodes)
}

/// The process behind a port: its node's role (the name given to
/// [`create_node`], without the namespace), process id and liveness.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PortOwner {
    pub role: String,
    pub node_name: String,
    pub pid: Option<i32>,
    pub alive: bool,
}

impl std::fmt::Display for PortOwner {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.pid {
            Some(pid) => write!(f, "{} (pid {pid})", self.node_name),
            None => write!(f, "{}", self.node_name),
        }
    }
}

/// The owners of the nodes `ids` (ports list their node's id), found among
/// this host's nodes; a node that is gone is left out.
pub(crate) fn port_owners(ids: &[iceoryx2::identifiers::UniqueNodeId]) -> Vec<PortOwner> {
    let mut owners = Vec::new();
    if ids.is_empty() {
        return owners;
    }
    let _ = Node::<ipc::Service>::list(Config::global_config(), |state| {
        let (id, details, alive) = match &state {
            NodeState::Alive(view) => (*view.id(), view.details().clone(), true),
            NodeState::Dead(view) => (*view.id(), view.details().clone(), false),
            _ => return CallbackProgression::Continue,
        };
        if ids.contains(&id) {
            let node_name = details.map_or_else(|| "a process".into(), |d| d.name().to_string());
            let role = node_name
                .split_once('@')
                .map_or(node_name.as_str(), |(role, _)| role)
                .to_owned();
            owners.push(PortOwner {
                role,
                node_name,
                pid: id.pid::<ipc::Service>().ok().map(|p| p.value()),
                alive,
            });
        }
        CallbackProgression::Continue
    });
    owners
}

/// Removes the stale resources of every dead node; returns how many.
pub fn cleanup_dead_nodes() -> Result<usize, TransportError> {
    let mut removed = 0;
    Node::<ipc::Service>::list(Config::global_config(), |state| {
        if let NodeState::Dead(view) = state {
            if view.try_remove_stale_resources().is_ok() {
                removed += 1;
            }
        }
        CallbackProgression::Continue
    })
    .map_err(|e| TransportError::ipc("node listing", "*", e))?;
    Ok(removed)
}
