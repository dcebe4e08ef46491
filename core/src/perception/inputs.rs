//! Perception's inputs: the scenario file (`perception-stub
//! --scenario-file`, `cis campaign --scenario-file`), the flags it
//! overrides, their ranges, and how the user named each (a flag, or the
//! file's key), so that every error names the user's own input.

use std::path::Path;

use serde::Deserialize;

use super::TubeSchedule;
use crate::jitter::{JitterError, JitterSettings};
use crate::road::{RoadError, RoadSpec, SPEED_RANGE_M_S};
use crate::text::line_and_column;
use crate::traffic::{OtherVehicle, Traffic, HORIZON_S};

/// A scenario: the road and when the obstacle appears.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioFile {
    #[serde(default)]
    pub road: RoadOverrides,
    /// Simulated time at which the obstacle appears, s (unset: the flag's).
    pub obstacle_appears_s: Option<f64>,
    /// Perception jitter; unset fields keep the flags' values.
    #[serde(default)]
    pub jitter: JitterOverrides,
    /// The obstacle's constant speed along the host lane, m/s (unset: the flag's).
    pub obstacle_speed_m_s: Option<f64>,
    /// Other vehicles in the neighbouring lanes (`[[vehicle]]`).
    #[serde(default)]
    pub vehicle: Vec<OtherVehicle>,
    /// The car's speed, m/s (unset: the flag's).
    pub speed_m_s: Option<f64>,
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
    pub turn: Option<crate::road::Turn>,
    pub side: Option<crate::road::LaneChangeSide>,
    pub lane_width_m: Option<f64>,
    pub obstacle_m: Option<f64>,
    /// The obstacle's width, m (unset: the lane's, blocking the host lane).
    pub obstacle_width_m: Option<f64>,
    /// Its centre's offset from the host lane's centre, m (+ left).
    pub obstacle_offset_m: Option<f64>,
    /// The neighbouring lanes that exist, in order of preference (unset:
    /// the flag's, by default the one lane of `side`).
    pub lanes: Option<Vec<crate::road::LaneChangeSide>>,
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
        if let Some(w) = self.obstacle_width_m {
            spec.obstacle_width_m = Some(w);
        }
        if let Some(y) = self.obstacle_offset_m {
            spec.obstacle_offset_m = y;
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
    #[error("{0}: give each neighbouring lane (outside, inside) at most once, at least one")]
    Lanes(String),
    #[error("{name}: {count} vehicles, at most 16")]
    TooManyVehicles { name: String, count: usize },
    #[error("{name}: the vehicle's lane is not one of the road's lanes ({lanes})")]
    VehicleLane { name: String, lanes: String },
    /// The car cannot hold the host lane at this speed.
    #[error("{name} {}: {reason}", compact(*.value))]
    Speed {
        name: String,
        value: f64,
        reason: String,
    },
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
    pub obstacle_width: String,
    pub obstacle_offset: String,
    pub appears: String,
    pub speed: String,
}

impl Default for InputNames {
    /// The flags.
    fn default() -> Self {
        Self {
            radius: "--radius".into(),
            lane_width: "--lane-width".into(),
            obstacle: "--obstacle".into(),
            obstacle_width: "--obstacle-width".into(),
            obstacle_offset: "--obstacle-offset".into(),
            appears: "--obstacle-appears".into(),
            speed: "--speed".into(),
        }
    }
}

pub use crate::road::RADIUS_RANGE_M;
/// Lane width, m.
pub const LANE_WIDTH_RANGE_M: (f64, f64) = (2.5, 10.0);
/// Distance to the obstacle when it appears, m: within sensing range. The
/// tube then reaches [`TUBE_LENGTH_PAST_OBSTACLE_M`] beyond it, which with
/// the largest appearance time stays far below the wire's size limit.
pub const OBSTACLE_RANGE_M: (f64, f64) = (2.0, 1000.0);
/// The narrowest obstacle accepted, m (its width is at most the lane's,
/// and its offset keeps it within the host lane).
pub const OBSTACLE_MIN_WIDTH_M: f64 = 0.1;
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
        (&names.speed, spec.speed_m_s, SPEED_RANGE_M_S, "m/s"),
    ];
    if let Some(radius) = spec.radius_m {
        checks.insert(0, (&names.radius, radius, RADIUS_RANGE_M, "m"));
    }
    // The obstacle within the host lane (after the lane's width is known good).
    let lane_m = spec.lane_width_m;
    let width_m = spec.obstacle_width();
    // To the nanometre, as the road's own check: an obstacle flush with the
    // lane's edge (3.8 m lane, 0.6 m wide, offset -1.6 m) must pass.
    let room_m = (((lane_m - width_m) / 2.0).max(0.0) * 1e9).round() / 1e9;
    if spec.obstacle_width_m.is_some() {
        checks.push((
            &names.obstacle_width,
            width_m,
            (OBSTACLE_MIN_WIDTH_M, lane_m),
            "m",
        ));
    }
    checks.push((
        &names.obstacle_offset,
        spec.obstacle_offset_m,
        (-room_m, room_m),
        "m",
    ));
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

/// The obstacle speeds accepted, m/s (forwards along the host lane).
pub const OBSTACLE_SPEED_RANGE_M_S: (f64, f64) = (0.0, 70.0);
/// Another vehicle's start position, m, and speed, m/s.
pub const VEHICLE_POSITION_RANGE_M: (f64, f64) = (-500.0, 1000.0);
pub const VEHICLE_SPEED_RANGE_M_S: (f64, f64) = (0.0, 70.0);
pub const VEHICLE_LENGTH_RANGE_M: (f64, f64) = (2.0, 25.0);
/// Other vehicles accepted.
pub const MAX_VEHICLES: usize = 16;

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

pub(super) fn check_traffic(traffic: &Traffic, names: &TrafficNames) -> Result<(), ScenarioError> {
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

/// Everything perception runs on, and how the user named each input.
#[derive(Debug, Clone)]
pub struct PerceptionInputs {
    /// The road (its `speed_m_s` the car's).
    pub spec: RoadSpec,
    pub appears_s: f64,
    pub jitter: JitterSettings,
    pub traffic: Traffic,
    pub names: InputNames,
    pub traffic_names: TrafficNames,
}

impl PerceptionInputs {
    /// The defaults of `spec` with one neighbouring lane (its side), no
    /// jitter and no other road users, named by the flags.
    pub fn new(spec: RoadSpec) -> Self {
        Self {
            traffic: Traffic::single(spec.side),
            spec,
            appears_s: 0.0,
            jitter: JitterSettings::default(),
            names: InputNames::default(),
            traffic_names: TrafficNames::default(),
        }
    }

    /// Overrides the inputs with what `scenario` (read from `path`) sets,
    /// each then named by its key. With `lanes_flag` (the lanes were given
    /// as a flag) a scenario's `side` alone leaves the lanes as they are.
    pub fn apply_scenario(&mut self, path: &Path, scenario: &ScenarioFile, lanes_flag: bool) {
        scenario.road.apply(&mut self.spec);
        let key = |key: &str| format!("scenario file {}: {key}", path.display());
        if let Some(appears_s) = scenario.obstacle_appears_s {
            self.appears_s = appears_s;
            self.names.appears = key("obstacle_appears_s");
        }
        let road = &scenario.road;
        if road.radius_m.is_some() {
            self.names.radius = key("road.radius_m");
        }
        if road.lane_width_m.is_some() {
            self.names.lane_width = key("road.lane_width_m");
        }
        if road.obstacle_m.is_some() {
            self.names.obstacle = key("road.obstacle_m");
        }
        if road.obstacle_width_m.is_some() {
            self.names.obstacle_width = key("road.obstacle_width_m");
        }
        if road.obstacle_offset_m.is_some() {
            self.names.obstacle_offset = key("road.obstacle_offset_m");
        }
        if let Some(speed_m_s) = scenario.speed_m_s {
            self.spec.speed_m_s = speed_m_s;
            self.names.speed = key("speed_m_s");
        }
        if let Some(lanes) = &road.lanes {
            self.traffic.lanes = lanes.clone();
            self.traffic_names.lanes = key("road.lanes");
        } else if road.side.is_some() && !lanes_flag {
            self.traffic.lanes = vec![self.spec.side];
        }
        if let Some(speed) = scenario.obstacle_speed_m_s {
            self.traffic.obstacle_speed_m_s = speed;
            self.traffic_names.obstacle_speed = key("obstacle_speed_m_s");
        }
        if !scenario.vehicle.is_empty() {
            self.traffic.vehicles = scenario.vehicle.clone();
            self.traffic_names.vehicles = key("vehicle");
        }
        scenario.jitter.apply(&mut self.jitter);
    }

    /// The checked schedule: the ranges first (a huge obstacle distance
    /// would allocate a tube of that length), the road at the car's speed
    /// (its tube covering the reach), then the traffic and the jitter.
    pub fn schedule(&self) -> Result<TubeSchedule, ScenarioError> {
        check_ranges(&self.spec, self.appears_s, &self.names)?;
        let speed_m_s = self.spec.speed_m_s;
        let spec = self.spec.clone().at_speed(speed_m_s, HORIZON_S);
        TubeSchedule::new(&spec, self.appears_s)
            .map_err(|e| match e {
                ScenarioError::Road(RoadError::Steady(inner)) => ScenarioError::Speed {
                    name: self.names.speed.clone(),
                    value: speed_m_s,
                    reason: inner.to_string(),
                },
                other => other,
            })?
            .with_traffic(self.traffic.clone(), &self.traffic_names)?
            .with_jitter(self.jitter)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wire;

    #[test]
    fn a_file_without_an_appearance_time_keeps_the_flags() {
        let path = Path::new("t.toml");
        let mut inputs = PerceptionInputs::new(RoadSpec::default());
        inputs.appears_s = 0.5;
        let flag_name = inputs.names.appears.clone();
        let file: ScenarioFile = toml::from_str("speed_m_s = 30.0\n").unwrap();
        inputs.apply_scenario(path, &file, false);
        assert_eq!(inputs.appears_s, 0.5);
        assert_eq!(inputs.names.appears, flag_name);
        let file: ScenarioFile = toml::from_str("obstacle_appears_s = 1.5\n").unwrap();
        inputs.apply_scenario(path, &file, false);
        assert_eq!(inputs.appears_s, 1.5);
        assert!(inputs.names.appears.contains("t.toml: obstacle_appears_s"));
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
    fn an_obstacle_flush_with_the_lane_edge_is_in_range_and_one_beyond_is_named() {
        let spec = RoadSpec {
            lane_width_m: 3.8,
            obstacle_width_m: Some(0.6),
            obstacle_offset_m: -1.6,
            ..RoadSpec::default()
        };
        check_ranges(&spec, 0.0, &InputNames::default()).unwrap();
        let beyond = RoadSpec {
            obstacle_offset_m: -1.61,
            ..spec
        };
        let text = check_ranges(&beyond, 0.0, &InputNames::default())
            .unwrap_err()
            .to_string();
        assert_eq!(
            text,
            "--obstacle-offset: must be in [-1.6, 1.6] m, got -1.61"
        );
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
                crate::road::LaneChangeSide::Inside,
                crate::road::LaneChangeSide::Outside
            ])
        );
        assert_eq!(scenario.vehicle.len(), 1);
        assert_eq!(
            scenario.vehicle[0].length_m,
            crate::traffic::DEFAULT_VEHICLE_LENGTH_M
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
            lanes: vec![crate::road::LaneChangeSide::Inside],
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

    #[test]
    fn the_cars_speed_from_the_flag_or_the_key_and_bad_values_named() {
        // From the flag: the obstacle appears where the car cruising at it
        // meets it, 55 m ahead at 1 s.
        let mut inputs = PerceptionInputs::new(RoadSpec {
            speed_m_s: 25.0,
            ..RoadSpec::default()
        });
        inputs.appears_s = 1.0;
        let schedule = inputs.schedule().unwrap();
        assert_eq!(schedule.road().speed_m_s, 25.0);
        assert_eq!(schedule.road().obstacle_m, 55.0 + 25.0);
        assert_eq!(schedule.cruising_car(2.0).arc_m, 50.0);
        inputs.spec.speed_m_s = 90.0;
        let text = inputs.schedule().unwrap_err().to_string();
        assert_eq!(text, "--speed: must be in [5, 70] m/s, got 90");
        // From the key, which overrides the flag and names the errors.
        let dir = std::env::temp_dir().join(format!("cis-speed-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("speed.toml");
        std::fs::write(&path, "speed_m_s = 60.0\n").unwrap();
        let file = read_scenario(&path).unwrap();
        inputs.apply_scenario(&path, &file, false);
        assert_eq!(inputs.schedule().unwrap().road().speed_m_s, 60.0);
        std::fs::write(&path, "speed_m_s = 4.0\n").unwrap();
        let file = read_scenario(&path).unwrap();
        inputs.apply_scenario(&path, &file, false);
        let text = inputs.schedule().unwrap_err().to_string();
        assert!(
            text.contains("speed.toml: speed_m_s") && text.ends_with("[5, 70] m/s, got 4"),
            "{text}"
        );
        // A curve the tires cannot hold at that speed names the key too.
        std::fs::write(&path, "speed_m_s = 70.0\n[road]\nradius_m = 30.0\n").unwrap();
        let file = read_scenario(&path).unwrap();
        inputs.apply_scenario(&path, &file, false);
        let error = inputs.schedule().unwrap_err();
        assert!(matches!(error, ScenarioError::Speed { .. }), "{error:?}");
        let text = error.to_string();
        assert!(
            text.starts_with(&format!("scenario file {}: speed_m_s 70: ", path.display())),
            "{text}"
        );
        std::fs::remove_dir_all(dir).ok();
    }
}
