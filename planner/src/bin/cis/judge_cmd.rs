//! `cis judge`: a `vehicle-sim` trajectory judged by the campaign's own
//! criteria (the CG against the squeezed tube with its 1 cm tolerance, the
//! body against the painted road and the obstacle, spins), so that a run
//! of the three processes and an in-process campaign run count alike. The
//! sim's own verdict is stricter: every path limit, the 8 deg slip too.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{anyhow, Context};
use cis_cli::exit::{Classify, Failure};
use cis_core::body::BodyGeometry;
use cis_core::state::{StateVector, NX};
use cis_core::VehicleParams;
use cis_planner::campaign::metrics::{judge, CommandCounts};
use cis_planner::campaign::run::campaign_scenario;
use serde::Deserialize;

#[derive(clap::Args)]
pub struct JudgeArgs {
    /// The trajectory file `vehicle-sim --out` wrote (JSON), on the seed road.
    file: PathBuf,
}

/// The parts of vehicle-sim's report the judgement needs.
#[derive(Deserialize)]
struct SimReport {
    columns: Vec<String>,
    trajectory: Vec<Vec<f64>>,
    plant: SimPlant,
    #[serde(default)]
    commands: std::collections::BTreeMap<String, u64>,
    #[serde(default)]
    brake_requests: u64,
}

#[derive(Deserialize)]
struct SimPlant {
    params: VehicleParams,
}

pub fn run(args: &JudgeArgs) -> ExitCode {
    match judged(args) {
        Ok((passed, json)) => {
            println!("{json}");
            if passed {
                ExitCode::SUCCESS
            } else {
                ExitCode::from(1)
            }
        }
        Err(failure) => failure.report("cis judge"),
    }
}

/// The verdict and its JSON; the file is the user's input.
fn judged(args: &JudgeArgs) -> Result<(bool, String), Failure> {
    let name = args.file.display();
    let text = std::fs::read_to_string(&args.file)
        .with_context(|| format!("cannot read {name}"))
        .input()?;
    let report: SimReport = serde_json::from_str(&text)
        .with_context(|| format!("{name} is not a vehicle-sim trajectory"))
        .input()?;
    // The state's columns follow the time column, in the model's order.
    let expected = cis_core::state::NAMES;
    if report.columns.get(1..=NX).is_none_or(|c| c != expected) {
        return Err(Failure::input(anyhow!(
            "{name}: columns {:?} do not start with t, {}",
            report.columns,
            expected.join(", ")
        )));
    }
    let states = report
        .trajectory
        .iter()
        .enumerate()
        .map(|(i, row)| {
            row.get(1..=NX)
                .and_then(|s| StateVector::try_from(s).ok())
                .ok_or_else(|| anyhow!("{name}: trajectory row {i} has {} values", row.len()))
        })
        .collect::<Result<Vec<_>, _>>()
        .input()?;
    if states.is_empty() {
        return Err(Failure::input(anyhow!("{name}: the trajectory is empty")));
    }
    let count = |kind: &str| report.commands.get(kind).copied().unwrap_or(0);
    let commands = CommandCounts {
        plan: count("plan"),
        shifted: count("shifted"),
        fallback: count("fallback"),
        cruise: count("cruise"),
        recovery: count("recovery"),
        brake: count("brake"),
        brake_requests: report.brake_requests,
    };
    let scenario = campaign_scenario().runtime()?;
    let metrics = judge(
        &states,
        &report.plant.params,
        &BodyGeometry::default(),
        &scenario,
        commands,
    );
    let json = serde_json::json!({
        "passed": metrics.passed(),
        "criteria": metrics.criteria(),
        "peak_slip_deg": metrics.peak_slip_deg(),
        "metrics": metrics,
    });
    Ok((metrics.passed(), json.to_string()))
}
