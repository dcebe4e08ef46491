//! The fault matrix. Each fault test fills one row as it runs (what the
//! system did, measured); the row is appended to `fault-matrix.jsonl` beside
//! the release binaries when the test ends, marked failed if the test
//! panicked. `cargo run --release -p cis-tests --bin fault-matrix` prints the
//! latest row of each fault as a table.

use std::io::Write;
use std::path::PathBuf;

/// Where the rows go: `target/release/fault-matrix.jsonl`.
pub fn matrix_path() -> PathBuf {
    let exe = std::env::current_exe().expect("executable path");
    // Test executables live in target/release/deps, binaries in target/release.
    let mut dir = exe.parent().expect("executable dir").to_path_buf();
    if dir.ends_with("deps") {
        dir.pop();
    }
    dir.join("fault-matrix.jsonl")
}

/// One fault's row; written when dropped.
pub struct FaultRow {
    fault: &'static str,
    /// What the system did, with the measured figures.
    pub behaviour: String,
    /// Planning cycles from the fault's end (restart, link up) to the first
    /// verified plan or full service again; 1 = the first cycle.
    pub recovery_cycles: Option<u64>,
    /// Messages (or cycles' commands) that never arrived.
    pub messages_lost: Option<u64>,
}

impl FaultRow {
    pub fn new(fault: &'static str) -> Self {
        Self {
            fault,
            behaviour: String::from("(the test stopped before it measured anything)"),
            recovery_cycles: None,
            messages_lost: None,
        }
    }
}

impl Drop for FaultRow {
    fn drop(&mut self) {
        let row = serde_json::json!({
            "fault": self.fault,
            "behaviour": self.behaviour,
            "recovery_cycles": self.recovery_cycles,
            "messages_lost": self.messages_lost,
            "passed": !std::thread::panicking(),
        });
        let path = matrix_path();
        // One short line per append: whole even with tests in parallel.
        let written = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .and_then(|mut file| file.write_all(format!("{row}\n").as_bytes()));
        if let Err(e) = written {
            eprintln!("fault matrix: cannot append to {}: {e}", path.display());
        }
    }
}
