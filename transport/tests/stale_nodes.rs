//! `cis_transport::stale_nodes` against real iceoryx2 nodes: a child
//! process (this test binary, run again) leaves a node the way a kill during
//! start-up does, and the cleanup must remove what iceoryx2's own cleanup
//! leaves while keeping every node a live process holds or is creating.
//!
//! The test has an iceoryx2 root and file prefix of its own, so that its
//! files can be looked at exactly while other runs share the machine.

use std::io::{BufRead, BufReader};
use std::os::unix::ffi::OsStrExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use cis_transport::stale_nodes::{remove_stale_nodes, StaleNodeReport};
use iceoryx2::prelude::*;

mod common;
use common::setup;
use iceoryx2::service::service_hash::ServiceHash;
use iceoryx2_bb_posix::unique_system_id::UniqueSystemId;
use iceoryx2_cal::static_storage::file::{
    Builder as StorageBuilder, Configuration as StorageConfig, NamedConceptBuilder,
    NamedConceptConfiguration, StaticStorageBuilder,
};

type Hasher = <ipc::Service as iceoryx2::service::Service>::ServiceNameHasher;
type Event = <ipc::Service as iceoryx2::service::Service>::Event;
type EventState = iceoryx2_bb_lock_free::mpmc::counting_bit_set::RelocatableCountingBitSet;

/// Set in a child: what it is to leave behind.
const ROLE: &str = "CIS_STALE_NODES_ROLE";
const ROOT: &str = "CIS_STALE_NODES_ROOT";
const PREFIX: &str = "CIS_STALE_NODES_PREFIX";
const TEST: &str = "dead_and_unfinished_nodes_go_live_ones_stay";

/// The global config with another creation timeout.
fn config(creation_timeout: Duration) -> Config {
    let mut config = Config::global_config().clone();
    config.global.creation_timeout = creation_timeout;
    config
}

fn node_dir(config: &Config) -> PathBuf {
    PathBuf::from(std::ffi::OsStr::from_bytes(
        config.global.node_dir().as_bytes(),
    ))
}

/// A static storage of node `id` created the way iceoryx2 creates one and
/// left locked (mode 0600), as a process killed before finalizing it does.
fn locked_storage(config: &Config, id: u128, suffix: &FileName, name: &str) {
    let mut dir = config.global.node_dir();
    dir.add_path_entry(&FileName::new(id.to_string().as_bytes()).unwrap().into())
        .unwrap();
    let storage = StorageConfig::default()
        .prefix(&config.global.prefix)
        .suffix(suffix)
        .path_hint(&dir);
    let locked = StorageBuilder::new(&FileName::new(name.as_bytes()).unwrap())
        .config(&storage)
        .has_ownership(false)
        .create_locked()
        .expect("create a locked storage");
    std::mem::forget(locked);
}

/// A listener's event named by a fresh listener-like id of this process,
/// never registered in a service, as a process killed right after creating
/// it leaves it.
fn unregistered_listener_event(config: &Config) {
    use iceoryx2_cal::event::ListenerBuilder as _;
    let events = <Event as iceoryx2_cal::named_concept::NamedConceptMgmt>::Configuration::default()
        .prefix(&config.global.prefix)
        .suffix(&config.global.service.event_connection_suffix)
        .path_hint(config.global.root_path());
    let name = UniqueSystemId::new().unwrap().value().to_string();
    let listener = <Event as iceoryx2_cal::event::Event<EventState>>::ListenerBuilder::new(
        &FileName::new(name.as_bytes()).unwrap(),
    )
    .config(&events)
    .create()
    .expect("create a listener's event");
    std::mem::forget(listener);
}

/// The child's part: `dead` makes a node with a publisher, leaves one
/// service tag unfinished and a listener's event unregistered, and kills
/// itself; `creating` leaves the first step
/// of a node's creation (its details, locked) and waits to be killed.
fn child(role: &str) {
    setup(
        Path::new(&std::env::var(ROOT).unwrap()),
        &std::env::var(PREFIX).unwrap(),
    );
    let config = Config::global_config();
    match role {
        "dead" => {
            let node = NodeBuilder::new().create::<ipc::Service>().unwrap();
            let service = node
                .service_builder(&"stale-nodes-test".try_into().unwrap())
                .publish_subscribe::<u64>()
                .open_or_create()
                .unwrap();
            let _publisher = service.publisher_builder().create().unwrap();
            let id = node.id().value();
            let never: ServiceName = "never-finished".try_into().unwrap();
            let hash = ServiceHash::new::<Hasher>(&never, MessagingPattern::PublishSubscribe);
            locked_storage(
                config,
                id,
                &config.global.node.service_tag_suffix,
                hash.as_str(),
            );
            unregistered_listener_event(config);
            println!("node-id {id}");
            // SAFETY: kill(2) on ourselves; nothing runs after it.
            unsafe { libc::kill(libc::getpid(), libc::SIGKILL) };
        }
        "creating" => {
            let id = UniqueSystemId::from_counter(u32::MAX).unwrap().value();
            locked_storage(config, id, &config.global.node.static_config_suffix, "node");
            println!("node-id {id}");
            std::thread::sleep(Duration::from_secs(600));
        }
        other => panic!("unknown role {other}"),
    }
}

/// Starts a child in `role`; returns it and the node id it printed.
fn spawn(role: &str, root: &Path, prefix: &str) -> (Child, u128) {
    let mut child = Command::new(std::env::current_exe().unwrap())
        .args(["--exact", TEST, "--nocapture", "--test-threads=1"])
        .env(ROLE, role)
        .env(ROOT, root)
        .env(PREFIX, prefix)
        .stdout(Stdio::piped())
        .spawn()
        .expect("start the child");
    let stdout = BufReader::new(child.stdout.take().unwrap());
    let id = stdout
        .lines()
        .map_while(Result::ok)
        // After libtest's "test ... " on the same line.
        .find_map(|line| Some(line.split_once("node-id ")?.1.trim().parse().unwrap()))
        .unwrap_or_else(|| panic!("the {role} child printed no node id"));
    (child, id)
}

fn states(config: &Config) -> Vec<(u128, &'static str)> {
    let mut states = Vec::new();
    Node::<ipc::Service>::list(config, |state| {
        let kind = match &state {
            NodeState::Alive(_) => "alive",
            NodeState::Dead(_) => "dead",
            NodeState::Inaccessible(_) => "inaccessible",
            NodeState::Undefined(_) => "undefined",
        };
        states.push((state.node_id().value(), kind));
        CallbackProgression::Continue
    })
    .unwrap();
    states
}

/// The entries of the node directory that name `id`.
fn files_of(config: &Config, id: u128) -> Vec<String> {
    let id = id.to_string();
    std::fs::read_dir(node_dir(config))
        .into_iter()
        .flatten()
        .flatten()
        .map(|entry| entry.file_name().to_string_lossy().into_owned())
        .filter(|name| name.contains(&id))
        .collect()
}

#[test]
fn dead_and_unfinished_nodes_go_live_ones_stay() {
    if let Ok(role) = std::env::var(ROLE) {
        return child(&role);
    }
    let root = std::env::temp_dir().join(format!("cis-stale-nodes-{}", std::process::id()));
    let prefix = format!("cissn{}_", std::process::id());
    let scratch = Scratch {
        root: root.clone(),
        prefix: prefix.clone(),
    };
    setup(&root, &prefix);
    let config = Config::global_config();

    let (mut dead, dead_id) = spawn("dead", &root, &prefix);
    dead.wait().unwrap();
    let (mut creating, creating_id) = spawn("creating", &root, &prefix);

    // iceoryx2's own cleanup (on creation) cannot remove the dead node.
    let node = NodeBuilder::new().create::<ipc::Service>().unwrap();
    let own_id = node.id().value();
    assert!(
        states(config).contains(&(dead_id, "dead")),
        "{:?}",
        states(config)
    );
    assert!(node_dir(config).join(dead_id.to_string()).is_dir());

    let report = remove_stale_nodes(config).unwrap();
    assert_eq!(
        report,
        StaleNodeReport {
            dead_nodes_removed: 1,
            dead_nodes_failed: 0,
            unfinished_nodes_removed: 0,
            unfinished_nodes_kept: 1,
            // Its id is younger than the creation timeout.
            orphaned_events_removed: 0,
            unsized_segments_removed: 0,
            files_removed: 1,
        }
    );
    assert!(
        files_of(config, dead_id).is_empty(),
        "{:?}",
        files_of(config, dead_id)
    );
    assert_eq!(states(config), vec![(own_id, "alive")]);
    assert_eq!(files_of(config, creating_id), vec![creating_id.to_string()]);
    assert_eq!(
        files_of(config, own_id).len(),
        4,
        "{:?}",
        files_of(config, own_id)
    );

    // Its creator gone, a node in creation (and the dead child's listener
    // event) is kept until its id is older than the creation timeout.
    creating.kill().unwrap();
    creating.wait().unwrap();
    let patient = self::config(Duration::from_secs(3600));
    let report = remove_stale_nodes(&patient).unwrap();
    assert_eq!(
        (report.unfinished_nodes_kept, report.orphaned_events_removed),
        (1, 0),
        "{report:?}"
    );
    assert_eq!(files_of(config, creating_id).len(), 1);
    let impatient = self::config(Duration::ZERO);
    let report = remove_stale_nodes(&impatient).unwrap();
    assert_eq!(
        (
            report.unfinished_nodes_removed,
            report.orphaned_events_removed,
            report.files_removed
        ),
        (1, 1, 1),
        "{report:?}"
    );
    assert!(files_of(config, creating_id).is_empty());
    assert_eq!(files_of(config, own_id).len(), 4);

    drop(node);
    let left: Vec<_> = std::fs::read_dir(node_dir(config))
        .unwrap()
        .flatten()
        .map(|entry| entry.file_name())
        .collect();
    assert!(left.is_empty(), "node files left: {left:?}");
    // The dead node's publisher went with it (the global management
    // segment, a node id counter, is persistent by design).
    let shm: Vec<_> = scratch
        .shm_files()
        .into_iter()
        .filter(|path| !path.to_string_lossy().ends_with(".global_mgmt"))
        .collect();
    assert!(shm.is_empty(), "shared memory left: {shm:?}");
    let sockets: Vec<_> = std::fs::read_dir(&root)
        .unwrap()
        .flatten()
        .map(|entry| entry.file_name().to_string_lossy().into_owned())
        .filter(|name| name.ends_with(".event"))
        .collect();
    assert!(sockets.is_empty(), "listener sockets left: {sockets:?}");
}

/// This test's iceoryx2 files, removed when it ends, passed or not.
struct Scratch {
    root: PathBuf,
    prefix: String,
}

impl Scratch {
    /// Only files of this test's prefix: other runs share /dev/shm.
    fn shm_files(&self) -> Vec<PathBuf> {
        std::fs::read_dir("/dev/shm")
            .into_iter()
            .flatten()
            .flatten()
            .filter(|entry| {
                entry
                    .file_name()
                    .to_string_lossy()
                    .starts_with(&self.prefix)
            })
            .map(|entry| entry.path())
            .collect()
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.root);
        for path in self.shm_files() {
            let _ = std::fs::remove_file(path);
        }
    }
}
