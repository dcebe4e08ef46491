//! The CIS envelope: where a verified lane change exists, and where braking
//! alone would do, over a grid of obstacle distance and speed. One map per
//! road radius, side and steering (front-only or four-wheel).

pub mod cell;
pub mod grid;
pub mod run;

use cis_core::braking::BrakingVerdict;
use cis_core::road::LaneChangeSide;
use serde::Serialize;

pub use cell::{braking_boundary_m, solve_cell, CellSetup};
pub use grid::{Axis, AxisError, Grid};
pub use run::{run_envelope, EnvelopeError};

/// What one map holds fixed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MapKey {
    /// Radius of the host lane's centre, m; `None` for a straight road.
    pub radius_m: Option<f64>,
    pub side: LaneChangeSide,
    pub four_wheel: bool,
}

impl MapKey {
    /// A short name for files: `r500-outside-front`, `straight-inside-4ws`.
    pub fn slug(&self) -> String {
        let road = match self.radius_m {
            Some(r) => format!("r{r}"),
            None => "straight".to_owned(),
        };
        let side = match self.side {
            LaneChangeSide::Outside => "outside",
            LaneChangeSide::Inside => "inside",
        };
        let steering = if self.four_wheel { "4ws" } else { "front" };
        format!("{road}-{side}-{steering}")
    }
}

/// One grid cell's outcome.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CellResult {
    /// Obstacle distance along the host lane's centre from the CG, m.
    pub distance_m: f64,
    pub speed_m_s: f64,
    /// Only a plan the verifier accepts makes a cell feasible.
    pub feasible: bool,
    /// The verified plan's peak slip, degrees; `None` when infeasible.
    pub peak_slip_deg: Option<f64>,
    pub iterations: usize,
    /// The solver's wall time, ms.
    pub solve_ms: f64,
    /// The solver's status, or why no solve ran.
    pub status: String,
    /// Why the cell is infeasible (the verifier's or the set-up's reason).
    pub reason: Option<String>,
    pub braking: BrakingVerdict,
}

/// One map's cells, speed-major (all distances at the first speed first).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EnvelopeMap {
    pub key: MapKey,
    pub cells: Vec<CellResult>,
}
