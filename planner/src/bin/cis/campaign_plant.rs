//! A campaign run's plant as a `vehicle-sim --plant` file, and the commands
//! that run it as three processes (lockstep).

use std::path::Path;

use anyhow::Context;
use cis_planner::campaign::processes::{perception_flags, plant_file, sim_flags};
use cis_planner::campaign::run::{jitter_settings, sensor_settings, CampaignSetup, RunOutcome};

pub fn write(path: &Path, outcome: &RunOutcome, setup: &CampaignSetup) -> anyhow::Result<()> {
    let record = &outcome.record;
    let sensor = sensor_settings(
        &record.plant,
        record.seeds.sensor,
        setup.controller.four_wheel,
    );
    let jitter = jitter_settings(&record.plant, record.seeds.jitter);
    std::fs::write(path, plant_file(&outcome.plant, &sensor))
        .with_context(|| format!("cannot write {}", path.display()))?;
    let four_wheel = if setup.controller.four_wheel {
        " --four-wheel"
    } else {
        ""
    };
    println!(
        "cis campaign: wrote {}; as three processes:",
        path.display()
    );
    // The car's speed and the scenario file, where the campaign has them.
    let speed_m_s = setup.scenario.spec.speed_m_s;
    let speed = if speed_m_s != 35.0 {
        format!(" --speed {speed_m_s}")
    } else {
        String::new()
    };
    let scenario = setup.scenario_file.as_ref().map_or(String::new(), |f| {
        format!(" --scenario-file {}", f.display())
    });
    println!(
        "    perception-stub {}{speed}{scenario}",
        perception_flags(&jitter).join(" ")
    );
    println!("    planner --lockstep{four_wheel}");
    println!(
        "    vehicle-sim --lockstep{four_wheel} --run {} --plant {} {}{speed}",
        setup.duration_s,
        path.display(),
        sim_flags(&sensor).join(" ")
    );
    Ok(())
}
