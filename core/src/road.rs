//! Generator of the seed's test road (Sec. II, Fig. 2): two lanes on a
//! circular curve (or a straight road), an obstacle in the host lane, and the
//! drivable tube for a lane change around it. The tube edges are squeezed by
//! half the car's width plus the margin sigma (the reading notes' fix).
//!
//! Frame: the car's CG at the origin heading +x. A right-hand (clockwise)
//! curve is centred at (0, -r); its left lane is the outside one.

use serde::{Deserialize, Serialize};
use std::f64::consts::FRAC_PI_2;

use crate::lane::LaneCentre;
use crate::params::VehicleParams;
use crate::state::StateVector;
use crate::steady::{steady_cornering, SteadyError};
use crate::tube::{DrivableTube, Point};

/// Direction of the curve as driven.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Turn {
    /// Clockwise, the seed's curve.
    Right,
    Left,
}

/// Which neighbouring lane the car changes into.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LaneChangeSide {
    /// Away from the curve's centre (left on the seed's right-hand curve;
    /// left on a straight road).
    Outside,
    /// Towards the curve's centre (right on a straight road).
    Inside,
}

/// The car speeds the tools accept, m/s (as `vehicle-sim --speed`): a car
/// in traffic, up to well past motorway limits.
pub const SPEED_RANGE_M_S: (f64, f64) = (5.0, 70.0);

/// The radii of the host lane's centre the tools accept, m: a tight urban
/// bend up to a curve indistinguishable from a straight road.
pub const RADIUS_RANGE_M: (f64, f64) = (20.0, 100_000.0);

/// The obstacle's length along the host lane that perception assumes (it
/// measures none), m; its width is the road's (`RoadSpec::obstacle_width`).
pub const OBSTACLE_LENGTH_M: f64 = 4.0;

/// The narrowest corridor for the CG beside an obstacle that counts as
/// room to pass it, m (a narrower one makes a degenerate tube).
pub const MIN_PASSAGE_M: f64 = 0.05;

/// Geometry of the generated road and tube.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RoadSpec {
    /// Radius of the host lane's centre, m; `None` for a straight road.
    pub radius_m: Option<f64>,
    pub turn: Turn,
    pub lane_width_m: f64,
    pub side: LaneChangeSide,
    /// Obstacle position: arc length along the host lane's centre, m.
    pub obstacle_m: f64,
    /// Length of the quadrangle that joins the two-lane and one-lane widths.
    pub transition_m: f64,
    /// Extra margin sigma on top of half the car's width, m.
    pub margin_m: f64,
    /// Where the tube starts, arc length (negative: behind the car), m.
    pub start_m: f64,
    /// Where the tube ends, arc length, m.
    pub end_m: f64,
    /// Arc-length step between cross edges, m.
    pub step_m: f64,
    /// Speed of the car, m/s.
    pub speed_m_s: f64,
    /// The obstacle's width, m (unset: the host lane's, blocking it).
    #[serde(default)]
    pub obstacle_width_m: Option<f64>,
    /// Its centre's lateral offset from the host lane's centre, m (+ left).
    #[serde(default)]
    pub obstacle_offset_m: f64,
}

impl Default for RoadSpec {
    /// The seed scenario: r = 500 m right-hand curve, 3.7 m lanes, outside
    /// change, obstacle 55 m ahead, 35 m/s.
    fn default() -> Self {
        Self {
            radius_m: Some(500.0),
            turn: Turn::Right,
            lane_width_m: 3.7,
            side: LaneChangeSide::Outside,
            obstacle_m: 55.0,
            transition_m: 1.0,
            margin_m: 0.5,
            start_m: -5.0,
            end_m: 160.0,
            step_m: 2.0,
            speed_m_s: 35.0,
            obstacle_width_m: None,
            obstacle_offset_m: 0.0,
        }
    }
}

/// A generated scenario: the tube and where the car starts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scenario {
    pub spec: RoadSpec,
    pub tube: DrivableTube,
    /// Steady cornering on the host lane, at the origin.
    pub initial_state: StateVector,
    /// The painted lane lines (unsqueezed), for plots: right edge, middle, left edge.
    pub lane_lines: Vec<Vec<Point>>,
    /// Corners of the obstacle's footprint (its width and offset,
    /// [`OBSTACLE_LENGTH_M`] long).
    pub obstacle: [Point; 4],
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RoadError {
    #[error("invalid road parameter {name} = {value}: {why}")]
    BadParameter {
        name: &'static str,
        value: f64,
        why: &'static str,
    },
    #[error("no initial steady cornering: {0}")]
    Steady(#[from] SteadyError),
}

impl RoadSpec {
    /// Lateral offset of the target lane's centre from the host lane's, m (+ left).
    pub fn target_offset_m(&self) -> f64 {
        let outside_is_left = !(self.radius_m.is_some() && self.turn == Turn::Left);
        let left = (self.side == LaneChangeSide::Outside) == outside_is_left;
        if left {
            self.lane_width_m
        } else {
            -self.lane_width_m
        }
    }

    /// Point at arc length `s_m` along the host lane's centre, shifted
    /// `lateral_m` to the left.
    pub fn point(&self, s_m: f64, lateral_m: f64) -> Point {
        match self.radius_m {
            None => [s_m, lateral_m],
            Some(r) => match self.turn {
                Turn::Right => {
                    let angle = FRAC_PI_2 - s_m / r;
                    [
                        (r + lateral_m) * angle.cos(),
                        -r + (r + lateral_m) * angle.sin(),
                    ]
                }
                Turn::Left => {
                    let angle = -FRAC_PI_2 + s_m / r;
                    [
                        (r - lateral_m) * angle.cos(),
                        r + (r - lateral_m) * angle.sin(),
                    ]
                }
            },
        }
    }

    /// The obstacle's footprint with its rear at arc length `obstacle_m`:
    /// [`Self::obstacle_lateral_m`] across, [`OBSTACLE_LENGTH_M`] long.
    pub fn obstacle_footprint(&self, obstacle_m: f64) -> [Point; 4] {
        let (right, left) = self.obstacle_lateral_m();
        [
            self.point(obstacle_m, right),
            self.point(obstacle_m + OBSTACLE_LENGTH_M, right),
            self.point(obstacle_m + OBSTACLE_LENGTH_M, left),
            self.point(obstacle_m, left),
        ]
    }

    /// The obstacle's width, m: the host lane's unless set.
    pub fn obstacle_width(&self) -> f64 {
        self.obstacle_width_m.unwrap_or(self.lane_width_m)
    }

    /// The obstacle's right and left side, lateral offsets from the host
    /// lane's centre, m (+ left).
    pub fn obstacle_lateral_m(&self) -> (f64, f64) {
        let half = self.obstacle_width() / 2.0;
        (self.obstacle_offset_m - half, self.obstacle_offset_m + half)
    }

    /// The lateral interval (+ left) in the host lane where the CG passes
    /// beside the obstacle (on the side with more room), if the car fits
    /// there with `margin_m` on both sides and [`MIN_PASSAGE_M`] to spare.
    pub fn host_lane_passage_m(&self) -> Option<(f64, f64)> {
        let squeeze = VehicleParams::default().width_m / 2.0 + self.margin_m;
        let half = self.lane_width_m / 2.0;
        let (right, left) = self.obstacle_lateral_m();
        let beside_right = (-half + squeeze, right - squeeze);
        let beside_left = (left + squeeze, half - squeeze);
        let room = |(low, high): (f64, f64)| high - low;
        [beside_right, beside_left]
            .into_iter()
            .filter(|&passage| room(passage) >= MIN_PASSAGE_M)
            .max_by(|a, b| room(*a).total_cmp(&room(*b)))
    }

    /// Heading of the host lane's centre at arc length `s_m`, rad (0 along
    /// +x, counter-clockwise positive; not wrapped).
    pub fn heading_rad(&self, s_m: f64) -> f64 {
        match (self.radius_m, self.turn) {
            (None, _) => 0.0,
            (Some(r), Turn::Right) => -s_m / r,
            (Some(r), Turn::Left) => s_m / r,
        }
    }

    /// Centre line of the lane with the given lateral offset.
    pub fn lane_centre(&self, lateral_m: f64) -> LaneCentre {
        match self.radius_m {
            None => LaneCentre::Line {
                origin_m: [0.0, lateral_m],
                heading_rad: 0.0,
            },
            Some(r) => match self.turn {
                Turn::Right => LaneCentre::Arc {
                    centre_m: [0.0, -r],
                    radius_m: r + lateral_m,
                    clockwise: true,
                },
                Turn::Left => LaneCentre::Arc {
                    centre_m: [0.0, r],
                    radius_m: r - lateral_m,
                    clockwise: false,
                },
            },
        }
    }

    /// The spec at `speed_m_s`, its tube long enough for the car's reach
    /// over `horizon_s` (the planner refuses a shorter one); the seed's
    /// length is kept where it already covers the reach.
    pub fn at_speed(self, speed_m_s: f64, horizon_s: f64) -> Self {
        // A few stations beyond the reach: the start is measured from the CG.
        let reach_m = speed_m_s * horizon_s + 5.0 * self.step_m;
        Self {
            speed_m_s,
            end_m: if reach_m.is_finite() {
                self.end_m.max(reach_m)
            } else {
                self.end_m
            },
            ..self
        }
    }

    fn check(&self) -> Result<(), RoadError> {
        let bad = |name, value, why| Err(RoadError::BadParameter { name, value, why });
        if let Some(r) = self.radius_m {
            if !(r.is_finite() && r > 2.0 * self.lane_width_m) {
                return bad(
                    "radius_m",
                    r,
                    "must be finite and larger than two lane widths",
                );
            }
        }
        let positive = [
            ("lane_width_m", self.lane_width_m),
            ("transition_m", self.transition_m),
            ("step_m", self.step_m),
            ("speed_m_s", self.speed_m_s),
        ];
        for (name, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return bad(name, value, "must be positive and finite");
            }
        }
        if !(self.margin_m.is_finite() && self.margin_m >= 0.0) {
            return bad("margin_m", self.margin_m, "must be non-negative and finite");
        }
        if !(self.start_m.is_finite() && self.start_m < 0.0) {
            return bad(
                "start_m",
                self.start_m,
                "must be negative: the tube starts behind the car",
            );
        }
        if !(self.obstacle_m.is_finite() && self.obstacle_m - self.transition_m > 0.0) {
            return bad(
                "obstacle_m",
                self.obstacle_m,
                "must lie ahead of the car, beyond the transition",
            );
        }
        if !(self.end_m.is_finite() && self.end_m > self.obstacle_m + self.step_m) {
            return bad("end_m", self.end_m, "must lie beyond the obstacle");
        }
        if let Some(width) = self.obstacle_width_m {
            if !(width.is_finite() && width > 0.0 && width <= self.lane_width_m) {
                return bad(
                    "obstacle_width_m",
                    width,
                    "must be positive and at most the lane's width",
                );
            }
        }
        let (right, left) = self.obstacle_lateral_m();
        let half = self.lane_width_m / 2.0;
        if !(self.obstacle_offset_m.is_finite() && right >= -half - 1e-9 && left <= half + 1e-9) {
            return bad(
                "obstacle_offset_m",
                self.obstacle_offset_m,
                "must keep the obstacle within the host lane",
            );
        }
        Ok(())
    }
}

/// A lane must leave room for the CG after squeezing both edges.
fn check_room(spec: &RoadSpec, squeeze_m: f64) -> Result<(), RoadError> {
    if spec.lane_width_m <= 2.0 * squeeze_m {
        return Err(RoadError::BadParameter {
            name: "lane_width_m",
            value: spec.lane_width_m,
            why: "must exceed the car's width plus twice the margin (no room left for the CG)",
        });
    }
    Ok(())
}

/// Builds the scenario: tube, initial state, lane lines and obstacle.
pub fn generate(spec: &RoadSpec, params: &VehicleParams) -> Result<Scenario, RoadError> {
    spec.check()?;
    let squeeze = params.width_m / 2.0 + spec.margin_m;
    check_room(spec, squeeze)?;
    let half = spec.lane_width_m / 2.0;
    let target = spec.target_offset_m();
    // Lateral edges of the squeezed drivable space (+ left), before and after the obstacle.
    let two_lane = (
        target.min(0.0) - half + squeeze,
        target.max(0.0) + half - squeeze,
    );
    let one_lane = (target - half + squeeze, target + half - squeeze);
    let transition_start = spec.obstacle_m - spec.transition_m;

    // Even spacing up to the transition, so that only the transition
    // quadrangle is short.
    let approach = ((transition_start - spec.start_m) / spec.step_m)
        .ceil()
        .max(1.0) as usize;
    let approach_step = (transition_start - spec.start_m) / approach as f64;
    let mut stations: Vec<f64> = (0..=approach)
        .map(|i| spec.start_m + i as f64 * approach_step)
        .collect();
    let mut s = spec.obstacle_m;
    while s < spec.end_m + 1e-9 {
        stations.push(s);
        s += spec.step_m;
    }
    let (mut left, mut right) = (Vec::new(), Vec::new());
    for &s in &stations {
        let (r_edge, l_edge) = if s <= transition_start {
            two_lane
        } else {
            one_lane
        };
        right.push(spec.point(s, r_edge));
        left.push(spec.point(s, l_edge));
    }
    let tube = DrivableTube {
        left,
        right,
        target_lane: spec.lane_centre(target),
    };

    let host = spec.lane_centre(0.0);
    let steady = steady_cornering(params, spec.speed_m_s, host.curvature_1_m())?;
    let line = |lateral: f64| -> Vec<Point> {
        let n = ((spec.end_m - spec.start_m) / spec.step_m).ceil() as usize;
        (0..=n)
            .map(|i| spec.point(spec.start_m + i as f64 * spec.step_m, lateral))
            .collect()
    };
    let (low, high) = (target.min(0.0) - half, target.max(0.0) + half);
    let lane_lines = vec![line(low), line((low + high) / 2.0), line(high)];
    let obstacle = spec.obstacle_footprint(spec.obstacle_m);
    Ok(Scenario {
        spec: spec.clone(),
        tube,
        initial_state: steady.state_at_origin(spec.speed_m_s),
        lane_lines,
        obstacle,
    })
}

/// The plain road before the obstacle is seen: both lanes along the whole
/// length, ending in the host lane (what a CIS trigger watches).
pub fn plain_road(spec: &RoadSpec) -> Result<DrivableTube, RoadError> {
    spec.check()?;
    let squeeze = VehicleParams::default().width_m / 2.0 + spec.margin_m;
    check_room(spec, squeeze)?;
    let half = spec.lane_width_m / 2.0;
    let target = spec.target_offset_m();
    let (right_edge, left_edge) = (
        target.min(0.0) - half + squeeze,
        target.max(0.0) + half - squeeze,
    );
    let n = ((spec.end_m - spec.start_m) / spec.step_m).ceil() as usize;
    let stations =
        (0..=n).map(|i| spec.start_m + i as f64 * (spec.end_m - spec.start_m) / n as f64);
    let (left, right) = stations
        .map(|s| (spec.point(s, left_edge), spec.point(s, right_edge)))
        .unzip();
    Ok(DrivableTube {
        left,
        right,
        target_lane: spec.lane_centre(0.0),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tube::{distance, DEFAULT_MAX_QUADRANGLES};

    fn radius(p: Point) -> f64 {
        p[0].hypot(p[1] + 500.0)
    }

    #[test]
    fn seed_tube_matches_the_reading_notes() {
        let scenario = generate(&RoadSpec::default(), &VehicleParams::default()).unwrap();
        let tube = &scenario.tube;
        tube.validate(DEFAULT_MAX_QUADRANGLES).unwrap();
        // Before the obstacle: right edge 499.60 m, left 504.10 m; after: 503.30 m.
        assert!((radius(tube.right[0]) - 499.60).abs() < 1e-9);
        assert!((radius(tube.left[0]) - 504.10).abs() < 1e-9);
        let last = tube.right.len() - 1;
        assert!((radius(tube.right[last]) - 503.30).abs() < 1e-9);
        assert!((radius(tube.left[last]) - 504.10).abs() < 1e-9);
        // The transition quadrangle is the only one of 1 m.
        let short: Vec<usize> = (0..tube.quadrangles())
            .filter(|&k| distance(tube.left[k], tube.left[k + 1]) < 1.5)
            .collect();
        assert_eq!(short.len(), 1);
        tube.check_start([0.0, 0.0], 35.0 * 3.0, 0.0).unwrap();
    }

    #[test]
    fn every_variant_generates_a_valid_tube() {
        for radius_m in [Some(500.0), Some(250.0), None] {
            for turn in [Turn::Right, Turn::Left] {
                for side in [LaneChangeSide::Outside, LaneChangeSide::Inside] {
                    let spec = RoadSpec {
                        radius_m,
                        turn,
                        side,
                        ..RoadSpec::default()
                    };
                    let scenario = generate(&spec, &VehicleParams::default()).unwrap();
                    scenario.tube.validate(DEFAULT_MAX_QUADRANGLES).unwrap();
                    scenario.tube.check_start([0.0, 0.0], 105.0, 0.0).unwrap();
                }
            }
        }
    }

    #[test]
    fn plain_road_is_valid_and_ends_in_the_host_lane() {
        let tube = plain_road(&RoadSpec::default()).unwrap();
        tube.validate(DEFAULT_MAX_QUADRANGLES).unwrap();
        assert_eq!(tube.target_lane, RoadSpec::default().lane_centre(0.0));
        let last = tube.right.len() - 1;
        assert!((radius(tube.right[last]) - 499.60).abs() < 1e-9);
    }

    #[test]
    fn the_heading_is_the_tangent_of_the_host_lane() {
        for radius_m in [Some(500.0), Some(60.0), None] {
            for turn in [Turn::Right, Turn::Left] {
                let spec = RoadSpec {
                    radius_m,
                    turn,
                    ..RoadSpec::default()
                };
                for s_m in [0.0, 55.0, 140.0] {
                    // The direction of a short chord centred on s_m.
                    let (a, b) = (spec.point(s_m - 1e-3, 0.0), spec.point(s_m + 1e-3, 0.0));
                    let chord_rad = (b[1] - a[1]).atan2(b[0] - a[0]);
                    let error_rad = crate::lane::wrap_angle(spec.heading_rad(s_m) - chord_rad);
                    assert!(error_rad.abs() < 1e-9, "{radius_m:?} {turn:?} {s_m}");
                }
            }
        }
    }

    #[test]
    fn outside_is_left_on_a_right_hand_curve() {
        let spec = RoadSpec::default();
        assert!(spec.target_offset_m() > 0.0);
        let inside = RoadSpec {
            side: LaneChangeSide::Inside,
            ..spec.clone()
        };
        assert!(inside.target_offset_m() < 0.0);
        let left_curve = RoadSpec {
            turn: Turn::Left,
            ..spec
        };
        assert!(left_curve.target_offset_m() < 0.0);
    }

    #[test]
    fn a_faster_car_gets_a_tube_that_covers_its_reach() {
        let seed = RoadSpec::default();
        assert_eq!(seed.clone().at_speed(35.0, 3.0), seed);
        let fast = seed.clone().at_speed(60.0, 3.0);
        assert_eq!(fast.speed_m_s, 60.0);
        let scenario = generate(&fast, &VehicleParams::default()).unwrap();
        scenario.tube.check_start([0.0, 0.0], 180.0, 0.0).unwrap();
        assert!(fast.end_m > seed.end_m);
    }

    #[test]
    fn bad_parameters_are_named() {
        let spec = RoadSpec {
            step_m: f64::NAN,
            ..RoadSpec::default()
        };
        let err = generate(&spec, &VehicleParams::default()).unwrap_err();
        assert!(err.to_string().contains("step_m"), "{err}");
    }
}
