//! The tube generator's library: which tube to publish at a given time,
//! from the road options or a scenario file. No transport here.

pub mod traffic;

use cis_core::text::line_and_column;
use std::borrow::Cow;
use std::path::Path;

use cis_core::jitter::{jittered_tube, JitterError, JitterSettings};
use cis_core::road::{generate, plain_road, RoadError, RoadSpec};
use cis_core::tube::DEFAULT_MAX_QUADRANGLES;
use cis_core::wire::{
    self, CandidateTube, Header, ObstacleTrack, TubeMsg, MAX_MESSAGE_BYTES, WIRE_VERSION,
};
use cis_core::{DrivableTube, VehicleParams};
use serde::Deserialize;
use traffic::{CarOnRoad, OtherVehicle, Traffic};

/// A scenario: the road and when the obstacle appears.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioFile {
    #[serde(default)]
    pub road: RoadOverrides,
    /// Simulated time at which the obstacle appears, s.
    #[serde(default)]
    pub obstacle_appears_s: f64,
    /// Perception jitter; unset fields keep the flags' values.
    #[serde(default)]
    pub jitter: JitterOverrides,
    /// The obstacle's constant speed along the host lane, m/s (unset: the flag's).
    pub obstacle_speed_m_s: Option<f64>,
    /// Other vehicles in the neighbouring lanes (`[[vehicle]]`).
    #[serde(default)]
    pub vehicle: Vec<OtherVehicle>,
}

/// The jitter a scenario file may set (`[jitter]`).
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JitterOverrides {
    pub edge_sigma_m: Option<f64>,
    pub obstacle_sigma_m: Option<f64>,
    pub seed: Option<u64>,
}

impl JitterOverrides {
    pub fn apply(&self, jitter: &mut JitterSettings) {
        if let Some(sigma) = self.edge_sigma_m {
            jitter.edge_sigma_m = sigma;
        }
        if let Some(sigma) = self.obstacle_sigma_m {
            jitter.obstacle_sigma_m = sigma;
        }
        if let Some(seed) = self.seed {
            jitter.seed = seed;
        }
    }
}

/// The road options a scenario file may set; the rest keep the seed's values.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RoadOverrides {
    pub radius_m: Option<f64>,
    pub straight: Option<bool>,
    pub turn: Option<cis_core::road::Turn>,
    pub side: Option<cis_core::road::LaneChangeSide>,
    pub lane_width_m: Option<f64>,
    pub obstacle_m: Option<f64>,
    /// The neighbouring lanes that exist, in order of preference (unset:
    /// the flag's, by default the one lane of `side`).
    pub lanes: Option<Vec<cis_core::road::LaneChangeSide>>,
}

impl RoadOverrides {
    pub fn apply(&self, spec: &mut RoadSpec) {
        if let Some(r) = self.radius_m {
            spec.radius_m = Some(r);
        }
        if self.straight == Some(true) {
            spec.radius_m = None;
        }
        if let Some(t) = self.turn {
            spec.turn = t;
        }
        if let Some(s) = self.side {
            spec.side = s;
        }
        if let Some(w) = self.lane_width_m {
            spec.lane_width_m = w;
        }
        if let Some(d) = self.obstacle_m {
            spec.obstacle_m = d;
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    #[error("cannot read scenario file {path}: {source}")]
    Read {
        path: String,
        source: std::io::Error,
    },
    #[error("scenario file {path}: {message}")]
    Parse { path: String, message: String },
    #[error("scenario: {0}")]
    Road(#[from] RoadError),
    #[error("scenario: obstacle_appears_s must be finite and >= 0, got {}", compact(*.0))]
    AppearTime(f64),
    /// An input outside its documented range, named as the user gave it
    /// (the flag, or the scenario file's key).
    #[error("{name}: must be in [{min}, {max}] {unit}, got {}", compact(*.value))]
    OutOfRange {
        name: String,
        value: f64,
        min: f64,
        max: f64,
        unit: &'static str,
    },
    /// The generated tube is unusable: the planner would reject every one.
    #[error("the tube for {inputs} is invalid: {reason}")]
    InvalidTube { inputs: String, reason: String },
    #[error("scenario: {0}")]
    Jitter(#[from] JitterError),
    #[error("perception jitter with several lanes, a moving obstacle or other vehicles is not supported (jitter applies to a single tube)")]
    JitterWithTraffic,
    #[error("{0}: give each neighbouring lane (outside, inside) at most once, at least one")]
    Lanes(String),
    #[error("{name}: {count} vehicles, at most 16")]
    TooManyVehicles { name: String, count: usize },
    #[error("{name}: the vehicle's lane is not one of the road's lanes ({lanes})")]
    VehicleLane { name: String, lanes: String },
}

/// Reads a TOML scenario file; errors name the file, the line and the field.
pub fn read_scenario(path: &Path) -> Result<ScenarioFile, ScenarioError> {
    let display = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| ScenarioError::Read {
        path: display.clone(),
        source,
    })?;
    serde_path_to_error::deserialize(toml::Deserializer::new(&text)).map_err(|e| {
        let field = e.path().to_string();
        let inner = e.into_inner();
        let (line, column) = inner
            .span()
            .map(|span| line_and_column(&text, span.start))
            .unwrap_or((0, 0));
        ScenarioError::Parse {
            path: display,
            message: format!(
                "line {line}, column {column}: field `{field}`: {}",
                inner.message()
            ),
        }
    })
}

/// A number as a user reads it: 1e300, not three hundred digits.
pub fn compact(x: f64) -> String {
    if x != 0.0 && x.is_finite() && !(1e-3..1e6).contains(&x.abs()) {
        format!("{x:e}")
    } else {
        format!("{x}")
    }
}

/// How the user named each road input: a flag, or a scenario file's key.
#[derive(Debug, Clone)]
pub struct InputNames {
    pub radius: String,
    pub lane_width: String,
    pub obstacle: String,
    pub appears: String,
}

impl Default for InputNames {
    /// The flags.
    fn default() -> Self {
        Self {
            radius: "--radius".into(),
            lane_width: "--lane-width".into(),
            obstacle: "--obstacle".into(),
            appears: "--obstacle-appears".into(),
        }
    }
}

pub use cis_core::road::RADIUS_RANGE_M;
/// Lane width, m.
pub const LANE_WIDTH_RANGE_M: (f64, f64) = (2.5, 10.0);
/// Distance to the obstacle when it appears, m: within sensing range. The
/// tube then reaches [`TUBE_LENGTH_PAST_OBSTACLE_M`] beyond it, which with
/// the largest appearance time stays far below the wire's size limit.
pub const OBSTACLE_RANGE_M: (f64, f64) = (2.0, 1000.0);
/// When the obstacle appears, s (the sim runs at most 600 s; a later
/// obstacle would need a tube tens of km long).
pub const APPEARS_RANGE_S: (f64, f64) = (0.0, 120.0);

/// Checks the road inputs against their documented ranges before anything
/// is allocated, naming each as the user gave it.
pub fn check_ranges(
    spec: &RoadSpec,
    appears_s: f64,
    names: &InputNames,
) -> Result<(), ScenarioError> {
    let mut checks = vec![
        (
            &names.lane_width,
            spec.lane_width_m,
            LANE_WIDTH_RANGE_M,
            "m",
        ),
        (&names.obstacle, spec.obstacle_m, OBSTACLE_RANGE_M, "m"),
        (&names.appears, appears_s, APPEARS_RANGE_S, "s"),
    ];
    if let Some(radius) = spec.radius_m {
        checks.insert(0, (&names.radius, radius, RADIUS_RANGE_M, "m"));
    }
    for (name, value, (min, max), unit) in checks {
        // Written so that NaN fails too.
        if !(value >= min && value <= max) {
            return Err(ScenarioError::OutOfRange {
                name: name.clone(),
                value,
                min,
                max,
                unit,
            });
        }
    }
    Ok(())
}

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

/// The obstacle speeds accepted, m/s (forwards along the host lane).
pub const OBSTACLE_SPEED_RANGE_M_S: (f64, f64) = (0.0, 70.0);
/// Another vehicle's start position, m, and speed, m/s.
pub const VEHICLE_POSITION_RANGE_M: (f64, f64) = (-500.0, 1000.0);
pub const VEHICLE_SPEED_RANGE_M_S: (f64, f64) = (0.0, 70.0);
pub const VEHICLE_LENGTH_RANGE_M: (f64, f64) = (2.0, 25.0);
/// Other vehicles accepted.
pub const MAX_VEHICLES: usize = 16;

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
        Ok(Self {
            appears_s,
            traffic: Traffic::single(spec.side),
            road: shifted,
            plain,
            with_obstacle,
            jitter: JitterSettings::default(),
        })
    }

    /// Jitters the perceived tubes from cycle to cycle (checked first).
    pub fn with_jitter(mut self, jitter: JitterSettings) -> Result<Self, ScenarioError> {
        jitter.check()?;
        if !jitter.is_off() && !self.traffic.is_single() {
            return Err(ScenarioError::JitterWithTraffic);
        }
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
        if !self.jitter.is_off() && !traffic.is_single() {
            return Err(ScenarioError::JitterWithTraffic);
        }
        self.traffic = traffic;
        // The longest candidates come with free lanes at the appearance.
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
        check_publishable(&all, &self.road, self.appears_s)?;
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
    /// function of the seed and cycle).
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
        if !self.jitter.is_off() {
            let draw = self.jitter.draw(cycle);
            match jittered_tube(&self.road, obstacle_present, &draw) {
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
        if self.traffic.is_single() {
            // Today's tube, exactly (jittered or not).
            perceived.candidates = vec![CandidateTube {
                side: side_of(self.road.side),
                tube: perceived.tube.clone().into_owned(),
            }];
            return perceived;
        }
        let moved_m = obstacle_m - self.road.obstacle_m;
        let road = RoadSpec {
            end_m: self.road.end_m + moved_m,
            ..self.road.clone()
        };
        let (candidates, dropped) = traffic::candidates(&road, &self.traffic, obstacle_m, t_s, car);
        perceived.tube = match candidates.first() {
            Some(first) => Cow::Owned(first.tube.clone()),
            None => traffic::host_lane_to(&road, obstacle_m)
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

fn side_of(side: cis_core::road::LaneChangeSide) -> wire::CandidateSide {
    match side {
        cis_core::road::LaneChangeSide::Outside => wire::CandidateSide::Outside,
        cis_core::road::LaneChangeSide::Inside => wire::CandidateSide::Inside,
    }
}

/// How the user named each traffic input: a flag, or a scenario file's key.
#[derive(Debug, Clone)]
pub struct TrafficNames {
    pub lanes: String,
    pub obstacle_speed: String,
    pub vehicles: String,
}

impl Default for TrafficNames {
    /// The flags.
    fn default() -> Self {
        Self {
            lanes: "--lanes".into(),
            obstacle_speed: "--obstacle-speed".into(),
            vehicles: "--vehicle".into(),
        }
    }
}

fn check_traffic(traffic: &Traffic, names: &TrafficNames) -> Result<(), ScenarioError> {
    let mut lanes = traffic.lanes.clone();
    lanes.sort_by_key(|l| *l as u8);
    lanes.dedup();
    if traffic.lanes.is_empty() || lanes.len() != traffic.lanes.len() {
        return Err(ScenarioError::Lanes(names.lanes.clone()));
    }
    if traffic.vehicles.len() > MAX_VEHICLES {
        return Err(ScenarioError::TooManyVehicles {
            name: names.vehicles.clone(),
            count: traffic.vehicles.len(),
        });
    }
    let range = |name: String, value: f64, (min, max): (f64, f64), unit| {
        if value >= min && value <= max {
            Ok(())
        } else {
            Err(ScenarioError::OutOfRange {
                name,
                value,
                min,
                max,
                unit,
            })
        }
    };
    range(
        names.obstacle_speed.clone(),
        traffic.obstacle_speed_m_s,
        OBSTACLE_SPEED_RANGE_M_S,
        "m/s",
    )?;
    for (i, v) in traffic.vehicles.iter().enumerate() {
        let name = |field: &str| format!("{} {} {field}", names.vehicles, i + 1);
        range(
            name("position_m"),
            v.position_m,
            VEHICLE_POSITION_RANGE_M,
            "m",
        )?;
        range(
            name("speed_m_s"),
            v.speed_m_s,
            VEHICLE_SPEED_RANGE_M_S,
            "m/s",
        )?;
        range(name("length_m"), v.length_m, VEHICLE_LENGTH_RANGE_M, "m")?;
        range(name("appears_s"), v.appears_s, APPEARS_RANGE_S, "s")?;
        if !traffic.lanes.contains(&v.lane) {
            return Err(ScenarioError::VehicleLane {
                name: name("lane"),
                lanes: names.lanes.clone(),
            });
        }
    }
    Ok(())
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
    use cis_core::tube::DEFAULT_MAX_QUADRANGLES;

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
            (cis_core::road::OBSTACLE_LENGTH_M, 3.7)
        );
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

    #[test]
    fn scenario_file_errors_name_the_line_and_field() {
        let dir = std::env::temp_dir().join(format!("cis-scenario-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("bad.toml");
        std::fs::write(
            &path,
            "obstacle_appears_s = 0.5\n[road]\nradius_m = \"wide\"\n",
        )
        .unwrap();
        let text = read_scenario(&path).unwrap_err().to_string();
        assert!(
            text.contains("bad.toml")
                && text.contains("line 3, column 12")
                && text.contains("field `road.radius_m`")
                && !text.contains('\n'),
            "{text}"
        );
        std::fs::write(
            &path,
            "obstacle_appears_s = 0.5\n[road]\nradius_m = 400.0\nside = \"inside\"\n[jitter]\nedge_sigma_m = 0.02\nseed = 7\n",
        )
        .unwrap();
        let scenario = read_scenario(&path).unwrap();
        assert_eq!(scenario.road.radius_m, Some(400.0));
        assert_eq!(scenario.jitter.edge_sigma_m, Some(0.02));
        assert_eq!(scenario.jitter.seed, Some(7));
        std::fs::write(&path, "[jitter]\nedge_sigma = 0.02\n").unwrap();
        let text = read_scenario(&path).unwrap_err().to_string();
        assert!(
            text.contains("line 2") && text.contains("edge_sigma"),
            "{text}"
        );
        std::fs::remove_dir_all(dir).ok();
    }

    #[test]
    fn traffic_from_a_scenario_file_and_its_errors() {
        let dir = std::env::temp_dir().join(format!("cis-traffic-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("traffic.toml");
        std::fs::write(
            &path,
            "obstacle_speed_m_s = 5.0\n[road]\nlanes = [\"inside\", \"outside\"]\n[[vehicle]]\nlane = \"outside\"\nposition_m = 0.0\nspeed_m_s = 35.0\n",
        )
        .unwrap();
        let scenario = read_scenario(&path).unwrap();
        assert_eq!(
            scenario.road.lanes,
            Some(vec![
                cis_core::road::LaneChangeSide::Inside,
                cis_core::road::LaneChangeSide::Outside
            ])
        );
        assert_eq!(scenario.vehicle.len(), 1);
        assert_eq!(
            scenario.vehicle[0].length_m,
            traffic::DEFAULT_VEHICLE_LENGTH_M
        );
        let traffic = Traffic {
            lanes: scenario.road.lanes.clone().unwrap(),
            obstacle_speed_m_s: scenario.obstacle_speed_m_s.unwrap(),
            vehicles: scenario.vehicle.clone(),
        };
        let schedule = TubeSchedule::new(&RoadSpec::default(), 0.0)
            .unwrap()
            .with_traffic(traffic.clone(), &TrafficNames::default())
            .unwrap();
        // The car alongside drops the outside lane; the obstacle moves 5 m/s.
        let seen = schedule.perceived(1.0, 10);
        let sides: Vec<_> = seen.candidates.iter().map(|c| c.side).collect();
        assert_eq!(sides, [wire::CandidateSide::Inside]);
        assert_eq!(seen.dropped_candidates, 1);
        let track = seen.obstacle.unwrap();
        assert!(
            (track.distance_m - (55.0 + 5.0 - 35.0)).abs() < 1e-9,
            "{track:?}"
        );
        assert_eq!(*seen.tube, seen.candidates[0].tube);
        // Errors name the user's input.
        let names = TrafficNames {
            vehicles: "scenario file t.toml: vehicle".into(),
            ..TrafficNames::default()
        };
        let mut fast = traffic.clone();
        fast.vehicles[0].speed_m_s = 90.0;
        let text = TubeSchedule::new(&RoadSpec::default(), 0.0)
            .unwrap()
            .with_traffic(fast, &names)
            .unwrap_err()
            .to_string();
        assert!(
            text.contains("scenario file t.toml: vehicle 1 speed_m_s") && text.contains("90"),
            "{text}"
        );
        let one_lane = Traffic {
            lanes: vec![cis_core::road::LaneChangeSide::Inside],
            ..traffic
        };
        let text = TubeSchedule::new(&RoadSpec::default(), 0.0)
            .unwrap()
            .with_traffic(one_lane, &TrafficNames::default())
            .unwrap_err()
            .to_string();
        assert!(text.contains("--vehicle 1 lane"), "{text}");
        std::fs::remove_dir_all(dir).ok();
    }
}
