//! The fallback's steering when a cycle's input is stale: the verified plan
//! while it covers the cycle and the state is fresh; otherwise steer back or
//! hold, and the plan is forgotten (never shifted onto a car that left it).

use cis_core::road::{generate, RoadSpec};
use cis_core::wire::CommandKind;
use cis_planner::mpc::MpcController;
use cis_planner::{Planner, PlannerOptions};

#[test]
fn a_stale_tube_keeps_the_verified_plan_and_anything_else_forgets_it() {
    let options = PlannerOptions::default();
    let scenario = generate(&RoadSpec::default(), &options.params).expect("seed");
    let mut mpc = MpcController::new(Planner::new(options).expect("planner"));
    let decision = mpc.cycle(0, &scenario.initial_state, &scenario.tube, true);
    assert_eq!(decision.kind, CommandKind::Plan);
    let plan = decision.plan.expect("a verified plan");
    let state = plan.states[10];

    // Fresh state, stale tube: the plan's own next interval; it stays.
    let rates = mpc.stale_input_rates(1, Some(&state), Some(&scenario.tube));
    assert_eq!(rates, plan.controls[1]);
    assert_eq!(mpc.shifted_rates(2).map(|(r, _)| r), Some(plan.controls[2]));

    // A stale state: hold the wheel, and the plan is gone.
    let rates = mpc.stale_input_rates(2, None, Some(&scenario.tube));
    assert_eq!(rates, [0.0, 0.0]);
    assert_eq!(mpc.shifted_rates(3), None);
    assert!(!mpc.has_warm_start_for(3));

    // No plan left, fresh state: steer back by the last tube.
    let rates = mpc.stale_input_rates(3, Some(&state), Some(&scenario.tube));
    assert_eq!(rates, mpc.fallback_rates(&state, &scenario.tube));
    assert!(mpc.triggered(), "the manoeuvre stays triggered");
}
