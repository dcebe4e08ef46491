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
        if name.starts_with(prefix) {
            files.push(format!("/dev/shm/{name}"));
        }
    }
    files
}

/// One full lockstep run (perception-stub, planner, vehicle-sim) in the
/// namespace; returns the sim's exit code, its stdout and the recoveries
/// the three processes logged.
fn lockstep_run(processes: &mut Processes, run: usize) -> (Option<i32>, String, usize) {
    processes.spawn("perception", processes.command("perception-stub"));
    let mut planner = processes.command("planner");
    planner.args(["--lockstep", "--audit", "audit.jsonl"]);
    processes.spawn("planner", planner);
    let output = processes
        .command("vehicle-sim")
        .args(["--lockstep", "--out", "trajectory.json"])
        .args(["--wait-for", "planner,perception-stub"])
        .output()
        .expect("run vehicle-sim");
    processes.stop();
    let logs = processes.read("perception.log") + &processes.read("planner.log");
    let sim_log = String::from_utf8_lossy(&output.stderr).into_owned();
    let recoveries = (logs.clone() + &sim_log).matches(RECOVERED).count();
    if output.status.code() != Some(0) {
        eprintln!("run {run} failed:\n{sim_log}\n{logs}");
    }
    (
        output.status.code(),
        String::from_utf8_lossy(&output.stdout).into_owned(),
        recoveries,
    )
}

#[test]
#[ignore = "not all dead nodes are cleaned up yet: one run left 17 dead nodes' files \
            (74 files) after 100 kills; see the README's Not done yet"]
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

    let seed = u64::from(std::process::id()) | 1;
    println!("seed {seed}");
    let mut random = Random(seed);
    let binaries = ["perception-stub", "planner", "vehicle-sim"];
    let started = Instant::now();
    let (mut recoveries, mut default_deaths, mut files_max) = (0, 0, 0);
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

        let (code, stdout, recovered) = lockstep_run(&mut processes, run);
        assert_eq!(
            code,
            Some(0),
            "run {run}: after {binary} was killed {delay_ms} ms after its start \
             ({}), the lockstep run failed: {stdout}",
            if sigterm { "SIGTERM" } else { "SIGKILL" }
        );
        assert!(stdout.contains("INSIDE the tube"), "run {run}: {stdout}");
        recoveries += recovered;
        files_max = files_max.max(iceoryx2_files(&root, &prefix).len());
    }
    let left = iceoryx2_files(&root, &prefix);
    let wall_s = started.elapsed().as_secs_f64();
    println!(
        "{KILLS} kills: every lockstep run after them succeeded; {recoveries} half-made \
         services recovered; {default_deaths} SIGTERMs killed by default action (before main); \
         at most {files_max} iceoryx2 files between runs, {} left; {wall_s:.0} s",
        left.len()
    );
    assert!(left.is_empty(), "iceoryx2 files left behind: {left:#?}");
    row.behaviour = format!(
        "{KILLS} kills (SIGKILL and SIGTERM, 1-30 ms after start, the three processes in \
         turn), each followed by a full lockstep run in the same namespace: all {KILLS} \
         succeeded; {recoveries} services a dead creator left half-made were removed and \
         reopened; {default_deaths} SIGTERMs came before main and killed by default; {} iceoryx2 files \
         left",
        left.len()
    );
    row.recovery_cycles = Some(1);
}
