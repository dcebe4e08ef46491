//! The CIS decision with the real processes in lockstep (perception-stub
//! with its candidate lanes and other road users, the planner deciding,
//! vehicle-sim), over real iceoryx2: brake, which side, none feasible, and
//! a neighbouring car that closes the gap mid-manoeuvre. Every published
//! plan is checked against the other vehicles' true positions over its
//! whole horizon, and the car's actual trajectory too.

use std::process::Stdio;
use std::time::{Duration, Instant};

use cis_core::body::{polygon_clearance, BodyGeometry};
use cis_core::braking::BrakingModel;
use cis_core::road::RoadSpec;
use cis_core::tube::Point;
use cis_core::wire::PlanMsg;
use cis_core::VehicleParams;
use cis_tests::Processes;
use cis_transport::{services, Receiver};
use serde_json::Value;

/// A vehicle in a neighbouring lane: lateral offset of its lane's centre
/// (+ left), its centre's arc at time 0, speed, length.
#[derive(Clone, Copy)]
struct Other {
    offset_m: f64,
    position_m: f64,
    speed_m_s: f64,
    length_m: f64,
    /// When perception first sees it, s: plans made before cannot know it.
    seen_from_s: f64,
}

/// The outside lane is left on the seed's right-hand curve.
const OUTSIDE_M: f64 = 3.7;
const INSIDE_M: f64 = -3.7;

impl Other {
    fn footprint(&self, t_s: f64) -> [Point; 4] {
        let road = RoadSpec::default();
        let s = self.position_m + self.speed_m_s * t_s;
        let (back, front) = (s - self.length_m / 2.0, s + self.length_m / 2.0);
        let half = VehicleParams::default().width_m / 2.0;
        [
            road.point(front, self.offset_m + half),
            road.point(back, self.offset_m + half),
            road.point(back, self.offset_m - half),
            road.point(front, self.offset_m - half),
        ]
    }
}

struct Run {
    audit: Vec<Value>,
    trajectory: Value,
    plans: Vec<PlanMsg>,
    sim_stdout: String,
    sim_succeeded: bool,
    processes: Processes,
}

/// perception-stub with `perception`, the planner in lockstep, the sim
/// for `run_s`; every plan the planner publishes is collected.
fn run(name: &str, perception: &[&str], run_s: &str) -> Run {
    let mut processes = Processes::new(name);
    let mut command = processes.command("perception-stub");
    command.args(perception);
    processes.spawn("perception", command);
    let mut command = processes.command("planner");
    command.args(["--lockstep", "--audit", "audit.jsonl"]);
    processes.spawn("planner", command);
    let _namespace = cis_tests::namespace_lock(&processes.namespace);
    let node = cis_transport::create_node("decision-test").unwrap();
    let receiver: Receiver<PlanMsg> = Receiver::new(&node, services::PLAN).unwrap();
    let mut sim = processes
        .command("vehicle-sim")
        .args([
            "--lockstep",
            "--run",
            run_s,
            "--out",
            "trajectory.json",
            "--wait-for",
            "planner,perception-stub",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("start vehicle-sim");
    let mut plans = Vec::new();
    let started = Instant::now();
    while sim.try_wait().unwrap().is_none() {
        receiver.drain(|p| plans.push(p)).unwrap();
        assert!(
            started.elapsed() < Duration::from_secs(300),
            "the run did not finish"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    std::thread::sleep(Duration::from_millis(200));
    receiver.drain(|p| plans.push(p)).unwrap();
    let output = sim.wait_with_output().unwrap();
    processes.stop();
    let trajectory =
        serde_json::from_str(&processes.read("trajectory.json")).unwrap_or(Value::Null);
    Run {
        audit: processes.audit("audit.jsonl"),
        trajectory,
        plans,
        sim_stdout: String::from_utf8_lossy(&output.stdout).into_owned(),
        sim_succeeded: output.status.success(),
        processes,
    }
}

impl Run {
    fn decisions(&self) -> Vec<(String, String, String)> {
        self.audit
            .iter()
            .map(|l| {
                let text = |v: &serde_json::Value| v.as_str().unwrap_or("-").to_owned();
                (
                    text(&l["decision"]["decision"]),
                    text(&l["decision"]["side"]),
                    text(&l["kind"]),
                )
            })
            .collect()
    }

    fn context(&self) -> String {
        format!(
            "decisions {:?}\nsim: {}\nplanner log: {}",
            self.decisions(),
            self.sim_stdout,
            self.processes
                .read("planner.log")
                .lines()
                .filter(|l| !l.contains("brake requested"))
                .take(20)
                .collect::<Vec<_>>()
                .join("\n")
        )
    }

    /// The car's true states, one per row of the sim's trajectory.
    fn states(&self) -> Vec<cis_core::state::StateVector> {
        self.trajectory["trajectory"]
            .as_array()
            .unwrap()
            .iter()
            .map(|row| {
                let values: Vec<f64> = row.as_array().unwrap()[1..9]
                    .iter()
                    .map(|v| v.as_f64().unwrap())
                    .collect();
                values.try_into().unwrap()
            })
            .collect()
    }

    /// The car's CG lateral offset from the host lane's centre at the end, m.
    fn final_offset_m(&self) -> f64 {
        let last = self.trajectory["trajectory"]
            .as_array()
            .and_then(|t| t.last())
            .cloned()
            .unwrap_or(Value::Null);
        let (x, y) = (last[1].as_f64().unwrap(), last[2].as_f64().unwrap());
        x.hypot(y + 500.0) - 500.0
    }

    /// No plan made once a vehicle is seen, and no part of the actual run,
    /// puts the car's body on it at the same time; returns the smallest
    /// clearance, m.
    fn assert_clear_of(&self, others: &[Other]) -> f64 {
        let params = VehicleParams::default();
        let body = BodyGeometry::default();
        let mut smallest = f64::INFINITY;
        for plan in &self.plans {
            for (k, state) in plan.states.iter().enumerate() {
                let t_s = plan.cycle as f64 * 0.1 + k as f64 * 0.01;
                let car = body.footprint(&params, state);
                let seen = others
                    .iter()
                    .filter(|o| plan.cycle as f64 * 0.1 + 1e-9 >= o.seen_from_s);
                for other in seen {
                    let clearance = polygon_clearance(&car, &other.footprint(t_s));
                    smallest = smallest.min(clearance);
                    assert!(
                        clearance > 0.0,
                        "the plan of cycle {} ({:?}) runs through a vehicle at {t_s:.2} s (clearance {clearance:.2} m)",
                        plan.cycle,
                        plan.decision
                    );
                }
            }
        }
        for row in self.trajectory["trajectory"].as_array().unwrap() {
            let row: Vec<f64> = row
                .as_array()
                .unwrap()
                .iter()
                .filter_map(Value::as_f64)
                .collect();
            let mut state = [0.0; 8];
            state.copy_from_slice(&row[1..9]);
            let car = body.footprint(&params, &state);
            for other in others {
                let clearance = polygon_clearance(&car, &other.footprint(row[0]));
                smallest = smallest.min(clearance);
                assert!(
                    clearance > 0.0,
                    "the car touched a vehicle at {:.2} s",
                    row[0]
                );
            }
        }
        smallest
    }
}

#[test]
fn an_obstacle_at_100_m_is_braked_for_without_a_lane_change() {
    let run = run(
        "decision-brake",
        &["--lanes", "outside,inside", "--obstacle", "100"],
        "5",
    );
    assert_eq!(run.audit.len(), 51, "{}", run.context());
    // Braking avoids it when decided (100 - 2.46 m against 86.38 m on the
    // r = 500 m curve: 85.05 m on a straight road, the lane's lateral
    // acceleration first), and the decision then holds.
    let margin = run.audit[0]["decision"]["braking_margin_m"]
        .as_f64()
        .unwrap();
    assert!((margin - 11.17).abs() < 0.01, "{margin}");
    for line in &run.audit {
        assert_eq!(line["decision"]["decision"], "brake", "{line}");
        assert_eq!(line["kind"], "brake", "{line}");
    }
    assert!(run.plans.is_empty(), "no lane-change plan is published");
    let offset = run.final_offset_m();
    assert!(offset.abs() < 0.3, "left the host lane: {offset:.2} m");
    assert_eq!(run.trajectory["brake_requests"], 50, "{}", run.context());
    // The sim's brakes stopped the car short of the obstacle, by about the
    // braking check's margin, keeping the lane (the offset above).
    let states = run.states();
    let last = *states.last().unwrap();
    assert_eq!(
        last[cis_core::state::U],
        cis_core::plant::STANDSTILL_M_S,
        "not stopped"
    );
    // On the seed's r = 500 m curve the lane's lateral acceleration comes
    // first: the time is the integral of du / a(u) down to the standstill.
    let braking_s = run.trajectory["braking_s"].as_f64().unwrap();
    let model = BrakingModel::for_vehicle(&VehicleParams::default(), 1.0, 0.2).unwrap();
    let (from, to, steps) = (cis_core::plant::STANDSTILL_M_S, 35.0, 1000);
    let du = (to - from) / steps as f64;
    let expected_s: f64 = (0..steps)
        .map(|i| du / model.deceleration_on_curve_m_s2(from + (i as f64 + 0.5) * du, 1.0 / 500.0))
        .sum();
    let straight_s = (to - from) / model.deceleration_m_s2();
    assert!(expected_s > straight_s + 0.02, "{expected_s} {straight_s}");
    assert!(
        (braking_s - expected_s).abs() < 0.02,
        "braked {braking_s} s, {expected_s} s expected"
    );
    let obstacle = RoadSpec::default().obstacle_footprint(100.0);
    let (params, body) = (VehicleParams::default(), BodyGeometry::default());
    let clearance = states
        .iter()
        .map(|state| polygon_clearance(&body.footprint(&params, state), &obstacle))
        .fold(f64::INFINITY, f64::min);
    assert!(
        (clearance - margin).abs() < 1.0,
        "stopped {clearance:.2} m short of the obstacle, the check's margin {margin:.2} m"
    );
}

#[test]
fn a_car_alongside_in_the_outside_lane_sends_the_car_inside() {
    let alongside = Other {
        offset_m: OUTSIDE_M,
        position_m: 0.0,
        speed_m_s: 35.0,
        length_m: 4.6,
        seen_from_s: 0.0,
    };
    let run = run(
        "decision-inside",
        &[
            "--lanes",
            "outside,inside",
            "--obstacle",
            "65",
            "--vehicle",
            "outside:0:35",
        ],
        "3",
    );
    let decisions = run.decisions();
    assert!(
        decisions
            .iter()
            .all(|(d, s, k)| d == "steer" && s == "inside" && k == "plan"),
        "{}",
        run.context()
    );
    for line in &run.audit {
        assert!(
            candidate(line, "outside").is_none(),
            "outside offered: {line}"
        );
    }
    let offset = run.final_offset_m();
    assert!(
        (-5.55..-1.85).contains(&offset),
        "ends {offset:.2} m from the host lane's centre, not in the inside lane"
    );
    let clearance = run.assert_clear_of(&[alongside]);
    println!("inside change beside a car: smallest clearance {clearance:.2} m");
}

#[test]
fn a_run_steering_inside_is_judged_by_the_sim_against_the_inside_lane() {
    // A slower car alongside in the outside lane (overtaken at 25 m/s
    // relative) cuts it until about 36 m ahead: the outside lane stays
    // offered, first in perception's order, but no plan into it holds;
    // the planner steers inside. The sim used to judge the run against
    // perception's first tube (the outside change) and failed it.
    let slow = Other {
        offset_m: OUTSIDE_M,
        position_m: 0.0,
        speed_m_s: 10.0,
        length_m: 4.6,
        seen_from_s: 0.0,
    };
    let run = run(
        "decision-judged-inside",
        &[
            "--lanes",
            "outside,inside",
            "--obstacle",
            "65",
            "--vehicle",
            "outside:0:10",
        ],
        "2.5",
    );
    let decisions = run.decisions();
    assert!(
        decisions
            .iter()
            .all(|(d, s, k)| d == "steer" && s == "inside" && k == "plan"),
        "{}",
        run.context()
    );
    let last = run.audit.last().unwrap();
    let sides: Vec<&str> = last["decision"]["candidates"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|c| c["side"].as_str())
        .collect();
    assert_eq!(sides, ["outside", "inside"], "outside still offered first");
    let offset = run.final_offset_m();
    assert!(
        (-5.55..-1.85).contains(&offset),
        "ends {offset:.2} m from the host lane's centre, not in the inside lane"
    );
    assert_eq!(
        run.trajectory["judged_lane"], "inside",
        "{}",
        run.sim_stdout
    );
    let stretches = run.trajectory["judged_stretches"].as_array().unwrap();
    assert_eq!(stretches.len(), 1, "{stretches:?}");
    assert_eq!(stretches[0]["basis"], "decided");
    assert_eq!(run.trajectory["inside_tube"], true, "{}", run.sim_stdout);
    assert!(run.sim_succeeded, "{}", run.sim_stdout);
    assert!(
        run.sim_stdout
            .contains("judged against the inside lane (decided)"),
        "{}",
        run.sim_stdout
    );
    let clearance = run.assert_clear_of(&[slow]);
    println!("inside change beside a slow car: smallest clearance {clearance:.2} m");
}

#[test]
fn with_the_outside_lane_free_the_lower_peak_is_taken() {
    let run = run(
        "decision-outside",
        &["--lanes", "outside,inside", "--obstacle", "65"],
        "1",
    );
    let first = &run.audit[0];
    assert_eq!(first["decision"]["decision"], "steer", "{}", run.context());
    let peak = |side: &str| candidate(first, side).and_then(|c| c["peak_slip_deg"].as_f64());
    let outside = peak("outside").unwrap();
    let inside = peak("inside");
    println!("first cycle: outside {outside:.3} deg, inside {inside:?} deg");
    let expected = match inside {
        Some(inside) if inside < outside => "inside",
        _ => "outside",
    };
    assert_eq!(first["decision"]["side"], expected, "{first}");
    assert_eq!(expected, "outside", "the outside change peaks lower here");
    assert!(
        run.audit.iter().all(|l| l["decision"]["side"] == "outside"),
        "no chattering: {:?}",
        run.decisions()
    );
}

/// A 0.5 m obstacle at the host lane's right edge leaves a 0.3 m corridor
/// for the CG beside it (0.14 m inside the planner's back-off): perception offers the pass in the host lane with the lane
/// changes, the planner takes it (the lowest peak by far), and the car
/// passes the obstacle without leaving its lane; the sim judges the run
/// against the pass's tube.
#[test]
fn an_obstacle_that_leaves_room_is_passed_within_the_host_lane() {
    let run = run(
        "decision-host-pass",
        &[
            "--lanes",
            "outside,inside",
            "--obstacle-width",
            "0.5",
            "--obstacle-offset",
            "-1.6",
        ],
        "3",
    );
    let first = &run.audit[0];
    assert_eq!(first["decision"]["decision"], "steer", "{}", run.context());
    assert_eq!(
        first["decision"]["side"],
        "host",
        "{first}\n{}",
        run.context()
    );
    let peak = |side: &str| candidate(first, side).and_then(|c| c["peak_slip_deg"].as_f64());
    let (host, outside) = (peak("host").unwrap(), peak("outside").unwrap());
    println!("first cycle: host {host:.3} deg, outside {outside:.3} deg");
    assert!(host < outside, "{first}");
    assert!(
        run.audit
            .iter()
            .all(|l| l["decision"]["side"] == "host" || l["decision"]["decision"] == "cruise"),
        "no switch: {:?}",
        run.decisions()
    );
    assert!(run.sim_succeeded, "{}", run.context());
    assert!(
        run.sim_stdout.contains("host"),
        "the sim judges the host lane's pass: {}",
        run.sim_stdout
    );
    let offset = run.final_offset_m();
    assert!(offset.abs() < 0.45, "left the host lane: {offset:.2} m");
    // The body clears the obstacle as it passes (its footprint as
    // perception assumes it), and stays in the host lane while beside it.
    let road = RoadSpec {
        obstacle_width_m: Some(0.5),
        obstacle_offset_m: -1.6,
        ..RoadSpec::default()
    };
    let obstacle = road.obstacle_footprint(55.0);
    let (params, body) = (VehicleParams::default(), BodyGeometry::default());
    let states = run.states();
    let clearance = states
        .iter()
        .map(|state| polygon_clearance(&body.footprint(&params, state), &obstacle))
        .fold(f64::INFINITY, f64::min);
    println!("smallest body clearance to the obstacle {clearance:.3} m");
    assert!(clearance > 0.0, "the body touched the obstacle");
    // At the end its rear bumper is past the obstacle's front.
    let last = states.last().unwrap();
    let end = [last[cis_core::state::X], last[cis_core::state::Y]];
    let (_, rear_m) = cis_core::traffic::car_extent_m();
    let arc_m = cis_core::traffic::arc_along_host(&road, end);
    assert!(
        arc_m - rear_m > 55.0 + cis_core::road::OBSTACLE_LENGTH_M,
        "the run ends at {arc_m:.1} m, before the car has passed the obstacle"
    );
}

#[test]
fn both_neighbouring_lanes_blocked_brake_fully_and_flag_it() {
    let others = [
        Other {
            offset_m: OUTSIDE_M,
            position_m: 0.0,
            speed_m_s: 35.0,
            length_m: 4.6,
            seen_from_s: 0.0,
        },
        Other {
            offset_m: INSIDE_M,
            position_m: 2.0,
            speed_m_s: 35.0,
            length_m: 4.6,
            seen_from_s: 0.0,
        },
    ];
    let run = run(
        "decision-blocked",
        &[
            "--lanes",
            "outside,inside",
            "--obstacle",
            "65",
            "--vehicle",
            "outside:0:35",
            "--vehicle",
            "inside:2:35",
        ],
        "1",
    );
    for line in &run.audit {
        assert_eq!(
            line["decision"]["decision"],
            "none_feasible",
            "{}",
            run.context()
        );
        assert!(
            ["fallback", "recovery"].contains(&line["kind"].as_str().unwrap()),
            "{line}"
        );
    }
    assert_eq!(run.trajectory["brake_requests"], 10, "{}", run.context());
    assert!(run.plans.is_empty(), "no plan is published as verified");
    run.assert_clear_of(&others);
    // Every cycle requested braking, and the sim braked on each: the car
    // sheds speed with what the friction circles leave beside the steering.
    let braking_s = run.trajectory["braking_s"].as_f64().unwrap();
    let rows = run.trajectory["trajectory"].as_array().unwrap();
    let final_speed = rows.last().unwrap()[1 + cis_core::state::U]
        .as_f64()
        .unwrap();
    println!("braked {braking_s:.2} s, down to {final_speed:.2} m/s");
    let brakes = cis_core::plant::BrakeSettings::default();
    assert!(
        (braking_s - (1.0 - brakes.delay_s)).abs() < 0.02,
        "braked {braking_s} s of 1 s, {} s of it dead time",
        brakes.delay_s
    );
    // No more than straight-line braking (the friction circle caps it),
    // and most of it: the fallback's lateral demand is small.
    let straight_m_s2 = BrakingModel::for_vehicle(&VehicleParams::default(), 1.0, 0.2)
        .unwrap()
        .deceleration_m_s2();
    let shed_m_s = 35.0 - final_speed;
    assert!(
        shed_m_s <= straight_m_s2 * braking_s + 0.05 && shed_m_s > 0.5 * straight_m_s2 * braking_s,
        "shed {shed_m_s} m/s in {braking_s} s; straight-line braking gives {straight_m_s2} m/s^2"
    );
}

#[test]
fn a_car_closing_the_gap_mid_manoeuvre_gives_a_verified_switch_or_a_flagged_fallback() {
    // A slower car in the outside lane, hidden until 0.3 s (it emerges
    // from occlusion): by then the change outside is under way, and
    // continuing it would meet that car near the end of its horizon.
    let hidden = Other {
        offset_m: OUTSIDE_M,
        position_m: 40.0,
        speed_m_s: 20.0,
        length_m: 4.6,
        seen_from_s: 0.3,
    };
    let run = run(
        "decision-closing",
        &[
            "--lanes",
            "outside,inside",
            "--obstacle",
            "75",
            "--vehicle",
            "outside:40:20:4.6:0.3",
        ],
        "3",
    );
    let decisions = run.decisions();
    assert_eq!(
        &decisions[0],
        &("steer".into(), "outside".into(), "plan".into()),
        "{}",
        run.context()
    );
    let after: Vec<&Value> = run
        .audit
        .iter()
        .filter(|l| l["cycle"].as_u64().unwrap() >= 10)
        .collect();
    for line in &after {
        let decision = line["decision"]["decision"].as_str().unwrap();
        match decision {
            "steer" => {
                assert_eq!(line["decision"]["side"], "inside", "{line}");
                assert_eq!(line["kind"], "plan", "{line}");
            }
            "none_feasible" => {
                assert!(
                    ["fallback", "recovery"].contains(&line["kind"].as_str().unwrap()),
                    "{line}"
                );
            }
            other => panic!("cycle {}: {other}", line["cycle"]),
        }
    }
    let switched = after.iter().any(|l| l["decision"]["decision"] == "steer");
    println!(
        "after the car appears: {}",
        if switched {
            "a verified switch inside"
        } else {
            "the flagged fallback"
        }
    );
    let clearance = run.assert_clear_of(&[hidden]);
    println!("smallest clearance to the hidden car: {clearance:.2} m");
}

/// The audit line's report of the candidate on `side`, if it was offered.
fn candidate<'a>(line: &'a serde_json::Value, side: &str) -> Option<&'a serde_json::Value> {
    line["decision"]["candidates"]
        .as_array()?
        .iter()
        .find(|c| c["side"] == side)
}
