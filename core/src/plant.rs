//! The simulated car: the shared 3-DoF model integrated by RK4 at 1 ms,
//! driven by the latest steering-rate command as a zero-order hold within
//! the steering limits, with optional plant–model mismatch (friction, mass,
//! a first-order steering-actuator lag).

use crate::rk4;
use crate::state::{StateVector, SteeringRates, DELTA_F, DELTA_R};
use crate::{SteeringLimits, VehicleParams};

/// Plant settings; the defaults equal the planner's model.
#[derive(Debug, Clone, PartialEq)]
pub struct PlantSettings {
    pub params: VehicleParams,
    pub limits: SteeringLimits,
    /// RK4 step, s.
    pub step_s: f64,
    /// Time constant of the steering actuator (first-order lag on the rate), s; 0 = ideal.
    pub actuator_lag_s: f64,
    /// A command older than this is stale: the plant holds the steering angles.
    pub command_timeout_s: f64,
    /// Front-only steering locks the rear wheels.
    pub four_wheel: bool,
}

impl Default for PlantSettings {
    fn default() -> Self {
        Self {
            params: VehicleParams::default(),
            limits: SteeringLimits::default(),
            step_s: 1e-3,
            actuator_lag_s: 0.0,
            command_timeout_s: 0.2,
            four_wheel: false,
        }
    }
}

/// Counters of what the plant had to correct.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PlantCounters {
    /// Commands with a rate beyond the rate limit (clamped).
    pub clamped_rates: u64,
    /// Integration steps where the angle limit stopped the steering.
    pub angle_limited_steps: u64,
    /// Commands with non-finite values (ignored).
    pub rejected_commands: u64,
}

#[derive(Debug, Clone)]
pub struct Plant {
    settings: PlantSettings,
    state: StateVector,
    time_s: f64,
    commanded: SteeringRates,
    actual_rates: SteeringRates,
    last_command_s: Option<f64>,
    pub counters: PlantCounters,
}

impl Plant {
    pub fn new(settings: PlantSettings, initial_state: StateVector) -> Self {
        Self {
            settings,
            state: initial_state,
            time_s: 0.0,
            commanded: [0.0, 0.0],
            actual_rates: [0.0, 0.0],
            last_command_s: None,
            counters: PlantCounters::default(),
        }
    }

    pub fn state(&self) -> &StateVector {
        &self.state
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

    /// Applies a steering-rate command from now on, clamped to the rate
    /// limits (counted). Non-finite commands are ignored and counted.
    pub fn command(&mut self, rates: SteeringRates) {
        if !(rates[0].is_finite() && rates[1].is_finite()) {
            self.counters.rejected_commands += 1;
            return;
        }
        let limits = &self.settings.limits;
        let maxima = [
            limits.front_rate_max_rad_s,
            if self.settings.four_wheel {
                limits.rear_rate_max_rad_s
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

    /// Integrates `duration_s` of time (a whole number of steps).
    pub fn advance(&mut self, duration_s: f64) {
        let steps = (duration_s / self.settings.step_s).round() as usize;
        for _ in 0..steps {
            self.step();
        }
    }

    fn step(&mut self) {
        let h = self.settings.step_s;
        let target = if self.command_stale() {
            [0.0, 0.0]
        } else {
            self.commanded
        };
        let lag = self.settings.actuator_lag_s;
        for axis in 0..2 {
            self.actual_rates[axis] = if lag > 0.0 {
                self.actual_rates[axis]
                    + (target[axis] - self.actual_rates[axis]) * (h / lag).min(1.0)
            } else {
                target[axis]
            };
        }
        // Stop the steering at its angle limits.
        let limits = &self.settings.limits;
        let maxima = [limits.front_max_rad, limits.rear_max_rad];
        let mut rates = self.actual_rates;
        for (axis, index) in [DELTA_F, DELTA_R].into_iter().enumerate() {
            let next = self.state[index] + rates[axis] * h;
            if next.abs() > maxima[axis] {
                rates[axis] = (maxima[axis].copysign(next) - self.state[index]) / h;
                self.counters.angle_limited_steps += 1;
            }
        }
        self.state = rk4::step(&self.settings.params, &self.state, &rates, h);
        self.time_s += h;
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
}
