//! The dense SQP and IPOPT solve the same problem: on the seed (front-only
//! and four-wheel) and on the straight road, both plans pass the verifier
//! and reach the same peak; the SQP gets there itself (no IPOPT fallback),
//! cold and warm along its own plan. Near the feasibility boundary both
//! call the same obstacle distances feasible, at the same peak.

use cis_core::road::{generate, RoadSpec};
use cis_planner::{PlanError, PlanStatus, Planner, PlannerOptions, SolvedBy, SolverKind};

fn options(solver: SolverKind, four_wheel: bool) -> PlannerOptions {
    PlannerOptions::builder()
        .solver(solver)
        .four_wheel(four_wheel)
        .build()
}

#[test]
fn sqp_and_ipopt_reach_the_same_verified_peak() {
    let straight = RoadSpec {
        radius_m: None,
        ..RoadSpec::default()
    };
    for (spec, four_wheel) in [
        (RoadSpec::default(), false),
        (RoadSpec::default(), true),
        (straight, false),
    ] {
        let scenario = generate(&spec, &PlannerOptions::default().params).unwrap();
        let mut peaks = Vec::new();
        for solver in [SolverKind::Sqp, SolverKind::Ipopt] {
            let plan = Planner::new(options(solver, four_wheel))
                .unwrap()
                .solve(&scenario.initial_state, &scenario.tube, None)
                .unwrap();
            assert!(plan.feasible(), "{solver:?}: {:?}", plan.verdict);
            assert_eq!(plan.info.status, PlanStatus::Converged);
            if solver == SolverKind::Sqp {
                assert_eq!(plan.info.solved_by, SolvedBy::Sqp);
                // Far fewer than IPOPT's 30.
                assert!(
                    plan.info.iterations <= 20,
                    "{} iterations",
                    plan.info.iterations
                );
            }
            peaks.push(plan.peak_slip_deg);
        }
        assert!(
            (peaks[0] - peaks[1]).abs() < 2e-3,
            "{spec:?} four_wheel {four_wheel}: SQP {} vs IPOPT {} deg",
            peaks[0],
            peaks[1]
        );
    }
}

#[test]
fn sqp_warm_solves_along_its_plan_converge_by_themselves() {
    let scenario = generate(&RoadSpec::default(), &PlannerOptions::default().params).unwrap();
    let mut planner = Planner::new(options(SolverKind::Sqp, false)).unwrap();
    let mut previous = planner
        .solve(&scenario.initial_state, &scenario.tube, None)
        .unwrap();
    for step in 0..10 {
        let state = previous.states[10];
        let plan = planner
            .solve(&state, &scenario.tube, Some(&previous))
            .unwrap();
        assert!(plan.feasible());
        assert_eq!(plan.info.status, PlanStatus::Converged);
        assert!(plan.info.warm_started);
        assert_eq!(plan.info.solved_by, SolvedBy::Sqp);
        // The plan re-solved from a state on it can only do as well or better.
        assert!(
            plan.peak_slip_deg <= previous.peak_slip_deg + 1e-3,
            "step {step}: {} after {}",
            plan.peak_slip_deg,
            previous.peak_slip_deg
        );
        assert!(
            plan.info.iterations <= 60,
            "step {step}: {} iterations",
            plan.info.iterations
        );
        previous = plan;
    }
}

/// Obstacle distances around the boundary of feasibility (between 41.5 and
/// 42 m on the seed road, by both solvers): the SQP's own verdict, with no
/// IPOPT fallback, matches IPOPT's, and so does the peak where a plan exists.
#[test]
fn sqp_and_ipopt_agree_where_plans_stop_existing() {
    for (obstacle_m, feasible) in [(40.0, false), (42.0, true), (44.0, true), (48.0, true)] {
        let spec = RoadSpec {
            obstacle_m,
            ..RoadSpec::default()
        };
        let scenario = generate(&spec, &PlannerOptions::default().params).unwrap();
        let mut peaks = Vec::new();
        for solver in [SolverKind::Sqp, SolverKind::Ipopt] {
            let result = Planner::new(options(solver, false)).unwrap().solve(
                &scenario.initial_state,
                &scenario.tube,
                None,
            );
            match (result, feasible) {
                (Ok(plan), true) => {
                    assert!(plan.feasible());
                    if solver == SolverKind::Sqp {
                        assert_eq!(plan.info.solved_by, SolvedBy::Sqp, "{obstacle_m} m");
                    }
                    peaks.push(plan.peak_slip_deg);
                }
                (Err(PlanError::Infeasible { rejected, .. }), false) => {
                    assert!(!rejected.feasible());
                    if solver == SolverKind::Sqp {
                        assert_eq!(rejected.info.solved_by, SolvedBy::Sqp, "{obstacle_m} m");
                        assert_eq!(rejected.info.status, PlanStatus::Infeasible);
                    }
                }
                (other, _) => panic!(
                    "{solver:?} at {obstacle_m} m: expected {}, got {:?}",
                    if feasible { "a plan" } else { "infeasible" },
                    other.map(|p| p.peak_slip_deg)
                ),
            }
        }
        if feasible {
            assert!(
                (peaks[0] - peaks[1]).abs() < 2e-3,
                "{obstacle_m} m: SQP {} vs IPOPT {} deg",
                peaks[0],
                peaks[1]
            );
        }
    }
}
