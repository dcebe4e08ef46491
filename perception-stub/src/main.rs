//! `perception-stub`: publishes the drivable tube on `cis/tube`, one per
//! 100 ms planning cycle of the simulated clock (woken by the sim's
//! cycle-start states, so it is 10 Hz in real time and deterministic in
//! lockstep). Before the obstacle appears the tube is the plain road.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use cis_cli::exit::{Classify, Failure};
use cis_cli::road::{RoadArgs, Side, SideArgs};
use cis_core::jitter::JitterError;
use cis_core::jitter::JitterSettings;
use cis_core::perception::inputs::{read_scenario, PerceptionInputs};
use cis_core::road::RoadSpec;
use cis_core::traffic::{arc_along_host, CarOnRoad, OtherVehicle};
use cis_core::wire::{StateMsg, TubeMsg};
use cis_transport::{services, Receiver, Sender, TransportError};
use clap::{Parser, ValueEnum};
use iceoryx2::prelude::*;

/// A `--vehicle` value that does not parse (clap names the flag).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("`{text}`: {problem}")]
struct VehicleFlagError {
    /// The value as given.
    text: String,
    problem: String,
}

/// `LANE:POSITION_M:SPEED_M_S[:LENGTH_M[:APPEARS_S]]`, e.g. `outside:-20:40`.
fn parse_vehicle(text: &str) -> Result<OtherVehicle, VehicleFlagError> {
    let refused = |problem: String| VehicleFlagError {
        text: text.to_owned(),
        problem,
    };
    let parts: Vec<&str> = text.split(':').collect();
    if !(3..=5).contains(&parts.len()) {
        return Err(refused(
            "expected LANE:POSITION_M:SPEED_M_S[:LENGTH_M[:APPEARS_S]]".to_owned(),
        ));
    }
    let lane = Side::from_str(parts[0], true)
        .map_err(|_| refused(format!("lane `{}` is not outside or inside", parts[0])))?
        .into();
    let number = |i: usize, what: &str| {
        parts[i]
            .parse::<f64>()
            .map_err(|e| refused(format!("{what} `{}`: {e}", parts[i])))
    };
    Ok(OtherVehicle {
        lane,
        position_m: number(1, "position")?,
        speed_m_s: number(2, "speed")?,
        length_m: match parts.len() {
            4.. => number(3, "length")?,
            _ => cis_core::traffic::DEFAULT_VEHICLE_LENGTH_M,
        },
        appears_s: match parts.len() {
            5 => number(4, "appearance time")?,
            _ => 0.0,
        },
    })
}

/// A topic already published refuses the start asked for; any other
/// transport failure is the run's.
fn transport_failure(error: TransportError) -> Failure {
    match error {
        TransportError::TopicTaken { .. } => Failure::input(error),
        _ => Failure::runtime(error),
    }
}

/// A jitter flag's error, named by the flag the user typed, not the field.
fn jitter_flag_error(error: JitterError) -> anyhow::Error {
    match error {
        JitterError::Sigma {
            field,
            value,
            max_m,
        } => {
            let flag = match field {
                "edge_sigma_m" => "--edge-jitter",
                _ => "--obstacle-jitter",
            };
            anyhow::anyhow!("jitter {flag} must be in [0, {max_m}] m, got {value}")
        }
        other => other.into(),
    }
}

/// Publish the drivable tube of the seed road (or a variant) over iceoryx2.
#[derive(Parser)]
#[command(name = "perception-stub", version, allow_negative_numbers = true)]
struct Args {
    #[command(flatten)]
    road: RoadArgs,
    /// The lane the tube leads into.
    #[command(flatten)]
    side: SideArgs,
    /// The neighbouring lanes that exist, in order of preference, each a
    /// candidate lane change (default: the one of --side).
    #[arg(long, value_enum, value_delimiter = ',', value_name = "LANE,..")]
    lanes: Vec<Side>,
    /// The obstacle's constant speed along the host lane, m/s, in [0, 70].
    #[arg(long, value_name = "M/S", default_value_t = 0.0)]
    obstacle_speed: f64,
    /// Another vehicle, `LANE:POSITION_M:SPEED_M_S[:LENGTH_M[:APPEARS_S]]`:
    /// its centre's arc length from the car's start at time 0 (negative:
    /// behind), its constant speed, length, and when perception first sees
    /// it; repeatable.
    #[arg(long, value_name = "SPEC", value_parser = parse_vehicle)]
    vehicle: Vec<OtherVehicle>,
    /// Lane width, m, in [2.5, 10].
    #[arg(long, value_name = "M", default_value_t = 3.7)]
    lane_width: f64,
    /// Distance to the obstacle, along the host lane, when it appears, m,
    /// in [2, 1000].
    #[arg(long, value_name = "M", default_value_t = 55.0)]
    obstacle: f64,
    /// The obstacle's width, m, in [0.1, lane width] (default: the lane's,
    /// blocking the host lane; a narrower one may leave room to pass in it).
    #[arg(long, value_name = "M")]
    obstacle_width: Option<f64>,
    /// The obstacle's centre, m left of the host lane's centre (negative:
    /// right), keeping it within the host lane.
    #[arg(
        long,
        value_name = "M",
        default_value_t = 0.0,
        allow_negative_numbers = true
    )]
    obstacle_offset: f64,
    /// The car's speed, m/s, in [5, 70] (as `vehicle-sim --speed`; the
    /// tubes cover its reach, and the obstacle appears where the car
    /// cruising at it meets it).
    #[arg(long, value_name = "M/S", default_value_t = 35.0)]
    speed: f64,
    /// Simulated time at which the obstacle appears, s, in [0, 120]
    /// (before: the plain road).
    #[arg(long, value_name = "S",
        value_parser = cis_core::duration::seconds, default_value_t = 0.0)]
    obstacle_appears: f64,
    /// Perception jitter: sigma of each tube boundary's lateral offset, drawn
    /// afresh every cycle, m, in [0, 0.1] (0 = none).
    #[arg(
        long,
        value_name = "M",
        default_value_t = 0.0,
        allow_negative_numbers = true
    )]
    edge_jitter: f64,
    /// Perception jitter: sigma of the obstacle's position along the lane,
    /// drawn afresh every cycle, m, in [0, 2] (0 = none).
    #[arg(
        long,
        value_name = "M",
        default_value_t = 0.0,
        allow_negative_numbers = true
    )]
    obstacle_jitter: f64,
    /// Seed of the jitter: cycle k's draws are a function of (seed, k) alone.
    #[arg(long, value_name = "N", default_value_t = 0)]
    jitter_seed: u64,
    /// A TOML scenario file (`speed_m_s`, `obstacle_appears_s`, `obstacle_speed_m_s`,
    /// `[road]` radius_m, straight, turn, side, lanes, lane_width_m,
    /// obstacle_m, obstacle_width_m, obstacle_offset_m, `[jitter]` edge_sigma_m, obstacle_sigma_m, seed,
    /// `[[vehicle]]` lane, position_m, speed_m_s, length_m); it overrides the flags.
    #[arg(long, value_name = "FILE")]
    scenario_file: Option<PathBuf>,
    /// Print the tube with the obstacle as JSON and exit (no iceoryx2).
    #[arg(long)]
    print_json: bool,
    /// Publisher id in the message headers (default: the process id, so that a
    /// restarted process starts a new sequence that subscribers accept).
    #[arg(long)]
    publisher_id: Option<u32>,
    /// The real-time mode of the publishing loop.
    #[command(flatten)]
    realtime: cis_transport::realtime::RealtimeArgs,
}

fn main() -> ExitCode {
    // Before any iceoryx2 resource: a signal during start-up must not kill
    // by default and leave half-made services behind.
    if cis_transport::install_signal_handlers() {
        return ExitCode::SUCCESS;
    }
    cis_cli::logging::init(cis_cli::logging::PROCESS_DEFAULT);
    let args = Args::parse();
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(failure) => failure.report("perception-stub"),
    }
}

fn run(args: &Args) -> Result<(), Failure> {
    let spec = RoadSpec {
        radius_m: args.road.radius_m(),
        turn: args.road.turn.into(),
        side: args.side.side.into(),
        lane_width_m: args.lane_width,
        obstacle_m: args.obstacle,
        obstacle_width_m: args.obstacle_width,
        obstacle_offset_m: args.obstacle_offset,
        speed_m_s: args.speed,
        ..RoadSpec::default()
    };
    let mut inputs = PerceptionInputs::new(spec);
    inputs.appears_s = args.obstacle_appears;
    inputs.jitter = JitterSettings {
        edge_sigma_m: args.edge_jitter,
        obstacle_sigma_m: args.obstacle_jitter,
        seed: args.jitter_seed,
    };
    inputs.jitter.check().map_err(jitter_flag_error).input()?;
    if !args.lanes.is_empty() {
        inputs.traffic.lanes = args.lanes.iter().map(|&l| l.into()).collect();
    }
    inputs.traffic.obstacle_speed_m_s = args.obstacle_speed;
    inputs.traffic.vehicles.clone_from(&args.vehicle);
    if let Some(path) = &args.scenario_file {
        let scenario = read_scenario(path).input()?;
        inputs.apply_scenario(path, &scenario, !args.lanes.is_empty());
        inputs
            .jitter
            .check()
            .with_context(|| format!("scenario file {}", path.display()))
            .input()?;
    }
    let schedule = inputs.schedule().input()?;
    let (appears_s, jitter) = (inputs.appears_s, inputs.jitter);
    if args.print_json {
        let json = serde_json::to_string(schedule.with_obstacle()).runtime()?;
        println!("{json}");
        return Ok(());
    }

    args.realtime.check().input()?;
    let node = cis_transport::create_node("perception-stub").map_err(transport_failure)?;
    let mut tubes: Sender<TubeMsg> = Sender::new(
        &node,
        services::TUBE,
        args.publisher_id.unwrap_or_else(std::process::id),
    )
    .map_err(transport_failure)?;
    let waitset = WaitSetBuilder::new()
        .create::<ipc::Service>()
        .map_err(|e| anyhow::anyhow!("waitset: {e:?}"))
        .runtime()?;
    // Real-time mode before the state subscriber says "ready" (see planner).
    args.realtime.apply().input()?;
    // The state subscriber comes last: once it is connected, this process is
    // ready (vehicle-sim --wait-for names it).
    let states: Receiver<StateMsg> =
        Receiver::new(&node, services::STATE).map_err(transport_failure)?;
    let _guard = waitset
        .attach_notification(states.listener())
        .map_err(|e| anyhow::anyhow!("waitset attach: {e:?}"))
        .runtime()?;
    let _recheck_guard = cis_transport::attach_termination_recheck(&waitset)
        .map_err(|e| anyhow::anyhow!("{e}"))
        .runtime()?;
    tracing::info!(
        appears_s,
        edge_jitter_m = jitter.edge_sigma_m,
        obstacle_jitter_m = jitter.obstacle_sigma_m,
        jitter_seed = jitter.seed,
        "publishing tubes on {} for each planning cycle",
        services::TUBE
    );

    let mut failure = None;
    // Cycles whose jittered tube was invalid (the exact tube went out).
    let mut jitter_failures = 0u64;
    let result = waitset.wait_and_process(|_| {
        let mut cycle_states = Vec::new();
        if let Err(e) = states.drain(|s| {
            if s.cycle_start {
                cycle_states.push(s);
            }
        }) {
            failure = Some(e);
            return CallbackProgression::Stop;
        }
        for state in cycle_states {
            let t_s = state.sim_time_ns as f64 * 1e-9;
            let car = CarOnRoad {
                arc_m: arc_along_host(schedule.road(), [state.state[0], state.state[1]]),
                speed_m_s: state.state[3],
            };
            let perceived = schedule.perceived_for(t_s, state.cycle, &car);
            if perceived.dropped_candidates > 0 {
                tracing::debug!(
                    cycle = state.cycle,
                    dropped = perceived.dropped_candidates,
                    "lanes without room for the car's reach"
                );
            }
            if let Some(e) = &perceived.jitter_failure {
                jitter_failures += 1;
                tracing::warn!(
                    cycle = state.cycle,
                    jitter_failures,
                    "publishing the exact tube: {e}"
                );
            }
            let message = TubeMsg {
                header: tubes.next_header(),
                tube: perceived.tube.into_owned(),
                obstacle_present: perceived.obstacle_present,
                cycle: state.cycle,
                candidates: perceived.candidates,
                obstacle: perceived.obstacle,
            };
            if let Err(e) = tubes.send(&message) {
                failure = Some(e);
                return CallbackProgression::Stop;
            }
            tracing::debug!(
                cycle = state.cycle,
                obstacle_present = message.obstacle_present,
                candidates = message.candidates.len(),
                "tube published"
            );
        }
        CallbackProgression::Continue
    });
    if let Some(error) = failure {
        return Err(Failure::runtime(error));
    }
    let outcome = result
        .map_err(|e| anyhow::anyhow!("waitset: {e:?}"))
        .runtime()?;
    tracing::info!(?outcome, jitter_failures, "perception-stub stops");
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The flag was once put in by replacing the field's name in the text;
    /// now by the error's field: the same message.
    #[test]
    fn a_bad_jitter_names_the_flag_as_the_text_replacement_did() {
        for (edge_sigma_m, obstacle_sigma_m, flag) in [
            (-1.0, 0.0, "--edge-jitter"),
            (0.0, 50.0, "--obstacle-jitter"),
        ] {
            let jitter = JitterSettings {
                edge_sigma_m,
                obstacle_sigma_m,
                seed: 0,
            };
            let error = jitter.check().unwrap_err();
            let by_text = error
                .to_string()
                .replace("edge_sigma_m", "--edge-jitter")
                .replace("obstacle_sigma_m", "--obstacle-jitter");
            let message = jitter_flag_error(error).to_string();
            assert_eq!(message, by_text);
            assert!(message.contains(flag), "{message}");
        }
    }

    #[test]
    fn a_bad_vehicle_names_the_value() {
        let error = parse_vehicle("left:0:30").unwrap_err();
        assert_eq!(error.text, "left:0:30");
        assert_eq!(
            error.to_string(),
            "`left:0:30`: lane `left` is not outside or inside"
        );
        assert!(parse_vehicle("outside:-20:40").is_ok());
    }
}
