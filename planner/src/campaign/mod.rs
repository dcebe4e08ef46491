//! The Monte Carlo robustness campaign: seeded closed loops over a plant
//! distribution, each judged on its true trajectory.

pub mod distribution;
pub mod metrics;
pub mod processes;
pub mod run;
pub mod summary;

use serde::{Deserialize, Serialize};

use crate::estimate::ModelEstimate;
use distribution::PlantDraw;
use metrics::{Criteria, RunMetrics};

/// The seeds of one run: the campaign's seed and the run's index fix all of
/// them (the plant's draws, the sensor's noise, the tube's jitter), so a
/// run is the same whatever the thread that ran it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct RunSeeds {
    pub campaign: u64,
    pub run: u64,
    pub sensor: u64,
    pub jitter: u64,
}

/// One line of `runs.jsonl`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunRecord {
    pub index: u64,
    pub seeds: RunSeeds,
    pub plant: PlantDraw,
    pub passed: bool,
    pub criteria: Criteria,
    pub peak_slip_deg: f64,
    pub metrics: RunMetrics,
    /// What the planner's estimator believed at the run's end.
    pub final_estimate: ModelEstimate,
    /// The command that replays this run alone.
    pub replay: String,
}
