//! The envelope's SVG heat map: one coloured cell per grid point (peak slip
//! of the verified plan, or the infeasible colour), the braking-only
//! boundary over it, a colour bar and a legend.

use std::path::Path;

use anyhow::Context;
use cis_planner::envelope::EnvelopeMap;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

const FONT: &str = "sans-serif";
const INFEASIBLE: RGBColor = RGBColor(90, 90, 90);
const BOUNDARY: RGBColor = RGBColor(0, 0, 0);
const SEED: RGBColor = RGBColor(255, 255, 255);
/// A perceptual ramp (viridis' end points and three stops between).
const RAMP: [(f64, RGBColor); 5] = [
    (0.0, RGBColor(68, 1, 84)),
    (0.25, RGBColor(59, 82, 139)),
    (0.5, RGBColor(33, 145, 140)),
    (0.75, RGBColor(94, 201, 98)),
    (1.0, RGBColor(253, 231, 37)),
];

/// The ramp's colour for `t` in [0, 1].
fn ramp(t: f64) -> RGBColor {
    let t = t.clamp(0.0, 1.0);
    let k = RAMP
        .iter()
        .position(|&(s, _)| s >= t)
        .unwrap_or(RAMP.len() - 1)
        .max(1);
    let ((s0, c0), (s1, c1)) = (RAMP[k - 1], RAMP[k]);
    let w = if s1 > s0 { (t - s0) / (s1 - s0) } else { 0.0 };
    let mix = |a: u8, b: u8| (f64::from(a) + w * (f64::from(b) - f64::from(a))).round() as u8;
    RGBColor(mix(c0.0, c1.0), mix(c0.1, c1.1), mix(c0.2, c1.2))
}

/// What the map shows besides its cells.
pub struct MapView<'a> {
    pub title: &'a str,
    pub distances_m: &'a [f64],
    pub speeds_m_s: &'a [f64],
    /// The braking-only boundary as (distance, speed) points, speed increasing.
    pub boundary: &'a [(f64, f64)],
    /// The colour bar's top, degrees (the verifier's slip limit).
    pub slip_limit_deg: f64,
    /// The seed's point, marked when it lies on the map.
    pub seed: (f64, f64),
}

fn draw_error(path: &Path, e: impl std::fmt::Display) -> anyhow::Error {
    anyhow::anyhow!("cannot draw {}: {e}", path.display())
}

/// Half the spacing of `values` (1 for a single value), for cell edges.
fn half_step(values: &[f64]) -> f64 {
    match values {
        [a, b, ..] => (b - a) / 2.0,
        _ => 1.0,
    }
}

/// Writes the heat map of `map` to `path`.
pub fn heat_map(path: &Path, map: &EnvelopeMap, view: &MapView) -> anyhow::Result<()> {
    let (hx, hy) = (half_step(view.distances_m), half_step(view.speeds_m_s));
    let x0 = view.distances_m.first().copied().unwrap_or(0.0) - hx;
    let x1 = view.distances_m.last().copied().unwrap_or(0.0) + hx;
    let y0 = view.speeds_m_s.first().copied().unwrap_or(0.0) - hy;
    let y1 = view.speeds_m_s.last().copied().unwrap_or(0.0) + hy;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (1000, 620)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| draw_error(path, e))?;
        let (main, bar) = root.split_horizontally(880);
        let mut chart = ChartBuilder::on(&main)
            .caption(view.title, (FONT, 18))
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(55)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(|e| draw_error(path, e))?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc("obstacle distance along the lane, from the CG [m]")
            .y_desc("speed [m/s]")
            .label_style((FONT, 14))
            .draw()
            .map_err(|e| draw_error(path, e))?;
        chart
            .draw_series(map.cells.iter().map(|c| {
                let colour = match c.peak_slip_deg {
                    Some(peak) if c.feasible => ramp(peak / view.slip_limit_deg),
                    _ => INFEASIBLE,
                };
                let (x, y) = (c.distance_m, c.speed_m_s);
                Rectangle::new([(x - hx, y - hy), (x + hx, y + hy)], colour.filled())
            }))
            .map_err(|e| draw_error(path, e))?;
        // Legend swatches only: the cells themselves carry no label.
        chart
            .draw_series(std::iter::empty::<Rectangle<(f64, f64)>>())
            .map_err(|e| draw_error(path, e))?
            .label("no verified plan")
            .legend(|(x, y)| Rectangle::new([(x, y - 6), (x + 20, y + 6)], INFEASIBLE.filled()));
        chart
            .draw_series(LineSeries::new(
                view.boundary.iter().copied(),
                BOUNDARY.stroke_width(3),
            ))
            .map_err(|e| draw_error(path, e))?
            .label("braking-only boundary (to its right braking alone avoids the obstacle)")
            .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], BOUNDARY.stroke_width(3)));
        region_labels(&mut chart, view.boundary, (x1 - x0, y1 - y0))
            .map_err(|e| draw_error(path, e))?;
        let (sx, sy) = view.seed;
        if (x0..=x1).contains(&sx) && (y0..=y1).contains(&sy) {
            chart
                .draw_series(std::iter::once(Cross::new(
                    (sx, sy),
                    8,
                    SEED.stroke_width(3),
                )))
                .map_err(|e| draw_error(path, e))?
                .label(format!("the seed's point ({sx} m, {sy} m/s)"))
                .legend(|(x, y)| Cross::new((x + 10, y), 6, BLACK.stroke_width(2)));
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font((FONT, 13))
            .draw()
            .map_err(|e| draw_error(path, e))?;
        colour_bar(&bar, view.slip_limit_deg).map_err(|e| draw_error(path, e))?;
        root.present().map_err(|e| draw_error(path, e))?;
    }
    std::fs::write(path, svg).with_context(|| format!("cannot write {}", path.display()))
}

/// Names the two sides of the braking boundary at its middle: the
/// boundary rises with speed, so below-right of it braking suffices.
fn region_labels<DB: DrawingBackend>(
    chart: &mut ChartContext<DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    boundary: &[(f64, f64)],
    span: (f64, f64),
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let Some(&(d, v)) = boundary.get(boundary.len() / 2) else {
        return Ok(());
    };
    let (dx, dy) = (0.02 * span.0, 0.04 * span.1);
    let style = |h| {
        TextStyle::from((FONT, 15).into_font())
            .color(&WHITE)
            .pos(Pos::new(h, VPos::Center))
    };
    chart.plotting_area().draw(&Text::new(
        "braking alone avoids it",
        (d + dx, v - dy),
        style(HPos::Left),
    ))?;
    chart.plotting_area().draw(&Text::new(
        "only steering (or nothing)",
        (d - dx, v + dy),
        style(HPos::Right),
    ))
}

/// The peak-slip scale, 0 to the limit.
fn colour_bar<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    limit_deg: f64,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let mut chart = ChartBuilder::on(area)
        .margin_top(45)
        .margin_bottom(60)
        .margin_right(10)
        .y_label_area_size(45)
        .caption("peak slip [deg]", (FONT, 13))
        .build_cartesian_2d(0.0..1.0, 0.0..limit_deg)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .label_style((FONT, 12))
        .draw()?;
    const STRIPS: usize = 64;
    chart.draw_series((0..STRIPS).map(|k| {
        let (lo, hi) = (k as f64 / STRIPS as f64, (k + 1) as f64 / STRIPS as f64);
        Rectangle::new(
            [(0.0, lo * limit_deg), (1.0, hi * limit_deg)],
            ramp((lo + hi) / 2.0).filled(),
        )
    }))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_ramp_runs_from_its_first_to_its_last_stop() {
        assert_eq!(ramp(0.0), RAMP[0].1);
        assert_eq!(ramp(1.0), RAMP[4].1);
        assert_eq!(ramp(2.0), RAMP[4].1);
        assert_eq!(ramp(0.5), RAMP[2].1);
        let mid = ramp(0.125);
        assert_eq!(mid, RGBColor(64, 42, 112));
    }
}
