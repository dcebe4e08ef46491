//! Cost of the per-cycle latency audit: the six spans of a planning cycle
//! with the audit layer, the cycle's `AuditRecord` built from its fields and
//! written as a JSON line (as the planner does), against the same spans
//! with no subscriber. Reports the median and p99 per cycle, in microseconds.

use std::time::Instant;

use cis_core::wire::{AuditRecord, CommandKind, Header, PlanStatus, WIRE_VERSION};
use cis_planner::audit::{write_line, AuditLayer};
use serde_json::{Map, Value};
use tracing::field::Empty;
use tracing_subscriber::layer::SubscriberExt;

const CYCLES: usize = 20_000;

fn one_cycle(cycle: u64) {
    let span = tracing::info_span!(
        "cycle",
        cycle,
        state_sequence = cycle * 10,
        kind = Empty,
        status = Empty,
        deadline_ns = 80_000_000u64,
        deadline_met = Empty,
        state_to_take_ns = 40_000u64,
        state_to_command_ns = Empty,
        command_to_apply_ns = 150_000u64,
        dropped_stale_sequences = 0u64,
        rejected_messages = 0u64,
    );
    let entered = span.enter();
    drop(tracing::info_span!("take").entered());
    drop(tracing::info_span!("build").entered());
    let solve = tracing::info_span!(
        "solve",
        iterations = Empty,
        status = Empty,
        warm_started = true
    )
    .entered();
    solve.record("iterations", 12u64);
    solve.record("status", "converged");
    drop(solve);
    drop(tracing::info_span!("verify", feasible = true).entered());
    drop(tracing::info_span!("publish").entered());
    span.record("kind", "plan");
    span.record("status", "converged");
    span.record("deadline_met", true);
    span.record("state_to_command_ns", 60_000_000u64);
    drop(entered);
}

/// The record the planner builds from a closed cycle's fields.
fn record_of(fields: &Map<String, Value>) -> AuditRecord {
    let ns = |key: &str| fields.get(key).and_then(Value::as_u64);
    AuditRecord {
        header: Header {
            version: WIRE_VERSION,
            sequence: ns("cycle").unwrap_or(0),
            publisher_id: 1,
            stamp_ns: 0,
        },
        cycle: ns("cycle").unwrap_or(0),
        state_sequence: ns("state_sequence").unwrap_or(0),
        kind: CommandKind::Plan,
        solve_status: PlanStatus::Converged,
        iterations: ns("iterations").unwrap_or(0) as u32,
        warm_started: fields.get("warm_started").and_then(Value::as_bool),
        feasible: fields.get("feasible").and_then(Value::as_bool),
        take_ns: ns("take_ns"),
        build_ns: ns("build_ns"),
        solve_ns: ns("solve_ns"),
        verify_ns: ns("verify_ns"),
        publish_ns: ns("publish_ns"),
        cycle_ns: ns("cycle_ns").unwrap_or(0),
        state_to_take_ns: ns("state_to_take_ns").unwrap_or(0),
        state_to_command_ns: ns("state_to_command_ns").unwrap_or(0),
        deadline_ns: ns("deadline_ns"),
        deadline_met: true,
        dropped_stale_sequences: 0,
        rejected_messages: 0,
        command_to_apply_ns: ns("command_to_apply_ns"),
        decision: cis_core::wire::DecisionRecord::cruise(),
        planned_ahead: 0,
        model_mu_front: 0.8,
        model_mu_rear: 0.8,
        model_yaw_inertia_kg_m2: 2500.0,
        model_actuator_lag_ms: 0.0,
    }
}

/// Each cycle's time, with `after` (the audit's own work) inside it.
fn time_cycles(mut after: impl FnMut()) -> Vec<f64> {
    (0..CYCLES as u64)
        .map(|cycle| {
            let started = Instant::now();
            one_cycle(cycle);
            after();
            started.elapsed().as_secs_f64() * 1e6
        })
        .collect()
}

fn report(name: &str, mut us: Vec<f64>) -> f64 {
    us.sort_by(f64::total_cmp);
    let at = |q: f64| us[((us.len() as f64 - 1.0) * q).round() as usize];
    println!(
        "{name:<36} median {:>7.2} us  p99 {:>7.2} us",
        at(0.5),
        at(0.99)
    );
    at(0.5)
}

fn main() {
    let bare = report("spans, no subscriber", time_cycles(|| {}));
    let path = std::env::temp_dir().join(format!("cis-audit-bench-{}.jsonl", std::process::id()));
    let file = std::fs::File::create(&path).expect("audit file");
    let mut file = std::io::BufWriter::new(file);
    let (layer, handle) = AuditLayer::new();
    let audited =
        tracing::subscriber::with_default(tracing_subscriber::registry().with(layer), || {
            let times = time_cycles(|| {
                let fields = handle.take().expect("the closed cycle");
                write_line(&mut file, &record_of(&fields)).expect("audit line");
            });
            report("spans + audit layer + record + JSON line", times)
        });
    drop(file);
    let lines = std::fs::read_to_string(&path)
        .map(|t| t.lines().count())
        .unwrap_or(0);
    std::fs::remove_file(&path).ok();
    assert_eq!(lines, CYCLES, "one line per cycle");
    let overhead = audited - bare;
    println!("audit overhead per cycle: {overhead:.2} us = {:.4}% of a 100 ms cycle, {:.3}% of a 5 ms one", overhead / 1e3, overhead / 50.0);
}
