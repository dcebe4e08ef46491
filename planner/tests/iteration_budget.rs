//! A real-time loop's iteration budget: the SQP stops at it with its
//! iterate as the answer (verified, never handed to IPOPT), and a warm
//! solve gets the warm budget. The warm time budget stops a warm solve the
//! same way, after its first iteration.

use cis_core::road::{generate, RoadSpec};
use cis_planner::{
    IterationBudget, PlanError, PlanStatus, Planner, PlannerOptions, SolvedBy, TimeBudget,
};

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
    assert_eq!(info.status, PlanStatus::IterationLimit);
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
    assert_eq!(cold.info.status, PlanStatus::Converged);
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

#[test]
fn a_warm_solve_stops_at_its_time_budget_after_one_iteration() {
    let options = PlannerOptions {
        // Spent before the first iteration ends, on any machine.
        time_budget: TimeBudget {
            warm: Some(std::time::Duration::from_nanos(1)),
            cold: None,
        },
        ..PlannerOptions::default()
    };
    let mut planner = Planner::new(options).unwrap();
    let scenario = generate(&RoadSpec::default(), &planner.options().params).expect("seed");
    let cold = planner
        .solve(&scenario.initial_state, &scenario.tube, None)
        .expect("a cold solve has no time budget");
    assert_eq!(cold.info.status, PlanStatus::Converged);
    assert!(cold.info.iterations > 1, "{}", cold.info.iterations);
    // Off the plan (a disturbed yaw rate), so that one iteration cannot converge.
    let mut state = cold.states[10];
    state[cis_core::state::OMEGA] += 0.02;
    let info = match planner.solve(&state, &scenario.tube, Some(&cold)) {
        Ok(plan) => plan.info,
        Err(PlanError::Infeasible { rejected, .. }) => rejected.info,
        Err(other) => panic!("{other}"),
    };
    assert!(info.warm_started);
    assert_eq!(info.status, PlanStatus::TimeBudgetSpent);
    assert_eq!(info.iterations, 1);
    assert_eq!(
        info.solved_by,
        SolvedBy::Sqp,
        "no IPOPT solve behind a budget"
    );
}

#[test]
fn a_cold_solve_stops_at_its_own_time_budget() {
    let options = PlannerOptions {
        time_budget: TimeBudget {
            warm: None,
            cold: Some(std::time::Duration::from_nanos(1)),
        },
        ..PlannerOptions::default()
    };
    let mut planner = Planner::new(options).unwrap();
    let scenario = generate(&RoadSpec::default(), &planner.options().params).expect("seed");
    let info = match planner.solve(&scenario.initial_state, &scenario.tube, None) {
        Ok(plan) => plan.info,
        Err(PlanError::Infeasible { rejected, .. }) => rejected.info,
        Err(other) => panic!("{other}"),
    };
    assert!(!info.warm_started);
    assert_eq!(info.status, PlanStatus::TimeBudgetSpent);
    assert_eq!(info.iterations, 1);
    assert_eq!(info.solved_by, SolvedBy::Sqp);
}
