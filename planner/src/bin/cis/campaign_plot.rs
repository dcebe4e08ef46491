//! The campaign's SVG plots: success rate against friction and against
//! actuator lag (binned, with 95 % Wilson intervals), a histogram of the
//! peak slip, and the worst runs' CG paths over the tube.

use std::path::Path;

use anyhow::Context;
use cis_core::road::Scenario;
use cis_planner::campaign::summary::{Bin, Summary};
use cis_planner::campaign::RunRecord;
use plotters::prelude::*;

const FONT: &str = "sans-serif";
const BAR: RGBColor = RGBColor(31, 119, 180);
const TUBE: RGBColor = RGBColor(0, 150, 136);
const LANE: RGBColor = RGBColor(120, 120, 120);
const OBSTACLE: RGBColor = RGBColor(30, 80, 200);
const RUNS: [RGBColor; 5] = [
    RGBColor(214, 39, 40),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(23, 190, 207),
];

/// The road cut to the stretch a trajectory covers (the published tube
/// runs 300 m past the obstacle; plotting all of it hides the manoeuvre).
pub struct RoadView {
    pub lane_lines: Vec<Vec<[f64; 2]>>,
    pub tube_left: Vec<[f64; 2]>,
    pub tube_right: Vec<[f64; 2]>,
}

impl RoadView {
    pub fn around(scenario: &Scenario, path: &[[f64; 2]]) -> Self {
        let (lo, hi) = path
            .iter()
            .map(|p| p[0])
            .filter(|x| x.is_finite())
            .fold((0.0f64, 0.0f64), |(lo, hi), x| (lo.min(x), hi.max(x)));
        let keep = |pts: &[[f64; 2]]| -> Vec<[f64; 2]> {
            pts.iter()
                .copied()
                .filter(|p| p[0] >= lo - 10.0 && p[0] <= hi + 10.0)
                .collect()
        };
        Self {
            lane_lines: scenario.lane_lines.iter().map(|l| keep(l)).collect(),
            tube_left: keep(&scenario.tube.left),
            tube_right: keep(&scenario.tube.right),
        }
    }
}

fn draw_error(path: &Path, e: impl std::fmt::Display) -> anyhow::Error {
    anyhow::anyhow!("cannot draw {}: {e}", path.display())
}

/// Writes the four plots into `out`.
pub fn write_all(
    out: &Path,
    summary: &Summary,
    records: &[RunRecord],
    scenario: &Scenario,
    worst: &[(String, &[[f64; 2]])],
) -> anyhow::Result<()> {
    rate_plot(
        &out.join("success_vs_mu.svg"),
        "Pass rate against the plant's friction (planner assumes 0.8)",
        "friction coefficient mu",
        &summary.by_mu,
    )?;
    rate_plot(
        &out.join("success_vs_lag.svg"),
        "Pass rate against the steering actuator's lag (unknown to the planner)",
        "actuator lag [ms]",
        &summary.by_lag_ms,
    )?;
    let slips: Vec<f64> = records.iter().map(|r| r.peak_slip_deg).collect();
    histogram(&out.join("peak_slip_histogram.svg"), &slips)?;
    worst_runs(&out.join("worst_runs.svg"), scenario, worst)
}

fn write_svg(path: &Path, svg: String) -> anyhow::Result<()> {
    std::fs::write(path, svg).with_context(|| format!("cannot write {}", path.display()))
}

/// Pass rate per bin, a point at the bin's centre with its interval; a
/// parameter that did not vary gives a note instead of bins.
fn rate_plot(path: &Path, title: &str, x_label: &str, bins: &[Bin]) -> anyhow::Result<()> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (900, 500)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| draw_error(path, e))?;
        let (lo, hi) = match (bins.first(), bins.last()) {
            (Some(first), Some(last)) => (first.lo, last.hi),
            _ => (0.0, 1.0),
        };
        let mut chart = ChartBuilder::on(&root)
            .caption(title, (FONT, 20))
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(60)
            .build_cartesian_2d(lo..hi, 0.0..105.0)
            .map_err(|e| draw_error(path, e))?;
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc("runs passing [%]")
            .label_style((FONT, 14))
            .draw()
            .map_err(|e| draw_error(path, e))?;
        if bins.is_empty() {
            chart
                .draw_series(std::iter::once(Text::new(
                    "the parameter does not vary in this distribution",
                    (lo + 0.1 * (hi - lo), 50.0),
                    (FONT, 18),
                )))
                .map_err(|e| draw_error(path, e))?;
        }
        for bin in bins.iter().filter(|b| b.passed.runs > 0) {
            let x = (bin.lo + bin.hi) / 2.0;
            let rate = &bin.passed;
            let bar = [(x, 100.0 * rate.low), (x, 100.0 * rate.high)];
            chart
                .draw_series(std::iter::once(PathElement::new(bar, BAR.stroke_width(2))))
                .map_err(|e| draw_error(path, e))?;
            chart
                .draw_series(std::iter::once(Circle::new(
                    (x, 100.0 * rate.rate),
                    5,
                    BAR.filled(),
                )))
                .map_err(|e| draw_error(path, e))?;
            chart
                .draw_series(std::iter::once(Text::new(
                    format!("{}/{}", rate.count, rate.runs),
                    (x, 100.0 * rate.low - 4.0),
                    (FONT, 12),
                )))
                .map_err(|e| draw_error(path, e))?;
        }
        root.present().map_err(|e| draw_error(path, e))?;
    }
    write_svg(path, svg)
}

/// Histogram of the runs' peak slip, 0.25 deg bins.
fn histogram(path: &Path, slips: &[f64]) -> anyhow::Result<()> {
    const WIDTH_DEG: f64 = 0.25;
    let finite: Vec<f64> = slips.iter().copied().filter(|s| s.is_finite()).collect();
    let top = finite.iter().copied().fold(8.0f64, f64::max);
    let bins = (top / WIDTH_DEG).ceil() as usize + 1;
    let mut counts = vec![0usize; bins];
    for s in &finite {
        counts[((s / WIDTH_DEG) as usize).min(bins - 1)] += 1;
    }
    let tallest = counts.iter().copied().max().unwrap_or(0).max(1);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (900, 500)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| draw_error(path, e))?;
        let caption = format!(
            "Peak tire slip of {} runs ({} not finite)",
            slips.len(),
            slips.len() - finite.len()
        );
        let mut chart = ChartBuilder::on(&root)
            .caption(caption, (FONT, 20))
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..bins as f64 * WIDTH_DEG, 0.0..tallest as f64 * 1.1)
            .map_err(|e| draw_error(path, e))?;
        chart
            .configure_mesh()
            .x_desc("peak |slip|, front or rear [deg]")
            .y_desc("runs")
            .label_style((FONT, 14))
            .draw()
            .map_err(|e| draw_error(path, e))?;
        chart
            .draw_series(counts.iter().enumerate().map(|(k, &n)| {
                let x = k as f64 * WIDTH_DEG;
                Rectangle::new([(x, 0.0), (x + WIDTH_DEG * 0.9, n as f64)], BAR.filled())
            }))
            .map_err(|e| draw_error(path, e))?;
        chart
            .draw_series(std::iter::once(PathElement::new(
                [(8.0, 0.0), (8.0, tallest as f64 * 1.1)],
                RED.stroke_width(2),
            )))
            .map_err(|e| draw_error(path, e))?
            .label("slip limit 8 deg")
            .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], RED.stroke_width(2)));
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.9))
            .border_style(BLACK)
            .label_font((FONT, 14))
            .draw()
            .map_err(|e| draw_error(path, e))?;
        root.present().map_err(|e| draw_error(path, e))?;
    }
    write_svg(path, svg)
}

/// The worst runs' CG paths over the tube, lane lines and obstacle.
fn worst_runs(
    path: &Path,
    scenario: &Scenario,
    runs: &[(String, &[[f64; 2]])],
) -> anyhow::Result<()> {
    let all: Vec<[f64; 2]> = runs.iter().flat_map(|(_, p)| p.iter().copied()).collect();
    let view = RoadView::around(scenario, &all);
    let points = view
        .tube_left
        .iter()
        .chain(&view.tube_right)
        .chain(scenario.obstacle.iter())
        .chain(all.iter())
        .filter(|p| p[0].is_finite() && p[1].is_finite());
    let (x0, x1, y0, y1) = points.fold(
        (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ),
        |(x0, x1, y0, y1), p| (x0.min(p[0]), x1.max(p[0]), y0.min(p[1]), y1.max(p[1])),
    );
    let (x0, x1, y0, y1) = if x0 < x1 && y0 < y1 {
        (x0 - 2.0, x1 + 2.0, y0 - 1.0, y1 + 1.0)
    } else {
        (0.0, 1.0, 0.0, 1.0)
    };
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (1000, 520)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| draw_error(path, e))?;
        let mut chart = ChartBuilder::on(&root)
            .caption(
                "The worst runs' CG paths over the squeezed tube (vertical scale exaggerated)",
                (FONT, 20),
            )
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(60)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(|e| draw_error(path, e))?;
        chart
            .configure_mesh()
            .x_desc("x [m]")
            .y_desc("y [m]")
            .label_style((FONT, 14))
            .draw()
            .map_err(|e| draw_error(path, e))?;
        let pt = |p: &[f64; 2]| (p[0], p[1]);
        let band: Vec<(f64, f64)> = view
            .tube_left
            .iter()
            .chain(view.tube_right.iter().rev())
            .map(pt)
            .collect();
        chart
            .draw_series(std::iter::once(Polygon::new(band, TUBE.mix(0.2).filled())))
            .map_err(|e| draw_error(path, e))?
            .label("squeezed tube")
            .legend(|(x, y)| Rectangle::new([(x, y - 5), (x + 20, y + 5)], TUBE.mix(0.3).filled()));
        for line in &view.lane_lines {
            chart
                .draw_series(std::iter::once(PathElement::new(
                    line.iter().map(pt).collect::<Vec<_>>(),
                    LANE.stroke_width(1),
                )))
                .map_err(|e| draw_error(path, e))?;
        }
        chart
            .draw_series(std::iter::once(Polygon::new(
                scenario.obstacle.iter().map(pt).collect::<Vec<_>>(),
                OBSTACLE.filled(),
            )))
            .map_err(|e| draw_error(path, e))?
            .label("obstacle")
            .legend(|(x, y)| Rectangle::new([(x, y - 5), (x + 20, y + 5)], OBSTACLE.filled()));
        for (k, (label, run)) in runs.iter().enumerate() {
            let color = RUNS[k % RUNS.len()];
            let finite: Vec<(f64, f64)> = run
                .iter()
                .filter(|p| p[0].is_finite() && p[1].is_finite())
                .map(pt)
                .collect();
            chart
                .draw_series(std::iter::once(PathElement::new(
                    finite,
                    color.stroke_width(2),
                )))
                .map_err(|e| draw_error(path, e))?
                .label(label.as_str())
                .legend(move |(x, y)| {
                    PathElement::new([(x, y), (x + 20, y)], color.stroke_width(2))
                });
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .background_style(WHITE.mix(0.9))
            .border_style(BLACK)
            .label_font((FONT, 13))
            .draw()
            .map_err(|e| draw_error(path, e))?;
        root.present().map_err(|e| draw_error(path, e))?;
    }
    write_svg(path, svg)
}
