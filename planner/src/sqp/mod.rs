//! A dense SQP for the epigraph OCP, the alternative to IPOPT.
//!
//! IPOPT's cost here is set by its sparse KKT system (MUMPS on one row per
//! slip and per edge at each of 300 points: about 3 ms per iteration, README
//! "The IPOPT floor"). But the problem has only 31 (61) variables, and at a
//! minimax optimum no more rows are active than there are variables. So each
//! SQP iteration solves a dense QP by a dual active-set method ([`qp`]),
//! which touches only the rows it makes active, with a damped BFGS Hessian
//! over the controls ([`bfgs`]). Globalised as Fletcher's Sl-infinity QP: an
//! l-infinity exact penalty (one elastic variable in every QP, so no QP is
//! ever infeasible) with a box trust region on the control step, and
//! repeated second-order corrections against the Maratos effect. A warm solve keeps the quasi-Newton
//! matrix, shifted by one interval.

pub mod bfgs;
pub mod qp;
mod rows;
mod screen;
mod settings;
mod step;

use std::time::Instant;

use crate::ocp::eval::{ProblemData, Workspace};
use crate::ocp::layout::Layout;
use crate::options::{ConstraintForm, ObjectiveForm, PlannerOptions, SEED_RHO};
use bfgs::DampedBfgs;
use qp::QpWorkspace;
use rows::QpRows;
pub use settings::{SqpInfo, SqpSettings, SqpStatus};

/// The OCP layout the SQP works on: per-point slip and edge rows, controls only.
pub fn sqp_options(options: &PlannerOptions) -> PlannerOptions {
    let mut options = options.clone();
    options.objective = ObjectiveForm::Ks { rho: SEED_RHO }; // unused; keeps `s` out of the layout
    options.slip_constraints = ConstraintForm::PerPoint;
    options.edge_constraints = ConstraintForm::PerPoint;
    options
}

/// Problem-independent solver state: layout, buffers, quasi-Newton matrix.
pub struct Sqp {
    pub settings: SqpSettings,
    layout: Layout,
    eval: Workspace,
    rows: QpRows,
    qp: QpWorkspace,
    bfgs: DampedBfgs,
    dense_index: Vec<usize>,
    sparse: Vec<f64>,
    jacobian: Vec<f64>,
    previous_jacobian: Vec<f64>,
    g: Vec<f64>,
    trial_g: Vec<f64>,
    rate_max: Vec<f64>,
    qp_hessian: Vec<f64>,
    qp_gradient: Vec<f64>,
    step: Vec<f64>,
    saved_step: Vec<f64>,
    trial: Vec<f64>,
    curvature_step: Vec<f64>,
    gradient_change: Vec<f64>,
    penalty: f64,
    trust_radius: f64,
    /// The last QP's active rows, the next QP's starting guess.
    active_hint: Vec<usize>,
    /// The peak at the last consecutive feasible iterations, oldest first.
    recent_peaks: Vec<f64>,
    shifted_rows: Vec<Option<usize>>,
    work: WorkCounts,
}

/// Wall-clock ends of a solve, checked before each iteration.
#[derive(Debug, Clone, Copy, Default)]
pub struct SolveStops {
    /// A hard bound: the solve is cut ([`SqpStatus::DeadlineExceeded`]).
    pub deadline: Option<Instant>,
    /// An anytime bound: the iterate is the answer ([`SqpStatus::TimeBudgetSpent`]).
    pub budget: Option<Instant>,
}

impl SolveStops {
    /// The stop that applies before iteration `done + 1`: the budget only
    /// after one iteration, so that a slow start still moves.
    pub(super) fn first_passed(&self, now: Instant, done: usize) -> Option<SqpStatus> {
        if self.deadline.is_some_and(|d| now >= d) {
            Some(SqpStatus::DeadlineExceeded)
        } else if done > 0 && self.budget.is_some_and(|b| now >= b) {
            Some(SqpStatus::TimeBudgetSpent)
        } else {
            None
        }
    }
}

/// The work of one solve, for [`SqpInfo`].
#[derive(Debug, Clone, Copy, Default)]
struct WorkCounts {
    qp_solves: usize,
    trial_evaluations: usize,
}

impl Sqp {
    pub fn new(options: &PlannerOptions, settings: SqpSettings) -> Self {
        let layout = Layout::new(&sqp_options(options)).without_objective();
        let nc = layout.controls;
        let limits = &options.limits;
        let rows = QpRows::new(&layout, [limits.front_max_rad, limits.rear_max_rad]);
        let mut row_index = vec![0i32; layout.jacobian_nonzeros()];
        let mut col_index = vec![0i32; layout.jacobian_nonzeros()];
        layout.structure(&mut row_index, &mut col_index);
        let dense_index = row_index
            .iter()
            .zip(&col_index)
            .map(|(&r, &c)| r as usize * nc + c as usize)
            .collect();
        let rate_max = (0..nc)
            .map(|c| {
                if c < layout.intervals {
                    limits.front_rate_max_rad_s
                } else {
                    limits.rear_rate_max_rad_s
                }
            })
            .collect();
        let n = rows.variables();
        Self {
            eval: Workspace::new(&layout),
            qp: QpWorkspace::new(n, rows.rows()),
            bfgs: DampedBfgs::new(nc, settings.initial_hessian),
            sparse: vec![0.0; layout.jacobian_nonzeros()],
            jacobian: vec![0.0; layout.constraints * nc],
            previous_jacobian: vec![0.0; layout.constraints * nc],
            g: vec![0.0; layout.constraints],
            trial_g: vec![0.0; layout.constraints],
            rate_max,
            qp_hessian: vec![0.0; n * n],
            qp_gradient: vec![0.0; n],
            step: vec![0.0; n],
            saved_step: vec![0.0; n],
            trial: vec![0.0; nc],
            curvature_step: vec![0.0; nc],
            gradient_change: vec![0.0; nc],
            penalty: settings.initial_penalty,
            trust_radius: settings.initial_trust_radius,
            active_hint: Vec::with_capacity(n),
            recent_peaks: Vec::with_capacity(settings.plateau_iterations),
            shifted_rows: rows.shifted_rows(&layout),
            work: WorkCounts::default(),
            dense_index,
            rows,
            layout,
            settings,
        }
    }

    pub fn layout(&self) -> &Layout {
        &self.layout
    }

    /// The trajectory of the last evaluated point.
    pub fn workspace(&self) -> &Workspace {
        &self.eval
    }

    /// Starts the next solve from a fresh quasi-Newton matrix.
    pub fn forget(&mut self) {
        self.bfgs.reset(self.settings.initial_hessian);
        self.penalty = self.settings.initial_penalty;
        self.trust_radius = self.settings.initial_trust_radius;
        self.active_hint.clear();
    }

    /// Shifts the quasi-Newton matrix and the active-set hint by one
    /// interval (the receding horizon), for a warm solve.
    pub fn shift(&mut self) {
        self.bfgs
            .shift(self.layout.intervals, self.settings.initial_hessian);
        let shifted = &self.shifted_rows;
        let mut kept = 0;
        for i in 0..self.active_hint.len() {
            if let Some(row) = shifted.get(self.active_hint[i]).copied().flatten() {
                self.active_hint[kept] = row;
                kept += 1;
            }
        }
        self.active_hint.truncate(kept);
    }

    /// Solves from controls `u` (changed in place to the result) and peak
    /// `s` (degrees; `None`: the start's own peak).
    pub fn solve(
        &mut self,
        data: &ProblemData,
        u: &mut [f64],
        s: Option<f64>,
        stops: SolveStops,
    ) -> (f64, SqpInfo) {
        self.work = WorkCounts::default();
        let (s, mut info) = self.iterate(data, u, s, stops);
        info.qp_solves = self.work.qp_solves;
        info.trial_evaluations = self.work.trial_evaluations;
        (s, info)
    }

    fn iterate(
        &mut self,
        data: &ProblemData,
        u: &mut [f64],
        s: Option<f64>,
        stops: SolveStops,
    ) -> (f64, SqpInfo) {
        let peak_bounds = (crate::ocp::MIN_PEAK_DEG, data.slip_limit_deg);
        let nc = self.layout.controls;
        self.eval.invalidate();
        for (value, &limit) in u.iter_mut().zip(&self.rate_max) {
            *value = value.clamp(-limit, limit);
        }
        let mut info = SqpInfo {
            status: SqpStatus::EvaluationFailed,
            iterations: 0,
            qp_changes: 0,
            qp_solves: 0,
            trial_evaluations: 0,
            rejected_steps: 0,
            corrections: 0,
            hessian_resets: 0,
            trust_radius: self.trust_radius,
            penalty: self.penalty,
            violation: f64::INFINITY,
            peak_deg: f64::NAN,
        };
        if !self.evaluate(data, u) {
            return (f64::NAN, info);
        }
        let mut s = s
            .unwrap_or_else(|| self.eval.peak_slip_deg())
            .clamp(peak_bounds.0, peak_bounds.1);
        let mut violation = self.rows.violation(&self.g, s);
        let mut rows_filled = false;
        let mut least_violation = f64::INFINITY;
        self.recent_peaks.clear();
        let mut stalled = 0;
        self.trust_radius = self.settings.initial_trust_radius;
        loop {
            info.violation = violation;
            info.peak_deg = s;
            info.penalty = self.penalty;
            info.trust_radius = self.trust_radius;
            if info.iterations >= self.settings.max_iterations {
                info.status = SqpStatus::IterationLimit;
                return (s, info);
            }
            if let Some(stop) = stops.first_passed(Instant::now(), info.iterations) {
                info.status = stop;
                return (s, info);
            }
            info.iterations += 1;
            if !rows_filled {
                self.rows.fill(&self.g, &self.jacobian, s);
                rows_filled = true;
            }
            self.rows
                .fill_bounds(u, s, &self.rate_max, self.trust_radius, peak_bounds);
            let lowered_from = if violation <= self.settings.feasibility_tolerance {
                self.lower_penalty()
            } else {
                None
            };
            let elastic = match self.penalised_qp(&mut info, lowered_from, violation) {
                Ok(elastic) => elastic,
                Err(error) => {
                    info.status = SqpStatus::Qp(error);
                    return (s, info);
                }
            };
            let step_size = self.step[..nc].iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let merit = s + self.penalty * violation;
            // The QP model's decrease of the exact penalty s + M * violation.
            let predicted = self.penalty * violation
                - (self.step[nc] + self.penalty * elastic)
                - 0.5 * self.bfgs.quadratic_form(&self.step[..nc]);
            tracing::trace!(
                iteration = info.iterations,
                peak_deg = s,
                violation,
                step_size,
                predicted,
                elastic,
                trust_radius = self.trust_radius,
                penalty = self.penalty,
                qp_changes = self.qp.changes,
                active = self.qp.active.len(),
                "sqp iteration"
            );
            // Converged: no step, or none that the model says improves the
            // peak by more than the tolerance (a flat, degenerate optimum can
            // keep proposing moves along the plateau).
            let no_step = step_size <= self.settings.step_tolerance
                && self.step[nc].abs() <= self.settings.step_tolerance;
            let crawling = self.crawling(s, violation, predicted);
            if crawling
                || (violation <= self.settings.feasibility_tolerance
                    && (no_step || predicted <= self.settings.objective_tolerance))
            {
                info.status = SqpStatus::Converged;
                return (s, info);
            }
            // Infeasibility: the violation stops falling while the QP cannot
            // remove it (at the largest penalty, or held by the trust region).
            if violation > self.settings.feasibility_tolerance {
                if violation < (1.0 - 1e-3) * least_violation {
                    least_violation = violation;
                    stalled = 0;
                } else {
                    stalled += 1;
                }
            }
            if elastic > self.settings.feasibility_tolerance
                && (stalled >= self.settings.max_stalled_iterations
                    || ((no_step || violation - elastic <= self.settings.feasibility_tolerance)
                        && step_size < 0.99 * self.trust_radius))
            {
                // At the largest penalty, the linearisation cannot reduce the violation.
                info.status = SqpStatus::LocallyInfeasible;
                return (s, info);
            }
            // Trust-region test on the exact penalty, with one second-order
            // correction when the full step fails (the rows' curvature, the
            // Maratos effect).
            let required = 0.1 * predicted.max(0.0);
            let mut accepted =
                self.try_step(data, u, peak_bounds)
                    .filter(|&(trial_s, trial_violation)| {
                        merit - (trial_s + self.penalty * trial_violation) >= required
                    });
            if accepted.is_none() {
                accepted =
                    self.second_order_correction(data, u, s, merit - required, peak_bounds, stops);
                if accepted.is_some() {
                    info.corrections += 1;
                }
            }
            let Some((trial_s, trial_violation)) = accepted else {
                info.rejected_steps += 1;
                self.trust_radius = 0.5 * step_size;
                if self.trust_radius < self.settings.min_trust_radius {
                    // A step rejected because the stops cut its corrections
                    // short says nothing of the trust region.
                    info.status = stops
                        .first_passed(Instant::now(), info.iterations)
                        .unwrap_or(SqpStatus::TrustRegionCollapsed);
                    return (s, info);
                }
                continue;
            };
            let actual = merit - (trial_s + self.penalty * trial_violation);
            if actual >= 0.75 * predicted && step_size >= 0.99 * self.trust_radius {
                self.trust_radius = (2.0 * self.trust_radius).min(self.settings.max_trust_radius);
            }
            s = trial_s;
            violation = trial_violation;
            if !self.accept_trial(data, u) {
                info.status = SqpStatus::EvaluationFailed;
                return (s, info);
            }
            rows_filled = false;
        }
    }
}
