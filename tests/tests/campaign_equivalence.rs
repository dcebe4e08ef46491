//! The campaign's in-process loop against the three processes over real
//! iceoryx2 in lockstep, for one D1 run (its plant, sensor seed and jitter
//! seed): the same true trajectory, and the same command kinds.

use std::path::Path;

use cis_core::body::BodyGeometry;
use cis_planner::campaign::distribution::Distribution;
use cis_planner::campaign::processes::{perception_flags, plant_file, sim_flags};
use cis_planner::campaign::run::{
    campaign_scenario, jitter_settings, sensor_settings, CampaignSetup,
};
use cis_planner::closed_loop::ControllerConfig;
use cis_tests::closed_loop;

#[test]
fn processes_in_lockstep_drive_the_campaigns_trajectory() {
    let d1 = Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/campaign/d1.toml");
    let setup = CampaignSetup {
        distribution: Distribution::read(&d1).unwrap(),
        seed: 1,
        controller: ControllerConfig::default(),
        duration_s: 3.0,
        body: BodyGeometry::default(),
        scenario: campaign_scenario().unwrap(),
        perception: None,
        scenario_file: None,
        replay_prefix: String::new(),
    };
    // Run 2 of seed 1: a 36 ms lag, mu 0.76, noise and jitter; it mixes
    // plans and shifted plans.
    let outcome = setup.run(2, "unused").unwrap();
    let record = &outcome.record;
    let sensor = sensor_settings(&record.plant, record.seeds.sensor, false);
    let jitter = jitter_settings(&record.plant, record.seeds.jitter);
    let dir = std::env::temp_dir().join(format!("cis-equivalence-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let plant = dir.join("plant.toml");
    std::fs::write(&plant, plant_file(&outcome.plant, &sensor)).unwrap();

    let perception = perception_flags(&jitter);
    let mut sim: Vec<String> = ["--lockstep", "--run", "3", "--plant"]
        .map(String::from)
        .to_vec();
    sim.push(plant.display().to_string());
    sim.extend(sim_flags(&sensor));
    fn refs(v: &[String]) -> Vec<&str> {
        v.iter().map(String::as_str).collect()
    }
    let run = closed_loop(
        "campaign-equivalence",
        &refs(&perception),
        &["--lockstep"],
        &refs(&sim),
    );
    let rows = run.trajectory["trajectory"]
        .as_array()
        .unwrap_or_else(|| panic!("no trajectory: {}", run.sim_stdout));
    assert_eq!(rows.len(), outcome.trace.true_states.len());
    let mut worst = 0.0f64;
    for (step, (row, state)) in rows.iter().zip(&outcome.trace.true_states).enumerate() {
        for (i, value) in state.iter().enumerate() {
            let there = row[i + 1].as_f64().unwrap();
            let gap = (there - value).abs();
            assert!(
                gap <= 1e-9,
                "step {step}, state element {i}: processes {there}, in process {value}"
            );
            worst = worst.max(gap);
        }
    }
    println!("largest difference of the true states: {worst:e}");
    // The planner's commands, cycle by cycle (the audit has one more: the
    // last state's, which no one applies).
    for cycle in &outcome.trace.cycles {
        let line = &run.audit[cycle.cycle as usize];
        let kind = format!("{:?}", cycle.kind).to_lowercase();
        assert_eq!(line["kind"], kind.as_str(), "cycle {}: {line}", cycle.cycle);
    }
    // `cis judge` on the processes' trajectory gives the campaign's verdict.
    let judged = std::process::Command::new(cis_tests::bin_dir().join("cis"))
        .arg("judge")
        .arg(run.processes.dir.join("trajectory.json"))
        .output()
        .expect("run cis judge");
    let judged: serde_json::Value =
        serde_json::from_slice(&judged.stdout).expect("cis judge prints JSON");
    assert_eq!(judged["passed"], record.passed, "{judged}");
    let worst_cg = judged["metrics"]["worst_cg_outside_m"].as_f64().unwrap();
    assert!(
        (worst_cg - record.metrics.worst_cg_outside_m).abs() <= 1e-9,
        "cis judge {worst_cg}, campaign {}",
        record.metrics.worst_cg_outside_m
    );
    let road = judged["metrics"]["body_road_clearance_m"].as_f64().unwrap();
    assert!((road - record.metrics.body_road_clearance_m).abs() <= 1e-9);
    std::fs::remove_dir_all(&dir).ok();
}
