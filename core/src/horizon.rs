//! Time discretisation of the manoeuvre (Sec. III): 30 control intervals of
//! 100 ms, each integrated by 10 RK4 steps of 10 ms.

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Horizon {
    /// Number of piecewise-constant control intervals.
    pub intervals: usize,
    /// Length of one control interval, ms.
    pub interval_ms: u32,
    /// RK4 steps per control interval.
    pub steps_per_interval: usize,
}

impl Default for Horizon {
    fn default() -> Self {
        Self {
            intervals: 30,
            interval_ms: 100,
            steps_per_interval: 10,
        }
    }
}

impl Horizon {
    pub fn interval_s(&self) -> f64 {
        f64::from(self.interval_ms) * 1e-3
    }

    /// RK4 step, s.
    pub fn step_s(&self) -> f64 {
        self.interval_s() / self.steps_per_interval as f64
    }

    /// Number of integration steps; the trajectory has one more point.
    pub fn steps(&self) -> usize {
        self.intervals * self.steps_per_interval
    }

    pub fn duration_s(&self) -> f64 {
        self.interval_s() * self.intervals as f64
    }

    /// Control interval that drives the step from point `step` to `step + 1`.
    pub fn interval_of_step(&self, step: usize) -> usize {
        step / self.steps_per_interval
    }
}
