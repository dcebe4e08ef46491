//! Plant distributions for the Monte Carlo campaign, read from TOML. Each
//! parameter is fixed (a number), `{ uniform = [lo, hi] }` or
//! `{ relative_pct = p }` (uniform within p % of the nominal value, the
//! planner's model). A missing parameter is its nominal value.
//!
//! Every parameter takes exactly one uniform draw, in a fixed order, fixed
//! or not: changing one parameter's distribution leaves the others' draws
//! of a run as they were.

use cis_core::text::line_and_column;
use std::path::Path;

use serde::de::{self, MapAccess, Visitor};
use serde::{Deserialize, Deserializer, Serialize};
use toml::Spanned;

use cis_core::jitter::{MAX_EDGE_SIGMA_M, MAX_OBSTACLE_SIGMA_M};
use cis_core::sensor::MAX_DELAY_S;
use cis_core::VehicleParams;

/// How one parameter varies from run to run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Param {
    Fixed(f64),
    Uniform([f64; 2]),
    /// Uniform in `nominal * (1 +- pct / 100)`.
    RelativePct(f64),
}

impl Param {
    /// The value for the uniform draw `u` in [0, 1).
    pub fn value(&self, nominal: f64, u: f64) -> f64 {
        match *self {
            Param::Fixed(v) => v,
            Param::Uniform([lo, hi]) => lo + u * (hi - lo),
            Param::RelativePct(pct) => nominal * (1.0 + pct / 100.0 * (2.0 * u - 1.0)),
        }
    }

    /// The smallest and largest value it can take.
    pub fn range(&self, nominal: f64) -> (f64, f64) {
        let (a, b) = (self.value(nominal, 0.0), self.value(nominal, 1.0));
        (a.min(b), a.max(b))
    }
}

impl<'de> Deserialize<'de> for Param {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        deserializer.deserialize_any(ParamVisitor)
    }
}

struct ParamVisitor;

impl<'de> Visitor<'de> for ParamVisitor {
    type Value = Param;

    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str("a number, { uniform = [lo, hi] } or { relative_pct = p }")
    }

    fn visit_f64<E: de::Error>(self, v: f64) -> Result<Param, E> {
        if v.is_finite() {
            Ok(Param::Fixed(v))
        } else {
            Err(E::custom(format!("{v} is not finite")))
        }
    }

    fn visit_i64<E: de::Error>(self, v: i64) -> Result<Param, E> {
        Ok(Param::Fixed(v as f64))
    }

    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Param, A::Error> {
        let Some(key) = map.next_key::<String>()? else {
            return Err(de::Error::custom(
                "empty table: expected uniform or relative_pct",
            ));
        };
        let param = match key.as_str() {
            "uniform" => {
                let [lo, hi]: [f64; 2] = map.next_value()?;
                if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
                    return Err(de::Error::custom(format!(
                        "uniform = [{lo}, {hi}]: the bounds must be finite and lo <= hi"
                    )));
                }
                Param::Uniform([lo, hi])
            }
            "relative_pct" => {
                let pct: f64 = map.next_value()?;
                if !(pct.is_finite() && (0.0..100.0).contains(&pct)) {
                    return Err(de::Error::custom(format!(
                        "relative_pct = {pct}: must be in [0, 100)"
                    )));
                }
                Param::RelativePct(pct)
            }
            other => {
                return Err(de::Error::unknown_field(
                    other,
                    &["uniform", "relative_pct"],
                ));
            }
        };
        if let Some(extra) = map.next_key::<String>()? {
            return Err(de::Error::custom(format!(
                "unexpected `{extra}`: give one of uniform or relative_pct"
            )));
        }
        Ok(param)
    }
}

type Field = Option<Spanned<Param>>;

/// Tire curve of both axles (Pacejka, eq. 4).
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TireSection {
    pub friction_mu: Field,
    /// The rear axle's friction relative to the front's (1: equal).
    pub rear_friction_scale: Field,
    pub stiffness_b: Field,
    pub shape_c: Field,
}

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BodySection {
    pub mass_kg: Field,
    pub yaw_inertia_kg_m2: Field,
    /// The CG moved forward (negative: back) at the same wheelbase, m.
    pub cg_shift_m: Field,
}

/// The steering actuator, unknown to the planner.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActuatorSection {
    /// First-order time constant, s.
    pub lag_s: Field,
    /// The actuator's own rate limit, deg/s (nominal: the front limit, 70).
    pub rate_limit_deg_s: Field,
    /// Steering offset, deg.
    pub bias_deg: Field,
}

/// Standard deviations of the Gaussian noise on the published state, and
/// its delay.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorSection {
    /// On x and y each, m.
    pub position_m: Field,
    pub heading_deg: Field,
    pub u_m_s: Field,
    pub v_m_s: Field,
    pub yaw_rate_deg_s: Field,
    /// On both steering angles, deg.
    pub steering_deg: Field,
    pub delay_s: Field,
}

/// Cycle-to-cycle jitter of what perception publishes (standard deviations).
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PerceptionSection {
    pub tube_jitter_m: Field,
    pub obstacle_jitter_m: Field,
}

/// A plant distribution as written in the file.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Distribution {
    #[serde(default)]
    pub tire: TireSection,
    #[serde(default)]
    pub body: BodySection,
    #[serde(default)]
    pub actuator: ActuatorSection,
    #[serde(default)]
    pub sensor: SensorSection,
    #[serde(default)]
    pub perception: PerceptionSection,
}

/// One run's plant, sensor and perception, as drawn.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PlantDraw {
    pub friction_mu: f64,
    pub rear_friction_scale: f64,
    pub stiffness_b: f64,
    pub shape_c: f64,
    pub mass_kg: f64,
    pub yaw_inertia_kg_m2: f64,
    pub cg_shift_m: f64,
    pub lag_s: f64,
    pub rate_limit_deg_s: f64,
    pub bias_deg: f64,
    pub noise_position_m: f64,
    pub noise_heading_deg: f64,
    pub noise_u_m_s: f64,
    pub noise_v_m_s: f64,
    pub noise_yaw_rate_deg_s: f64,
    pub noise_steering_deg: f64,
    pub sensor_delay_s: f64,
    pub tube_jitter_m: f64,
    pub obstacle_jitter_m: f64,
}

#[derive(Debug, thiserror::Error)]
pub enum DistributionError {
    #[error("cannot read plant distribution {path}: {source}")]
    Read {
        path: String,
        source: std::io::Error,
    },
    #[error("plant distribution {path}: line {line}, column {column}: field `{field}`: {message}")]
    Field {
        path: String,
        line: usize,
        column: usize,
        field: String,
        message: String,
    },
}

/// A parameter's name in the file, its nominal value and the values it may take.
struct Spec<'a> {
    field: &'static str,
    param: &'a Field,
    nominal: f64,
    /// Lower bound; `open` excludes it.
    min: f64,
    open: bool,
    max: f64,
}

impl Distribution {
    /// Reads and checks a distribution file; errors name the file, the line and the field.
    pub fn read(path: &Path) -> Result<Self, DistributionError> {
        let display = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| DistributionError::Read {
            path: display.clone(),
            source,
        })?;
        Self::parse(&text, &display)
    }

    /// Parses and checks the text of a distribution file called `path`.
    pub fn parse(text: &str, path: &str) -> Result<Self, DistributionError> {
        let distribution: Self = serde_path_to_error::deserialize(toml::Deserializer::new(text))
            .map_err(|e| {
                // Spanned's private inner field is no part of the user's file.
                let field = e
                    .path()
                    .to_string()
                    .replace(".$__serde_spanned_private_value", "");
                let inner = e.into_inner();
                let (line, column) = inner
                    .span()
                    .map(|span| line_and_column(text, span.start))
                    .unwrap_or((0, 0));
                DistributionError::Field {
                    path: path.to_owned(),
                    line,
                    column,
                    field,
                    message: inner.message().to_owned(),
                }
            })?;
        for spec in distribution.specs() {
            let Some(param) = spec.param else { continue };
            let (lo, hi) = param.get_ref().range(spec.nominal);
            let below = if spec.open {
                lo <= spec.min
            } else {
                lo < spec.min
            };
            if below || hi > spec.max {
                let (line, column) = line_and_column(text, param.span().start);
                let bracket = if spec.open { "(" } else { "[" };
                return Err(DistributionError::Field {
                    path: path.to_owned(),
                    line,
                    column,
                    field: spec.field.to_owned(),
                    message: format!(
                        "takes values in [{lo}, {hi}], outside the allowed {bracket}{}, {}]",
                        spec.min, spec.max
                    ),
                });
            }
        }
        Ok(distribution)
    }

    /// Every parameter in draw order (do not reorder: it would change every run).
    fn specs(&self) -> [Spec<'_>; 19] {
        let nominal = VehicleParams::default();
        let tire = nominal.front_tire;
        let spec = |field, param, nominal, min, open, max| Spec {
            field,
            param,
            nominal,
            min,
            open,
            max,
        };
        let inf = f64::INFINITY;
        let (t, b, a, s, p) = (
            &self.tire,
            &self.body,
            &self.actuator,
            &self.sensor,
            &self.perception,
        );
        [
            spec(
                "tire.friction_mu",
                &t.friction_mu,
                tire.friction_mu,
                0.0,
                true,
                2.0,
            ),
            spec(
                "tire.rear_friction_scale",
                &t.rear_friction_scale,
                1.0,
                0.0,
                true,
                2.0,
            ),
            spec(
                "tire.stiffness_b",
                &t.stiffness_b,
                tire.stiffness_b,
                0.0,
                true,
                inf,
            ),
            spec("tire.shape_c", &t.shape_c, tire.shape_c, 0.0, true, 2.0),
            spec("body.mass_kg", &b.mass_kg, nominal.mass_kg, 0.0, true, inf),
            spec(
                "body.yaw_inertia_kg_m2",
                &b.yaw_inertia_kg_m2,
                nominal.yaw_inertia_kg_m2,
                0.0,
                true,
                inf,
            ),
            spec("body.cg_shift_m", &b.cg_shift_m, 0.0, -1.0, false, 1.0),
            spec("actuator.lag_s", &a.lag_s, 0.0, 0.0, false, 1.0),
            spec(
                "actuator.rate_limit_deg_s",
                &a.rate_limit_deg_s,
                70.0,
                0.0,
                true,
                inf,
            ),
            spec("actuator.bias_deg", &a.bias_deg, 0.0, -5.0, false, 5.0),
            spec("sensor.position_m", &s.position_m, 0.0, 0.0, false, 1.0),
            spec("sensor.heading_deg", &s.heading_deg, 0.0, 0.0, false, 10.0),
            spec("sensor.u_m_s", &s.u_m_s, 0.0, 0.0, false, 5.0),
            spec("sensor.v_m_s", &s.v_m_s, 0.0, 0.0, false, 5.0),
            spec(
                "sensor.yaw_rate_deg_s",
                &s.yaw_rate_deg_s,
                0.0,
                0.0,
                false,
                20.0,
            ),
            spec("sensor.steering_deg", &s.steering_deg, 0.0, 0.0, false, 5.0),
            spec("sensor.delay_s", &s.delay_s, 0.0, 0.0, false, MAX_DELAY_S),
            spec(
                "perception.tube_jitter_m",
                &p.tube_jitter_m,
                0.0,
                0.0,
                false,
                MAX_EDGE_SIGMA_M,
            ),
            spec(
                "perception.obstacle_jitter_m",
                &p.obstacle_jitter_m,
                0.0,
                0.0,
                false,
                MAX_OBSTACLE_SIGMA_M,
            ),
        ]
    }

    /// One run's draw, `uniform` giving draws in [0, 1).
    pub fn draw(&self, uniform: &mut dyn FnMut() -> f64) -> PlantDraw {
        let values = self.specs().map(|spec| {
            let u = uniform();
            spec.param
                .as_ref()
                .map_or(spec.nominal, |p| p.get_ref().value(spec.nominal, u))
        });
        PlantDraw {
            friction_mu: values[0],
            rear_friction_scale: values[1],
            stiffness_b: values[2],
            shape_c: values[3],
            mass_kg: values[4],
            yaw_inertia_kg_m2: values[5],
            cg_shift_m: values[6],
            lag_s: values[7],
            rate_limit_deg_s: values[8],
            bias_deg: values[9],
            noise_position_m: values[10],
            noise_heading_deg: values[11],
            noise_u_m_s: values[12],
            noise_v_m_s: values[13],
            noise_yaw_rate_deg_s: values[14],
            noise_steering_deg: values[15],
            sensor_delay_s: values[16],
            tube_jitter_m: values[17],
            obstacle_jitter_m: values[18],
        }
    }

    /// The range a parameter spans, for the report (`None`: not in the file).
    pub fn range_of(&self, field: &str) -> Option<(f64, f64)> {
        self.specs()
            .into_iter()
            .find(|s| s.field == field)
            .and_then(|s| s.param.as_ref().map(|p| p.get_ref().range(s.nominal)))
    }
}

impl PlantDraw {
    /// The plant's vehicle parameters: the model's with this draw's changes.
    pub fn params(&self) -> VehicleParams {
        let mut params = VehicleParams::default().with_mass(self.mass_kg);
        // Table I's axle loads balance the CG only to their rounding: leave
        // them as printed unless the CG moves.
        if self.cg_shift_m != 0.0 {
            params = params.with_cg_shift(self.cg_shift_m);
        }
        params.yaw_inertia_kg_m2 = self.yaw_inertia_kg_m2;
        for tire in [&mut params.front_tire, &mut params.rear_tire] {
            tire.friction_mu = self.friction_mu;
            tire.stiffness_b = self.stiffness_b;
            tire.shape_c = self.shape_c;
        }
        params.rear_tire.friction_mu *= self.rear_friction_scale;
        params
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cis_core::random::{stream, unit};

    const D1: &str = include_str!("../../../deploy/campaign/d1.toml");

    fn draws(d: &Distribution, seed: u64, n: u64) -> Vec<PlantDraw> {
        (0..n)
            .map(|i| {
                let mut rng = stream(seed, i);
                d.draw(&mut || unit(&mut rng))
            })
            .collect()
    }

    #[test]
    fn d1_parses_and_its_draws_stay_in_range() {
        let d = Distribution::parse(D1, "d1.toml").unwrap();
        let all = draws(&d, 7, 500);
        let nominal = VehicleParams::default();
        for p in &all {
            assert!((0.6..1.0).contains(&p.friction_mu), "{p:?}");
            let mass = p.mass_kg / nominal.mass_kg;
            assert!((0.85..=1.15).contains(&mass), "{p:?}");
            let inertia = p.yaw_inertia_kg_m2 / nominal.yaw_inertia_kg_m2;
            assert!((0.85..=1.15).contains(&inertia), "{p:?}");
            assert!((0.9..=1.1).contains(&(p.stiffness_b / 13.0)), "{p:?}");
            assert!((0.95..=1.05).contains(&(p.shape_c / 1.285)), "{p:?}");
            assert!((0.0..0.05).contains(&p.lag_s), "{p:?}");
            assert_eq!(p.noise_position_m, 0.02);
            assert_eq!(p.tube_jitter_m, 0.02);
            assert_eq!(
                (p.cg_shift_m, p.bias_deg, p.rear_friction_scale),
                (0.0, 0.0, 1.0)
            );
        }
        // The draws spread over the ranges, not one corner of them.
        let low_mu = all.iter().filter(|p| p.friction_mu < 0.8).count();
        assert!((200..300).contains(&low_mu), "{low_mu} of 500 below 0.8");
        let (lo, hi) = d.range_of("tire.friction_mu").unwrap();
        assert_eq!((lo, hi), (0.6, 1.0));
        assert!(d.range_of("body.cg_shift_m").is_none());
    }

    #[test]
    fn draws_are_reproducible_per_run_and_independent_of_other_parameters() {
        let d = Distribution::parse(D1, "d1.toml").unwrap();
        assert_eq!(draws(&d, 7, 20), draws(&d, 7, 20));
        assert_ne!(draws(&d, 7, 20), draws(&d, 8, 20));
        // Run 13 alone equals run 13 of a campaign.
        let mut rng = stream(7, 13);
        assert_eq!(d.draw(&mut || unit(&mut rng)), draws(&d, 7, 20)[13]);
        // Fixing the mass leaves every other draw of the run as it was.
        let fixed = Distribution::parse(&format!("{D1}\n"), "x").unwrap();
        let mut fixed = fixed;
        fixed.body.mass_kg = None;
        for (a, b) in draws(&d, 7, 20).iter().zip(draws(&fixed, 7, 20)) {
            assert_eq!(b.mass_kg, VehicleParams::default().mass_kg);
            assert_eq!(
                (a.friction_mu, a.lag_s, a.yaw_inertia_kg_m2),
                (b.friction_mu, b.lag_s, b.yaw_inertia_kg_m2)
            );
        }
    }

    #[test]
    fn an_empty_file_is_the_nominal_plant() {
        let d = Distribution::parse("", "empty.toml").unwrap();
        let p = draws(&d, 1, 1)[0];
        assert_eq!(p.params(), VehicleParams::default());
        assert_eq!(
            (p.lag_s, p.noise_position_m, p.tube_jitter_m),
            (0.0, 0.0, 0.0)
        );
        assert_eq!(p.rate_limit_deg_s, 70.0);
    }

    #[test]
    fn errors_name_the_file_line_and_field() {
        let cases = [
            (
                "[tire]\nfriction_mu = \"high\"\n",
                "line 2",
                "tire.friction_mu",
            ),
            (
                "[tire]\nfriction_mu = { uniform = [1.0, 0.6] }\n",
                "line 2",
                "tire.friction_mu",
            ),
            (
                "[body]\n\nmass_kg = { relative_pct = 150 }\n",
                "line 3",
                "body.mass_kg",
            ),
            (
                "[body]\nmass_kg = { gaussian = 3 }\n",
                "line 2",
                "body.mass_kg",
            ),
            (
                "[tire]\nfriction_mu = { uniform = [0.0, 1.0] }\n",
                "line 2",
                "tire.friction_mu",
            ),
            ("[actuator]\nlag_s = -0.01\n", "line 2", "actuator.lag_s"),
            ("[sensor]\nposition = 0.02\n", "line 2", "sensor.position"),
            (
                "[perception]\ntube_jitter_m = 0.5\n",
                "line 2",
                "perception.tube_jitter_m",
            ),
        ];
        for (text, line, field) in cases {
            let message = Distribution::parse(text, "bad.toml")
                .unwrap_err()
                .to_string();
            assert!(
                message.starts_with("plant distribution bad.toml: ")
                    && message.contains(line)
                    && message.contains(&format!("field `{field}`")),
                "{text:?} gave: {message}"
            );
        }
    }
}
