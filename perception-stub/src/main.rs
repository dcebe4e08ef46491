//! `perception-stub`: generates the seed road's drivable tube. For now it
//! prints the tube (with the initial state and the target lane) as one JSON
//! object; publishing it over iceoryx2 at 10 Hz is the next milestone.

use std::process::ExitCode;

use cis_core::road::{generate, LaneChangeSide, RoadSpec, Turn};
use cis_core::VehicleParams;
use clap::{Parser, ValueEnum};

#[derive(Debug, Clone, Copy, ValueEnum)]
enum Side {
    Outside,
    Inside,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum CurveTurn {
    Right,
    Left,
}

/// Print the drivable tube of the seed road (or a variant) as JSON.
#[derive(Parser)]
#[command(name = "perception-stub", version)]
struct Args {
    /// Radius of the host lane's centre, m.
    #[arg(
        long,
        value_name = "M",
        default_value_t = 500.0,
        conflicts_with = "straight"
    )]
    radius: f64,
    /// A straight road instead of the curve.
    #[arg(long)]
    straight: bool,
    /// Direction of the curve.
    #[arg(long, value_enum, default_value = "right")]
    turn: CurveTurn,
    /// Which neighbouring lane the tube leads into.
    #[arg(long, value_enum, default_value = "outside")]
    side: Side,
    /// Lane width, m.
    #[arg(long, value_name = "M", default_value_t = 3.7)]
    lane_width: f64,
    /// Distance to the obstacle along the host lane's centre, m.
    #[arg(long, value_name = "M", default_value_t = 55.0)]
    obstacle: f64,
}

fn main() -> ExitCode {
    let args = Args::parse();
    let spec = RoadSpec {
        radius_m: (!args.straight).then_some(args.radius),
        turn: match args.turn {
            CurveTurn::Right => Turn::Right,
            CurveTurn::Left => Turn::Left,
        },
        side: match args.side {
            Side::Outside => LaneChangeSide::Outside,
            Side::Inside => LaneChangeSide::Inside,
        },
        lane_width_m: args.lane_width,
        obstacle_m: args.obstacle,
        ..RoadSpec::default()
    };
    match generate(&spec, &VehicleParams::default()) {
        Ok(scenario) => {
            let out = serde_json::json!({
                "tube": scenario.tube,
                "initial_state": scenario.initial_state,
                "obstacle": scenario.obstacle,
            });
            println!("{out}");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("perception-stub: {e}");
            ExitCode::from(2)
        }
    }
}
