//! `cis campaign`: seeded closed loops over a plant distribution, in
//! parallel, with a report (see README, "Robustness campaign").

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc;
use std::time::Duration;

use anyhow::{anyhow, bail, Context};
use cis_cli::exit::{Classify, Failure};
use cis_core::body::BodyGeometry;
use cis_core::perception::inputs::{read_scenario, JitterOverrides, PerceptionInputs};
use cis_core::road::RoadSpec;
use cis_core::state::{X, Y};
use cis_planner::campaign::distribution::Distribution;
use cis_planner::campaign::distribution::PlantDraw;
use cis_planner::campaign::run::{
    campaign_scenario_at, draw_run, jitter_settings, CampaignSetup, RunError, RunOutcome,
    ScenarioPerception,
};
use cis_planner::campaign::summary::Summary;
use cis_planner::campaign::RunRecord;
use cis_planner::cli::RobustArgs;
use cis_planner::closed_loop::{ControllerConfig, LoopTiming};
use cis_planner::SolverKind;
use clap::Args;

use crate::{campaign_plot, campaign_replay};

#[derive(Debug, Args)]
pub struct CampaignArgs {
    /// Number of runs.
    #[arg(long, value_name = "N", default_value_t = 100)]
    pub runs: u64,
    /// The campaign's seed: with a run's index it fixes the run's plant, noise and jitter.
    #[arg(long, value_name = "S", default_value_t = 1)]
    pub seed: u64,
    /// The plant distribution (TOML; see deploy/campaign/).
    #[arg(long, value_name = "FILE")]
    pub plant_distribution: PathBuf,
    /// Parallel runs [default: the number of cores].
    #[arg(long, value_name = "J")]
    pub jobs: Option<usize>,
    /// Where to write runs.jsonl, summary.md and the plots.
    #[arg(long, value_name = "DIR", default_value = "out/campaign")]
    pub out: PathBuf,
    /// Run only this run (a replay): writes its trajectory and plot.
    #[arg(long, value_name = "K")]
    pub only_run: Option<u64>,
    /// With --only-run: write the run's plant as a `vehicle-sim --plant` file.
    #[arg(long, value_name = "FILE", requires = "only_run")]
    pub write_plant: Option<PathBuf>,
    /// Simulated time per run, s (as `vehicle-sim --run`).
    #[arg(long, value_name = "S",
        value_parser = cis_core::duration::seconds, default_value_t = 3.0)]
    pub duration: f64,
    /// Steer the rear axle too (as `planner --four-wheel`).
    #[arg(long)]
    pub four_wheel: bool,
    /// The NLP solver (as `planner --solver`).
    #[arg(long, value_enum, default_value = "sqp")]
    pub solver: SolverKind,
    /// Bound on each solve, ms (as `planner --lockstep --deadline`; default none).
    #[arg(long, value_name = "MS",
        value_parser = cis_core::duration::millis)]
    pub deadline: Option<f64>,
    /// When a cycle's command takes effect: `lockstep` (at once, as
    /// `planner --lockstep`) or `real-time` (a cycle later, planned from the
    /// predicted state, as the planner process in real time).
    #[arg(long, value_enum, default_value = "lockstep")]
    pub timing: LoopTiming,
    /// A `perception-stub` scenario file (its road, lanes, `[[vehicle]]`,
    /// obstacle speed and appearance, `speed_m_s`): each cycle perceives the
    /// candidate tubes as perception-stub does, and the `planner` process's
    /// decision layer chooses among them (without it: one controller on the
    /// seed's tube). Its perception jitter comes from the plant distribution.
    #[arg(long, visible_alias = "scenario", value_name = "FILE")]
    pub scenario_file: Option<PathBuf>,
    /// The car's speed, m/s, in [5, 70] (as `cis plan --speed`; a scenario
    /// file's `speed_m_s` overrides it).
    #[arg(long, value_name = "M/S", default_value_t = 35.0)]
    pub speed: f64,
    #[command(flatten)]
    pub robust: RobustArgs,
}

pub fn run(args: &CampaignArgs) -> ExitCode {
    match campaign(args) {
        Ok(all_passed) => {
            if all_passed {
                ExitCode::SUCCESS
            } else {
                ExitCode::from(1)
            }
        }
        Err(failure) => failure.report("cis campaign"),
    }
}

/// The planner options, as the `planner` process takes them.
fn controller_config(args: &CampaignArgs) -> anyhow::Result<ControllerConfig> {
    let deadline = match args.deadline {
        Some(ms) if !ms.is_finite() || ms < 0.0 => {
            bail!("--deadline must be >= 0 and finite, got {ms}")
        }
        Some(ms) if ms > 0.0 => Some(Duration::from_secs_f64(ms * 1e-3)),
        _ => None,
    };
    Ok(ControllerConfig {
        four_wheel: args.four_wheel,
        solver: args.solver,
        deadline,
        robust: args.robust.options()?,
        iteration_budget: args.robust.iteration_budget()?,
        // Wall time would make runs depend on the machine: the campaign
        // bounds effort by iterations only.
        time_budget: Default::default(),
        timing: args.timing,
    })
}

fn setup(args: &CampaignArgs) -> anyhow::Result<CampaignSetup> {
    if !(args.duration.is_finite() && args.duration > 0.0) {
        bail!(
            "--duration must be positive and finite, got {}",
            args.duration
        );
    }
    let distribution = Distribution::read(&args.plant_distribution)?;
    let controller = controller_config(args)?;
    // A planner that cannot start fails here, before any file is written.
    controller.build().context("cannot start the planner")?;
    let mut replay_prefix = format!(
        "cis campaign --plant-distribution {} --seed {}",
        args.plant_distribution.display(),
        args.seed
    );
    if args.four_wheel {
        replay_prefix.push_str(" --four-wheel");
    }
    if args.solver != SolverKind::Sqp {
        replay_prefix.push_str(" --solver ipopt");
    }
    if let Some(ms) = args.deadline {
        replay_prefix.push_str(&format!(" --deadline {ms}"));
    }
    if args.timing == LoopTiming::RealTime {
        replay_prefix.push_str(" --timing real-time");
    }
    replay_prefix.push_str(&args.robust.replay_flags());
    if args.duration != 3.0 {
        replay_prefix.push_str(&format!(" --duration {}", args.duration));
    }
    crate::plan_cmd::check_speed("--speed", args.speed)?;
    if args.speed != 35.0 {
        replay_prefix.push_str(&format!(" --speed {}", args.speed));
    }
    let seed_road = RoadSpec {
        speed_m_s: args.speed,
        ..RoadSpec::default()
    };
    let (scenario, perception) = match &args.scenario_file {
        None => (
            campaign_scenario_at(seed_road)
                .map_err(|e| anyhow::anyhow!("--speed {}: {e}", args.speed))?,
            None,
        ),
        Some(path) => {
            replay_prefix.push_str(&format!(" --scenario-file {}", path.display()));
            let (_, draw) = draw_run(&distribution, args.seed, 0);
            let perception = scenario_perception(path, seed_road, &draw)?;
            (perception.first_lane().clone(), Some(perception))
        }
    };
    Ok(CampaignSetup {
        distribution,
        seed: args.seed,
        controller,
        duration_s: args.duration,
        body: BodyGeometry::default(),
        scenario,
        perception,
        scenario_file: args.scenario_file.clone(),
        replay_prefix,
    })
}

/// The scenario file's perception, checked as `perception-stub` checks it
/// (errors name the file's keys), with the jitter of `draw` (a run's).
fn scenario_perception(
    path: &Path,
    road: RoadSpec,
    draw: &PlantDraw,
) -> anyhow::Result<ScenarioPerception> {
    let file = read_scenario(path)?;
    if file.jitter != JitterOverrides::default() {
        bail!(
            "scenario file {}: jitter: the campaign draws perception jitter from the plant distribution ([perception]); remove the [jitter] section",
            path.display()
        );
    }
    let mut inputs = PerceptionInputs::new(road);
    inputs.apply_scenario(path, &file, false);
    let schedule = inputs.schedule()?;
    // The distribution's jitter with this scenario, checked here rather
    // than at the first run.
    schedule
        .clone()
        .with_jitter(jitter_settings(draw, 0))
        .with_context(|| {
            format!(
                "scenario file {} with the plant distribution's [perception] jitter",
                path.display()
            )
        })?;
    ScenarioPerception::new(schedule).with_context(|| format!("scenario file {}", path.display()))
}

fn replay_dir(out: &Path, index: u64) -> String {
    out.join(format!("replay-{index}")).display().to_string()
}

/// Whether every run passed; the flags, the distribution file and `--out`
/// are the user's input, the runs and their files the run's.
fn campaign(args: &CampaignArgs) -> Result<bool, Failure> {
    let setup = setup(args).input()?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))
        .input()?;
    if let Some(index) = args.only_run {
        return campaign_replay::replay(&setup, index, &args.out, args.write_plant.as_deref())
            .runtime();
    }
    if args.runs == 0 {
        return Err(Failure::input(anyhow!("--runs must be at least 1")));
    }
    let jobs = args
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    if jobs == 0 {
        return Err(Failure::input(anyhow!("--jobs must be at least 1")));
    }
    let (records, paths) = run_parallel(&setup, args, jobs).runtime()?;
    write_outputs(&setup, args, &records, &paths).runtime()?;
    Ok(records.iter().all(|r| r.passed))
}

/// A run's CG path, kept for the worst runs' plot.
type Path2 = Vec<[f64; 2]>;

/// Runs every index on `jobs` threads, each taking the next index from a
/// shared counter; results come back in any order and are sorted.
fn run_parallel(
    setup: &CampaignSetup,
    args: &CampaignArgs,
    jobs: usize,
) -> anyhow::Result<(Vec<RunRecord>, Vec<Path2>)> {
    let next = AtomicU64::new(0);
    let (sender, receiver) = mpsc::channel::<Result<RunOutcome, RunError>>();
    let bar = indicatif::ProgressBar::new(args.runs);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{elapsed_precise} [{bar:40}] {pos}/{len} runs, {per_sec}, ETA {eta} {msg}",
        )
        .context("progress bar template")?
        .progress_chars("=> "),
    );
    let mut results: Vec<(RunRecord, Path2)> = Vec::with_capacity(args.runs as usize);
    let mut failure = None;
    std::thread::scope(|scope| {
        for _ in 0..jobs.min(args.runs as usize) {
            let sender = sender.clone();
            let next = &next;
            scope.spawn(move || loop {
                let index = next.fetch_add(1, Ordering::Relaxed);
                if index >= args.runs {
                    return;
                }
                let outcome = setup.run(index, &replay_dir(&args.out, index));
                let stop = outcome.is_err();
                if sender.send(outcome).is_err() || stop {
                    // An error stops this worker; the others finish their runs.
                    next.store(args.runs, Ordering::Relaxed);
                    return;
                }
            });
        }
        drop(sender);
        let mut failed = 0u64;
        for outcome in receiver {
            match outcome {
                Ok(outcome) => {
                    failed += u64::from(!outcome.record.passed);
                    let path = outcome
                        .trace
                        .true_states
                        .iter()
                        .map(|s| [s[X], s[Y]])
                        .collect();
                    results.push((outcome.record, path));
                    bar.set_message(format!("({failed} failed)"));
                    bar.inc(1);
                }
                Err(error) => failure = Some(error),
            }
        }
    });
    bar.finish_and_clear();
    if let Some(error) = failure {
        return Err(error.into());
    }
    results.sort_by_key(|(r, _)| r.index);
    Ok(results.into_iter().unzip())
}

fn write_outputs(
    setup: &CampaignSetup,
    args: &CampaignArgs,
    records: &[RunRecord],
    paths: &[Path2],
) -> anyhow::Result<()> {
    let write = |name: &str, text: &str| {
        let path = args.out.join(name);
        std::fs::write(&path, text).with_context(|| format!("cannot write {}", path.display()))
    };
    let mut lines = Vec::new();
    for record in records {
        serde_json::to_writer(&mut lines, record)?;
        lines.push(b'\n');
    }
    write("runs.jsonl", &String::from_utf8_lossy(&lines))?;
    let range = |field: &str, nominal: f64| {
        setup
            .distribution
            .range_of(field)
            .unwrap_or((nominal, nominal))
    };
    let summary = Summary::of(
        records,
        range("tire.friction_mu", 0.8),
        range("actuator.lag_s", 0.0),
    );
    let heading = format!(
        "Campaign: {} runs of {}, seed {}",
        records.len(),
        args.plant_distribution.display(),
        args.seed
    );
    let markdown = summary.markdown(records, &heading);
    write("summary.md", &markdown)?;
    write("summary.json", &serde_json::to_string(&summary)?)?;
    let worst: Vec<(String, &[[f64; 2]])> = summary
        .worst
        .iter()
        .map(|&i| {
            let r = &records[i as usize];
            let label = format!(
                "run {i} ({}, mu {:.2}, lag {:.0} ms)",
                if r.passed { "pass" } else { "FAIL" },
                r.plant.friction_mu,
                r.plant.lag_s * 1e3
            );
            (label, paths[i as usize].as_slice())
        })
        .collect();
    campaign_plot::write_all(&args.out, &summary, records, &setup.scenario, &worst)?;
    let mut stdout = std::io::stdout().lock();
    let _ = write!(stdout, "{markdown}");
    let _ = writeln!(
        stdout,
        "\ncis campaign: wrote {}/{{runs.jsonl, summary.md, summary.json, success_vs_mu.svg, success_vs_lag.svg, peak_slip_histogram.svg, worst_runs.svg}}",
        args.out.display()
    );
    Ok(())
}
