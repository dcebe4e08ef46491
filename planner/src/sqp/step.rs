//! One SQP iteration's parts: the penalised QP, the trial point and its
//! second-order correction, the plateau watch, and accepting a step.

use super::qp::{self, QpError};
use super::{SolveStops, Sqp, SqpInfo};
use crate::ocp::eval::{self, ProblemData};
use std::time::Instant;

impl Sqp {
    /// Once feasible, a penalty raised to get there comes down to what the
    /// last QP's multipliers need: a needlessly large one makes every step a
    /// feasibility step and stalls the peak. Returns the penalty before a
    /// tentative further cut, which [`Self::penalised_qp`] undoes if the QP
    /// then leaves feasibility.
    pub(super) fn lower_penalty(&mut self) -> Option<f64> {
        if self.penalty <= self.settings.initial_penalty {
            return None;
        }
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
        // Rows held up by the trust region's box can carry large multipliers
        // that the exact penalty does not need (from a spinning-car start the
        // penalty stayed at its 1e6 cap, every step a feasibility step, and
        // the peak crawled at 6.9 deg for 2000 iterations). So also try a
        // tenth, kept while the QP stays feasible with it.
        if self.penalty > self.settings.initial_penalty {
            let higher = self.penalty;
            self.penalty = (0.1 * higher).max(self.settings.initial_penalty);
            return Some(higher);
        }
        None
    }

    /// Solves the QP at the filled rows, raising the penalty while a larger
    /// one buys feasibility, and undoing a tentative cut (`lowered_from`)
    /// that loses it; the elastic variable at the solution.
    pub(super) fn penalised_qp(
        &mut self,
        info: &mut SqpInfo,
        mut lowered_from: Option<f64>,
        violation: f64,
    ) -> Result<f64, QpError> {
        let nc = self.layout.controls;
        let mut raised_from: Option<(f64, f64)> = None;
        let mut reverted = false;
        loop {
            let mut solved = self.solve_qp();
            if solved == Err(QpError::NotPositiveDefinite) {
                // Rounding broke the quasi-Newton matrix: start it afresh.
                self.bfgs.reset(self.settings.initial_hessian);
                info.hessian_resets += 1;
                solved = self.solve_qp();
            }
            if let Err(error) = solved {
                // Leave no tentative cut behind for the next solve.
                if let Some(higher) = lowered_from {
                    self.penalty = higher;
                }
                return Err(error);
            }
            info.qp_changes += self.qp.changes;
            let elastic = self.step[nc + 1];
            if let Some(higher) = lowered_from.take() {
                if elastic > self.settings.feasibility_tolerance {
                    // Back to the penalty that held feasibility; it may still
                    // be raised below, as without the cut.
                    self.penalty = higher;
                    continue;
                }
            }
            if let Some((smaller_penalty, smaller_elastic)) = raised_from {
                if elastic > 0.9 * smaller_elastic {
                    // The larger penalty bought no feasibility (bounds or an
                    // inconsistent linearisation): keep the smaller one.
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
            // that is no reason for a larger penalty, unless the QP keeps
            // nearly all of the violation. Then the penalty is what holds it
            // back: at the envelope's edge (outside, 35 m/s, 42.5 m) the SQP
            // sat at penalty 100 with the elastic variable at the violation
            // until it called a feasible problem infeasible.
            let held_by_trust_region =
                on_trust_boundary && elastic <= self.settings.keep_violation * violation;
            if elastic <= self.settings.feasibility_tolerance
                || held_by_trust_region
                || reverted
                || self.penalty >= self.settings.max_penalty
            {
                return Ok(elastic);
            }
            raised_from = Some((self.penalty, elastic));
            self.penalty = (self.penalty * 10.0).min(self.settings.max_penalty);
        }
    }

    /// Records the iterate's peak and says whether the solve crawls along a
    /// plateau: feasible, the peak fell by less than the tolerance over the
    /// last iterations, and the model agrees that little is left (a trust
    /// region cut small far from the optimum also crawls, but predicts
    /// more). The verifier still judges the point.
    pub(super) fn crawling(&mut self, s: f64, violation: f64, predicted: f64) -> bool {
        let window = self.settings.plateau_iterations;
        if window == 0 {
            return false;
        }
        let recent = &mut self.recent_peaks;
        if violation <= self.settings.plateau_feasibility_tolerance {
            if recent.len() == window {
                recent.remove(0);
            }
            recent.push(s);
        } else {
            recent.clear();
        }
        recent.len() == window
            && recent.len() == window
            && recent[0] - s <= self.settings.plateau_tolerance_deg
            && predicted <= self.settings.plateau_tolerance_deg
    }

    /// Moves `u` to the accepted trial point, evaluates it with derivatives
    /// and updates the quasi-Newton matrix with the last QP's multipliers.
    /// False if the point cannot be evaluated.
    pub(super) fn accept_trial(&mut self, data: &ProblemData, u: &mut [f64]) -> bool {
        let nc = self.layout.controls;
        for c in 0..nc {
            self.curvature_step[c] = self.trial[c] - u[c];
        }
        u.copy_from_slice(&self.trial);
        std::mem::swap(&mut self.jacobian, &mut self.previous_jacobian);
        if !self.evaluate(data, u) {
            return false;
        }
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
        true
    }

    /// Evaluates the controls `u + du` of `self.step` into `self.trial`,
    /// `self.trial_g`; the merit-best peak there and its violation, if finite.
    pub(super) fn try_step(
        &mut self,
        data: &ProblemData,
        u: &[f64],
        peak_bounds: (f64, f64),
    ) -> Option<(f64, f64)> {
        let nc = self.layout.controls;
        self.work.trial_evaluations += 1;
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
        // along the plateau for 35 iterations.
        let trial_s = self
            .rows
            .best_peak(&self.trial_g)
            .clamp(peak_bounds.0, peak_bounds.1);
        Some((trial_s, self.rows.violation(&self.trial_g, trial_s)))
    }

    /// Re-solves the QP with each relaxed row's value taken at the rejected
    /// full step `(self.trial, self.trial_g)`, less its linear change there,
    /// and tries the corrected step; again from each corrected step that
    /// fails, up to `max_corrections` (a correction changes the step, and a
    /// strongly curved row, the terminal offset, then needs another). On
    /// success the trial point is the corrected one; otherwise the step and
    /// rows are restored.
    pub(super) fn second_order_correction(
        &mut self,
        data: &ProblemData,
        u: &[f64],
        s: f64,
        merit_to_beat: f64,
        peak_bounds: (f64, f64),
        stops: SolveStops,
    ) -> Option<(f64, f64)> {
        let nc = self.layout.controls;
        let n = nc + 2;
        self.saved_step.copy_from_slice(&self.step);
        let mut result = None;
        let mut last_merit = f64::INFINITY;
        for _ in 0..self.settings.max_corrections {
            // Corrections are optional work: a spent budget or a passed
            // deadline ends them, so the solve stops at the next iteration
            // instead of one iteration's worth of QPs later.
            if stops.first_passed(Instant::now(), 1).is_some() {
                break;
            }
            // The step and trial point of the last try, the full step's first.
            let trial_s = s + self.step[nc];
            for (i, row) in self.rows.relaxed.iter().enumerate() {
                let a = &self.rows.a[i * n..(i + 1) * n];
                let linear: f64 = a[..=nc].iter().zip(&self.step).map(|(a, d)| a * d).sum();
                self.rows.b[i] = row.value(&self.trial_g, trial_s) - linear;
            }
            let Some(tried) = self
                .solve_qp()
                .ok()
                .and_then(|()| self.try_step(data, u, peak_bounds))
            else {
                break;
            };
            let merit = tried.0 + self.penalty * tried.1;
            if merit <= merit_to_beat {
                result = Some(tried);
                break;
            }
            // Corrections that stop improving will not reach the bar (far
            // from feasibility, where the rows' curvature is not the issue).
            if merit >= last_merit {
                break;
            }
            last_merit = merit;
        }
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
        self.work.qp_solves += 1;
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
        let rows = self.rows.qp_rows();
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

    /// Values and the dense Jacobian at `u`.
    pub(super) fn evaluate(&mut self, data: &ProblemData, u: &[f64]) -> bool {
        if !eval::constraints(&self.layout, data, &mut self.eval, u, &mut self.g)
            || !eval::jacobian(&self.layout, data, &mut self.eval, u, &mut self.sparse)
        {
            return false;
        }
        for (&index, &value) in self.dense_index.iter().zip(&self.sparse) {
            self.jacobian[index] = value;
        }
        true
    }
}
