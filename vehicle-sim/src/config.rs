//! The plant's configuration: the inputs of a plant file
//! ([`crate::plant_file`]) and the flags that override it, both in the
//! user's units (ms, deg), each value checked against its documented range
//! and named in the error (the file's line and field, or the flag). The
//! result is the core's [`PlantSettings`] and [`SensorSettings`] in SI units.

use std::collections::BTreeMap;

use cis_core::plant::{ActuatorSettings, PlantSettings};
use cis_core::sensor::{NoiseSigmas, SensorSettings};
use cis_core::VehicleParams;

/// One numeric input: its key in the plant file, its flag, and its range.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Field {
    pub key: &'static str,
    pub flag: Option<&'static str>,
    pub min: f64,
    pub max: f64,
    pub unit: &'static str,
}

const fn field(
    key: &'static str,
    flag: Option<&'static str>,
    min: f64,
    max: f64,
    unit: &'static str,
) -> Field {
    Field {
        key,
        flag,
        min,
        max,
        unit,
    }
}

pub const MU: Field = field("vehicle.mu", Some("--mu"), 0.05, 2.0, "");
pub const MU_FRONT: Field = field("vehicle.mu_front", Some("--mu-front"), 0.05, 2.0, "");
pub const MU_REAR: Field = field("vehicle.mu_rear", Some("--mu-rear"), 0.05, 2.0, "");
pub const TIRE_B: Field = field("vehicle.tire_b", Some("--tire-b"), 1.0, 50.0, "");
pub const TIRE_B_FRONT: Field = field("vehicle.tire_b_front", None, 1.0, 50.0, "");
pub const TIRE_B_REAR: Field = field("vehicle.tire_b_rear", None, 1.0, 50.0, "");
pub const TIRE_C: Field = field("vehicle.tire_c", Some("--tire-c"), 0.5, 2.0, "");
pub const TIRE_C_FRONT: Field = field("vehicle.tire_c_front", None, 0.5, 2.0, "");
pub const TIRE_C_REAR: Field = field("vehicle.tire_c_rear", None, 0.5, 2.0, "");
pub const MASS: Field = field("vehicle.mass_kg", Some("--mass"), 500.0, 10_000.0, "kg");
pub const YAW_INERTIA: Field = field(
    "vehicle.yaw_inertia_kg_m2",
    Some("--yaw-inertia"),
    500.0,
    50_000.0,
    "kg m^2",
);
pub const CG_SHIFT: Field = field("vehicle.cg_shift_m", Some("--cg-shift"), -1.0, 1.0, "m");
pub const LAG: Field = field("actuator.lag_ms", Some("--actuator-lag"), 0.0, 500.0, "ms");
pub const RATE_LIMIT_FRONT: Field = field(
    "actuator.rate_limit_front_deg_s",
    Some("--actuator-rate-limit"),
    1.0,
    360.0,
    "deg/s",
);
pub const RATE_LIMIT_REAR: Field = field(
    "actuator.rate_limit_rear_deg_s",
    Some("--actuator-rate-limit"),
    1.0,
    360.0,
    "deg/s",
);
pub const BIAS_FRONT: Field = field(
    "actuator.bias_front_deg",
    Some("--steering-bias"),
    -5.0,
    5.0,
    "deg",
);
pub const BIAS_REAR: Field = field(
    "actuator.bias_rear_deg",
    Some("--steering-bias"),
    -5.0,
    5.0,
    "deg",
);
pub const DELAY: Field = field(
    "sensor.delay_ms",
    Some("--measurement-delay"),
    0.0,
    1000.0,
    "ms",
);
pub const SIGMA_X: Field = field("sensor.sigma.x_m", None, 0.0, 1.0, "m");
pub const SIGMA_Y: Field = field("sensor.sigma.y_m", None, 0.0, 1.0, "m");
pub const SIGMA_PSI: Field = field("sensor.sigma.psi_deg", None, 0.0, 5.0, "deg");
pub const SIGMA_U: Field = field("sensor.sigma.u_m_s", None, 0.0, 1.0, "m/s");
pub const SIGMA_V: Field = field("sensor.sigma.v_m_s", None, 0.0, 1.0, "m/s");
pub const SIGMA_OMEGA: Field = field("sensor.sigma.omega_deg_s", None, 0.0, 10.0, "deg/s");
pub const SIGMA_DELTA_F: Field = field("sensor.sigma.delta_f_deg", None, 0.0, 2.0, "deg");
pub const SIGMA_DELTA_R: Field = field("sensor.sigma.delta_r_deg", None, 0.0, 2.0, "deg");

/// Every numeric input of the plant (for the documentation's test).
pub const FIELDS: [Field; 26] = [
    MU,
    MU_FRONT,
    MU_REAR,
    TIRE_B,
    TIRE_B_FRONT,
    TIRE_B_REAR,
    TIRE_C,
    TIRE_C_FRONT,
    TIRE_C_REAR,
    MASS,
    YAW_INERTIA,
    CG_SHIFT,
    LAG,
    RATE_LIMIT_FRONT,
    RATE_LIMIT_REAR,
    BIAS_FRONT,
    BIAS_REAR,
    DELAY,
    SIGMA_X,
    SIGMA_Y,
    SIGMA_PSI,
    SIGMA_U,
    SIGMA_V,
    SIGMA_OMEGA,
    SIGMA_DELTA_F,
    SIGMA_DELTA_R,
];

/// A bad plant input, named where the user wrote it.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read plant file {path}: {source}")]
    Read {
        path: String,
        source: std::io::Error,
    },
    /// `place` names the file, line, column and field, or the flag.
    #[error("{place}: {why}")]
    Invalid { place: String, why: String },
}

/// Checked inputs by field key, in the user's units.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Inputs {
    values: BTreeMap<&'static str, f64>,
    pub seed: Option<u64>,
}

impl Inputs {
    pub fn get(&self, field: &Field) -> Option<f64> {
        self.values.get(field.key).copied()
    }

    /// Checks `value` for `field` and records it; `place` names where it came from.
    pub(crate) fn set(
        &mut self,
        field: &Field,
        value: f64,
        place: impl Fn() -> String,
    ) -> Result<(), ConfigError> {
        let invalid = |why: String| ConfigError::Invalid {
            place: place(),
            why,
        };
        if !(value.is_finite() && value >= field.min && value <= field.max) {
            let unit = if field.unit.is_empty() {
                String::new()
            } else {
                format!(" {}", field.unit)
            };
            return Err(invalid(format!(
                "must be in [{}, {}]{unit}, got {}",
                field.min,
                field.max,
                readable(value)
            )));
        }
        if field.key == DELAY.key {
            let periods = value / (cis_core::sensor::PUBLICATION_PERIOD_S * 1e3);
            if (periods - periods.round()).abs() > 1e-9 {
                return Err(invalid(format!(
                    "must be a multiple of the 10 ms publication period, got {}",
                    readable(value)
                )));
            }
        }
        self.values.insert(field.key, value);
        Ok(())
    }

    /// Records a flag's value (when given), checked and named by the flag.
    pub fn set_flag(&mut self, field: &Field, value: Option<f64>) -> Result<(), ConfigError> {
        let Some(value) = value else {
            return Ok(());
        };
        let flag = field.flag.unwrap_or(field.key);
        self.set(field, value, || flag.to_owned())
    }
}

/// A number as the user would write it: no 300 digits for 1e300.
pub fn readable(value: f64) -> String {
    let magnitude = value.abs();
    if magnitude != 0.0 && !(1e-3..1e6).contains(&magnitude) {
        format!("{value:e}")
    } else {
        format!("{value}")
    }
}

/// The plant and the sensor from the file's inputs overridden by the
/// flags'. A per-axle value beats a both-axle one from the same source;
/// any flag beats the file (`--mu` sets both axles over the file's).
pub fn build(file: &Inputs, flags: &Inputs, four_wheel: bool) -> (PlantSettings, SensorSettings) {
    let pick = |field: &Field| flags.get(field).or_else(|| file.get(field));
    let axle = |per_axle: &Field, both: &Field| {
        flags
            .get(per_axle)
            .or_else(|| flags.get(both))
            .or_else(|| file.get(per_axle))
            .or_else(|| file.get(both))
    };
    let mut params = VehicleParams::default();
    if let Some(mass_kg) = pick(&MASS) {
        params = params.with_mass(mass_kg);
    }
    // No shift keeps Table I's loads (the balance recomputed rounds them).
    if let Some(shift_m) = pick(&CG_SHIFT).filter(|&s| s != 0.0) {
        params = params.with_cg_shift(shift_m);
    }
    if let Some(inertia) = pick(&YAW_INERTIA) {
        params.yaw_inertia_kg_m2 = inertia;
    }
    let tires = [
        (
            &mut params.front_tire,
            [MU_FRONT, TIRE_B_FRONT, TIRE_C_FRONT],
        ),
        (&mut params.rear_tire, [MU_REAR, TIRE_B_REAR, TIRE_C_REAR]),
    ];
    for (tire, [mu, b, c]) in tires {
        tire.friction_mu = axle(&mu, &MU).unwrap_or(tire.friction_mu);
        tire.stiffness_b = axle(&b, &TIRE_B).unwrap_or(tire.stiffness_b);
        tire.shape_c = axle(&c, &TIRE_C).unwrap_or(tire.shape_c);
    }
    let nominal = ActuatorSettings::default();
    let deg = |field: &Field, default_rad: f64| pick(field).map_or(default_rad, f64::to_radians);
    let actuator = ActuatorSettings {
        lag_s: pick(&LAG).map_or(0.0, |ms| ms * 1e-3),
        rate_limit_rad_s: [
            deg(&RATE_LIMIT_FRONT, nominal.rate_limit_rad_s[0]),
            deg(&RATE_LIMIT_REAR, nominal.rate_limit_rad_s[1]),
        ],
        bias_rad: [deg(&BIAS_FRONT, 0.0), deg(&BIAS_REAR, 0.0)],
    };
    let plant = PlantSettings {
        params,
        actuator,
        four_wheel,
        ..PlantSettings::default()
    };
    let metres = |field: &Field| pick(field).unwrap_or(0.0);
    let radians = |field: &Field| deg(field, 0.0);
    let sensor = SensorSettings {
        sigma: NoiseSigmas {
            x_m: metres(&SIGMA_X),
            y_m: metres(&SIGMA_Y),
            psi_rad: radians(&SIGMA_PSI),
            u_m_s: metres(&SIGMA_U),
            v_m_s: metres(&SIGMA_V),
            omega_rad_s: radians(&SIGMA_OMEGA),
            delta_f_rad: radians(&SIGMA_DELTA_F),
            delta_r_rad: radians(&SIGMA_DELTA_R),
        },
        delay_s: pick(&DELAY).map_or(0.0, |ms| ms * 1e-3),
        seed: flags.seed.or(file.seed).unwrap_or(0),
    };
    (plant, sensor)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::args::Args;
    use crate::plant_file::read_plant_file;
    use clap::Parser;
    use std::path::Path;

    fn deploy(name: &str) -> std::path::PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../deploy/plants")
            .join(name)
    }

    fn file_with(text: &str) -> Result<Inputs, ConfigError> {
        let dir = std::env::temp_dir().join(format!("cis-plant-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(format!("p{}.toml", text.len()));
        std::fs::write(&path, text).unwrap();
        let result = read_plant_file(&path);
        std::fs::remove_file(path).ok();
        result
    }

    fn flags(args: &[&str]) -> Inputs {
        let args = Args::try_parse_from(std::iter::once("vehicle-sim").chain(args.iter().copied()))
            .unwrap();
        args.plant_inputs().unwrap()
    }

    #[test]
    fn the_nominal_file_is_the_planners_model() {
        let inputs = read_plant_file(&deploy("nominal.toml")).unwrap();
        let (plant, sensor) = build(&inputs, &Inputs::default(), false);
        assert_eq!(plant, PlantSettings::default());
        assert_eq!(sensor, SensorSettings::default());
        assert_eq!(
            build(&Inputs::default(), &Inputs::default(), false).0,
            plant
        );
    }

    #[test]
    fn the_d1_corner_file_sets_grip_mass_lag_and_noise() {
        let inputs = read_plant_file(&deploy("d1-corner.toml")).unwrap();
        let (plant, sensor) = build(&inputs, &Inputs::default(), false);
        assert_eq!(
            plant.params,
            VehicleParams::default()
                .with_friction(0.6)
                .with_mass(2279.3)
        );
        assert_eq!(plant.actuator.lag_s, 0.05);
        assert_eq!(plant.actuator.bias_rad, [0.0, 0.0]);
        let (got, want) = (sensor.sigma.as_array(), NoiseSigmas::d1().as_array());
        for i in 0..got.len() {
            assert!(
                (got[i] - want[i]).abs() < 1e-15,
                "sigma {i}: {} vs {}",
                got[i],
                want[i]
            );
        }
        assert_eq!((sensor.seed, sensor.delay_s), (1, 0.0));
    }

    #[test]
    fn flags_override_the_file_and_per_axle_beats_both() {
        let file = file_with(
            "[vehicle]\nmu = 0.6\nmu_front = 0.7\ntire_b = 12\n[actuator]\nlag_ms = 20\n[sensor]\nseed = 3\ndelay_ms = 30\n",
        )
        .unwrap();
        let (plant, sensor) = build(&file, &Inputs::default(), false);
        let p = plant.params;
        assert_eq!(
            (p.front_tire.friction_mu, p.rear_tire.friction_mu),
            (0.7, 0.6)
        );
        assert_eq!(
            (p.front_tire.stiffness_b, p.rear_tire.stiffness_b),
            (12.0, 12.0)
        );
        assert_eq!((sensor.seed, sensor.delay_s), (3, 0.03));
        let flags = flags(&[
            "--mu",
            "0.9",
            "--mu-rear",
            "0.5",
            "--actuator-lag",
            "0",
            "--noise-seed",
            "8",
            "--steering-bias",
            "0.5,-0.25",
            "--actuator-rate-limit",
            "40",
            "--cg-shift",
            "-0.2",
            "--yaw-inertia",
            "5000",
            "--tire-c",
            "1.2",
        ]);
        let (plant, sensor) = build(&file, &flags, false);
        let p = plant.params;
        assert_eq!(
            (p.front_tire.friction_mu, p.rear_tire.friction_mu),
            (0.9, 0.5)
        );
        assert_eq!((p.front_tire.shape_c, p.rear_tire.shape_c), (1.2, 1.2));
        assert_eq!(p.yaw_inertia_kg_m2, 5000.0);
        assert_eq!(p, {
            let mut q = VehicleParams::default().with_cg_shift(-0.2);
            q.yaw_inertia_kg_m2 = 5000.0;
            q.front_tire = p.front_tire;
            q.rear_tire = p.rear_tire;
            q
        });
        assert_eq!(plant.actuator.lag_s, 0.0);
        assert_eq!(
            plant.actuator.bias_rad,
            [0.5f64.to_radians(), (-0.25f64).to_radians()]
        );
        let nominal_rear = ActuatorSettings::default().rate_limit_rad_s[1];
        assert_eq!(
            plant.actuator.rate_limit_rad_s,
            [40f64.to_radians(), nominal_rear]
        );
        assert_eq!(sensor.seed, 8);
    }

    #[test]
    fn file_errors_are_one_line_with_file_line_and_field() {
        let cases = [
            (
                "[vehicle]\nmu = 0.7\nmass_kg = -3\n",
                "line 3",
                "vehicle.mass_kg",
                "[500, 10000]",
            ),
            (
                "[sensor.sigma]\nx_m = \"2 cm\"\n",
                "line 2",
                "sensor.sigma.x_m",
                "expected f64",
            ),
            (
                "[actuator]\nlag = 50\n",
                "line 2",
                "actuator.lag",
                "unknown field",
            ),
            (
                "[sensor]\ndelay_ms = 25\n",
                "line 2",
                "sensor.delay_ms",
                "multiple of the 10 ms",
            ),
            ("[sensor]\nseed = -1\n", "line 2", "sensor.seed", ""),
            (
                "[vehicle]\nmu = 1e300\n",
                "line 2",
                "vehicle.mu",
                "got 1e300",
            ),
            ("vehicle = 3\n", "line 1", "vehicle", ""),
        ];
        for (text, line, field, why) in cases {
            let message = file_with(text).unwrap_err().to_string();
            assert!(
                message.contains("plant file")
                    && message.contains(".toml")
                    && message.contains(line)
                    && message.contains(&format!("field `{field}`"))
                    && message.contains(why)
                    && !message.contains('\n'),
                "{text:?}: {message}"
            );
        }
    }

    #[test]
    fn every_range_is_in_the_help_of_its_flag() {
        use clap::CommandFactory;
        let command = Args::command();
        let fields = FIELDS.iter().chain(crate::args::RUN_FIELDS.iter());
        let mut checked = 0;
        for field in fields.filter(|f| f.flag.is_some()) {
            let flag = field.flag.unwrap().trim_start_matches("--");
            let arg = command
                .get_arguments()
                .find(|a| a.get_long() == Some(flag))
                .unwrap_or_else(|| panic!("no flag --{flag}"));
            let help = arg.get_help().map(|h| h.to_string()).unwrap_or_default();
            let range = format!("[{}, {}]", field.min, field.max);
            assert!(help.contains(&range), "--{flag}: {range} not in {help:?}");
            checked += 1;
        }
        assert_eq!(checked, 20);
    }

    #[test]
    fn negative_numbers_parse_and_are_judged_by_value() {
        let args = Args::try_parse_from(["vehicle-sim", "--speed", "-35"]).unwrap();
        let message = args.check().unwrap_err().to_string();
        assert_eq!(message, "--speed: must be in [5, 70] m/s, got -35");
        let args = Args::try_parse_from(["vehicle-sim", "--mu-front", "-0.8"]).unwrap();
        let message = args.plant_inputs().unwrap_err().to_string();
        assert_eq!(message, "--mu-front: must be in [0.05, 2], got -0.8");
        let args = Args::try_parse_from(["vehicle-sim", "--cg-shift", "-0.3"]).unwrap();
        assert_eq!(args.plant_inputs().unwrap().get(&CG_SHIFT), Some(-0.3));
        for bad in [
            ["--run", "1e9"],
            ["--actuator-lag", "1e9"],
            ["--speed", "1e-6"],
        ] {
            let args = Args::try_parse_from(["vehicle-sim", bad[0], bad[1]]).unwrap();
            let message = args
                .check()
                .and_then(|()| args.plant_inputs().map(|_| ()))
                .unwrap_err()
                .to_string();
            assert!(message.starts_with(bad[0]), "{message}");
        }
    }
}
