//! The TOML plant file (`vehicle-sim --plant FILE`): `[vehicle]`,
//! `[actuator]`, `[sensor]` and `[sensor.sigma]`, every field optional and
//! unknown ones refused. Errors name the file, line, column and field.

use cis_core::text::line_and_column;
use std::path::Path;

use serde::Deserialize;
use toml::Spanned;

use crate::config::{
    ConfigError, Field, Inputs, BIAS_FRONT, BIAS_REAR, CG_SHIFT, DELAY, LAG, MASS, MU, MU_FRONT,
    MU_REAR, RATE_LIMIT_FRONT, RATE_LIMIT_REAR, SIGMA_DELTA_F, SIGMA_DELTA_R, SIGMA_OMEGA,
    SIGMA_PSI, SIGMA_U, SIGMA_V, SIGMA_X, SIGMA_Y, TIRE_B, TIRE_B_FRONT, TIRE_B_REAR, TIRE_C,
    TIRE_C_FRONT, TIRE_C_REAR, YAW_INERTIA,
};

type Value = Option<Spanned<f64>>;

/// The plant file as written: every field optional (the nominal car where
/// unset), unknown fields rejected.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFile {
    #[serde(default)]
    vehicle: RawVehicle,
    #[serde(default)]
    actuator: RawActuator,
    #[serde(default)]
    sensor: RawSensor,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawVehicle {
    mu: Value,
    mu_front: Value,
    mu_rear: Value,
    tire_b: Value,
    tire_b_front: Value,
    tire_b_rear: Value,
    tire_c: Value,
    tire_c_front: Value,
    tire_c_rear: Value,
    mass_kg: Value,
    yaw_inertia_kg_m2: Value,
    cg_shift_m: Value,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawActuator {
    lag_ms: Value,
    rate_limit_front_deg_s: Value,
    rate_limit_rear_deg_s: Value,
    bias_front_deg: Value,
    bias_rear_deg: Value,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSensor {
    seed: Option<u64>,
    delay_ms: Value,
    #[serde(default)]
    sigma: RawSigma,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSigma {
    x_m: Value,
    y_m: Value,
    psi_deg: Value,
    u_m_s: Value,
    v_m_s: Value,
    omega_deg_s: Value,
    delta_f_deg: Value,
    delta_r_deg: Value,
}

impl RawFile {
    fn values(&self) -> [(&Value, Field); 26] {
        let (v, a, s) = (&self.vehicle, &self.actuator, &self.sensor.sigma);
        [
            (&v.mu, MU),
            (&v.mu_front, MU_FRONT),
            (&v.mu_rear, MU_REAR),
            (&v.tire_b, TIRE_B),
            (&v.tire_b_front, TIRE_B_FRONT),
            (&v.tire_b_rear, TIRE_B_REAR),
            (&v.tire_c, TIRE_C),
            (&v.tire_c_front, TIRE_C_FRONT),
            (&v.tire_c_rear, TIRE_C_REAR),
            (&v.mass_kg, MASS),
            (&v.yaw_inertia_kg_m2, YAW_INERTIA),
            (&v.cg_shift_m, CG_SHIFT),
            (&a.lag_ms, LAG),
            (&a.rate_limit_front_deg_s, RATE_LIMIT_FRONT),
            (&a.rate_limit_rear_deg_s, RATE_LIMIT_REAR),
            (&a.bias_front_deg, BIAS_FRONT),
            (&a.bias_rear_deg, BIAS_REAR),
            (&self.sensor.delay_ms, DELAY),
            (&s.x_m, SIGMA_X),
            (&s.y_m, SIGMA_Y),
            (&s.psi_deg, SIGMA_PSI),
            (&s.u_m_s, SIGMA_U),
            (&s.v_m_s, SIGMA_V),
            (&s.omega_deg_s, SIGMA_OMEGA),
            (&s.delta_f_deg, SIGMA_DELTA_F),
            (&s.delta_r_deg, SIGMA_DELTA_R),
        ]
    }
}

/// Reads a plant file: type errors and out-of-range values name the file,
/// the line and column, and the field, on one line.
pub fn read_plant_file(path: &Path) -> Result<Inputs, ConfigError> {
    let display = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
        path: display.clone(),
        source,
    })?;
    let place = |offset: Option<usize>, field: &str| {
        let (line, column) = offset.map_or((0, 0), |o| line_and_column(&text, o));
        format!("plant file {display}: line {line}, column {column}: field `{field}`")
    };
    let raw: RawFile =
        serde_path_to_error::deserialize(toml::Deserializer::new(&text)).map_err(|e| {
            // A spanned value's path ends in serde_spanned's private key.
            let path = e.path().to_string();
            let field = path
                .split('.')
                .filter(|segment| !segment.starts_with("$__"))
                .collect::<Vec<_>>()
                .join(".");
            let inner = e.into_inner();
            ConfigError::Invalid {
                place: place(inner.span().map(|s| s.start), &field),
                // toml's message may span lines (a snippet); keep its first.
                why: inner.message().lines().next().unwrap_or("").to_owned(),
            }
        })?;
    let mut inputs = Inputs::default();
    inputs.seed = raw.sensor.seed;
    for (value, field) in raw.values() {
        if let Some(value) = value {
            let at = value.span().start;
            inputs.set(&field, *value.get_ref(), || place(Some(at), field.key))?;
        }
    }
    Ok(inputs)
}
