//! Lane keeping for the braking command: while the car brakes in its lane,
//! the steering follows the lane at the falling speed.
//!
//! A constant steering angle does not hold a slowing car in a curve: the
//! body slip of steady cornering (rearward lateral velocity at speed)
//! fades as the car slows, which turns its course into the curve. The law
//! is steady cornering on the lane at the car's speed (feedforward) plus a
//! Stanley-type correction of the front angle for the course error and the
//! offset, the latter softened at low speed. The rate that reaches the
//! target angle over one cycle is commanded, within the rate limits.

use cis_core::lane::LaneCentre;
use cis_core::state::{StateVector, SteeringRates, DELTA_F, DELTA_R, U};
use cis_core::steady::steady_cornering;
use cis_core::{SteeringLimits, VehicleParams};

/// Front steering per radian of course error (into the lane's direction).
const COURSE_GAIN: f64 = 0.5;
/// Front steering `atan(OFFSET_GAIN * offset / (u + SOFT_SPEED))`, 1/s.
const OFFSET_GAIN_1_S: f64 = 1.0;
const SOFT_SPEED_M_S: f64 = 2.0;

/// The steering rates that hold the car in `lane` over the next `cycle_s`:
/// `axes` is 1 for front-only steering, 2 for four-wheel.
pub fn lane_keeping_rates(
    params: &VehicleParams,
    limits: &SteeringLimits,
    axes: usize,
    state: &StateVector,
    lane: &LaneCentre,
    cycle_s: f64,
) -> SteeringRates {
    let curvature_1_m = lane.curvature_1_m();
    let (front_ff, rear_ff) = match steady_cornering(params, state[U], curvature_1_m) {
        Ok(steady) => (steady.delta_f_rad, steady.delta_r_rad),
        // Off the tires' steady range (or a bad speed): the kinematic angle.
        Err(_) => (
            (params.front_axle_m + params.rear_axle_m) * curvature_1_m,
            0.0,
        ),
    };
    let residuals = lane.terminal_residuals(state);
    let correction = -COURSE_GAIN * residuals.course_error_rad
        - (OFFSET_GAIN_1_S * residuals.offset_m / (state[U].max(0.0) + SOFT_SPEED_M_S)).atan();
    let targets = [
        (front_ff + correction).clamp(-limits.front_max_rad, limits.front_max_rad),
        rear_ff.clamp(-limits.rear_max_rad, limits.rear_max_rad),
    ];
    let rate_max = [limits.front_rate_max_rad_s, limits.rear_rate_max_rad_s];
    let mut rates = [0.0, 0.0];
    for (axis, index) in [DELTA_F, DELTA_R].into_iter().enumerate().take(axes) {
        let rate =
            ((targets[axis] - state[index]) / cycle_s).clamp(-rate_max[axis], rate_max[axis]);
        rates[axis] = if rate.is_finite() { rate } else { 0.0 };
    }
    rates
}

#[cfg(test)]
mod tests {
    use super::*;
    use cis_core::plant::{BrakeSettings, Plant, PlantSettings};
    use cis_core::state::{X, Y};

    /// A car in steady cornering on a 500 m right-hand curve braking to a
    /// standstill: with the law it stays within a few cm of the lane's
    /// centre; with the steering held it drifts into the curve.
    fn braking_offset_m(keep_lane: bool) -> f64 {
        let params = VehicleParams::default();
        let radius_m = 500.0;
        let steady = steady_cornering(&params, 35.0, -1.0 / radius_m).unwrap();
        let start = steady.state_at_origin(35.0);
        let lane = LaneCentre::Arc {
            centre_m: [0.0, -radius_m],
            radius_m,
            clockwise: true,
        };
        let settings = PlantSettings {
            brakes: BrakeSettings::default(),
            ..PlantSettings::default()
        };
        let mut plant = Plant::new(settings, start);
        plant.brake(true);
        let mut worst: f64 = 0.0;
        while !plant.stopped() {
            let rates = if keep_lane {
                let limits = SteeringLimits::default();
                lane_keeping_rates(&params, &limits, 1, plant.state(), &lane, 0.1)
            } else {
                [0.0, 0.0]
            };
            plant.command(rates);
            plant.advance(0.1);
            let s = plant.state();
            let offset = (s[X] - 0.0).hypot(s[Y] + radius_m) - radius_m;
            worst = worst.max(offset.abs());
        }
        worst
    }

    #[test]
    fn a_braking_car_keeps_its_lane() {
        let held = braking_offset_m(false);
        let kept = braking_offset_m(true);
        assert!(held > 0.5, "a held angle drifted only {held} m");
        assert!(kept < 0.1, "the law let the car drift {kept} m");
    }
}
