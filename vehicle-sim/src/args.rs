//! The command line of `vehicle-sim`. Every numeric option has a range in
//! its help, checked by value (negative numbers parse, then are judged),
//! and the error names the option.

use std::path::PathBuf;

use clap::Parser;

use crate::config::{self, ConfigError, Field, Inputs};

/// Simulate the car and close the loop with the planner over iceoryx2.
///
/// The plant may differ from the planner's model: a plant file (--plant)
/// and the flags below set the true vehicle, its steering actuator and the
/// state sensor; a flag overrides the file.
#[derive(Debug, Parser)]
#[command(name = "vehicle-sim", version)]
pub struct Args {
    /// Wait for the planner's command at every 100 ms cycle (deterministic).
    #[arg(long)]
    pub lockstep: bool,
    /// With --lockstep: never run faster than real time (each 10 ms step
    /// waits for a 10 ms tick), so a run lasts its wall-clock time while
    /// staying deterministic. For tests of things that happen in wall time.
    #[arg(long, requires = "lockstep")]
    pub paced: bool,
    /// Simulated time to run, s, in [0.01, 600].
    #[arg(
        long,
        value_name = "S",
        value_parser = cis_core::duration::seconds,
        default_value_t = 3.0,
        allow_negative_numbers = true
    )]
    pub run: f64,
    /// The road, for the initial steady cornering.
    #[command(flatten)]
    pub road: cis_cli::road::RoadArgs,
    /// Speed, m/s, in [5, 70].
    #[arg(
        long,
        value_name = "M_S",
        default_value_t = 35.0,
        allow_negative_numbers = true
    )]
    pub speed: f64,
    /// Steer the rear axle too.
    #[arg(long)]
    pub four_wheel: bool,
    /// A TOML plant file: [vehicle], [actuator], [sensor] and [sensor.sigma]
    /// (see deploy/plants/ and the README); unset fields are the nominal car.
    #[arg(long, value_name = "FILE")]
    pub plant: Option<PathBuf>,
    /// Plant friction coefficient of both axles, in [0.05, 2] (the planner assumes 0.8).
    #[arg(long, value_name = "MU", allow_negative_numbers = true)]
    pub mu: Option<f64>,
    /// Plant friction coefficient of the front axle, in [0.05, 2] (over --mu).
    #[arg(long, value_name = "MU", allow_negative_numbers = true)]
    pub mu_front: Option<f64>,
    /// Plant friction coefficient of the rear axle, in [0.05, 2] (over --mu).
    #[arg(long, value_name = "MU", allow_negative_numbers = true)]
    pub mu_rear: Option<f64>,
    /// Pacejka stiffness factor B of both axles, in [1, 50] (the model's 13).
    #[arg(long, value_name = "B", allow_negative_numbers = true)]
    pub tire_b: Option<f64>,
    /// Pacejka shape factor C of both axles, in [0.5, 2] (the model's 1.285).
    #[arg(long, value_name = "C", allow_negative_numbers = true)]
    pub tire_c: Option<f64>,
    /// Plant mass, kg, in [500, 10000] (the planner assumes 1982); the axle
    /// loads follow at the same CG.
    #[arg(long, value_name = "KG", allow_negative_numbers = true)]
    pub mass: Option<f64>,
    /// Plant yaw inertia, kg m^2, in [500, 50000] (the planner assumes 4892).
    #[arg(long, value_name = "KG_M2", allow_negative_numbers = true)]
    pub yaw_inertia: Option<f64>,
    /// CG moved forward at the same wheelbase, m, in [-1, 1] (negative:
    /// back); the axle loads follow.
    #[arg(long, value_name = "M", allow_negative_numbers = true)]
    pub cg_shift: Option<f64>,
    /// Steering-actuator lag (first-order time constant), ms, in [0, 500]; 0 = ideal.
    #[arg(long, value_name = "MS",
        value_parser = cis_core::duration::millis, allow_negative_numbers = true)]
    pub actuator_lag: Option<f64>,
    /// The actuator's rate limit, deg/s, each in [1, 360]: FRONT[,REAR]
    /// (default: the planner's 70 and 35).
    #[arg(
        long,
        value_name = "DEG_S",
        value_delimiter = ',',
        num_args = 1..=2,
        allow_negative_numbers = true
    )]
    pub actuator_rate_limit: Vec<f64>,
    /// Steering offset, deg, each in [-5, 5]: FRONT[,REAR]; the wheels point
    /// this far from what the steering sensor reports.
    #[arg(
        long,
        value_name = "DEG",
        value_delimiter = ',',
        num_args = 1..=2,
        allow_negative_numbers = true
    )]
    pub steering_bias: Vec<f64>,
    /// Age of the published state, ms, in [0, 1000], a multiple of 10.
    #[arg(long, value_name = "MS",
        value_parser = cis_core::duration::millis, allow_negative_numbers = true)]
    pub measurement_delay: Option<f64>,
    /// Seed of the measurement noise (sigmas in the plant file): publication
    /// k's noise is a function of (seed, k) alone.
    #[arg(long, value_name = "N")]
    pub noise_seed: Option<u64>,
    /// Commands older than this are stale: hold the steering angle, ms, in [10, 10000].
    #[arg(
        long,
        value_name = "MS",
        value_parser = cis_core::duration::millis,
        default_value_t = 200.0,
        allow_negative_numbers = true
    )]
    pub command_timeout: f64,
    /// In lockstep, re-send the cycle's state if no command came within this,
    /// ms, in [10, 10000].
    #[arg(
        long,
        value_name = "MS",
        value_parser = cis_core::duration::millis,
        default_value_t = 50.0,
        allow_negative_numbers = true
    )]
    pub retransmit: f64,
    /// Before the first state, wait until these processes are subscribed to
    /// cis/state, so that none misses the start (whatever else subscribes,
    /// such as a bridge); repeatable or comma-separated. None: start at once.
    #[arg(
        long,
        value_name = "ROLE",
        value_delimiter = ',',
        value_parser = ["planner", "perception-stub", "bridge"]
    )]
    pub wait_for: Vec<String>,
    /// How long to wait for them before giving up, s, in [0.1, 600].
    #[arg(
        long,
        value_name = "S",
        value_parser = cis_core::duration::seconds,
        default_value_t = 10.0,
        allow_negative_numbers = true
    )]
    pub subscriber_timeout: f64,
    /// Where to write the actual trajectory (JSON; a .csv beside it). Checked
    /// for writing before the run; replaced only at the end.
    #[arg(long, value_name = "FILE", default_value = "out/trajectory.json")]
    pub out: PathBuf,
    /// Publisher id in the message headers (default: the process id, so that a
    /// restarted process starts a new sequence that subscribers accept).
    #[arg(long)]
    pub publisher_id: Option<u32>,
    /// The real-time mode of the step loop.
    #[command(flatten)]
    pub realtime: cis_transport::realtime::RealtimeArgs,
}

const fn run_field(flag: &'static str, min: f64, max: f64, unit: &'static str) -> Field {
    Field {
        key: flag,
        flag: Some(flag),
        min,
        max,
        unit,
    }
}

pub const RUN: Field = run_field("--run", 0.01, 600.0, "s");
pub const RADIUS: Field = run_field(
    "--radius",
    cis_core::road::RADIUS_RANGE_M.0,
    cis_core::road::RADIUS_RANGE_M.1,
    "m",
);
pub const SPEED: Field = run_field("--speed", 5.0, 70.0, "m/s");
pub const COMMAND_TIMEOUT: Field = run_field("--command-timeout", 10.0, 10_000.0, "ms");
pub const RETRANSMIT: Field = run_field("--retransmit", 10.0, 10_000.0, "ms");
pub const SUBSCRIBER_TIMEOUT: Field = run_field("--subscriber-timeout", 0.1, 600.0, "s");

/// The run's own numeric options.
pub const RUN_FIELDS: [Field; 6] = [
    RUN,
    RADIUS,
    SPEED,
    COMMAND_TIMEOUT,
    RETRANSMIT,
    SUBSCRIBER_TIMEOUT,
];

impl Args {
    /// Checks the run's numeric options against their ranges.
    pub fn check(&self) -> Result<(), ConfigError> {
        let mut checked = Inputs::default();
        let values = [
            self.run,
            self.road.radius,
            self.speed,
            self.command_timeout,
            self.retransmit,
            self.subscriber_timeout,
        ];
        for (field, value) in RUN_FIELDS.iter().zip(values) {
            checked.set_flag(field, Some(value))?;
        }
        Ok(())
    }

    /// The plant flags given, checked and named by flag.
    pub fn plant_inputs(&self) -> Result<Inputs, ConfigError> {
        let mut inputs = Inputs::default();
        inputs.seed = self.noise_seed;
        let pairs = |values: &[f64]| (values.first().copied(), values.get(1).copied());
        let (rate_front, rate_rear) = pairs(&self.actuator_rate_limit);
        let (bias_front, bias_rear) = pairs(&self.steering_bias);
        let flags = [
            (&config::MU, self.mu),
            (&config::MU_FRONT, self.mu_front),
            (&config::MU_REAR, self.mu_rear),
            (&config::TIRE_B, self.tire_b),
            (&config::TIRE_C, self.tire_c),
            (&config::MASS, self.mass),
            (&config::YAW_INERTIA, self.yaw_inertia),
            (&config::CG_SHIFT, self.cg_shift),
            (&config::LAG, self.actuator_lag),
            (&config::RATE_LIMIT_FRONT, rate_front),
            (&config::RATE_LIMIT_REAR, rate_rear),
            (&config::BIAS_FRONT, bias_front),
            (&config::BIAS_REAR, bias_rear),
            (&config::DELAY, self.measurement_delay),
        ];
        for (field, value) in flags {
            inputs.set_flag(field, value)?;
        }
        Ok(inputs)
    }
}
