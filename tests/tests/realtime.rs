//! Real time (the sim paced by the wall clock, the planner's 80 ms
//! deadline): kill -9 of the planner mid-manoeuvre. The sim notices that
//! commands went stale (200 ms), holds the steering angles and flags it; the
//! restarted planner answers at once and gets back to verified plans.
//!
//! Alone in its test binary, so no other test competes for the two cores.

use std::time::Duration;

use cis_tests::fault::FaultRow;
use cis_tests::Processes;

#[test]
fn planner_killed_in_real_time_the_sim_holds_and_the_restart_recovers() {
    let mut row = FaultRow::new("kill -9 planner, real time");
    let mut processes = Processes::new("realtime");
    processes.spawn_perception_and_planner(&["--audit", "audit-first.jsonl"]);
    let sim = processes
        .realtime_sim("5", "trajectory.json")
        .spawn()
        .expect("start vehicle-sim");

    // Fifteen verified plans (1.5 s, past the obstacle) into the manoeuvre,
    // then kill -9. Earlier is beyond recovery: by the obstacle (0.35 s in)
    // 0.35 s of held steering leaves no plan inside the tube within 8 deg,
    // and at 1 s in a CI run's slower restart (0.4 s) did the same.
    processes.wait_for_plans("audit-first.jsonl", 15);
    processes.kill("planner");
    // Longer than the sim's 200 ms command timeout, short enough that the
    // held steering has not yet taken the car out of the tube.
    std::thread::sleep(Duration::from_millis(250));
    let mut command = processes.command("planner");
    command.args(["--audit", "audit-second.jsonl"]);
    processes.spawn("planner-restarted", command);

    let output = sim.wait_with_output().expect("sim finished");
    processes.stop();
    let stdout = String::from_utf8_lossy(&output.stdout);
    let stderr = String::from_utf8_lossy(&output.stderr);
    let report: serde_json::Value =
        serde_json::from_str(&processes.read("trajectory.json")).expect("sim report");

    // The sim noticed, held the steering, and said so.
    assert!(
        stderr.contains("commands are stale: holding the steering angles"),
        "{stderr}"
    );
    let held_s = report["stale_command_s"].as_f64().expect("stale_command_s");
    assert!(
        held_s >= 0.05,
        "held for {held_s} s; planner gone for > 0.25 s"
    );
    assert!(stderr.contains("commands resumed"), "{stderr}");
    let states_flagged = stdout.contains("steering held on stale commands");
    assert!(states_flagged, "{stdout}");

    // The restarted planner answers from its first cycle and is back to
    // verified plans within two. Without a plan to warm-start from it solves
    // cold: the SQP within the cycle (IPOPT would bridge the next cycle with
    // the flagged fallback and take two; see README, Real time).
    let second = processes.audit("audit-second.jsonl");
    let triggered: Vec<&serde_json::Value> =
        second.iter().filter(|l| l["kind"] != "cruise").collect();
    assert!(!triggered.is_empty(), "the restarted planner never planned");
    let first_plan = triggered
        .iter()
        .position(|l| l["kind"] == "plan")
        .expect("the restarted planner got back to verified plans");
    eprintln!(
        "real-time planner restart: verified plans again at its cycle {}; sim: {}",
        first_plan + 1,
        stdout.lines().next().unwrap_or_default()
    );
    let first = processes.audit("audit-first.jsonl");
    let last_answered = first.last().and_then(|l| l["cycle"].as_u64()).unwrap_or(0);
    let first_answered = second
        .first()
        .and_then(|l| l["cycle"].as_u64())
        .unwrap_or(0);
    row.behaviour = format!(
        "sim held the steering {held_s:.2} s (flagged in the state, logged); restarted planner cold-solved without a warm start (the SQP within the cycle; IPOPT bridges a cycle); {}",
        stdout.lines().next().unwrap_or_default().trim_start_matches("vehicle-sim: ")
    );
    row.recovery_cycles = Some(first_plan as u64 + 1);
    row.messages_lost = Some(first_answered.saturating_sub(last_answered + 1));
    assert!(
        first_plan < 2,
        "verified plans resumed only at the restarted planner's cycle {}: {:?}",
        first_plan + 1,
        &triggered[..=first_plan]
    );
    // Every command the restarted planner sent is a plan, a shifted plan or
    // the flagged fallback: never an unverified plan.
    cis_tests::assert_only_verified_plans(&second);
}
