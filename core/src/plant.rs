//! The simulated car: the shared 3-DoF model integrated by RK4 at 1 ms,
//! driven by the latest steering-rate command as a zero-order hold, with
//! the plant–model mismatches that matter: the true vehicle's parameters
//! (per-axle tires, mass, yaw inertia, CG), and a steering actuator with a
//! first-order lag, its own rate limit and an angle offset (bias). Both the
//! `vehicle-sim` process and in-process closed loops run this plant.
//!
//! Braking: a command with a brake request (emergency braking, or a
//! flagged recovery or fallback) applies the brakes, which after
//! their dead time decelerate the car until it stands still. Each axle
//! brakes with what its true tire's friction circle leaves beside its
//! lateral force (the lateral demand first: the steering keeps its grip,
//! as an ABS that keeps the wheels turning does), times the brakes' share:
//! on a straight run the braking check's deceleration with the true
//! friction, less while the car corners. The 3-DoF model divides by the
//! speed and grows stiff as it falls, so below [`STANDSTILL_M_S`] the car
//! counts as stopped and is held where it is.

use serde::{Deserialize, Serialize};

use crate::actuator::LagStep;
use crate::braking::DEFAULT_DELAY_S;
use crate::state::{StateVector, SteeringRates, DELTA_F, DELTA_R, OMEGA, U, V};
use crate::{model, rk4};
use crate::{SteeringLimits, VehicleParams};

/// The steering actuator of the plant, per axle `[front, rear]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ActuatorSettings {
    /// Time constant of the first-order lag from the commanded to the
    /// actual steering rate, s; 0 = ideal.
    pub lag_s: f64,
    /// The actuator's own rate limit, rad/s: commands beyond it are clamped
    /// (counted). The default is the planner's steering limits.
    pub rate_limit_rad_s: [f64; 2],
    /// Steering offset, rad: the wheels point `bias_rad` away from what the
    /// steering sensor reports (the state's steering angles are the wheels';
    /// [`Plant::sensed_state`] is what the sensor reads).
    pub bias_rad: [f64; 2],
}

impl Default for ActuatorSettings {
    fn default() -> Self {
        let limits = SteeringLimits::default();
        Self {
            lag_s: 0.0,
            rate_limit_rad_s: [limits.front_rate_max_rad_s, limits.rear_rate_max_rad_s],
            bias_rad: [0.0, 0.0],
        }
    }
}

/// The speed below which a braking car counts as stopped, m/s. The held
/// state keeps this speed (with no lateral motion), so that it stays a
/// valid model state (`u > 0`) for everything that reads it; the car no
/// longer moves.
pub const STANDSTILL_M_S: f64 = 0.5;

/// The plant's brakes, applied by every command with a brake request.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BrakeSettings {
    /// The share of the true tires' friction the brakes use (1 = full ABS braking).
    pub deceleration_fraction: f64,
    /// Dead time from the first braking command to full deceleration, s.
    pub delay_s: f64,
}

impl Default for BrakeSettings {
    fn default() -> Self {
        Self {
            deceleration_fraction: 1.0,
            delay_s: DEFAULT_DELAY_S,
        }
    }
}

/// Plant settings; the defaults equal the planner's model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlantSettings {
    /// The true vehicle.
    pub params: VehicleParams,
    /// Steering angle limits (the steering rack's stops, on the sensed angle).
    pub limits: SteeringLimits,
    pub actuator: ActuatorSettings,
    /// RK4 step, s.
    pub step_s: f64,
    /// A command older than this is stale: the plant holds the steering angles.
    pub command_timeout_s: f64,
    /// Front-only steering locks the rear wheels.
    pub four_wheel: bool,
    #[serde(default)]
    pub brakes: BrakeSettings,
}

impl Default for PlantSettings {
    fn default() -> Self {
        Self {
            params: VehicleParams::default(),
            limits: SteeringLimits::default(),
            actuator: ActuatorSettings::default(),
            step_s: 1e-3,
            command_timeout_s: 0.2,
            four_wheel: false,
            brakes: BrakeSettings::default(),
        }
    }
}

/// Counters of what the plant had to correct.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct PlantCounters {
    /// Commands with a rate beyond the rate limit (clamped).
    pub clamped_rates: u64,
    /// Integration steps where the angle limit stopped the steering.
    pub angle_limited_steps: u64,
    /// Commands with non-finite values (ignored).
    pub rejected_commands: u64,
    /// Integration steps with the brakes decelerating the car.
    #[serde(default)]
    pub braking_steps: u64,
}

#[derive(Debug, Clone)]
pub struct Plant {
    settings: PlantSettings,
    lag: LagStep,
    state: StateVector,
    time_s: f64,
    commanded: SteeringRates,
    actual_rates: SteeringRates,
    last_command_s: Option<f64>,
    /// Since when the brakes are applied, s (none: released).
    braking_since_s: Option<f64>,
    stopped: bool,
    pub counters: PlantCounters,
}

impl Plant {
    /// A plant at `initial_state`, the true state (its steering angles are
    /// the wheels', so with a bias the sensor reads them offset).
    pub fn new(settings: PlantSettings, initial_state: StateVector) -> Self {
        Self {
            lag: LagStep::new(settings.actuator.lag_s, settings.step_s),
            state: initial_state,
            time_s: 0.0,
            commanded: [0.0, 0.0],
            actual_rates: [0.0, 0.0],
            last_command_s: None,
            braking_since_s: None,
            stopped: false,
            settings,
            counters: PlantCounters::default(),
        }
    }

    pub fn settings(&self) -> &PlantSettings {
        &self.settings
    }

    /// The true state: what the sim's verdict judges.
    pub fn state(&self) -> &StateVector {
        &self.state
    }

    /// The true state with the steering angles the steering sensor reads
    /// (the wheels' angles less the bias): what a sensor measures.
    pub fn sensed_state(&self) -> StateVector {
        let mut sensed = self.state;
        sensed[DELTA_F] -= self.settings.actuator.bias_rad[0];
        sensed[DELTA_R] -= self.settings.actuator.bias_rad[1];
        sensed
    }

    /// The actuator's actual steering rates now, rad/s (the commanded ones
    /// through the lag; equal to the command without lag).
    pub fn actual_rates(&self) -> SteeringRates {
        self.actual_rates
    }

    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    /// True when commands have stopped arriving for longer than the timeout
    /// (after at least one command): the plant holds the steering.
    pub fn command_stale(&self) -> bool {
        self.last_command_s
            .is_some_and(|t| self.time_s - t > self.settings.command_timeout_s + 1e-9)
    }

    /// Applies a steering-rate command from now on, clamped to the
    /// actuator's rate limits (counted). Non-finite commands are ignored and
    /// counted.
    pub fn command(&mut self, rates: SteeringRates) {
        if !(rates[0].is_finite() && rates[1].is_finite()) {
            self.counters.rejected_commands += 1;
            return;
        }
        let rate_limit = self.settings.actuator.rate_limit_rad_s;
        let maxima = [
            rate_limit[0],
            if self.settings.four_wheel {
                rate_limit[1]
            } else {
                0.0
            },
        ];
        let mut clamped = false;
        for axis in 0..2 {
            let limited = rates[axis].clamp(-maxima[axis], maxima[axis]);
            // A front-only plant clamps any rear command to zero (counted).
            clamped |= (limited - rates[axis]).abs() > 1e-12;
            self.commanded[axis] = limited;
        }
        if clamped {
            self.counters.clamped_rates += 1;
        }
        self.last_command_s = Some(self.time_s);
    }

    /// Applies (`true`) or releases the brakes from now on. Applying them
    /// again while applied keeps the time they came on (their dead time
    /// runs once).
    pub fn brake(&mut self, on: bool) {
        self.braking_since_s = if on {
            Some(self.braking_since_s.unwrap_or(self.time_s))
        } else {
            None
        };
    }

    /// Whether the brakes are decelerating the car now (past their dead
    /// time, and the car not yet stopped).
    pub fn braking(&self) -> bool {
        !self.stopped
            && self
                .braking_since_s
                .is_some_and(|since| self.time_s - since >= self.settings.brakes.delay_s - 1e-9)
    }

    /// Whether the car has braked to a standstill ([`STANDSTILL_M_S`]).
    pub fn stopped(&self) -> bool {
        self.stopped
    }

    /// Integrates `duration_s` of time (a whole number of steps).
    pub fn advance(&mut self, duration_s: f64) {
        let steps = (duration_s / self.settings.step_s).round() as usize;
        for _ in 0..steps {
            self.step();
        }
    }

    fn step(&mut self) {
        let h = self.settings.step_s;
        if self.stopped {
            self.time_s += h;
            return;
        }
        let braking = self.braking();
        let target = if self.command_stale() {
            [0.0, 0.0]
        } else {
            self.commanded
        };
        // The step's mean actual rate moves the angle; the end rate is the
        // actuator's state for the next step.
        let (mut rates, mut end_rates) = self.lag.advance(&self.actual_rates, &target);
        // Stop the steering at its angle limits (the rack's, on the sensed angle).
        let limits = &self.settings.limits;
        let maxima = [limits.front_max_rad, limits.rear_max_rad];
        let bias = self.settings.actuator.bias_rad;
        for (axis, index) in [DELTA_F, DELTA_R].into_iter().enumerate() {
            let next = self.state[index] - bias[axis] + rates[axis] * h;
            if next.abs() > maxima[axis] {
                rates[axis] = (maxima[axis].copysign(next) + bias[axis] - self.state[index]) / h;
                // At the stop the rack does not move on outwards.
                if end_rates[axis] * next > 0.0 {
                    end_rates[axis] = 0.0;
                }
                self.counters.angle_limited_steps += 1;
            }
        }
        self.actual_rates = end_rates;
        // The step's braking force: what the friction circles leave at its start.
        let deceleration_m_s2 = if braking {
            self.settings.brakes.deceleration_fraction
                * model::longitudinal_grip_left_n(&self.settings.params, &self.state)
                / self.settings.params.mass_kg
        } else {
            0.0
        };
        self.state = rk4::step(&self.settings.params, &self.state, &rates, h);
        self.time_s += h;
        if braking {
            // The model holds u constant: the brakes change it between steps.
            self.counters.braking_steps += 1;
            self.state[U] -= deceleration_m_s2 * h;
            if self.state[U] <= STANDSTILL_M_S {
                self.state[U] = STANDSTILL_M_S;
                self.state[V] = 0.0;
                self.state[OMEGA] = 0.0;
                self.stopped = true;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::steady::steady_cornering;

    fn cornering() -> StateVector {
        steady_cornering(&VehicleParams::default(), 35.0, -1.0 / 500.0)
            .unwrap()
            .state_at_origin(35.0)
    }

    #[test]
    fn one_ms_plant_matches_the_planning_model() {
        // The same controls through the 10 ms planning RK4 and the 1 ms plant.
        let params = VehicleParams::default();
        let mut plant = Plant::new(PlantSettings::default(), cornering());
        let mut model = cornering();
        for interval in 0..10 {
            let rates = [0.2 * (interval as f64 * 0.7).sin(), 0.0];
            plant.command(rates);
            plant.advance(0.1);
            for _ in 0..10 {
                model = rk4::step(&params, &model, &rates, 0.01);
            }
        }
        let gap = (plant.state()[0] - model[0]).hypot(plant.state()[1] - model[1]);
        assert!(gap < 1e-4, "plant and model differ by {gap} m after 1 s");
    }

    #[test]
    fn rates_are_clamped_and_counted() {
        let mut plant = Plant::new(PlantSettings::default(), cornering());
        plant.command([10.0, 0.0]);
        assert_eq!(plant.counters.clamped_rates, 1);
        plant.command([f64::NAN, 0.0]);
        assert_eq!(plant.counters.rejected_commands, 1);
        plant.advance(0.1);
        let expected = cornering()[DELTA_F] + 0.1 * 70f64.to_radians();
        assert!((plant.state()[DELTA_F] - expected).abs() < 1e-9);
    }

    #[test]
    fn stale_commands_hold_the_steering() {
        let mut plant = Plant::new(PlantSettings::default(), cornering());
        plant.command([0.1, 0.0]);
        plant.advance(0.2);
        assert!(!plant.command_stale());
        let held = plant.state()[DELTA_F];
        plant.advance(0.3);
        assert!(plant.command_stale());
        // 0.2 s of the rate, then the angle is held (within one step of the timeout).
        assert!((plant.state()[DELTA_F] - held).abs() < 0.1 * 2e-3);
    }

    fn with_actuator(actuator: ActuatorSettings) -> PlantSettings {
        PlantSettings {
            actuator,
            ..PlantSettings::default()
        }
    }

    #[test]
    fn the_lag_follows_the_exact_discretisation() {
        let lag_s = 0.05;
        let settings = with_actuator(ActuatorSettings {
            lag_s,
            ..ActuatorSettings::default()
        });
        let mut plant = Plant::new(settings, cornering());
        let command = [0.5, 0.0];
        plant.command(command);
        plant.advance(0.03);
        // The same 30 steps of LagStep by hand: the rate and the angle moved.
        let step = LagStep::new(lag_s, 1e-3);
        let (mut rate, mut angle) = ([0.0, 0.0], cornering()[DELTA_F]);
        for _ in 0..30 {
            let (mean, end) = step.advance(&rate, &command);
            angle += mean[0] * 1e-3;
            rate = end;
        }
        assert_eq!(plant.actual_rates(), rate);
        assert!((plant.state()[DELTA_F] - angle).abs() < 1e-12);
        // After 30 ms of a 50 ms lag the rate is 1 - exp(-0.6) of the command.
        let expected = 0.5 * (1.0 - (-0.6f64).exp());
        assert!((plant.actual_rates()[0] - expected).abs() < 1e-12);
        // And the lagged car lags an ideal one.
        let mut ideal = Plant::new(PlantSettings::default(), cornering());
        ideal.command(command);
        ideal.advance(0.03);
        assert!(ideal.state()[DELTA_F] - plant.state()[DELTA_F] > 0.005);
    }

    #[test]
    fn a_bias_turns_the_wheels_away_from_the_sensor() {
        let bias = 0.2f64.to_radians();
        let settings = with_actuator(ActuatorSettings {
            bias_rad: [bias, 0.0],
            ..ActuatorSettings::default()
        });
        // The same wheel angles: the sensor reads them less the bias.
        let mut plant = Plant::new(settings, cornering());
        assert_eq!(plant.sensed_state()[DELTA_F], cornering()[DELTA_F] - bias);
        assert_eq!(plant.sensed_state()[..DELTA_F], cornering()[..DELTA_F]);
        // The rack stops on the sensed angle: the wheels go bias beyond it.
        for _ in 0..10 {
            plant.command([1.0, 0.0]);
            plant.advance(0.1);
        }
        let stop = SteeringLimits::default().front_max_rad;
        assert!((plant.sensed_state()[DELTA_F] - stop).abs() < 1e-12);
        assert!((plant.state()[DELTA_F] - (stop + bias)).abs() < 1e-12);
        assert!(plant.counters.angle_limited_steps > 0);
    }

    #[test]
    fn the_actuator_has_its_own_rate_limit() {
        let slow = 20f64.to_radians();
        let settings = with_actuator(ActuatorSettings {
            rate_limit_rad_s: [slow, 0.0],
            ..ActuatorSettings::default()
        });
        let mut plant = Plant::new(settings, cornering());
        // 30 deg/s is within the planner's limits but beyond this actuator's.
        plant.command([30f64.to_radians(), 0.0]);
        assert_eq!(plant.counters.clamped_rates, 1);
        plant.advance(0.1);
        let expected = cornering()[DELTA_F] + 0.1 * slow;
        assert!((plant.state()[DELTA_F] - expected).abs() < 1e-12);
    }

    #[test]
    fn a_true_vehicle_with_less_grip_leaves_the_model() {
        // The same controls on a plant at mu 0.6 with 15 % more mass.
        let params = VehicleParams::default()
            .with_friction(0.6)
            .with_mass(1982.0 * 1.15);
        let settings = PlantSettings {
            params,
            ..PlantSettings::default()
        };
        let mut plant = Plant::new(settings, cornering());
        let mut nominal = Plant::new(PlantSettings::default(), cornering());
        for p in [&mut plant, &mut nominal] {
            p.command([0.1, 0.0]);
            p.advance(1.0);
        }
        let gap = (plant.state()[1] - nominal.state()[1]).abs();
        assert!(gap > 0.05, "mismatch moved the car by only {gap} m");
    }

    /// Distance along the path from `a` to `b` on a straight road (x).
    fn travel(a: &StateVector, b: &StateVector) -> f64 {
        (b[0] - a[0]).hypot(b[1] - a[1])
    }

    #[test]
    fn the_brakes_stop_the_car_where_the_braking_check_says() {
        // Straight ahead at 30 m/s on a plant with mu 0.8: the stopping
        // distance is the dead time at speed plus v^2 / (2 a).
        let mut start = [0.0; crate::state::NX];
        start[U] = 30.0;
        let params = VehicleParams::default().with_friction(0.8);
        let settings = PlantSettings {
            params,
            ..PlantSettings::default()
        };
        let mut plant = Plant::new(settings, start);
        plant.command([0.0, 0.0]);
        plant.brake(true);
        plant.advance(0.1);
        assert!(!plant.braking(), "braking within the dead time");
        assert_eq!(plant.state()[U], 30.0);
        plant.brake(true); // again: the dead time runs once
        plant.advance(0.1);
        assert!(plant.braking());
        plant.advance(5.0);
        assert!(plant.stopped());
        let model =
            crate::braking::BrakingModel::for_vehicle(&params, 1.0, DEFAULT_DELAY_S).unwrap();
        let expected = model.stopping_distance_m(30.0).unwrap();
        let travelled = travel(&start, plant.state());
        // The held speed's last few cm are not travelled.
        assert!(
            (travelled - expected).abs() < 0.05,
            "stopped after {travelled} m, the braking check says {expected} m"
        );
        let held = *plant.state();
        plant.advance(1.0);
        assert_eq!(*plant.state(), held, "a stopped car moved");
        assert_eq!(held[U], STANDSTILL_M_S);
        assert!(plant.counters.braking_steps > 3000);
    }

    #[test]
    fn a_cornering_car_brakes_with_what_its_friction_circles_leave() {
        // Steady cornering at 35 m/s on r = 500 m: each axle's lateral force
        // is its load times 2.45 m/s^2, so the brakes get
        // sqrt(7.848^2 - 2.45^2) m/s^2, the braking check's figure on that
        // curve, not the straight-line 7.848.
        let mut plant = Plant::new(PlantSettings::default(), cornering());
        plant.brake(true);
        plant.advance(DEFAULT_DELAY_S);
        let before = plant.state()[U];
        plant.advance(0.001);
        let measured = (before - plant.state()[U]) / 0.001;
        let model =
            crate::braking::BrakingModel::for_vehicle(&VehicleParams::default(), 1.0, 0.0).unwrap();
        let on_curve = model.deceleration_on_curve_m_s2(before, 1.0 / 500.0);
        assert!(
            (measured - on_curve).abs() < 0.01 * on_curve,
            "{measured} against {on_curve} m/s^2"
        );
        assert!(on_curve < model.deceleration_m_s2() - 0.3, "{on_curve}");
        // Straight ahead the whole circle brakes.
        let mut start = [0.0; crate::state::NX];
        start[U] = 35.0;
        let mut plant = Plant::new(PlantSettings::default(), start);
        plant.brake(true);
        plant.advance(DEFAULT_DELAY_S + 0.001);
        let measured = (35.0 - plant.state()[U]) / 0.001;
        assert!(
            (measured - model.deceleration_m_s2()).abs() < 1e-9,
            "{measured}"
        );
    }

    #[test]
    fn released_brakes_keep_the_speed_and_rearm_their_dead_time() {
        let mut plant = Plant::new(PlantSettings::default(), cornering());
        plant.brake(true);
        plant.advance(0.3);
        let slowed = plant.state()[U];
        assert!(slowed < 35.0 - 0.5, "{slowed}");
        plant.brake(false);
        plant.advance(0.1);
        assert_eq!(plant.state()[U], slowed);
        plant.brake(true);
        plant.advance(0.1);
        assert_eq!(plant.state()[U], slowed, "the dead time did not run again");
    }
}
