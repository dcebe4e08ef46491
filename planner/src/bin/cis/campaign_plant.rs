//! A campaign run's plant as a `vehicle-sim --plant` file, and the flags
//! that give the three processes the run's sensor and perception seeds.

use std::path::Path;

use cis_planner::campaign::run::{sensor_settings, CampaignSetup, RunOutcome};

pub fn write(path: &Path, outcome: &RunOutcome, _setup: &CampaignSetup) -> Result<(), String> {
    let text = toml::to_string(&outcome.plant).map_err(|e| e.to_string())?;
    std::fs::write(path, text).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    let sensor = sensor_settings(
        &outcome.record.plant,
        outcome.record.seeds.sensor,
        outcome.plant.four_wheel,
    );
    println!(
        "cis campaign: wrote {}; sensor {}",
        path.display(),
        serde_json::to_string(&sensor).map_err(|e| e.to_string())?
    );
    Ok(())
}
