//! Scenario tests of the planner with real IPOPT. Every plan is judged by
//! the independent verifier (re-simulation, exact max of every constraint).

use cis_core::road::{generate, LaneChangeSide, RoadSpec, Scenario};
use cis_planner::{Plan, PlanError, PlanStatus, Planner, PlannerOptions, SolvedBy};

fn scenario(spec: RoadSpec) -> Scenario {
    generate(&spec, &PlannerOptions::default().params).unwrap()
}

fn plan(options: PlannerOptions, spec: RoadSpec) -> Result<Plan, PlanError> {
    let scenario = scenario(spec);
    Planner::new(options)
        .unwrap()
        .solve(&scenario.initial_state, &scenario.tube, None)
}

fn assert_verified(plan: &Plan) {
    assert!(
        plan.verdict.feasible,
        "verifier rejects: {:?}",
        plan.verdict.largest_violation()
    );
    assert!(
        plan.info.status.converged(),
        "IPOPT status {}",
        plan.info.status
    );
    assert_eq!(plan.verdict.trajectory.len(), 301);
}

#[test]
fn seed_front_only_beats_the_papers_three_degrees() {
    let plan = plan(PlannerOptions::default(), RoadSpec::default()).unwrap();
    assert_verified(&plan);
    assert!(
        plan.peak_slip_deg < 3.0,
        "peak {:.3} deg",
        plan.peak_slip_deg
    );
    // The solver's predicted states are the verifier's re-simulation.
    let gap = plan
        .states
        .iter()
        .zip(&plan.verdict.trajectory)
        .map(|(a, b)| (a[0] - b[0]).abs() + (a[1] - b[1]).abs())
        .fold(0.0, f64::max);
    assert!(gap < 1e-9, "prediction and re-simulation differ by {gap} m");
}

#[test]
fn four_wheel_steering_lowers_the_peak() {
    let front = plan(PlannerOptions::default(), RoadSpec::default()).unwrap();
    let four = plan(
        PlannerOptions {
            four_wheel: true,
            ..PlannerOptions::default()
        },
        RoadSpec::default(),
    )
    .unwrap();
    assert_verified(&four);
    assert!(
        four.peak_slip_deg < front.peak_slip_deg - 0.1,
        "4WS {:.3} vs front {:.3}",
        four.peak_slip_deg,
        front.peak_slip_deg
    );
    assert!(
        four.controls.iter().any(|c| c[1].abs() > 1e-3),
        "the rear axle is used"
    );
}

#[test]
fn straight_road() {
    let plan = plan(
        PlannerOptions::default(),
        RoadSpec {
            radius_m: None,
            ..RoadSpec::default()
        },
    )
    .unwrap();
    assert_verified(&plan);
    assert!(plan.peak_slip_deg > 0.5 && plan.peak_slip_deg < 8.0);
}

#[test]
fn inside_lane_change_is_harder_than_outside() {
    let inside = plan(
        PlannerOptions::default(),
        RoadSpec {
            side: LaneChangeSide::Inside,
            ..RoadSpec::default()
        },
    )
    .unwrap();
    assert_verified(&inside);
    let outside = plan(PlannerOptions::default(), RoadSpec::default()).unwrap();
    assert!(
        inside.peak_slip_deg > outside.peak_slip_deg,
        "inside {:.3} vs outside {:.3}",
        inside.peak_slip_deg,
        outside.peak_slip_deg
    );
}

#[test]
fn an_obstacle_too_close_is_infeasible_not_a_plan() {
    let mut row = cis_tests::fault::FaultRow::new("infeasible scenario (obstacle 12 m)");
    match plan(
        PlannerOptions::default(),
        RoadSpec {
            obstacle_m: 12.0,
            ..RoadSpec::default()
        },
    ) {
        Ok(plan) => panic!(
            "planned around an unavoidable obstacle: peak {:.2}",
            plan.peak_slip_deg
        ),
        Err(PlanError::Infeasible {
            rejected, reason, ..
        }) => {
            assert!(!rejected.verdict.feasible);
            assert!(reason.contains("verifier"), "{reason}");
            // In the MPC loop, with the real-time deadline: the fallback in
            // the same cycle, never the rejected plan.
            let spec = RoadSpec {
                obstacle_m: 12.0,
                ..RoadSpec::default()
            };
            let close = scenario(spec);
            let options = PlannerOptions {
                max_solve_time: Some(std::time::Duration::from_millis(80)),
                ..PlannerOptions::default()
            };
            let mut mpc = cis_planner::mpc::MpcController::new(Planner::new(options).unwrap());
            let started = std::time::Instant::now();
            let decision = mpc.cycle(0, &close.initial_state, &close.tube, true);
            let cycle_ms = started.elapsed().as_secs_f64() * 1e3;
            // No plan holds every constraint: the soft-constrained recovery
            // (or, without time for it, the fallback), braking, never a plan.
            assert!(
                matches!(
                    decision.kind,
                    cis_core::wire::CommandKind::Recovery | cis_core::wire::CommandKind::Fallback
                ),
                "{:?}",
                decision.kind
            );
            assert!(decision.brake_request && decision.plan.is_none());
            row.behaviour = format!(
                "no plan: the MPC cycle that meets it commands a flagged {:?} with a brake request ({cycle_ms:.0} ms with the 80 ms deadline, status {}); without a deadline IPOPT gives up after {} iterations, {:.0} ms, and the verifier rejects its point ({reason})",
                decision.kind,
                decision.status,
                rejected.info.iterations,
                rejected.info.solve_time_s * 1e3
            );
            row.recovery_cycles = Some(1);
        }
        Err(other) => panic!("expected infeasibility, got {other}"),
    }
}

#[test]
fn five_initial_guesses_reach_the_same_peak() {
    let scenario = scenario(RoadSpec::default());
    let mut planner = Planner::new(PlannerOptions::default()).unwrap();
    let guesses: Vec<Vec<[f64; 2]>> = vec![
        vec![[0.0, 0.0]; 30],
        (0..30)
            .map(|j| [0.3 * (j as f64 * 0.4).sin(), 0.0])
            .collect(),
        (0..30)
            .map(|j| {
                [
                    if j < 5 {
                        0.5
                    } else if j < 12 {
                        -0.4
                    } else {
                        0.0
                    },
                    0.0,
                ]
            })
            .collect(),
        (0..30)
            .map(|j| [-0.2 * (j as f64 * 0.9).cos(), 0.0])
            .collect(),
        (0..30)
            .map(|j| [0.1 * ((j % 7) as f64 - 3.0), 0.0])
            .collect(),
    ];
    let peaks: Vec<f64> = guesses
        .iter()
        .map(|guess| {
            let plan = planner
                .solve_from_guess(&scenario.initial_state, &scenario.tube, guess)
                .unwrap();
            assert_verified(&plan);
            // The default solver gets there by itself, with no IPOPT fallback.
            assert_eq!(plan.info.solved_by, SolvedBy::Sqp);
            eprintln!(
                "guess: peak {:.4} deg, {} in {} iterations",
                plan.peak_slip_deg, plan.info.solved_by, plan.info.iterations
            );
            plan.peak_slip_deg
        })
        .collect();
    let (lo, hi) = peaks.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), &p| {
        (lo.min(p), hi.max(p))
    });
    assert!(hi - lo < 0.02, "peaks differ: {peaks:?}");
}

#[test]
fn warm_start_from_the_shifted_plan() {
    let scenario = scenario(RoadSpec::default());
    let mut planner = Planner::new(PlannerOptions::default()).unwrap();
    let cold = planner
        .solve(&scenario.initial_state, &scenario.tube, None)
        .unwrap();
    // The car moves 100 ms along the plan; re-plan from there, warm.
    let advanced = cold.states[10];
    let warm = planner
        .solve(&advanced, &scenario.tube, Some(&cold))
        .unwrap();
    assert_verified(&warm);
    assert!(warm.info.warm_started);
    // IPOPT's interior-point warm start saves few iterations (measured in the
    // benchmark); what must hold is a verified plan no worse than the shift.
    // The rest of the old plan is still feasible from there, so the new optimum is no worse.
    assert!(warm.peak_slip_deg <= cold.peak_slip_deg + 0.02);
}

#[test]
fn a_deadline_stops_the_solve_and_says_so() {
    let options = PlannerOptions {
        max_solve_time: Some(std::time::Duration::from_millis(1)),
        ..PlannerOptions::default()
    };
    match plan(options, RoadSpec::default()) {
        Ok(plan) => {
            // Only acceptable if the verifier accepted the iterate it stopped at.
            assert_eq!(plan.info.status, PlanStatus::DeadlineExceeded);
            assert!(plan.verdict.feasible);
        }
        Err(PlanError::Infeasible { status, .. }) => {
            assert_eq!(status, PlanStatus::DeadlineExceeded)
        }
        Err(other) => panic!("unexpected error {other}"),
    }
}
