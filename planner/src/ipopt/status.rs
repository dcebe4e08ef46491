//! IPOPT's return codes as a Rust enum.

use ipopt_sys as sys;
use serde::{Deserialize, Serialize};

/// How a solve ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SolveStatus {
    Succeeded,
    SolvedToAcceptableLevel,
    InfeasibleProblemDetected,
    SearchDirectionTooSmall,
    DivergingIterates,
    /// Our deadline (the `max_solve_time` option) stopped the solve.
    DeadlineExceeded,
    UserRequestedStop,
    FeasiblePointFound,
    MaximumIterationsExceeded,
    MaximumCpuTimeExceeded,
    RestorationFailed,
    ErrorInStepComputation,
    NotEnoughDegreesOfFreedom,
    InvalidProblemDefinition,
    InvalidOption,
    InvalidNumberDetected,
    /// A callback failed (a panic caught at the FFI boundary).
    EvaluationError,
    InternalError,
}

impl SolveStatus {
    pub(crate) fn from_raw(raw: sys::CNLP_ApplicationReturnStatus) -> Self {
        match raw {
            sys::CNLP_ApplicationReturnStatus_CNLP_SOLVE_SUCCEEDED => Self::Succeeded,
            sys::CNLP_ApplicationReturnStatus_CNLP_SOLVED_TO_ACCEPTABLE_LEVEL => {
                Self::SolvedToAcceptableLevel
            }
            sys::CNLP_ApplicationReturnStatus_CNLP_INFEASIBLE_PROBLEM_DETECTED => {
                Self::InfeasibleProblemDetected
            }
            sys::CNLP_ApplicationReturnStatus_CNLP_SEARCH_DIRECTION_BECOMES_TOO_SMALL => {
                Self::SearchDirectionTooSmall
            }
            sys::CNLP_ApplicationReturnStatus_CNLP_DIVERGING_ITERATES => Self::DivergingIterates,
            sys::CNLP_ApplicationReturnStatus_CNLP_USER_REQUESTED_STOP => Self::UserRequestedStop,
            sys::CNLP_ApplicationReturnStatus_CNLP_FEASIBLE_POINT_FOUND => Self::FeasiblePointFound,
            sys::CNLP_ApplicationReturnStatus_CNLP_MAXIMUM_ITERATIONS_EXCEEDED => {
                Self::MaximumIterationsExceeded
            }
            sys::CNLP_ApplicationReturnStatus_CNLP_MAXIMUM_CPUTIME_EXCEEDED => {
                Self::MaximumCpuTimeExceeded
            }
            sys::CNLP_ApplicationReturnStatus_CNLP_RESTORATION_FAILED => Self::RestorationFailed,
            sys::CNLP_ApplicationReturnStatus_CNLP_ERROR_IN_STEP_COMPUTATION => {
                Self::ErrorInStepComputation
            }
            sys::CNLP_ApplicationReturnStatus_CNLP_NOT_ENOUGH_DEGREES_OF_FREEDOM => {
                Self::NotEnoughDegreesOfFreedom
            }
            sys::CNLP_ApplicationReturnStatus_CNLP_INVALID_PROBLEM_DEFINITION => {
                Self::InvalidProblemDefinition
            }
            sys::CNLP_ApplicationReturnStatus_CNLP_INVALID_OPTION => Self::InvalidOption,
            sys::CNLP_ApplicationReturnStatus_CNLP_INVALID_NUMBER_DETECTED => {
                Self::InvalidNumberDetected
            }
            _ => Self::InternalError,
        }
    }

    /// IPOPT reached its convergence test (fully or to the acceptable level).
    pub fn converged(&self) -> bool {
        matches!(self, Self::Succeeded | Self::SolvedToAcceptableLevel)
    }
}

impl std::fmt::Display for SolveStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let text = serde_json::to_value(self)
            .ok()
            .and_then(|v| v.as_str().map(str::to_owned));
        f.write_str(text.as_deref().unwrap_or("unknown"))
    }
}

impl From<SolveStatus> for cis_core::wire::PlanStatus {
    /// The solver-independent outcome.
    fn from(status: SolveStatus) -> Self {
        use cis_core::wire::PlanStatus as P;
        match status {
            SolveStatus::Succeeded
            | SolveStatus::SolvedToAcceptableLevel
            | SolveStatus::FeasiblePointFound => P::Converged,
            SolveStatus::InfeasibleProblemDetected => P::Infeasible,
            SolveStatus::DeadlineExceeded => P::DeadlineExceeded,
            SolveStatus::MaximumIterationsExceeded => P::IterationLimit,
            SolveStatus::MaximumCpuTimeExceeded => P::TimeBudgetSpent,
            _ => P::SolverFailed,
        }
    }
}
