//! `cis`: command-line front end of the collision-imminent steering planner.

mod campaign_cmd;
mod campaign_plant;
mod campaign_plot;
mod campaign_replay;
mod envelope_cmd;
mod envelope_plot;
mod judge_cmd;
mod plan_cmd;
mod plot;
mod report;

use std::process::ExitCode;

use anyhow::Context;
use cis_cli::exit::{Classify, Failure};
use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(name = "cis", version, about = "Minimum-slip collision-imminent steering (CIS) planner", long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Plan one 3-second lane change around the obstacle and verify it.
    Plan(plan_cmd::PlanArgs),
    /// Monte Carlo robustness campaign: seeded closed loops over a plant distribution.
    Campaign(campaign_cmd::CampaignArgs),
    /// Map feasibility and peak slip over obstacle distance x speed, with the braking-only boundary.
    Envelope(envelope_cmd::EnvelopeArgs),
    /// Summarise a planner audit file: p50/p90/p99/max per stage and per hop, deadline misses.
    Audit(AuditArgs),
    /// Judge a vehicle-sim trajectory by the campaign's criteria (JSON; exit 1 if it fails).
    Judge(judge_cmd::JudgeArgs),
}

#[derive(clap::Args)]
struct AuditArgs {
    /// The audit file (one JSON object per planning cycle).
    file: std::path::PathBuf,
    /// Print the summary as JSON.
    #[arg(long)]
    json: bool,
}

fn audit(args: &AuditArgs) -> Result<(), Failure> {
    let text = std::fs::read_to_string(&args.file)
        .with_context(|| format!("cannot read {}", args.file.display()))
        .input()?;
    let summary = cis_planner::audit::summarise(&text);
    if args.json {
        println!("{}", serde_json::to_string(&summary).runtime()?);
    } else {
        print!("{summary}");
    }
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    // Diagnostics on request only (e.g. RUST_LOG=cis_planner::sqp=trace for
    // every SQP iteration); stdout stays the JSON or the report.
    cis_cli::logging::init(cis_cli::logging::TOOL_DEFAULT);
    match cli.command {
        Command::Plan(args) => plan_cmd::run(&args),
        Command::Audit(args) => match audit(&args) {
            Ok(()) => ExitCode::SUCCESS,
            Err(failure) => failure.report("cis audit"),
        },
        Command::Campaign(args) => campaign_cmd::run(&args),
        Command::Envelope(args) => envelope_cmd::run(&args),
        Command::Judge(args) => judge_cmd::run(&args),
    }
}
