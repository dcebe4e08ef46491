//! `cis`: command-line front end of the collision-imminent steering planner.

mod plan_cmd;
mod plot;
mod report;

use std::process::ExitCode;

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
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Command::Plan(args) => plan_cmd::run(&args),
    }
}
