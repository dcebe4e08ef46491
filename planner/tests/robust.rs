//! Robust planning in closed loop, in process, with the real SQP: the
//! estimator recovers a mismatched plant's grip and lag, the back-off and
//! the estimates keep a mismatched car inside the tube where the exact
//! planner leaves it, and a car outside the tube gets a recovery command.

use cis_core::actuator::LagStep;
use cis_core::rk4;
use cis_core::road::{generate, RoadSpec, Scenario};
use cis_core::state::{StateVector, X, Y};
use cis_core::wire::CommandKind;
use cis_core::VehicleParams;
use cis_planner::estimate::EstimatorOptions;
use cis_planner::mpc::MpcController;
use cis_planner::{Planner, PlannerOptions, RobustOptions};

/// A road long enough for 30 cycles of 3 s horizons.
fn scenario() -> Scenario {
    let spec = RoadSpec {
        end_m: 355.0,
        ..RoadSpec::default()
    };
    generate(&spec, &VehicleParams::default()).unwrap()
}

struct Outcome {
    worst_outside_m: f64,
    recoveries: usize,
    controller: MpcController,
}

/// 30 lockstep cycles against a plant with `params` and a first-order
/// steering lag, integrated at 1 ms.
fn closed_loop(robust: RobustOptions, params: VehicleParams, lag_s: f64) -> Outcome {
    let scenario = scenario();
    let options = PlannerOptions {
        robust,
        ..PlannerOptions::default()
    };
    let mut controller = MpcController::new(Planner::new(options).unwrap());
    let lag = LagStep::new(lag_s, 1e-3);
    let containment = scenario.tube.containment();
    let (mut x, mut actual) = (scenario.initial_state, [0.0, 0.0]);
    let (mut worst_outside_m, mut recoveries) = (f64::NEG_INFINITY, 0);
    for cycle in 0..30 {
        controller.observe(cycle, &x);
        let decision = controller.cycle(cycle, &x, &scenario.tube, true);
        recoveries += usize::from(decision.kind == CommandKind::Recovery);
        for _ in 0..100 {
            let (mean, end) = lag.advance(&actual, &decision.rates);
            actual = end;
            x = rk4::step(&params, &x, &mean, 1e-3);
            worst_outside_m = worst_outside_m.max(containment.distance_outside([x[X], x[Y]]));
        }
    }
    Outcome {
        worst_outside_m,
        recoveries,
        controller,
    }
}

#[test]
fn the_estimator_finds_the_plants_grip_and_lag() {
    let plant = VehicleParams::default().with_friction(0.65);
    let outcome = closed_loop(RobustOptions::CLOSED_LOOP, plant, 0.04);
    let estimator = outcome.controller.estimator();
    for mu in estimator.friction() {
        assert!(
            (mu - 0.65).abs() < 0.02,
            "estimated friction {mu}, plant 0.65"
        );
    }
    assert!(
        (estimator.lag_s() - 0.04).abs() <= 0.0051,
        "estimated lag {} s, plant 0.04 s",
        estimator.lag_s()
    );
}

#[test]
fn the_estimator_finds_a_heavy_cars_effective_yaw_inertia() {
    // 15 % heavier (the axle loads follow) with 15 % less yaw inertia: the
    // tires turn it as a car of the model's mass with this inertia.
    let mut plant = VehicleParams::default().with_mass(1982.0 * 1.15);
    plant.yaw_inertia_kg_m2 *= 0.85;
    let effective_kg_m2 = plant.yaw_inertia_kg_m2 / 1.15;
    let outcome = closed_loop(RobustOptions::CLOSED_LOOP, plant, 0.0);
    let estimated = outcome.controller.estimator().yaw_inertia_kg_m2();
    assert!(
        (estimated / effective_kg_m2 - 1.0).abs() < 0.03,
        "estimated yaw inertia {estimated} kg m^2, effective {effective_kg_m2}"
    );
    for mu in outcome.controller.estimator().friction() {
        assert!(
            (mu - 0.8).abs() < 0.02,
            "estimated friction {mu}, plant 0.8"
        );
    }
    assert!(
        outcome.worst_outside_m <= 0.01,
        "{} m outside",
        outcome.worst_outside_m
    );
}

#[test]
fn the_robust_planner_keeps_a_low_grip_lagging_car_inside() {
    let plant = VehicleParams::default().with_friction(0.6);
    let exact = closed_loop(RobustOptions::OFF, plant, 0.03);
    assert!(
        exact.worst_outside_m > 0.05,
        "the exact planner should leave the tube here, worst {} m",
        exact.worst_outside_m
    );
    let robust = closed_loop(RobustOptions::CLOSED_LOOP, plant, 0.03);
    assert!(
        robust.worst_outside_m <= 0.01,
        "robust planner: {} m outside",
        robust.worst_outside_m
    );
}

#[test]
fn a_known_lag_of_100_ms_is_planned_for() {
    let robust = RobustOptions {
        actuator_lag_s: 0.1,
        estimation: EstimatorOptions::OFF,
        ..RobustOptions::CLOSED_LOOP
    };
    let outcome = closed_loop(robust, VehicleParams::default(), 0.1);
    assert!(
        outcome.worst_outside_m <= 0.01,
        "{} m",
        outcome.worst_outside_m
    );
    assert_eq!(outcome.recoveries, 0);
}

#[test]
fn a_car_outside_the_tube_gets_a_recovery_command() {
    let scenario = scenario();
    let options = PlannerOptions {
        robust: RobustOptions::CLOSED_LOOP,
        ..PlannerOptions::default()
    };
    let mut controller = MpcController::new(Planner::new(options).unwrap());
    // 5 cm outside the right edge (the tube's right edge is 0.4 m right of the car).
    let mut state: StateVector = scenario.initial_state;
    state[Y] -= 0.45;
    let outside = scenario.tube.distance_outside([state[X], state[Y]]);
    assert!(outside > 0.04, "{outside}");
    let decision = controller.cycle(0, &state, &scenario.tube, true);
    assert_eq!(
        decision.kind,
        CommandKind::Recovery,
        "{:?}",
        decision.failure
    );
    assert!(decision.brake_request);
    assert!(
        decision.plan.is_none(),
        "a recovery is never a verified plan"
    );
    assert!(decision.rates.iter().all(|r| r.is_finite()));
}

/// A planner whose model has too little grip for any lane change: the full
/// problem is infeasible with the car inside the tube.
fn low_grip_controller() -> (MpcController, Planner, Scenario) {
    let scenario = scenario();
    let mut options = PlannerOptions {
        robust: RobustOptions::CLOSED_LOOP,
        ..PlannerOptions::default()
    };
    for tire in [
        &mut options.params.front_tire,
        &mut options.params.rear_tire,
    ] {
        tire.friction_mu = 0.3;
    }
    let controller = MpcController::new(Planner::new(options.clone()).unwrap());
    (controller, Planner::new(options).unwrap(), scenario)
}

#[test]
fn an_infeasible_problem_with_the_car_inside_recovers_from_the_same_solve() {
    let (mut controller, mut planner, scenario) = low_grip_controller();
    let state = scenario.initial_state;
    assert!(scenario.tube.distance_outside([state[X], state[Y]]) <= 0.0);
    let strict_iterations = match planner.solve(&state, &scenario.tube, None) {
        Err(cis_planner::PlanError::Infeasible { iterations, .. }) => iterations,
        other => panic!("the full problem should be infeasible: {other:?}"),
    };
    let decision = controller.cycle(0, &state, &scenario.tube, true);
    assert_eq!(
        decision.kind,
        CommandKind::Recovery,
        "{:?}",
        decision.failure
    );
    assert!(decision.brake_request);
    // Its least violation is the recovery: no second solve was run.
    assert_eq!(decision.iterations, strict_iterations);

    // The cycle after a recovery solves the recovery problem first.
    let decision = controller.cycle(1, &state, &scenario.tube, true);
    assert_eq!(decision.kind, CommandKind::Recovery);
    let why = decision.failure.unwrap_or_default();
    assert!(
        why.starts_with("recovering since the cycle before"),
        "{why}"
    );
}
