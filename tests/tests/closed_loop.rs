//! The three processes over real iceoryx2 shared memory, closing the loop.

use cis_core::road::{generate, RoadSpec};
use cis_planner::{Planner, PlannerOptions, RobustOptions};
use cis_tests::closed_loop;

/// The open-loop plan with the planner process's default (robust) options.
fn open_loop_peak_deg() -> f64 {
    let options = PlannerOptions {
        robust: RobustOptions::CLOSED_LOOP,
        ..PlannerOptions::default()
    };
    let scenario = generate(&RoadSpec::default(), &options.params).unwrap();
    let mut planner = Planner::new(options).unwrap();
    planner
        .solve(&scenario.initial_state, &scenario.tube, None)
        .unwrap()
        .peak_slip_deg
}

#[test]
fn lockstep_seed_loop_changes_lanes_inside_the_tube() {
    let run = closed_loop(
        "lockstep",
        &[],
        &["--lockstep"],
        &["--lockstep", "--run", "3"],
    );
    assert_eq!(
        run.sim_exit,
        Some(0),
        "sim: {}\nplanner log: {}",
        run.sim_stdout,
        run.processes.read("planner.log")
    );
    // The verifier judged the actual trajectory inside the tube.
    assert_eq!(run.trajectory["inside_tube"], true, "{}", run.sim_stdout);
    assert_eq!(run.trajectory["trajectory"].as_array().unwrap().len(), 301);
    let actual_peak = run.trajectory["peak_slip_deg"].as_f64().unwrap();
    let planned_peak = open_loop_peak_deg();
    assert!(
        (actual_peak - planned_peak).abs() <= 0.1,
        "closed loop {actual_peak:.3} vs open loop {planned_peak:.3}"
    );
    // At 3 s the car is in the target lane (radius 501.85 to 505.55 m). It
    // need not be on its centre: each re-plan ends 3 s later, and until then
    // the minimum-slip path may use the whole tube.
    let last = run.trajectory["trajectory"]
        .as_array()
        .unwrap()
        .last()
        .unwrap()
        .clone();
    let (x, y) = (last[1].as_f64().unwrap(), last[2].as_f64().unwrap());
    let radius = x.hypot(y + 500.0);
    assert!(
        (501.85..505.55).contains(&radius),
        "ends at radius {radius:.2} m"
    );

    // One complete audit line per cycle: 0.0 s .. 3.0 s is 31 cycle starts.
    assert_eq!(run.audit.len(), 31, "audit lines");
    for (i, line) in run.audit.iter().enumerate() {
        assert_eq!(line["cycle"], i as u64);
        for key in [
            "take_ns",
            "build_ns",
            "solve_ns",
            "verify_ns",
            "publish_ns",
            "cycle_ns",
            "state_to_take_ns",
            "state_to_command_ns",
        ] {
            assert!(
                line[key].as_u64().is_some(),
                "cycle {i} lacks {key}: {line}"
            );
        }
        assert_eq!(line["kind"], "plan", "cycle {i}: {line}");
        assert_eq!(line["deadline_met"], true);
    }
    // Stopped by SIGTERM: no iceoryx2 node of the run is left, alive or dead.
    let left = cis_transport::list_nodes(&run.processes.namespace).unwrap();
    assert!(left.is_empty(), "nodes left behind: {left:?}");
}

#[test]
fn ctrl_c_stops_every_process_and_leaves_no_node_behind() {
    use cis_tests::Processes;
    let mut processes = Processes::new("sigint");
    for (name, args) in [
        ("perception", vec![]),
        ("planner", vec!["--audit", "audit.jsonl"]),
        ("sim", vec!["--run", "60"]),
    ] {
        let binary = match name {
            "perception" => "perception-stub",
            "planner" => "planner",
            _ => "vehicle-sim",
        };
        let mut command = processes.command(binary);
        command.args(args);
        processes.spawn(name, command);
    }
    // Let them run into the loop, then interrupt all of them as Ctrl-C would.
    std::thread::sleep(std::time::Duration::from_millis(1500));
    let running = cis_transport::list_nodes(&processes.namespace).unwrap();
    assert_eq!(
        running.iter().filter(|(_, alive)| *alive).count(),
        3,
        "running nodes: {running:?}"
    );
    let codes = processes.interrupt();
    let alive = cis_transport::list_nodes(&processes.namespace).unwrap();
    assert!(alive.is_empty(), "nodes left behind: {alive:?}");
    for (name, code) in codes {
        // The sim reports an unfinished run (1 = not inside/not judged); no crash.
        assert!(
            matches!(code, Some(0) | Some(1)),
            "{name} exited with {code:?}: {}",
            processes.read(&format!("{name}.log"))
        );
    }
}

#[test]
fn plant_with_ten_percent_less_friction() {
    // The planner at its defaults (robust planning: back-off, estimated
    // grip); with --robust off this plant leaves the tube (README).
    let run = closed_loop(
        "mismatch",
        &[],
        &["--lockstep"],
        &["--lockstep", "--run", "3", "--mu", "0.72"],
    );
    let inside = run.trajectory["inside_tube"]
        .as_bool()
        .expect("the sim judged the run");
    println!("mu 0.72 in the plant, 0.8 in the planner: inside tube = {inside}, actual peak slip {:.3} deg", run.trajectory["peak_slip_deg"].as_f64().unwrap());
    assert!(
        inside,
        "the robust planner keeps the car inside: {}",
        run.sim_stdout
    );
    assert_eq!(run.sim_exit, Some(0));
    assert_eq!(run.audit.len(), 31, "one audit line per cycle");
    for line in &run.audit {
        assert!(
            ["plan", "shifted", "fallback", "recovery"].contains(&line["kind"].as_str().unwrap()),
            "{line}"
        );
    }
    // The estimator found the plant's grip (the audit logs the model planned with).
    let last = run.audit.last().unwrap();
    let mu = last["model_mu_front"]
        .as_f64()
        .expect("the audit logs the model");
    assert!((mu - 0.72).abs() < 0.03, "estimated {mu}, plant 0.72");
}

#[test]
fn the_manoeuvre_starts_when_the_obstacle_appears() {
    let run = closed_loop(
        "late",
        &["--obstacle-appears", "0.5"],
        &["--lockstep"],
        &["--lockstep", "--run", "3.5"],
    );
    assert_starts_at_the_appearance(&run);
}

/// perception-stub and the sim at the same speed, not the seed's: the late
/// obstacle appears 40 m ahead of the car at that speed (at 55 m braking
/// alone would do at 25 m/s), and the change stays inside the tube.
#[test]
fn at_25_m_s_the_manoeuvre_starts_when_the_obstacle_appears() {
    let run = closed_loop(
        "speed-25",
        &[
            "--speed",
            "25",
            "--obstacle",
            "40",
            "--obstacle-appears",
            "0.5",
        ],
        &["--lockstep"],
        &["--lockstep", "--run", "3.5", "--speed", "25"],
    );
    assert_starts_at_the_appearance(&run);
    assert_eq!(run.trajectory["inside_tube"], true, "{}", run.sim_stdout);
    let first = &run.trajectory["trajectory"][0];
    assert_eq!(first[4], 25.0, "u at the start: {first}");
}

/// Cruise for the five cycles before the obstacle appears (0.5 s), then a
/// verified plan every cycle.
fn assert_starts_at_the_appearance(run: &cis_tests::Outcome) {
    assert_eq!(run.sim_exit, Some(0), "{}", run.sim_stdout);
    let kinds: Vec<&str> = run
        .audit
        .iter()
        .map(|l| l["kind"].as_str().unwrap())
        .collect();
    assert_eq!(&kinds[..5], &["cruise"; 5], "{kinds:?}");
    assert_eq!(
        kinds[5], "plan",
        "the first tube with the obstacle (cycle 5) triggers: {kinds:?}"
    );
    assert!(kinds[5..].iter().all(|k| *k == "plan"), "{kinds:?}");
}
