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
//! ever infeasible) with a box trust region on the control step, and a
//! second-order correction against the Maratos effect. A warm solve keeps the quasi-Newton
//! matrix, shifted by one interval.

pub mod bfgs;
pub mod qp;
mod rows;

use std::time::Instant;

use crate::ocp::eval::{self, ProblemData, Workspace};
use crate::ocp::layout::Layout;
use crate::options::{ConstraintForm, ObjectiveForm, PlannerOptions, SEED_RHO};
use bfgs::DampedBfgs;
use qp::{QpError, QpWorkspace};
use rows::QpRows;

/// SQP settings, plain data.
#[derive(Debug, Clone, PartialEq)]
pub struct SqpSettings {
    pub max_iterations: usize,
    /// The quasi-Newton matrix's start, times the identity (per (rad/s)^2).
    pub initial_hessian: f64,
    /// Fixed curvature on the peak step (the Lagrangian is linear in `s`).
    pub peak_curvature: f64,
    /// Curvature on the elastic variable, keeping the QP strictly convex.
    pub elastic_curvature: f64,
    pub initial_penalty: f64,
    pub max_penalty: f64,
    /// Largest row violation at a converged point (degrees, metres, radians).
    pub feasibility_tolerance: f64,
    /// Largest step component at a converged point.
    pub step_tolerance: f64,
    /// A feasible point is converged when the QP predicts less decrease of
    /// the peak than this (degrees).
    pub objective_tolerance: f64,
    /// A feasible point is converged when its peak fell by less than
    /// `plateau_tolerance_deg` over the last `plateau_iterations` iterations
    /// and the QP predicts less than that too, each iteration with a
    /// violation of at most `plateau_feasibility_tolerance`
    /// (looser than `feasibility_tolerance`: a crawl along a curved active
    /// row keeps a violation of a few 1e-7, still far inside the verifier's
    /// tolerances).
    pub plateau_iterations: usize,
    pub plateau_tolerance_deg: f64,
    pub plateau_feasibility_tolerance: f64,
    pub max_qp_changes: usize,
    /// Iterations without a 0.1% fall of the violation, while the QP cannot
    /// remove it, before the problem is called locally infeasible.
    pub max_stalled_iterations: usize,
    /// The trust region on the control step (an l-infinity box), rad/s.
    pub initial_trust_radius: f64,
    pub max_trust_radius: f64,
    pub min_trust_radius: f64,
}

impl Default for SqpSettings {
    fn default() -> Self {
        Self {
            max_iterations: 200,
            initial_hessian: 1e-2,
            peak_curvature: 1e-4,
            elastic_curvature: 1e-6,
            initial_penalty: 100.0,
            max_penalty: 1e6,
            feasibility_tolerance: 1e-7,
            step_tolerance: 1e-7,
            objective_tolerance: 1e-6,
            plateau_iterations: 8,
            plateau_tolerance_deg: 1e-4,
            plateau_feasibility_tolerance: 1e-6,
            max_qp_changes: 2000,
            max_stalled_iterations: 15,
            initial_trust_radius: 1.0,
            max_trust_radius: 2.0,
            min_trust_radius: 1e-10,
        }
    }
}

/// How an SQP solve ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SqpStatus {
    Converged,
    /// The QP cannot remove the violation, at the largest penalty or while
    /// the violation has stopped falling (`max_stalled_iterations`).
    LocallyInfeasible,
    IterationLimit,
    DeadlineExceeded,
    /// The trust region shrank below its bound without an acceptable step.
    TrustRegionCollapsed,
    Qp(QpError),
    /// The simulation left the finite numbers at the start point.
    EvaluationFailed,
}

/// What a solve did.
#[derive(Debug, Clone, Copy)]
pub struct SqpInfo {
    pub status: SqpStatus,
    pub iterations: usize,
    /// Active-set changes over all QPs.
    pub qp_changes: usize,
    /// Steps the trust-region test rejected.
    pub rejected_steps: usize,
    /// Quasi-Newton matrices restarted after losing positive definiteness.
    pub hessian_resets: usize,
    /// Second-order corrections accepted.
    pub corrections: usize,
    pub penalty: f64,
    /// The trust region's radius on the control step at the end, rad/s.
    pub trust_radius: f64,
    /// Largest violation of a relaxed row at the end.
    pub violation: f64,
    /// The peak variable `s` at the end, degrees.
    pub peak_deg: f64,
}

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
}

impl Sqp {
    pub fn new(options: &PlannerOptions, settings: SqpSettings) -> Self {
        let layout = Layout::new(&sqp_options(options));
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
        deadline: Option<Instant>,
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
            rejected_steps: 0,
            corrections: 0,
            hessian_resets: 0,
            trust_radius: self.trust_radius,
            penalty: self.penalty,
            violation: f64::INFINITY,
            peak_deg: f64::NAN,
        };
        if !self.evaluate(data, u, true) {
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
            if deadline.is_some_and(|d| Instant::now() >= d) {
                info.status = SqpStatus::DeadlineExceeded;
                return (s, info);
            }
            info.iterations += 1;
            if !rows_filled {
                self.rows.fill(&self.g, &self.jacobian, s);
                rows_filled = true;
            }
            self.rows
                .fill_bounds(u, s, &self.rate_max, self.trust_radius, peak_bounds);
            // Once feasible, a penalty raised to get there can come down to
            // what the multipliers need: a needlessly large one makes every
            // step a feasibility step and stalls the peak.
            if violation <= self.settings.feasibility_tolerance
                && self.penalty > self.settings.initial_penalty
            {
                let relaxed = self.rows.relaxed.len();
                let needed: f64 = self
                    .qp
                    .active
                    .iter()
                    .zip(&self.qp.multipliers)
                    .filter(|&(&row, _)| row < relaxed)
                    .map(|(_, &m)| m)
                    .sum();
                self.penalty = self
                    .penalty
                    .min((10.0 * needed).max(self.settings.initial_penalty));
            }
            // Solve the QP, raising the penalty while it buys feasibility.
            let mut raised_from: Option<(f64, f64)> = None;
            let mut reverted = false;
            let elastic = loop {
                let mut solved = self.solve_qp();
                if solved == Err(QpError::NotPositiveDefinite) {
                    // Rounding broke the quasi-Newton matrix: start it afresh.
                    self.bfgs.reset(self.settings.initial_hessian);
                    info.hessian_resets += 1;
                    solved = self.solve_qp();
                }
                match solved {
                    Ok(()) => {}
                    Err(error) => {
                        info.status = SqpStatus::Qp(error);
                        return (s, info);
                    }
                }
                info.qp_changes += self.qp.changes;
                let elastic = self.step[nc + 1];
                if let Some((smaller_penalty, smaller_elastic)) = raised_from {
                    if elastic > 0.9 * smaller_elastic {
                        // The larger penalty bought no feasibility (bounds or
                        // an inconsistent linearisation): keep the smaller one.
                        self.penalty = smaller_penalty;
                        raised_from = None;
                        reverted = true;
                        continue;
                    }
                }
                let on_trust_boundary = self.step[..nc]
                    .iter()
                    .any(|d| d.abs() >= 0.99 * self.trust_radius);
                // A step held by the trust region may not reach feasibility:
                // that is no reason for a larger penalty.
                if elastic <= self.settings.feasibility_tolerance
                    || on_trust_boundary
                    || reverted
                    || self.penalty >= self.settings.max_penalty
                {
                    break elastic;
                }
                raised_from = Some((self.penalty, elastic));
                self.penalty = (self.penalty * 10.0).min(self.settings.max_penalty);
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
            // Also converged: feasible, and the peak fell by less than the
            // stall tolerance over the last iterations (a plateau the trust
            // region crawls along; the verifier still judges the point).
            let window = self.settings.plateau_iterations;
            let recent = &mut self.recent_peaks;
            if violation <= self.settings.plateau_feasibility_tolerance {
                if window > 0 && recent.len() == window {
                    recent.remove(0);
                }
                recent.push(s);
            } else {
                recent.clear();
            }
            // The model must agree that little is left: a trust region cut
            // small far from the optimum also crawls, but predicts more.
            let crawling = window > 0
                && recent.len() == window
                && recent[0] - s <= self.settings.plateau_tolerance_deg
                && predicted <= self.settings.plateau_tolerance_deg;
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
                accepted = self.second_order_correction(data, u, s, merit - required, peak_bounds);
                if accepted.is_some() {
                    info.corrections += 1;
                }
            }
            let Some((trial_s, trial_violation)) = accepted else {
                info.rejected_steps += 1;
                self.trust_radius = 0.5 * step_size;
                if self.trust_radius < self.settings.min_trust_radius {
                    info.status = SqpStatus::TrustRegionCollapsed;
                    return (s, info);
                }
                continue;
            };
            let actual = merit - (trial_s + self.penalty * trial_violation);
            if actual >= 0.75 * predicted && step_size >= 0.99 * self.trust_radius {
                self.trust_radius = (2.0 * self.trust_radius).min(self.settings.max_trust_radius);
            }
            // Accept, and update the quasi-Newton matrix with the QP's multipliers.
            for c in 0..nc {
                self.curvature_step[c] = self.trial[c] - u[c];
            }
            u.copy_from_slice(&self.trial);
            s = trial_s;
            violation = trial_violation;
            std::mem::swap(&mut self.jacobian, &mut self.previous_jacobian);
            if !self.evaluate(data, u, true) {
                info.status = SqpStatus::EvaluationFailed;
                return (s, info);
            }
            rows_filled = false;
            self.gradient_change.fill(0.0);
            for (&row, &multiplier) in self.qp.active.iter().zip(&self.qp.multipliers) {
                self.rows.add_control_gradient(
                    row,
                    -multiplier,
                    &self.jacobian,
                    &mut self.gradient_change,
                );
                self.rows.add_control_gradient(
                    row,
                    multiplier,
                    &self.previous_jacobian,
                    &mut self.gradient_change,
                );
            }
            self.bfgs
                .update(&self.curvature_step, &mut self.gradient_change);
        }
    }

    /// Evaluates the controls `u + du` of `self.step` into `self.trial`,
    /// `self.trial_g`; the merit-best peak there and its violation, if finite.
    fn try_step(
        &mut self,
        data: &ProblemData,
        u: &[f64],
        peak_bounds: (f64, f64),
    ) -> Option<(f64, f64)> {
        let nc = self.layout.controls;
        for c in 0..nc {
            self.trial[c] = u[c] + self.step[c];
        }
        if !eval::constraints(
            &self.layout,
            data,
            &mut self.eval,
            &self.trial,
            &mut self.trial_g,
        ) {
            return None;
        }
        // The QP's `s + ds` is only a linear prediction of the new peak;
        // taking the merit-best `s` at the new controls keeps the model's
        // violation term honest. Without it, violations of 1e-7 deg in the
        // slip rows made every predicted decrease mostly infeasibility that
        // no step removed: the trust region stalled and warm solves crawled
        // along the plateau for 30 iterations.
        let trial_s = self
            .rows
            .best_peak(&self.trial_g)
            .clamp(peak_bounds.0, peak_bounds.1);
        Some((trial_s, self.rows.violation(&self.trial_g, trial_s)))
    }

    /// Re-solves the QP with each relaxed row's value taken at the rejected
    /// full step `(self.trial, self.trial_g)`, less its linear change there,
    /// and tries the corrected step. On success the trial point is the
    /// corrected one; otherwise the step and rows are restored.
    fn second_order_correction(
        &mut self,
        data: &ProblemData,
        u: &[f64],
        s: f64,
        merit_to_beat: f64,
        peak_bounds: (f64, f64),
    ) -> Option<(f64, f64)> {
        let nc = self.layout.controls;
        let n = nc + 2;
        self.saved_step.copy_from_slice(&self.step);
        let full_s = s + self.step[nc];
        for (i, row) in self.rows.relaxed.iter().enumerate() {
            let a = &self.rows.a[i * n..(i + 1) * n];
            let linear: f64 = a[..=nc].iter().zip(&self.step).map(|(a, d)| a * d).sum();
            self.rows.b[i] = row.value(&self.trial_g, full_s) - linear;
        }
        let result = self
            .solve_qp()
            .ok()
            .and_then(|()| self.try_step(data, u, peak_bounds))
            .filter(|&(trial_s, trial_violation)| {
                trial_s + self.penalty * trial_violation <= merit_to_beat
            });
        if result.is_none() {
            self.step.copy_from_slice(&self.saved_step);
            for (i, row) in self.rows.relaxed.iter().enumerate() {
                self.rows.b[i] = row.value(&self.g, s);
            }
        }
        result
    }

    /// The QP at the filled rows, into `self.step`.
    fn solve_qp(&mut self) -> Result<(), QpError> {
        let nc = self.layout.controls;
        let n = nc + 2;
        self.qp_hessian.fill(0.0);
        for i in 0..nc {
            self.qp_hessian[i * n..i * n + nc]
                .copy_from_slice(&self.bfgs.matrix[i * nc..(i + 1) * nc]);
        }
        self.qp_hessian[nc * n + nc] = self.settings.peak_curvature;
        self.qp_hessian[(nc + 1) * n + nc + 1] = self.settings.elastic_curvature;
        self.qp_gradient.fill(0.0);
        self.qp_gradient[nc] = 1.0;
        self.qp_gradient[nc + 1] = self.penalty;
        let rows = qp::Rows {
            a: &self.rows.a,
            b: &self.rows.b,
        };
        qp::solve(
            &mut self.qp,
            &mut self.qp_hessian,
            &self.qp_gradient,
            &rows,
            &self.active_hint,
            1e-12,
            self.settings.max_qp_changes,
            &mut self.step,
        )
        .map(|_| {
            self.active_hint.clear();
            self.active_hint.extend_from_slice(&self.qp.active);
        })
    }

    /// Values (and, with `derivatives`, the dense Jacobian) at `u`.
    fn evaluate(&mut self, data: &ProblemData, u: &[f64], derivatives: bool) -> bool {
        if !eval::constraints(&self.layout, data, &mut self.eval, u, &mut self.g) {
            return false;
        }
        if derivatives {
            if !eval::jacobian(&self.layout, data, &mut self.eval, u, &mut self.sparse) {
                return false;
            }
            for (&index, &value) in self.dense_index.iter().zip(&self.sparse) {
                self.jacobian[index] = value;
            }
        }
        true
    }
}
