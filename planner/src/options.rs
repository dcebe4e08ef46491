//! Planner settings as plain data with a builder.

use std::time::Duration;

use cis_core::{Horizon, SteeringLimits, VehicleParams, VerifierTolerances};
use serde::{Deserialize, Serialize};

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
    /// IPOPT's convergence tolerance (`tol`).
    pub tolerance: f64,
    /// IPOPT's bound on the unscaled constraint violation (`constr_viol_tol`).
    pub constraint_tolerance: f64,
    pub verifier: VerifierTolerances,
    /// IPOPT's `mu_init` for warm-started solves.
    pub warm_start_mu_init: f64,
    /// IPOPT's warm-start bound pushes and fractions.
    pub warm_start_push: f64,
    /// IPOPT's print level (0 = silent).
    pub print_level: i32,
    /// Further IPOPT options, applied last (for experiments and tuning).
    pub ipopt_options: Vec<(String, IpoptOption)>,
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
            tolerance: 1e-8,
            constraint_tolerance: 1e-7,
            verifier: VerifierTolerances::default(),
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
    pub fn print_level(mut self, level: i32) -> Self {
        self.options.print_level = level;
        self
    }
    pub fn build(self) -> PlannerOptions {
        self.options
    }
}
