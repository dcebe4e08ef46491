//! kill -9 of the planner mid-manoeuvre, then a restart: the lockstep sim
//! waits (re-sending the cycle's state), iceoryx2's dead-node cleanup frees
//! the dead planner's ports, and the new planner answers at once.

use std::process::Stdio;
use std::time::Duration;

use cis_tests::Processes;

#[test]
fn planner_killed_and_restarted_resumes_with_verified_plans() {
    let mut processes = Processes::new("restart");
    let mut command = processes.command("perception-stub");
    processes.spawn("perception", command);
    command = processes.command("planner");
    command.args(["--lockstep", "--audit", "audit-first.jsonl"]);
    processes.spawn("planner", command);
    let sim = processes
        .command("vehicle-sim")
        .args(["--lockstep", "--run", "3", "--out", "trajectory.json"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start vehicle-sim");

    // Let a few cycles pass, then kill -9 the planner.
    let first_log = processes.dir.join("audit-first.jsonl");
    let mut waited = 0;
    while std::fs::read_to_string(&first_log)
        .map(|t| t.lines().count())
        .unwrap_or(0)
        < 5
    {
        std::thread::sleep(Duration::from_millis(50));
        waited += 1;
        assert!(waited < 600, "the planner never got going");
    }
    processes.kill("planner");
    let cycles_before = std::fs::read_to_string(&first_log).unwrap().lines().count();
    std::thread::sleep(Duration::from_millis(500));

    let mut command = processes.command("planner");
    command.args(["--lockstep", "--audit", "audit-second.jsonl"]);
    processes.spawn("planner-restarted", command);
    let output = sim.wait_with_output().expect("sim finished");
    processes.stop();

    let stdout = String::from_utf8_lossy(&output.stdout);
    assert_eq!(output.status.code(), Some(0), "sim: {stdout}");
    let second: Vec<serde_json::Value> = processes
        .read("audit-second.jsonl")
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert!(!second.is_empty(), "the restarted planner planned nothing");
    // The first cycle the restarted planner handles is already a verified plan.
    assert_eq!(second[0]["kind"], "plan", "{}", second[0]);
    assert!(second.iter().all(|l| l["kind"] == "plan"));
    let first_cycle_after = second[0]["cycle"].as_u64().unwrap();
    assert!(
        first_cycle_after as usize >= cycles_before - 1,
        "restart resumed at cycle {first_cycle_after}"
    );
    assert!(stdout.contains("INSIDE the tube"), "{stdout}");
    // The restarted planner is a new publisher: the sim drops none of its commands.
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        !stderr.contains("dropped a repeated or backwards sequence"),
        "{stderr}"
    );
}
