//! The dense SQP and IPOPT solve the same problem: on the seed (front-only
//! and four-wheel) and on the straight road, both plans pass the verifier
//! and reach the same peak; the SQP gets there itself (no IPOPT fallback),
//! cold and warm along its own plan.

use cis_core::road::{generate, RoadSpec};
use cis_planner::{Planner, PlannerOptions, SolveStatus, SolverKind};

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
            assert_eq!(plan.info.status, SolveStatus::Succeeded);
            if solver == SolverKind::Sqp {
                // Far fewer than IPOPT's 30: the SQP itself converged, no fallback.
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
        assert_eq!(plan.info.status, SolveStatus::Succeeded);
        assert!(plan.info.warm_started);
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
