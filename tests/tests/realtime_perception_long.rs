//! Real time: perception-stub killed -9 for 0.8 s, longer than the
//! planner's 500 ms tube-age bound. Once its last tube is too old the planner
//! commands the flagged fallback (never a plan on a stale tube); the
//! restarted process's first tube gets it back to verified plans within two
//! cycles.
//!
//! Alone in its test binary, so no other test competes for the two cores.

use std::time::Duration;

use cis_tests::fault::FaultRow;
use cis_tests::Processes;

#[test]
fn perception_gone_past_the_tube_age_bound_falls_back_then_recovers() {
    let mut row = FaultRow::new("kill -9 perception-stub for 0.8 s, real time");
    let mut processes = Processes::new("realtime-perception-long");
    processes.spawn_perception_and_planner(&["--audit", "audit.jsonl"]);
    let sim = processes
        .realtime_sim("5", "trajectory.json")
        .spawn()
        .expect("start vehicle-sim");

    // Fifteen verified plans (1.5 s, past the obstacle), then kill -9.
    processes.wait_for_plans("audit.jsonl", 15);
    processes.kill("perception");
    let killed_after = processes.audit("audit.jsonl").len();
    std::thread::sleep(Duration::from_millis(800));
    let restarted_after = processes.audit("audit.jsonl").len();
    processes.spawn("perception-restarted", processes.command("perception-stub"));

    let output = sim.wait_with_output().expect("sim finished");
    processes.stop();
    let stdout = String::from_utf8_lossy(&output.stdout);
    let audit = processes.audit("audit.jsonl");
    cis_tests::assert_only_verified_plans(&audit);

    // During the outage: plans on the last tube, then the flagged fallback
    // for a stale tube.
    let outage = &audit[killed_after..restarted_after];
    let stale = outage
        .iter()
        .filter(|l| l["decision"]["decision"] == "no_input")
        .count();
    assert!(
        stale > 0,
        "no stale-tube fallback in the outage: {outage:?}"
    );
    assert!(
        outage
            .iter()
            .filter(|l| l["decision"]["decision"] == "no_input")
            .all(|l| l["kind"] == "fallback"),
        "{outage:?}"
    );
    let log = processes.read("planner.log");
    assert!(log.contains("tube") && log.contains("ms old"), "{log}");

    // After the restart: verified plans again within two cycles.
    let after = &audit[restarted_after..];
    let first_plan = after
        .iter()
        .position(|l| l["kind"] == "plan")
        .expect("verified plans after the restart");
    row.behaviour = format!(
        "{} cycles planned on the last tube, then {stale} flagged fallbacks (brake request) once it was over 500 ms old, the age logged; the restarted process's tubes gave verified plans again; {}",
        outage.len() - stale,
        stdout.lines().next().unwrap_or_default().trim_start_matches("vehicle-sim: ")
    );
    row.recovery_cycles = Some(first_plan as u64 + 1);
    row.messages_lost = Some(0);
    assert!(
        first_plan < 2,
        "verified plans only {} cycles after the restart: {:?}",
        first_plan + 1,
        &after[..=first_plan]
    );
}
