//! One publisher per topic: with a closed loop running, a second planner
//! (configured differently), a second perception-stub and a second sim in
//! the same namespace each exit at start, naming the topic and the process
//! that holds it; the running loop does not notice.

use std::process::Stdio;
use std::time::{Duration, Instant};

use cis_core::wire::StateMsg;
use cis_tests::fault::FaultRow;
use cis_tests::Processes;
use cis_transport::{services, Receiver};
use iceoryx2::prelude::*;

/// Waits (event-woken, bounded) for the first state of the running sim.
fn first_state(states: &Receiver<StateMsg>, timeout: Duration) -> Option<StateMsg> {
    let waitset = WaitSetBuilder::new().create::<ipc::Service>().unwrap();
    let _guard = waitset.attach_notification(states.listener()).unwrap();
    let deadline = Instant::now() + timeout;
    while Instant::now() < deadline {
        if let Some(state) = states.latest().unwrap() {
            return Some(state);
        }
        waitset
            .wait_and_process_once_with_timeout(
                |_| CallbackProgression::Continue,
                deadline.saturating_duration_since(Instant::now()),
            )
            .unwrap();
    }
    None
}

#[test]
fn a_second_publisher_of_any_topic_is_refused_at_start() {
    let mut row = FaultRow::new("second planner / sim / perception-stub in one namespace");
    let mut processes = Processes::new("second");
    processes.spawn("perception", processes.command("perception-stub"));
    let mut command = processes.command("planner");
    command.args(["--lockstep", "--audit", "audit.jsonl"]);
    processes.spawn("planner", command);
    let _namespace = cis_tests::namespace_lock(&processes.namespace);
    let node = cis_transport::create_node("second-publisher-test").unwrap();
    let states: Receiver<StateMsg> = Receiver::new(&node, services::STATE).unwrap();
    // Paced: the first loop is still running while the second processes try.
    let sim = processes
        .command("vehicle-sim")
        .args([
            "--lockstep",
            "--paced",
            "--run",
            "3",
            "--out",
            "trajectory.json",
        ])
        .args(["--wait-for", "planner,perception-stub"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start vehicle-sim");
    first_state(&states, Duration::from_secs(20)).expect("the first sim runs");

    let pid = |name: &str| processes.pid(name).expect("running");
    let namespace = processes.namespace.clone();
    let seconds = [
        (
            "planner",
            vec![
                "--lockstep",
                "--four-wheel",
                "--audit",
                "second-audit.jsonl",
            ],
            services::COMMAND,
            format!("planner@{namespace} (pid {})", pid("planner")),
        ),
        (
            "perception-stub",
            vec![],
            services::TUBE,
            format!("perception-stub@{namespace} (pid {})", pid("perception")),
        ),
        (
            "vehicle-sim",
            vec!["--lockstep", "--run", "1", "--out", "second.json"],
            services::STATE,
            format!("vehicle-sim@{namespace} (pid {})", sim.id()),
        ),
    ];
    let mut slowest = Duration::ZERO;
    for (binary, args, topic, holder) in &seconds {
        let started = Instant::now();
        let output = processes
            .command(binary)
            .args(args)
            .output()
            .expect("run the second process");
        slowest = slowest.max(started.elapsed());
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(2), "{binary}: {stderr}");
        let line = stderr
            .lines()
            .find(|l| l.starts_with(&format!("{binary}:")))
            .unwrap_or_else(|| panic!("{binary} says why: {stderr}"));
        assert!(
            line.contains(&format!("{topic} already has its one publisher, {holder}")),
            "{line}"
        );
    }
    assert!(
        processes.read("second-audit.jsonl").is_empty(),
        "the refused planner wrote no audit"
    );

    let output = sim.wait_with_output().expect("the first sim ends");
    processes.stop();
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert_eq!(output.status.code(), Some(0), "the first loop: {stdout}");
    let report: serde_json::Value =
        serde_json::from_str(&processes.read("trajectory.json")).unwrap();
    let sources = &report["command_sources"];
    assert_eq!(sources["local_applied"], 30, "{sources}");
    assert_eq!(sources["remote_received"], 0, "{sources}");
    let audit = processes.audit("audit.jsonl");
    // Cycles 0 to 30: the run's last state starts a cycle too.
    assert_eq!(audit.len(), 31, "one planner planned every cycle");
    cis_tests::assert_only_verified_plans(&audit);
    row.behaviour = format!(
        "the second planner, perception-stub and sim each exit 2 within {} ms, naming the topic and the running process; the first loop stays inside the tube (peak {:.3} deg, 30 commands of one planner)",
        slowest.as_millis(),
        report["peak_slip_deg"].as_f64().unwrap_or(f64::NAN)
    );
}
