//! Minimum-slip collision-imminent steering on curved roads by nonlinear MPC
//! (the seed paper, read with `READING-NOTES.md`).
//!
//! The planner finds the 3-second steering manoeuvre that changes lanes
//! around an obstacle inside a drivable tube while minimising the peak tire
//! slip. Parts, each small: [`options`] (settings with a builder), [`ocp`]
//! (the problem: layout, evaluation with exact derivatives), [`ipopt`] (a
//! safe layer over `ipopt-sys`), [`planner`] (solve and warm start) and the
//! independent verifier in `cis_core::verify`. No middleware here.

// Index loops mirror the matrix notation of the numerics.
#![allow(clippy::needless_range_loop)]

pub mod audit;
pub mod braking_watch;
pub mod campaign;
pub mod cli;
pub mod closed_loop;
pub mod decider;
pub mod decision;
pub mod envelope;
pub mod error;
pub mod estimate;
pub mod ipopt;
pub mod lane_keeping;
pub mod mpc;
pub mod ocp;
pub mod options;
pub mod plan;
pub mod planner;
pub mod sqp;

pub use error::PlanError;
pub use ipopt::SolveStatus;
pub use options::{
    ConstraintForm, IterationBudget, ObjectiveForm, PlannerOptions, RobustOptions, SolverKind,
    TimeBudget, SEED_RHO,
};
pub use plan::{Plan, PlanStatus, SolveInfo, SolvedBy};
pub use planner::{solve, Planner};
