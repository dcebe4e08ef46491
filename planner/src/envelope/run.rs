//! Every cell of every map, on worker threads that each take the next cell
//! from a shared counter (as `cis campaign` does); each worker keeps its
//! own planners, the SQP's workspaces not being shared.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use super::cell::{solve_cell, CellError, CellSetup};
use super::{CellResult, EnvelopeMap, Grid, MapKey};
use crate::{PlanError, Planner};

/// Why an envelope stopped: the first error of any worker.
#[derive(Debug, Clone, thiserror::Error)]
pub enum EnvelopeError {
    #[error("cannot start the planner: {0}")]
    Planner(PlanError),
    /// A cell of the map `slug` that the grid's checks should have refused.
    #[error("{slug}: {cause}")]
    Cell { slug: String, cause: CellError },
    #[error("a worker panicked")]
    WorkerPanicked,
    #[error("{0}: a cell was not solved")]
    Unsolved(String),
}

/// Solves every cell of `maps` over `grid` on `jobs` threads, calling
/// `progress` once per finished cell (from any thread). The first error
/// stops the run.
pub fn run_envelope(
    setup: &CellSetup,
    maps: &[MapKey],
    grid: &Grid,
    jobs: usize,
    progress: &(dyn Fn(&CellResult) + Sync),
) -> Result<Vec<EnvelopeMap>, EnvelopeError> {
    let per_map = grid.cells();
    let total = per_map * maps.len();
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<CellResult>>> = Mutex::new(vec![None; total]);
    let failure: Mutex<Option<EnvelopeError>> = Mutex::new(None);
    std::thread::scope(|scope| {
        for _ in 0..jobs.clamp(1, total.max(1)) {
            scope.spawn(|| {
                // Front-only and four-wheel planners, made when first needed.
                let mut planners: [Option<Planner>; 2] = [None, None];
                loop {
                    let index = next.fetch_add(1, Ordering::Relaxed);
                    if index >= total {
                        return;
                    }
                    let key = maps[index / per_map];
                    let (distance_m, speed_m_s) = grid.cell(index % per_map);
                    let slot = &mut planners[usize::from(key.four_wheel)];
                    if slot.is_none() {
                        match setup.planner(key.four_wheel) {
                            Ok(planner) => *slot = Some(planner),
                            Err(e) => {
                                stop(&next, total, &failure, EnvelopeError::Planner(e));
                                return;
                            }
                        }
                    }
                    let Some(planner) = slot.as_mut() else { return };
                    let road = (key.radius_m, key.side);
                    match solve_cell(planner, setup, road, distance_m, speed_m_s) {
                        Ok(cell) => {
                            progress(&cell);
                            if let Ok(mut results) = results.lock() {
                                results[index] = Some(cell);
                            }
                        }
                        Err(e) => {
                            let slug = key.slug();
                            stop(
                                &next,
                                total,
                                &failure,
                                EnvelopeError::Cell { slug, cause: e },
                            );
                            return;
                        }
                    }
                }
            });
        }
    });
    if let Some(error) = failure.into_inner().ok().flatten() {
        return Err(error);
    }
    let mut cells = results
        .into_inner()
        .map_err(|_| EnvelopeError::WorkerPanicked)?
        .into_iter();
    maps.iter()
        .map(|&key| {
            let cells: Option<Vec<CellResult>> = cells.by_ref().take(per_map).collect();
            cells
                .map(|cells| EnvelopeMap { key, cells })
                .ok_or_else(|| EnvelopeError::Unsolved(key.slug()))
        })
        .collect()
}

/// Records the first error and lets the other workers run out of cells.
fn stop(
    next: &AtomicUsize,
    total: usize,
    failure: &Mutex<Option<EnvelopeError>>,
    error: EnvelopeError,
) {
    next.store(total, Ordering::Relaxed);
    if let Ok(mut failure) = failure.lock() {
        failure.get_or_insert(error);
    }
}
