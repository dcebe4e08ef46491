//! Garbage, truncated and wrong-version bytes on the planner's input topics
//! are rejected and counted; the planner keeps going and answers the next
//! valid state.

use std::time::{Duration, Instant};

use cis_core::road::{generate, RoadSpec};
use cis_core::wire::{
    self, AuditRecord, CommandKind, CommandMsg, PlanMsg, PlanStatus, StateMsg, TubeMsg,
};
use cis_core::VehicleParams;
use cis_tests::Processes;
use cis_transport::{services, Receiver, Sender};
use iceoryx2::prelude::*;

/// Waits (event-woken, bounded) for a message on `receiver` that `wanted` accepts.
fn wait_until<M: wire::WireMessage>(
    receiver: &Receiver<M>,
    timeout: Duration,
    wanted: impl Fn(&M) -> bool,
) -> Option<M> {
    let deadline = Instant::now() + timeout;
    while Instant::now() < deadline {
        let left = deadline.saturating_duration_since(Instant::now());
        match wait_for(receiver, left) {
            Some(m) if wanted(&m) => return Some(m),
            Some(_) => continue,
            None => return None,
        }
    }
    None
}

/// Waits (event-woken, bounded) for the first message on `receiver`.
fn wait_for<M: wire::WireMessage>(receiver: &Receiver<M>, timeout: Duration) -> Option<M> {
    let waitset = WaitSetBuilder::new().create::<ipc::Service>().unwrap();
    let _guard = waitset.attach_notification(receiver.listener()).unwrap();
    let deadline = Instant::now() + timeout;
    while Instant::now() < deadline {
        if let Some(m) = receiver.latest().unwrap() {
            return Some(m);
        }
        waitset
            .wait_and_process_once_with_timeout(
                |_| CallbackProgression::Continue,
                deadline - Instant::now(),
            )
            .unwrap();
    }
    None
}

#[test]
fn planner_rejects_bad_bytes_and_keeps_planning() {
    let mut row = cis_tests::fault::FaultRow::new("garbage, truncated, wrong-version bytes");
    let mut processes = Processes::new("badbytes");
    let mut command = processes.command("planner");
    command.args(["--lockstep", "--audit", "audit.jsonl"]);
    processes.spawn("planner", command);
    let _namespace = cis_tests::namespace_lock(&processes.namespace);

    let node = cis_transport::create_node("bad-bytes-test").unwrap();
    let mut states: Sender<StateMsg> = Sender::new(&node, services::STATE, 77).unwrap();
    let mut tubes: Sender<TubeMsg> = Sender::new(&node, services::TUBE, 78).unwrap();
    let commands: Receiver<CommandMsg> = Receiver::new(&node, services::COMMAND).unwrap();
    let audits: Receiver<AuditRecord> = Receiver::new(&node, services::AUDIT).unwrap();
    // Give the planner time to open its ports (it is event-driven: nothing is lost after that).
    std::thread::sleep(Duration::from_millis(700));

    let scenario = generate(&RoadSpec::default(), &VehicleParams::default()).unwrap();
    let state = StateMsg {
        header: states.next_header(),
        sim_time_ns: 0,
        state: scenario.initial_state,
        cycle_start: true,
        cycle: 0,
        applied_command: None,
        command_stale: false,
        clamped_commands: 0,
        command_latency_ns: None,
    };
    let good = wire::encode(&state);
    let mut wrong_version = state;
    wrong_version.header.version += 1;
    states.send_raw(&[0xde, 0xad, 0xbe, 0xef]).unwrap();
    states.send_raw(&good[..good.len() / 2]).unwrap();
    states.send_raw(&wire::encode(&wrong_version)).unwrap();
    tubes.send_raw(&[0xff; 64]).unwrap();

    let tube = TubeMsg {
        header: tubes.next_header(),
        tube: scenario.tube.clone(),
        obstacle_present: true,
        cycle: 0,
        candidates: vec![cis_core::wire::CandidateTube {
            side: cis_core::wire::CandidateSide::Outside,
            tube: scenario.tube,
        }],
        obstacle: Some(cis_core::wire::ObstacleTrack::on_host_lane(
            &scenario.spec,
            55.0,
            0.0,
            0.0,
        )),
    };
    tubes.send(&tube).unwrap();
    states.send(&state).unwrap();

    let answer =
        wait_for(&commands, Duration::from_secs(20)).expect("the planner answered the valid state");
    assert_eq!(answer.cycle, 0);
    assert_eq!(answer.kind, CommandKind::Plan);
    assert_eq!(answer.source_state_sequence, state.header.sequence);
    let audit = wait_for(&audits, Duration::from_secs(5)).expect("an audit record");
    assert_eq!(audit.rejected_messages, 4, "{audit:?}");
    let log = processes.read("planner.log");
    assert!(
        log.contains("wire version"),
        "the version mismatch is named in the log:\n{log}"
    );

    // A state from the past and a repeated one (after an accepted state in
    // mid-cycle): dropped and counted; the next valid state (cycle 1) is
    // answered, and its audit carries the count. (Sequence 0 would be a
    // restart, not a reversal.)
    let mid = StateMsg {
        header: wire::Header {
            sequence: state.header.sequence + 2,
            ..state.header
        },
        cycle_start: false,
        sim_time_ns: 10_000_000,
        ..state
    };
    states.send(&mid).unwrap();
    let backwards = StateMsg {
        header: wire::Header {
            sequence: mid.header.sequence - 1,
            ..mid.header
        },
        ..mid
    };
    states.send(&backwards).unwrap();
    states.send(&mid).unwrap();
    let next = StateMsg {
        header: wire::Header {
            sequence: mid.header.sequence + 1,
            ..states.next_header()
        },
        cycle: 1,
        cycle_start: true,
        sim_time_ns: 100_000_000,
        state: answer_state(&state),
        ..state
    };
    // (Lockstep plans each cycle with that cycle's tube.)
    tubes
        .send(&TubeMsg {
            header: tubes.next_header(),
            cycle: 1,
            ..tube.clone()
        })
        .unwrap();
    states.send(&next).unwrap();
    let audit_1 = wait_until(&audits, Duration::from_secs(20), |a| a.cycle == 1)
        .expect("an audit record for cycle 1");
    assert_eq!(audit_1.dropped_stale_sequences, 2, "{audit_1:?}");
    assert_eq!(audit_1.kind, CommandKind::Plan, "{audit_1:?}");
    row.behaviour = format!(
        "{} malformed messages rejected with typed errors (versions named), counted in the audit; a repeated and a backwards state dropped ({} counted in the audit); every valid state got a verified plan",
        audit.rejected_messages, audit_1.dropped_stale_sequences
    );
    row.recovery_cycles = Some(1);
    row.messages_lost = Some(0);
    processes.stop();
}

/// Before any obstacle is known, missing or stale perception holds the
/// lane without braking (the sim brakes on every brake request, and a
/// perception outage while cruising must not stop the car); once a tube
/// with the obstacle has come, the same fallback brakes.
#[test]
fn missing_perception_while_cruising_holds_the_lane_without_braking() {
    let mut processes = Processes::new("nobrake");
    let mut command = processes.command("planner");
    command.args(["--max-tube-age", "250"]);
    processes.spawn("planner", command);
    let _namespace = cis_tests::namespace_lock(&processes.namespace);
    let node = cis_transport::create_node("no-brake-test").unwrap();
    let mut states: Sender<StateMsg> = Sender::new(&node, services::STATE, 85).unwrap();
    let mut tubes: Sender<TubeMsg> = Sender::new(&node, services::TUBE, 86).unwrap();
    let commands: Receiver<CommandMsg> = Receiver::new(&node, services::COMMAND).unwrap();
    std::thread::sleep(Duration::from_millis(700));

    let scenario = generate(&RoadSpec::default(), &VehicleParams::default()).unwrap();
    let mut send_state = |cycle: u64| {
        let state = StateMsg {
            header: states.next_header(),
            sim_time_ns: cycle * 100_000_000,
            state: scenario.initial_state,
            cycle_start: true,
            cycle,
            applied_command: None,
            command_stale: false,
            clamped_commands: 0,
            command_latency_ns: None,
        };
        states.send(&state).unwrap();
        wait_until(&commands, Duration::from_secs(10), |c| c.cycle >= cycle).expect("an answer")
    };
    // No tube yet.
    let answer = send_state(0);
    assert_eq!(answer.kind, CommandKind::Fallback);
    assert!(!answer.brake_request, "{answer:?}");
    // A stale tube of the plain road: still no obstacle known.
    let mut header = tubes.next_header();
    header.stamp_ns -= 1_000_000_000;
    let plain = TubeMsg {
        header,
        tube: scenario.tube.clone(),
        obstacle_present: false,
        cycle: 0,
        candidates: Vec::new(),
        obstacle: None,
    };
    tubes.send(&plain).unwrap();
    std::thread::sleep(Duration::from_millis(100));
    let answer = send_state(1);
    assert_eq!(answer.kind, CommandKind::Fallback);
    assert!(!answer.brake_request, "{answer:?}");
    // A stale tube that shows the obstacle: the fallback brakes.
    let mut header = tubes.next_header();
    header.stamp_ns -= 1_000_000_000;
    tubes
        .send(&TubeMsg {
            header,
            obstacle_present: true,
            candidates: vec![cis_core::wire::CandidateTube {
                side: cis_core::wire::CandidateSide::Outside,
                tube: scenario.tube.clone(),
            }],
            obstacle: Some(cis_core::wire::ObstacleTrack::on_host_lane(
                &scenario.spec,
                55.0,
                0.0,
                0.0,
            )),
            ..plain
        })
        .unwrap();
    std::thread::sleep(Duration::from_millis(100));
    let answer = send_state(2);
    assert_eq!(answer.kind, CommandKind::Fallback);
    assert!(answer.brake_request, "{answer:?}");
    processes.stop();
}

#[test]
fn a_stale_state_gives_the_flagged_fallback() {
    let mut row = cis_tests::fault::FaultRow::new("stale state (1 s old)");
    let mut processes = Processes::new("stalestate");
    let mut command = processes.command("planner");
    // Real-time planner (no lockstep): the state-age bound applies.
    command.args(["--max-state-age", "250", "--audit", "audit.jsonl"]);
    processes.spawn("planner", command);
    let _namespace = cis_tests::namespace_lock(&processes.namespace);
    let node = cis_transport::create_node("stale-state-test").unwrap();
    let mut states: Sender<StateMsg> = Sender::new(&node, services::STATE, 81).unwrap();
    let mut tubes: Sender<TubeMsg> = Sender::new(&node, services::TUBE, 82).unwrap();
    let commands: Receiver<CommandMsg> = Receiver::new(&node, services::COMMAND).unwrap();
    std::thread::sleep(Duration::from_millis(700));

    let scenario = generate(&RoadSpec::default(), &VehicleParams::default()).unwrap();
    tubes
        .send(&TubeMsg {
            header: tubes.next_header(),
            tube: scenario.tube.clone(),
            obstacle_present: true,
            cycle: 0,
            candidates: vec![cis_core::wire::CandidateTube {
                side: cis_core::wire::CandidateSide::Outside,
                tube: scenario.tube,
            }],
            obstacle: Some(cis_core::wire::ObstacleTrack::on_host_lane(
                &scenario.spec,
                55.0,
                0.0,
                0.0,
            )),
        })
        .unwrap();
    let mut header = states.next_header();
    header.stamp_ns -= 1_000_000_000; // taken a second ago
    let state = StateMsg {
        header,
        sim_time_ns: 0,
        state: scenario.initial_state,
        cycle_start: true,
        cycle: 0,
        applied_command: None,
        command_stale: false,
        clamped_commands: 0,
        command_latency_ns: None,
    };
    states.send(&state).unwrap();
    let answer = wait_for(&commands, Duration::from_secs(10)).expect("an answer");
    assert_eq!(answer.kind, CommandKind::Fallback);
    assert!(answer.brake_request);
    assert_eq!(answer.steering_rates_rad_s, [0.0, 0.0]);
    processes.stop();
    let log = processes.read("planner.log");
    assert!(
        log.contains("stale or missing input") && log.contains("ms old"),
        "the reason is logged:\n{log}"
    );
    row.behaviour =
        "flagged fallback (brake request, steering held), the state's age logged".into();
    row.recovery_cycles = Some(1);
}

/// Where the seed plan takes the car in one interval: a state the planner can
/// plan from at cycle 1 (the sim's own state there).
fn answer_state(state: &StateMsg) -> cis_core::StateVector {
    let params = VehicleParams::default();
    (0..10).fold(state.state, |x, _| {
        cis_core::rk4::step(&params, &x, &[0.0, 0.0], 0.01)
    })
}

#[test]
fn a_stale_tube_gives_the_flagged_fallback() {
    let mut row = cis_tests::fault::FaultRow::new("stale tube (1 s old)");
    let mut processes = Processes::new("staletube");
    let mut command = processes.command("planner");
    // Real-time planner (no lockstep): the tube-age bound applies.
    command.args(["--max-tube-age", "250", "--audit", "audit.jsonl"]);
    processes.spawn("planner", command);
    let _namespace = cis_tests::namespace_lock(&processes.namespace);
    let node = cis_transport::create_node("stale-tube-test").unwrap();
    let mut states: Sender<StateMsg> = Sender::new(&node, services::STATE, 83).unwrap();
    let mut tubes: Sender<TubeMsg> = Sender::new(&node, services::TUBE, 84).unwrap();
    let commands: Receiver<CommandMsg> = Receiver::new(&node, services::COMMAND).unwrap();
    std::thread::sleep(Duration::from_millis(700));

    let scenario = generate(&RoadSpec::default(), &VehicleParams::default()).unwrap();
    let mut tube_header = tubes.next_header();
    tube_header.stamp_ns -= 1_000_000_000; // made a second ago
    tubes
        .send(&TubeMsg {
            header: tube_header,
            tube: scenario.tube.clone(),
            obstacle_present: true,
            cycle: 0,
            candidates: vec![cis_core::wire::CandidateTube {
                side: cis_core::wire::CandidateSide::Outside,
                tube: scenario.tube,
            }],
            obstacle: Some(cis_core::wire::ObstacleTrack::on_host_lane(
                &scenario.spec,
                55.0,
                0.0,
                0.0,
            )),
        })
        .unwrap();
    let state = StateMsg {
        header: states.next_header(),
        sim_time_ns: 0,
        state: scenario.initial_state,
        cycle_start: true,
        cycle: 0,
        applied_command: None,
        command_stale: false,
        clamped_commands: 0,
        command_latency_ns: None,
    };
    states.send(&state).unwrap();
    let answer = wait_for(&commands, Duration::from_secs(10)).expect("an answer");
    assert_eq!(answer.kind, CommandKind::Fallback);
    assert!(answer.brake_request);
    processes.stop();
    let log = processes.read("planner.log");
    assert!(
        log.contains("stale or missing input") && log.contains("tube") && log.contains("ms old"),
        "the reason is logged:\n{log}"
    );
    row.behaviour = "flagged fallback (brake request), the tube's age logged".into();
    row.recovery_cycles = Some(1);
}

#[test]
fn the_sim_rejects_bad_command_bytes_and_applies_the_valid_ones() {
    let mut row = cis_tests::fault::FaultRow::new("garbage bytes on the command topic (sim)");
    let mut processes = Processes::new("badcommands");
    let sim = processes
        .command("vehicle-sim")
        .args(["--lockstep", "--run", "0.2", "--out", "trajectory.json"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("start vehicle-sim");
    let _namespace = cis_tests::namespace_lock(&processes.namespace);
    let node = cis_transport::create_node("bad-commands-test").unwrap();
    let mut commands: Sender<CommandMsg> = Sender::new(&node, services::COMMAND, 85).unwrap();
    let states: Receiver<StateMsg> = Receiver::new(&node, services::STATE).unwrap();

    // Play the planner for two lockstep cycles, garbage first each time.
    for cycle in 0..2 {
        let state = wait_until(&states, Duration::from_secs(20), |s| {
            s.cycle == cycle && s.cycle_start
        })
        .expect("the sim's cycle-start state");
        let good = CommandMsg {
            header: commands.next_header(),
            source_state_sequence: state.header.sequence,
            source_state_stamp_ns: state.header.stamp_ns,
            cycle,
            kind: CommandKind::Plan,
            steering_rates_rad_s: [0.01, 0.0],
            brake_request: false,
        };
        let bytes = wire::encode(&good);
        let mut wrong_version = good;
        wrong_version.header.version += 1;
        commands.send_raw(&[0x13, 0x37]).unwrap();
        commands.send_raw(&bytes[..bytes.len() - 3]).unwrap();
        commands.send_raw(&wire::encode(&wrong_version)).unwrap();
        commands.send(&good).unwrap();
    }
    let output = sim.wait_with_output().expect("sim finished");
    processes.stop();
    let report: serde_json::Value =
        serde_json::from_str(&processes.read("trajectory.json")).expect("sim report");
    assert_eq!(report["rejected_messages"], 6, "{report}");
    assert_eq!(report["commands"]["plan"], 2, "{report}");
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("rejected a message"), "{stderr}");
    assert!(stderr.contains("wire version"), "{stderr}");
    row.behaviour = format!(
        "{} malformed commands rejected with typed errors (logged, counted in the sim's report); both valid commands applied",
        report["rejected_messages"]
    );
    row.recovery_cycles = Some(1);
    row.messages_lost = Some(0);
}

#[test]
fn the_bridge_forwards_only_valid_plans_and_audits() {
    let mut row =
        cis_tests::fault::FaultRow::new("garbage bytes on the plan and audit topics (bridge)");
    let mut processes = Processes::new("bridge-bad-bytes");
    let endpoint = format!("tcp/127.0.0.1:{}", 20_000 + std::process::id() % 20_000);
    let mut bridge = processes.command("bridge");
    bridge.args(["--listen", &endpoint, "--json-mirror"]);
    processes.spawn("bridge", bridge);
    let _namespace = cis_tests::namespace_lock(&processes.namespace);
    let monitor = processes
        .command("cis-monitor")
        .args([
            "--connect",
            &endpoint,
            "--raw-json-mirror",
            "--samples",
            "2",
        ])
        .args(["--give-up-after", "30"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("start cis-monitor");

    let node = cis_transport::create_node("bridge-bad-bytes-test").unwrap();
    let mut plans: Sender<PlanMsg> = Sender::new(&node, services::PLAN, 91).unwrap();
    let mut audits: Sender<AuditRecord> = Sender::new(&node, services::AUDIT, 92).unwrap();
    // Let the bridge open its ports and the monitor connect.
    std::thread::sleep(Duration::from_millis(2000));

    let plan = PlanMsg {
        header: plans.next_header(),
        source_state_sequence: 5,
        source_state_stamp_ns: 1,
        cycle: 7,
        kind: CommandKind::Plan,
        controls_rad_s: vec![[0.1, 0.0]; 30],
        states: vec![
            generate(&RoadSpec::default(), &VehicleParams::default())
                .unwrap()
                .initial_state;
            301
        ],
        peak_slip_deg: 2.5,
        solve_status: PlanStatus::Converged,
        iterations: 12,
        solve_ns: 1,
        decision: cis_core::wire::DecisionRecord::cruise(),
    };
    let good_plan = wire::encode(&plan);
    let mut wrong_version = plan.clone();
    wrong_version.header.version += 1;
    plans.send_raw(&[0xde, 0xad, 0xbe, 0xef]).unwrap();
    plans.send_raw(&good_plan[..good_plan.len() / 2]).unwrap();
    plans.send_raw(&wire::encode(&wrong_version)).unwrap();
    audits.send_raw(&[0xff; 64]).unwrap();
    audits.send_raw(&[]).unwrap();
    plans.send(&plan).unwrap();
    let audit = AuditRecord {
        header: audits.next_header(),
        cycle: 7,
        state_sequence: 5,
        kind: CommandKind::Plan,
        solve_status: PlanStatus::Converged,
        iterations: 12,
        warm_started: Some(true),
        feasible: Some(true),
        take_ns: Some(1),
        build_ns: Some(2),
        solve_ns: Some(3),
        verify_ns: Some(4),
        publish_ns: Some(5),
        cycle_ns: 6,
        state_to_take_ns: 7,
        state_to_command_ns: 8,
        deadline_ns: Some(80_000_000),
        deadline_met: true,
        dropped_stale_sequences: 0,
        rejected_messages: 0,
        command_to_apply_ns: None,
        decision: cis_core::wire::DecisionRecord::cruise(),
        planned_ahead: 0,
        model_mu_front: 0.8,
        model_mu_rear: 0.8,
        model_yaw_inertia_kg_m2: 2500.0,
        model_actuator_lag_ms: 0.0,
    };
    audits.send(&audit).unwrap();

    let output = monitor.wait_with_output().expect("monitor finished");
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        output.status.success(),
        "monitor: {stdout}\n{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let samples: Vec<(&str, serde_json::Value)> = stdout
        .lines()
        .map(|line| {
            let mut parts = line.splitn(3, '\t');
            let key = parts.next().unwrap_or_default();
            let payload = parts.nth(1).unwrap_or_default();
            (
                key,
                serde_json::from_str(payload).unwrap_or_else(|e| panic!("{e}: {line}")),
            )
        })
        .collect();
    assert_eq!(samples.len(), 2, "{stdout}");
    assert!(
        samples.iter().all(|(_, value)| value["cycle"] == 7),
        "{stdout}"
    );
    assert!(
        samples.iter().any(|(key, _)| key.ends_with("json/plan")),
        "{stdout}"
    );
    assert!(
        samples.iter().any(|(key, _)| key.ends_with("json/audit")),
        "{stdout}"
    );
    // Nothing else arrives: the garbage never left the host.
    std::thread::sleep(Duration::from_millis(500));
    processes.stop();
    let log = processes.read("bridge.log");
    let rejected = log.matches("rejected a message").count();
    assert_eq!(rejected, 5, "the bridge logs each rejected message:\n{log}");
    assert!(
        log.contains("wire version"),
        "the version mismatch is named:\n{log}"
    );
    row.behaviour = format!(
        "{rejected} malformed plan and audit messages rejected by the bridge with typed errors (logged, versions named), none forwarded; the valid plan and audit reached the remote monitor"
    );
    row.recovery_cycles = Some(1);
    row.messages_lost = Some(0);
}
