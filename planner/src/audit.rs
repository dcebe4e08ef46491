//! The per-cycle latency audit: a `tracing` layer that times the spans of
//! each planning cycle (`cycle` with children `take`, `build`, `solve`,
//! `verify`, `publish`) and, when a cycle closes, writes one JSON line with
//! every stage's duration and the cycle's recorded fields; and the report
//! over such a file (p50, p90, p99, max per stage and per hop).

use std::collections::BTreeMap;
use std::io::Write;
use std::sync::{Arc, Mutex};
use std::time::Instant;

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

/// The layer. Each closed cycle becomes one JSON object, written as a line
/// to the sink and kept as the latest record for publication.
pub struct AuditLayer {
    sink: Mutex<Box<dyn Write + Send>>,
    latest: Arc<Mutex<Option<Map<String, Value>>>>,
}

impl AuditLayer {
    /// A layer writing JSON lines to `sink`; the handle yields each closed
    /// cycle's record once.
    pub fn new(sink: Box<dyn Write + Send>) -> (Self, AuditHandle) {
        let latest = Arc::new(Mutex::new(None));
        (
            Self {
                sink: Mutex::new(sink),
                latest: latest.clone(),
            },
            AuditHandle { latest },
        )
    }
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
            if let Ok(mut sink) = self.sink.lock() {
                // A full disk must not stop the planner; the loss shows as a missing line.
                let _ =
                    writeln!(sink, "{}", Value::Object(record.clone())).and_then(|_| sink.flush());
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

/// The quantities the report covers: stage durations and transport hops.
pub const REPORTED: [&str; 9] = [
    "take_ns",
    "build_ns",
    "solve_ns",
    "verify_ns",
    "publish_ns",
    "cycle_ns",
    "state_to_take_ns",
    "state_to_command_ns",
    "command_to_apply_ns",
];

/// Nearest-rank percentile of sorted, non-empty values (the stack's one
/// definition, `cis_core::stats`).
fn rank(sorted: &[f64], q: f64) -> f64 {
    cis_core::stats::nearest_rank(sorted, q).unwrap_or(f64::NAN)
}

/// Reads JSON lines (one per cycle) and summarises them.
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
    let mut last_side: Option<String> = None;
    for line in text.lines().filter(|l| !l.trim().is_empty()) {
        let Ok(Value::Object(record)) = serde_json::from_str::<Value>(line) else {
            summary.malformed_lines += 1;
            continue;
        };
        summary.cycles += 1;
        if record.get("deadline_met") == Some(&Value::Bool(false)) {
            summary.deadline_misses += 1;
        }
        if let Some(kind) = record.get("kind").and_then(Value::as_str) {
            *summary.kinds.entry(kind.to_owned()).or_default() += 1;
        }
        if let Some(decision) = record.get("decision").and_then(Value::as_str) {
            let side = record.get("side").and_then(Value::as_str);
            let name = match side {
                Some(side) => format!("{decision} {side}"),
                None => decision.to_owned(),
            };
            *summary.decisions.entry(name).or_default() += 1;
            if ["none_feasible", "no_input"].contains(&decision) {
                summary.flagged_cycles += 1;
            }
            if decision == "steer" {
                let side = side.map(str::to_owned);
                if last_side.is_some() && last_side != side {
                    summary.side_switches += 1;
                }
                last_side = side;
            }
        }
        for key in REPORTED {
            if let Some(ns) = record.get(key).and_then(Value::as_f64) {
                values
                    .entry(key.trim_end_matches("_ns").to_owned())
                    .or_default()
                    .push(ns * 1e-6);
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
    summary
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
            let decisions: Vec<String> = self
                .decisions
                .iter()
                .map(|(k, n)| format!("{k} {n}"))
                .collect();
            writeln!(
                f,
                "decisions: {}; side switches {}; flagged cycles {}",
                decisions.join(", "),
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
    use tracing_subscriber::layer::SubscriberExt;

    #[derive(Clone, Default)]
    struct Buffer(Arc<Mutex<Vec<u8>>>);

    impl Write for Buffer {
        fn write(&mut self, data: &[u8]) -> std::io::Result<usize> {
            self.0.lock().unwrap().extend_from_slice(data);
            Ok(data.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn one_line_per_cycle_with_every_stage() {
        let buffer = Buffer::default();
        let (layer, handle) = AuditLayer::new(Box::new(buffer.clone()));
        let subscriber = tracing_subscriber::registry().with(layer);
        tracing::subscriber::with_default(subscriber, || {
            for cycle in 0..3u64 {
                let span = tracing::info_span!("cycle", cycle, kind = tracing::field::Empty);
                let _entered = span.enter();
                for stage in ["take", "build", "solve", "verify", "publish"] {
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
            }
        });
        let text = String::from_utf8(buffer.0.lock().unwrap().clone()).unwrap();
        assert_eq!(text.lines().count(), 3);
        for (i, line) in text.lines().enumerate() {
            let v: Value = serde_json::from_str(line).unwrap();
            assert_eq!(v["cycle"], i as u64);
            assert_eq!(v["kind"], "plan");
            assert_eq!(v["iterations"], 12);
            for stage in STAGES {
                assert!(
                    v[format!("{stage}_ns")].as_u64().unwrap() >= 50_000,
                    "{stage} in {line}"
                );
            }
            assert!(v["cycle_ns"].as_u64().unwrap() >= 250_000);
        }
        assert!(handle.take().is_some());
        assert!(handle.take().is_none());
        let summary = summarise(&text);
        assert_eq!(summary.cycles, 3);
        assert_eq!(summary.stages_ms["solve"].count, 3);
        assert_eq!(summary.kinds["plan"], 3);
    }

    #[test]
    fn report_counts_misses_and_bad_lines() {
        let text = "{\"deadline_met\":false,\"cycle_ns\":2000000}\nnot json\n{\"deadline_met\":true,\"cycle_ns\":1000000}\n";
        let summary = summarise(text);
        assert_eq!(
            (
                summary.cycles,
                summary.deadline_misses,
                summary.malformed_lines
            ),
            (2, 1, 1)
        );
        assert_eq!(summary.stages_ms["cycle"].max, 2.0);
        assert_eq!(summary.stages_ms["cycle"].p50, 1.0);
    }

    #[test]
    fn report_counts_decisions_and_side_switches() {
        let lines = [
            r#"{"decision":"cruise","kind":"cruise"}"#,
            r#"{"decision":"steer","side":"outside","kind":"plan"}"#,
            r#"{"decision":"steer","side":"outside","kind":"shifted"}"#,
            r#"{"decision":"none_feasible","side":"inside","kind":"recovery"}"#,
            r#"{"decision":"steer","side":"inside","kind":"plan"}"#,
        ];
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
