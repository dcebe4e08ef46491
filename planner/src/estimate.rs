//! Online estimation of what the planner's model gets wrong, from the
//! state stream: the grip of each axle (a friction coefficient that also
//! absorbs mass, inertia and tire-shape errors, since at small slips the
//! lateral force scales with it) and the steering actuator's lag. Each
//! cycle compares where the model says the car should be, from the last
//! cycle's measured state under the command it was given, with where it
//! is measured; the planner then plans with the estimates.
//!
//! The grip is a two-parameter Kalman update on the lateral velocity and
//! yaw rate (forward-difference sensitivities of one interval's
//! simulation); the lag is the best fit of the measured steering-angle
//! increments over the run's commands, searched on a grid.

use cis_core::actuator::LagStep;
use cis_core::rk4;
use cis_core::state::{StateVector, SteeringRates, DELTA_F, OMEGA, V};
use cis_core::{Horizon, VehicleParams};
use serde::{Deserialize, Serialize};

/// What to estimate, and the noise the estimator assumes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EstimatorOptions {
    /// Estimate each axle's friction coefficient.
    pub friction: bool,
    /// Estimate the steering actuator's lag.
    pub lag: bool,
    /// Prior standard deviation of each axle's friction coefficient.
    pub friction_prior_sigma: f64,
    /// Largest lag the search considers, s.
    pub lag_max_s: f64,
    /// Measurement noise of the lateral velocity, m/s, and of the yaw rate, rad/s.
    pub noise_v_m_s: f64,
    pub noise_omega_rad_s: f64,
    /// Plan from the mean of the last interval's published states, each
    /// carried forward to the cycle's start by the model, instead of the
    /// cycle-start state alone (a tenth of the noise's variance).
    pub average_states: bool,
    /// Plan with the estimated grip less this many standard deviations of
    /// its uncertainty: pessimistic while the estimate is young (the big
    /// steering comes first), the estimate itself once it has converged.
    pub friction_confidence_sigmas: f64,
}

impl EstimatorOptions {
    pub const OFF: Self = Self {
        friction: false,
        lag: false,
        friction_prior_sigma: 0.15,
        lag_max_s: 0.1,
        noise_v_m_s: 0.03,
        noise_omega_rad_s: 0.005,
        average_states: false,
        friction_confidence_sigmas: 0.0,
    };

    pub const ON: Self = Self {
        friction: true,
        lag: true,
        average_states: true,
        friction_confidence_sigmas: 0.0,
        ..Self::OFF
    };
}

/// The range an estimated friction coefficient is kept in.
pub const FRICTION_RANGE: (f64, f64) = (0.3, 1.5);

/// Commands kept for the actuator's replay: older ones have decayed.
const HISTORY_CYCLES: usize = 60;

#[derive(Debug, Clone, Copy)]
struct Observation {
    cycle: u64,
    measured: StateVector,
    command: Option<SteeringRates>,
}

/// The estimator's state over a run.
#[derive(Debug, Clone)]
pub struct PlantEstimator {
    options: EstimatorOptions,
    nominal: VehicleParams,
    step_s: f64,
    steps_per_interval: usize,
    history: Vec<Observation>,
    /// Published states since the last cycle's start, by 10 ms step.
    samples: Vec<(u64, StateVector)>,
    friction: [f64; 2],
    covariance: [[f64; 2]; 2],
    lag_s: f64,
    /// Lag a caller configured (the start of the search, and the value
    /// when the lag is not estimated).
    configured_lag_s: f64,
}

impl PlantEstimator {
    pub fn new(
        options: EstimatorOptions,
        nominal: VehicleParams,
        horizon: &Horizon,
        lag_s: f64,
    ) -> Self {
        let sigma2 = options.friction_prior_sigma.powi(2);
        Self {
            options,
            nominal,
            step_s: horizon.step_s(),
            steps_per_interval: horizon.steps_per_interval,
            history: Vec::new(),
            samples: Vec::new(),
            friction: [
                nominal.front_tire.friction_mu,
                nominal.rear_tire.friction_mu,
            ],
            covariance: [[sigma2, 0.0], [0.0, sigma2]],
            lag_s,
            configured_lag_s: lag_s,
        }
    }

    /// Forgets the run (a new plant).
    pub fn reset(&mut self) {
        let sigma2 = self.options.friction_prior_sigma.powi(2);
        self.history.clear();
        self.samples.clear();
        self.friction = [
            self.nominal.front_tire.friction_mu,
            self.nominal.rear_tire.friction_mu,
        ];
        self.covariance = [[sigma2, 0.0], [0.0, sigma2]];
        self.lag_s = self.configured_lag_s;
    }

    /// The model to plan with: the estimated grip, less the configured
    /// share of its uncertainty.
    pub fn params(&self) -> VehicleParams {
        let k = self.options.friction_confidence_sigmas;
        let mut params = self.nominal;
        let low = |axle: usize| {
            let mu = self.friction[axle] - k * self.covariance[axle][axle].max(0.0).sqrt();
            mu.clamp(FRICTION_RANGE.0, FRICTION_RANGE.1)
        };
        params.front_tire.friction_mu = low(0);
        params.rear_tire.friction_mu = low(1);
        params
    }

    /// The estimate itself (for the sensitivities and the audit).
    fn estimated_params(&self) -> VehicleParams {
        let mut params = self.nominal;
        params.front_tire.friction_mu = self.friction[0];
        params.rear_tire.friction_mu = self.friction[1];
        params
    }

    pub fn friction(&self) -> [f64; 2] {
        self.friction
    }

    pub fn lag_s(&self) -> f64 {
        self.lag_s
    }

    /// The actuator's actual rates at the start of `cycle`, replaying the
    /// recorded commands through the estimated lag from rest.
    pub fn actuator_rates_at(&self, cycle: u64) -> SteeringRates {
        let before = self.history.iter().take_while(|o| o.cycle < cycle).count();
        self.rates_before(before, self.lag_s)
    }

    /// A published state at integration step `step` (10 ms steps from the
    /// run's start), for the averaging; the cycle-start states too.
    pub fn observe_sample(&mut self, step: u64, measured: &StateVector) {
        if !measured.iter().all(|v| v.is_finite()) || self.samples.iter().any(|(s, _)| *s == step) {
            return;
        }
        self.samples.push((step, *measured));
        let steps = self.steps_per_interval as u64;
        let newest = self.samples.iter().map(|(s, _)| *s).max().unwrap_or(step);
        self.samples
            .retain(|(s, _)| s.saturating_add(2 * steps) >= newest);
    }

    /// The state to plan `cycle` from: with averaging, the mean of the
    /// samples of the interval that ends at its start, each carried there
    /// by the model under the interval's command; else `measured`.
    pub fn planning_state(&self, cycle: u64, measured: &StateVector) -> StateVector {
        let steps = self.steps_per_interval as u64;
        let start_step = cycle.saturating_mul(steps);
        let previous = self
            .history
            .iter()
            .position(|o| o.cycle.checked_add(1) == Some(cycle));
        let command = previous.and_then(|i| self.history[i].command);
        let (Some(i), Some(command), true) = (previous, command, self.options.average_states)
        else {
            return *measured;
        };
        let params = self.estimated_params();
        let lag = LagStep::new(self.lag_s, self.step_s);
        let mut sum = *measured;
        let mut count = 1.0;
        for (step, sample) in &self.samples {
            let Some(ahead) = start_step
                .checked_sub(*step)
                .filter(|a| (1..steps).contains(a))
            else {
                continue;
            };
            // The actual rates at the sample, then carried to the start.
            let mut actual = self.rates_before(i, self.lag_s);
            for _ in 0..steps - ahead {
                actual = lag.advance(&actual, &command).1;
            }
            let mut x = *sample;
            for _ in 0..ahead {
                let (mean, end) = lag.advance(&actual, &command);
                actual = end;
                x = rk4::step(&params, &x, &mean, self.step_s);
            }
            if !consistent(&x, measured) {
                continue; // an outlier, or the model is far off: no averaging
            }
            for (total, value) in sum.iter_mut().zip(&x) {
                *total += value;
            }
            count += 1.0;
        }
        let mean = sum.map(|total| total / count);
        if mean.iter().all(|v| v.is_finite()) {
            mean
        } else {
            *measured
        }
    }

    /// The command sent for `cycle`.
    pub fn record_command(&mut self, cycle: u64, command: SteeringRates) {
        match self.history.iter_mut().rev().find(|o| o.cycle == cycle) {
            Some(o) => o.command = Some(command),
            None => self.push(Observation {
                cycle,
                measured: [f64::NAN; 8],
                command: Some(command),
            }),
        }
    }

    /// The measured state at the start of `cycle`: updates the estimates
    /// from the interval that ended there.
    pub fn observe(&mut self, cycle: u64, measured: &StateVector) {
        match self.history.iter_mut().rev().find(|o| o.cycle == cycle) {
            Some(o) if o.measured[V].is_nan() => o.measured = *measured,
            Some(_) => return, // a repeated state
            None => {
                if self
                    .history
                    .last()
                    .is_some_and(|o| o.cycle.saturating_add(1) < cycle)
                {
                    self.history.clear(); // a gap: the replay would be wrong
                }
                self.push(Observation {
                    cycle,
                    measured: *measured,
                    command: None,
                });
            }
        }
        if self.options.lag {
            self.fit_lag();
        }
        if self.options.friction {
            self.update_friction(cycle);
        }
    }

    fn push(&mut self, observation: Observation) {
        self.history.push(observation);
        if self.history.len() > HISTORY_CYCLES {
            self.history.remove(0);
        }
    }

    /// One interval simulated from observation `i`'s state under its command.
    fn predict(&self, i: usize, params: &VehicleParams, lag_s: f64) -> StateVector {
        let start = &self.history[i];
        let command = self.command_of(i);
        let lag = LagStep::new(lag_s, self.step_s);
        let mut actual = self.rates_before(i, lag_s);
        let mut x = start.measured;
        for _ in 0..self.steps_per_interval {
            let (mean, end) = lag.advance(&actual, &command);
            actual = end;
            x = rk4::step(params, &x, &mean, self.step_s);
        }
        x
    }

    /// The actual rates at observation `i`'s start for lag `lag_s`.
    fn rates_before(&self, i: usize, lag_s: f64) -> SteeringRates {
        let lag = LagStep::new(lag_s, self.step_s * self.steps_per_interval as f64);
        let mut rates = [0.0, 0.0];
        for j in 0..i {
            rates = lag.advance(&rates, &self.command_of(j)).1;
        }
        rates
    }

    /// The command in force during observation `j`'s interval: its own, or
    /// (none recorded: a lost cycle) the last one before, which the plant
    /// holds; rest before the first.
    fn command_of(&self, j: usize) -> SteeringRates {
        self.history[..=j]
            .iter()
            .rev()
            .find_map(|o| o.command)
            .unwrap_or([0.0, 0.0])
    }

    /// The lag on a 5 ms grid whose replay best fits the measured front
    /// steering increments.
    fn fit_lag(&mut self) {
        // Only intervals with both ends measured and the steering moving
        // tell lags apart; without one the current lag stays.
        let informative = self.history.windows(2).any(|w| {
            w[0].measured[DELTA_F].is_finite()
                && w[1].measured[DELTA_F].is_finite()
                && w[0].command.is_some_and(|c| c[0] != 0.0)
        });
        if !informative {
            return;
        }
        let error_of = |lag_s: f64| {
            let interval_s = self.step_s * self.steps_per_interval as f64;
            let step = LagStep::new(lag_s, interval_s);
            let mut rates = [0.0, 0.0];
            let mut error = 0.0;
            for (j, o) in self.history.windows(2).enumerate() {
                let (mean, end) = step.advance(&rates, &self.command_of(j));
                rates = end;
                let increment = o[1].measured[DELTA_F] - o[0].measured[DELTA_F];
                if increment.is_finite() {
                    error += (increment - mean[0] * interval_s).powi(2);
                }
            }
            error
        };
        let candidates = (self.options.lag_max_s.clamp(0.0, 0.5) / 0.005).round() as usize;
        let mut best = (error_of(self.lag_s), self.lag_s);
        for k in 0..=candidates {
            let lag_s = k as f64 * 0.005;
            let error = error_of(lag_s);
            if error < best.0 {
                best = (error, lag_s);
            }
        }
        self.lag_s = best.1;
    }

    /// The Kalman update of both axles' friction from the interval that
    /// ended at `cycle`'s start.
    fn update_friction(&mut self, cycle: u64) {
        let Some(end) = self.history.iter().position(|o| o.cycle == cycle) else {
            return;
        };
        if end == 0 || self.history[end - 1].cycle + 1 != cycle {
            return;
        }
        let i = end - 1;
        let measured = self.history[end].measured;
        let base = self.estimated_params();
        let predicted = self.predict(i, &base, self.lag_s);
        let outputs = |x: &StateVector| [x[V], x[OMEGA]];
        let y = outputs(&measured);
        let y_hat = outputs(&predicted);
        if !(y.iter().chain(&y_hat).all(|v| v.is_finite())) {
            return;
        }
        let epsilon = 0.01;
        let mut jacobian = [[0.0; 2]; 2]; // d output / d friction
        for axle in 0..2 {
            let mut params = base;
            if axle == 0 {
                params.front_tire.friction_mu += epsilon;
            } else {
                params.rear_tire.friction_mu += epsilon;
            }
            let shifted = outputs(&self.predict(i, &params, self.lag_s));
            for row in 0..2 {
                jacobian[row][axle] = (shifted[row] - y_hat[row]) / epsilon;
            }
        }
        let noise = [
            2.0 * self.options.noise_v_m_s.powi(2),
            2.0 * self.options.noise_omega_rad_s.powi(2),
        ];
        kalman_update(
            &mut self.friction,
            &mut self.covariance,
            &jacobian,
            &[y[0] - y_hat[0], y[1] - y_hat[1]],
            &noise,
        );
        for mu in &mut self.friction {
            *mu = mu.clamp(FRICTION_RANGE.0, FRICTION_RANGE.1);
        }
    }
}

/// Whether a sample carried to the cycle's start agrees with the state
/// measured there, to well beyond the noise the estimator assumes.
fn consistent(carried: &StateVector, measured: &StateVector) -> bool {
    use cis_core::state::{PSI, X, Y};
    let position_m = (carried[X] - measured[X]).hypot(carried[Y] - measured[Y]);
    position_m < 0.2
        && (carried[PSI] - measured[PSI]).abs() < 0.02
        && (carried[V] - measured[V]).abs() < 0.2
        && (carried[OMEGA] - measured[OMEGA]).abs() < 0.05
}

/// Innovations beyond this many standard deviations (chi-square with two
/// degrees of freedom, 5 sigma) are outliers: the update skips them.
const INNOVATION_GATE_SQUARED: f64 = 25.0;

/// `theta += K r`, `P = (I - K J) P` with `K = P J' (J P J' + R)^-1`.
fn kalman_update(
    theta: &mut [f64; 2],
    p: &mut [[f64; 2]; 2],
    j: &[[f64; 2]; 2],
    residual: &[f64; 2],
    noise: &[f64; 2],
) {
    let mul = |a: &[[f64; 2]; 2], b: &[[f64; 2]; 2]| {
        let mut out = [[0.0; 2]; 2];
        for r in 0..2 {
            for c in 0..2 {
                out[r][c] = a[r][0] * b[0][c] + a[r][1] * b[1][c];
            }
        }
        out
    };
    let transpose = |a: &[[f64; 2]; 2]| [[a[0][0], a[1][0]], [a[0][1], a[1][1]]];
    let pjt = mul(p, &transpose(j));
    let mut s = mul(j, &pjt);
    s[0][0] += noise[0];
    s[1][1] += noise[1];
    let det = s[0][0] * s[1][1] - s[0][1] * s[1][0];
    if !(det.is_finite() && det.abs() > 1e-300) {
        return;
    }
    let s_inv = [
        [s[1][1] / det, -s[0][1] / det],
        [-s[1][0] / det, s[0][0] / det],
    ];
    let r = residual;
    let mahalanobis = r[0] * (s_inv[0][0] * r[0] + s_inv[0][1] * r[1])
        + r[1] * (s_inv[1][0] * r[0] + s_inv[1][1] * r[1]);
    if mahalanobis.is_nan() || mahalanobis > INNOVATION_GATE_SQUARED {
        return;
    }
    let k = mul(&pjt, &s_inv);
    for r in 0..2 {
        theta[r] += k[r][0] * residual[0] + k[r][1] * residual[1];
    }
    let kj = mul(&k, j);
    let i_minus = [[1.0 - kj[0][0], -kj[0][1]], [-kj[1][0], 1.0 - kj[1][1]]];
    *p = mul(&i_minus, p);
}
