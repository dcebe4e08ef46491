//! The drivable tube (Sec. III-B): a chain of quadrangles between a left
//! and a right boundary polyline, plus the target lane that fixes the end of
//! the manoeuvre. Quadrangle `k` has the corners `r_k, r_{k+1}, l_{k+1}, l_k`.
//!
//! Validation makes the active-quadrangle search of the paper well defined:
//! finite corners, the left boundary on the left, convex quadrangles that
//! advance (no fold, no fan-out into a branch) and boundaries that do not
//! cross each other.

use serde::{Deserialize, Serialize};

use crate::lane::LaneCentre;

pub type Point = [f64; 2];

/// Default upper bound on the number of quadrangles a tube may hold.
pub const DEFAULT_MAX_QUADRANGLES: usize = 4096;

/// A drivable tube for the CG (already squeezed by the car's half width).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct DrivableTube {
    pub left: Vec<Point>,
    pub right: Vec<Point>,
    /// Centre line of the lane the manoeuvre must end in.
    pub target_lane: LaneCentre,
}

/// Which boundary polyline.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Side {
    Left,
    Right,
}

impl std::fmt::Display for Side {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Side::Left => "left",
            Side::Right => "right",
        })
    }
}

/// Why a tube cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TubeError {
    #[error("tube boundaries differ in length: {left} left points, {right} right points")]
    LengthMismatch { left: usize, right: usize },
    #[error("tube has {quadrangles} quadrangles; at least 2 are needed")]
    TooFewQuadrangles { quadrangles: usize },
    #[error("tube has {quadrangles} quadrangles, more than the configured maximum {max}")]
    TooManyQuadrangles { quadrangles: usize, max: usize },
    #[error("{side} boundary point {index} is not finite: ({x}, {y})")]
    NotFinite {
        side: Side,
        index: usize,
        x: f64,
        y: f64,
    },
    #[error("target lane centre is not finite or has a non-positive radius")]
    BadTargetLane,
    #[error("quadrangle {quadrangle} has zero length (both side edges shorter than {min_m} m)")]
    ZeroLengthQuadrangle { quadrangle: usize, min_m: f64 },
    #[error("cross edge {index} has zero width: left and right points coincide")]
    ZeroWidth { index: usize },
    #[error("left and right boundaries are swapped: the left polyline lies to the right")]
    SwappedSides,
    #[error("quadrangle {quadrangle} is folded: its corners run clockwise")]
    Folded { quadrangle: usize },
    #[error("tube branches at quadrangle {quadrangle}: it is not convex or turns back, so the active quadrangle is ambiguous")]
    Branching { quadrangle: usize },
    #[error("tube self-intersects: {first_side} edge {first} crosses {second_side} edge {second}")]
    SelfIntersecting {
        first_side: Side,
        first: usize,
        second_side: Side,
        second: usize,
    },
    #[error("tube is {available_m:.1} m long ahead of the car, the horizon needs {needed_m:.1} m")]
    TooShort { available_m: f64, needed_m: f64 },
    #[error("the car at ({x:.2}, {y:.2}) is outside the tube by {outside_m:.3} m")]
    StartOutside { x: f64, y: f64, outside_m: f64 },
}

/// Where a point lies along the tube.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Station {
    /// Behind the first cross edge.
    Before,
    /// Between cross edges `k` and `k + 1`: quadrangle `k` is active.
    In(usize),
    /// Beyond the last cross edge.
    After,
}

/// Signed distances of a point outside the two side edges of a quadrangle
/// (positive = outside, metres), with their gradients in `(x, y)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EdgeDistances {
    pub right_m: f64,
    pub left_m: f64,
    pub right_gradient: [f64; 2],
    pub left_gradient: [f64; 2],
}

const MIN_EDGE_M: f64 = 1e-3;

impl DrivableTube {
    pub fn quadrangles(&self) -> usize {
        self.left.len().min(self.right.len()).saturating_sub(1)
    }

    /// Checks the tube's shape; see the module documentation.
    pub fn validate(&self, max_quadrangles: usize) -> Result<(), TubeError> {
        if self.left.len() != self.right.len() {
            return Err(TubeError::LengthMismatch {
                left: self.left.len(),
                right: self.right.len(),
            });
        }
        let quadrangles = self.quadrangles();
        if quadrangles < 2 {
            return Err(TubeError::TooFewQuadrangles { quadrangles });
        }
        if quadrangles > max_quadrangles {
            return Err(TubeError::TooManyQuadrangles {
                quadrangles,
                max: max_quadrangles,
            });
        }
        for (side, points) in [(Side::Left, &self.left), (Side::Right, &self.right)] {
            if let Some((index, p)) = points
                .iter()
                .enumerate()
                .find(|(_, p)| !(p[0].is_finite() && p[1].is_finite()))
            {
                return Err(TubeError::NotFinite {
                    side,
                    index,
                    x: p[0],
                    y: p[1],
                });
            }
        }
        if !self.target_lane.is_finite() {
            return Err(TubeError::BadTargetLane);
        }
        for index in 0..=quadrangles {
            if distance(self.left[index], self.right[index]) < MIN_EDGE_M {
                return Err(TubeError::ZeroWidth { index });
            }
        }
        let mut clockwise = 0;
        for k in 0..quadrangles {
            if distance(self.left[k], self.left[k + 1]) < MIN_EDGE_M
                && distance(self.right[k], self.right[k + 1]) < MIN_EDGE_M
            {
                return Err(TubeError::ZeroLengthQuadrangle {
                    quadrangle: k,
                    min_m: MIN_EDGE_M,
                });
            }
            if signed_area(&self.corners(k)) <= 0.0 {
                clockwise += 1;
            }
        }
        if clockwise == quadrangles {
            return Err(TubeError::SwappedSides);
        }
        for k in 0..quadrangles {
            let corners = self.corners(k);
            if signed_area(&corners) <= 0.0 {
                return Err(TubeError::Folded { quadrangle: k });
            }
            if !is_convex(&corners) {
                return Err(TubeError::Branching { quadrangle: k });
            }
            if k + 1 < quadrangles {
                let here = sub(self.midpoint(k + 1), self.midpoint(k));
                let next = sub(self.midpoint(k + 2), self.midpoint(k + 1));
                if dot(here, next) <= 0.0 {
                    return Err(TubeError::Branching { quadrangle: k + 1 });
                }
            }
        }
        self.check_boundaries_do_not_cross()
    }

    /// Checks that the car at `position` is inside (within `tolerance_m`, the
    /// verifier's: a car the verifier keeps in the tube may ride its edge) and
    /// that the tube reaches `needed_m` along its centre ahead of the car.
    pub fn check_start(
        &self,
        position: Point,
        needed_m: f64,
        tolerance_m: f64,
    ) -> Result<(), TubeError> {
        let outside_m = self.distance_outside(position);
        if outside_m.is_nan() || outside_m > tolerance_m {
            return Err(TubeError::StartOutside {
                x: position[0],
                y: position[1],
                outside_m,
            });
        }
        let Station::In(k) = self.station(position, 0) else {
            return Err(TubeError::StartOutside {
                x: position[0],
                y: position[1],
                outside_m: 0.0,
            });
        };
        let mut available_m = distance(position, self.midpoint(k + 1));
        for j in k + 1..self.quadrangles() {
            available_m += distance(self.midpoint(j), self.midpoint(j + 1));
        }
        if available_m < needed_m {
            return Err(TubeError::TooShort {
                available_m,
                needed_m,
            });
        }
        Ok(())
    }

    /// Corners of quadrangle `k`, counter-clockwise for a valid tube.
    pub fn corners(&self, k: usize) -> [Point; 4] {
        [
            self.right[k],
            self.right[k + 1],
            self.left[k + 1],
            self.left[k],
        ]
    }

    fn midpoint(&self, index: usize) -> Point {
        [
            (self.left[index][0] + self.right[index][0]) / 2.0,
            (self.left[index][1] + self.right[index][1]) / 2.0,
        ]
    }

    /// Whether `p` has passed cross edge `index` (the paper's
    /// `r_k l_k x r_k p < 0` test; on the edge counts as passed).
    pub fn has_passed(&self, index: usize, p: Point) -> bool {
        cross(
            sub(self.left[index], self.right[index]),
            sub(p, self.right[index]),
        ) <= 0.0
    }

    /// Active-quadrangle search, starting from quadrangle `hint` (the
    /// previous point's), which makes a sweep along a trajectory linear.
    pub fn station(&self, p: Point, hint: usize) -> Station {
        let n = self.quadrangles();
        if n == 0 {
            return Station::Before;
        }
        let mut k = hint.min(n - 1);
        while !self.has_passed(k, p) {
            if k == 0 {
                return Station::Before;
            }
            k -= 1;
        }
        while k < n && self.has_passed(k + 1, p) {
            k += 1;
            if k == n {
                return Station::After;
            }
        }
        Station::In(k)
    }

    /// Edge distances (6)-(7), scaled by the edge length so they are metres.
    pub fn edge_distances(&self, k: usize, p: Point) -> EdgeDistances {
        let right_dir = unit(sub(self.right[k + 1], self.right[k]));
        let left_dir = unit(sub(self.left[k + 1], self.left[k]));
        EdgeDistances {
            right_m: -cross(right_dir, sub(p, self.right[k])),
            left_m: cross(left_dir, sub(p, self.left[k])),
            right_gradient: [right_dir[1], -right_dir[0]],
            left_gradient: [-left_dir[1], left_dir[0]],
        }
    }

    /// How far `p` lies outside the union of the quadrangles, judged exactly
    /// against every quadrangle, m (<= 0 inside; the value is the largest edge
    /// distance of the best quadrangle, a lower bound on the Euclidean gap).
    pub fn distance_outside(&self, p: Point) -> f64 {
        (0..self.quadrangles())
            .map(|k| outside_quadrangle(&quadrangle_edges(&self.corners(k)), p))
            .fold(f64::INFINITY, f64::min)
    }

    /// The quadrangles' edges computed once, for checking many points.
    pub fn containment(&self) -> TubeContainment {
        TubeContainment {
            edges: (0..self.quadrangles())
                .map(|k| quadrangle_edges(&self.corners(k)))
                .collect(),
        }
    }

    fn check_boundaries_do_not_cross(&self) -> Result<(), TubeError> {
        let n = self.quadrangles();
        let edges: Vec<(Side, usize, Point, Point)> =
            [(Side::Left, &self.left), (Side::Right, &self.right)]
                .into_iter()
                .flat_map(|(side, pts)| (0..n).map(move |i| (side, i, pts[i], pts[i + 1])))
                .collect();
        for (a, &(side_a, i, p1, p2)) in edges.iter().enumerate() {
            for &(side_b, j, q1, q2) in &edges[a + 1..] {
                if side_a == side_b && i.abs_diff(j) <= 1 {
                    continue; // neighbours share a vertex
                }
                if segments_cross(p1, p2, q1, q2) {
                    return Err(TubeError::SelfIntersecting {
                        first_side: side_a,
                        first: i,
                        second_side: side_b,
                        second: j,
                    });
                }
            }
        }
        Ok(())
    }
}

/// [`DrivableTube::distance_outside`] with each edge's start and unit
/// direction computed once: checking a 301-point trajectory against every
/// quadrangle then costs no square roots (it took most of the verifier's time).
#[derive(Debug, Clone)]
pub struct TubeContainment {
    edges: Vec<[(Point, Point); 4]>,
}

impl TubeContainment {
    /// Same value as [`DrivableTube::distance_outside`].
    pub fn distance_outside(&self, p: Point) -> f64 {
        self.edges
            .iter()
            .map(|quadrangle| outside_quadrangle(quadrangle, p))
            .fold(f64::INFINITY, f64::min)
    }
}

/// Each edge of a quadrangle as (start corner, unit direction).
fn quadrangle_edges(c: &[Point; 4]) -> [(Point, Point); 4] {
    std::array::from_fn(|i| (c[i], unit(sub(c[(i + 1) % 4], c[i]))))
}

/// The largest signed distance of `p` beyond the quadrangle's edges (<= 0 inside).
fn outside_quadrangle(edges: &[(Point, Point); 4], p: Point) -> f64 {
    edges
        .iter()
        .map(|&(a, direction)| -cross(direction, sub(p, a)))
        // NaN (a bad corner or point) counts as outside.
        .fold(f64::NEG_INFINITY, |worst, d| {
            if d.is_nan() {
                f64::INFINITY
            } else {
                worst.max(d)
            }
        })
}

pub fn sub(a: Point, b: Point) -> Point {
    [a[0] - b[0], a[1] - b[1]]
}

pub fn cross(a: Point, b: Point) -> f64 {
    a[0] * b[1] - a[1] * b[0]
}

fn dot(a: Point, b: Point) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}

pub fn distance(a: Point, b: Point) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

fn unit(a: Point) -> Point {
    let n = a[0].hypot(a[1]);
    [a[0] / n, a[1] / n]
}

fn signed_area(c: &[Point; 4]) -> f64 {
    (0..4).map(|i| cross(c[i], c[(i + 1) % 4])).sum::<f64>() / 2.0
}

fn is_convex(c: &[Point; 4]) -> bool {
    (0..4).all(|i| {
        cross(
            sub(c[(i + 1) % 4], c[i]),
            sub(c[(i + 2) % 4], c[(i + 1) % 4]),
        ) > 0.0
    })
}

/// Proper or touching intersection of two segments.
fn segments_cross(p1: Point, p2: Point, q1: Point, q2: Point) -> bool {
    let d1 = cross(sub(p2, p1), sub(q1, p1));
    let d2 = cross(sub(p2, p1), sub(q2, p1));
    let d3 = cross(sub(q2, q1), sub(p1, q1));
    let d4 = cross(sub(q2, q1), sub(p2, q1));
    (d1 * d2 <= 0.0) && (d3 * d4 <= 0.0) && !(d1 == 0.0 && d2 == 0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn straight(n: usize) -> DrivableTube {
        DrivableTube {
            left: (0..n).map(|i| [i as f64 * 10.0, 2.0]).collect(),
            right: (0..n).map(|i| [i as f64 * 10.0, -2.0]).collect(),
            target_lane: LaneCentre::Line {
                origin_m: [0.0, 0.0],
                heading_rad: 0.0,
            },
        }
    }

    #[test]
    fn straight_tube_is_valid_and_stations_are_found() {
        let tube = straight(5);
        tube.validate(DEFAULT_MAX_QUADRANGLES).unwrap();
        assert_eq!(tube.station([15.0, 0.0], 0), Station::In(1));
        assert_eq!(tube.station([15.0, 0.0], 3), Station::In(1));
        assert_eq!(tube.station([-1.0, 0.0], 2), Station::Before);
        assert_eq!(tube.station([41.0, 0.0], 0), Station::After);
        let d = tube.edge_distances(1, [15.0, 1.5]);
        assert!((d.left_m + 0.5).abs() < 1e-12 && (d.right_m + 3.5).abs() < 1e-12);
        assert!((tube.distance_outside([15.0, 2.5]) - 0.5).abs() < 1e-12);
        assert!(tube.distance_outside([15.0, 0.0]) < 0.0);
    }

    #[test]
    fn precomputed_containment_equals_the_direct_check() {
        let mut tube = straight(5);
        tube.left[3][1] += 0.7; // a non-rectangular quadrangle
        let containment = tube.containment();
        for p in [
            [15.0, 2.5],
            [15.0, 0.0],
            [-3.0, 9.0],
            [31.0, 2.6],
            [f64::NAN, 0.0],
        ] {
            let (direct, cached) = (tube.distance_outside(p), containment.distance_outside(p));
            assert!(
                direct == cached || (direct.is_nan() && cached.is_nan()),
                "{p:?}: {direct} vs {cached}"
            );
        }
        assert!((containment.distance_outside([15.0, 2.5]) - 0.5).abs() < 1e-12);
    }

    #[test]
    fn swapped_sides_are_named() {
        let mut tube = straight(4);
        std::mem::swap(&mut tube.left, &mut tube.right);
        assert_eq!(
            tube.validate(DEFAULT_MAX_QUADRANGLES),
            Err(TubeError::SwappedSides)
        );
    }

    #[test]
    fn start_checks_length_ahead() {
        let tube = straight(5); // 40 m long
        assert!(matches!(
            tube.check_start([5.0, 0.0], 100.0, 0.0),
            Err(TubeError::TooShort { .. })
        ));
        assert!(tube.check_start([5.0, 0.0], 30.0, 0.0).is_ok());
        assert!(matches!(
            tube.check_start([5.0, 3.0], 10.0, 0.0),
            Err(TubeError::StartOutside { .. })
        ));
    }
}
