//! A real-time loop's iteration budget: the SQP stops at it with its
//! iterate as the answer (verified, never handed to IPOPT), and a warm
//! solve gets the warm budget.

use cis_core::road::{generate, RoadSpec};
use cis_planner::{IterationBudget, PlanError, Planner, PlannerOptions, SolveStatus, SolvedBy};

fn options(budget: IterationBudget) -> PlannerOptions {
    PlannerOptions {
        iteration_budget: Some(budget),
        ..PlannerOptions::default()
    }
}

#[test]
fn a_cold_solve_stops_at_its_budget_without_ipopt() {
    let unbounded = PlannerOptions::default();
    let scenario = generate(&RoadSpec::default(), &unbounded.params).expect("seed");
    let full = Planner::new(unbounded)
        .unwrap()
        .solve(&scenario.initial_state, &scenario.tube, None)
        .expect("the seed solves");
    assert!(full.info.iterations > 3, "{}", full.info.iterations);

    let budget = IterationBudget { warm: 50, cold: 3 };
    let mut planner = Planner::new(options(budget)).unwrap();
    let info = match planner.solve(&scenario.initial_state, &scenario.tube, None) {
        Ok(plan) => plan.info,
        Err(PlanError::Infeasible { rejected, .. }) => rejected.info,
        Err(other) => panic!("{other}"),
    };
    assert_eq!(info.status, SolveStatus::MaximumIterationsExceeded);
    assert_eq!(info.iterations, 3);
    assert_eq!(
        info.solved_by,
        SolvedBy::Sqp,
        "no IPOPT solve behind a budget"
    );
}

#[test]
fn a_warm_solve_gets_the_warm_budget() {
    let budget = IterationBudget { warm: 1, cold: 100 };
    let mut planner = Planner::new(options(budget)).unwrap();
    let scenario = generate(&RoadSpec::default(), &planner.options().params).expect("seed");
    let cold = planner
        .solve(&scenario.initial_state, &scenario.tube, None)
        .expect("the cold solve converges within its budget");
    assert_eq!(cold.info.status, SolveStatus::Succeeded);
    // From 100 ms along the plan, on the same tube: a warm solve.
    let state = cold.states[10];
    let info = match planner.solve(&state, &scenario.tube, Some(&cold)) {
        Ok(plan) => plan.info,
        Err(PlanError::Infeasible { rejected, .. }) => rejected.info,
        Err(other) => panic!("{other}"),
    };
    assert!(info.warm_started);
    assert!(info.iterations <= 1, "{}", info.iterations);
    assert_eq!(info.solved_by, SolvedBy::Sqp);
}
