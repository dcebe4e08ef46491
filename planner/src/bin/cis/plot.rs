//! SVG rendering of one collision-imminent steering manoeuvre.
//!
//! Three stacked panels, in the spirit of Figs. 2 and 4 of the seed paper:
//! 1. the road in the x–y plane (drivable tube as a filled band, painted lane
//!    lines, obstacle, planned and optionally actual trajectory), with an
//!    exaggerated vertical scale so that a lane change on a gentle curve is
//!    visible;
//! 2. front/rear tyre slip angles against time, with the slip limit;
//! 3. front/rear steering angles against time.
//!
//! Text is emitted as SVG `<text>` elements by the plotters SVG backend; no
//! font file or font library is needed to produce the file (plotters falls
//! back to a crude built-in text-size estimate for layout).

use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::element::ComposedElement;
use plotters::prelude::*;

/// Everything the plot shows. Points are [x_m, y_m] in the global frame.
pub struct PlotData<'a> {
    /// Figure title, drawn above the top panel.
    pub title: &'a str,
    /// Painted lane lines (dashed grey in the plot).
    pub lane_lines: &'a [Vec<[f64; 2]>],
    /// Left boundary of the drivable tube (the band is filled between the two).
    pub tube_left: &'a [[f64; 2]],
    /// Right boundary of the drivable tube.
    pub tube_right: &'a [[f64; 2]],
    /// Obstacle footprint polygon (filled blue).
    pub obstacle: &'a [[f64; 2]; 4],
    /// The planned trajectory (solid line).
    pub planned: &'a [TrajectoryPoint],
    /// Optional second trajectory (closed-loop actual), dashed.
    pub actual: Option<&'a [TrajectoryPoint]>,
    /// Tyre slip limit [deg], drawn as dashed red lines at ± the limit.
    pub slip_limit_deg: f64,
}

/// One sample of a trajectory.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrajectoryPoint {
    pub t_s: f64,
    pub x_m: f64,
    pub y_m: f64,
    pub alpha_f_deg: f64,
    pub alpha_r_deg: f64,
    pub delta_f_deg: f64,
    pub delta_r_deg: f64,
}

/// Failure to produce the SVG file.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// The SVG document was built but could not be written.
    #[error("cannot write plot {}: {cause}", .path.display())]
    Io {
        path: PathBuf,
        cause: std::io::Error,
    },
    /// plotters reported an error while building the SVG document.
    #[error("cannot draw plot {}: {message}", .path.display())]
    Draw { path: PathBuf, message: String },
}

const WIDTH: u32 = 1000;
const HEIGHT: u32 = 1100;
const ROAD_PANEL_H: u32 = 470;
const SLIP_PANEL_H: u32 = 300;

const FONT: &str = "sans-serif";
const CAPTION_SIZE: f64 = 20.0;
const LABEL_SIZE: f64 = 15.0;
const DESC_SIZE: f64 = 16.0;
const LEGEND_SIZE: f64 = 14.0;

const TEAL: RGBColor = RGBColor(0, 150, 136);
const TEAL_DARK: RGBColor = RGBColor(0, 105, 92);
const LANE_GREY: RGBColor = RGBColor(120, 120, 120);
const OBSTACLE_BLUE: RGBColor = RGBColor(30, 80, 200);
const PLANNED: RGBColor = RGBColor(20, 20, 20);
const ACTUAL: RGBColor = RGBColor(230, 110, 0);
const FRONT: RGBColor = RGBColor(31, 119, 180);
const REAR: RGBColor = RGBColor(44, 160, 44);
const LIMIT_RED: RGBColor = RGBColor(214, 39, 40);
const GRID: RGBColor = RGBColor(225, 225, 225);

type Pt = (f64, f64);
/// Pixel coordinate (plotters-backend `BackendCoord`, not re-exported by plotters).
type BackendCoord = (i32, i32);
type DrawResult<DB> = Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

/// Render `data` as an SVG file of about 1000x1100 px at `path`.
pub fn render_svg(path: &Path, data: &PlotData<'_>) -> Result<(), PlotError> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (WIDTH, HEIGHT)).into_drawing_area();
        draw_figure(&root, data)
            .and_then(|()| root.present())
            .map_err(|e| PlotError::Draw {
                path: path.to_path_buf(),
                message: e.to_string(),
            })?;
    }
    std::fs::write(path, svg).map_err(|cause| PlotError::Io {
        path: path.to_path_buf(),
        cause,
    })
}

fn draw_figure<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    data: &PlotData<'_>,
) -> DrawResult<DB> {
    root.fill(&WHITE)?;
    let body = root.titled(data.title, (FONT, 24.0).into_font().color(&BLACK))?;
    let (road, rest) = body.split_vertically(ROAD_PANEL_H);
    let (slip, steer) = rest.split_vertically(SLIP_PANEL_H);
    draw_road(&road, data)?;
    draw_slip(&slip, data)?;
    draw_steer(&steer, data)?;
    Ok(())
}

// ---------------------------------------------------------------------------
// Top panel: road

fn draw_road<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    data: &PlotData<'_>,
) -> DrawResult<DB> {
    let to_pt = |p: &[f64; 2]| (p[0], p[1]);
    let tube_l: Vec<Pt> = finite(data.tube_left.iter().map(to_pt));
    let tube_r: Vec<Pt> = finite(data.tube_right.iter().map(to_pt));
    let obstacle: Vec<Pt> = finite(data.obstacle.iter().map(to_pt));
    let planned: Vec<Pt> = finite(data.planned.iter().map(|p| (p.x_m, p.y_m)));
    let actual: Option<Vec<Pt>> = data
        .actual
        .map(|a| finite(a.iter().map(|p| (p.x_m, p.y_m))));

    // Ranges fitted to tube, obstacle and trajectories (lane lines are clipped).
    let mut fitted: Vec<Pt> = Vec::new();
    fitted.extend(&tube_l);
    fitted.extend(&tube_r);
    fitted.extend(&obstacle);
    fitted.extend(&planned);
    if let Some(a) = &actual {
        fitted.extend(a);
    }
    let (x_range, y_range) = if fitted.is_empty() {
        // Nothing to fit: fall back to the lane lines, then to a unit box.
        let lanes: Vec<Pt> = finite(data.lane_lines.iter().flatten().map(to_pt));
        (
            padded_range(lanes.iter().map(|p| p.0), 0.02),
            padded_range(lanes.iter().map(|p| p.1), 0.06),
        )
    } else {
        (
            padded_range(fitted.iter().map(|p| p.0), 0.02),
            padded_range(fitted.iter().map(|p| p.1), 0.06),
        )
    };

    let mut chart = ChartBuilder::on(area)
        .caption(
            "Road, drivable tube and trajectories",
            (FONT, CAPTION_SIZE).into_font(),
        )
        .margin_top(4)
        .margin_left(10)
        .margin_right(25)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d(x_range.0..x_range.1, y_range.0..y_range.1)?;

    let (w_px, h_px) = chart.plotting_area().dim_in_pixel();
    let px_per_m_x = f64::from(w_px) / (x_range.1 - x_range.0);
    let px_per_m_y = f64::from(h_px) / (y_range.1 - y_range.0);
    let exaggeration = px_per_m_y / px_per_m_x;
    let y_desc = if exaggeration > 1.05 {
        format!("y [m] (vertical scale exaggerated ×{exaggeration:.1})")
    } else {
        "y [m] (vertical scale exaggerated)".to_string()
    };

    let x_fmt = tick_formatter(x_range);
    let y_fmt = tick_formatter(y_range);
    chart
        .configure_mesh()
        .x_label_formatter(&x_fmt)
        .y_label_formatter(&y_fmt)
        .x_desc("x [m]")
        .y_desc(y_desc)
        .x_labels(12)
        .y_labels(8)
        .label_style((FONT, LABEL_SIZE))
        .axis_desc_style((FONT, DESC_SIZE))
        .bold_line_style(GRID)
        .light_line_style(TRANSPARENT)
        .draw()?;

    // Drivable tube: filled band (left boundary + reversed right boundary).
    if tube_l.len() >= 2 && tube_r.len() >= 2 {
        let band: Vec<Pt> = tube_l.iter().chain(tube_r.iter().rev()).copied().collect();
        chart
            .draw_series(std::iter::once(Polygon::new(band, TEAL.mix(0.22).filled())))?
            .label("drivable tube")
            .legend(|(x, y)| {
                Rectangle::new([(x, y - 6), (x + 22, y + 6)], TEAL.mix(0.35).filled())
            });
    }
    for boundary in [&tube_l, &tube_r] {
        if boundary.len() >= 2 {
            chart.draw_series(LineSeries::new(
                boundary.iter().copied(),
                TEAL_DARK.mix(0.8).stroke_width(1),
            ))?;
        }
    }

    // Lane lines, clipped to the plotted window.
    let window = (x_range, y_range);
    let mut lane_labelled = false;
    for line in data.lane_lines {
        let pts = finite(line.iter().map(to_pt));
        for run in clip_polyline(&pts, window) {
            let series =
                chart.draw_series(DashedLineSeries::new(run, 10, 7, LANE_GREY.stroke_width(1)))?;
            if !lane_labelled {
                lane_labelled = true;
                series
                    .label("lane lines")
                    .legend(dashed_legend(LANE_GREY, 1));
            }
        }
    }

    // Obstacle footprint.
    if obstacle.len() >= 3 {
        chart
            .draw_series(std::iter::once(Polygon::new(
                obstacle.clone(),
                OBSTACLE_BLUE.mix(0.85).filled(),
            )))?
            .label("obstacle")
            .legend(|(x, y)| {
                Rectangle::new([(x + 3, y - 6), (x + 19, y + 6)], OBSTACLE_BLUE.filled())
            });
        let mut outline = obstacle.clone();
        outline.push(obstacle[0]);
        chart.draw_series(LineSeries::new(outline, OBSTACLE_BLUE.stroke_width(1)))?;
    }

    // Trajectories.
    if let Some(a) = &actual {
        if a.len() >= 2 {
            chart
                .draw_series(DashedLineSeries::new(
                    a.iter().copied(),
                    9,
                    5,
                    ACTUAL.stroke_width(3),
                ))?
                .label("actual (closed loop)")
                .legend(dashed_legend(ACTUAL, 3));
        }
    }
    if !planned.is_empty() {
        chart
            .draw_series(LineSeries::new(
                planned.iter().copied(),
                PLANNED.stroke_width(2),
            ))?
            .label("planned")
            .legend(solid_legend(PLANNED, 2));
        chart.draw_series(std::iter::once(Circle::new(
            planned[0],
            4,
            PLANNED.filled(),
        )))?;
    }

    let mut occupancy = fitted;
    occupancy.extend(finite(data.lane_lines.iter().flatten().map(to_pt)));
    chart
        .configure_series_labels()
        .position(emptiest_corner(&occupancy, window))
        .margin(8)
        .legend_area_size(30)
        .label_font((FONT, LEGEND_SIZE))
        .background_style(WHITE.mix(0.88))
        .border_style(RGBColor(160, 160, 160))
        .draw()?;
    Ok(())
}

// ---------------------------------------------------------------------------
// Time panels

/// One curve of a time panel.
struct Curve {
    label: String,
    color: RGBColor,
    dashed: bool,
    pts: Vec<Pt>,
}

fn time_curves(
    data: &PlotData<'_>,
    front: fn(&TrajectoryPoint) -> f64,
    rear: fn(&TrajectoryPoint) -> f64,
    front_name: &str,
    rear_name: &str,
) -> Vec<Curve> {
    let mut curves = Vec::new();
    let mut push = |traj: &[TrajectoryPoint], suffix: &str, dashed: bool| {
        for (name, color, f) in [(front_name, FRONT, front), (rear_name, REAR, rear)] {
            curves.push(Curve {
                label: format!("{name}{suffix}"),
                color,
                dashed,
                pts: finite(traj.iter().map(|p| (p.t_s, f(p)))),
            });
        }
    };
    let suffix = if data.actual.is_some() {
        " (planned)"
    } else {
        ""
    };
    push(data.planned, suffix, false);
    if let Some(a) = data.actual {
        push(a, " (actual)", true);
    }
    curves
}

fn peak_abs(pts: &[Pt]) -> f64 {
    pts.iter().map(|p| p.1.abs()).fold(0.0, f64::max)
}

fn draw_slip<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    data: &PlotData<'_>,
) -> DrawResult<DB> {
    let curves = time_curves(
        data,
        |p| p.alpha_f_deg,
        |p| p.alpha_r_deg,
        "alpha_f",
        "alpha_r",
    );
    let peak_of = |dashed: bool| {
        curves
            .iter()
            .filter(|c| c.dashed == dashed)
            .map(|c| peak_abs(&c.pts))
            .fold(0.0, f64::max)
    };
    let peak_planned = peak_of(false);
    let peak_all = peak_planned.max(peak_of(true));
    let half = (1.2 * peak_all).max(1.0);
    let limit = data.slip_limit_deg.abs();
    let limit_shown = limit.is_finite() && limit > 0.0 && limit <= half;

    let mut caption = format!("Tyre slip angles: peak |alpha| = {peak_planned:.2}°");
    if data.actual.is_some() {
        caption.push_str(&format!(" planned, {:.2}° actual", peak_of(true)));
    }
    if limit.is_finite() {
        caption.push_str(&format!(
            "  (limit ±{}°{})",
            fmt_num(limit),
            if limit_shown { "" } else { ", off scale" }
        ));
    }
    let limit_line = limit_shown.then_some(limit);
    draw_time_panel(
        area,
        &caption,
        "alpha [deg]",
        data,
        curves,
        half,
        limit_line,
    )
}

fn draw_steer<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    data: &PlotData<'_>,
) -> DrawResult<DB> {
    let curves = time_curves(
        data,
        |p| p.delta_f_deg,
        |p| p.delta_r_deg,
        "delta_f",
        "delta_r",
    );
    let peak = curves.iter().map(|c| peak_abs(&c.pts)).fold(0.0, f64::max);
    let half = (1.2 * peak).max(1.0);
    let front_peak = curves
        .iter()
        .filter(|c| !c.dashed)
        .take(1)
        .map(|c| peak_abs(&c.pts))
        .fold(0.0, f64::max);
    let rear_peak = curves
        .iter()
        .filter(|c| !c.dashed)
        .skip(1)
        .take(1)
        .map(|c| peak_abs(&c.pts))
        .fold(0.0, f64::max);
    let caption =
        format!("Steering angles: peak |delta_f| = {front_peak:.2}°, |delta_r| = {rear_peak:.2}°");
    draw_time_panel(area, &caption, "delta [deg]", data, curves, half, None)
}

fn draw_time_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    caption: &str,
    y_desc: &str,
    data: &PlotData<'_>,
    curves: Vec<Curve>,
    half: f64,
    limit: Option<f64>,
) -> DrawResult<DB> {
    let times = data
        .planned
        .iter()
        .chain(data.actual.unwrap_or(&[]))
        .map(|p| p.t_s);
    let t_range = padded_range(times, 0.0);
    let window = (t_range, (-half, half));

    let mut chart = ChartBuilder::on(area)
        .caption(caption, (FONT, CAPTION_SIZE).into_font())
        .margin_top(6)
        .margin_left(10)
        .margin_right(25)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d(t_range.0..t_range.1, -half..half)?;
    let x_fmt = tick_formatter(t_range);
    let y_fmt = tick_formatter((-half, half));
    chart
        .configure_mesh()
        .x_label_formatter(&x_fmt)
        .y_label_formatter(&y_fmt)
        .x_desc("t [s]")
        .y_desc(y_desc)
        .x_labels(12)
        .y_labels(7)
        .label_style((FONT, LABEL_SIZE))
        .axis_desc_style((FONT, DESC_SIZE))
        .bold_line_style(GRID)
        .light_line_style(TRANSPARENT)
        .draw()?;

    // Zero line.
    chart.draw_series(LineSeries::new(
        [(t_range.0, 0.0), (t_range.1, 0.0)],
        RGBColor(150, 150, 150).stroke_width(1),
    ))?;

    if let Some(l) = limit {
        for (i, y) in [l, -l].into_iter().enumerate() {
            let series = chart.draw_series(DashedLineSeries::new(
                [(t_range.0, y), (t_range.1, y)],
                10,
                6,
                LIMIT_RED.stroke_width(2),
            ))?;
            if i == 0 {
                series
                    .label(format!("limit ±{}°", fmt_num(l)))
                    .legend(dashed_legend(LIMIT_RED, 2));
            }
        }
    }

    let mut occupancy: Vec<Pt> = Vec::new();
    for c in curves {
        if c.pts.len() < 2 {
            continue;
        }
        occupancy.extend(&c.pts);
        if c.dashed {
            chart
                .draw_series(DashedLineSeries::new(
                    c.pts,
                    8,
                    5,
                    c.color.mix(0.85).stroke_width(2),
                ))?
                .label(c.label)
                .legend(dashed_legend(c.color, 2));
        } else {
            chart
                .draw_series(LineSeries::new(c.pts, c.color.stroke_width(2)))?
                .label(c.label)
                .legend(solid_legend(c.color, 2));
        }
    }

    chart
        .configure_series_labels()
        .position(emptiest_corner(&occupancy, window))
        .margin(6)
        .legend_area_size(30)
        .label_font((FONT, LEGEND_SIZE))
        .background_style(WHITE.mix(0.88))
        .border_style(RGBColor(160, 160, 160))
        .draw()?;
    Ok(())
}

// ---------------------------------------------------------------------------
// Helpers

fn solid_legend(color: RGBColor, width: u32) -> impl Fn(BackendCoord) -> PathElement<BackendCoord> {
    move |(x, y)| PathElement::new(vec![(x, y), (x + 22, y)], color.stroke_width(width))
}

fn dashed_legend<DB: DrawingBackend>(
    color: RGBColor,
    width: u32,
) -> impl Fn(BackendCoord) -> DashedLegend<DB> {
    move |(x, y)| {
        EmptyElement::at((x, y))
            + PathElement::new(vec![(0, 0), (8, 0)], color.stroke_width(width))
            + PathElement::new(vec![(14, 0), (22, 0)], color.stroke_width(width))
    }
}

/// Two short dashes, drawn relative to the legend anchor.
type DashedLegend<DB> =
    ComposedElement<BackendCoord, DB, PathElement<BackendCoord>, PathElement<BackendCoord>>;

/// Tick label formatter with a number of decimals suited to the axis span.
fn tick_formatter((lo, hi): (f64, f64)) -> impl Fn(&f64) -> String {
    let span = hi - lo;
    let decimals = if span >= 20.0 {
        0
    } else if span >= 2.0 {
        1
    } else {
        2
    };
    move |v: &f64| {
        // Avoid "-0".
        let v = if v.abs() < 1e-12 { 0.0 } else { *v };
        format!("{v:.decimals$}")
    }
}

/// Format a number without a trailing ".0" for integers.
fn fmt_num(v: f64) -> String {
    if (v - v.round()).abs() < 1e-9 {
        format!("{v:.0}")
    } else {
        format!("{v:.2}")
    }
}

fn finite(it: impl Iterator<Item = Pt>) -> Vec<Pt> {
    it.filter(|p| p.0.is_finite() && p.1.is_finite()).collect()
}

/// Min..max of the finite values, padded by `frac` of the span on each side;
/// never empty or degenerate.
fn padded_range(values: impl Iterator<Item = f64>, frac: f64) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
    if lo > hi {
        return (0.0, 1.0);
    }
    let span = hi - lo;
    if span < 1e-9 {
        let pad = (lo.abs() * 0.05).max(0.5);
        return (lo - pad, hi + pad);
    }
    (lo - frac * span, hi + frac * span)
}

type Window = ((f64, f64), (f64, f64));

/// Pieces of `pts` inside the rectangle `window` (Liang–Barsky per segment).
fn clip_polyline(pts: &[Pt], ((x0, x1), (y0, y1)): Window) -> Vec<Vec<Pt>> {
    let mut runs: Vec<Vec<Pt>> = Vec::new();
    let mut current: Vec<Pt> = Vec::new();
    for seg in pts.windows(2) {
        let (a, b) = (seg[0], seg[1]);
        let (dx, dy) = (b.0 - a.0, b.1 - a.1);
        let (mut t0, mut t1) = (0.0_f64, 1.0_f64);
        let mut inside = true;
        for (p, q) in [
            (-dx, a.0 - x0),
            (dx, x1 - a.0),
            (-dy, a.1 - y0),
            (dy, y1 - a.1),
        ] {
            if p == 0.0 {
                if q < 0.0 {
                    inside = false;
                    break;
                }
            } else {
                let r = q / p;
                if p < 0.0 {
                    t0 = t0.max(r);
                } else {
                    t1 = t1.min(r);
                }
            }
        }
        if !inside || t0 > t1 {
            if current.len() >= 2 {
                runs.push(std::mem::take(&mut current));
            }
            current.clear();
            continue;
        }
        let start = (a.0 + t0 * dx, a.1 + t0 * dy);
        let end = (a.0 + t1 * dx, a.1 + t1 * dy);
        if current.is_empty() || t0 > 0.0 {
            if current.len() >= 2 {
                runs.push(std::mem::take(&mut current));
            }
            current = vec![start];
        }
        current.push(end);
        if t1 < 1.0 {
            runs.push(std::mem::take(&mut current));
        }
    }
    if current.len() >= 2 {
        runs.push(current);
    }
    runs
}

/// The plot corner whose 35 % x 40 % box holds the fewest data points
/// (ties go to the upper right).
fn emptiest_corner(pts: &[Pt], ((x0, x1), (y0, y1)): Window) -> SeriesLabelPosition {
    let mut counts = [0usize; 4]; // UR, UL, LR, LL
    for &(x, y) in pts {
        let u = (x - x0) / (x1 - x0);
        let v = (y - y0) / (y1 - y0);
        let right = u > 0.65;
        let left = u < 0.35;
        let upper = v > 0.6;
        let lower = v < 0.4;
        counts[0] += usize::from(right && upper);
        counts[1] += usize::from(left && upper);
        counts[2] += usize::from(right && lower);
        counts[3] += usize::from(left && lower);
    }
    let best = (0..4).min_by_key(|&i| counts[i]).unwrap_or(0);
    match best {
        1 => SeriesLabelPosition::UpperLeft,
        2 => SeriesLabelPosition::LowerRight,
        3 => SeriesLabelPosition::LowerLeft,
        _ => SeriesLabelPosition::UpperRight,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn synthetic(n: usize, t_end: f64) -> Vec<TrajectoryPoint> {
        (0..n)
            .map(|i| {
                let s = i as f64 / (n - 1) as f64;
                let w = std::f64::consts::TAU * s;
                TrajectoryPoint {
                    t_s: t_end * s,
                    x_m: 100.0 * s,
                    y_m: 1.85 * (1.0 - (std::f64::consts::PI * s).cos()),
                    alpha_f_deg: 2.4 * w.sin(),
                    alpha_r_deg: -1.6 * w.sin(),
                    delta_f_deg: 3.0 * w.sin(),
                    delta_r_deg: -0.8 * w.sin(),
                }
            })
            .collect()
    }

    fn render_to_string(data: &PlotData<'_>, name: &str) -> String {
        let path = std::env::temp_dir().join(format!("{name}_{}.svg", std::process::id()));
        render_svg(&path, data).expect("render_svg");
        let svg = std::fs::read_to_string(&path).expect("read back");
        let _ = std::fs::remove_file(&path);
        svg
    }

    #[test]
    fn renders_lane_change_on_straight_tube() {
        let xs = || (0..=22).map(|i| f64::from(i) * 5.0);
        let lane_lines: Vec<Vec<[f64; 2]>> = [-1.85, 1.85, 5.55]
            .iter()
            .map(|&y| xs().map(|x| [x, y]).collect())
            .collect();
        let tube_left: Vec<[f64; 2]> = xs().map(|x| [x, 5.55]).collect();
        let tube_right: Vec<[f64; 2]> = xs().map(|x| [x, -1.85]).collect();
        let obstacle = [[50.0, -0.9], [54.5, -0.9], [54.5, 0.9], [50.0, 0.9]];
        let planned = synthetic(60, 3.0);
        let mut actual = synthetic(60, 3.0);
        for p in &mut actual {
            p.y_m += 0.2;
            p.alpha_f_deg *= 1.1;
        }
        let data = PlotData {
            title: "synthetic lane change",
            lane_lines: &lane_lines,
            tube_left: &tube_left,
            tube_right: &tube_right,
            obstacle: &obstacle,
            planned: &planned,
            actual: Some(&actual),
            slip_limit_deg: 8.0,
        };
        let svg = render_to_string(&data, "cis_plot_test");
        assert!(svg.starts_with("<svg"), "{}", &svg[..svg.len().min(200)]);
        assert!(svg.trim_end().ends_with("</svg>"));
        for needle in [
            "<polyline",
            "<polygon",
            "<text",
            "synthetic lane change",
            "x [m]",
            "y [m] (vertical scale exaggerated",
            "t [s]",
            "alpha_f",
            "alpha_r",
            "delta_f",
            "delta_r",
            "peak |alpha| = 2.40° planned, 2.64° actual",
            "limit ±8°",
            "drivable tube",
            "obstacle",
            "planned",
            "actual",
        ] {
            assert!(svg.contains(needle), "missing {needle:?}");
        }
        assert_eq!(svg.matches("<svg").count(), 1);
        assert_eq!(svg.matches("<text").count(), svg.matches("</text>").count());
    }

    #[test]
    fn degenerate_data_still_renders() {
        let obstacle = [[0.0; 2]; 4];
        let data = PlotData {
            title: "empty",
            lane_lines: &[],
            tube_left: &[],
            tube_right: &[],
            obstacle: &obstacle,
            planned: &[],
            actual: None,
            slip_limit_deg: 8.0,
        };
        let svg = render_to_string(&data, "cis_plot_empty");
        assert!(svg.contains("<svg") && svg.contains("x [m]"));
        // Peak 0 -> range ±1: the 8° limit is off scale but still mentioned.
        assert!(svg.contains("limit ±8°, off scale"));
    }

    #[test]
    fn io_error_names_the_path() {
        let obstacle = [[0.0; 2]; 4];
        let planned = synthetic(10, 1.0);
        let data = PlotData {
            title: "t",
            lane_lines: &[],
            tube_left: &[],
            tube_right: &[],
            obstacle: &obstacle,
            planned: &planned,
            actual: None,
            slip_limit_deg: 8.0,
        };
        let path = std::env::temp_dir()
            .join("cis_plot_no_such_dir_for_test")
            .join("x.svg");
        let err = render_svg(&path, &data).expect_err("directory does not exist");
        assert!(matches!(err, PlotError::Io { .. }));
        assert!(err.to_string().contains("cis_plot_no_such_dir_for_test"));
    }

    #[test]
    fn clipping_keeps_inside_pieces() {
        let pts = [(-1.0, 0.5), (0.5, 0.5), (2.0, 0.5)];
        let runs = clip_polyline(&pts, ((0.0, 1.0), (0.0, 1.0)));
        assert_eq!(runs, vec![vec![(0.0, 0.5), (0.5, 0.5), (1.0, 0.5)]]);
        assert!(clip_polyline(&pts, ((0.0, 1.0), (2.0, 3.0))).is_empty());
    }
}
