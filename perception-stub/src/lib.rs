//! The tube generator's library: which tube to publish at a given time,
//! from the road options or a scenario file. No transport here.

use cis_core::text::line_and_column;
use std::borrow::Cow;
use std::path::Path;

use cis_core::jitter::{jittered_tube, JitterError, JitterSettings};
use cis_core::road::{generate, plain_road, RoadError, RoadSpec};
use cis_core::tube::DEFAULT_MAX_QUADRANGLES;
use cis_core::wire::{self, Header, TubeMsg, MAX_MESSAGE_BYTES, WIRE_VERSION};
use cis_core::{DrivableTube, VehicleParams};
use serde::Deserialize;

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

/// Radius of the host lane's centre, m (as `vehicle-sim --radius`).
pub const RADIUS_RANGE_M: (f64, f64) = (20.0, 100_000.0);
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
/// lane-change tube with the obstacle `obstacle_m` ahead of where a car
/// cruising from the origin then is.
#[derive(Debug, Clone)]
pub struct TubeSchedule {
    pub appears_s: f64,
    /// The road in the run's frame (the obstacle where the car meets it).
    road: RoadSpec,
    plain: DrivableTube,
    with_obstacle: DrivableTube,
    jitter: JitterSettings,
}

/// The tube perceived in one cycle.
#[derive(Debug, Clone)]
pub struct Perceived<'a> {
    pub tube: Cow<'a, DrivableTube>,
    pub obstacle_present: bool,
    /// Why this cycle's jittered tube was unusable (the exact one is used).
    pub jitter_failure: Option<JitterError>,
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
            check_publishable(tube, spec, appears_s)?;
        }
        Ok(Self {
            appears_s,
            road: shifted,
            plain,
            with_obstacle,
            jitter: JitterSettings::default(),
        })
    }

    /// Jitters the perceived tubes from cycle to cycle (checked first).
    pub fn with_jitter(mut self, jitter: JitterSettings) -> Result<Self, ScenarioError> {
        jitter.check()?;
        self.jitter = jitter;
        Ok(self)
    }

    pub fn jitter(&self) -> &JitterSettings {
        &self.jitter
    }

    /// The tube perceived in `cycle`, at simulated time `t_s`: the exact one,
    /// or with the cycle's jitter (a pure function of the seed and cycle).
    pub fn perceived(&self, t_s: f64, cycle: u64) -> Perceived<'_> {
        let (exact, obstacle_present) = self.at(t_s);
        let mut perceived = Perceived {
            tube: Cow::Borrowed(exact),
            obstacle_present,
            jitter_failure: None,
        };
        if !self.jitter.is_off() {
            let draw = self.jitter.draw(cycle);
            match jittered_tube(&self.road, obstacle_present, &draw) {
                Ok(tube) => perceived.tube = Cow::Owned(tube),
                Err(e) => perceived.jitter_failure = Some(e),
            }
        }
        perceived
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

/// Checks that `tube` is valid and fits one wire message, as the planner
/// and the transport will judge it: better at start-up than at the first state.
fn check_publishable(
    tube: &DrivableTube,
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
    tube.validate(DEFAULT_MAX_QUADRANGLES)
        .map_err(|e| ScenarioError::InvalidTube {
            inputs: inputs(),
            reason: e.to_string(),
        })?;
    let message = TubeMsg {
        header: Header {
            version: WIRE_VERSION,
            sequence: u64::MAX,
            publisher_id: u32::MAX,
            stamp_ns: u64::MAX,
        },
        tube: tube.clone(),
        obstacle_present: true,
        cycle: u64::MAX,
    };
    let mut buffer = vec![0; MAX_MESSAGE_BYTES];
    wire::encode_into(&message, &mut buffer).map_err(|e| ScenarioError::InvalidTube {
        inputs: inputs(),
        reason: format!("it does not fit a message: {e}"),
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
}
