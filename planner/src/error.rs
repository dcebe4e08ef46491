//! Why a plan could not be made.

use cis_core::state::StateError;
use cis_core::steady::SteadyError;
use cis_core::verify::VerifyError;
use cis_core::TubeError;

use crate::ipopt::IpoptError;
use crate::plan::{Plan, PlanStatus};

#[derive(Debug, Clone, thiserror::Error)]
pub enum PlanError {
    #[error("invalid initial state: {0}")]
    InvalidState(#[from] StateError),
    #[error("invalid drivable tube: {0}")]
    InvalidTube(#[from] TubeError),
    #[error("no stable end in the target lane: {0}")]
    NoTerminalState(#[from] SteadyError),
    #[error("unsupported options: {0}")]
    UnsupportedOptions(String),
    #[error("invalid warm start: {0}")]
    InvalidWarmStart(String),
    #[error("IPOPT: {0}")]
    Ipopt(#[from] IpoptError),
    #[error("verifier could not run: {0}")]
    Verify(#[from] VerifyError),
    /// The solve ended without a plan the verifier accepts. The rejected plan
    /// is attached for diagnosis; it must never be executed.
    #[error("infeasible: {reason} (solve status {status}, {iterations} iterations)")]
    Infeasible {
        status: PlanStatus,
        iterations: usize,
        reason: String,
        rejected: Box<Plan>,
    },
}
