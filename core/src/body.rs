//! The car's body as a rectangle, for judging a trajectory against what a
//! crash is made of: the painted road edges and the obstacle. The planner's
//! tube squeezes the road by half the width plus a margin, which keeps the
//! body's sides on the road but not its corners when the car yaws; these
//! clearances measure the corners.
//!
//! Clearances are signed distances, m: positive = a gap, 0 = touching,
//! negative = overlap (the depth).

use serde::{Deserialize, Serialize};

use crate::state::{StateVector, PSI, X, Y};
use crate::tube::{cross, sub, Point};
use crate::VehicleParams;

/// The body's outline around the CG: from the axles of the model's
/// parameters out to the bumpers, and the width.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BodyGeometry {
    /// Front axle to front bumper, m.
    pub front_overhang_m: f64,
    /// Rear axle to rear bumper, m.
    pub rear_overhang_m: f64,
    /// Width without mirrors, m.
    pub width_m: f64,
}

impl Default for BodyGeometry {
    /// The seed car, a 2018 BMW 740i. Table I's wheelbase (1.56 + 1.64 =
    /// 3.20 m) and mass are the long-wheelbase body's (owner's manual, G11/
    /// G12 7 Series: wheelbase 3.070 m, L models 3.210 m; length 5.127 m,
    /// L 5.267 m; width without mirrors 1.902 m), so the body is the L's:
    /// 5.267 m long over the model's 3.20 m wheelbase leaves 2.067 m of
    /// overhangs. The manual gives no split; we assume 0.90 m in front and
    /// the rest (1.167 m) behind, a front-engined saloon's usual shape.
    fn default() -> Self {
        Self {
            front_overhang_m: 0.90,
            rear_overhang_m: 1.167,
            width_m: 1.902,
        }
    }
}

impl BodyGeometry {
    /// Bumper to bumper with the model's axle positions, m.
    pub fn length_m(&self, params: &VehicleParams) -> f64 {
        params.front_axle_m + params.rear_axle_m + self.front_overhang_m + self.rear_overhang_m
    }

    /// The body's corners at `state` (counter-clockwise: front left, rear
    /// left, rear right, front right), in the road frame.
    pub fn footprint(&self, params: &VehicleParams, state: &StateVector) -> [Point; 4] {
        let front = params.front_axle_m + self.front_overhang_m;
        let rear = -(params.rear_axle_m + self.rear_overhang_m);
        let half = self.width_m / 2.0;
        let (sin, cos) = state[PSI].sin_cos();
        let at = |along: f64, left: f64| {
            [
                state[X] + along * cos - left * sin,
                state[Y] + along * sin + left * cos,
            ]
        };
        [
            at(front, half),
            at(rear, half),
            at(rear, -half),
            at(front, -half),
        ]
    }
}

/// Which side of a directed polyline is the allowed one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum KeepSide {
    Left,
    Right,
}

/// Clearance of a convex polygon (`polygon`, counter-clockwise or not)
/// from the line `line`, on its `keep` side: the gap when the polygon lies
/// wholly on that side, else minus the depth of its deepest part across.
/// The line is long enough to pass the polygon (points beyond its ends
/// are judged against the end segments, extended).
pub fn line_clearance(polygon: &[Point], line: &[Point], keep: KeepSide) -> f64 {
    let sign = match keep {
        KeepSide::Left => 1.0,
        KeepSide::Right => -1.0,
    };
    let crosses = line
        .windows(2)
        .any(|s| polygon_edges(polygon).any(|(a, b)| segments_intersect(a, b, s[0], s[1])));
    let corner_sides: Vec<f64> = polygon
        .iter()
        .map(|&p| sign * signed_distance_to_polyline(line, p))
        .collect();
    let deepest_corner = corner_sides.iter().copied().fold(f64::INFINITY, f64::min);
    if !crosses && deepest_corner >= 0.0 {
        // Wholly on the allowed side: the gap may be at a vertex of the line.
        let vertex_gap = line
            .iter()
            .map(|&q| distance_to_polygon_boundary(polygon, q))
            .fold(f64::INFINITY, f64::min);
        return deepest_corner.min(vertex_gap);
    }
    // Across: the depth of the deepest corner beyond the line, or of a line
    // vertex poking into the polygon between corners.
    let vertex_depth = line
        .iter()
        .filter(|&&q| contains_convex(polygon, q))
        .map(|&q| distance_to_polygon_boundary(polygon, q))
        .fold(0.0, f64::max);
    (-(-deepest_corner).max(vertex_depth)).min(0.0)
}

/// Clearance between two convex polygons: their distance when apart, else
/// minus the smallest translation that separates them (by the separating-
/// axis theorem over both polygons' edge normals).
pub fn polygon_clearance(a: &[Point], b: &[Point]) -> f64 {
    let mut overlap = f64::INFINITY;
    for (p, q) in polygon_edges(a).chain(polygon_edges(b)) {
        let edge = sub(q, p);
        let length = edge[0].hypot(edge[1]);
        if length == 0.0 {
            continue;
        }
        let normal = [-edge[1] / length, edge[0] / length];
        let (a_lo, a_hi) = project(a, normal);
        let (b_lo, b_hi) = project(b, normal);
        let axis_overlap = a_hi.min(b_hi) - a_lo.max(b_lo);
        if axis_overlap <= 0.0 {
            // Apart along this axis: the true distance is the boundaries' gap.
            return boundary_gap(a, b);
        }
        overlap = overlap.min(axis_overlap);
    }
    -overlap
}

fn project(polygon: &[Point], axis: Point) -> (f64, f64) {
    polygon
        .iter()
        .map(|p| p[0] * axis[0] + p[1] * axis[1])
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), d| {
            (lo.min(d), hi.max(d))
        })
}

fn boundary_gap(a: &[Point], b: &[Point]) -> f64 {
    let from_a = a
        .iter()
        .map(|&p| distance_to_polygon_boundary(b, p))
        .fold(f64::INFINITY, f64::min);
    let from_b = b
        .iter()
        .map(|&p| distance_to_polygon_boundary(a, p))
        .fold(f64::INFINITY, f64::min);
    from_a.min(from_b)
}

fn polygon_edges(polygon: &[Point]) -> impl Iterator<Item = (Point, Point)> + '_ {
    (0..polygon.len()).map(move |i| (polygon[i], polygon[(i + 1) % polygon.len()]))
}

fn distance_to_polygon_boundary(polygon: &[Point], p: Point) -> f64 {
    polygon_edges(polygon)
        .map(|(a, b)| distance_to_segment(a, b, p).0)
        .fold(f64::INFINITY, f64::min)
}

fn contains_convex(polygon: &[Point], p: Point) -> bool {
    let sides: Vec<f64> = polygon_edges(polygon)
        .map(|(a, b)| cross(sub(b, a), sub(p, a)))
        .collect();
    sides.iter().all(|&s| s >= 0.0) || sides.iter().all(|&s| s <= 0.0)
}

/// Distance from `p` to the segment `a b` and the parameter of the nearest point.
fn distance_to_segment(a: Point, b: Point, p: Point) -> (f64, f64) {
    let ab = sub(b, a);
    let length2 = ab[0] * ab[0] + ab[1] * ab[1];
    let t = if length2 > 0.0 {
        (((p[0] - a[0]) * ab[0] + (p[1] - a[1]) * ab[1]) / length2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let nearest = [a[0] + t * ab[0], a[1] + t * ab[1]];
    ((p[0] - nearest[0]).hypot(p[1] - nearest[1]), t)
}

/// Signed distance of `p` from the polyline, positive on its left. The
/// sign is the nearest segment's side; the first and last segments extend
/// past the ends.
fn signed_distance_to_polyline(line: &[Point], p: Point) -> f64 {
    let last = line.len().saturating_sub(2);
    let mut best = (f64::INFINITY, 0.0);
    for (i, s) in line.windows(2).enumerate() {
        let (a, b) = (s[0], s[1]);
        let (mut d, t) = distance_to_segment(a, b, p);
        let ab = sub(b, a);
        let length = ab[0].hypot(ab[1]);
        if length == 0.0 {
            continue;
        }
        let side = cross(ab, sub(p, a)) / length;
        if (i == 0 && t == 0.0) || (i == last && t == 1.0) {
            // Beyond an end: the extended segment's perpendicular distance.
            d = side.abs();
        }
        if d < best.0 {
            best = (d, side);
        }
    }
    best.0.copysign(best.1)
}

fn segments_intersect(p1: Point, p2: Point, q1: Point, q2: Point) -> bool {
    let d1 = cross(sub(q2, q1), sub(p1, q1));
    let d2 = cross(sub(q2, q1), sub(p2, q1));
    let d3 = cross(sub(p2, p1), sub(q1, p1));
    let d4 = cross(sub(p2, p1), sub(q2, p1));
    // Strict crossing: touching at a point leaves the clearance 0, not negative.
    d1 * d2 < 0.0 && d3 * d4 < 0.0
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square(x: f64, y: f64, side: f64) -> Vec<Point> {
        vec![[x, y], [x + side, y], [x + side, y + side], [x, y + side]]
    }

    #[test]
    fn the_seed_body_is_the_long_wheelbase_740() {
        let body = BodyGeometry::default();
        let length = body.length_m(&VehicleParams::default());
        assert!((length - 5.267).abs() < 1e-9, "{length}");
        let mut state = [0.0; 8];
        state[PSI] = std::f64::consts::FRAC_PI_2;
        let corners = body.footprint(&VehicleParams::default(), &state);
        // Heading +y: the front left corner is at x = -half width, y = 2.46.
        assert!((corners[0][0] + 0.951).abs() < 1e-9);
        assert!((corners[0][1] - 2.46).abs() < 1e-9);
    }

    #[test]
    fn a_body_touching_a_line_has_zero_clearance() {
        // The road edge y = 0 running +x; the road is on its left (y > 0).
        let line = vec![[-10.0, 0.0], [0.0, 0.0], [10.0, 0.0]];
        let touching = square(-1.0, 0.0, 2.0);
        assert_eq!(line_clearance(&touching, &line, KeepSide::Left), 0.0);
        let apart = square(-1.0, 0.25, 2.0);
        assert!((line_clearance(&apart, &line, KeepSide::Left) - 0.25).abs() < 1e-12);
        let across = square(-1.0, -0.3, 2.0);
        assert!((line_clearance(&across, &line, KeepSide::Left) + 0.3).abs() < 1e-12);
        // The same body judged against the other side is 1.7 m across.
        assert!((line_clearance(&across, &line, KeepSide::Right) + 1.7).abs() < 1e-12);
    }

    #[test]
    fn a_line_vertex_poking_between_corners_counts() {
        // A kinked line whose vertex (0, 0.5) pokes 0.5 m into the square's bottom edge.
        let line = vec![[-10.0, -1.0], [0.0, 0.5], [10.0, -1.0]];
        let body = square(-1.0, 0.0, 2.0);
        let clearance = line_clearance(&body, &line, KeepSide::Left);
        assert!((clearance + 0.5).abs() < 1e-12, "{clearance}");
        // Lower the square's neighbourhood: the vertex is 0.5 m below it.
        let above = square(-1.0, 1.0, 2.0);
        assert!((line_clearance(&above, &line, KeepSide::Left) - 0.5).abs() < 1e-12);
    }

    #[test]
    fn polygons_touching_apart_and_overlapping() {
        let a = square(0.0, 0.0, 1.0);
        assert_eq!(polygon_clearance(&a, &square(1.0, 0.0, 1.0)), 0.0);
        assert!((polygon_clearance(&a, &square(1.5, 0.0, 1.0)) - 0.5).abs() < 1e-12);
        // Diagonal neighbour: the corners are sqrt(2) * 0.5 apart.
        let diagonal = polygon_clearance(&a, &square(1.5, 1.5, 1.0));
        assert!((diagonal - 0.5f64.hypot(0.5)).abs() < 1e-12, "{diagonal}");
        assert!((polygon_clearance(&a, &square(0.8, 0.1, 1.0)) + 0.2).abs() < 1e-12);
    }
}
