//! Removal of empty shared-memory segments that a process killed while
//! creating them leaves behind.
//!
//! iceoryx2 0.10 creates a segment with `shm_open` and sizes it right after
//! with `ftruncate`. A process killed between the two leaves a segment of
//! size zero. Opening one loops for ever: iceoryx2's dynamic storage treats
//! a zero-size mapping as "not yet sized" and retries without looking at its
//! timeout. The dead node's cleanup opens the dynamic config of each of its
//! services, and every node's creation runs that cleanup, so one such file
//! hangs every later process in `NodeBuilder::create`, signals included.
//!
//! No finished segment is empty, so an empty one is a creation in progress
//! or a dead creator's. It is the dead creator's when the processes named in
//! its file name (iceoryx2 names segments after `UniqueSystemId`s, which
//! carry the creator's process id) are gone; where that cannot be told,
//! when it is older than the creation timeout (a live creator sizes its
//! segment within microseconds).

use std::ffi::OsStr;
use std::os::unix::ffi::OsStrExt;
use std::path::Path;
use std::time::Duration;

use iceoryx2::prelude::*;
use iceoryx2_bb_posix::config::SHARED_MEMORY_DIRECTORY;
use iceoryx2_bb_posix::shared_memory::SharedMemory;

use crate::creator::{creator_is_gone, pids_are_checkable};

/// Removes this config's empty segments whose creators are gone (see the
/// module's reasoning) and returns how many it removed. Run it before the
/// node is created: that creation is what would hang on them.
pub fn remove_unsized_segments(config: &Config) -> usize {
    let prefix = config.global.prefix.as_bytes();
    let timeout = config.global.creation_timeout;
    let directory = Path::new(OsStr::from_bytes(SHARED_MEMORY_DIRECTORY.as_bytes()));
    let pids_checkable = pids_are_checkable();
    SharedMemory::list()
        .into_iter()
        .filter(|name| name.as_bytes().starts_with(prefix))
        .filter(|name| {
            let path = directory.join(OsStr::from_bytes(name.as_bytes()));
            std::fs::symlink_metadata(path).is_ok_and(|metadata| {
                metadata.is_file()
                    && metadata.len() == 0
                    && creators_are_gone(name.as_bytes(), &metadata, timeout, pids_checkable)
            })
        })
        .filter(|name| matches!(SharedMemory::remove(name), Ok(true)))
        .count()
}

/// Whether the empty segment `name` is a dead creator's: named after ids
/// whose processes are all gone, or (where that cannot be told) older than
/// `timeout`.
fn creators_are_gone(
    name: &[u8],
    metadata: &std::fs::Metadata,
    timeout: Duration,
    pids_checkable: bool,
) -> bool {
    let ids = system_ids_in(name);
    if pids_checkable && !ids.is_empty() {
        return ids.into_iter().all(creator_is_gone);
    }
    let age = metadata.modified().ok().and_then(|t| t.elapsed().ok());
    age.is_some_and(|age| age >= timeout)
}

/// The `UniqueSystemId`s in a segment's file name: its `_`-separated
/// decimal parts too large for anything but such an id (a process id in
/// the upper half).
fn system_ids_in(name: &[u8]) -> Vec<u128> {
    let stem = name
        .iter()
        .rposition(|&byte| byte == b'.')
        .map_or(name, |dot| &name[..dot]);
    stem.split(|&byte| byte == b'_')
        .filter_map(|part| std::str::from_utf8(part).ok()?.parse::<u128>().ok())
        .filter(|&id| id > u128::from(u64::MAX))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_segment_name_yields_the_system_ids_in_it() {
        let name = b"cisk9301_112437a14a36c452eeea7e2aefc2af954fc5a3f2_554597329557647113622170652658.dynamic";
        assert_eq!(system_ids_in(name), vec![554597329557647113622170652658]);
        let data = b"cisk9301_0354a2_158456517004826253352216055795__0.data";
        assert_eq!(system_ids_in(data), vec![158456517004826253352216055795]);
        assert!(system_ids_in(b"cisk9301_node.0_10_0.global_mgmt").is_empty());
    }
}
