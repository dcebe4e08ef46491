//! Real time: kill -9 of vehicle-sim mid-manoeuvre, then a new sim run. The
//! planner sees a new state publisher, drops the old run's plans, and is
//! back to verified plans within two cycles of the new run's start.
//!
//! Alone in its test binary, so no other test competes for the two cores.

use std::time::Duration;

use cis_tests::fault::FaultRow;
use cis_tests::Processes;

#[test]
fn sim_killed_in_real_time_the_new_run_gets_verified_plans() {
    let mut row = FaultRow::new("kill -9 vehicle-sim, real time");
    let mut processes = Processes::new("realtime-sim");
    processes.spawn_perception_and_planner(&["--audit", "audit.jsonl"]);
    let mut first = processes
        .realtime_sim("3", "first.json")
        .spawn()
        .expect("start vehicle-sim");

    // Eight verified plans into the manoeuvre, then kill -9.
    processes.wait_for_plans("audit.jsonl", 8);
    first.kill().expect("kill -9 the sim");
    first.wait().expect("reap the sim");
    let killed_after = processes.audit("audit.jsonl").len();
    std::thread::sleep(Duration::from_millis(300));

    let output = processes
        .realtime_sim("3", "second.json")
        .output()
        .expect("run the second vehicle-sim");
    processes.stop();
    let stdout = String::from_utf8_lossy(&output.stdout);
    let audit = processes.audit("audit.jsonl");
    // The new run's cycles: from the first line at cycle 0 after the kill.
    let start = killed_after
        + audit[killed_after..]
            .iter()
            .position(|l| l["cycle"] == 0)
            .expect("the planner answered the new run's cycle 0");
    let second = &audit[start..];
    let triggered: Vec<&serde_json::Value> =
        second.iter().filter(|l| l["kind"] != "cruise").collect();
    let first_plan = triggered
        .iter()
        .position(|l| l["kind"] == "plan")
        .expect("verified plans in the new run");
    cis_tests::assert_only_verified_plans(second);
    assert!(
        output.status.success() && stdout.contains("INSIDE the tube"),
        "second run: {stdout}\n{}",
        String::from_utf8_lossy(&output.stderr)
    );
    row.behaviour = format!(
        "planner took the new state publisher's sequence from 0 and answered the new run from its cycle 0 (a cold plan); second run: {}",
        stdout.lines().next().unwrap_or_default().trim_start_matches("vehicle-sim: ")
    );
    row.recovery_cycles = Some(first_plan as u64 + 1);
    row.messages_lost = Some(0);
    assert!(
        first_plan < 2,
        "verified plans only at the new run's cycle {}: {:?}",
        first_plan + 1,
        &triggered[..=first_plan]
    );
}
