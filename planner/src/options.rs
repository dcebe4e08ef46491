//! Planner settings as plain data with a builder.

use std::time::Duration;

use cis_core::{Horizon, SteeringLimits, VehicleParams, VerifierTolerances};
use serde::{Deserialize, Serialize};

use crate::estimate::EstimatorOptions;

/// How the peak slip is minimised.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ObjectiveForm {
    /// Minimise `s` subject to `-s <= alpha_i <= s` at every point, front and
    /// rear (as `-1 <= alpha_i / s <= 1`). The slip limit becomes the bound
    /// `s <= 8 deg`. Converges in tens of iterations; the default.
    Epigraph,
    /// The seed's KS smooth max of `+alpha` and `-alpha` in degrees (eq. 14),
    /// with aggregation parameter `rho`.
    Ks { rho: f64 },
}

/// Per-point constraints, one KS aggregate per family over the horizon
/// (eq. 8), or one KS aggregate per 100 ms control interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ConstraintForm {
    PerPoint,
    Ks {
        rho: f64,
    },
    /// KS over the 10 points of each interval (slips: front and rear, both
    /// signs; edges: both sides). Conservative by at most `ln(40)/rho` deg and
    /// `ln(20)/rho` m; 30 rows instead of 600.
    KsPerInterval {
        rho: f64,
    },
}

/// The NLP solver (also the binaries' `--solver` values; the variants'
/// docs are their help).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum SolverKind {
    /// The dense SQP (dual active-set QPs, damped BFGS): epigraph only, the fast one.
    Sqp,
    /// IPOPT with MUMPS: every formulation.
    Ipopt,
}

/// What the plan keeps in reserve for a plant that differs from the model,
/// and the steering actuator the prediction assumes. The verifier still
/// checks the real tube and the real slip limit.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RobustOptions {
    /// How far inside the tube the plan keeps the CG once the margin has
    /// grown, m: a back-off for the deviations a closed loop sees.
    pub tube_margin_m: f64,
    /// Time over which the margin grows linearly from 0 at the plan's
    /// start (the measured position needs none; uncertainty grows with the
    /// prediction), s.
    pub margin_growth_s: f64,
    /// Time constant of the steering actuator's first-order lag that the
    /// prediction models, s (0: the seed's ideal actuator).
    pub actuator_lag_s: f64,
    /// What the controller estimates online and plans with.
    pub estimation: EstimatorOptions,
}

impl RobustOptions {
    /// The exact optimum of the seed's problem: no back-off, ideal actuator.
    pub const OFF: Self = Self {
        tube_margin_m: 0.0,
        margin_growth_s: 0.0,
        actuator_lag_s: 0.0,
        estimation: EstimatorOptions::OFF,
    };

    /// The closed-loop default, chosen by the robustness campaign (README).
    pub const CLOSED_LOOP: Self = Self {
        tube_margin_m: 0.08,
        margin_growth_s: 0.5,
        actuator_lag_s: 0.0,
        estimation: EstimatorOptions::ON,
    };

    /// The back-off at prediction time `t_s`, m.
    pub fn tube_margin_at_m(&self, t_s: f64) -> f64 {
        if self.margin_growth_s > 0.0 {
            self.tube_margin_m * (t_s / self.margin_growth_s).min(1.0)
        } else {
            self.tube_margin_m
        }
    }

    /// Checks the values: finite, margin and lag >= 0.
    pub fn validate(&self) -> Result<(), RobustRangeError> {
        for (name, value, max) in [
            ("tube_margin_m", self.tube_margin_m, 1.0),
            ("margin_growth_s", self.margin_growth_s, 3.0),
            ("actuator_lag_s", self.actuator_lag_s, 0.5),
        ] {
            if !(value.is_finite() && (0.0..=max).contains(&value)) {
                return Err(RobustRangeError { name, value, max });
            }
        }
        Ok(())
    }
}

/// A robust option out of its range `[0, max]`.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{name} must be in [0, {max}], got {value}")]
pub struct RobustRangeError {
    /// The field of [`RobustOptions`].
    pub name: &'static str,
    pub value: f64,
    pub max: f64,
}

/// The seed's aggregation parameter for every KS function.
pub const SEED_RHO: f64 = 80.0;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlannerOptions {
    pub params: VehicleParams,
    pub limits: SteeringLimits,
    pub horizon: Horizon,
    /// Steer the rear axle too (four-wheel steering).
    pub four_wheel: bool,
    pub solver: SolverKind,
    pub objective: ObjectiveForm,
    /// Tube edges (6)-(7).
    pub edge_constraints: ConstraintForm,
    /// Slip rows: with the epigraph, how `|alpha| <= s` is imposed (per point
    /// or per-interval KS; the limit is the bound on `s`); with the KS
    /// objective, the slip limits (13).
    pub slip_constraints: ConstraintForm,
    /// Bound on one solve's wall time; IPOPT stops at the first iteration past it.
    pub max_solve_time: Option<Duration>,
    pub max_iterations: usize,
    /// A real-time loop's bound on the SQP's iterations per solve: a solve
    /// that reaches it ends with its iterate as it is, verified like any
    /// other, and no IPOPT solve behind it. Unlike the wall-time bound, it
    /// bounds a cycle's effort the same in lockstep and in real time.
    pub iteration_budget: Option<IterationBudget>,
    /// A real-time loop's bound on an SQP solve's wall time: at the first
    /// iteration past it the solve ends as at the iteration budget (its
    /// iterate verified, no IPOPT behind it), where the deadline would cut
    /// it. It bounds the slow cycles whose iterations cost several times
    /// the usual (second-order corrections, a recovery).
    pub time_budget: TimeBudget,
    /// IPOPT's convergence tolerance (`tol`).
    pub tolerance: f64,
    /// IPOPT's bound on the unscaled constraint violation (`constr_viol_tol`).
    pub constraint_tolerance: f64,
    pub verifier: VerifierTolerances,
    /// Back-off and actuator model for closed-loop robustness.
    pub robust: RobustOptions,
    /// IPOPT's `mu_init` for warm-started solves.
    pub warm_start_mu_init: f64,
    /// IPOPT's warm-start bound pushes and fractions.
    pub warm_start_push: f64,
    /// IPOPT's print level (0 = silent).
    pub print_level: i32,
    /// Further IPOPT options, applied last (for experiments and tuning).
    pub ipopt_options: Vec<(String, IpoptOption)>,
}

/// SQP iterations per solve in a real-time loop, by how the solve starts:
/// a warm solve follows a verified plan and needs few; a cold one (the
/// manoeuvre's first, or after a recovery) may need several times more.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct IterationBudget {
    pub warm: usize,
    pub cold: usize,
}

impl IterationBudget {
    pub fn for_start(&self, warm: bool) -> usize {
        if warm {
            self.warm
        } else {
            self.cold
        }
    }
}

/// Wall time an SQP solve may take, by how it starts (`None`: unbounded).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct TimeBudget {
    pub warm: Option<Duration>,
    pub cold: Option<Duration>,
}

impl TimeBudget {
    pub fn for_start(&self, warm: bool) -> Option<Duration> {
        if warm {
            self.warm
        } else {
            self.cold
        }
    }
}

/// A raw IPOPT option value.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum IpoptOption {
    Str(String),
    Num(f64),
    Int(i32),
}

impl Default for PlannerOptions {
    fn default() -> Self {
        Self {
            params: VehicleParams::default(),
            limits: SteeringLimits::default(),
            horizon: Horizon::default(),
            four_wheel: false,
            solver: SolverKind::Sqp,
            objective: ObjectiveForm::Epigraph,
            edge_constraints: ConstraintForm::PerPoint,
            slip_constraints: ConstraintForm::PerPoint,
            max_solve_time: None,
            max_iterations: 500,
            iteration_budget: None,
            time_budget: TimeBudget::default(),
            tolerance: 1e-8,
            constraint_tolerance: 1e-7,
            verifier: VerifierTolerances::default(),
            robust: RobustOptions::OFF,
            warm_start_mu_init: 1e-4,
            warm_start_push: 1e-6,
            print_level: 0,
            ipopt_options: Vec::new(),
        }
    }
}

impl PlannerOptions {
    pub fn builder() -> PlannerOptionsBuilder {
        PlannerOptionsBuilder {
            options: Self::default(),
        }
    }
}

/// Builder for [`PlannerOptions`].
#[derive(Debug, Clone)]
pub struct PlannerOptionsBuilder {
    options: PlannerOptions,
}

impl PlannerOptionsBuilder {
    pub fn four_wheel(mut self, on: bool) -> Self {
        self.options.four_wheel = on;
        self
    }
    pub fn solver(mut self, solver: SolverKind) -> Self {
        self.options.solver = solver;
        self
    }
    pub fn objective(mut self, objective: ObjectiveForm) -> Self {
        self.options.objective = objective;
        self
    }
    pub fn edge_constraints(mut self, form: ConstraintForm) -> Self {
        self.options.edge_constraints = form;
        self
    }
    pub fn slip_constraints(mut self, form: ConstraintForm) -> Self {
        self.options.slip_constraints = form;
        self
    }
    pub fn max_solve_time(mut self, limit: Option<Duration>) -> Self {
        self.options.max_solve_time = limit;
        self
    }
    pub fn max_iterations(mut self, iterations: usize) -> Self {
        self.options.max_iterations = iterations;
        self
    }
    pub fn params(mut self, params: VehicleParams) -> Self {
        self.options.params = params;
        self
    }
    pub fn robust(mut self, robust: RobustOptions) -> Self {
        self.options.robust = robust;
        self
    }
    pub fn print_level(mut self, level: i32) -> Self {
        self.options.print_level = level;
        self
    }
    pub fn build(self) -> PlannerOptions {
        self.options
    }
}
