//! `cis envelope`: where a verified lane change exists and where braking
//! alone would do, over obstacle distance x speed (see README, "The CIS
//! envelope").

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{anyhow, Context};
use cis_cli::exit::{Classify, Failure};
use cis_core::braking::{BrakingError, DEFAULT_DELAY_S};
use cis_core::road::{LaneChangeSide, RoadSpec, RADIUS_RANGE_M, SPEED_RANGE_M_S};
use cis_planner::envelope::{
    braking_boundary_m, run_envelope, Axis, CellResult, CellSetup, EnvelopeMap, Grid, MapKey,
};
use cis_planner::SolverKind;
use clap::{Args, ValueEnum};
use serde::Serialize;

use crate::envelope_plot::{heat_map, MapView};

/// The obstacle distances a map may span, m: beyond the transition at the
/// near end, and short of the tube's end at the far one.
const DISTANCE_RANGE_M: (f64, f64) = (5.0, 150.0);

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Sides {
    /// Away from the curve's centre (left on the seed's right-hand curve).
    Outside,
    /// Towards the curve's centre.
    Inside,
    /// A map of each.
    Both,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Steering {
    /// Front-only steering (the seed's).
    Front,
    /// Front and rear axles steered.
    FourWheel,
    /// A map of each.
    Both,
}

#[derive(Debug, Args)]
#[command(allow_negative_numbers = true)]
pub struct EnvelopeArgs {
    /// Road radii, one map each: comma-separated metres in [20, 100000], or `straight`.
    #[arg(long, value_name = "M|straight", value_delimiter = ',', default_value = "500", value_parser = parse_radius)]
    radius: Vec<Radius>,
    /// Which lane changes to map.
    #[arg(long, value_enum, default_value = "both")]
    side: Sides,
    /// Which steering to map.
    #[arg(long, value_enum, default_value = "front")]
    steering: Steering,
    /// Nearest obstacle distance, m, in [5, 150] (along the host lane, from the CG).
    #[arg(long, value_name = "M", default_value_t = 30.0)]
    distance_from: f64,
    /// Farthest obstacle distance, m, in [5, 150].
    #[arg(long, value_name = "M", default_value_t = 90.0)]
    distance_to: f64,
    /// Spacing of the distances, m, > 0 (at most 200 points).
    #[arg(long, value_name = "M", default_value_t = 2.5)]
    distance_step: f64,
    /// Lowest speed, m/s, in [5, 70].
    #[arg(long, value_name = "M/S", default_value_t = 20.0)]
    speed_from: f64,
    /// Highest speed, m/s, in [5, 70].
    #[arg(long, value_name = "M/S", default_value_t = 40.0)]
    speed_to: f64,
    /// Spacing of the speeds, m/s, > 0 (at most 200 points).
    #[arg(long, value_name = "M/S", default_value_t = 1.0)]
    speed_step: f64,
    /// Dead time before the brakes reach full deceleration, s, in [0, 2].
    #[arg(long, value_name = "S",
        value_parser = cis_core::duration::seconds, default_value_t = DEFAULT_DELAY_S)]
    brake_delay: f64,
    /// Share of the planner's friction (mu g) the brakes use, in (0, 1].
    #[arg(long, value_name = "F", default_value_t = 1.0)]
    brake_fraction: f64,
    /// The NLP solver: the SQP (the default, as `cis plan`) or IPOPT, much
    /// slower, to cross-check the SQP where plans stop existing.
    #[arg(long, value_enum, default_value = "sqp")]
    solver: SolverKind,
    /// Parallel solves [default: the number of cores].
    #[arg(long, value_name = "J")]
    jobs: Option<usize>,
    /// Where to write envelope.json and one SVG per map.
    #[arg(long, value_name = "DIR", default_value = "out/envelope")]
    out: PathBuf,
}

/// A map's road: a radius in metres, or straight.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Radius(Option<f64>);

/// A `--radius` value that is not a radius (clap names the flag).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
enum RadiusError {
    #[error("`{0}` is neither metres nor `straight`")]
    NotANumber(String),
    #[error("{value} m must be in [{}, {}]", RADIUS_RANGE_M.0, RADIUS_RANGE_M.1)]
    OutOfRange { value: f64 },
}

fn parse_radius(text: &str) -> Result<Radius, RadiusError> {
    if text.eq_ignore_ascii_case("straight") {
        return Ok(Radius(None));
    }
    let value: f64 = text
        .parse()
        .map_err(|_| RadiusError::NotANumber(text.to_owned()))?;
    let (low, high) = RADIUS_RANGE_M;
    if value.is_finite() && (low..=high).contains(&value) {
        Ok(Radius(Some(value)))
    } else {
        Err(RadiusError::OutOfRange { value })
    }
}

/// envelope.json.
#[derive(Serialize)]
struct Report<'a> {
    grid: &'a Grid,
    solver: SolverKind,
    braking: &'a cis_core::braking::BrakingModel,
    /// From the CG to the front bumper, m: braking must stop the bumper.
    front_bumper_m: f64,
    jobs: usize,
    elapsed_s: f64,
    maps: Vec<MapReport<'a>>,
}

#[derive(Serialize)]
struct MapReport<'a> {
    #[serde(flatten)]
    key: MapKey,
    svg: String,
    /// The braking-only boundary per grid speed on this map's road, m
    /// (obstacle distance from the CG).
    braking_boundary_m: Vec<f64>,
    cells: &'a [CellResult],
}

pub fn run(args: &EnvelopeArgs) -> ExitCode {
    match envelope(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(failure) => failure.report("cis envelope"),
    }
}

fn grid(args: &EnvelopeArgs) -> anyhow::Result<Grid> {
    let distances = Axis {
        from: args.distance_from,
        to: args.distance_to,
        step: args.distance_step,
    };
    let speeds = Axis {
        from: args.speed_from,
        to: args.speed_to,
        step: args.speed_step,
    };
    Ok(Grid {
        distances_m: distances.values(
            ["--distance-from", "--distance-to", "--distance-step"],
            DISTANCE_RANGE_M,
        )?,
        speeds_m_s: speeds.values(
            ["--speed-from", "--speed-to", "--speed-step"],
            SPEED_RANGE_M_S,
        )?,
    })
}

fn maps(args: &EnvelopeArgs) -> Vec<MapKey> {
    let sides: &[LaneChangeSide] = match args.side {
        Sides::Outside => &[LaneChangeSide::Outside],
        Sides::Inside => &[LaneChangeSide::Inside],
        Sides::Both => &[LaneChangeSide::Outside, LaneChangeSide::Inside],
    };
    let steering: &[bool] = match args.steering {
        Steering::Front => &[false],
        Steering::FourWheel => &[true],
        Steering::Both => &[false, true],
    };
    let mut keys = Vec::new();
    for radius in &args.radius {
        for &side in sides {
            for &four_wheel in steering {
                keys.push(MapKey {
                    radius_m: radius.0,
                    side,
                    four_wheel,
                });
            }
        }
    }
    keys
}

/// The braking set-up's error in terms of the flag behind the field.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
enum BrakeFlagError {
    #[error("--brake-delay {0}: must be in [0, 2] s")]
    Delay(f64),
    #[error("--brake-fraction {0}: must be in (0, 1]")]
    Fraction(f64),
    /// A field no flag sets (the planner's friction).
    #[error(transparent)]
    Other(BrakingError),
}

fn setup(args: &EnvelopeArgs) -> Result<CellSetup, BrakeFlagError> {
    let setup =
        CellSetup::seed(args.brake_fraction, args.brake_delay).map_err(|e| match e.name {
            "delay_s" => BrakeFlagError::Delay(args.brake_delay),
            "deceleration_fraction" => BrakeFlagError::Fraction(args.brake_fraction),
            _ => BrakeFlagError::Other(e),
        })?;
    Ok(setup.with_solver(args.solver))
}

/// The flags and `--out` are the user's input; the cells and the files
/// the run's.
fn envelope(args: &EnvelopeArgs) -> Result<(), Failure> {
    let grid = grid(args).input()?;
    let setup = setup(args).input()?;
    let maps = maps(args);
    let jobs = args
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    if jobs == 0 {
        return Err(Failure::input(anyhow!("--jobs 0: must be at least 1")));
    }
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))
        .input()?;
    let total = (grid.cells() * maps.len()) as u64;
    let bar = indicatif::ProgressBar::new(total);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{elapsed_precise} [{bar:40}] {pos}/{len} cells, {per_sec}, ETA {eta}",
        )
        .context("progress bar template")
        .runtime()?
        .progress_chars("=> "),
    );
    let started = Instant::now();
    let results = run_envelope(&setup, &maps, &grid, jobs, &|_| bar.inc(1)).runtime()?;
    let elapsed_s = started.elapsed().as_secs_f64();
    bar.finish_and_clear();
    write_outputs(args, &setup, &grid, &results, jobs, elapsed_s).runtime()
}

fn write_outputs(
    args: &EnvelopeArgs,
    setup: &CellSetup,
    grid: &Grid,
    results: &[EnvelopeMap],
    jobs: usize,
    elapsed_s: f64,
) -> anyhow::Result<()> {
    let seed = RoadSpec::default();
    let mut reports = Vec::new();
    for map in results {
        let radius_m = map.key.radius_m;
        let boundary_m = grid
            .speeds_m_s
            .iter()
            .map(|&v| braking_boundary_m(setup, radius_m, v))
            .collect::<Result<Vec<f64>, _>>()?;
        let curve = boundary_curve(setup, radius_m, grid)?;
        let svg = format!("envelope-{}.svg", map.key.slug());
        let title = format!(
            "CIS envelope: {} change, {}, {} steering",
            match map.key.side {
                LaneChangeSide::Outside => "outside",
                LaneChangeSide::Inside => "inside",
            },
            map.key
                .radius_m
                .map_or("straight road".to_owned(), |r| format!("r = {r} m")),
            if map.key.four_wheel {
                "four-wheel"
            } else {
                "front-only"
            }
        );
        let view = MapView {
            title: &title,
            distances_m: &grid.distances_m,
            speeds_m_s: &grid.speeds_m_s,
            boundary: &curve,
            slip_limit_deg: setup.options.verifier.slip_limit_deg,
            seed: (seed.obstacle_m, seed.speed_m_s),
        };
        heat_map(&args.out.join(&svg), map, &view)?;
        println!("{}", summary_line(map, &svg));
        reports.push(MapReport {
            key: map.key,
            svg,
            braking_boundary_m: boundary_m,
            cells: &map.cells,
        });
    }
    let report = Report {
        grid,
        solver: setup.options.solver,
        braking: &setup.braking,
        front_bumper_m: setup.front_bumper_m(),
        jobs,
        elapsed_s,
        maps: reports,
    };
    let path = args.out.join("envelope.json");
    let json = serde_json::to_string_pretty(&report)?;
    std::fs::write(&path, json).with_context(|| format!("cannot write {}", path.display()))?;
    println!(
        "cis envelope: {} cells in {elapsed_s:.1} s on {jobs} threads; wrote {}",
        grid.cells() * results.len(),
        path.display()
    );
    Ok(())
}

/// The braking-only boundary, finely sampled over the map's speeds and
/// cut where it leaves the map's distances.
fn boundary_curve(
    setup: &CellSetup,
    radius_m: Option<f64>,
    grid: &Grid,
) -> Result<Vec<(f64, f64)>, BrakingError> {
    let half = |v: &[f64]| match v {
        [a, b, ..] => (b - a) / 2.0,
        _ => 1.0,
    };
    let (hx, hy) = (half(&grid.distances_m), half(&grid.speeds_m_s));
    let (lo, hi) = match (grid.speeds_m_s.first(), grid.speeds_m_s.last()) {
        (Some(&lo), Some(&hi)) => (lo - hy, hi + hy),
        _ => return Ok(Vec::new()),
    };
    let x_max = grid.distances_m.last().copied().unwrap_or(0.0) + hx;
    let x_min = grid.distances_m.first().copied().unwrap_or(0.0) - hx;
    const SAMPLES: usize = 200;
    let mut curve = Vec::with_capacity(SAMPLES + 1);
    for k in 0..=SAMPLES {
        let v = (lo + (hi - lo) * k as f64 / SAMPLES as f64).max(0.0);
        let d = braking_boundary_m(setup, radius_m, v)?;
        if (x_min..=x_max).contains(&d) {
            curve.push((d, v));
        }
    }
    Ok(curve)
}

/// Counts of the three regions a reader looks for.
fn summary_line(map: &EnvelopeMap, svg: &str) -> String {
    let brake = map.cells.iter().filter(|c| c.braking.avoids).count();
    let steer_only = map
        .cells
        .iter()
        .filter(|c| !c.braking.avoids && c.feasible)
        .count();
    let neither = map
        .cells
        .iter()
        .filter(|c| !c.braking.avoids && !c.feasible)
        .count();
    let feasible = map.cells.iter().filter(|c| c.feasible).count();
    format!(
        "{}: {} cells: braking avoids {brake}, only steering {steer_only}, neither {neither}; steering feasible in {feasible} ({svg})",
        map.key.slug(),
        map.cells.len()
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        args: EnvelopeArgs,
    }

    fn parse(flags: &[&str]) -> EnvelopeArgs {
        let words = ["envelope", "--out", "/nonexistent/never-written"];
        Cli::try_parse_from(words.iter().chain(flags).copied())
            .expect("parses")
            .args
    }

    /// The flag was once chosen by the braking error's text (`starts_with`);
    /// now by its field: the same flag, message and exit code.
    #[test]
    fn a_bad_brake_flag_is_named_by_the_errors_field_and_exits_2() {
        for (flags, message) in [
            (
                ["--brake-delay", "-1"],
                "--brake-delay -1: must be in [0, 2] s",
            ),
            (
                ["--brake-fraction", "1.5"],
                "--brake-fraction 1.5: must be in (0, 1]",
            ),
        ] {
            let args = parse(&flags);
            let text = CellSetup::seed(args.brake_fraction, args.brake_delay)
                .unwrap_err()
                .to_string();
            let by_text = if text.starts_with("delay_s") {
                "--brake-delay"
            } else {
                "--brake-fraction"
            };
            assert!(message.starts_with(by_text), "{text}");
            let failure = envelope(&args).unwrap_err();
            assert_eq!(failure.exit_code(), cis_cli::exit::INPUT_EXIT);
            assert_eq!(failure.to_string(), message);
        }
    }

    #[test]
    fn a_bad_radius_names_the_value() {
        assert_eq!(
            parse_radius("wide").unwrap_err().to_string(),
            "`wide` is neither metres nor `straight`"
        );
        assert_eq!(
            parse_radius("5").unwrap_err(),
            RadiusError::OutOfRange { value: 5.0 }
        );
        assert_eq!(parse_radius("Straight"), Ok(Radius(None)));
    }
}
