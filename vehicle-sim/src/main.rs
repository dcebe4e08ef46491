//! `vehicle-sim`: simulates the car with the shared model and publishes its
//! state on `cis/state` at 100 Hz; applies the planner's commands from
//! `cis/command`. Real-time pacing by default; `--lockstep` waits for each
//! 100 ms cycle's command, so runs are deterministic whatever the load.

mod judged;
mod remote;
mod report;

use std::process::ExitCode;
use std::time::Duration;

use anyhow::Context;
use cis_cli::exit::{Classify, Failure};
use cis_core::plant::Plant;
use cis_core::road::Turn;
use cis_core::sensor::{Sensor, PUBLICATION_PERIOD_S};
use cis_core::steady::steady_cornering;
use cis_core::wire::{AuditRecord, CommandKind, CommandMsg, StateMsg, TubeMsg};
use cis_core::VehicleParams;
use cis_transport::{monotonic_ns, services, Receiver, Sender, TransportError};
use clap::Parser;
use iceoryx2::prelude::*;
use vehicle_sim::args::Args;
use vehicle_sim::config;
use vehicle_sim::schedule::{Arrival, CommandSchedule};

use remote::{RemoteLane, Source};

/// One recorded sample: time and true state, every 10 ms.
pub struct Sample {
    pub t_s: f64,
    pub state: cis_core::StateVector,
    pub command: Option<CommandKind>,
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
        Ok(code) => code,
        Err(failure) => failure.report("vehicle-sim"),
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

const STATE_PERIOD_S: f64 = PUBLICATION_PERIOD_S;
const STATES_PER_CYCLE: u64 = 10;

struct Sim {
    plant: Plant,
    /// Turns the true state into the published measurement.
    sensor: Sensor,
    sender: Sender<StateMsg>,
    step: u64,
    last_command: Option<CommandMsg>,
    command_latency_ns: Option<u64>,
    samples: Vec<Sample>,
    kinds: std::collections::BTreeMap<&'static str, u64>,
    brake_requests: u64,
    late_commands: u64,
    /// Real time: commands computed ahead, each applied when its cycle starts.
    schedule: CommandSchedule,
    /// Commands for a cycle too far ahead to be a real plan (dropped).
    far_ahead_commands: u64,
    /// 10 ms ticks spent holding the steering because commands went stale.
    stale_ticks: u64,
    was_stale: bool,
    /// Remote commands, their arbitration, and the count per source.
    remote: RemoteLane,
}

impl Sim {
    fn cycle(&self) -> u64 {
        self.step / STATES_PER_CYCLE
    }

    /// Publishes the measured state of this step (the same for a
    /// retransmit); records the true one when `record`.
    fn publish(&mut self, record: bool) -> Result<(), TransportError> {
        let measured = self.sensor.measure(self.step, &self.plant.sensed_state());
        let message = StateMsg {
            header: self.sender.next_header(),
            sim_time_ns: self.step * 10_000_000,
            state: measured,
            cycle_start: self.step.is_multiple_of(STATES_PER_CYCLE),
            cycle: self.cycle(),
            applied_command: self.last_command.map(|c| c.header.sequence),
            command_stale: self.plant.command_stale(),
            clamped_commands: self.plant.counters.clamped_rates,
            command_latency_ns: self.command_latency_ns,
        };
        self.sender.send(&message)?;
        if record {
            self.samples.push(Sample {
                t_s: self.step as f64 * STATE_PERIOD_S,
                state: *self.plant.state(),
                command: self.last_command.map(|c| c.kind),
            });
        }
        Ok(())
    }

    fn apply(&mut self, command: CommandMsg, source: Source) -> Result<(), TransportError> {
        self.remote.applied(&command, source)?;
        self.command_latency_ns = Some(monotonic_ns().saturating_sub(command.header.stamp_ns));
        self.plant.command(command.steering_rates_rad_s);
        // Every brake request brakes: emergency braking, and the flagged
        // recovery or fallback of a cycle with no verified plan (the
        // friction circles give the steering its grip first).
        self.plant.brake(command.brake_request);
        let kind = match command.kind {
            CommandKind::Plan => "plan",
            CommandKind::Shifted => "shifted",
            CommandKind::Fallback => "fallback",
            CommandKind::Cruise => "cruise",
            CommandKind::Recovery => "recovery",
            CommandKind::Brake => "brake",
        };
        *self.kinds.entry(kind).or_default() += 1;
        if command.brake_request {
            self.brake_requests += 1;
        }
        self.last_command = Some(command);
        Ok(())
    }

    /// Integrates 10 ms and publishes the new state; at a cycle's start,
    /// first applies the command computed ahead for it.
    fn advance(&mut self) -> Result<(), TransportError> {
        self.plant.advance(STATE_PERIOD_S);
        self.step += 1;
        if self.step.is_multiple_of(STATES_PER_CYCLE) {
            if let Some(command) = self.schedule.start_cycle(self.cycle()) {
                // Only the planner's commands are scheduled ahead.
                self.apply(command, Source::Local)?;
            }
        }
        let stale = self.plant.command_stale();
        if stale {
            self.stale_ticks += 1;
        }
        if stale != self.was_stale {
            if stale {
                tracing::warn!(
                    cycle = self.cycle(),
                    "commands are stale: holding the steering angles (flagged in the state)"
                );
            } else {
                // A warning too: it closes the fault the first one opened.
                tracing::warn!(
                    cycle = self.cycle(),
                    held_total_s = self.stale_ticks as f64 * STATE_PERIOD_S,
                    "commands resumed"
                );
            }
            self.was_stale = stale;
        }
        self.publish(true)
    }
}

/// Waits (on a WaitSet interval: iceoryx2 has no connect event) until a
/// process of each of `roles` has a subscriber on the state topic, whatever
/// else subscribes (a bridge, a monitor).
fn wait_for_roles(
    sender: &Sender<StateMsg>,
    roles: &[String],
    timeout_s: f64,
) -> Result<(), Failure> {
    let missing = |connected: &[String]| -> Vec<String> {
        roles
            .iter()
            .filter(|r| !connected.contains(r))
            .cloned()
            .collect()
    };
    let mut connected = sender.subscriber_roles();
    if roles.is_empty() || missing(&connected).is_empty() {
        return Ok(());
    }
    let started = std::time::Instant::now();
    let timeout = Duration::from_secs_f64(timeout_s);
    let waitset = WaitSetBuilder::new()
        .create::<ipc::Service>()
        .map_err(|e| anyhow::anyhow!("waitset: {e:?}"))
        .runtime()?;
    let _tick = waitset
        .attach_interval(Duration::from_millis(5))
        .map_err(|e| anyhow::anyhow!("{e:?}"))
        .runtime()?;
    let mut subscribers = sender.subscribers();
    waitset
        .wait_and_process(|_| {
            // Listing the nodes reads files: only when the count changed.
            if sender.subscribers() != subscribers {
                subscribers = sender.subscribers();
                connected = sender.subscriber_roles();
            }
            if missing(&connected).is_empty() || started.elapsed() >= timeout {
                CallbackProgression::Stop
            } else {
                CallbackProgression::Continue
            }
        })
        .map_err(|e| anyhow::anyhow!("waiting for subscribers: {e:?}"))
        .runtime()?;
    let connected = sender.subscriber_roles();
    let absent = missing(&connected);
    if !absent.is_empty() {
        return Err(Failure::input(anyhow::anyhow!(
            "--wait-for: no {} subscribed to {} after {timeout_s} s (subscribed: {}); is it running in namespace {:?}?",
            absent.join(" or "),
            services::STATE,
            if connected.is_empty() { "none".to_owned() } else { connected.join(", ") },
            std::env::var(services::NAMESPACE_ENV).unwrap_or_default(),
        )));
    }
    tracing::info!(
        roles = ?roles,
        subscribed = ?connected,
        waited_ms = started.elapsed().as_millis() as u64,
        "the awaited processes are subscribed"
    );
    Ok(())
}

/// The lockstep and real-time bookkeeping of the main loop.
struct Pace {
    lockstep: bool,
    paced: bool,
    run_steps: u64,
    retransmit_ticks: u64,
    /// Lockstep: waiting for this cycle's command since this step.
    waiting_since_step: Option<u64>,
    /// Paced lockstep: steps of this cycle still to run.
    paced_steps_left: u64,
    ticks_waiting: u64,
    /// Lockstep: when the wait for the current cycle's command began, and
    /// whether it was reported as long.
    wait_started: std::time::Instant,
    wait_reported: bool,
}

/// A lockstep wait longer than this is reported, once per cycle.
const LONG_WAIT: Duration = Duration::from_secs(2);

impl Sim {
    /// Handles one command; `Ok(true)` when the run is over.
    fn on_command(
        &mut self,
        command: CommandMsg,
        source: Source,
        pace: &mut Pace,
    ) -> Result<bool, TransportError> {
        if pace.lockstep {
            if pace.waiting_since_step.is_some() && command.cycle == self.cycle() {
                self.apply(command, source)?;
                pace.waiting_since_step = None;
                if pace.paced {
                    pace.paced_steps_left = STATES_PER_CYCLE;
                    return Ok(false);
                }
                for _ in 0..STATES_PER_CYCLE {
                    self.advance()?;
                    if self.step >= pace.run_steps {
                        return Ok(true);
                    }
                }
                pace.waiting_since_step = Some(self.step);
                pace.wait_started = std::time::Instant::now();
                pace.wait_reported = false;
            }
            return Ok(false);
        }
        let running = self.cycle();
        match self.schedule.arrive(command, running) {
            Arrival::ApplyNow => self.apply(command, source)?,
            Arrival::Pending => {}
            dropped @ (Arrival::Late | Arrival::TooFarAhead) => {
                // A late one would steer the wrong interval (keep the
                // hold); a far one is no plan.
                let (counter, what) = if dropped == Arrival::Late {
                    (&mut self.late_commands, "a late command")
                } else {
                    (
                        &mut self.far_ahead_commands,
                        "a command for a cycle too far ahead",
                    )
                };
                *counter += 1;
                tracing::warn!(
                    command_cycle = command.cycle,
                    sim_cycle = running,
                    "dropped {what}"
                );
            }
        }
        Ok(false)
    }

    /// Handles the tick; `Ok(true)` when the run is over. `planners`: the
    /// publishers on the command topic now.
    fn on_tick(&mut self, pace: &mut Pace, planners: usize) -> Result<bool, TransportError> {
        let waiting =
            pace.lockstep && pace.paced_steps_left == 0 && pace.waiting_since_step.is_some();
        if waiting && !pace.wait_reported && pace.wait_started.elapsed() > LONG_WAIT {
            pace.wait_reported = true;
            tracing::warn!(
                cycle = self.cycle(),
                waited_s = pace.wait_started.elapsed().as_secs_f64(),
                planners,
                "lockstep: still waiting for the planner's command on {} (is the planner running, and perception-stub, whose tube it waits for?)",
                services::COMMAND
            );
        }
        if pace.lockstep && pace.paced_steps_left > 0 {
            self.advance()?;
            pace.paced_steps_left -= 1;
            if self.step >= pace.run_steps {
                return Ok(true);
            }
            if pace.paced_steps_left == 0 {
                pace.waiting_since_step = Some(self.step);
                pace.ticks_waiting = 0;
                pace.wait_started = std::time::Instant::now();
                pace.wait_reported = false;
            }
        } else if pace.lockstep {
            pace.ticks_waiting += 1;
            let due = !pace.paced || pace.ticks_waiting >= pace.retransmit_ticks;
            if pace.waiting_since_step.is_some() && due {
                // No command yet (a planner still starting, or busy): say it again.
                self.publish(false)?;
                pace.ticks_waiting = 0;
            }
        } else {
            self.advance()?;
            if self.step >= pace.run_steps {
                return Ok(true);
            }
        }
        Ok(false)
    }
}

fn run(args: &Args) -> Result<ExitCode, Failure> {
    args.check().input()?;
    args.realtime.check().input()?;
    let flags = args.plant_inputs().input()?;
    let file = match &args.plant {
        Some(path) => vehicle_sim::plant_file::read_plant_file(path).input()?,
        None => config::Inputs::default(),
    };
    let (mut settings, sensor_settings) = config::build(&file, &flags, args.four_wheel);
    settings.command_timeout_s = args.command_timeout * 1e-3;
    let sensor = Sensor::new(sensor_settings).input()?;
    // Before anything runs: a run whose trajectory cannot be written is lost.
    report::check_writable(&args.out).input()?;
    let curvature = match (args.road.radius_m(), Turn::from(args.road.turn)) {
        (None, _) => 0.0,
        (Some(r), Turn::Right) => -1.0 / r,
        (Some(r), Turn::Left) => 1.0 / r,
    };
    let model = VehicleParams::default();
    let initial = steady_cornering(&model, args.speed, curvature)
        .input()?
        .state_at_origin(args.speed);

    let node = cis_transport::create_node("vehicle-sim").map_err(transport_failure)?;
    let publisher_id = args.publisher_id.unwrap_or_else(std::process::id);
    // The publisher first: a second sim in this namespace stops here.
    let sender: Sender<StateMsg> =
        Sender::new(&node, services::STATE, publisher_id).map_err(transport_failure)?;
    let commands: Receiver<CommandMsg> =
        Receiver::new(&node, services::COMMAND).map_err(transport_failure)?;
    let tubes: Receiver<TubeMsg> =
        Receiver::new(&node, services::TUBE).map_err(transport_failure)?;
    // The planner's audit says which lane each cycle decided: the run is
    // judged against that lane's tube.
    let audits: Receiver<AuditRecord> =
        Receiver::new(&node, services::AUDIT).map_err(transport_failure)?;
    let remote_commands: Receiver<CommandMsg> =
        Receiver::new(&node, services::REMOTE_COMMAND).map_err(transport_failure)?;
    let remote = RemoteLane::new(&node, publisher_id).map_err(transport_failure)?;
    let mut sim = Sim {
        plant: Plant::new(settings.clone(), initial),
        sensor,
        sender,
        step: 0,
        last_command: None,
        command_latency_ns: None,
        samples: Vec::new(),
        kinds: Default::default(),
        brake_requests: 0,
        late_commands: 0,
        schedule: CommandSchedule::default(),
        far_ahead_commands: 0,
        stale_ticks: 0,
        was_stale: false,
        remote,
    };
    let mut pace = Pace {
        lockstep: args.lockstep,
        paced: args.paced,
        run_steps: (args.run / STATE_PERIOD_S).round() as u64,
        retransmit_ticks: ((args.retransmit / 10.0).round() as u64).max(1),
        waiting_since_step: Some(0),
        paced_steps_left: 0,
        ticks_waiting: 0,
        wait_started: std::time::Instant::now(),
        wait_reported: false,
    };
    let mut lanes = judged::JudgedLanes::default();

    let waitset = WaitSetBuilder::new()
        .create::<ipc::Service>()
        .map_err(|e| anyhow::anyhow!("waitset: {e:?}"))
        .runtime()?;
    let attach_failed = |e| anyhow::anyhow!("waitset attachment: {e:?}");
    let command_guard = waitset
        .attach_notification(commands.listener())
        .map_err(attach_failed)
        .runtime()?;
    let remote_guard = waitset
        .attach_notification(remote_commands.listener())
        .map_err(attach_failed)
        .runtime()?;
    let tube_guard = waitset
        .attach_notification(tubes.listener())
        .map_err(attach_failed)
        .runtime()?;
    let audit_guard = waitset
        .attach_notification(audits.listener())
        .map_err(attach_failed)
        .runtime()?;
    let tick = if args.lockstep && !args.paced {
        Duration::from_secs_f64(args.retransmit * 1e-3)
    } else {
        Duration::from_millis(10)
    };
    let tick_guard = waitset
        .attach_interval(tick)
        .map_err(attach_failed)
        .runtime()?;
    // Every resource exists: lock it in, and run the steps at real-time priority.
    args.realtime.apply().input()?;
    wait_for_roles(&sim.sender, &args.wait_for, args.subscriber_timeout)?;
    tracing::info!(
        lockstep = args.lockstep,
        run_s = args.run,
        mu_front = settings.params.front_tire.friction_mu,
        mu_rear = settings.params.rear_tire.friction_mu,
        mass_kg = settings.params.mass_kg,
        lag_s = settings.actuator.lag_s,
        noisy = !sensor_settings.is_perfect(),
        "vehicle-sim starts"
    );
    sim.publish(true).map_err(transport_failure)?;

    let mut failure: Option<TransportError> = None;
    let result = waitset.wait_and_process(|id| {
        let mut step_result = || -> Result<bool, TransportError> {
            if id.has_event_from(&tube_guard) {
                tubes.drain(|t| lanes.on_tube(t))?;
            }
            if id.has_event_from(&audit_guard) {
                audits.drain(|a| lanes.on_audit(&a))?;
            }
            let mut received = Vec::new();
            if id.has_event_from(&command_guard) {
                commands.drain(|c| received.push((c, Source::Local)))?;
                if !received.is_empty() {
                    sim.remote.local_seen();
                }
            }
            if id.has_event_from(&remote_guard) {
                let mut remote = Vec::new();
                remote_commands.drain(|c| remote.push(c))?;
                for mut command in remote {
                    if sim.remote.admit(&command, &commands) {
                        // A remote peer does not know the sim's cycles:
                        // its command is for the running one.
                        command.cycle = sim.cycle();
                        received.push((command, Source::Remote));
                    }
                }
            }
            for (command, source) in received {
                if sim.on_command(command, source, &mut pace)? {
                    return Ok(true);
                }
            }
            if id.has_event_from(&tick_guard) && sim.on_tick(&mut pace, commands.publishers())? {
                return Ok(true);
            }
            Ok(false)
        };
        match step_result() {
            Ok(false) => CallbackProgression::Continue,
            Ok(true) => CallbackProgression::Stop,
            Err(error) => {
                failure = Some(error);
                CallbackProgression::Stop
            }
        }
    });
    if let Some(error) = failure {
        return Err(Failure::runtime(error));
    }
    let outcome = result
        .map_err(|e| anyhow::anyhow!("waitset: {e:?}"))
        .runtime()?;
    if sim.step < pace.run_steps {
        tracing::warn!(?outcome, "stopped before the end of the run");
    }
    // The last cycle's tube and audit may have come after the last step.
    audits
        .drain(|a| lanes.on_audit(&a))
        .and_then(|()| tubes.drain(|t| lanes.on_tube(t)))
        .map_err(Failure::runtime)?;
    if sim.late_commands > 0 {
        sim.kinds.insert("late_dropped", sim.late_commands);
    }
    if sim.far_ahead_commands > 0 {
        sim.kinds
            .insert("far_ahead_dropped", sim.far_ahead_commands);
    }
    let verdict = report::finish(
        &args.out,
        &sim.samples,
        &lanes.stretches(),
        &report::Setup {
            plant: &settings,
            sensor: &sensor_settings,
            plant_file: args.plant.as_deref(),
        },
        &report::RunCounts {
            kinds: sim.kinds,
            sources: sim.remote.counts,
            brake_requests: sim.brake_requests,
            plant: sim.plant.counters,
            stale_command_s: sim.stale_ticks as f64 * STATE_PERIOD_S,
            rejected_messages: commands.counters().rejected
                + tubes.counters().rejected
                + audits.counters().rejected
                + remote_commands.counters().rejected,
            dropped_sequences: commands.counters().out_of_order
                + tubes.counters().out_of_order
                + audits.counters().out_of_order,
            tubes: tubes.counters(),
        },
    )
    .context("writing the run's report")
    .runtime()?;
    Ok(if verdict {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}
