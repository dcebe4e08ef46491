//! Online estimation of what the planner's model gets wrong, from the
//! state stream: the grip of each axle (a friction coefficient that also
//! absorbs tire-shape errors, since the lateral force scales with it), the
//! yaw inertia the tires act against (with the axle loads following the
//! mass, a heavier car turns like a lighter yaw inertia), and the steering
//! actuator's lag. Each cycle compares where the model says the car
//! should be, from the last cycle's measured state under the command it
//! was given, with where it is measured; the planner then plans with the
//! estimates.
//!
//! The grip and inertia are a joint extended Kalman filter with the lateral
//! velocity and yaw rate, stepped with every published state
//! ([`grip_filter`]); the lag is the best fit of the measured
//! steering-angle increments over the run's commands, searched on a grid.

use cis_core::actuator::LagStep;
use cis_core::rk4;
use cis_core::state::{StateVector, SteeringRates, DELTA_F, OMEGA, V};
use cis_core::{Horizon, VehicleParams};
use nalgebra::{SMatrix, SVector};
use serde::{Deserialize, Serialize};

mod grip_filter;
use grip_filter::{FilterNoise, GripFilter};

/// What to estimate, and the noise the estimator assumes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EstimatorOptions {
    /// Estimate each axle's friction coefficient.
    pub friction: bool,
    /// Estimate the effective yaw inertia.
    pub yaw_inertia: bool,
    /// Estimate the steering actuator's lag.
    pub lag: bool,
    /// Prior standard deviation of each axle's friction coefficient.
    pub friction_prior_sigma: f64,
    /// Prior standard deviation of the yaw inertia, relative to the model's.
    pub yaw_inertia_prior_sigma: f64,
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
    /// Plan with the friction estimate moved further below the prior by
    /// this multiple of its drop from the prior, fading as its uncertainty
    /// shrinks: a young estimate falling from the prior is still on its
    /// way down, and the early, large steering needs the grip the car has.
    /// An estimate at or above the prior (the nominal car) is planned as is.
    pub friction_lead: f64,
}

impl EstimatorOptions {
    pub const OFF: Self = Self {
        friction: false,
        yaw_inertia: false,
        lag: false,
        friction_prior_sigma: 0.15,
        yaw_inertia_prior_sigma: 0.15,
        lag_max_s: 0.1,
        noise_v_m_s: 0.03,
        noise_omega_rad_s: 0.005,
        average_states: false,
        friction_confidence_sigmas: 0.0,
        friction_lead: 0.0,
    };

    pub const ON: Self = Self {
        friction: true,
        yaw_inertia: true,
        lag: true,
        average_states: true,
        friction_confidence_sigmas: 0.0,
        friction_lead: 1.0,
        ..Self::OFF
    };

    /// The filter's prior covariance: a parameter that is not estimated
    /// has none, so no update moves it.
    fn prior_covariance(&self) -> Covariance {
        let mu = if self.friction {
            self.friction_prior_sigma.powi(2)
        } else {
            0.0
        };
        let inertia = if self.yaw_inertia {
            self.yaw_inertia_prior_sigma.powi(2)
        } else {
            0.0
        };
        Covariance::from_diagonal(&Grip::new(mu, mu, inertia))
    }
}

/// What the estimator believes of the car, for reports.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ModelEstimate {
    pub mu_front: f64,
    pub mu_rear: f64,
    pub yaw_inertia_kg_m2: f64,
    pub actuator_lag_s: f64,
}

/// The filtered parameters: front and rear friction coefficients, and the
/// yaw inertia relative to the model's.
type Grip = SVector<f64, 3>;
type Covariance = SMatrix<f64, 3, 3>;
const MU_FRONT: usize = 0;
const MU_REAR: usize = 1;
const INERTIA_SCALE: usize = 2;

/// The range an estimated friction coefficient is kept in.
pub const FRICTION_RANGE: (f64, f64) = (0.3, 1.5);

/// The range the estimated yaw inertia is kept in, relative to the model's.
pub const YAW_INERTIA_SCALE_RANGE: (f64, f64) = (0.5, 2.0);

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
    filter: GripFilter,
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
        Self {
            options,
            nominal,
            step_s: horizon.step_s(),
            steps_per_interval: horizon.steps_per_interval,
            history: Vec::new(),
            samples: Vec::new(),
            filter: GripFilter::new(nominal_grip(&nominal), options.prior_covariance()),
            lag_s,
            configured_lag_s: lag_s,
        }
    }

    /// Forgets the run (a new plant).
    pub fn reset(&mut self) {
        self.history.clear();
        self.samples.clear();
        self.filter = GripFilter::new(nominal_grip(&self.nominal), self.options.prior_covariance());
        self.lag_s = self.configured_lag_s;
    }

    /// The model to plan with: the estimated grip, less the configured
    /// share of its uncertainty and its lead, and the estimated yaw inertia.
    pub fn params(&self) -> VehicleParams {
        let k = self.options.friction_confidence_sigmas;
        let estimate = self.filter.grip();
        let covariance = self.filter.grip_covariance();
        let lead = self.options.friction_lead;
        let prior = nominal_grip(&self.nominal);
        let prior_sigma = self.options.friction_prior_sigma;
        let mut cautious = estimate;
        for axle in [MU_FRONT, MU_REAR] {
            let sigma = covariance[(axle, axle)].max(0.0).sqrt();
            // No prior uncertainty: nothing is learnt, nothing to lead.
            let fade = if prior_sigma > 0.0 {
                (sigma / prior_sigma).min(1.0)
            } else {
                0.0
            };
            let drop = (prior[axle] - estimate[axle]).max(0.0);
            cautious[axle] -= k * sigma + lead * drop * fade;
        }
        self.params_for(&clamped(cautious))
    }

    /// The estimate itself (for the sensitivities and the audit).
    fn estimated_params(&self) -> VehicleParams {
        self.params_for(&self.filter.grip())
    }

    fn params_for(&self, grip: &Grip) -> VehicleParams {
        params_with(&self.nominal, grip)
    }

    /// The estimated friction coefficients, front and rear.
    pub fn friction(&self) -> [f64; 2] {
        let grip = self.filter.grip();
        [grip[MU_FRONT], grip[MU_REAR]]
    }

    pub fn estimate(&self) -> ModelEstimate {
        let [mu_front, mu_rear] = self.friction();
        ModelEstimate {
            mu_front,
            mu_rear,
            yaw_inertia_kg_m2: self.yaw_inertia_kg_m2(),
            actuator_lag_s: self.lag_s,
        }
    }

    /// The estimated effective yaw inertia, kg m^2.
    pub fn yaw_inertia_kg_m2(&self) -> f64 {
        self.nominal.yaw_inertia_kg_m2 * self.filter.grip()[INERTIA_SCALE]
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
        if self.options.friction || self.options.yaw_inertia {
            self.filter_sample(step, measured);
        }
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
    }

    fn push(&mut self, observation: Observation) {
        self.history.push(observation);
        if self.history.len() > HISTORY_CYCLES {
            self.history.remove(0);
        }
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

    /// Steps the grip filter to the published state at `step` and
    /// updates it with that state; a first sample, or one after a gap of
    /// more than an interval, restarts the filter's v and omega there.
    fn filter_sample(&mut self, step: u64, measured: &StateVector) {
        let noise = FilterNoise {
            measurement: [self.options.noise_v_m_s, self.options.noise_omega_rad_s],
            process: FILTER_PROCESS_NOISE,
        };
        let last = match self.filter.last_step() {
            Some(last) if step <= last => return, // a repeat or a late sample
            Some(last) if step - last <= self.steps_per_interval as u64 => last,
            _ => return self.filter.restart(step, measured, &noise),
        };
        let nominal = self.nominal;
        for s in last..step {
            let Some(rates) = self.mean_rates_over_step(s) else {
                return self.filter.restart(step, measured, &noise);
            };
            let step_s = self.step_s;
            self.filter.predict(
                |x, grip| rk4::step(&params_with(&nominal, grip), x, &rates, step_s),
                &noise,
            );
        }
        self.filter.update(measured, &noise);
        self.filter.clamp_grip(clamped);
    }

    /// The actuator's mean rates over 10 ms step `step` (from the run's
    /// start) under the estimated lag; `None` before the first command.
    fn mean_rates_over_step(&self, step: u64) -> Option<SteeringRates> {
        let steps = self.steps_per_interval as u64;
        let cycle = step / steps;
        let j = self.history.iter().rposition(|o| o.cycle <= cycle)?;
        let command = self.command_of(j);
        let lag = LagStep::new(self.lag_s, self.step_s);
        let mut actual = self.rates_before(j, self.lag_s);
        for _ in 0..step - cycle * steps {
            actual = lag.advance(&actual, &command).1;
        }
        Some(lag.advance(&actual, &command).0)
    }
}

/// Process noise of the grip filter per step: v (m/s), omega (rad/s), each
/// friction coefficient and the inertia scale.
const FILTER_PROCESS_NOISE: [f64; 5] = [1e-3, 5e-4, 2e-4, 2e-4, 2e-4];

fn params_with(nominal: &VehicleParams, grip: &Grip) -> VehicleParams {
    let mut params = *nominal;
    params.front_tire.friction_mu = grip[MU_FRONT];
    params.rear_tire.friction_mu = grip[MU_REAR];
    params.yaw_inertia_kg_m2 = nominal.yaw_inertia_kg_m2 * grip[INERTIA_SCALE];
    params
}

fn nominal_grip(nominal: &VehicleParams) -> Grip {
    Grip::new(
        nominal.front_tire.friction_mu,
        nominal.rear_tire.friction_mu,
        1.0,
    )
}

fn clamped(mut grip: Grip) -> Grip {
    for axle in [MU_FRONT, MU_REAR] {
        grip[axle] = grip[axle].clamp(FRICTION_RANGE.0, FRICTION_RANGE.1);
    }
    grip[INERTIA_SCALE] =
        grip[INERTIA_SCALE].clamp(YAW_INERTIA_SCALE_RANGE.0, YAW_INERTIA_SCALE_RANGE.1);
    grip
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
