//! A campaign run for the three processes: its plant as a
//! `vehicle-sim --plant` file and the flags that give `vehicle-sim` and
//! `perception-stub` the run's sensor and jitter (for the check that the
//! multi-process loop gives the in-process loop's trajectory).

use std::fmt::Write as _;

use cis_core::jitter::JitterSettings;
use cis_core::plant::PlantSettings;
use cis_core::sensor::SensorSettings;

/// The plant file: every value the plant and the sensor differ in, in
/// the file's units (shortest round-trip decimals: a unit conversion is
/// the only rounding).
pub fn plant_file(plant: &PlantSettings, sensor: &SensorSettings) -> String {
    let p = &plant.params;
    let a = &plant.actuator;
    let s = &sensor.sigma;
    let mut out =
        String::from("# A campaign run's plant (cis campaign --only-run K --write-plant FILE).\n");
    let mut line = |key: &str, value: f64| {
        let _ = writeln!(out, "{key} = {value:?}");
    };
    line("[vehicle]\nmu_front", p.front_tire.friction_mu);
    line("mu_rear", p.rear_tire.friction_mu);
    line("tire_b_front", p.front_tire.stiffness_b);
    line("tire_b_rear", p.rear_tire.stiffness_b);
    line("tire_c_front", p.front_tire.shape_c);
    line("tire_c_rear", p.rear_tire.shape_c);
    line("mass_kg", p.mass_kg);
    line("yaw_inertia_kg_m2", p.yaw_inertia_kg_m2);
    let nominal = cis_core::VehicleParams::default();
    line("cg_shift_m", nominal.front_axle_m - p.front_axle_m);
    line("\n[actuator]\nlag_ms", a.lag_s * 1e3);
    line("rate_limit_front_deg_s", a.rate_limit_rad_s[0].to_degrees());
    line("rate_limit_rear_deg_s", a.rate_limit_rad_s[1].to_degrees());
    line("bias_front_deg", a.bias_rad[0].to_degrees());
    line("bias_rear_deg", a.bias_rad[1].to_degrees());
    line("\n[sensor]\ndelay_ms", sensor.delay_s * 1e3);
    line("\n[sensor.sigma]\nx_m", s.x_m);
    line("y_m", s.y_m);
    line("psi_deg", s.psi_rad.to_degrees());
    line("u_m_s", s.u_m_s);
    line("v_m_s", s.v_m_s);
    line("omega_deg_s", s.omega_rad_s.to_degrees());
    line("delta_f_deg", s.delta_f_rad.to_degrees());
    line("delta_r_deg", s.delta_r_rad.to_degrees());
    out
}

/// `vehicle-sim` flags beside `--plant FILE` (the seed is a flag: TOML
/// integers cannot hold every u64).
pub fn sim_flags(sensor: &SensorSettings) -> Vec<String> {
    vec!["--noise-seed".into(), sensor.seed.to_string()]
}

/// `perception-stub` flags for the run's jitter.
pub fn perception_flags(jitter: &JitterSettings) -> Vec<String> {
    vec![
        "--edge-jitter".into(),
        format!("{:?}", jitter.edge_sigma_m),
        "--obstacle-jitter".into(),
        format!("{:?}", jitter.obstacle_sigma_m),
        "--jitter-seed".into(),
        jitter.seed.to_string(),
    ]
}
