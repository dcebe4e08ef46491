//! `planner`: the CIS planner process. On each 100 ms cycle (the sim's
//! cycle-start state) it takes the newest state and tube, solves the MPC
//! warm-started from the previous plan, and publishes the command, the plan
//! and the cycle's audit record. It never publishes a plan the verifier
//! rejected.

mod cycle;

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::{anyhow, Context};
use cis_cli::exit::{Classify, Failure};
use cis_core::wire::{StateMsg, TubeMsg};
use cis_planner::audit::AuditLayer;
use cis_planner::cli::RobustArgs;
use cis_planner::closed_loop::ControllerConfig;
use cis_planner::decider::{BrakingSettings, Decider};
use cis_planner::{SolverKind, TimeBudget};
use cis_transport::{services, Receiver, TransportError};
use clap::Parser;
use iceoryx2::prelude::*;
use iceoryx2::waitset::WaitSetRunResult;

use cis_planner::closed_loop::{
    REAL_TIME_BUDGET as TIME_BUDGET, REAL_TIME_DEADLINE as DEADLINE,
    REAL_TIME_DECISION_BUDGET as DECISION_BUDGET,
};

/// A flag's value out of its range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
enum FlagError {
    #[error("{flag} must be >= 0 and finite, got {value}")]
    NotNonNegative { flag: &'static str, value: f64 },
    #[error("{flag} must be positive and finite, got {value}")]
    NotPositive { flag: &'static str, value: f64 },
    /// The braking model's check, named by the flag.
    #[error("{flag} {value}: {why}")]
    Braking {
        flag: &'static str,
        value: f64,
        why: &'static str,
    },
}

/// A time bound given in ms: absent, the mode's default; 0, none.
fn time_bound(
    flag: &'static str,
    ms: Option<f64>,
    default: Option<Duration>,
) -> Result<Option<Duration>, FlagError> {
    match ms {
        Some(ms) if !ms.is_finite() || ms < 0.0 => {
            Err(FlagError::NotNonNegative { flag, value: ms })
        }
        Some(ms) if ms > 0.0 => Ok(Some(Duration::from_secs_f64(ms * 1e-3))),
        Some(_) => Ok(None),
        None => Ok(default),
    }
}

/// Plan collision-imminent steering each 100 ms cycle over iceoryx2.
#[derive(Parser)]
#[command(name = "planner", version, allow_negative_numbers = true)]
pub struct Args {
    /// Lockstep with `vehicle-sim --lockstep`: plan each cycle with that
    /// cycle's tube, without a deadline unless one is given.
    #[arg(long)]
    pub lockstep: bool,
    /// Bound on each solve, ms (default 80 in real time, none in lockstep; 0 = none).
    #[arg(long, value_name = "MS",
        value_parser = cis_core::duration::millis)]
    pub deadline: Option<f64>,
    /// Wall time a warm solve may take, ms: at the first SQP iteration past
    /// it, its iterate is verified and commanded as a plan or a recovery,
    /// as at the iteration budget (default 15 in real time, none in
    /// lockstep; 0 = none).
    #[arg(long, value_name = "MS",
        value_parser = cis_core::duration::millis)]
    pub warm_time_budget: Option<f64>,
    /// Wall time a cold solve may take, ms, as `--warm-time-budget` (default
    /// 60 in real time, none in lockstep; 0 = none).
    #[arg(long, value_name = "MS",
        value_parser = cis_core::duration::millis)]
    pub cold_time_budget: Option<f64>,
    /// With several candidate lanes, the cap on each one's cold solve while
    /// the decision is open (no change under way), ms: the first command
    /// waits for the slowest candidate, so a candidate cut there answers
    /// with its verified iterate, or not at all (default 15 in real time,
    /// none in lockstep; 0 = none).
    #[arg(long, value_name = "MS",
        value_parser = cis_core::duration::millis)]
    pub decision_time_budget: Option<f64>,
    /// Steer the rear axle too.
    #[arg(long)]
    pub four_wheel: bool,
    /// The NLP solver: the dense SQP (a cold solve fits one cycle) or IPOPT
    /// (its cold solve gets a bridge cycle).
    #[arg(long, value_enum, default_value = "sqp")]
    pub solver: SolverKind,
    /// A state older than this at the start of a cycle is stale: fall back, ms.
    #[arg(long, value_name = "MS",
        value_parser = cis_core::duration::millis, default_value_t = 250.0)]
    pub max_state_age: f64,
    /// A tube older than this is stale: fall back, ms.
    #[arg(long, value_name = "MS",
        value_parser = cis_core::duration::millis, default_value_t = 500.0)]
    pub max_tube_age: f64,
    /// The audit file: one JSON line per planning cycle.
    #[arg(long, value_name = "FILE", default_value = "out/audit.jsonl")]
    pub audit: PathBuf,
    /// Publisher id in the message headers (default: the process id, so that a
    /// restarted process starts a new sequence that subscribers accept).
    #[arg(long)]
    pub publisher_id: Option<u32>,
    /// The braking check's dead time from the decision to full
    /// deceleration, s, in [0, 2].
    #[arg(long, value_name = "S", default_value_t = cis_core::braking::DEFAULT_DELAY_S)]
    pub brake_delay: f64,
    /// The share of the (estimated) friction the brakes use, in (0, 1].
    #[arg(long, value_name = "F", default_value_t = 1.0)]
    pub brake_fraction: f64,
    #[command(flatten)]
    pub robust: RobustArgs,
    /// The real-time mode of the cycle loop.
    #[command(flatten)]
    pub realtime: cis_transport::realtime::RealtimeArgs,
}

fn main() -> ExitCode {
    // Before any iceoryx2 resource: a signal during start-up must not kill
    // by default and leave half-made services behind.
    if cis_transport::install_signal_handlers() {
        return ExitCode::SUCCESS;
    }
    let args = Args::parse();
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(failure) => failure.report("planner"),
    }
}

/// A topic already published refuses the start asked for; any other
/// transport failure is the run's.
fn transport_failure(error: TransportError) -> Failure {
    match error {
        TransportError::TopicTaken { .. } => Failure::input(error),
        _ => Failure::runtime(error),
    }
}

fn run(args: &Args) -> Result<(), Failure> {
    for (flag, value) in [
        ("--max-state-age", args.max_state_age),
        ("--max-tube-age", args.max_tube_age),
    ] {
        if !(value.is_finite() && value > 0.0) {
            return Err(Failure::input(FlagError::NotPositive { flag, value }));
        }
    }
    let real_time = !args.lockstep;
    let deadline =
        time_bound("--deadline", args.deadline, real_time.then_some(DEADLINE)).input()?;
    let time_budget = TimeBudget {
        warm: time_bound(
            "--warm-time-budget",
            args.warm_time_budget,
            TIME_BUDGET.warm.filter(|_| real_time),
        )
        .input()?,
        cold: time_bound(
            "--cold-time-budget",
            args.cold_time_budget,
            TIME_BUDGET.cold.filter(|_| real_time),
        )
        .input()?,
    };
    let decision_budget = time_bound(
        "--decision-time-budget",
        args.decision_time_budget,
        Some(DECISION_BUDGET).filter(|_| real_time),
    )
    .input()?;
    // Every option is checked before the audit file is touched.
    let robust = args.robust.options().input()?;
    let iteration_budget = args.robust.iteration_budget().input()?;
    args.realtime.check().input()?;
    let braking = BrakingSettings {
        delay_s: args.brake_delay,
        deceleration_fraction: args.brake_fraction,
        ..BrakingSettings::default()
    };
    cis_core::braking::BrakingModel::new(0.8, args.brake_fraction, args.brake_delay)
        .map_err(|e| FlagError::Braking {
            flag: match e.name {
                "delay_s" => "--brake-delay",
                _ => "--brake-fraction",
            },
            value: e.value,
            why: e.why,
        })
        .input()?;
    if let Some(dir) = args.audit.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("cannot create {}", dir.display()))
            .input()?;
    }
    // Opened without truncating: a start that fails below keeps the last
    // run's audit; it is emptied only once the planner is ready.
    let file = std::fs::OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(false)
        .open(&args.audit)
        .with_context(|| format!("cannot write {}", args.audit.display()))
        .input()?;
    let audit_file = file
        .try_clone()
        .with_context(|| format!("cannot write {}", args.audit.display()))
        .runtime()?;
    let (audit_layer, audit) = AuditLayer::new();
    // RUST_LOG filters the log only; the audit layer sees every cycle.
    cis_cli::logging::init_with(cis_cli::logging::PROCESS_DEFAULT, audit_layer);

    // The one place the controller is built from the options (the campaign
    // too): one per candidate side.
    let config = ControllerConfig {
        four_wheel: args.four_wheel,
        solver: args.solver,
        deadline,
        robust,
        iteration_budget,
        time_budget,
        timing: if args.lockstep {
            cis_planner::closed_loop::LoopTiming::Lockstep
        } else {
            cis_planner::closed_loop::LoopTiming::RealTime
        },
    };
    // Options the planner refuses are the user's.
    let mut controller = Decider::new(|| config.build(), braking).input()?;
    controller.set_decision_time_budget(decision_budget);

    let node = cis_transport::create_node("planner").map_err(transport_failure)?;
    let tubes: Receiver<TubeMsg> =
        Receiver::new(&node, services::TUBE).map_err(transport_failure)?;
    let audit_lines = std::io::BufWriter::new(file);
    let mut looper = cycle::Loop::new(&node, args, controller, deadline, (audit, audit_lines))
        .map_err(transport_failure)?;
    let waitset = WaitSetBuilder::new()
        .create::<ipc::Service>()
        .map_err(|e| anyhow!("waitset: {e:?}"))
        .runtime()?;
    // Real-time mode before the state subscriber says "ready": locking the
    // memory takes tens of ms, and a sim that starts meanwhile would run
    // its first cycles without this planner. MCL_FUTURE locks what is
    // mapped later.
    args.realtime.apply().input()?;
    // The state subscriber comes last: once it is connected, this process is
    // ready (vehicle-sim --wait-for names it).
    let states: Receiver<StateMsg> =
        Receiver::new(&node, services::STATE).map_err(transport_failure)?;
    let attach_failed = |e| anyhow!("waitset attachment: {e:?}");
    let _state_guard = waitset
        .attach_notification(states.listener())
        .map_err(attach_failed)
        .runtime()?;
    let _tube_guard = waitset
        .attach_notification(tubes.listener())
        .map_err(attach_failed)
        .runtime()?;
    let _recheck_guard =
        cis_transport::attach_termination_recheck(&waitset).map_err(transport_failure)?;
    audit_file
        .set_len(0)
        .with_context(|| format!("cannot empty {}", args.audit.display()))
        .runtime()?;
    tracing::info!(
        lockstep = args.lockstep,
        deadline_ms = deadline.map(|d| d.as_secs_f64() * 1e3),
        "planner waits for states"
    );
    let outcome = loop {
        // Waiting for a cycle's tube has its own deadline: the WaitSet's
        // timeout, not the next state's wake-up.
        let woke = match looper.tube_wait_left() {
            Some(left) => {
                waitset.wait_and_process_once_with_timeout(|_| CallbackProgression::Continue, left)
            }
            None => waitset.wait_and_process_once(|_| CallbackProgression::Continue),
        }
        .map_err(|e| anyhow!("waitset: {e:?}"))
        .runtime()?;
        if matches!(
            woke,
            WaitSetRunResult::TerminationRequest | WaitSetRunResult::Interrupt
        ) {
            break woke;
        }
        states
            .drain(|s| looper.on_state(s))
            .and_then(|_| tubes.drain(|t| looper.on_tube(t)))
            .runtime()?;
        looper.counters(states.counters(), tubes.counters());
        looper.try_plan().runtime()?;
    };
    tracing::info!(?outcome, cycles = looper.cycles(), "planner stops");
    Ok(())
}
