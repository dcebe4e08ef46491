//! Real time: kill -9 of perception-stub mid-manoeuvre, restarted 0.2 s
//! later (inside the planner's 500 ms tube-age bound). The planner keeps
//! planning on the last tube it has (the tube is fixed to the road), accepts
//! the restarted process's tubes (a new publisher, sequence from 0), and the
//! car stays inside the tube.
//!
//! Alone in its test binary, so no other test competes for the two cores.

use std::time::Duration;

use cis_tests::fault::FaultRow;
use cis_tests::Processes;

#[test]
fn perception_killed_in_real_time_the_planner_keeps_the_last_tube() {
    let mut row = FaultRow::new("kill -9 perception-stub, real time");
    let mut processes = Processes::new("realtime-perception");
    processes.spawn_perception_and_planner(&["--audit", "audit.jsonl"]);
    let sim = processes
        .realtime_sim("5", "trajectory.json")
        .spawn()
        .expect("start vehicle-sim");

    // Ten verified plans (1 s) into the manoeuvre, then kill -9.
    processes.wait_for_plans("audit.jsonl", 10);
    processes.kill("perception");
    let killed_after = processes.audit("audit.jsonl").len();
    // 0.2 s: with up to a cycle before the kill and the restart's own start-up,
    // the last tube is then still inside the 500 ms age bound (0.3 s was not,
    // once in a full-suite run).
    std::thread::sleep(Duration::from_millis(200));
    processes.spawn("perception-restarted", processes.command("perception-stub"));

    let output = sim.wait_with_output().expect("sim finished");
    processes.stop();
    let stdout = String::from_utf8_lossy(&output.stdout);
    let audit = processes.audit("audit.jsonl");
    assert!(
        audit.len() > killed_after + 20,
        "the run went on after the kill: {} cycles, {killed_after} before it",
        audit.len()
    );
    // No cycle fell back for a stale or missing tube: the last tube served
    // through the outage, and the restarted process's tubes were accepted
    // (otherwise the tube would have aged past 500 ms within 5 cycles).
    let stale: Vec<&serde_json::Value> = audit
        .iter()
        .filter(|l| l["decision"]["decision"] == "no_input")
        .collect();
    assert!(stale.is_empty(), "stale-input fallbacks: {stale:?}");
    let after: Vec<&serde_json::Value> = audit[killed_after..].iter().collect();
    for line in &after {
        let kind = line["kind"].as_str().unwrap_or_default();
        assert!(["plan", "shifted"].contains(&kind), "{line}");
        if kind == "plan" {
            assert_eq!(line["feasible"], true, "{line}");
        }
    }
    let shifted = after.iter().filter(|l| l["kind"] == "shifted").count();
    assert!(
        output.status.success() && stdout.contains("INSIDE the tube"),
        "sim: {stdout}\n{}",
        String::from_utf8_lossy(&output.stderr)
    );
    row.behaviour = format!(
        "perception gone 0.2 s: the planner planned on its last tube (within the 500 ms age bound), no stale-input fallback; the restarted process's tubes accepted; {} cycles after the kill: {} verified plans, {shifted} on the previous plan shifted (deadline misses); {}",
        after.len(),
        after.len() - shifted,
        stdout.lines().next().unwrap_or_default().trim_start_matches("vehicle-sim: ")
    );
    row.recovery_cycles = Some(1);
    row.messages_lost = Some(0);
}
