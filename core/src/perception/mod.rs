//! The tubes perception publishes, cycle by cycle: the plain road until
//! the obstacle appears, then one candidate tube per lane change the other
//! road users leave open (`crate::traffic`). `perception-stub` publishes
//! them; `cis campaign` perceives the same in process. No transport here.

pub mod inputs;

use std::borrow::Cow;

use crate::jitter::{jittered_tube, offset_edges, JitterDraw, JitterError, JitterSettings};
use crate::road::{generate, plain_road, RoadSpec};
use crate::traffic::{self, CarOnRoad, Traffic};
use crate::tube::DEFAULT_MAX_QUADRANGLES;
use crate::wire::{
    self, CandidateTube, Header, ObstacleTrack, TubeMsg, MAX_MESSAGE_BYTES, WIRE_VERSION,
};
use crate::{DrivableTube, VehicleParams};
use inputs::{check_traffic, compact, ScenarioError, TrafficNames};

/// How far the published tube reaches past the obstacle, m: the car re-plans
/// a 105 m horizon from wherever it is for several seconds.
pub const TUBE_LENGTH_PAST_OBSTACLE_M: f64 = 300.0;

/// The tubes of a run: the plain road until the obstacle appears, then the
/// lane-change tubes with the obstacle `obstacle_m` ahead of where a car
/// cruising from the origin then is, one per candidate lane.
#[derive(Debug, Clone)]
pub struct TubeSchedule {
    pub appears_s: f64,
    /// The road in the run's frame (the obstacle where the car meets it).
    road: RoadSpec,
    plain: DrivableTube,
    with_obstacle: DrivableTube,
    jitter: JitterSettings,
    traffic: Traffic,
}

/// The tube perceived in one cycle.
#[derive(Debug, Clone)]
pub struct Perceived<'a> {
    pub tube: Cow<'a, DrivableTube>,
    pub obstacle_present: bool,
    /// Why this cycle's jittered tube was unusable (the exact one is used).
    pub jitter_failure: Option<JitterError>,
    /// The candidate lane changes (empty before the obstacle).
    pub candidates: Vec<CandidateTube>,
    /// Lanes dropped this cycle: other vehicles leave no room for the reach.
    pub dropped_candidates: u32,
    pub obstacle: Option<ObstacleTrack>,
}

impl TubeSchedule {
    pub fn new(spec: &RoadSpec, appears_s: f64) -> Result<Self, ScenarioError> {
        if !(appears_s.is_finite() && appears_s >= 0.0) {
            return Err(ScenarioError::AppearTime(appears_s));
        }
        let travelled = spec.speed_m_s * appears_s;
        // Long enough for a closed loop that re-plans 3 s ahead for several seconds.
        let end_m = spec
            .end_m
            .max(spec.obstacle_m + TUBE_LENGTH_PAST_OBSTACLE_M)
            + travelled;
        let shifted = RoadSpec {
            obstacle_m: spec.obstacle_m + travelled,
            end_m,
            ..spec.clone()
        };
        let plain = plain_road(&shifted)?;
        let with_obstacle = generate(&shifted, &VehicleParams::default())?.tube;
        for tube in [&plain, &with_obstacle] {
            check_publishable(&[tube], spec, appears_s)?;
        }
        let schedule = Self {
            appears_s,
            traffic: Traffic::single(spec.side),
            road: shifted,
            plain,
            with_obstacle,
            jitter: JitterSettings::default(),
        };
        schedule.check_candidates()?;
        Ok(schedule)
    }

    /// The message with every candidate at the appearance (the longest:
    /// free lanes) must fit the wire.
    fn check_candidates(&self) -> Result<(), ScenarioError> {
        let free = Traffic {
            vehicles: Vec::new(),
            ..self.traffic.clone()
        };
        let car = self.cruising_car(self.appears_s);
        let (tubes, _) = traffic::candidates(
            &self.road,
            &free,
            self.road.obstacle_m,
            self.appears_s,
            &car,
        );
        let mut all: Vec<&DrivableTube> = vec![&self.plain];
        all.extend(tubes.iter().map(|c| &c.tube));
        check_publishable(&all, &self.road, self.appears_s)
    }

    /// Jitters the perceived tubes from cycle to cycle (checked first).
    pub fn with_jitter(mut self, jitter: JitterSettings) -> Result<Self, ScenarioError> {
        jitter.check()?;
        self.jitter = jitter;
        Ok(self)
    }

    /// The road's lanes, the obstacle's speed and the other vehicles
    /// (checked; `names` says how the user gave them). The message with
    /// every candidate must fit the wire.
    pub fn with_traffic(
        mut self,
        traffic: Traffic,
        names: &TrafficNames,
    ) -> Result<Self, ScenarioError> {
        check_traffic(&traffic, names)?;
        self.traffic = traffic;
        self.check_candidates()?;
        Ok(self)
    }

    pub fn jitter(&self) -> &JitterSettings {
        &self.jitter
    }

    pub fn traffic(&self) -> &Traffic {
        &self.traffic
    }

    /// Where a car cruising at the road's speed from the origin is at `t_s`.
    pub fn cruising_car(&self, t_s: f64) -> CarOnRoad {
        CarOnRoad {
            arc_m: self.road.speed_m_s * t_s,
            speed_m_s: self.road.speed_m_s,
        }
    }

    /// The tube perceived in `cycle`, at simulated time `t_s`, for a car
    /// cruising from the origin.
    pub fn perceived(&self, t_s: f64, cycle: u64) -> Perceived<'_> {
        self.perceived_for(t_s, cycle, &self.cruising_car(t_s))
    }

    /// The tubes perceived in `cycle`, at simulated time `t_s`, for the car
    /// at `car`: the exact ones, or with the cycle's jitter (a pure
    /// function of the seed and cycle). With several candidates the draw
    /// moves the obstacle's cut of every candidate and offsets every
    /// candidate's edges alike (a lane the moved cut leaves short of the
    /// reach is dropped and counted as such); the obstacle's track stays
    /// the tracker's, as with one tube.
    pub fn perceived_for(&self, t_s: f64, cycle: u64, car: &CarOnRoad) -> Perceived<'_> {
        let (exact, obstacle_present) = self.at(t_s);
        let mut perceived = Perceived {
            tube: Cow::Borrowed(exact),
            obstacle_present,
            jitter_failure: None,
            candidates: Vec::new(),
            dropped_candidates: 0,
            obstacle: None,
        };
        let draw = (!self.jitter.is_off()).then(|| self.jitter.draw(cycle));
        // An obstacle that leaves room in the host lane adds that lane's
        // candidate: the several-candidate path.
        let single = self.traffic.is_single() && self.road.host_lane_passage_m().is_none();
        if let Some(draw) = draw.as_ref().filter(|_| single || !obstacle_present) {
            match jittered_tube(&self.road, obstacle_present, draw) {
                Ok(tube) => perceived.tube = Cow::Owned(tube),
                Err(e) => perceived.jitter_failure = Some(e),
            }
        }
        if !obstacle_present {
            return perceived;
        }
        let obstacle_m = self.obstacle_at(t_s);
        // In the run's frame, as the tube's points.
        perceived.obstacle = Some(ObstacleTrack::on_host_lane(
            &self.road,
            obstacle_m,
            car.arc_m,
            self.traffic.obstacle_speed_m_s,
        ));
        if single {
            // Today's tube, exactly (jittered or not).
            perceived.candidates = vec![CandidateTube {
                side: side_of(self.road.side),
                tube: perceived.tube.clone().into_owned(),
            }];
            return perceived;
        }
        let road = self.road_at(t_s);
        let cut_m = obstacle_m + draw.map_or(0.0, |d| d.obstacle_m);
        let (mut candidates, dropped) = traffic::candidates(&road, &self.traffic, cut_m, t_s, car);
        if let Some(draw) = &draw {
            perceived.jitter_failure = jitter_candidates(&mut candidates, draw);
        }
        perceived.tube = match candidates.first() {
            Some(first) => Cow::Owned(first.tube.clone()),
            None => traffic::host_lane_to(&road, cut_m)
                .map(Cow::Owned)
                .unwrap_or(perceived.tube),
        };
        perceived.candidates = candidates;
        perceived.dropped_candidates = dropped;
        perceived
    }

    /// The obstacle's arc length along the host lane at `t_s` (it moves
    /// from its appearance on), m.
    pub fn obstacle_at(&self, t_s: f64) -> f64 {
        self.road.obstacle_m + self.traffic.obstacle_speed_m_s * (t_s - self.appears_s).max(0.0)
    }

    /// The road in the run's frame with the obstacle where it is at `t_s`,
    /// the road's end moved on as far: what each cycle's tubes are cut from.
    pub fn road_at(&self, t_s: f64) -> RoadSpec {
        let obstacle_m = self.obstacle_at(t_s);
        RoadSpec {
            obstacle_m,
            end_m: self.road.end_m + (obstacle_m - self.road.obstacle_m),
            ..self.road.clone()
        }
    }

    /// The road in the run's frame.
    pub fn road(&self) -> &RoadSpec {
        &self.road
    }

    /// The tube at simulated time `t_s` and whether it holds the obstacle.
    pub fn at(&self, t_s: f64) -> (&DrivableTube, bool) {
        if t_s + 1e-9 >= self.appears_s {
            (&self.with_obstacle, true)
        } else {
            (&self.plain, false)
        }
    }

    pub fn with_obstacle(&self) -> &DrivableTube {
        &self.with_obstacle
    }
}

/// Offsets every candidate's edges by `draw`; a candidate whose jittered
/// tube is invalid keeps its exact edges, and the first such error is
/// returned (counted by the caller, as with one tube).
fn jitter_candidates(candidates: &mut [CandidateTube], draw: &JitterDraw) -> Option<JitterError> {
    let mut failure = None;
    for candidate in candidates {
        let tube = offset_edges(&candidate.tube, draw.left_edge_m, draw.right_edge_m);
        match tube.validate(DEFAULT_MAX_QUADRANGLES) {
            Ok(()) => candidate.tube = tube,
            Err(e) => {
                failure.get_or_insert(JitterError::Tube(e));
            }
        }
    }
    failure
}

fn side_of(side: crate::road::LaneChangeSide) -> wire::CandidateSide {
    match side {
        crate::road::LaneChangeSide::Outside => wire::CandidateSide::Outside,
        crate::road::LaneChangeSide::Inside => wire::CandidateSide::Inside,
    }
}

/// Checks that the tubes are valid and fit one wire message together, as
/// the planner and the transport will judge them: better at start-up than
/// at the first state.
fn check_publishable(
    tubes: &[&DrivableTube],
    spec: &RoadSpec,
    appears_s: f64,
) -> Result<(), ScenarioError> {
    let inputs = || {
        format!(
            "an obstacle at {} m appearing at {} s",
            compact(spec.obstacle_m),
            compact(appears_s)
        )
    };
    for tube in tubes {
        tube.validate(DEFAULT_MAX_QUADRANGLES)
            .map_err(|e| ScenarioError::InvalidTube {
                inputs: inputs(),
                reason: e.to_string(),
            })?;
    }
    let Some(first) = tubes.first() else {
        return Ok(());
    };
    let message = TubeMsg {
        header: Header {
            version: WIRE_VERSION,
            sequence: u64::MAX,
            publisher_id: u32::MAX,
            stamp_ns: u64::MAX,
        },
        tube: (*first).clone(),
        obstacle_present: true,
        cycle: u64::MAX,
        // The single tube goes out as the first candidate too.
        candidates: tubes
            .iter()
            .map(|t| CandidateTube {
                side: wire::CandidateSide::Outside,
                tube: (*t).clone(),
            })
            .collect(),
        obstacle: Some(ObstacleTrack {
            distance_m: f64::MAX,
            speed_m_s: f64::MAX,
            x_m: f64::MAX,
            y_m: f64::MAX,
            heading_rad: f64::MAX,
            assumed_length_m: f64::MAX,
            assumed_width_m: f64::MAX,
            assumed_offset_m: f64::MAX,
        }),
    };
    let mut buffer = vec![0; MAX_MESSAGE_BYTES];
    wire::encode_into(&message, &mut buffer).map_err(|e| ScenarioError::InvalidTube {
        inputs: inputs(),
        reason: format!(
            "{} tube(s) do not fit a message: {e}",
            message.candidates.len()
        ),
    })?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tube::DEFAULT_MAX_QUADRANGLES;

    #[test]
    fn the_obstacle_appears_on_schedule() {
        let schedule = TubeSchedule::new(&RoadSpec::default(), 0.5).unwrap();
        let (before, present) = schedule.at(0.4);
        assert!(!present);
        before.validate(DEFAULT_MAX_QUADRANGLES).unwrap();
        let (after, present) = schedule.at(0.5);
        assert!(present);
        after.validate(DEFAULT_MAX_QUADRANGLES).unwrap();
        // 55 m ahead of the car at 0.5 s: the car cruises 17.5 m meanwhile.
        after.check_start([17.0, -0.3], 105.0, 0.0).unwrap();
    }

    #[test]
    fn the_obstacle_is_tracked_where_it_sits_on_the_seed_road() {
        let schedule = TubeSchedule::new(&RoadSpec::default(), 0.5).unwrap();
        let track = schedule.perceived(1.0, 10).obstacle.unwrap();
        // The seed's right-hand curve of 500 m about (0, -500): the obstacle
        // appears 55 m ahead of the car at 0.5 s, the car cruising 35 m/s.
        let arc_m: f64 = 55.0 + 35.0 * 0.5;
        let angle_rad = arc_m / 500.0;
        let expected = [500.0 * angle_rad.sin(), -500.0 + 500.0 * angle_rad.cos()];
        assert!(
            (track.x_m - expected[0]).abs() < 1e-9 && (track.y_m - expected[1]).abs() < 1e-9,
            "{track:?} not at {expected:?}"
        );
        assert!((track.heading_rad + angle_rad).abs() < 1e-12, "{track:?}");
        assert!(
            (track.distance_m - (arc_m - 35.0)).abs() < 1e-9,
            "{track:?}"
        );
        assert_eq!(
            (track.assumed_length_m, track.assumed_width_m),
            (crate::road::OBSTACLE_LENGTH_M, 3.7)
        );
    }

    #[test]
    fn jitter_moves_every_candidate_alike_and_repeats_per_seed() {
        use crate::road::LaneChangeSide;
        use crate::tube::distance;
        let traffic = Traffic {
            lanes: vec![LaneChangeSide::Outside, LaneChangeSide::Inside],
            obstacle_speed_m_s: 0.0,
            vehicles: Vec::new(),
        };
        let exact = TubeSchedule::new(&RoadSpec::default(), 0.0)
            .unwrap()
            .with_traffic(traffic, &TrafficNames::default())
            .unwrap();
        let (t_s, cycle) = (0.3, 3);
        let plain = exact.perceived(t_s, cycle);
        for seed in 1..=8 {
            let jitter = JitterSettings {
                edge_sigma_m: 0.05,
                obstacle_sigma_m: 1.0,
                seed,
            };
            let jittered = exact.clone().with_jitter(jitter).unwrap();
            let seen = jittered.perceived(t_s, cycle);
            assert!(seen.jitter_failure.is_none(), "{:?}", seen.jitter_failure);
            assert_eq!(seen.candidates.len(), 2, "seed {seed}");
            let draw = jitter.draw(cycle);
            // Each candidate is the exact schedule's lane change cut where
            // the draw moved the obstacle, its edges offset by the draw's.
            let car = exact.cruising_car(t_s);
            let cut_m = exact.obstacle_at(t_s) + draw.obstacle_m;
            let (moved, _) = traffic::candidates(exact.road(), exact.traffic(), cut_m, t_s, &car);
            assert_eq!(moved.len(), seen.candidates.len(), "seed {seed}");
            for ((got, at_moved), before) in
                seen.candidates.iter().zip(&moved).zip(&plain.candidates)
            {
                assert_eq!(got.side, at_moved.side);
                assert_ne!(got.tube, before.tube, "{:?} not jittered", got.side);
                got.tube.validate(DEFAULT_MAX_QUADRANGLES).unwrap();
                let expected = offset_edges(&at_moved.tube, draw.left_edge_m, draw.right_edge_m);
                assert_eq!(got.tube.left.len(), expected.left.len(), "seed {seed}");
                assert_eq!(got.tube.right.len(), expected.right.len(), "seed {seed}");
                for (a, b) in got
                    .tube
                    .left
                    .iter()
                    .chain(&got.tube.right)
                    .zip(expected.left.iter().chain(&expected.right))
                {
                    assert!(
                        distance(*a, *b) < 1e-9,
                        "seed {seed} {:?}: {a:?} against {b:?}",
                        got.side
                    );
                }
            }
            assert_eq!(*seen.tube, seen.candidates[0].tube);
            // The tracker's obstacle is not jittered, as with one tube.
            assert_eq!(seen.obstacle, plain.obstacle);
            let again = jittered.perceived(t_s, cycle);
            assert_eq!(again.candidates, seen.candidates, "not repeatable");
            assert_ne!(
                jittered.perceived(t_s, cycle + 1).candidates,
                seen.candidates
            );
        }
    }

    #[test]
    fn jitter_moves_the_tube_per_cycle_and_repeats_per_seed() {
        let jitter = JitterSettings {
            edge_sigma_m: 0.02,
            obstacle_sigma_m: 0.5,
            seed: 4,
        };
        let schedule = TubeSchedule::new(&RoadSpec::default(), 0.0)
            .unwrap()
            .with_jitter(jitter)
            .unwrap();
        let again = schedule.clone();
        let a = schedule.perceived(0.3, 3);
        assert!(a.obstacle_present && a.jitter_failure.is_none());
        a.tube.validate(DEFAULT_MAX_QUADRANGLES).unwrap();
        assert_ne!(*a.tube, *schedule.with_obstacle(), "not jittered");
        assert_eq!(a.tube, again.perceived(0.3, 3).tube, "not repeatable");
        assert_ne!(
            a.tube,
            schedule.perceived(0.3, 4).tube,
            "the same every cycle"
        );
        let exact = TubeSchedule::new(&RoadSpec::default(), 0.0).unwrap();
        assert_eq!(*exact.perceived(0.3, 3).tube, *exact.with_obstacle());
        let too_much = JitterSettings {
            edge_sigma_m: 0.5,
            ..jitter
        };
        let text = exact.with_jitter(too_much).unwrap_err().to_string();
        assert!(
            text.contains("edge_sigma_m") && text.contains("0.5"),
            "{text}"
        );
    }
}
