//! The steering actuator: a first-order lag between the commanded and the
//! actual steering rate, `r' = (c - r) / tau`, per axle. The plant, the
//! planner's prediction and the verifier step it with the same exact
//! discretisation, so a plan made with the true lag is re-simulated as the
//! car executes it. A lag of 0 is the ideal actuator (the seed's model).

use crate::state::SteeringRates;

/// One integration step of the lag: with the command held over a step of
/// length h, the actual rate's mean over the step and its value at the end
/// are both affine in the rate at the start and the command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LagStep {
    /// Weight of the command in the step's mean rate (1 for no lag).
    pub mean_command_weight: f64,
    /// Weight of the start rate in the end rate, `exp(-h / tau)` (0 for no lag).
    pub decay: f64,
}

impl LagStep {
    /// The step of length `step_s` for time constant `lag_s` (>= 0; a
    /// negative or non-finite lag is the caller's error and counts as 0).
    pub fn new(lag_s: f64, step_s: f64) -> Self {
        if !(lag_s.is_finite() && lag_s > 0.0) {
            return Self::IDEAL;
        }
        let ratio = step_s / lag_s;
        let decay = (-ratio).exp();
        if decay == 0.0 {
            return Self::IDEAL; // a lag far below the step
        }
        // Mean of c + (r - c) exp(-t / tau) over [0, h]: the start rate
        // keeps the fraction (tau / h)(1 - exp(-h / tau)).
        let start_share = -(-ratio).exp_m1() / ratio;
        Self {
            mean_command_weight: 1.0 - start_share,
            decay,
        }
    }

    /// The ideal actuator: the actual rate is the command.
    pub const IDEAL: Self = Self {
        mean_command_weight: 1.0,
        decay: 0.0,
    };

    pub fn is_ideal(&self) -> bool {
        self.decay == 0.0
    }

    /// The mean actual rate over the step (what moves the steering angle)
    /// and the actual rate at its end, from the rate at its start.
    pub fn advance(
        &self,
        start: &SteeringRates,
        command: &SteeringRates,
    ) -> (SteeringRates, SteeringRates) {
        let a = self.mean_command_weight;
        let b = self.decay;
        let mean = [0, 1].map(|i| a * command[i] + (1.0 - a) * start[i]);
        let end = [0, 1].map(|i| (1.0 - b) * command[i] + b * start[i]);
        (mean, end)
    }
}

/// The actuator as a prediction assumes it: the lag and the actual
/// steering rates when the prediction starts.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ActuatorModel {
    pub lag_s: f64,
    pub start_rates: SteeringRates,
}

impl ActuatorModel {
    /// The seed's ideal actuator.
    pub const IDEAL: Self = Self {
        lag_s: 0.0,
        start_rates: [0.0, 0.0],
    };

    /// The actual rates after `duration_s` of a held `command`.
    pub fn rates_after(&self, command: &SteeringRates, duration_s: f64) -> SteeringRates {
        LagStep::new(self.lag_s, duration_s)
            .advance(&self.start_rates, command)
            .1
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn no_lag_passes_the_command_through() {
        let step = LagStep::new(0.0, 0.01);
        assert_eq!(
            step.advance(&[0.3, -0.1], &[1.0, 2.0]),
            ([1.0, 2.0], [1.0, 2.0])
        );
        assert!(step.is_ideal());
    }

    #[test]
    fn mean_and_end_match_a_fine_integration() {
        let (tau, h) = (0.05, 0.01);
        let step = LagStep::new(tau, h);
        let (start, command) = ([0.2, -0.4], [1.0, 0.5]);
        let (mean, end) = step.advance(&start, &command);
        // Euler at 1e-6 s of r' = (c - r) / tau.
        let n = 10_000;
        let dt = h / n as f64;
        for axis in 0..2 {
            let (mut r, mut area) = (start[axis], 0.0);
            for _ in 0..n {
                area += r * dt;
                r += (command[axis] - r) / tau * dt;
            }
            assert!(
                (end[axis] - r).abs() < 1e-5,
                "end {axis}: {} vs {r}",
                end[axis]
            );
            assert!((mean[axis] - area / h).abs() < 1e-5, "mean {axis}");
        }
    }

    #[test]
    fn a_constant_command_is_reached() {
        let step = LagStep::new(0.1, 0.01);
        let mut rate = [0.0, 0.0];
        for _ in 0..200 {
            rate = step.advance(&rate, &[1.0, -1.0]).1;
        }
        assert!((rate[0] - 1.0).abs() < 1e-8 && (rate[1] + 1.0).abs() < 1e-8);
    }
}
