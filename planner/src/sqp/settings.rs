//! The SQP's settings (plain data), its end status and what a solve did.

use super::qp::QpError;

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
    /// Largest row violation at a converged point (degrees, metres, radians),
    /// except at a plateau stop (`plateau_feasibility_tolerance`).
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
    /// A QP on the trust region's boundary whose elastic variable keeps
    /// more than this fraction of the violation gets a larger penalty.
    pub keep_violation: f64,
    /// Second-order corrections tried on a rejected step, each from the
    /// last one's trial point.
    pub max_corrections: usize,
}

impl Default for SqpSettings {
    fn default() -> Self {
        Self {
            // A spinning-car start converges in 290; a deadline cuts sooner.
            max_iterations: 400,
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
            // Half a rad/s: from 1 the first steps at the envelope's edge
            // (outside, 42.5 m) led into a local optimum 0.46 deg above
            // IPOPT's; from 0.5 the SQP reaches IPOPT's.
            initial_trust_radius: 0.5,
            max_trust_radius: 2.0,
            min_trust_radius: 1e-10,
            keep_violation: 0.9,
            // One correction left the inside change alternating between a
            // rejected full step and a halved trust region; five let the
            // terminal offset's curvature be corrected.
            max_corrections: 5,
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
    /// The caller's time budget ran out (an anytime stop, not a failure).
    TimeBudgetSpent,
    /// The trust region shrank below its bound without an acceptable step.
    TrustRegionCollapsed,
    Qp(QpError),
    /// The simulation left the finite numbers at the start point.
    EvaluationFailed,
}

impl From<SqpStatus> for cis_core::wire::PlanStatus {
    /// The solver-independent outcome.
    fn from(status: SqpStatus) -> Self {
        use cis_core::wire::PlanStatus as P;
        match status {
            SqpStatus::Converged => P::Converged,
            SqpStatus::LocallyInfeasible => P::Infeasible,
            SqpStatus::IterationLimit => P::IterationLimit,
            SqpStatus::DeadlineExceeded => P::DeadlineExceeded,
            SqpStatus::TimeBudgetSpent => P::TimeBudgetSpent,
            SqpStatus::TrustRegionCollapsed | SqpStatus::Qp(_) | SqpStatus::EvaluationFailed => {
                P::SolverFailed
            }
        }
    }
}

/// What a solve did.
#[derive(Debug, Clone, Copy)]
pub struct SqpInfo {
    pub status: SqpStatus,
    pub iterations: usize,
    /// Active-set changes over all QPs.
    pub qp_changes: usize,
    /// QPs solved (penalty updates and second-order corrections included).
    pub qp_solves: usize,
    /// Trial points simulated (values only: full steps and corrections).
    pub trial_evaluations: usize,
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
