//! Cold solves from a car caught mid-manoeuvre, as a restarted planner
//! finds it: part-way along the seed's plan, then with the steering held
//! (the sim's stale-command behaviour) for a while.

use cis_core::rk4;
use cis_core::road::{generate, RoadSpec};
use cis_core::VehicleParams;
use cis_planner::{Planner, PlannerOptions};

fn caught_mid_manoeuvre(
    after_points: usize,
    held_steps: usize,
) -> (cis_core::StateVector, cis_core::DrivableTube) {
    let options = PlannerOptions::default();
    let scenario = generate(&RoadSpec::default(), &options.params).expect("seed");
    let mut planner = Planner::new(options.clone()).expect("planner");
    let plan = planner
        .solve(&scenario.initial_state, &scenario.tube, None)
        .expect("seed plan");
    let mut state = plan.states[after_points];
    let params = VehicleParams::default();
    for _ in 0..held_steps {
        state = rk4::step(&params, &state, &[0.0, 0.0], options.horizon.step_s());
    }
    (state, scenario.tube)
}

#[test]
fn a_cold_solve_from_a_held_steering_mid_manoeuvre_is_verified() {
    // 0.6 s into the manoeuvre, then the sim's 200 ms command timeout with
    // the steering held. (Held 0.4 s, the car cannot get back inside the
    // tube within the slip limit: IPOPT reports the problem infeasible.)
    let (state, tube) = caught_mid_manoeuvre(60, 20);
    let mut planner = Planner::new(PlannerOptions::default()).expect("planner");
    let plan = planner
        .solve(&state, &tube, None)
        .expect("a verified plan from the held state");
    assert!(plan.verdict.feasible);
    assert!(plan.peak_slip_deg <= 8.0);
    eprintln!(
        "held mid-manoeuvre: {} iterations, {:.1} ms, peak {:.3} deg",
        plan.info.iterations,
        plan.info.solve_time_s * 1e3,
        plan.peak_slip_deg
    );
}
