//! Other road users and the candidate tubes they leave: one per
//! neighbouring lane of the road (and the host lane when the obstacle
//! leaves room beside it, or is beyond the reach), each cut where another
//! vehicle will be over the horizon, or dropped when the cut leaves no
//! room for the car's reach.
//!
//! Every vehicle keeps a constant speed along its lane. A cut covers the
//! vehicle's whole swept extent over the horizon, grown by the car's own
//! extent ahead of and behind its CG (the tube is the CG's) and the road's
//! margin: the car's CG outside it never touches the vehicle at any time
//! of the horizon, whatever the timing. The obstacle moves forwards only,
//! so the host lane from its present position on stays blocked, but for a
//! corridor beside a narrow obstacle.

use crate::body::BodyGeometry;
use crate::road::{generate, LaneChangeSide, RoadSpec, Turn};
use crate::tube::{DrivableTube, Point, DEFAULT_MAX_QUADRANGLES};
use crate::wire::{CandidateSide, CandidateTube};
use crate::VehicleParams;
use serde::Deserialize;

/// The planner's horizon, s: the span a cut covers.
pub const HORIZON_S: f64 = 3.0;
/// The vehicle length assumed when a scenario gives none, m.
pub const DEFAULT_VEHICLE_LENGTH_M: f64 = 4.6;

/// Another vehicle in a neighbouring lane (`[[vehicle]]` in a scenario).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OtherVehicle {
    pub lane: LaneChangeSide,
    /// Its centre's arc length along the host lane at time 0, from the
    /// car's start (negative: behind), m.
    pub position_m: f64,
    /// Its constant speed along its lane, m/s.
    pub speed_m_s: f64,
    #[serde(default = "default_length")]
    pub length_m: f64,
    /// When perception first sees it, s (a vehicle emerging from
    /// occlusion; 0: from the start). It moves all along.
    #[serde(default)]
    pub appears_s: f64,
}

fn default_length() -> f64 {
    DEFAULT_VEHICLE_LENGTH_M
}

impl OtherVehicle {
    /// Its centre at time `t_s`, arc length, m.
    pub fn position_at(&self, t_s: f64) -> f64 {
        self.position_m + self.speed_m_s * t_s
    }

    /// Its footprint at `t_s` on `road`: on its lane's centre, as wide as
    /// the car, corners front-left, rear-left, rear-right, front-right.
    pub fn footprint(&self, road: &RoadSpec, t_s: f64) -> [Point; 4] {
        let lane = RoadSpec {
            side: self.lane,
            ..road.clone()
        };
        let offset_m = lane.target_offset_m();
        let s = self.position_at(t_s);
        let (back, front) = (s - self.length_m / 2.0, s + self.length_m / 2.0);
        let half = VehicleParams::default().width_m / 2.0;
        [
            road.point(front, offset_m + half),
            road.point(back, offset_m + half),
            road.point(back, offset_m - half),
            road.point(front, offset_m - half),
        ]
    }
}

/// The road users besides the car: which neighbouring lanes exist, the
/// obstacle's speed and the other vehicles.
#[derive(Debug, Clone, PartialEq)]
pub struct Traffic {
    /// The neighbouring lanes, in order of preference (the first is the
    /// single-candidate consumer's tube).
    pub lanes: Vec<LaneChangeSide>,
    pub obstacle_speed_m_s: f64,
    pub vehicles: Vec<OtherVehicle>,
}

impl Traffic {
    /// One neighbouring lane, a stationary obstacle, nobody else: the seed.
    pub fn single(side: LaneChangeSide) -> Self {
        Self {
            lanes: vec![side],
            obstacle_speed_m_s: 0.0,
            vehicles: Vec::new(),
        }
    }

    /// Whether the tubes are those of today's single-lane road (the
    /// generator's, exactly).
    pub fn is_single(&self) -> bool {
        self.lanes.len() == 1 && self.obstacle_speed_m_s == 0.0 && self.vehicles.is_empty()
    }
}

/// Where the car is, as perception sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CarOnRoad {
    /// Its CG's arc length along the host lane, m.
    pub arc_m: f64,
    pub speed_m_s: f64,
}

/// The car's CG's arc length along the host lane of `spec`, m.
pub fn arc_along_host(spec: &RoadSpec, p: Point) -> f64 {
    match spec.radius_m {
        None => p[0],
        Some(r) => match spec.turn {
            Turn::Right => r * (std::f64::consts::FRAC_PI_2 - (p[1] + r).atan2(p[0])),
            Turn::Left => r * ((p[1] - r).atan2(p[0]) + std::f64::consts::FRAC_PI_2),
        },
    }
}

/// From the CG to the front and to the rear bumper, m.
pub fn car_extent_m() -> (f64, f64) {
    let params = VehicleParams::default();
    let body = BodyGeometry::default();
    (
        params.front_axle_m + body.front_overhang_m,
        params.rear_axle_m + body.rear_overhang_m,
    )
}

/// The arc-length interval of lane `side` the CG must avoid for the
/// vehicles in it over the horizon from `t_s`.
pub fn cuts(traffic: &Traffic, side: LaneChangeSide, t_s: f64, margin_m: f64) -> Vec<(f64, f64)> {
    let (front_m, rear_m) = car_extent_m();
    traffic
        .vehicles
        .iter()
        .filter(|v| v.lane == side && t_s + 1e-9 >= v.appears_s)
        .map(|v| {
            let (now, then) = (v.position_at(t_s), v.position_at(t_s + HORIZON_S));
            let half = v.length_m / 2.0;
            (
                now.min(then) - half - front_m - margin_m,
                now.max(then) + half + rear_m + margin_m,
            )
        })
        .collect()
}

/// How far ahead of the car a candidate must reach, m: the horizon at its
/// speed and a few stations (as `RoadSpec::at_speed`).
pub fn needed_reach_m(spec: &RoadSpec, car: &CarOnRoad) -> f64 {
    car.speed_m_s * HORIZON_S + 5.0 * spec.step_m
}

/// Every candidate tube at time `t_s` with the obstacle at `obstacle_m`
/// along the host lane (`spec` in the run's frame, its `end_m` the tube's
/// end). Candidates shorter than the car's reach are dropped and counted.
pub fn candidates(
    spec: &RoadSpec,
    traffic: &Traffic,
    obstacle_m: f64,
    t_s: f64,
    car: &CarOnRoad,
) -> (Vec<CandidateTube>, u32) {
    let mut out = Vec::new();
    let mut dropped = 0;
    let reach_m = car.arc_m + needed_reach_m(spec, car);
    for &lane in &traffic.lanes {
        let lane_spec = RoadSpec {
            side: lane,
            obstacle_m,
            ..spec.clone()
        };
        let blocked = cuts(traffic, lane, t_s, spec.margin_m);
        let tube = if blocked.is_empty() {
            generate(&lane_spec, &VehicleParams::default())
                .ok()
                .map(|s| (s.tube, spec.end_m))
        } else {
            cut_tube(&lane_spec, &blocked)
        };
        match tube {
            Some((tube, end_m)) if end_m >= reach_m => out.push(CandidateTube {
                side: match lane {
                    LaneChangeSide::Outside => CandidateSide::Outside,
                    LaneChangeSide::Inside => CandidateSide::Inside,
                },
                tube,
            }),
            _ => dropped += 1,
        }
    }
    // The host lane, when the obstacle leaves room in it for the car to
    // pass, or lies beyond the whole reach.
    let (front_m, _) = car_extent_m();
    let host_end_m = obstacle_m - front_m - spec.margin_m;
    let sweep_m = traffic.obstacle_speed_m_s.max(0.0) * HORIZON_S;
    let host = spec
        .host_lane_passage_m()
        .and_then(|passage| host_lane_pass(spec, obstacle_m, passage, sweep_m))
        .or_else(|| {
            (host_end_m >= reach_m)
                .then(|| host_tube(spec, host_end_m))
                .flatten()
        });
    if let Some(tube) = host {
        out.push(CandidateTube {
            side: CandidateSide::Host,
            tube,
        });
    }
    (out, dropped)
}

/// The host lane past an obstacle that leaves room beside it: the CG
/// keeps to `passage` (lateral interval, + left) from where the car's
/// front would reach the obstacle's rear until its rear has cleared the
/// obstacle's front (moved on by `sweep_m` over the horizon), each grown
/// by the road's margin, with a transition of `spec.transition_m` at
/// both ends; the host lane's full width elsewhere. Ends in the host lane.
pub fn host_lane_pass(
    spec: &RoadSpec,
    obstacle_m: f64,
    passage: (f64, f64),
    sweep_m: f64,
) -> Option<DrivableTube> {
    let (front_m, rear_m) = car_extent_m();
    let tr = spec.transition_m;
    let narrow_from = obstacle_m - front_m - spec.margin_m;
    let narrow_to = obstacle_m + crate::road::OBSTACLE_LENGTH_M + sweep_m + rear_m + spec.margin_m;
    let n = ((spec.end_m - spec.start_m) / spec.step_m).ceil() as usize;
    let regular = (0..=n).map(|i| spec.start_m + i as f64 * (spec.end_m - spec.start_m) / n as f64);
    let special = [narrow_from - tr, narrow_from, narrow_to, narrow_to + tr];
    let full = edges(spec, true, false);
    host_lane_tube(spec, with_stations(spec, regular, &special), |s| {
        let beside = s >= narrow_from - 1e-9 && s <= narrow_to + 1e-9;
        if beside {
            passage
        } else {
            full
        }
    })
}

/// The regular stations `regular` with the `special` ones inside the
/// tube's length added, the regular ones within half a transition of a
/// special one dropped (no sliver quadrangles), sorted.
fn with_stations(spec: &RoadSpec, regular: impl Iterator<Item = f64>, special: &[f64]) -> Vec<f64> {
    let tr = spec.transition_m;
    let special: Vec<f64> = special
        .iter()
        .copied()
        .filter(|s| (spec.start_m..=spec.end_m).contains(s))
        .collect();
    let mut stations: Vec<f64> = regular
        .filter(|s| special.iter().all(|p| (s - p).abs() > tr / 2.0))
        .chain(special.iter().copied())
        .collect();
    stations.sort_by(f64::total_cmp);
    stations.dedup_by(|a, b| (*a - *b).abs() < 1e-6);
    stations
}

/// A tube in the host lane over `stations`, the CG's lateral interval
/// (right, left; + left) at each given by `edges_at`, ending in the host
/// lane; `None` if it is invalid.
fn host_lane_tube(
    spec: &RoadSpec,
    stations: impl IntoIterator<Item = f64>,
    edges_at: impl Fn(f64) -> (f64, f64),
) -> Option<DrivableTube> {
    let (left, right) = stations
        .into_iter()
        .map(|s| {
            let (r, l) = edges_at(s);
            (spec.point(s, l), spec.point(s, r))
        })
        .unzip();
    let tube = DrivableTube {
        left,
        right,
        target_lane: spec.lane_centre(0.0),
    };
    tube.validate(DEFAULT_MAX_QUADRANGLES).ok()?;
    Some(tube)
}

/// The lateral interval (+ left, from the host lane's centre) of the CG in
/// the host lane, in lane `offset_m`, or in both.
fn edges(spec: &RoadSpec, host: bool, other: bool) -> (f64, f64) {
    let squeeze = VehicleParams::default().width_m / 2.0 + spec.margin_m;
    let half = spec.lane_width_m / 2.0;
    let target = spec.target_offset_m();
    match (host, other) {
        (true, true) => (
            target.min(0.0) - half + squeeze,
            target.max(0.0) + half - squeeze,
        ),
        (true, false) => (-half + squeeze, half - squeeze),
        _ => (target - half + squeeze, target + half - squeeze),
    }
}

/// The lane-change tube with the target lane cut at `blocked` (arc-length
/// intervals): each station gets the lanes free at it, a transition of
/// `spec.transition_m` ends at every cut, and the tube ends where no lane
/// is free. Returns the tube and the arc length it reaches, or `None` if
/// it is unusable.
fn cut_tube(spec: &RoadSpec, blocked: &[(f64, f64)]) -> Option<(DrivableTube, f64)> {
    let tr = spec.transition_m;
    let transition_start = spec.obstacle_m - tr;
    let mut special = vec![transition_start, spec.obstacle_m];
    for &(a, b) in blocked {
        special.extend([a - tr, a, b, b + tr]);
    }
    let n = ((spec.end_m - spec.start_m) / spec.step_m).ceil() as usize;
    let regular = (0..=n).map(|i| spec.start_m + i as f64 * spec.step_m);
    let stations = with_stations(spec, regular, &special);
    let free_other = |s: f64| blocked.iter().all(|&(a, b)| s < a - 1e-9 || s > b + 1e-9);
    let (mut left, mut right) = (Vec::new(), Vec::new());
    let mut end_m = spec.start_m;
    for &s in &stations {
        let host = s <= transition_start + 1e-9;
        let other = free_other(s);
        if !host && !other {
            break;
        }
        let (r, l) = edges(spec, host, other);
        right.push(spec.point(s, r));
        left.push(spec.point(s, l));
        end_m = s;
    }
    let tube = DrivableTube {
        left,
        right,
        target_lane: spec.lane_centre(spec.target_offset_m()),
    };
    tube.validate(DEFAULT_MAX_QUADRANGLES).ok()?;
    Some((tube, end_m))
}

/// The host lane up to the obstacle at `obstacle_m` (the single tube when
/// no candidate remains: what holding the lane may use).
pub fn host_lane_to(spec: &RoadSpec, obstacle_m: f64) -> Option<DrivableTube> {
    let (front_m, _) = car_extent_m();
    host_tube(spec, obstacle_m - front_m - spec.margin_m)
}

/// The host lane alone, from the tube's start to `end_m`, ending in the host lane.
fn host_tube(spec: &RoadSpec, end_m: f64) -> Option<DrivableTube> {
    let full = edges(spec, true, false);
    let n = ((end_m - spec.start_m) / spec.step_m).ceil().max(2.0) as usize;
    let stations = (0..=n).map(|i| spec.start_m + i as f64 * (end_m - spec.start_m) / n as f64);
    host_lane_tube(spec, stations, |_| full)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn three_lanes(vehicles: Vec<OtherVehicle>) -> Traffic {
        Traffic {
            lanes: vec![LaneChangeSide::Outside, LaneChangeSide::Inside],
            obstacle_speed_m_s: 0.0,
            vehicles,
        }
    }

    fn at_start() -> CarOnRoad {
        CarOnRoad {
            arc_m: 0.0,
            speed_m_s: 35.0,
        }
    }

    fn spec() -> RoadSpec {
        RoadSpec {
            end_m: 355.0,
            ..RoadSpec::default()
        }
    }

    #[test]
    fn free_lanes_give_the_generators_tubes() {
        let (tubes, dropped) = candidates(&spec(), &three_lanes(vec![]), 55.0, 0.0, &at_start());
        assert_eq!(dropped, 0);
        let sides: Vec<_> = tubes.iter().map(|c| c.side).collect();
        assert_eq!(sides, [CandidateSide::Outside, CandidateSide::Inside]);
        let seed = generate(&spec(), &VehicleParams::default()).unwrap().tube;
        assert_eq!(tubes[0].tube, seed);
    }

    #[test]
    fn a_car_alongside_drops_its_lane() {
        let alongside = OtherVehicle {
            lane: LaneChangeSide::Outside,
            position_m: 0.0,
            speed_m_s: 35.0,
            length_m: 4.6,
            appears_s: 0.0,
        };
        let (tubes, dropped) = candidates(
            &spec(),
            &three_lanes(vec![alongside]),
            55.0,
            0.0,
            &at_start(),
        );
        assert_eq!(dropped, 1);
        assert_eq!(tubes.len(), 1);
        assert_eq!(tubes[0].side, CandidateSide::Inside);
    }

    #[test]
    fn a_car_far_behind_only_narrows_the_approach() {
        // At 20 m/s from 60 m behind it sweeps -60..0 m over the horizon:
        // with its length, the car's extent and the margin, the tube is
        // the host lane alone up to 5.6 m ahead.
        let behind = OtherVehicle {
            lane: LaneChangeSide::Outside,
            position_m: -60.0,
            speed_m_s: 20.0,
            length_m: 4.6,
            appears_s: 0.0,
        };
        let blocked = cuts(
            &three_lanes(vec![behind]),
            LaneChangeSide::Outside,
            0.0,
            0.5,
        );
        let (a, b) = blocked[0];
        assert!((a - (-60.0 - 2.3 - 2.46 - 0.5)).abs() < 1e-9, "{a}");
        assert!((b - (2.3 + 2.807 + 0.5)).abs() < 1e-9, "{b}");
        let (tubes, dropped) =
            candidates(&spec(), &three_lanes(vec![behind]), 55.0, 0.0, &at_start());
        assert_eq!((dropped, tubes.len()), (0, 2));
        let outside = &tubes[0].tube;
        outside.check_start([0.0, 0.0], 105.0, 0.0).unwrap();
        // Two metres behind the car the CG may not leave the host lane.
        let host_edge = spec().point(-2.0, 3.7 / 2.0 - 1.45 + 0.1);
        assert!(outside.distance_outside(host_edge) > 0.0);
        let ahead = spec().point(10.0, 3.7 / 2.0 - 1.45 + 0.1);
        assert!(outside.distance_outside(ahead) <= 0.0);
    }

    #[test]
    fn a_far_obstacle_leaves_the_host_lane() {
        let (tubes, _) = candidates(&spec(), &three_lanes(vec![]), 130.0, 0.0, &at_start());
        let host = tubes
            .iter()
            .find(|c| c.side == CandidateSide::Host)
            .unwrap();
        host.tube.check_start([0.0, 0.0], 105.0, 0.0).unwrap();
        let (near, _) = candidates(&spec(), &three_lanes(vec![]), 55.0, 0.0, &at_start());
        assert!(near.iter().all(|c| c.side != CandidateSide::Host));
    }

    /// An obstacle 0.6 m wide at the host lane's right edge leaves the car
    /// (1.9 m wide, 0.5 m margins) a 0.15 m corridor for its CG on the left.
    fn narrow_obstacle(width_m: f64, offset_m: f64) -> RoadSpec {
        RoadSpec {
            obstacle_width_m: Some(width_m),
            obstacle_offset_m: offset_m,
            ..spec()
        }
    }

    #[test]
    fn an_obstacle_that_leaves_room_gives_a_pass_in_the_host_lane() {
        let road = narrow_obstacle(0.6, -1.5);
        assert_eq!(road.host_lane_passage_m(), Some((0.25, 1.85 - 1.45)));
        let (tubes, _) = candidates(&road, &three_lanes(vec![]), 55.0, 0.0, &at_start());
        let sides: Vec<_> = tubes.iter().map(|c| c.side).collect();
        assert_eq!(
            sides,
            [
                CandidateSide::Outside,
                CandidateSide::Inside,
                CandidateSide::Host
            ]
        );
        let host = &tubes[2].tube;
        host.check_start([0.0, 0.0], 105.0, 0.0).unwrap();
        let inside = |s: f64, lateral: f64| host.distance_outside(road.point(s, lateral)) <= 0.0;
        // The full lane before and after; beside the obstacle only the
        // corridor, from the front bumper reaching its rear (2.46 m + the
        // margin) to the rear bumper clearing its front.
        let (front_m, rear_m) = car_extent_m();
        assert!(inside(30.0, 0.0) && inside(30.0, -0.4));
        for s in [55.0 - front_m - 0.4, 57.0, 59.0 + rear_m + 0.4] {
            assert!(inside(s, 0.32), "corridor at {s}");
            assert!(
                !inside(s, 0.2) && !inside(s, -0.3),
                "only the corridor at {s}"
            );
        }
        assert!(inside(59.0 + rear_m + 0.5 + 1.1, 0.0));
        assert!(inside(120.0, -0.4));
        assert_eq!(host.target_lane, road.lane_centre(0.0));
        // A wider one leaves no room: no host candidate ahead of the reach.
        let road = narrow_obstacle(1.2, -1.25);
        assert_eq!(road.host_lane_passage_m(), None);
        let (tubes, _) = candidates(&road, &three_lanes(vec![]), 55.0, 0.0, &at_start());
        assert!(tubes.iter().all(|c| c.side != CandidateSide::Host));
    }

    #[test]
    fn a_corridor_too_narrow_to_pass_leaves_a_far_obstacle_s_host_lane() {
        // 0.799 m wide at the edge: a 1 mm corridor, no room to pass.
        let road = RoadSpec {
            end_m: 600.0,
            ..narrow_obstacle(0.799, -1.4505)
        };
        assert_eq!(road.host_lane_passage_m(), None);
        let (tubes, _) = candidates(&road, &three_lanes(vec![]), 300.0, 0.0, &at_start());
        let host = tubes.iter().find(|c| c.side == CandidateSide::Host);
        assert!(host.is_some(), "the obstacle is beyond the reach");
    }

    #[test]
    fn a_moving_obstacle_s_pass_covers_where_it_drives_over_the_horizon() {
        let road = narrow_obstacle(0.6, 1.5);
        let traffic = Traffic {
            obstacle_speed_m_s: 10.0,
            ..three_lanes(vec![])
        };
        let (tubes, _) = candidates(&road, &traffic, 55.0, 0.0, &at_start());
        let host = &tubes
            .iter()
            .find(|c| c.side == CandidateSide::Host)
            .unwrap()
            .tube;
        // Beside it at its last position of the horizon (85-89 m): only on the right.
        let (_, rear_m) = car_extent_m();
        assert!(host.distance_outside(road.point(89.0 + rear_m + 0.4, 0.0)) > 0.0);
        assert!(host.distance_outside(road.point(89.0 + rear_m + 0.4, -0.32)) <= 0.0);
    }

    #[test]
    fn the_arc_of_a_point_on_the_host_lane() {
        let spec = spec();
        for s in [0.0, 20.0, 100.0] {
            assert!((arc_along_host(&spec, spec.point(s, 1.0)) - s).abs() < 1e-9);
        }
        let left = RoadSpec {
            turn: Turn::Left,
            ..spec.clone()
        };
        assert!((arc_along_host(&left, left.point(30.0, -1.0)) - 30.0).abs() < 1e-9);
    }

    #[test]
    fn a_vehicles_footprint_sits_on_its_lane_where_its_speed_takes_it() {
        let car = OtherVehicle {
            lane: LaneChangeSide::Inside,
            position_m: 10.0,
            speed_m_s: 20.0,
            length_m: 4.6,
            appears_s: 0.0,
        };
        let road = spec();
        // On the seed's right-hand curve the inside lane is to the right.
        let corners = car.footprint(&road, 0.5);
        let half = VehicleParams::default().width_m / 2.0;
        assert_eq!(corners[0], road.point(20.0 + 2.3, -3.7 + half));
        assert_eq!(corners[2], road.point(20.0 - 2.3, -3.7 - half));
        assert!((arc_along_host(&road, corners[1]) - (20.0 - 2.3)).abs() < 1e-9);
    }
}
