//! `cis-monitor`: a remote subscriber. Connects to a bridge over Zenoh and
//! prints one line per planning cycle (state, planned peak slip, solve
//! status, cycle latency), hop latencies from the attachments, and lost or
//! reordered messages from the sequence numbers. `--json` for machines.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use cis_bridge::cycles::{Cycle, CyclePairing};
use cis_bridge::{attachment, check_vehicle_id, ZenohError, TOPICS};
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
    /// to that vehicle's `bridge --vehicle-id`.
    #[arg(long, default_value = "veh1")]
    vehicle_id: String,
    /// One JSON object per line instead of text.
    #[arg(long)]
    json: bool,
    /// Stop after this many planning cycles (audit records).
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

/// Sequence bookkeeping of one key: lost and reordered messages as the
/// stack's one definition counts them (`SequenceGate`, per publisher).
#[derive(Default)]
struct KeyStats {
    received: u64,
    rejected: u64,
    gate: wire::SequenceGate,
    hops_us: Vec<f64>,
}

impl KeyStats {
    fn record(&mut self, header: &wire::Header, now_ns: u64) {
        self.received += 1;
        self.hops_us
            .push(now_ns.saturating_sub(header.stamp_ns) as f64 * 1e-3);
        // Counted only: a late sample is still shown.
        self.gate.accept(header);
    }

    /// Messages skipped by the sequence numbers.
    fn lost(&self) -> u64 {
        self.gate.gaps
    }

    /// Messages that came after a later one of their publisher.
    fn reordered(&self) -> u64 {
        self.gate.dropped
    }

    /// The stack's one percentile definition (nearest rank), as `cis audit`.
    fn percentile(&self, q: f64) -> Option<f64> {
        cis_core::stats::nearest_rank(&cis_core::stats::sorted(self.hops_us.clone()), q)
    }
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

fn run(args: &Args) -> Result<(), MonitorError> {
    check_vehicle_id(&args.vehicle_id)?;
    // First: a bad address fails before the session or any file is opened.
    let live = args
        .foxglove_ws
        .map(|address| cis_bridge::live::LiveView::start(address, &args.vehicle_id))
        .transpose()?;
    if let Some(live) = &live {
        tracing::info!(port = live.port(), "live view listening");
    }
    let session = cis_bridge::open_session(args.zenoh_config.as_deref(), &[], &args.connect)?;
    if args.raw_json_mirror {
        return Ok(raw_json_mirror(args, session)?);
    }
    // The postcard keys only (not the JSON mirror). Each sample is stamped
    // in Zenoh's delivery callback, so the hop latency ends where Zenoh hands
    // the sample over, not after this loop's own wake-up.
    let (arrivals, received) = std::sync::mpsc::channel::<(zenoh::sample::Sample, u64)>();
    let _subscriber = session
        .declare_subscriber(format!("cis/{}/*", args.vehicle_id))
        .callback(move |sample| {
            // The loop may have ended (a --cycles limit): nothing to deliver to.
            let _ = arrivals.send((sample, cis_transport::monotonic_ns()));
        })
        .wait()
        .map_err(|e| ZenohError::new("subscribe", e))?;
    let mut stats: BTreeMap<String, KeyStats> = TOPICS
        .iter()
        .map(|t| (t.to_string(), KeyStats::default()))
        .collect();
    let mut latest_state: Option<StateMsg> = None;
    // The audit's context: the latest state then, and the audit's hop.
    let mut pairing = CyclePairing::<AuditRecord, (Option<StateMsg>, u64)>::default();
    let mut cycles = 0u64;
    let mut last_sample = None::<Instant>;
    let started = Instant::now();
    let recorder = args
        .record
        .as_deref()
        .map(|p| cis_bridge::record::Recorder::create(p, &args.vehicle_id))
        .transpose()?;
    let mut outputs = cis_bridge::outputs::Outputs::new(recorder, live);
    loop {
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
        last_sample = Some(Instant::now());
        let topic = sample
            .key_expr()
            .as_str()
            .rsplit('/')
            .next()
            .unwrap_or_default()
            .to_owned();
        let Some(entry) = stats.get_mut(&topic) else {
            continue;
        };
        let header = sample
            .attachment()
            .and_then(|a| attachment::decode(&a.to_bytes()));
        let bytes = sample.payload().to_bytes();
        let Some(header) = header else {
            entry.rejected += 1;
            continue;
        };
        entry.record(&header, now_ns);
        let mut to_record: Option<serde_json::Value> = None;
        // Tubes and plans are also drawn in the recording's scene.
        let (mut tube_to_record, mut plan_to_record) = (None, None);
        let decoded = match topic.as_str() {
            "state" => wire::decode::<StateMsg>(&bytes).map(|m| latest_state = Some(m)),
            "plan" => wire::decode::<PlanMsg>(&bytes).map(|m| {
                if let Some(cycle) = pairing.plan(m.cycle, m.peak_slip_deg) {
                    cycles += 1;
                    print_cycle(args, &cycle);
                }
                plan_to_record = Some(m);
            }),
            "audit" => wire::decode::<AuditRecord>(&bytes).map(|audit| {
                to_record = serde_json::to_value(&audit).ok();
                let context = (latest_state, now_ns.saturating_sub(header.stamp_ns));
                for cycle in pairing.audit(audit.cycle, audit, context) {
                    cycles += 1;
                    print_cycle(args, &cycle);
                }
            }),
            "tube" => wire::decode::<wire::TubeMsg>(&bytes).map(|m| tube_to_record = Some(m)),
            _ => wire::decode::<wire::CommandMsg>(&bytes)
                .map(|m| to_record = serde_json::to_value(m).ok()),
        };
        if outputs.any() && decoded.is_ok() {
            match (topic.as_str(), &latest_state, to_record) {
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
                (_, _, Some(value)) => outputs.record(&topic, &value, header.stamp_ns, now_ns)?,
                _ => {}
            }
        }
        if let Err(error) = decoded {
            entry.rejected += 1;
            tracing::warn!(%topic, %error, "undecodable sample");
        }
    }
    if let Some(cycle) = pairing.finish() {
        cycles += 1;
        print_cycle(args, &cycle);
    }
    print_summary(args, &stats, cycles);
    outputs.finish()?;
    session
        .close()
        .wait()
        .map_err(|e| ZenohError::new("zenoh close", e).into())
}

/// Prints the JSON mirror's samples as they are: no decoding of ours.
fn raw_json_mirror(args: &Args, session: zenoh::Session) -> Result<(), ZenohError> {
    let subscriber = session
        .declare_subscriber(format!("cis/{}/json/*", args.vehicle_id))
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

fn print_cycle(args: &Args, cycle: &Cycle<AuditRecord, (Option<StateMsg>, u64)>) {
    let audit = &cycle.audit;
    let (state, hop_ns) = (cycle.context.0.as_ref(), cycle.context.1);
    let planned_peak = cycle.planned_peak_slip_deg;
    if args.json {
        let line = json!({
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
    } else {
        let position = state
            .map(|s| format!("x {:7.2} y {:6.2}", s.state[0], s.state[1]))
            .unwrap_or_default();
        let peak = planned_peak
            .map(|p| format!("{p:.3} deg"))
            .unwrap_or_else(|| "-".into());
        println!(
            "cycle {:3} {:<9} {:<22} it {:3}  peak {:>10}  cycle {:7.2} ms  {}  hop {:6.0} us",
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
}

fn print_summary(args: &Args, stats: &BTreeMap<String, KeyStats>, cycles: u64) {
    if args.json {
        let keys: serde_json::Map<String, serde_json::Value> = stats
            .iter()
            .map(|(k, s)| {
                (k.clone(), json!({ "received": s.received, "lost": s.lost(), "reordered": s.reordered(), "rejected": s.rejected, "hop_us_p50": s.percentile(0.5), "hop_us_p99": s.percentile(0.99) }))
            })
            .collect();
        println!(
            "{}",
            json!({ "summary": { "cycles": cycles, "keys": keys } })
        );
    } else {
        println!("cis-monitor: {cycles} planning cycles");
        for (key, s) in stats {
            let hop = match (s.percentile(0.5), s.percentile(0.99)) {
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

#[cfg(test)]
mod tests {
    use super::*;

    fn header(publisher_id: u32, sequence: u64) -> wire::Header {
        wire::Header {
            version: wire::WIRE_VERSION,
            sequence,
            publisher_id,
            stamp_ns: 0,
        }
    }

    #[test]
    fn lost_and_reordered_are_counted_per_publisher() {
        let mut stats = KeyStats::default();
        // Two publishers interleaved (a restarted planner's old and new
        // streams): each is followed on its own.
        for (id, sequence) in [(1, 1), (2, 1), (1, 2), (2, 2)] {
            stats.record(&header(id, sequence), 0);
        }
        assert_eq!((stats.lost(), stats.reordered()), (0, 0));
        // Publisher 1 skips 3 while 2 goes on; then 1's 3 arrives late.
        for (id, sequence) in [(1, 4), (2, 3), (1, 3)] {
            stats.record(&header(id, sequence), 0);
        }
        assert_eq!((stats.lost(), stats.reordered()), (1, 1));
        assert_eq!(stats.received, 7);
    }
}
