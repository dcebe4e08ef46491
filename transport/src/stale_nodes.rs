//! Removal of the node files that iceoryx2 0.10's own dead-node cleanup
//! leaves behind when processes are killed during start-up.
//!
//! A node is made in this order (`NodeBuilder::create`): its directory
//! `nodes/<id>/` with the details file (a static storage: created with mode
//! 0600, written, then made read-only), then its monitor (`ProcessGuard`:
//! the context, state and owner lock files, all in an init mode; the state
//! file is write-locked before any of them gets its final mode, the context
//! file last). Service and port tags come later, each again a static
//! storage, and only the node's own process writes into its directory.
//!
//! What `Node::list` shows of a node in creation: nothing. It lists monitor
//! state files only, and while the context file is missing or in its init
//! mode the monitor reports `Starting` or `DoesNotExist`, which iceoryx2
//! maps to "no node". A node is listed `Dead` only when its context is
//! final and its state file is not locked, i.e. when the process that held
//! the lock has ended. So:
//!
//! - A **dead** node's files are never in creation. iceoryx2 cannot finish
//!   its cleanup when a tag was never finalized: its storage listing skips
//!   files in mode 0600, so the directory stays non-empty and
//!   `remove_stale_resources` fails, for good. We remove those files, then
//!   let iceoryx2 clean the node up.
//! - A node that was **never finished** (killed before or while its monitor
//!   was made, or whose cleaner was killed while removing the monitor) is
//!   never listed, so iceoryx2 never cleans it up. It may also be a node
//!   being created right now. Its id carries its creator's process id and
//!   creation time (`UniqueSystemId`); we remove it only if that process no
//!   longer exists and the id is older than the creation timeout. Where
//!   process ids cannot be checked (our process id differs from the one
//!   iceoryx2 puts in ids, as in a PID namespace) such nodes are kept.
//!
//! - A **listener's event** outlives a process killed between creating it
//!   and registering it in its service: iceoryx2 makes the port tag first,
//!   then the event, and its cleanup of a dead node's ports does not remove
//!   a listener's event. Its name is the listener's id, again a
//!   `UniqueSystemId`; we remove it when that process is gone, the id is
//!   older than the creation timeout and no node of that process is left.
//!
//! Node directories are shared by all file prefixes under one root, so a
//! directory counts as ours only if every file in it and every monitor file
//! naming its id carries this config's prefix and suffixes.

use std::collections::BTreeSet;
use std::ffi::OsStr;
use std::os::unix::ffi::OsStrExt;
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};

use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;
use iceoryx2_cal::named_concept::{NamedConceptConfiguration, NamedConceptMgmt};

use crate::creator::{creator_may_be_at_work, pid_of, pids_are_checkable};
use crate::TransportError;

type Event = <ipc::Service as iceoryx2::service::Service>::Event;
type EventConfig = <Event as NamedConceptMgmt>::Configuration;

/// The permission bits of a static storage file that was never finalized.
const UNFINISHED_MODE: u32 = 0o600;
/// The file name endings iceoryx2's process monitor adds to its state file,
/// in the order its own removal goes (state file first).
const MONITOR_ENDINGS: [&str; 3] = ["", "_owner_lock", "_context"];

/// What [`remove_stale_nodes`] did.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct StaleNodeReport {
    /// Dead nodes whose cleanup completed (here, or by another process
    /// that was at it while we waited).
    pub dead_nodes_removed: usize,
    /// Dead nodes iceoryx2 could still not remove.
    pub dead_nodes_failed: usize,
    /// Never-finished nodes of processes that are gone, removed.
    pub unfinished_nodes_removed: usize,
    /// Never-finished nodes left alone: their creator may still be at work.
    pub unfinished_nodes_kept: usize,
    /// Listener events of processes that are gone, removed.
    pub orphaned_events_removed: usize,
    /// Empty shared-memory segments of dead creators, removed before the
    /// node was made ([`crate::unsized_segments`]).
    pub unsized_segments_removed: usize,
    /// Files removed by us (iceoryx2's own removals are not counted).
    pub files_removed: usize,
}

impl StaleNodeReport {
    /// Whether anything was removed, or failed to be: worth a log line.
    pub fn is_news(&self) -> bool {
        self.dead_nodes_removed
            + self.dead_nodes_failed
            + self.unfinished_nodes_removed
            + self.orphaned_events_removed
            + self.unsized_segments_removed
            + self.files_removed
            > 0
    }
}

/// Removes what dead nodes left that iceoryx2's cleanup does not, without
/// touching any node that is alive or may still be in creation (see the
/// module's reasoning). Run it once per process start, after the node
/// exists; an error only means that the listing failed. `config` must be
/// iceoryx2's global config: that is what iceoryx2's cleanup uses for a dead
/// node whose details file a failed cleanup already removed.
pub fn remove_stale_nodes(config: &Config) -> Result<StaleNodeReport, TransportError> {
    let mut report = StaleNodeReport::default();
    let layout = Layout::new(config);
    let timeout = config.global.creation_timeout;

    let mut dead = Vec::new();
    list(config, |state| {
        if let NodeState::Dead(view) = state {
            dead.push(view);
        }
    })?;
    for view in dead {
        let id = view.id().value();
        report.files_removed += layout.remove_unfinished_storages(id);
        // Waits for another process that is cleaning the same node up.
        match view.blocking_remove_stale_resources(timeout) {
            Ok(()) => report.dead_nodes_removed += 1,
            Err(error) => {
                tracing::warn!(
                    node = id,
                    ?error,
                    "a dead iceoryx2 node could not be removed"
                );
                report.dead_nodes_failed += 1;
            }
        }
    }

    // Listed after the dead nodes' cleanup, so that only nodes iceoryx2
    // does not know of remain unlisted.
    let mut listed = BTreeSet::new();
    list(config, |state| {
        listed.insert(state.node_id().value());
    })?;
    let pids_checkable = pids_are_checkable();
    for id in layout.unlisted_nodes(&listed) {
        if !pids_checkable || creator_may_be_at_work(id, timeout) {
            report.unfinished_nodes_kept += 1;
            continue;
        }
        report.files_removed += layout.remove_node_files(id);
        report.unfinished_nodes_removed += 1;
    }
    if pids_checkable {
        let node_pids = listed.iter().map(|&id| pid_of(id)).collect();
        report.orphaned_events_removed = remove_orphaned_events(config, &node_pids);
    }
    Ok(report)
}

/// Removes the listener events whose creator is gone and has no node left.
fn remove_orphaned_events(config: &Config, node_pids: &BTreeSet<i32>) -> usize {
    let events = EventConfig::default()
        .prefix(&config.global.prefix)
        .suffix(&config.global.service.event_connection_suffix)
        .path_hint(config.global.root_path());
    let Ok(names) = Event::list_cfg(&events) else {
        return 0;
    };
    let timeout = config.global.creation_timeout;
    names
        .iter()
        .filter(|name| {
            let id = std::str::from_utf8(name.as_bytes()).ok();
            id.and_then(|id| id.parse::<u128>().ok()).is_some_and(|id| {
                !node_pids.contains(&pid_of(id)) && !creator_may_be_at_work(id, timeout)
            })
        })
        // SAFETY: the event's process is gone and has no node, so nothing
        // of iceoryx2 will use or remove it any more.
        .filter(|name| matches!(unsafe { Event::remove_cfg(name, &events) }, Ok(true)))
        .count()
}

fn list(
    config: &Config,
    mut each: impl FnMut(NodeState<ipc::Service>),
) -> Result<(), TransportError> {
    Node::<ipc::Service>::list(config, |state| {
        each(state);
        CallbackProgression::Continue
    })
    .map_err(|e| TransportError::ipc("node listing", "*", e))
}

/// Where a config puts node files.
struct Layout {
    node_dir: PathBuf,
    prefix: String,
    monitor_suffix: String,
    storage_suffixes: [String; 3],
}

impl Layout {
    fn new(config: &Config) -> Self {
        let node = &config.global.node;
        let text = |bytes: &[u8]| String::from_utf8_lossy(bytes).into_owned();
        Self {
            node_dir: PathBuf::from(OsStr::from_bytes(config.global.node_dir().as_bytes())),
            prefix: text(config.global.prefix.as_bytes()),
            monitor_suffix: text(node.monitor_suffix.as_bytes()),
            storage_suffixes: [
                text(node.static_config_suffix.as_bytes()),
                text(node.service_tag_suffix.as_bytes()),
                text(node.port_tag_suffix.as_bytes()),
            ],
        }
    }

    fn details_dir(&self, id: u128) -> PathBuf {
        self.node_dir.join(id.to_string())
    }

    /// Whether `name` is a node storage file name of this config.
    fn is_storage(&self, name: &str) -> bool {
        name.starts_with(&self.prefix)
            && self
                .storage_suffixes
                .iter()
                .any(|suffix| name.ends_with(suffix.as_str()))
    }

    /// The node storage files of this config in `dir`, and whether `dir`
    /// holds anything else.
    fn storages_in(&self, dir: &Path) -> (Vec<PathBuf>, bool) {
        let Ok(entries) = std::fs::read_dir(dir) else {
            return (Vec::new(), false);
        };
        let (mut ours, mut other) = (Vec::new(), false);
        for entry in entries.flatten() {
            let is_file = entry.file_type().is_ok_and(|t| t.is_file());
            if is_file && self.is_storage(&entry.file_name().to_string_lossy()) {
                ours.push(entry.path());
            } else {
                other = true;
            }
        }
        (ours, other)
    }

    /// Removes the never-finalized storages of the dead node `id`.
    fn remove_unfinished_storages(&self, id: u128) -> usize {
        self.storages_in(&self.details_dir(id))
            .0
            .into_iter()
            .filter(|path| {
                std::fs::symlink_metadata(path)
                    .is_ok_and(|m| m.is_file() && m.permissions().mode() & 0o777 == UNFINISHED_MODE)
            })
            .filter(|path| std::fs::remove_file(path).is_ok())
            .count()
    }

    /// The monitor files of node `id`, in the order iceoryx2 removes them.
    fn monitor_files(&self, id: u128) -> impl Iterator<Item = PathBuf> + '_ {
        MONITOR_ENDINGS.iter().map(move |ending| {
            self.node_dir.join(format!(
                "{}{id}{}{ending}",
                self.prefix, self.monitor_suffix
            ))
        })
    }

    /// Node ids with a details directory or monitor files of this config
    /// that are not in `listed`.
    fn unlisted_nodes(&self, listed: &BTreeSet<u128>) -> BTreeSet<u128> {
        let Ok(entries) = std::fs::read_dir(&self.node_dir) else {
            return BTreeSet::new();
        };
        let (mut dirs, mut files) = (Vec::new(), Vec::new());
        for entry in entries.flatten() {
            let name = entry.file_name().to_string_lossy().into_owned();
            if entry.file_type().is_ok_and(|t| t.is_dir()) {
                if let Ok(id) = name.parse::<u128>() {
                    dirs.push((id, entry.path()));
                }
            } else {
                files.push(name);
            }
        }
        let mut ids: BTreeSet<u128> = files.iter().filter_map(|n| self.monitor_id(n)).collect();
        for (id, path) in dirs {
            // Another config's node if anything in it, or any file naming
            // its id beside it, is not of this config.
            let id_text = id.to_string();
            let foreign_monitor = files
                .iter()
                .any(|name| name.contains(&id_text) && self.monitor_id(name) != Some(id));
            if !foreign_monitor && !self.storages_in(&path).1 {
                ids.insert(id);
            }
        }
        ids.retain(|id| !listed.contains(id));
        ids
    }

    /// The node id of a monitor file name of this config.
    fn monitor_id(&self, name: &str) -> Option<u128> {
        let rest = name.strip_prefix(&self.prefix)?;
        let (id, ending) = rest.split_once(&self.monitor_suffix)?;
        MONITOR_ENDINGS.contains(&ending).then_some(())?;
        id.parse().ok()
    }

    /// Removes node `id`'s storages, its directory and its monitor files.
    fn remove_node_files(&self, id: u128) -> usize {
        let dir = self.details_dir(id);
        let storages = self
            .storages_in(&dir)
            .0
            .iter()
            .filter(|path| std::fs::remove_file(path).is_ok())
            .count();
        // Fails if anything not ours appeared inside meanwhile: then it stays.
        let _ = std::fs::remove_dir(&dir);
        let monitor = self
            .monitor_files(id)
            .filter(|path| std::fs::remove_file(path).is_ok())
            .count();
        storages + monitor
    }
}
