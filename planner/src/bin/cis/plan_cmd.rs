//! `cis plan`: solve the seed scenario (or a variant), verify, report.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{anyhow, Context};
use cis_cli::exit::{Classify, Failure};
use cis_cli::road::{RoadArgs, SideArgs};
use cis_core::road::{generate, RoadError, RoadSpec, SPEED_RANGE_M_S};
use cis_planner::cli::RobustArgs;
use cis_planner::{ObjectiveForm, PlanError, Planner, PlannerOptions, SolverKind, SEED_RHO};
use clap::{Args, ValueEnum};

use crate::{plot, report};

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Scenario {
    /// The seed paper's curved highway: r = 500 m, 3.7 m lanes, 35 m/s, obstacle 55 m ahead.
    Seed,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Objective {
    /// Minimise s with -s <= alpha_i <= s at every point (fast, the default).
    Epigraph,
    /// The paper's KS smooth max with rho = 80 on degrees (slow to converge).
    Ks,
}

#[derive(Debug, Args)]
// Negative numbers are values, rejected by value with the option named.
#[command(allow_negative_numbers = true)]
pub struct PlanArgs {
    /// Scenario to plan.
    #[arg(long, value_enum, default_value = "seed")]
    scenario: Scenario,
    /// Steer the rear axle too (four-wheel steering); the default is front only.
    #[arg(long)]
    four_wheel: bool,
    #[command(flatten)]
    side: SideArgs,
    #[command(flatten)]
    road: RoadArgs,
    /// Distance to the obstacle along the host lane's centre, m.
    #[arg(long, value_name = "M", default_value_t = 55.0)]
    obstacle: f64,
    /// The car's speed, m/s, in [5, 70] (the tube grows to cover its reach;
    /// the curve must be one the tires can hold at this speed).
    #[arg(long, value_name = "M/S", default_value_t = 35.0)]
    speed: f64,
    /// How the peak slip is minimised.
    #[arg(long, value_enum, default_value = "epigraph")]
    objective: Objective,
    /// The NLP solver [default: sqp for the epigraph, ipopt for ks].
    #[arg(long, value_enum)]
    solver: Option<SolverKind>,
    /// Print the plan as one JSON object on stdout (see README for the fields).
    #[arg(long)]
    json: bool,
    /// Write an SVG plot: road, tube, obstacle and trajectory; slips and steering against time.
    #[arg(long, value_name = "FILE")]
    plot: Option<PathBuf>,
    /// Overlay an actual trajectory on the plot (the JSON `vehicle-sim` writes).
    #[arg(long, value_name = "FILE", requires = "plot")]
    actual: Option<PathBuf>,
    #[command(flatten)]
    robust: RobustArgs,
}

pub fn run(args: &PlanArgs) -> ExitCode {
    plan(args).unwrap_or_else(|failure| failure.report("cis plan"))
}

/// The exit code of a plan made (1 if the verifier rejected it); the flags
/// and the `--actual` file are the user's input, the solve and the plot
/// the run's.
fn plan(args: &PlanArgs) -> Result<ExitCode, Failure> {
    check_speed("--speed", args.speed).input()?;
    args.road.check().input()?;
    let spec = RoadSpec {
        radius_m: args.road.radius_m(),
        turn: args.road.turn.into(),
        side: args.side.side.into(),
        obstacle_m: args.obstacle,
        ..RoadSpec::default()
    };
    let robust = args.robust.options().input()?;
    let options = PlannerOptions::builder()
        .robust(robust)
        .four_wheel(args.four_wheel)
        .objective(match args.objective {
            Objective::Epigraph => ObjectiveForm::Epigraph,
            Objective::Ks => ObjectiveForm::Ks { rho: SEED_RHO },
        })
        .solver(match (args.solver, args.objective) {
            (Some(solver), _) => solver,
            (None, Objective::Epigraph) => SolverKind::Sqp,
            (None, Objective::Ks) => SolverKind::Ipopt,
        })
        .max_iterations(match args.objective {
            Objective::Epigraph => 500,
            Objective::Ks => 3000,
        })
        .build();
    let spec = spec.at_speed(args.speed, options.horizon.duration_s());
    let scenario = generate(&spec, &options.params)
        .map_err(|e| Failure::input(anyhow!(flag_error(&e, &spec))))?;
    // The options come from the flags: a solver that refuses them is the user's.
    let mut planner = Planner::new(options)
        .context("cannot start the solver")
        .input()?;
    let (plan, failure) = match planner.solve(&scenario.initial_state, &scenario.tube, None) {
        Ok(plan) => (plan, None),
        Err(PlanError::Infeasible {
            rejected, reason, ..
        }) => (*rejected, Some(reason)),
        Err(e) => return Err(Failure::runtime(e)),
    };
    let params = planner.options().params;
    if args.json {
        println!("{}", report::plan_json(&plan, &scenario.tube, &params));
    } else {
        print!("{}", report::summary(&plan, &args_label(args)));
    }
    if let Some(path) = &args.plot {
        let points = report::trajectory_points(&plan, &params);
        let actual = args
            .actual
            .as_deref()
            .map(report::read_actual)
            .transpose()
            .input()?;
        let title = format!(
            "CIS {}: peak slip {:.2} deg ({})",
            args_label(args),
            plan.peak_slip_deg,
            if failure.is_none() {
                "verified"
            } else {
                "REJECTED"
            }
        );
        let data = plot::PlotData {
            title: &title,
            lane_lines: &scenario.lane_lines,
            tube_left: &scenario.tube.left,
            tube_right: &scenario.tube.right,
            obstacle: &scenario.obstacle,
            planned: &points,
            actual: actual.as_deref(),
            slip_limit_deg: planner.options().verifier.slip_limit_deg,
        };
        plot::render_svg(path, &data).runtime()?;
    }
    Ok(match failure {
        None => ExitCode::SUCCESS,
        Some(reason) => {
            eprintln!("cis plan: infeasible: {reason}");
            ExitCode::from(1)
        }
    })
}

fn args_label(args: &PlanArgs) -> String {
    let road = args.road.label();
    let steering = if args.four_wheel {
        "four-wheel"
    } else {
        "front-only"
    };
    let side = args.side.side.name();
    format!(
        "{side} change, {road}, obstacle {} m, {} m/s, {steering}",
        args.obstacle, args.speed
    )
}

/// A road error in terms of the flag the user set, not the field behind it
/// (the tube's end follows from `--obstacle`, the radius is `--radius`).
fn flag_error(error: &RoadError, spec: &RoadSpec) -> String {
    match error {
        RoadError::BadParameter { name, value, why } => match *name {
            "radius_m" => format!("--radius {}: {why}", short(*value)),
            "obstacle_m" => format!("--obstacle {}: {why}", short(*value)),
            "end_m" => format!(
                "--obstacle {}: must lie at least {} m before the end of the tube, at {} m",
                short(spec.obstacle_m),
                spec.step_m,
                spec.end_m
            ),
            _ => format!("bad scenario: {error}"),
        },
        RoadError::Steady(inner) => format!("--speed {}: {inner}", short(spec.speed_m_s)),
    }
}

/// A speed flag outside [`SPEED_RANGE_M_S`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{flag} {}: must be in [{}, {}] m/s", short(*speed), SPEED_RANGE_M_S.0, SPEED_RANGE_M_S.1)]
pub struct SpeedFlagError {
    pub flag: &'static str,
    pub speed: f64,
}

/// `flag`'s speed checked against [`SPEED_RANGE_M_S`].
pub fn check_speed(flag: &'static str, speed: f64) -> Result<(), SpeedFlagError> {
    let (low, high) = SPEED_RANGE_M_S;
    if speed.is_finite() && (low..=high).contains(&speed) {
        Ok(())
    } else {
        Err(SpeedFlagError { flag, speed })
    }
}

/// A number as typed, or in exponent form when it would be long.
pub fn short(value: f64) -> String {
    if value.is_finite() && value.abs() >= 1e6 {
        format!("{value:e}")
    } else {
        format!("{value}")
    }
}
