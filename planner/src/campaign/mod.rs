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

/// Per-cycle solver iterations of one run (cycles that solved only).
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct SolverIterations {
    pub warm: Vec<u32>,
    pub cold: Vec<u32>,
}

impl SolverIterations {
    pub fn of(cycles: &[crate::closed_loop::CycleRecord]) -> Self {
        let mut out = Self::default();
        for c in cycles.iter().filter(|c| c.iterations > 0) {
            let n = u32::try_from(c.iterations).unwrap_or(u32::MAX);
            if c.warm_started {
                out.warm.push(n);
            } else {
                out.cold.push(n);
            }
        }
        out
    }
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
    /// Solver iterations of each cycle that solved, by how its full solve
    /// started: the solve effort, deterministic where wall time is not.
    #[serde(default)]
    pub iterations: SolverIterations,
    /// The command that replays this run alone.
    pub replay: String,
    /// With a scenario file: what the decision layer decided, cycle by cycle.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub decisions: Option<RunDecisions>,
}

/// A run's decisions (the decision layer's, with a scenario file).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RunDecisions {
    /// Cycles per decision and side, side switches, `none_feasible` cycles.
    #[serde(flatten)]
    pub tally: crate::audit::DecisionTally,
    /// The lanes the run was judged in: those it steered into (a verified
    /// or a recovery plan; `host`: the pass beside the obstacle in the
    /// host lane), else the first of the road's lanes.
    pub judged_lanes: Vec<cis_core::wire::CandidateSide>,
}
