//! The per-cycle latency audit: a `tracing` layer that times the spans of
//! each planning cycle (`cycle` with children `take`, `build`, `solve`,
//! `verify`, `publish`) and, when a cycle closes, hands over every stage's
//! duration and the cycle's recorded fields; the audit file's line, which
//! is the JSON form of the wire's [`AuditRecord`] (one type on the bus, on
//! Zenoh and in the file); and the report over such a file (p50, p90, p99,
//! max per stage and per hop).

use std::collections::BTreeMap;
use std::io::Write;
use std::sync::{Arc, Mutex};
use std::time::Instant;

use cis_core::wire::AuditRecord;

use serde_json::{Map, Value};
use tracing::field::{Field, Visit};
use tracing::span::{Attributes, Id, Record};
use tracing::Subscriber;
use tracing_subscriber::layer::Context;
use tracing_subscriber::registry::LookupSpan;
use tracing_subscriber::Layer;

/// Name of the span that delimits one planning cycle.
pub const CYCLE_SPAN: &str = "cycle";
/// Stage spans inside a cycle, in order.
pub const STAGES: [&str; 5] = ["take", "build", "solve", "verify", "publish"];

/// Data kept on each span while it is open.
struct Timing {
    opened: Instant,
    fields: Map<String, Value>,
    /// For a cycle span: the durations of its stages, ns.
    stages: BTreeMap<String, u64>,
}

struct FieldVisitor<'a>(&'a mut Map<String, Value>);

impl Visit for FieldVisitor<'_> {
    fn record_f64(&mut self, field: &Field, value: f64) {
        self.0.insert(field.name().into(), Value::from(value));
    }
    fn record_i64(&mut self, field: &Field, value: i64) {
        self.0.insert(field.name().into(), Value::from(value));
    }
    fn record_u64(&mut self, field: &Field, value: u64) {
        self.0.insert(field.name().into(), Value::from(value));
    }
    fn record_bool(&mut self, field: &Field, value: bool) {
        self.0.insert(field.name().into(), Value::from(value));
    }
    fn record_str(&mut self, field: &Field, value: &str) {
        self.0.insert(field.name().into(), Value::from(value));
    }
    fn record_debug(&mut self, field: &Field, value: &dyn std::fmt::Debug) {
        self.0
            .insert(field.name().into(), Value::from(format!("{value:?}")));
    }
}

/// The layer. Each closed cycle becomes one map of its fields, its
/// `cycle_ns` and each stage's `<stage>_ns` (null if the stage did not
/// run), kept as the latest for the planner to publish and write.
pub struct AuditLayer {
    latest: Arc<Mutex<Option<Map<String, Value>>>>,
}

impl AuditLayer {
    /// The layer; the handle yields each closed cycle's fields once.
    pub fn new() -> (Self, AuditHandle) {
        let latest = Arc::new(Mutex::new(None));
        (
            Self {
                latest: latest.clone(),
            },
            AuditHandle { latest },
        )
    }
}

/// Writes `record` as one line of the audit file and flushes it, so that
/// readers of a running planner's file see every finished cycle.
pub fn write_line(sink: &mut dyn Write, record: &AuditRecord) -> std::io::Result<()> {
    serde_json::to_writer(&mut *sink, record)?;
    sink.write_all(b"\n")?;
    sink.flush()
}

/// Takes the latest closed cycle's record.
#[derive(Clone)]
pub struct AuditHandle {
    latest: Arc<Mutex<Option<Map<String, Value>>>>,
}

impl AuditHandle {
    pub fn take(&self) -> Option<Map<String, Value>> {
        self.latest.lock().ok()?.take()
    }
}

impl<S: Subscriber + for<'a> LookupSpan<'a>> Layer<S> for AuditLayer {
    fn on_new_span(&self, attrs: &Attributes<'_>, id: &Id, ctx: Context<'_, S>) {
        let Some(span) = ctx.span(id) else { return };
        let name = span.name();
        if name != CYCLE_SPAN && !STAGES.contains(&name) {
            return;
        }
        let mut fields = Map::new();
        attrs.record(&mut FieldVisitor(&mut fields));
        span.extensions_mut().insert(Timing {
            opened: Instant::now(),
            fields,
            stages: BTreeMap::new(),
        });
    }

    fn on_record(&self, id: &Id, values: &Record<'_>, ctx: Context<'_, S>) {
        let Some(span) = ctx.span(id) else { return };
        let mut extensions = span.extensions_mut();
        if let Some(timing) = extensions.get_mut::<Timing>() {
            values.record(&mut FieldVisitor(&mut timing.fields));
        }
    }

    fn on_close(&self, id: Id, ctx: Context<'_, S>) {
        let Some(span) = ctx.span(&id) else { return };
        let Some(timing) = span.extensions_mut().remove::<Timing>() else {
            return;
        };
        let elapsed_ns = timing.opened.elapsed().as_nanos() as u64;
        if span.name() == CYCLE_SPAN {
            let mut record = timing.fields;
            record.insert("cycle_ns".into(), Value::from(elapsed_ns));
            for stage in STAGES {
                let ns = timing.stages.get(stage).copied();
                record.insert(
                    format!("{stage}_ns"),
                    ns.map(Value::from).unwrap_or(Value::Null),
                );
            }
            if let Ok(mut latest) = self.latest.lock() {
                *latest = Some(record);
            }
            return;
        }
        // A stage: add its time (and fields) to the enclosing cycle.
        let mut parent = span.parent();
        while let Some(ancestor) = parent {
            if ancestor.name() == CYCLE_SPAN {
                if let Some(cycle) = ancestor.extensions_mut().get_mut::<Timing>() {
                    *cycle.stages.entry(span.name().to_owned()).or_default() += elapsed_ns;
                    for (key, value) in timing.fields {
                        cycle.fields.insert(key, value);
                    }
                }
                return;
            }
            parent = ancestor.parent();
        }
    }
}

/// Percentiles of one audited quantity.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Percentiles {
    pub count: usize,
    pub p50: f64,
    pub p90: f64,
    pub p99: f64,
    pub max: f64,
}

/// Summary of an audit file.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct AuditSummary {
    pub cycles: usize,
    pub deadline_misses: usize,
    pub malformed_lines: usize,
    /// Per stage and per hop, milliseconds.
    pub stages_ms: BTreeMap<String, Percentiles>,
    /// Cycles per decision (`steer` with its side: `steer outside`).
    pub decisions: BTreeMap<String, u64>,
    /// Changes of the steered side between steering cycles.
    pub side_switches: u64,
    /// Cycles decided `none_feasible` or without fresh input (flagged).
    pub flagged_cycles: u64,
    pub kinds: BTreeMap<String, usize>,
}

/// The quantities the report covers, by name: stage durations and
/// transport hops of one record, ns (`None`: the cycle did not have it).
fn reported(record: &AuditRecord) -> [(&'static str, Option<u64>); 9] {
    [
        ("take", record.take_ns),
        ("build", record.build_ns),
        ("solve", record.solve_ns),
        ("verify", record.verify_ns),
        ("publish", record.publish_ns),
        ("cycle", Some(record.cycle_ns)),
        ("state_to_take", Some(record.state_to_take_ns)),
        ("state_to_command", Some(record.state_to_command_ns)),
        ("command_to_apply", record.command_to_apply_ns),
    ]
}

/// Nearest-rank percentile of sorted, non-empty values (the stack's one
/// definition, `cis_core::stats`).
fn rank(sorted: &[f64], q: f64) -> f64 {
    cis_core::stats::nearest_rank(sorted, q).unwrap_or(f64::NAN)
}

/// Reads JSON lines (one [`AuditRecord`] per cycle) and summarises them; a
/// line that is not a record counts as malformed.
pub fn summarise(text: &str) -> AuditSummary {
    let mut values: BTreeMap<String, Vec<f64>> = BTreeMap::new();
    let mut summary = AuditSummary {
        cycles: 0,
        deadline_misses: 0,
        malformed_lines: 0,
        stages_ms: BTreeMap::new(),
        kinds: BTreeMap::new(),
        decisions: BTreeMap::new(),
        side_switches: 0,
        flagged_cycles: 0,
    };
    let mut tally = DecisionTally::default();
    for line in text.lines().filter(|l| !l.trim().is_empty()) {
        let Ok(record) = serde_json::from_str::<AuditRecord>(line) else {
            summary.malformed_lines += 1;
            continue;
        };
        summary.cycles += 1;
        if !record.deadline_met {
            summary.deadline_misses += 1;
        }
        let kind = serde_json::to_value(record.kind)
            .ok()
            .and_then(|v| v.as_str().map(str::to_owned))
            .unwrap_or_default();
        *summary.kinds.entry(kind).or_default() += 1;
        tally.add(&record.decision);
        for (key, ns) in reported(&record) {
            if let Some(ns) = ns {
                values
                    .entry(key.to_owned())
                    .or_default()
                    .push(ns as f64 * 1e-6);
            }
        }
    }
    for (key, mut list) in values {
        list.sort_by(f64::total_cmp);
        let p = Percentiles {
            count: list.len(),
            p50: rank(&list, 0.5),
            p90: rank(&list, 0.9),
            p99: rank(&list, 0.99),
            max: *list.last().expect("non-empty"),
        };
        summary.stages_ms.insert(key, p);
    }
    summary.decisions = tally.decisions;
    summary.side_switches = tally.side_switches;
    summary.flagged_cycles = tally.flagged_cycles;
    summary
}

/// `steer inside 30, steer outside 2`: counts by name.
pub fn counts_line(counts: &BTreeMap<String, u64>) -> String {
    counts
        .iter()
        .map(|(k, n)| format!("{k} {n}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Cycles per decision, side switches and flagged cycles: `cis audit`
/// and each campaign run count them alike.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct DecisionTally {
    /// Cycles per decision (`steer` with its side: `steer outside`).
    pub decisions: BTreeMap<String, u64>,
    /// Changes of the steered side between steering cycles.
    pub side_switches: u64,
    /// Cycles decided `none_feasible`.
    pub none_feasible: u64,
    /// Cycles decided `none_feasible` or without fresh input (flagged).
    pub flagged_cycles: u64,
    #[serde(skip)]
    last_steered: Option<String>,
}

impl DecisionTally {
    /// Counts one cycle's decision.
    pub fn add(&mut self, decision: &cis_core::wire::DecisionRecord) {
        let name_of = |value: serde_json::Result<serde_json::Value>| {
            value
                .ok()
                .and_then(|v| v.as_str().map(str::to_owned))
                .unwrap_or_default()
        };
        let kind_name = name_of(serde_json::to_value(decision.decision));
        let side = decision.side.map(|s| name_of(serde_json::to_value(s)));
        let name = match &side {
            Some(side) => format!("{kind_name} {side}"),
            None => kind_name.clone(),
        };
        *self.decisions.entry(name).or_default() += 1;
        if kind_name == "none_feasible" {
            self.none_feasible += 1;
        }
        if ["none_feasible", "no_input"].contains(&kind_name.as_str()) {
            self.flagged_cycles += 1;
        }
        if kind_name == "steer" {
            if self.last_steered.is_some() && self.last_steered != side {
                self.side_switches += 1;
            }
            self.last_steered = side;
        }
    }

    /// `steer inside 30, none_feasible 2; side switches 0`.
    pub fn line(&self) -> String {
        format!(
            "{}; side switches {}",
            counts_line(&self.decisions),
            self.side_switches
        )
    }
}

impl std::fmt::Display for AuditSummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "audit: {} cycles, {} deadline misses, {} malformed lines",
            self.cycles, self.deadline_misses, self.malformed_lines
        )?;
        let kinds: Vec<String> = self.kinds.iter().map(|(k, n)| format!("{k} {n}")).collect();
        writeln!(f, "commands: {}", kinds.join(", "))?;
        if !self.decisions.is_empty() {
            writeln!(
                f,
                "decisions: {}; side switches {}; flagged cycles {}",
                counts_line(&self.decisions),
                self.side_switches,
                self.flagged_cycles
            )?;
        }
        writeln!(
            f,
            "{:<18} {:>6} {:>10} {:>10} {:>10} {:>10}",
            "stage/hop [ms]", "n", "p50", "p90", "p99", "max"
        )?;
        for (key, p) in &self.stages_ms {
            writeln!(
                f,
                "{key:<18} {:>6} {:>10.3} {:>10.3} {:>10.3} {:>10.3}",
                p.count, p.p50, p.p90, p.p99, p.max
            )?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cis_core::wire::{CommandKind, Header, PlanStatus, WIRE_VERSION};
    use tracing_subscriber::layer::SubscriberExt;

    #[test]
    fn each_cycle_yields_every_stage_and_null_for_one_it_skipped() {
        let (layer, handle) = AuditLayer::new();
        let subscriber = tracing_subscriber::registry().with(layer);
        let mut records = Vec::new();
        tracing::subscriber::with_default(subscriber, || {
            for cycle in 0..3u64 {
                let span = tracing::info_span!("cycle", cycle, kind = tracing::field::Empty);
                let entered = span.enter();
                for stage in STAGES {
                    // The last cycle plans nothing: no build, solve, verify.
                    if cycle == 2 && ["build", "solve", "verify"].contains(&stage) {
                        continue;
                    }
                    let _s = match stage {
                        "take" => tracing::info_span!("take"),
                        "build" => tracing::info_span!("build"),
                        "solve" => tracing::info_span!("solve", iterations = 12u64),
                        "verify" => tracing::info_span!("verify"),
                        _ => tracing::info_span!("publish"),
                    }
                    .entered();
                    std::thread::sleep(std::time::Duration::from_micros(50));
                }
                span.record("kind", "plan");
                drop(entered);
                drop(span);
                records.push(handle.take().expect("the closed cycle's record"));
            }
        });
        assert!(handle.take().is_none(), "each record is taken once");
        for (i, v) in records.iter().enumerate() {
            assert_eq!(v["cycle"], i as u64);
            assert_eq!(v["kind"], "plan");
            for stage in STAGES {
                let ns = &v[&format!("{stage}_ns")];
                if i == 2 && ["build", "solve", "verify"].contains(&stage) {
                    assert!(ns.is_null(), "{stage} skipped: {ns}");
                } else {
                    assert!(ns.as_u64().unwrap() >= 50_000, "{stage} in {v:?}");
                }
            }
            assert!(v["cycle_ns"].as_u64().unwrap() >= 100_000);
        }
        assert_eq!(records[0]["iterations"], 12);
    }

    fn record(cycle: u64, deadline_met: bool, solve_ns: Option<u64>) -> AuditRecord {
        AuditRecord {
            header: Header {
                version: WIRE_VERSION,
                sequence: cycle,
                publisher_id: 1,
                stamp_ns: 0,
            },
            cycle,
            state_sequence: cycle * 10,
            kind: if solve_ns.is_some() {
                CommandKind::Plan
            } else {
                CommandKind::Fallback
            },
            solve_status: PlanStatus::Converged,
            iterations: 6,
            warm_started: solve_ns.map(|_| cycle > 0),
            feasible: solve_ns.map(|_| true),
            take_ns: Some(1_000),
            build_ns: solve_ns.map(|_| 1_000),
            solve_ns,
            verify_ns: solve_ns.map(|_| 1_000),
            publish_ns: Some(1_000),
            cycle_ns: (cycle + 1) * 1_000_000,
            state_to_take_ns: 1_000,
            state_to_command_ns: 2_000,
            deadline_ns: None,
            deadline_met,
            dropped_stale_sequences: 0,
            rejected_messages: 0,
            command_to_apply_ns: None,
            decision: cis_core::wire::DecisionRecord::cruise(),
            planned_ahead: 0,
            model_mu_front: 0.8,
            model_mu_rear: 0.8,
            model_yaw_inertia_kg_m2: 2500.0,
            model_actuator_lag_ms: 0.0,
        }
    }

    #[test]
    fn report_counts_misses_bad_lines_and_skips_null_stages() {
        let mut file = Vec::new();
        write_line(&mut file, &record(1, false, None)).unwrap();
        file.extend_from_slice(b"not json\n{\"cycle\": 3}\n");
        write_line(&mut file, &record(0, true, Some(5_000_000))).unwrap();
        let text = String::from_utf8(file).unwrap();
        let summary = summarise(&text);
        assert_eq!(
            (
                summary.cycles,
                summary.deadline_misses,
                summary.malformed_lines
            ),
            (2, 1, 2)
        );
        assert_eq!(summary.stages_ms["cycle"].max, 2.0);
        assert_eq!(summary.stages_ms["cycle"].p50, 1.0);
        assert_eq!(summary.stages_ms["solve"].count, 1, "the null one skipped");
        assert_eq!(summary.kinds["fallback"], 1);
        assert_eq!(summary.kinds["plan"], 1);
    }

    #[test]
    fn an_audit_line_is_the_wire_records_json() {
        let mut line = Vec::new();
        let original = record(4, true, Some(3));
        write_line(&mut line, &original).unwrap();
        assert_eq!(line.last(), Some(&b'\n'));
        let parsed: AuditRecord = serde_json::from_slice(&line).unwrap();
        assert_eq!(parsed, original);
        let value: Value = serde_json::from_slice(&line).unwrap();
        assert!(value["command_to_apply_ns"].is_null());
        assert_eq!(value["solve_status"], "converged");
    }

    #[test]
    fn report_counts_decisions_and_side_switches() {
        use cis_core::wire::{CandidateSide as Side, DecisionKind as D};
        let mut text = Vec::new();
        for (cycle, (decision, side, kind)) in [
            (D::Cruise, None, CommandKind::Cruise),
            (D::Steer, Some(Side::Outside), CommandKind::Plan),
            (D::Steer, Some(Side::Outside), CommandKind::Shifted),
            (D::NoneFeasible, Some(Side::Inside), CommandKind::Recovery),
            (D::Steer, Some(Side::Inside), CommandKind::Plan),
        ]
        .into_iter()
        .enumerate()
        {
            let mut line = record(cycle as u64, true, Some(1_000));
            line.kind = kind;
            line.decision.decision = decision;
            line.decision.side = side;
            write_line(&mut text, &line).unwrap();
        }
        let lines = [String::from_utf8(text).unwrap()];
        let summary = summarise(&lines.join("\n"));
        assert_eq!(summary.decisions["steer outside"], 2);
        assert_eq!(summary.decisions["steer inside"], 1);
        assert_eq!(summary.decisions["none_feasible inside"], 1);
        assert_eq!((summary.side_switches, summary.flagged_cycles), (1, 1));
        let text = summary.to_string();
        assert!(
            text.contains("decisions: cruise 1, none_feasible inside 1, steer inside 1, steer outside 2; side switches 1; flagged cycles 1"),
            "{text}"
        );
    }
}
