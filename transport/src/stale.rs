//! Dead nodes that iceoryx2 0.10's own cleanup cannot remove.
//!
//! A node is created in steps: its details file, then its monitor (three
//! files: state, context, owner lock), later a tag per service and port.
//! Each static file is created locked (mode 0600) and made final
//! (read-only) once written. A process killed inside one of these steps
//! leaves one of two things that `Node::list` and
//! `DeadNodeView::try_remove_stale_resources` never clear:
//! - a dead node (its monitor says so) whose directory holds a tag or
//!   details file that never became final: the storage listing skips locked
//!   files, so the cleanup does not remove them, then fails to remove the
//!   non-empty directory, and fails again at every later start;
//! - a node without a usable monitor (killed before the monitor existed, or
//!   while creating it): `Node::list` does not report it at all.
//!
//! So at every start, after iceoryx2's cleanup: a dead node whose cleanup
//! failed has its locked files removed and is cleaned again; a node that
//! `Node::list` does not report, whose files are all older than the creation
//! timeout, is removed. A live creator finishes these steps within
//! microseconds and keeps its monitor for its whole life, so both are
//! provably a dead process's.

use std::collections::HashSet;
use std::os::unix::ffi::OsStrExt;
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::time::Duration;

use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;

use crate::TransportError;

/// The permission bits of a static file still being created.
const LOCKED_MODE: u32 = 0o600;

/// What [`remove_stale_nodes`] removed.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct StaleNodes {
    /// Dead nodes that iceoryx2 cleaned up (first try, or after their locked
    /// files were removed).
    pub dead_removed: usize,
    /// Of those, the ones that needed their locked files removed first.
    pub locked_files_removed: usize,
    /// Nodes without a usable monitor, removed as files.
    pub orphans_removed: usize,
    /// Dead nodes still not removable (each named in the log).
    pub failed: usize,
}

/// Removes every dead node's resources on this host (iceoryx2's dead-node
/// cleanup, then what it leaves, see the module's reasoning).
pub fn remove_stale_nodes(config: &Config) -> Result<StaleNodes, TransportError> {
    let mut report = StaleNodes::default();
    let mut listed = HashSet::new();
    let mut dead = Vec::new();
    Node::<ipc::Service>::list(config, |state| {
        listed.insert(state.node_id().value());
        if let NodeState::Dead(view) = state {
            dead.push(view);
        }
        CallbackProgression::Continue
    })
    .map_err(|e| TransportError::ipc("node listing", "*", e))?;
    let nodes = PathBuf::from(std::ffi::OsStr::from_bytes(
        config.global.node_dir().as_bytes(),
    ));
    let prefix = config.global.prefix.as_bytes();
    for view in dead {
        let id = view.id().value();
        if view.clone().try_remove_stale_resources().is_ok() {
            report.dead_removed += 1;
            continue;
        }
        let locked = remove_locked_files(&nodes.join(id.to_string()))?;
        if locked > 0 && view.try_remove_stale_resources().is_ok() {
            report.dead_removed += 1;
            report.locked_files_removed += 1;
        } else {
            tracing::warn!(node = id, "a dead node's resources could not be removed");
            report.failed += 1;
        }
    }
    let timeout = config.global.creation_timeout;
    for id in unlisted_nodes(&nodes, prefix, &listed)? {
        if remove_orphan(&nodes, prefix, id, timeout)? {
            report.orphans_removed += 1;
        }
    }
    Ok(report)
}

/// Removes the files in `dir` still locked in creation; returns how many.
fn remove_locked_files(dir: &Path) -> Result<usize, TransportError> {
    let mut removed = 0;
    for (path, metadata) in files_in(dir)? {
        if metadata.permissions().mode() & 0o777 == LOCKED_MODE {
            remove(&path)?;
            removed += 1;
        }
    }
    Ok(removed)
}

/// Node ids with a directory or monitor file in `nodes` that `Node::list`
/// did not report.
fn unlisted_nodes(
    nodes: &Path,
    prefix: &[u8],
    listed: &HashSet<u128>,
) -> Result<Vec<u128>, TransportError> {
    let mut ids = HashSet::new();
    for (path, _) in entries_in(nodes)? {
        let name = path.file_name().map(OsStrExt::as_bytes).unwrap_or_default();
        // A directory is named by the id; a monitor file `<prefix><id>.node_monitor...`.
        let id = match name.strip_prefix(prefix) {
            Some(rest) => rest.split(|&b| b == b'.').next().unwrap_or_default(),
            None => name,
        };
        if let Some(id) = std::str::from_utf8(id).ok().and_then(|s| s.parse().ok()) {
            if !listed.contains(&id) {
                ids.insert(id);
            }
        }
    }
    Ok(ids.into_iter().collect())
}

/// Removes the files of the unreported node `id` if all are older than the
/// creation timeout; returns whether it did.
fn remove_orphan(
    nodes: &Path,
    prefix: &[u8],
    id: u128,
    timeout: Duration,
) -> Result<bool, TransportError> {
    let dir = nodes.join(id.to_string());
    let mut monitor = prefix.to_vec();
    monitor.extend_from_slice(format!("{id}.node_monitor").as_bytes());
    let mut files: Vec<_> = files_in(&dir)?;
    files.extend(entries_in(nodes)?.into_iter().filter(|(path, metadata)| {
        metadata.is_file()
            && path
                .file_name()
                .is_some_and(|n| n.as_bytes().starts_with(&monitor))
    }));
    let old = |m: &std::fs::Metadata| {
        m.modified()
            .ok()
            .and_then(|t| t.elapsed().ok())
            .is_some_and(|age| age > timeout)
    };
    if files.iter().any(|(_, m)| !old(m)) {
        return Ok(false);
    }
    for (path, _) in &files {
        remove(path)?;
    }
    match std::fs::remove_dir(&dir) {
        Ok(()) => Ok(true),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(!files.is_empty()),
        Err(e) => Err(TransportError::ipc(
            "stale node removal",
            &dir.display().to_string(),
            e,
        )),
    }
}

fn entries_in(dir: &Path) -> Result<Vec<(PathBuf, std::fs::Metadata)>, TransportError> {
    let entries = match std::fs::read_dir(dir) {
        Ok(entries) => entries,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => {
            return Err(TransportError::ipc(
                "node directory listing",
                &dir.display().to_string(),
                e,
            ))
        }
    };
    // An entry removed meanwhile (another process cleaning up) is skipped.
    Ok(entries
        .flatten()
        .filter_map(|entry| Some((entry.path(), entry.metadata().ok()?)))
        .collect())
}

fn files_in(dir: &Path) -> Result<Vec<(PathBuf, std::fs::Metadata)>, TransportError> {
    Ok(entries_in(dir)?
        .into_iter()
        .filter(|(_, m)| m.is_file())
        .collect())
}

fn remove(path: &Path) -> Result<(), TransportError> {
    match std::fs::remove_file(path) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(TransportError::ipc(
            "stale node removal",
            &path.display().to_string(),
            e,
        )),
    }
}
