//! Recovery from a service that a dead process left half-created.
//!
//! iceoryx2 0.10 creates a service's static config file locked (mode 0600),
//! writes it, syncs it and only then marks it final (read-only). A process
//! killed inside that window leaves the file locked for good: every later
//! `open_or_create` waits the creation timeout and fails with
//! `HangsInCreation`. Dead-node cleanup removes the dead creator's service
//! tag but not the file (its reader treats a locked file as absent), and
//! `Node::force_remove_service` skips it for the same reason; 0.10 has no
//! public API that removes it.
//!
//! So when an open hangs in creation we run the dead-node cleanup, then
//! remove the locked file through iceoryx2's own storage layer only if its
//! creator is provably gone: the file is still locked, older than the
//! creation timeout, and no live node holds a service tag for it (a creator
//! writes its tag before it creates the file, and keeps it while alive).

use std::os::unix::ffi::OsStrExt;
use std::os::unix::fs::PermissionsExt;

use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;
use iceoryx2::service::service_hash::ServiceHash;
use iceoryx2_cal::named_concept::{NamedConceptConfiguration, NamedConceptMgmt};

use crate::TransportError;

type StaticStorage = <ipc::Service as iceoryx2::service::Service>::StaticStorage;
type Hasher = <ipc::Service as iceoryx2::service::Service>::ServiceNameHasher;
type StorageConfig = <StaticStorage as NamedConceptMgmt>::Configuration;

/// The permission bits of a static config file still being created.
const LOCKED_MODE: u32 = 0o600;

/// What [`remove_orphaned_creation`] found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Orphan {
    /// The locked file of a dead creator was removed: open again.
    Removed,
    /// The file is gone or final now: open again.
    Resolved,
    /// A live process may still be creating it (it holds the service tag,
    /// or the file is younger than the creation timeout): not touched.
    CreatorMayBeAlive,
}

/// Removes the locked static config of `name` if its creator is dead.
pub(crate) fn remove_orphaned_creation(
    node: &Node<ipc::Service>,
    service: &str,
    name: &ServiceName,
    pattern: MessagingPattern,
) -> Result<Orphan, TransportError> {
    let config = node.config();
    let timeout = config.global.creation_timeout;
    // iceoryx2's own cleanup first: it drops the dead creator's service tag.
    let _ = node.blocking_cleanup_dead_nodes(timeout);

    let hash = ServiceHash::new::<Hasher>(name, pattern);
    let file = FileName::new(hash.as_str().as_bytes())
        .map_err(|e| TransportError::ipc("service file name", service, e))?;
    let storage = StorageConfig::default()
        .prefix(&config.global.prefix)
        .suffix(&config.global.service.static_config_storage_suffix)
        .path_hint(&config.global.service_dir());
    let path = storage.path_for(&file);
    let path = std::path::Path::new(std::ffi::OsStr::from_bytes(path.as_bytes()));
    let metadata = match std::fs::metadata(path) {
        Ok(metadata) => metadata,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Orphan::Resolved),
        Err(e) => return Err(TransportError::ipc("service file check", service, e)),
    };
    if metadata.permissions().mode() & 0o777 != LOCKED_MODE {
        return Ok(Orphan::Resolved);
    }
    let age = metadata
        .modified()
        .ok()
        .and_then(|t| t.elapsed().ok())
        .unwrap_or_default();
    if age <= timeout || tagged_by_live_node(config, &file, service)? {
        return Ok(Orphan::CreatorMayBeAlive);
    }
    // SAFETY: the file's creator is dead (see the module's reasoning); no
    // process uses a service whose static config never became final.
    match unsafe { <StaticStorage as NamedConceptMgmt>::remove_cfg(&file, &storage) } {
        Ok(true) => Ok(Orphan::Removed),
        Ok(false) => Ok(Orphan::Resolved),
        Err(e) => Err(TransportError::ipc("orphaned service removal", service, e)),
    }
}

/// Whether a live node has a service tag named `file` (the service's hash).
fn tagged_by_live_node(
    config: &Config,
    file: &FileName,
    service: &str,
) -> Result<bool, TransportError> {
    let mut alive = Vec::new();
    Node::<ipc::Service>::list(config, |state| {
        if let NodeState::Alive(view) = state {
            alive.push(view.id().value());
        }
        CallbackProgression::Continue
    })
    .map_err(|e| TransportError::ipc("node listing", service, e))?;
    for id in alive {
        let mut dir = config.global.node_dir();
        let entry = FileName::new(id.to_string().as_bytes())
            .map_err(|e| TransportError::ipc("node directory name", service, e))?;
        dir.add_path_entry(&entry.into())
            .map_err(|e| TransportError::ipc("node directory name", service, e))?;
        let tags = StorageConfig::default()
            .prefix(&config.global.prefix)
            .suffix(&config.global.node.service_tag_suffix)
            .path_hint(&dir);
        match <StaticStorage as NamedConceptMgmt>::does_exist_cfg(file, &tags) {
            Ok(false) => {}
            // A tag, or one we cannot read: assume its node is the creator.
            Ok(true) | Err(_) => return Ok(true),
        }
    }
    Ok(false)
}
