//! kill -9 of the planner mid-manoeuvre, then a restart: the lockstep sim
//! waits (re-sending the cycle's state), iceoryx2's dead-node cleanup frees
//! the dead planner's ports, and the new planner answers at once.

use std::process::Stdio;
use std::time::Duration;

use cis_tests::fault::FaultRow;
use cis_tests::Processes;

#[test]
fn planner_killed_and_restarted_resumes_with_verified_plans() {
    let mut row = FaultRow::new("kill -9 planner, lockstep");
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
    row.behaviour = format!(
        "sim waited (re-sending its state); restarted planner planned cycles {first_cycle_after}..; car inside the tube"
    );
    row.recovery_cycles = Some(1);
    row.messages_lost = Some(0);
    // The restarted planner is a new publisher: the sim drops none of its commands.
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        !stderr.contains("dropped a repeated or backwards sequence"),
        "{stderr}"
    );
}

/// Waits until the audit file has at least `lines` lines.
fn wait_for_lines(path: &std::path::Path, lines: usize) {
    let mut waited = 0;
    while std::fs::read_to_string(path)
        .map(|t| t.lines().count())
        .unwrap_or(0)
        < lines
    {
        std::thread::sleep(Duration::from_millis(50));
        waited += 1;
        assert!(waited < 600, "the run never reached {lines} cycles");
    }
}

#[test]
fn sim_killed_and_restarted_starts_a_new_run_that_the_planner_follows() {
    let mut row = FaultRow::new("kill -9 vehicle-sim, lockstep");
    let mut processes = Processes::new("simrestart");
    processes.spawn_perception_and_planner(&["--lockstep", "--audit", "audit.jsonl"]);
    let mut command = processes.command("vehicle-sim");
    command.args(["--lockstep", "--run", "3", "--out", "first.json"]);
    processes.spawn("sim", command);
    let audit = processes.dir.join("audit.jsonl");
    wait_for_lines(&audit, 6);
    processes.kill("sim");
    let before = std::fs::read_to_string(&audit).unwrap().lines().count();

    let output = processes
        .command("vehicle-sim")
        .args(["--lockstep", "--run", "3", "--out", "second.json"])
        .stdout(Stdio::piped())
        .output()
        .expect("restart vehicle-sim");
    processes.stop();
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert_eq!(output.status.code(), Some(0), "{stdout}");
    assert!(stdout.contains("INSIDE the tube"), "{stdout}");
    // The planner followed the new run from its cycle 0 with verified plans.
    let lines: Vec<serde_json::Value> = processes
        .read("audit.jsonl")
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    // (A cycle of the old run may still finish after the kill.)
    assert!(
        lines.len() >= before + 31,
        "{} lines, {before} before the restart",
        lines.len()
    );
    let after = &lines[lines.len() - 31..];
    for (i, line) in after.iter().enumerate() {
        assert_eq!(
            line["cycle"], i as u64,
            "the new run's cycles from 0: {line}"
        );
    }
    assert!(after.iter().all(|l| l["kind"] == "plan"), "{after:?}");
    assert!(processes
        .read("planner.log")
        .contains("new state publisher"));
    row.behaviour = "planner saw a new state publisher, dropped the old run's plan and followed the new run from its cycle 0 with verified plans".into();
    row.recovery_cycles = Some(1);
}

#[test]
fn perception_killed_and_restarted_resumes_the_run() {
    let mut row = FaultRow::new("kill -9 perception-stub, lockstep");
    let mut processes = Processes::new("perceptionrestart");
    processes.spawn_perception_and_planner(&["--lockstep", "--audit", "audit.jsonl"]);
    let sim = processes
        .command("vehicle-sim")
        .args(["--lockstep", "--run", "3", "--out", "trajectory.json"])
        .stdout(Stdio::piped())
        .spawn()
        .expect("start vehicle-sim");
    wait_for_lines(&processes.dir.join("audit.jsonl"), 6);
    processes.kill("perception");
    std::thread::sleep(Duration::from_millis(500));
    processes.spawn("perception-restarted", processes.command("perception-stub"));
    let output = sim.wait_with_output().expect("sim finished");
    processes.stop();
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert_eq!(output.status.code(), Some(0), "{stdout}");
    let lines: Vec<serde_json::Value> = processes
        .read("audit.jsonl")
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 31);
    assert!(
        lines.iter().all(|l| l["kind"] == "plan"),
        "every cycle, before and after the restart, is a verified plan"
    );
    row.behaviour =
        "the lockstep planner waited for the cycle's tube; all 31 cycles verified plans".into();
    row.recovery_cycles = Some(1);
    row.messages_lost = Some(0);
}
