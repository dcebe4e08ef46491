//! `cis-monitor`: a remote subscriber. Connects to a bridge over Zenoh and
//! prints one line per planning cycle (state, planned peak slip, solve
//! status, cycle latency), hop latencies from the attachments, and lost or
//! reordered messages from the sequence numbers. `--json` for machines.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use cis_bridge::cycles::Cycle;
use cis_bridge::watch::{split_key, VehicleSelector, VehicleWatch};
use cis_bridge::{attachment, ZenohError};
use cis_cli::exit::Failure;
use cis_core::wire::{self, AuditRecord, PlanMsg, StateMsg};
use clap::Parser;
use serde_json::json;
use zenoh::Wait;

/// Watch a vehicle's planning cycles from another host.
#[derive(Parser)]
#[command(name = "cis-monitor", version)]
struct Args {
    /// Bridge endpoint to connect to, e.g. tcp/10.0.0.1:7447 (repeatable).
    #[arg(long, value_name = "ENDPOINT")]
    connect: Vec<String>,
    /// Zenoh configuration (JSON5), e.g. deploy/zenoh/monitor.json5.
    #[arg(long, value_name = "FILE")]
    zenoh_config: Option<PathBuf>,
    /// Vehicle id: the second chunk of the keys (`cis/<id>/...`), as given
    /// to that vehicle's `bridge --vehicle-id`. `*` follows every vehicle
    /// (e.g. through a router): one line per vehicle and cycle, counts and
    /// hops per vehicle.
    #[arg(long, default_value = "veh1")]
    vehicle_id: String,
    /// One JSON object per line instead of text.
    #[arg(long)]
    json: bool,
    /// Stop after this many planning cycles (audit records; with `*`, of
    /// all vehicles together).
    #[arg(long)]
    cycles: Option<u64>,
    /// Print the raw samples of the JSON mirror (`cis/<id>/json/*`), one per
    /// line as `<key> TAB <encoding> TAB <payload>`, instead of the cycle lines.
    #[arg(long)]
    raw_json_mirror: bool,
    /// With --raw-json-mirror: stop after this many samples.
    #[arg(long)]
    samples: Option<u64>,
    /// Record every received message to this MCAP file (opens in Foxglove).
    #[arg(long, value_name = "FILE.mcap")]
    record: Option<PathBuf>,
    /// Serve the recording's channels live over the Foxglove WebSocket
    /// protocol on this address, e.g. 0.0.0.0:8765 (Foxglove: Open connection).
    #[arg(long, value_name = "IP:PORT", conflicts_with = "raw_json_mirror")]
    foxglove_ws: Option<std::net::SocketAddr>,
    /// Give up (exit 3) if nothing at all arrived within this long, s.
    #[arg(long, value_name = "S",
        value_parser = cis_core::duration::seconds)]
    give_up_after: Option<f64>,
    /// Stop when nothing arrived for this long (after the first sample), s.
    #[arg(long, value_name = "S",
        value_parser = cis_core::duration::seconds)]
    idle_timeout: Option<f64>,
}

/// Why the monitor stopped early; each has its exit code.
#[derive(Debug, thiserror::Error)]
enum MonitorError {
    /// Exit 3: distinguishable from bad arguments or a broken session.
    #[error("nothing received (is the endpoint right, and are the certificates accepted?)")]
    NothingReceived,
    /// Exit 2 (bad input) or 1 (runtime), by the error's type.
    #[error(transparent)]
    Failed(Failure),
}

impl<E: Into<Failure>> From<E> for MonitorError {
    fn from(error: E) -> Self {
        Self::Failed(error.into())
    }
}

impl MonitorError {
    fn exit_code(&self) -> u8 {
        match self {
            Self::NothingReceived => 3,
            Self::Failed(failure) => failure.exit_code(),
        }
    }
}

fn main() -> ExitCode {
    cis_cli::logging::init(cis_cli::logging::TOOL_DEFAULT);
    let args = Args::parse();
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(error) => {
            eprintln!("cis-monitor: {error}");
            ExitCode::from(error.exit_code())
        }
    }
}

/// Refused: a recording or live view draws one vehicle's scene.
#[derive(Debug, thiserror::Error)]
#[error("--vehicle-id '*' follows a fleet; --record and --foxglove-ws draw one vehicle: name it")]
struct OneVehicleOnly;

/// Opens the session, giving up with `--give-up-after` too: a client
/// that retries its router for ever (`timeout_ms: -1`, as the shipped
/// configs) would otherwise block here when the router refuses it (a
/// foreign certificate) or is not there.
fn open_within_give_up(args: &Args) -> Result<zenoh::Session, MonitorError> {
    let (opened, session) = std::sync::mpsc::channel();
    let (config, connect) = (args.zenoh_config.clone(), args.connect.clone());
    std::thread::spawn(move || {
        let _ = opened.send(cis_bridge::open_session(config.as_deref(), &[], &connect));
    });
    let session = match args.give_up_after {
        Some(limit) => session
            .recv_timeout(Duration::from_secs_f64(limit))
            .map_err(|_| MonitorError::NothingReceived)?,
        None => session.recv().map_err(|_| MonitorError::NothingReceived)?,
    };
    Ok(session?)
}

fn run(args: &Args) -> Result<(), MonitorError> {
    let selector = VehicleSelector::parse(&args.vehicle_id)?;
    let fleet = selector == VehicleSelector::Fleet;
    if fleet && (args.record.is_some() || args.foxglove_ws.is_some()) {
        return Err(Failure::input(OneVehicleOnly).into());
    }
    // First: a bad address fails before the session or any file is opened.
    let live = args
        .foxglove_ws
        .map(|address| cis_bridge::live::LiveView::start(address, &args.vehicle_id))
        .transpose()?;
    if let Some(live) = &live {
        tracing::info!(port = live.port(), "live view listening");
    }
    let started = Instant::now();
    let session = open_within_give_up(args)?;
    if args.raw_json_mirror {
        return Ok(raw_json_mirror(args, &selector, session)?);
    }
    // The postcard keys only (not the JSON mirror). Each sample is stamped
    // in Zenoh's delivery callback, so the hop latency ends where Zenoh hands
    // the sample over, not after this loop's own wake-up.
    let (arrivals, received) = std::sync::mpsc::channel::<(zenoh::sample::Sample, u64)>();
    let _subscriber = session
        .declare_subscriber(format!("cis/{}/*", selector.key_chunk()))
        .callback(move |sample| {
            // The loop may have ended (a --cycles limit): nothing to deliver to.
            let _ = arrivals.send((sample, cis_transport::monotonic_ns()));
        })
        .wait()
        .map_err(|e| ZenohError::new("subscribe", e))?;
    // One vehicle's topics are listed even when nothing of it came.
    let mut vehicles: BTreeMap<String, VehicleWatch> = match &selector {
        VehicleSelector::One(id) => [(id.clone(), VehicleWatch::default())].into(),
        VehicleSelector::Fleet => BTreeMap::new(),
    };
    let mut last_sample = None::<Instant>;
    let recorder = args
        .record
        .as_deref()
        .map(|p| cis_bridge::record::Recorder::create(p, &args.vehicle_id))
        .transpose()?;
    let mut outputs = cis_bridge::outputs::Outputs::new(recorder, live);
    let printer = Printer { args, fleet };
    loop {
        let cycles: u64 = vehicles.values().map(|v| v.cycles).sum();
        if args.cycles.is_some_and(|n| cycles >= n) {
            break;
        }
        let (sample, now_ns) = match received.recv_timeout(Duration::from_millis(200)) {
            Ok(arrival) => arrival,
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {
                if let (Some(limit), Some(last)) = (args.idle_timeout, last_sample) {
                    if last.elapsed().as_secs_f64() > limit {
                        break;
                    }
                }
                if let Some(limit) = args.give_up_after {
                    if last_sample.is_none() && started.elapsed().as_secs_f64() > limit {
                        return Err(MonitorError::NothingReceived);
                    }
                }
                continue;
            }
            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => {
                return Err(ZenohError::new("receive", "the Zenoh subscriber closed").into())
            }
        };
        if last_sample.is_none() {
            // What a script waits for before it sends anything to see.
            tracing::info!(key = %sample.key_expr(), "receiving");
        }
        last_sample = Some(Instant::now());
        let Some((vehicle, topic)) = split_key(sample.key_expr().as_str()) else {
            continue;
        };
        if !cis_bridge::TOPICS.contains(&topic) {
            continue;
        }
        let watch = vehicles.entry(vehicle.to_owned()).or_default();
        let arrival = Arrival {
            vehicle,
            topic,
            sample: &sample,
            now_ns,
        };
        handle(&printer, arrival, watch, &mut outputs)?;
    }
    for (vehicle, watch) in &mut vehicles {
        if let Some(cycle) = watch.pairing.finish() {
            watch.cycles += 1;
            printer.cycle(vehicle, &cycle);
        }
    }
    printer.summary(&vehicles);
    outputs.finish()?;
    session
        .close()
        .wait()
        .map_err(|e| ZenohError::new("zenoh close", e).into())
}

/// One sample of `cis/<vehicle>/<topic>` as delivered, stamped on arrival.
struct Arrival<'a> {
    vehicle: &'a str,
    topic: &'a str,
    sample: &'a zenoh::sample::Sample,
    now_ns: u64,
}

/// Counts, decodes, prints and records one sample of one vehicle.
fn handle(
    printer: &Printer,
    arrival: Arrival,
    watch: &mut VehicleWatch,
    outputs: &mut cis_bridge::outputs::Outputs,
) -> Result<(), MonitorError> {
    let Arrival {
        vehicle,
        topic,
        sample,
        now_ns,
    } = arrival;
    let Some(entry) = watch.keys.get_mut(topic) else {
        return Ok(());
    };
    let header = sample
        .attachment()
        .and_then(|a| attachment::decode(&a.to_bytes()));
    let bytes = sample.payload().to_bytes();
    let Some(header) = header else {
        entry.rejected += 1;
        return Ok(());
    };
    entry.record(&header, now_ns);
    let mut to_record: Option<serde_json::Value> = None;
    // Tubes and plans are also drawn in the recording's scene.
    let (mut tube_to_record, mut plan_to_record) = (None, None);
    let decoded = match topic {
        "state" => wire::decode::<StateMsg>(&bytes).map(|m| watch.latest_state = Some(m)),
        "plan" => wire::decode::<PlanMsg>(&bytes).map(|m| {
            // Paired by the state both came from: in real time a plan's
            // `cycle` is the next one (the cycle its command is for).
            if let Some(cycle) = watch.pairing.plan(m.source_state_sequence, m.peak_slip_deg) {
                watch.cycles += 1;
                printer.cycle(vehicle, &cycle);
            }
            plan_to_record = Some(m);
        }),
        "audit" => wire::decode::<AuditRecord>(&bytes).map(|audit| {
            to_record = serde_json::to_value(&audit).ok();
            let context = (watch.latest_state, now_ns.saturating_sub(header.stamp_ns));
            for cycle in watch.pairing.audit(audit.state_sequence, audit, context) {
                watch.cycles += 1;
                printer.cycle(vehicle, &cycle);
            }
        }),
        "tube" => wire::decode::<wire::TubeMsg>(&bytes).map(|m| tube_to_record = Some(m)),
        _ => wire::decode::<wire::CommandMsg>(&bytes)
            .map(|m| to_record = serde_json::to_value(m).ok()),
    };
    if outputs.any() && decoded.is_ok() {
        match (topic, &watch.latest_state, to_record) {
            ("state", Some(state), _) => outputs.record_state(state, now_ns)?,
            ("tube", _, _) => {
                if let Some(tube) = &tube_to_record {
                    outputs.record_tube(tube, now_ns)?
                }
            }
            ("plan", _, _) => {
                if let Some(plan) = &plan_to_record {
                    outputs.record_plan(plan, now_ns)?
                }
            }
            (_, _, Some(value)) => outputs.record(topic, &value, header.stamp_ns, now_ns)?,
            _ => {}
        }
    }
    if let Err(error) = decoded {
        if let Some(entry) = watch.keys.get_mut(topic) {
            entry.rejected += 1;
        }
        tracing::warn!(%vehicle, %topic, %error, "undecodable sample");
    }
    Ok(())
}

/// Prints the JSON mirror's samples as they are: no decoding of ours.
fn raw_json_mirror(
    args: &Args,
    selector: &VehicleSelector,
    session: zenoh::Session,
) -> Result<(), ZenohError> {
    let subscriber = session
        .declare_subscriber(format!("cis/{}/json/*", selector.key_chunk()))
        .wait()
        .map_err(|e| ZenohError::new("subscribe", e))?;
    let mut count = 0u64;
    let mut last_sample = None::<Instant>;
    while args.samples.is_none_or(|n| count < n) {
        match subscriber.recv_timeout(Duration::from_millis(200)) {
            Ok(Some(sample)) => {
                last_sample = Some(Instant::now());
                count += 1;
                let payload = sample.payload().to_bytes();
                println!(
                    "{}\t{}\t{}",
                    sample.key_expr(),
                    sample.encoding(),
                    String::from_utf8_lossy(&payload)
                );
            }
            Ok(None) => {
                if let (Some(limit), Some(last)) = (args.idle_timeout, last_sample) {
                    if last.elapsed().as_secs_f64() > limit {
                        break;
                    }
                }
            }
            Err(e) => return Err(ZenohError::new("receive", e)),
        }
    }
    session
        .close()
        .wait()
        .map_err(|e| ZenohError::new("zenoh close", e))
}

/// Prints cycles and the summary as text or JSON lines; with a fleet,
/// each line names its vehicle.
struct Printer<'a> {
    args: &'a Args,
    fleet: bool,
}

impl Printer<'_> {
    fn cycle(&self, vehicle: &str, cycle: &Cycle<AuditRecord, (Option<StateMsg>, u64)>) {
        let audit = &cycle.audit;
        let (state, hop_ns) = (cycle.context.0.as_ref(), cycle.context.1);
        let planned_peak = cycle.planned_peak_slip_deg;
        if self.args.json {
            let line = json!({
                "vehicle": vehicle,
                "cycle": audit.cycle,
                "kind": audit.kind,
                "solve_status": audit.solve_status,
                "iterations": audit.iterations,
                "planned_peak_slip_deg": planned_peak,
                "cycle_ms": audit.cycle_ns as f64 * 1e-6,
                "cycle_ns": audit.cycle_ns,
                "deadline_met": audit.deadline_met,
                "audit_sequence": audit.header.sequence,
                "audit_hop_us": hop_ns as f64 * 1e-3,
                "state": state.map(|s| s.state.to_vec()),
            });
            println!("{line}");
            return;
        }
        let position = state
            .map(|s| format!("x {:7.2} y {:6.2}", s.state[0], s.state[1]))
            .unwrap_or_default();
        let peak = planned_peak
            .map(|p| format!("{p:.3} deg"))
            .unwrap_or_else(|| "-".into());
        let who = if self.fleet {
            format!("{vehicle:<8} ")
        } else {
            String::new()
        };
        println!(
            "{who}cycle {:3} {:<9} {:<22} it {:3}  peak {:>10}  cycle {:7.2} ms  {}  hop {:6.0} us",
            audit.cycle,
            format!("{:?}", audit.kind).to_lowercase(),
            audit.solve_status,
            audit.iterations,
            peak,
            audit.cycle_ns as f64 * 1e-6,
            position,
            hop_ns as f64 * 1e-3
        );
    }

    /// One vehicle: `{cycles, keys}` as before. A fleet: also per vehicle.
    fn summary(&self, vehicles: &BTreeMap<String, VehicleWatch>) {
        let cycles: u64 = vehicles.values().map(|v| v.cycles).sum();
        if self.args.json {
            let keys_of = |watch: &VehicleWatch| -> serde_json::Map<String, serde_json::Value> {
                watch
                    .keys
                    .iter()
                    .map(|(k, s)| (k.clone(), s.summary_json()))
                    .collect()
            };
            let summary = if self.fleet {
                let per_vehicle: serde_json::Map<String, serde_json::Value> = vehicles
                    .iter()
                    .map(|(id, w)| {
                        (
                            id.clone(),
                            json!({ "cycles": w.cycles, "keys": keys_of(w) }),
                        )
                    })
                    .collect();
                json!({ "summary": { "cycles": cycles, "vehicles": per_vehicle } })
            } else {
                let keys = vehicles.values().next().map(keys_of).unwrap_or_default();
                json!({ "summary": { "cycles": cycles, "keys": keys } })
            };
            println!("{summary}");
            return;
        }
        if self.fleet {
            println!(
                "cis-monitor: {cycles} planning cycles of {} vehicles",
                vehicles.len()
            );
        } else {
            println!("cis-monitor: {cycles} planning cycles");
        }
        for (vehicle, watch) in vehicles {
            if self.fleet {
                println!("  {vehicle}: {} planning cycles", watch.cycles);
            }
            for (key, s) in &watch.keys {
                let hop = match (s.hop_percentile_us(0.5), s.hop_percentile_us(0.99)) {
                    (Some(p50), Some(p99)) => format!("hop p50 {p50:.0} us p99 {p99:.0} us"),
                    _ => "no samples".into(),
                };
                println!(
                    "  {key:<8} received {:5}  lost {:3}  reordered {:3}  rejected {:3}  {hop}",
                    s.received,
                    s.lost(),
                    s.reordered(),
                    s.rejected
                );
            }
        }
    }
}
