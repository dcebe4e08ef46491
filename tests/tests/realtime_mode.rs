//! The real-time mode (`--rt-priority`, `--lock-memory`, `--cpus`) on the
//! real processes: a lockstep run with all three in it stays inside the
//! tube, and the kernel's own view of the planner shows SCHED_FIFO at the
//! asked priority, its memory locked and its CPU set. A bad value is
//! refused by name before the audit file is touched.

use std::process::Stdio;

use cis_tests::Processes;

/// Fields 40 (rt_priority) and 41 (policy) of /proc/<pid>/stat; the
/// command name (field 2) may hold spaces, so count from its ')'.
fn priority_and_policy(pid: u32) -> (u32, u32) {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).expect("stat");
    let after_name = &stat[stat.rfind(')').expect("comm") + 2..];
    let fields: Vec<&str> = after_name.split_whitespace().collect();
    // `after_name` starts at field 3.
    (
        fields[40 - 3].parse().unwrap(),
        fields[41 - 3].parse().unwrap(),
    )
}

fn status_field(pid: u32, name: &str) -> String {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).expect("status");
    status
        .lines()
        .find_map(|l| l.strip_prefix(name))
        .map(|v| v.trim_start_matches(':').trim().to_owned())
        .unwrap_or_default()
}

const SCHED_FIFO: u32 = 1;

#[test]
fn the_stack_runs_in_real_time_mode_and_the_kernel_shows_it() {
    let mut processes = Processes::new("rt-mode");
    let mut command = processes.command("perception-stub");
    command.args(["--rt-priority", "70", "--cpus", "0"]);
    processes.spawn("perception", command);
    let mut command = processes.command("planner");
    command.args([
        "--lockstep",
        "--audit",
        "audit.jsonl",
        "--rt-priority",
        "80",
        "--lock-memory",
        "--cpus",
        "0",
    ]);
    processes.spawn("planner", command);
    let output = processes
        .command("vehicle-sim")
        .args(["--lockstep", "--out", "trajectory.json", "--wait-for"])
        .args([
            "planner,perception-stub",
            "--rt-priority",
            "90",
            "--cpus",
            "0",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .output()
        .expect("run vehicle-sim");
    let sim_log = String::from_utf8_lossy(&output.stderr).into_owned();

    if !processes.running("planner") {
        // Only a kernel that refuses real-time scheduling stops it: then
        // the refusal names the flag and what it needs.
        let log = processes.read("planner.log");
        assert!(
            log.contains("--rt-priority 80: SCHED_FIFO refused") && log.contains("CAP_SYS_NICE"),
            "the planner stopped: {log}"
        );
        return;
    }
    let pid = processes.pid("planner").expect("planner pid");
    assert_eq!(priority_and_policy(pid), (80, SCHED_FIFO));
    assert_eq!(status_field(pid, "Cpus_allowed_list"), "0");
    let locked_kb: u64 = status_field(pid, "VmLck")
        .trim_end_matches("kB")
        .trim()
        .parse()
        .expect("VmLck");
    assert!(locked_kb > 0, "the planner's memory is locked");
    processes.stop();
    assert_eq!(output.status.code(), Some(0), "{sim_log}");
    assert!(
        String::from_utf8_lossy(&output.stdout).contains("INSIDE the tube"),
        "{sim_log}"
    );
}

#[test]
fn a_bad_real_time_value_is_refused_by_name_and_keeps_the_audit() {
    let processes = Processes::new("rt-bad");
    std::fs::write(processes.dir.join("audit.jsonl"), "{\"kept\":true}\n").unwrap();
    let output = processes
        .command("planner")
        .args(["--lockstep", "--audit", "audit.jsonl", "--rt-priority", "0"])
        .output()
        .expect("run planner");
    assert_eq!(output.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        stderr.contains("--rt-priority 0: must be in [1, 99]"),
        "{stderr}"
    );
    assert_eq!(processes.read("audit.jsonl"), "{\"kept\":true}\n");

    let output = processes
        .command("vehicle-sim")
        .args(["--cpus", "4096"])
        .output()
        .expect("run vehicle-sim");
    assert_eq!(output.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        stderr.contains("--cpus 4096: this machine has CPUs 0 to"),
        "{stderr}"
    );
}
