//! What one closed-loop run is judged by, on the plant's true (noise-free)
//! states: the CG against the squeezed tube, the body against the painted
//! road edges, the obstacle and the other vehicles' true positions, the
//! peak slips, and whether the car spun.
//!
//! Spin: at any sample the body slip angle `|atan(v/u)|` exceeds
//! [`SPIN_BODY_SLIP_DEG`], or the heading differs from the lane's tangent
//! by more than [`SPIN_HEADING_ERROR_DEG`]. A lane change at the seed's
//! speed needs about 1 deg and 3 deg of them; beyond these the car is
//! sliding or turned across the road, and no steering plan recovers it.

use cis_core::body::{line_clearance, polygon_clearance, BodyGeometry, KeepSide};
use cis_core::lane::wrap_angle;
use cis_core::model::slip_angles_rad;
use cis_core::perception::TubeSchedule;
use cis_core::road::{generate, RoadSpec, Scenario};
use cis_core::state::{StateVector, U, V, X, Y};
use cis_core::traffic::host_lane_pass;
use cis_core::tube::Point;
use cis_core::VehicleParams;
use serde::{Deserialize, Serialize};

pub const SPIN_BODY_SLIP_DEG: f64 = 15.0;
pub const SPIN_HEADING_ERROR_DEG: f64 = 30.0;
/// The CG counts as inside the squeezed tube within this, m.
pub const CG_INSIDE_TOLERANCE_M: f64 = 0.01;
/// The planner's hard slip limit, deg (reported, not a pass criterion).
pub const SLIP_LIMIT_DEG: f64 = 8.0;

/// The commands a run received, by kind.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct CommandCounts {
    pub plan: u64,
    pub shifted: u64,
    pub fallback: u64,
    pub cruise: u64,
    /// Soft-constrained recovery commands (the car outside the tube, or no feasible plan).
    #[serde(default)]
    pub recovery: u64,
    /// Braking-only commands (the decision layer's `brake`).
    #[serde(default)]
    pub brake: u64,
    pub brake_requests: u64,
}

/// One run's figures; distances in metres, angles in degrees.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RunMetrics {
    pub peak_front_slip_deg: f64,
    pub peak_rear_slip_deg: f64,
    /// Largest distance of the CG outside the squeezed tube (<= 0: inside).
    pub worst_cg_outside_m: f64,
    /// Smallest clearance of the body from the painted road edges.
    pub body_road_clearance_m: f64,
    /// Smallest clearance of the body from the obstacle.
    pub body_obstacle_clearance_m: f64,
    pub peak_body_slip_deg: f64,
    pub peak_heading_error_deg: f64,
    pub spin: bool,
    pub commands: CommandCounts,
    /// Cycles whose jittered tube was invalid (the exact one was used).
    pub rejected_jitter: u64,
    /// Smallest clearance of the body from the other vehicles (none: no
    /// other vehicles).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub body_traffic_clearance_m: Option<f64>,
}

/// The pass criteria, each counted in the summary.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Criteria {
    pub cg_inside_tube: bool,
    pub body_on_road: bool,
    pub body_clear_of_obstacle: bool,
    pub no_spin: bool,
    pub slip_within_limit: bool,
    /// The body never touched another vehicle (none: no other vehicles).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub body_clear_of_traffic: Option<bool>,
}

impl RunMetrics {
    pub fn peak_slip_deg(&self) -> f64 {
        self.peak_front_slip_deg.max(self.peak_rear_slip_deg)
    }

    pub fn criteria(&self) -> Criteria {
        Criteria {
            cg_inside_tube: self.worst_cg_outside_m <= CG_INSIDE_TOLERANCE_M,
            body_on_road: self.body_road_clearance_m >= 0.0,
            body_clear_of_obstacle: self.body_obstacle_clearance_m >= 0.0,
            no_spin: !self.spin,
            slip_within_limit: self.peak_slip_deg() <= SLIP_LIMIT_DEG,
            body_clear_of_traffic: self.body_traffic_clearance_m.map(|c| c >= 0.0),
        }
    }

    /// A run passes when the CG stayed in the tube, the body on the road and
    /// off the obstacle and the other vehicles, and the car did not spin
    /// (the targets; the slip limit is reported beside them).
    pub fn passed(&self) -> bool {
        let c = self.criteria();
        c.cg_inside_tube
            && c.body_on_road
            && c.body_clear_of_obstacle
            && c.no_spin
            && c.body_clear_of_traffic != Some(false)
    }
}

/// What a run is judged against.
pub struct Surroundings<'a> {
    /// The lanes the run may use, each a lane change's scenario: the CG
    /// must be inside one's tube (or the host pass's), the body on one's
    /// road. With `host_pass`, at least one of the two.
    pub lanes: Vec<&'a Scenario>,
    /// The pass beside the obstacle in the host lane, when the run took it
    /// (the first lane's scenario with the pass's tube). With no lane
    /// change, the first lane.
    pub host_pass: Option<&'a Scenario>,
    /// With a scenario file's perception: the obstacle where it is at each
    /// sample (it may move: then each lane's tube is the one with the
    /// obstacle there) and the other vehicles' true positions.
    pub schedule: Option<&'a TubeSchedule>,
}

/// Judges the true trajectory `states` of a run on `scenario` (its tube
/// unjittered) for a plant with `params` and `body`.
pub fn judge(
    states: &[StateVector],
    params: &VehicleParams,
    body: &BodyGeometry,
    scenario: &Scenario,
    commands: CommandCounts,
) -> RunMetrics {
    let around = Surroundings {
        lanes: vec![scenario],
        host_pass: None,
        schedule: None,
    };
    judge_in(states, params, body, &around, commands)
}

/// Judges `states` (one every [`crate::closed_loop::STEP_S`] from time 0)
/// against `around`.
pub fn judge_in(
    states: &[StateVector],
    params: &VehicleParams,
    body: &BodyGeometry,
    around: &Surroundings<'_>,
    commands: CommandCounts,
) -> RunMetrics {
    let judged: Vec<&Scenario> = around
        .lanes
        .iter()
        .copied()
        .chain(around.host_pass)
        .collect();
    let first = *judged
        .first()
        .expect("a run is judged against at least one lane or the host pass");
    let containments: Vec<_> = judged.iter().map(|l| l.tube.containment()).collect();
    let edges: Vec<_> = judged.iter().map(|l| road_edges(l)).collect();
    let vehicles = around
        .schedule
        .map_or(&[][..], |s| &s.traffic().vehicles[..]);
    let moving = around
        .schedule
        .filter(|s| s.traffic().obstacle_speed_m_s != 0.0);
    let mut m = RunMetrics {
        peak_front_slip_deg: 0.0,
        peak_rear_slip_deg: 0.0,
        worst_cg_outside_m: f64::NEG_INFINITY,
        body_road_clearance_m: f64::INFINITY,
        body_obstacle_clearance_m: f64::INFINITY,
        peak_body_slip_deg: 0.0,
        peak_heading_error_deg: 0.0,
        spin: false,
        commands,
        rejected_jitter: 0,
        body_traffic_clearance_m: (!vehicles.is_empty()).then_some(f64::INFINITY),
    };
    for (i, state) in states.iter().enumerate() {
        let t_s = i as f64 * crate::closed_loop::STEP_S;
        let [front, rear] = slip_angles_rad(params, state);
        m.peak_front_slip_deg = m.peak_front_slip_deg.max(front.to_degrees().abs());
        m.peak_rear_slip_deg = m.peak_rear_slip_deg.max(rear.to_degrees().abs());
        let cg = [state[X], state[Y]];
        let outside = match moving {
            Some(schedule) => distance_outside_moving(around, schedule, t_s, cg),
            None => containments
                .iter()
                .map(|c| c.distance_outside(cg))
                .fold(f64::INFINITY, f64::min),
        };
        m.worst_cg_outside_m = m.worst_cg_outside_m.max(outside);
        let corners = body.footprint(params, state);
        // On the road of some lane the run may use.
        let road = edges
            .iter()
            .map(|(right_edge, left_edge)| {
                line_clearance(&corners, right_edge, KeepSide::Left).min(line_clearance(
                    &corners,
                    left_edge,
                    KeepSide::Right,
                ))
            })
            .fold(f64::NEG_INFINITY, f64::max);
        m.body_road_clearance_m = m.body_road_clearance_m.min(road);
        let obstacle = match around.schedule {
            Some(s) => s.road().obstacle_footprint(s.obstacle_at(t_s)),
            None => first.obstacle,
        };
        m.body_obstacle_clearance_m = m
            .body_obstacle_clearance_m
            .min(polygon_clearance(&corners, &obstacle));
        if let (Some(smallest), Some(s)) = (&mut m.body_traffic_clearance_m, around.schedule) {
            for v in vehicles {
                *smallest = smallest.min(polygon_clearance(&corners, &v.footprint(s.road(), t_s)));
            }
        }
        let body_slip = (state[V] / state[U]).atan();
        let course_error = first
            .tube
            .target_lane
            .terminal_residuals(state)
            .course_error_rad;
        let heading_error = wrap_angle(course_error - body_slip);
        m.peak_body_slip_deg = m.peak_body_slip_deg.max(body_slip.to_degrees().abs());
        m.peak_heading_error_deg = m
            .peak_heading_error_deg
            .max(heading_error.to_degrees().abs());
    }
    // A NaN state (a diverged plant) counts as every failure.
    let nan = states.iter().any(|s| s.iter().any(|v| !v.is_finite()));
    if nan {
        m.worst_cg_outside_m = f64::INFINITY;
        m.body_road_clearance_m = f64::NEG_INFINITY;
        m.body_obstacle_clearance_m = f64::NEG_INFINITY;
        if let Some(c) = &mut m.body_traffic_clearance_m {
            *c = f64::NEG_INFINITY;
        }
    }
    m.spin = nan
        || m.peak_body_slip_deg > SPIN_BODY_SLIP_DEG
        || m.peak_heading_error_deg > SPIN_HEADING_ERROR_DEG;
    m
}

/// With a moving obstacle: the CG's distance outside the nearest of the
/// lanes' tubes (and the host pass's) generated with the obstacle where it
/// is at `t_s`, as perception generates a free lane's tube each cycle. A tube that cannot
/// be generated counts as infinitely far (the run fails, not passes).
fn distance_outside_moving(
    around: &Surroundings<'_>,
    schedule: &TubeSchedule,
    t_s: f64,
    cg: Point,
) -> f64 {
    let road = schedule.road_at(t_s);
    let lanes = around.lanes.iter().map(|lane| {
        let spec = RoadSpec {
            side: lane.spec.side,
            ..road.clone()
        };
        generate(&spec, &VehicleParams::default())
            .map(|s| s.tube)
            .ok()
    });
    let host_pass = around.host_pass.map(|_| {
        road.host_lane_passage_m()
            .and_then(|passage| host_lane_pass(&road, road.obstacle_m, passage, 0.0))
    });
    lanes
        .chain(host_pass)
        .map(|tube| tube.map_or(f64::INFINITY, |t| t.containment().distance_outside(cg)))
        .fold(f64::INFINITY, f64::min)
}

/// The outermost painted lines: the right edge (the road on its left) and
/// the left edge. `Scenario::lane_lines` lists them right to left.
fn road_edges(scenario: &Scenario) -> (&[[f64; 2]], &[[f64; 2]]) {
    let lines = &scenario.lane_lines;
    (&lines[0], &lines[lines.len() - 1])
}

#[cfg(test)]
mod tests {
    use super::*;
    use cis_core::road::{generate, RoadSpec};
    use cis_core::state::PSI;

    fn seed() -> Scenario {
        generate(&RoadSpec::default(), &VehicleParams::default()).unwrap()
    }

    fn straight() -> Scenario {
        let spec = RoadSpec {
            radius_m: None,
            ..RoadSpec::default()
        };
        generate(&spec, &VehicleParams::default()).unwrap()
    }

    fn judge_states(scenario: &Scenario, states: &[StateVector]) -> RunMetrics {
        judge(
            states,
            &VehicleParams::default(),
            &BodyGeometry::default(),
            scenario,
            CommandCounts::default(),
        )
    }

    #[test]
    fn the_start_is_inside_with_the_body_clear() {
        let scenario = straight();
        let m = judge_states(&scenario, &[scenario.initial_state]);
        // The CG on the host lane's centre: the edge squeezed by 1.45 m is
        // 1.85 - 1.45 m to its right.
        assert!((m.worst_cg_outside_m + 0.4).abs() < 1e-9, "{m:?}");
        // Half a lane less half the body from the right edge.
        assert!(
            (m.body_road_clearance_m - (1.85 - 0.951)).abs() < 1e-9,
            "{m:?}"
        );
        // The obstacle's back is 55 m ahead, the bumper 2.46 m ahead of the CG.
        assert!((m.body_obstacle_clearance_m - 52.54).abs() < 1e-9, "{m:?}");
        assert!(!m.spin && m.passed());
        let seed = seed();
        assert!(judge_states(&seed, &[seed.initial_state]).passed());
    }

    #[test]
    fn a_body_in_the_obstacle_overlaps_by_its_depth() {
        let scenario = straight();
        let mut state = scenario.initial_state;
        // The front bumper 0.3 m into the obstacle's back.
        state[X] = 55.0 - 2.46 + 0.3;
        let m = judge_states(&scenario, &[state]);
        assert!((m.body_obstacle_clearance_m + 0.3).abs() < 1e-9, "{m:?}");
        assert!(!m.criteria().body_clear_of_obstacle && !m.passed());
    }

    #[test]
    fn a_body_touching_the_road_edge_has_zero_clearance() {
        // Straight road: the right edge is y = -1.85. Put the body's right
        // side on it, heading along the road.
        let scenario = straight();
        let mut state = scenario.initial_state;
        state[Y] = -1.85 + 0.951;
        let m = judge(
            &[state],
            &VehicleParams::default(),
            &BodyGeometry::default(),
            &scenario,
            CommandCounts::default(),
        );
        assert!(m.body_road_clearance_m.abs() < 1e-12, "{m:?}");
        assert!(m.criteria().body_on_road);
        // The tube is squeezed by the margin too: the CG is 0.5 m beyond it
        // (less the 1 mm by which the body is wider than the model's car).
        assert!((m.worst_cg_outside_m - 0.499).abs() < 1e-9, "{m:?}");
        // 10 cm further right is a 10 cm overlap.
        state[Y] -= 0.1;
        let m = judge(
            &[state],
            &VehicleParams::default(),
            &BodyGeometry::default(),
            &scenario,
            CommandCounts::default(),
        );
        assert!((m.body_road_clearance_m + 0.1).abs() < 1e-12, "{m:?}");
        assert!((m.worst_cg_outside_m - 0.599).abs() < 1e-9, "{m:?}");
        assert!(!m.criteria().body_on_road && !m.criteria().cg_inside_tube);
    }

    #[test]
    fn a_car_turned_across_the_road_spun() {
        let scenario = seed();
        let mut state = scenario.initial_state;
        state[PSI] += 35f64.to_radians();
        let m = judge(
            &[scenario.initial_state, state],
            &VehicleParams::default(),
            &BodyGeometry::default(),
            &scenario,
            CommandCounts::default(),
        );
        assert!(m.spin && !m.passed(), "{m:?}");
        assert!((m.peak_heading_error_deg - 35.0).abs() < 1.0);
    }
}
