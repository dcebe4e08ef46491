//! A crash during start-up must not brick the namespace: a process killed
//! 1-30 ms after its start (kill -9, or SIGTERM) can die while iceoryx2 is
//! creating a service, which leaves that service locked. Every later
//! process must still start (the transport removes what a dead creator left
//! half-made) and a full lockstep run must succeed; and the files of the
//! killed processes must not pile up.
//!
//! The run has an iceoryx2 root directory and file prefix of its own (a
//! project-local `config/iceoryx2.toml` in its working directory), so that
//! its files can be counted exactly while other runs share the machine.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use cis_tests::fault::FaultRow;
use cis_tests::Processes;

const KILLS: usize = 100;
const RECOVERED: &str = "as if its creator had died";

/// A small deterministic generator (xorshift64*): no dependency for a delay.
struct Random(u64);

impl Random {
    fn below(&mut self, n: u64) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) % n
    }
}

/// Files under `dir` (recursively) and in /dev/shm with the run's prefix.
fn iceoryx2_files(dir: &Path, prefix: &str) -> Vec<String> {
    fn walk(dir: &Path, out: &mut Vec<String>) {
        for entry in std::fs::read_dir(dir).into_iter().flatten().flatten() {
            let path = entry.path();
            if path.is_dir() {
                walk(&path, out);
            } else {
                out.push(path.display().to_string());
            }
        }
    }
    let mut files = Vec::new();
    walk(dir, &mut files);
    for entry in std::fs::read_dir("/dev/shm")
        .into_iter()
        .flatten()
        .flatten()
    {
        let name = entry.file_name().to_string_lossy().into_owned();
        // Not counted: iceoryx2's global management segment (the node id
        // counter), one per config and persistent by design.
        if name.starts_with(prefix) && !name.ends_with(".global_mgmt") {
            files.push(format!("/dev/shm/{name}"));
        }
    }
    files
}

/// What the cleanup of stale nodes logged in `logs`: nodes and files removed.
fn stale_removals(logs: &str) -> (usize, usize) {
    let field = |line: &str, key: &str| -> usize {
        line.split_whitespace()
            .find_map(|word| word.strip_prefix(key)?.strip_prefix('='))
            .and_then(|n| n.parse().ok())
            .unwrap_or(0)
    };
    logs.lines()
        .filter(|line| line.contains(cis_transport::STALE_NODES_LOG))
        .fold((0, 0), |(nodes, files), line| {
            (
                nodes + field(line, "dead_nodes_removed") + field(line, "unfinished_nodes_removed"),
                files + field(line, "files_removed") + field(line, "unsized_segments_removed"),
            )
        })
}

/// What one lockstep run reported.
struct Run {
    code: Option<i32>,
    stdout: String,
    recoveries: usize,
    /// Stale nodes and files the three processes' cleanup removed.
    stale: (usize, usize),
}

/// One full lockstep run (perception-stub, planner, vehicle-sim) in the
/// namespace, logging the transport's cleanup of stale nodes.
fn lockstep_run(processes: &mut Processes, run: usize) -> Run {
    let command = |binary: &str| {
        let mut command = processes.command(binary);
        command.env("RUST_LOG", "warn,cis_transport=info");
        command
    };
    let perception = command("perception-stub");
    let mut planner = command("planner");
    let mut sim = command("vehicle-sim");
    processes.spawn("perception", perception);
    planner.args(["--lockstep", "--audit", "audit.jsonl"]);
    processes.spawn("planner", planner);
    let output = sim
        .args(["--lockstep", "--out", "trajectory.json"])
        .args(["--wait-for", "planner,perception-stub"])
        .output()
        .expect("run vehicle-sim");
    processes.stop();
    let logs = processes.read("perception.log") + &processes.read("planner.log");
    let sim_log = String::from_utf8_lossy(&output.stderr).into_owned();
    let all = logs.clone() + &sim_log;
    if output.status.code() != Some(0) {
        eprintln!("run {run} failed:\n{sim_log}\n{logs}");
    }
    Run {
        code: output.status.code(),
        stdout: String::from_utf8_lossy(&output.stdout).into_owned(),
        recoveries: all.matches(RECOVERED).count(),
        stale: stale_removals(&all),
    }
}

#[test]
fn kills_during_start_up_do_not_brick_the_namespace() {
    let mut row = FaultRow::new("crash during start-up (kill 1-30 ms after start)");
    let mut processes = Processes::new("startup-kill");
    let root = processes.dir.join("iox2");
    let prefix = format!("cisk{}_", std::process::id());
    std::fs::create_dir_all(processes.dir.join("config")).expect("config dir");
    std::fs::write(
        processes.dir.join("config/iceoryx2.toml"),
        format!(
            "[global]\nroot-path = \"{}/\"\nprefix = \"{prefix}\"\n",
            root.display()
        ),
    )
    .expect("iceoryx2 config");

    // CIS_STARTUP_KILL_SEED replays a failed run's delays (timing still varies).
    let seed = std::env::var("CIS_STARTUP_KILL_SEED")
        .ok()
        .and_then(|seed| seed.parse().ok())
        .unwrap_or(u64::from(std::process::id()))
        | 1;
    println!("seed {seed} (CIS_STARTUP_KILL_SEED={seed} replays its delays)");
    let mut random = Random(seed);
    let binaries = ["perception-stub", "planner", "vehicle-sim"];
    let started = Instant::now();
    let (mut recoveries, mut default_deaths, mut files_max) = (0, 0, 0);
    let (mut stale_nodes, mut stale_files) = (0, 0);
    for run in 0..KILLS {
        let binary = binaries[run % binaries.len()];
        let sigterm = run % 2 == 1;
        let delay_ms = 1 + random.below(30);
        let mut command = processes.command(binary);
        if binary != "perception-stub" {
            command.arg("--lockstep");
        }
        let mut child = command
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("start the process to kill");
        std::thread::sleep(Duration::from_millis(delay_ms));
        if sigterm {
            let _ = Command::new("kill")
                .args(["-TERM", &child.id().to_string()])
                .status();
        } else {
            let _ = child.kill();
        }
        let status = child.wait().expect("the killed process ends");
        // Counted, not asserted: a SIGTERM that arrives before `main` runs
        // (the first millisecond or so) kills by default whatever we do; no
        // iceoryx2 resource exists then.
        if sigterm && status.code().is_none() {
            default_deaths += 1;
        }

        let Run {
            code,
            stdout,
            recoveries: recovered,
            stale,
        } = lockstep_run(&mut processes, run);
        assert_eq!(
            code,
            Some(0),
            "run {run}: after {binary} was killed {delay_ms} ms after its start \
             ({}), the lockstep run failed: {stdout}",
            if sigterm { "SIGTERM" } else { "SIGKILL" }
        );
        assert!(stdout.contains("INSIDE the tube"), "run {run}: {stdout}");
        recoveries += recovered;
        stale_nodes += stale.0;
        stale_files += stale.1;
        files_max = files_max.max(iceoryx2_files(&root, &prefix).len());
    }
    // A node the last kills left unfinished is kept by every start within
    // iceoryx2's creation timeout of its making (its creator may still be
    // at work, as far as a start can tell), and the runs above follow one
    // another faster than that. One more start past the timeout must
    // remove it, as any later start of the stack would.
    std::thread::sleep(
        iceoryx2::config::Config::default().global.creation_timeout + Duration::from_millis(500),
    );
    let last = lockstep_run(&mut processes, KILLS);
    assert_eq!(
        last.code,
        Some(0),
        "the run after the timeout failed: {}",
        last.stdout
    );
    stale_nodes += last.stale.0;
    stale_files += last.stale.1;
    let left = iceoryx2_files(&root, &prefix);
    // This run's global management segment outlives it by design; nothing
    // uses it once the run's processes are gone.
    for entry in std::fs::read_dir("/dev/shm")
        .into_iter()
        .flatten()
        .flatten()
    {
        let name = entry.file_name().to_string_lossy().into_owned();
        if name.starts_with(&prefix) && name.ends_with(".global_mgmt") {
            let _ = std::fs::remove_file(entry.path());
        }
    }
    let wall_s = started.elapsed().as_secs_f64();
    println!(
        "{KILLS} kills: every lockstep run after them succeeded; {recoveries} half-made \
         services recovered; {stale_nodes} stale nodes cleaned ({stale_files} files removed) by the \
         transport's cleanup; {default_deaths} SIGTERMs killed by default action (before main); \
         at most {files_max} iceoryx2 files between runs, {} left; {wall_s:.0} s",
        left.len()
    );
    assert!(left.is_empty(), "iceoryx2 files left behind: {left:#?}");
    row.behaviour = format!(
        "{KILLS} kills (SIGKILL and SIGTERM, 1-30 ms after start, the three processes in \
         turn), each followed by a full lockstep run in the same namespace: all {KILLS} \
         succeeded; {recoveries} services a dead creator left half-made were removed and \
         reopened; {stale_nodes} stale nodes that iceoryx2's cleanup leaves were cleaned up; \
         {default_deaths} SIGTERMs came before main and killed by default; {} iceoryx2 files \
         left",
        left.len()
    );
    row.recovery_cycles = Some(1);
}
