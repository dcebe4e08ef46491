//! The verifier must reject plans that break a constraint, and report the
//! constraint that broke.

use cis_core::road::{generate, RoadSpec};
use cis_core::verify::{verify, Constraint, VerifierSetup};
use cis_core::{Horizon, SteeringLimits, VehicleParams, VerifierTolerances};

fn check(controls: &[[f64; 2]]) -> Result<cis_core::Verdict, cis_core::verify::VerifyError> {
    let params = VehicleParams::default();
    let scenario = generate(&RoadSpec::default(), &params).unwrap();
    let setup = VerifierSetup {
        params: &params,
        limits: &SteeringLimits::default(),
        horizon: &Horizon::default(),
        tube: &scenario.tube,
        four_wheel: false,
        tolerances: &VerifierTolerances::default(),
    };
    verify(&setup, &scenario.initial_state, controls)
}

#[test]
fn holding_the_lane_hits_the_obstacle() {
    // Zero steering rate keeps the steady cornering: the car stays in the host
    // lane and drives into the obstacle's part of the tube.
    let verdict = check(&[[0.0, 0.0]; 30]).unwrap();
    assert!(!verdict.feasible);
    let tube = verdict
        .margins
        .iter()
        .find(|m| m.constraint == Constraint::Tube)
        .unwrap();
    assert!(tube.is_violated(), "{tube}");
    // The end is in the wrong lane, 3.7 m from the target centre.
    let offset = verdict
        .margins
        .iter()
        .find(|m| m.constraint == Constraint::TerminalOffset)
        .unwrap();
    assert!((offset.excess - 3.7).abs() < 0.05, "{offset}");
    // Steady cornering on 500 m: a constant 1.1 degrees of slip.
    assert!(verdict.peak_slip_deg > 1.0 && verdict.peak_slip_deg < 1.2);
}

#[test]
fn excessive_rates_are_reported() {
    let mut controls = [[0.0, 0.0]; 30];
    controls[3][0] = 80f64.to_radians();
    let verdict = check(&controls).unwrap();
    let rate = verdict
        .margins
        .iter()
        .find(|m| m.constraint == Constraint::FrontSteeringRate)
        .unwrap();
    assert!(rate.is_violated() && rate.at == 3);
    assert!(verdict.largest_violation().is_some());
}

#[test]
fn wrong_length_is_an_error() {
    assert!(check(&[[0.0, 0.0]; 29]).is_err());
    let mut nan = [[0.0, 0.0]; 30];
    nan[4][0] = f64::NAN;
    assert!(check(&nan).is_err());
}
