//! The planner's result.

use cis_core::state::{StateVector, SteeringRates};
use cis_core::Verdict;

use crate::ipopt::{Multipliers, SolveStatus};
use crate::sqp::SqpStatus;
pub use cis_core::wire::PlanStatus;

/// A planned manoeuvre, checked by the verifier.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    pub initial_state: StateVector,
    /// Steering rates `[front, rear]` per 100 ms interval, rad/s.
    pub controls: Vec<SteeringRates>,
    /// Predicted states at every 10 ms integration point (301).
    pub states: Vec<StateVector>,
    pub four_wheel: bool,
    /// True peak |slip| over the horizon, by the verifier, degrees.
    pub peak_slip_deg: f64,
    /// The verifier's full report; `verdict.feasible` says whether the plan may be used.
    pub verdict: Verdict,
    pub info: SolveInfo,
    pub(crate) warm: WarmStart,
}

/// Which solver produced a plan, with how it ended in its own terms (the
/// solver-independent [`PlanStatus`] is in [`SolveInfo::status`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SolvedBy {
    /// The SQP alone; its end is exactly the plan's status.
    Sqp,
    Ipopt(SolveStatus),
    /// IPOPT, re-solving after the SQP stopped unfinished.
    IpoptAfterSqp {
        sqp: SqpStatus,
        ipopt: SolveStatus,
    },
}

impl SolvedBy {
    /// Whether IPOPT gave the final point.
    pub fn ipopt(&self) -> bool {
        !matches!(self, Self::Sqp)
    }
}

impl std::fmt::Display for SolvedBy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Sqp => f.write_str("SQP"),
            Self::Ipopt(status) => write!(f, "IPOPT ({status})"),
            Self::IpoptAfterSqp { sqp, ipopt } => {
                write!(f, "IPOPT ({ipopt}, after the SQP stopped: {sqp:?})")
            }
        }
    }
}

/// Solver statistics of one plan.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolveInfo {
    pub solved_by: SolvedBy,
    /// How the solve ended, whichever solver ran it.
    pub status: PlanStatus,
    pub iterations: usize,
    /// Wall time of the solver calls (both, after a fallback), s.
    pub solve_time_s: f64,
    /// The solver's objective: `s` or the KS peak, degrees.
    pub objective: f64,
    /// Whether this solve was warm-started.
    pub warm_started: bool,
    /// Input validation and problem set-up before IPOPT, s.
    pub build_s: f64,
    /// The verifier's re-simulation and checks, s.
    pub verify_s: f64,
}

/// The final point and multipliers, kept to warm-start the next solve.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct WarmStart {
    pub x: Vec<f64>,
    pub multipliers: Multipliers,
}

impl Plan {
    pub fn feasible(&self) -> bool {
        self.verdict.feasible
    }

    pub fn solve_ms(&self) -> f64 {
        self.info.solve_time_s * 1e3
    }
}
