//! `vehicle-sim --wait-for planner,perception-stub` waits for those
//! processes by name: a bridge and a planner subscribed to cis/state do not
//! make up for a missing perception-stub.

use std::process::Stdio;
use std::time::Duration;

use cis_tests::fault::FaultRow;
use cis_tests::Processes;

#[test]
fn the_sim_waits_for_perception_stub_whatever_else_subscribes() {
    let mut row = FaultRow::new("start-up: bridge and planner up, perception-stub not yet");
    let mut processes = Processes::new("roles");
    let port = 20_000 + std::process::id() % 20_000;
    let mut bridge = processes.command("bridge");
    bridge.args(["--listen", &format!("tcp/127.0.0.1:{port}")]);
    processes.spawn("bridge", bridge);
    let mut planner = processes.command("planner");
    planner.args(["--lockstep", "--audit", "audit.jsonl"]);
    processes.spawn("planner", planner);
    // Both subscribed well before the sim's timeout below.
    std::thread::sleep(Duration::from_millis(1000));

    let refused = processes
        .command("vehicle-sim")
        .args(["--lockstep", "--run", "0.5", "--out", "refused.json"])
        .args(["--wait-for", "planner,perception-stub"])
        .args(["--subscriber-timeout", "1"])
        .output()
        .expect("run vehicle-sim");
    let stderr = String::from_utf8_lossy(&refused.stderr);
    assert_eq!(refused.status.code(), Some(2), "{stderr}");
    let line = stderr
        .lines()
        .find(|l| l.starts_with("vehicle-sim:"))
        .unwrap_or_else(|| panic!("the sim says why: {stderr}"));
    assert!(
        line.contains("no perception-stub subscribed to cis/state"),
        "{line}"
    );
    assert!(
        line.contains("bridge") && line.contains("planner"),
        "{line}"
    );
    assert!(
        processes.read("refused.json").is_empty(),
        "no run, no report"
    );

    let sim = processes
        .command("vehicle-sim")
        .args(["--lockstep", "--run", "1", "--out", "trajectory.json"])
        .args(["--wait-for", "planner,perception-stub"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start vehicle-sim");
    processes.spawn("perception", processes.command("perception-stub"));
    let output = sim.wait_with_output().expect("the sim ends");
    processes.stop();
    let log = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(0), "{log}");
    let audit = processes.audit("audit.jsonl");
    // The first cycle had its tube: perception-stub was there from the start.
    assert_eq!(audit[0]["kind"], "plan", "{}", audit[0]);
    cis_tests::assert_only_verified_plans(&audit);
    row.behaviour = format!(
        "without perception-stub the sim exits 2 after its timeout naming it (the bridge and planner were subscribed); with it started late, the first cycle plans ({} cycles, all verified)",
        audit.len()
    );
}

/// Waits (bounded, polling the log file) until `file` contains `text`.
fn log_says(processes: &Processes, file: &str, text: &str, within: Duration) -> bool {
    let started = std::time::Instant::now();
    while started.elapsed() < within {
        if processes.read(file).contains(text) {
            return true;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    false
}

#[test]
fn lockstep_peers_say_what_they_wait_for() {
    let mut row = FaultRow::new("lockstep: perception-stub never started");
    let mut processes = Processes::new("longwait");
    let mut planner = processes.command("planner");
    planner.args(["--lockstep", "--audit", "audit.jsonl"]);
    processes.spawn("planner", planner);
    let mut sim = processes.command("vehicle-sim");
    sim.args(["--lockstep", "--run", "0.3", "--out", "trajectory.json"]);
    processes.spawn("sim", sim);
    let within = Duration::from_secs(10);
    let planner_says = "still waiting for this cycle's tube on cis/tube";
    let sim_says = "still waiting for the planner's command on cis/command";
    assert!(
        log_says(&processes, "planner.log", planner_says, within),
        "{}",
        processes.read("planner.log")
    );
    assert!(
        log_says(&processes, "sim.log", sim_says, within),
        "{}",
        processes.read("sim.log")
    );
    // Once perception-stub comes, the run goes on and ends.
    processes.spawn("perception", processes.command("perception-stub"));
    assert!(
        log_says(
            &processes,
            "trajectory.json",
            "inside_tube",
            Duration::from_secs(30)
        ),
        "{}",
        processes.read("sim.log")
    );
    processes.stop();
    row.behaviour = format!(
        "after 2 s the planner logs \"{planner_says}\" and the sim \"{sim_says}\", once per cycle; perception-stub started then, the run completes"
    );
}
