//! A process killed between creating a service's dynamic config
//! (`shm_open`) and sizing it (`ftruncate`) leaves an empty segment, on
//! which iceoryx2 0.10's node creation loops for ever. A child process (this
//! test binary, run again) leaves exactly that state: a dead node whose
//! service's dynamic config is empty and write-only. A plain iceoryx2 node
//! creation must then hang, and `cis_transport::create_node` must not.
//!
//! The test has an iceoryx2 root and file prefix of its own, so that its
//! files can be looked at exactly while other runs share the machine.

use std::io::{BufRead, BufReader};
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::Duration;

use iceoryx2::prelude::*;

mod common;
use common::setup;

const ROLE: &str = "CIS_UNSIZED_ROLE";
const ROOT: &str = "CIS_UNSIZED_ROOT";
const PREFIX: &str = "CIS_UNSIZED_PREFIX";
const TEST: &str = "an_empty_segment_of_a_dead_creator_does_not_hang_node_creation";
const CREATED: &str = "node created";

/// This test's segments in /dev/shm ending in `suffix`.
fn segments(prefix: &str, suffix: &str) -> Vec<PathBuf> {
    std::fs::read_dir("/dev/shm")
        .into_iter()
        .flatten()
        .flatten()
        .filter(|entry| {
            let name = entry.file_name().to_string_lossy().into_owned();
            name.starts_with(prefix) && name.ends_with(suffix)
        })
        .map(|entry| entry.path())
        .collect()
}

/// The child's part. `dead`: a node with one service whose dynamic config
/// is then emptied and made write-only, as `shm_open` leaves it, and a
/// kill. `plain` and `cis`: a node created by iceoryx2 alone, or by the
/// transport.
fn child(role: &str) {
    let prefix = std::env::var(PREFIX).unwrap();
    setup(Path::new(&std::env::var(ROOT).unwrap()), &prefix);
    match role {
        "dead" => {
            let node = NodeBuilder::new().create::<ipc::Service>().unwrap();
            let _service = node
                .service_builder(&"unsized-test".try_into().unwrap())
                .publish_subscribe::<u64>()
                .open_or_create()
                .unwrap();
            let dynamic = segments(&prefix, ".dynamic");
            assert_eq!(dynamic.len(), 1, "{dynamic:?}");
            let file = std::fs::OpenOptions::new()
                .write(true)
                .open(&dynamic[0])
                .unwrap();
            file.set_len(0).unwrap();
            std::fs::set_permissions(&dynamic[0], std::fs::Permissions::from_mode(0o200)).unwrap();
            println!("emptied");
            // SAFETY: kill(2) on ourselves; nothing runs after it.
            unsafe { libc::kill(libc::getpid(), libc::SIGKILL) };
        }
        "plain" => {
            let _node = NodeBuilder::new().create::<ipc::Service>().unwrap();
            println!("{CREATED}");
        }
        "cis" => {
            let _node = cis_transport::create_node("unsized-test").unwrap();
            println!("{CREATED}");
        }
        other => panic!("unknown role {other}"),
    }
}

fn spawn(role: &str, root: &Path, prefix: &str) -> Child {
    Command::new(std::env::current_exe().unwrap())
        .args(["--exact", TEST, "--nocapture", "--test-threads=1"])
        .env(ROLE, role)
        .env(ROOT, root)
        .env(PREFIX, prefix)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("start the child")
}

/// Whether the child printed `marker` within `bound`; the child is killed
/// if it has not ended by then.
fn prints_within(mut child: Child, marker: &'static str, bound: Duration) -> bool {
    let stdout = BufReader::new(child.stdout.take().unwrap());
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let seen = stdout
            .lines()
            .map_while(Result::ok)
            .any(|line| line.contains(marker));
        let _ = tx.send(seen);
    });
    let seen = rx.recv_timeout(bound).unwrap_or(false);
    let _ = child.kill();
    let _ = child.wait();
    seen
}

#[test]
fn an_empty_segment_of_a_dead_creator_does_not_hang_node_creation() {
    if let Ok(role) = std::env::var(ROLE) {
        return child(&role);
    }
    let root = std::env::temp_dir().join(format!("cis-unsized-{}", std::process::id()));
    let prefix = format!("cisus{}_", std::process::id());
    let _scratch = Scratch {
        root: root.clone(),
        prefix: prefix.clone(),
    };

    assert!(
        prints_within(
            spawn("dead", &root, &prefix),
            "emptied",
            Duration::from_secs(20)
        ),
        "the dead child did not get to empty its segment"
    );
    let empty = segments(&prefix, ".dynamic");
    assert_eq!(empty.len(), 1, "{empty:?}");
    assert_eq!(std::fs::metadata(&empty[0]).unwrap().len(), 0);

    // What iceoryx2 alone does with it: the creation's cleanup of the dead
    // node never returns.
    assert!(
        !prints_within(
            spawn("plain", &root, &prefix),
            CREATED,
            Duration::from_secs(3)
        ),
        "iceoryx2 created a node beside the empty segment: is the hang fixed upstream?"
    );
    assert!(
        prints_within(
            spawn("cis", &root, &prefix),
            CREATED,
            Duration::from_secs(20)
        ),
        "the transport's node creation hung on the empty segment"
    );
    assert!(segments(&prefix, ".dynamic").is_empty());
}

/// This test's iceoryx2 files, removed when it ends, passed or not.
struct Scratch {
    root: PathBuf,
    prefix: String,
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.root);
        for path in segments(&self.prefix, "") {
            let _ = std::fs::remove_file(path);
        }
    }
}
