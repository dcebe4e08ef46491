//! The campaign's summary: success rates per criterion (with 95 % Wilson
//! intervals), peak-slip percentiles, the worst runs, and the success rate
//! binned against friction and actuator lag.

use std::fmt::Write as _;

use serde::Serialize;

use super::RunRecord;

/// A count out of the runs, with its rate and 95 % Wilson score interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Rate {
    pub count: usize,
    pub runs: usize,
    pub rate: f64,
    pub low: f64,
    pub high: f64,
}

impl Rate {
    pub fn new(count: usize, runs: usize) -> Self {
        if runs == 0 {
            return Self {
                count,
                runs,
                rate: f64::NAN,
                low: f64::NAN,
                high: f64::NAN,
            };
        }
        let (n, p, z) = (runs as f64, count as f64 / runs as f64, 1.96f64);
        let centre = (p + z * z / (2.0 * n)) / (1.0 + z * z / n);
        let half = z / (1.0 + z * z / n) * (p * (1.0 - p) / n + z * z / (4.0 * n * n)).sqrt();
        Self {
            count,
            runs,
            rate: p,
            low: (centre - half).max(0.0),
            high: (centre + half).min(1.0),
        }
    }
}

impl std::fmt::Display for Rate {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.runs == 0 {
            return f.write_str("0/0 (no runs)");
        }
        write!(
            f,
            "{}/{} ({:.1} %, 95 % CI {:.1}-{:.1} %)",
            self.count,
            self.runs,
            100.0 * self.rate,
            100.0 * self.low,
            100.0 * self.high
        )
    }
}

/// Percentiles of one figure over the runs (nearest rank).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Percentiles {
    /// How many values the percentiles are over.
    pub count: usize,
    pub p50: f64,
    pub p90: f64,
    pub p99: f64,
    pub max: f64,
}

impl Percentiles {
    pub fn of(values: impl Iterator<Item = f64>) -> Self {
        let v = cis_core::stats::sorted(values.collect());
        let at = |q: f64| cis_core::stats::nearest_rank(&v, q).unwrap_or(f64::NAN);
        Self {
            count: v.len(),
            p50: at(0.5),
            p90: at(0.9),
            p99: at(0.99),
            max: at(1.0),
        }
    }
}

/// Success rate in one bin of a plant parameter.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Bin {
    pub lo: f64,
    pub hi: f64,
    pub passed: Rate,
}

#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    pub runs: usize,
    pub passed: Rate,
    pub cg_inside_tube: Rate,
    pub body_on_road: Rate,
    pub body_clear_of_obstacle: Rate,
    pub no_spin: Rate,
    pub slip_within_limit: Rate,
    /// Runs that needed the fallback at least once.
    pub with_fallback: Rate,
    pub peak_slip_deg: Percentiles,
    pub worst_cg_outside_m: Percentiles,
    pub min_body_road_clearance_m: f64,
    pub min_body_obstacle_clearance_m: f64,
    pub commands_plan: u64,
    pub commands_shifted: u64,
    pub commands_fallback: u64,
    pub commands_recovery: u64,
    pub brake_requests: u64,
    /// Solver iterations per cycle, pooled over the runs, by warm or cold start.
    pub warm_iterations: Percentiles,
    pub cold_iterations: Percentiles,
    /// Indices of the worst runs, worst first (see [`severity_order`]).
    pub worst: Vec<u64>,
    pub by_mu: Vec<Bin>,
    pub by_lag_ms: Vec<Bin>,
    /// With other vehicles: runs whose body never touched one, and the
    /// smallest clearance.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub body_clear_of_traffic: Option<Rate>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub min_body_traffic_clearance_m: Option<f64>,
    /// With a scenario file: the decisions pooled over the runs.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub decisions: Option<PooledDecisions>,
}

/// The runs' decisions, pooled.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct PooledDecisions {
    /// Cycles per decision and side, over every run.
    pub cycles: std::collections::BTreeMap<String, u64>,
    /// Runs per decision and side (a run counts once for each it made).
    pub runs: std::collections::BTreeMap<String, u64>,
    pub side_switches: u64,
    /// Runs that switched sides at least once.
    pub runs_with_switch: u64,
    pub none_feasible_cycles: u64,
}

impl PooledDecisions {
    fn of(records: &[RunRecord]) -> Option<Self> {
        let mut pooled: Option<Self> = None;
        for d in records.iter().filter_map(|r| r.decisions.as_ref()) {
            let p = pooled.get_or_insert_with(Self::default);
            for (name, n) in &d.tally.decisions {
                *p.cycles.entry(name.clone()).or_default() += n;
                *p.runs.entry(name.clone()).or_default() += 1;
            }
            p.side_switches += d.tally.side_switches;
            p.runs_with_switch += u64::from(d.tally.side_switches > 0);
            p.none_feasible_cycles += d.tally.none_feasible;
        }
        pooled
    }

    fn markdown(&self) -> String {
        let list = crate::audit::counts_line;
        format!(
            "Decisions: cycles {}; runs {}; side switches {} (in {} runs); none_feasible cycles {}.",
            list(&self.cycles),
            list(&self.runs),
            self.side_switches,
            self.runs_with_switch,
            self.none_feasible_cycles
        )
    }
}

/// Worst first: failed runs before passed ones, then by the CG's distance
/// outside the tube, then by the smaller body clearance, then by peak slip.
pub fn severity_order(a: &RunRecord, b: &RunRecord) -> std::cmp::Ordering {
    let body = |r: &RunRecord| {
        r.metrics
            .body_road_clearance_m
            .min(r.metrics.body_obstacle_clearance_m)
            .min(r.metrics.body_traffic_clearance_m.unwrap_or(f64::INFINITY))
    };
    a.passed
        .cmp(&b.passed)
        .then(
            b.metrics
                .worst_cg_outside_m
                .total_cmp(&a.metrics.worst_cg_outside_m),
        )
        .then(body(a).total_cmp(&body(b)))
        .then(
            b.metrics
                .peak_slip_deg()
                .total_cmp(&a.metrics.peak_slip_deg()),
        )
        .then(a.index.cmp(&b.index))
}

/// Bins of the pass rate against `value`, `bins` equal bins over `[lo, hi]`
/// (empty when the range is a point: the parameter did not vary).
fn binned(
    records: &[RunRecord],
    (lo, hi): (f64, f64),
    bins: usize,
    value: impl Fn(&RunRecord) -> f64,
) -> Vec<Bin> {
    if hi.partial_cmp(&lo) != Some(std::cmp::Ordering::Greater) || bins == 0 {
        return Vec::new();
    }
    let width = (hi - lo) / bins as f64;
    (0..bins)
        .map(|k| {
            let (b_lo, b_hi) = (lo + k as f64 * width, lo + (k + 1) as f64 * width);
            let inside: Vec<&RunRecord> = records
                .iter()
                .filter(|r| {
                    let v = value(r);
                    v >= b_lo && (v < b_hi || (k + 1 == bins && v <= hi))
                })
                .collect();
            let passed = inside.iter().filter(|r| r.passed).count();
            Bin {
                lo: b_lo,
                hi: b_hi,
                passed: Rate::new(passed, inside.len()),
            }
        })
        .collect()
}

/// Bins used for the plots and tables.
pub const MU_BINS: usize = 8;
pub const LAG_BINS: usize = 5;

impl Summary {
    /// `mu_range` and `lag_range_s`: the distribution's ranges (the bins' span).
    pub fn of(records: &[RunRecord], mu_range: (f64, f64), lag_range_s: (f64, f64)) -> Self {
        let n = records.len();
        let count =
            |f: &dyn Fn(&RunRecord) -> bool| Rate::new(records.iter().filter(|r| f(r)).count(), n);
        let mut sorted: Vec<&RunRecord> = records.iter().collect();
        sorted.sort_by(|a, b| severity_order(a, b));
        let total = |f: &dyn Fn(&RunRecord) -> u64| records.iter().map(f).sum::<u64>();
        Self {
            runs: n,
            passed: count(&|r| r.passed),
            cg_inside_tube: count(&|r| r.criteria.cg_inside_tube),
            body_on_road: count(&|r| r.criteria.body_on_road),
            body_clear_of_obstacle: count(&|r| r.criteria.body_clear_of_obstacle),
            no_spin: count(&|r| r.criteria.no_spin),
            slip_within_limit: count(&|r| r.criteria.slip_within_limit),
            with_fallback: count(&|r| r.metrics.commands.fallback > 0),
            peak_slip_deg: Percentiles::of(records.iter().map(|r| r.metrics.peak_slip_deg())),
            worst_cg_outside_m: Percentiles::of(
                records.iter().map(|r| r.metrics.worst_cg_outside_m),
            ),
            min_body_road_clearance_m: records
                .iter()
                .map(|r| r.metrics.body_road_clearance_m)
                .fold(f64::INFINITY, f64::min),
            min_body_obstacle_clearance_m: records
                .iter()
                .map(|r| r.metrics.body_obstacle_clearance_m)
                .fold(f64::INFINITY, f64::min),
            commands_plan: total(&|r| r.metrics.commands.plan),
            commands_shifted: total(&|r| r.metrics.commands.shifted),
            commands_fallback: total(&|r| r.metrics.commands.fallback),
            commands_recovery: total(&|r| r.metrics.commands.recovery),
            brake_requests: total(&|r| r.metrics.commands.brake_requests),
            warm_iterations: Percentiles::of(
                records
                    .iter()
                    .flat_map(|r| r.iterations.warm.iter().map(|&n| f64::from(n))),
            ),
            cold_iterations: Percentiles::of(
                records
                    .iter()
                    .flat_map(|r| r.iterations.cold.iter().map(|&n| f64::from(n))),
            ),
            worst: sorted.iter().take(5).map(|r| r.index).collect(),
            by_mu: binned(records, mu_range, MU_BINS, |r| r.plant.friction_mu),
            by_lag_ms: binned(
                records,
                (lag_range_s.0 * 1e3, lag_range_s.1 * 1e3),
                LAG_BINS,
                |r| r.plant.lag_s * 1e3,
            ),
            body_clear_of_traffic: records
                .iter()
                .any(|r| r.criteria.body_clear_of_traffic.is_some())
                .then(|| count(&|r| r.criteria.body_clear_of_traffic != Some(false))),
            min_body_traffic_clearance_m: records
                .iter()
                .filter_map(|r| r.metrics.body_traffic_clearance_m)
                .reduce(f64::min),
            decisions: PooledDecisions::of(records),
        }
    }

    /// The summary as Markdown (also what the CLI prints).
    pub fn markdown(&self, records: &[RunRecord], heading: &str) -> String {
        let mut out = String::new();
        let _ = writeln!(out, "# {heading}\n");
        let _ = writeln!(out, "| criterion | runs meeting it |\n|---|---|");
        let pass = match self.body_clear_of_traffic {
            Some(_) => "**pass** (all five below)",
            None => "**pass** (all four below)",
        };
        let mut rows = vec![
            (pass, self.passed),
            ("CG inside the squeezed tube (1 cm)", self.cg_inside_tube),
            ("body inside the painted road", self.body_on_road),
            ("body off the obstacle", self.body_clear_of_obstacle),
        ];
        if let Some(rate) = self.body_clear_of_traffic {
            rows.push(("body off the other vehicles", rate));
        }
        rows.extend([
            ("no spin", self.no_spin),
            ("peak slip <= 8 deg (reported only)", self.slip_within_limit),
            ("needed the fallback (reported only)", self.with_fallback),
        ]);
        for (name, rate) in rows {
            let _ = writeln!(out, "| {name} | {rate} |");
        }
        let (s, c) = (&self.peak_slip_deg, &self.worst_cg_outside_m);
        let _ = writeln!(
            out,
            "\n| figure | p50 | p90 | p99 | max |\n|---|---|---|---|---|\n| peak slip, deg | {:.3} | {:.3} | {:.3} | {:.3} |\n| worst CG distance outside the tube, m | {:.4} | {:.4} | {:.4} | {:.4} |",
            s.p50, s.p90, s.p99, s.max, c.p50, c.p90, c.p99, c.max
        );
        for (name, p) in [
            ("solver iterations, warm cycles", &self.warm_iterations),
            ("solver iterations, cold cycles", &self.cold_iterations),
        ] {
            let _ = writeln!(
                out,
                "| {name} ({}) | {:.0} | {:.0} | {:.0} | {:.0} |",
                p.count, p.p50, p.p90, p.p99, p.max
            );
        }
        let _ = writeln!(
            out,
            "\nSmallest body clearance: road edges {:.3} m, obstacle {:.3} m (negative = overlap).\nCommands: {} plan, {} shifted, {} fallback, {} recovery; {} brake requests.",
            self.min_body_road_clearance_m,
            self.min_body_obstacle_clearance_m,
            self.commands_plan,
            self.commands_shifted,
            self.commands_fallback,
            self.commands_recovery,
            self.brake_requests
        );
        if let Some(c) = self.min_body_traffic_clearance_m {
            let _ = writeln!(
                out,
                "Smallest body clearance to the other vehicles: {c:.3} m."
            );
        }
        if let Some(d) = &self.decisions {
            let _ = writeln!(out, "{}", d.markdown());
        }
        for (title, bins, unit) in [
            ("friction mu", &self.by_mu, ""),
            ("actuator lag", &self.by_lag_ms, " ms"),
        ] {
            if bins.is_empty() {
                continue;
            }
            let _ = writeln!(out, "\n| {title} | pass |\n|---|---|");
            for bin in bins.iter() {
                let _ = writeln!(
                    out,
                    "| {:.3}-{:.3}{unit} | {} |",
                    bin.lo, bin.hi, bin.passed
                );
            }
        }
        let _ = writeln!(
            out,
            "\n## Worst runs\n\n| run | verdict | mu | lag, ms | peak slip, deg | CG outside, m | body-road, m | body-obstacle, m | spin | plan/shifted/fallback/recovery |\n|---|---|---|---|---|---|---|---|---|---|"
        );
        for &index in &self.worst {
            let Some(r) = records.iter().find(|r| r.index == index) else {
                continue;
            };
            let m = &r.metrics;
            let _ = writeln!(
                out,
                "| {} | {} | {:.3} | {:.1} | {:.3} | {:.4} | {:.3} | {:.3} | {} | {}/{}/{}/{} |",
                r.index,
                if r.passed { "pass" } else { "FAIL" },
                r.plant.friction_mu,
                r.plant.lag_s * 1e3,
                m.peak_slip_deg(),
                m.worst_cg_outside_m,
                m.body_road_clearance_m,
                m.body_obstacle_clearance_m,
                if m.spin { "yes" } else { "no" },
                m.commands.plan,
                m.commands.shifted,
                m.commands.fallback,
                m.commands.recovery
            );
        }
        let failures: Vec<&RunRecord> = records.iter().filter(|r| !r.passed).collect();
        if !failures.is_empty() {
            let _ = writeln!(out, "\n## Replay the failures\n");
            for r in failures {
                let _ = writeln!(out, "    {}", r.replay);
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wilson_interval_brackets_the_rate() {
        let all = Rate::new(1000, 1000);
        assert_eq!(all.rate, 1.0);
        assert!(
            all.low > 0.995 && all.low < 0.9965 && all.high == 1.0,
            "{all:?}"
        );
        let half = Rate::new(50, 100);
        assert!((half.low - 0.4038).abs() < 1e-3 && (half.high - 0.5962).abs() < 1e-3);
    }

    #[test]
    fn percentiles_are_nearest_rank() {
        let p = Percentiles::of((1..=100).map(f64::from));
        assert_eq!((p.p50, p.p90, p.p99, p.max), (50.0, 90.0, 99.0, 100.0));
        assert!(Percentiles::of(std::iter::empty()).p50.is_nan());
    }
}
