//! One campaign run: draw the plant from the run's stream, close the loop
//! in process, judge the true trajectory.

use cis_core::body::BodyGeometry;
use cis_core::jitter::{jittered_tube, JitterError, JitterSettings};
use cis_core::plant::{ActuatorSettings, Plant, PlantSettings};
use cis_core::random::{stream, unit};
use cis_core::road::{generate, RoadError, RoadSpec, Scenario};
use cis_core::sensor::{NoiseSigmas, Sensor, SensorError, SensorSettings};
use cis_core::state::{StateVector, SteeringRates};
use cis_core::{SteeringLimits, VehicleParams};
use rand::Rng;

use super::distribution::{Distribution, PlantDraw};
use super::metrics::judge;
use super::{RunRecord, RunSeeds};
use crate::closed_loop::{self, Car, ControllerConfig, LoopParts, LoopTrace, Perceived};
use crate::PlanError;

/// How far the tube reaches past the obstacle, m: as `perception-stub`
/// publishes it (`TUBE_LENGTH_PAST_OBSTACLE_M`), for a loop that re-plans
/// 3 s ahead for several seconds.
pub const TUBE_LENGTH_PAST_OBSTACLE_M: f64 = 300.0;

/// The campaign's road: the seed scenario with the tube `perception-stub`
/// publishes when the obstacle is there from the start.
pub fn campaign_scenario() -> Result<Scenario, RoadError> {
    let seed = RoadSpec::default();
    let spec = RoadSpec {
        end_m: seed
            .end_m
            .max(seed.obstacle_m + TUBE_LENGTH_PAST_OBSTACLE_M),
        ..seed
    };
    generate(&spec, &VehicleParams::default())
}

/// A run that could not be made (a plant draw is judged, never an error).
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error("run {index}: {cause}")]
    Sensor { index: u64, cause: SensorError },
    #[error("run {index}: {cause}")]
    Jitter { index: u64, cause: JitterError },
    #[error("cannot start the planner: {0}")]
    Planner(PlanError),
}

/// What every run of a campaign shares.
pub struct CampaignSetup {
    pub distribution: Distribution,
    pub seed: u64,
    pub controller: ControllerConfig,
    /// Simulated time per run, s (as `vehicle-sim --run`).
    pub duration_s: f64,
    pub body: BodyGeometry,
    pub scenario: Scenario,
    /// The command line up to the run's own flags, for replay commands.
    pub replay_prefix: String,
}

/// A finished run: its record and its trace.
pub struct RunOutcome {
    pub record: RunRecord,
    pub trace: LoopTrace,
    pub plant: PlantSettings,
}

/// The seeds of run `index`, then its plant: from the run's own stream
/// (seed, index): two seeds first, then one draw per parameter.
pub fn draw_run(distribution: &Distribution, seed: u64, index: u64) -> (RunSeeds, PlantDraw) {
    let mut rng = stream(seed, index);
    let seeds = RunSeeds {
        campaign: seed,
        run: index,
        sensor: rng.next_u64(),
        jitter: rng.next_u64(),
    };
    let draw = distribution.draw(&mut || unit(&mut rng));
    (seeds, draw)
}

/// The plant of a draw. The actuator's rear rate limit scales with the front's.
pub fn plant_settings(draw: &PlantDraw, four_wheel: bool) -> PlantSettings {
    let limits = SteeringLimits::default();
    let rate_scale = draw.rate_limit_deg_s.to_radians() / limits.front_rate_max_rad_s;
    PlantSettings {
        params: draw.params(),
        actuator: ActuatorSettings {
            lag_s: draw.lag_s,
            rate_limit_rad_s: [
                draw.rate_limit_deg_s.to_radians(),
                limits.rear_rate_max_rad_s * rate_scale,
            ],
            bias_rad: [draw.bias_deg.to_radians(), 0.0],
        },
        four_wheel,
        ..PlantSettings::default()
    }
}

/// The sensor of a draw: noise on both positions, and on the steering
/// angles of the steered axles. A front-only car's rear axle is locked and
/// has no angle sensor: its angle is known to be 0 (with noise on it the
/// verifier rejects every plan, the locked rear being off by the noise).
pub fn sensor_settings(draw: &PlantDraw, seed: u64, four_wheel: bool) -> SensorSettings {
    let steering_rad = draw.noise_steering_deg.to_radians();
    SensorSettings {
        sigma: NoiseSigmas {
            x_m: draw.noise_position_m,
            y_m: draw.noise_position_m,
            psi_rad: draw.noise_heading_deg.to_radians(),
            u_m_s: draw.noise_u_m_s,
            v_m_s: draw.noise_v_m_s,
            omega_rad_s: draw.noise_yaw_rate_deg_s.to_radians(),
            delta_f_rad: steering_rad,
            delta_r_rad: if four_wheel { steering_rad } else { 0.0 },
        },
        delay_s: draw.sensor_delay_s,
        seed,
    }
}

/// The perception jitter of a draw.
pub fn jitter_settings(draw: &PlantDraw, seed: u64) -> JitterSettings {
    JitterSettings {
        edge_sigma_m: draw.tube_jitter_m,
        obstacle_sigma_m: draw.obstacle_jitter_m,
        seed,
    }
}

struct PlantCar(Plant);

impl Car for PlantCar {
    fn state(&self) -> &StateVector {
        self.0.state()
    }
    fn sensed_state(&self) -> StateVector {
        self.0.sensed_state()
    }
    fn command(&mut self, rates: SteeringRates) {
        self.0.command(rates);
    }
    fn advance(&mut self, duration_s: f64) {
        self.0.advance(duration_s);
    }
}

impl CampaignSetup {
    /// The command that replays run `index` alone, writing into `out`.
    pub fn replay_command(&self, index: u64, out: &str) -> String {
        format!("{} --only-run {index} --out {out}", self.replay_prefix)
    }

    /// Runs and judges run `index`; `replay_out` is where its replay writes.
    pub fn run(&self, index: u64, replay_out: &str) -> Result<RunOutcome, RunError> {
        let (seeds, draw) = draw_run(&self.distribution, self.seed, index);
        let plant = plant_settings(&draw, self.controller.four_wheel);
        let mut sensor = Sensor::new(sensor_settings(
            &draw,
            seeds.sensor,
            self.controller.four_wheel,
        ))
        .map_err(|cause| RunError::Sensor { index, cause })?;
        let mut controller = self.controller.build().map_err(RunError::Planner)?;
        let mut car = PlantCar(Plant::new(plant.clone(), self.scenario.initial_state));
        let tube = &self.scenario.tube;
        let mut measure = |k: u64, sensed: &StateVector| sensor.measure(k, sensed);
        let jitter = jitter_settings(&draw, seeds.jitter);
        jitter
            .check()
            .map_err(|cause| RunError::Jitter { index, cause })?;
        let mut rejected_jitter = 0u64;
        let mut perceive = |cycle: u64, _t_s: f64| {
            if jitter.is_off() {
                return Perceived {
                    tube: tube.clone(),
                    obstacle_present: true,
                };
            }
            // As perception-stub: a jittered tube that is not valid is
            // counted and the exact one published.
            let tube = jittered_tube(&self.scenario.spec, true, &jitter.draw(cycle))
                .unwrap_or_else(|_| {
                    rejected_jitter += 1;
                    tube.clone()
                });
            Perceived {
                tube,
                obstacle_present: true,
            }
        };
        let trace = closed_loop::run(
            &mut controller,
            (self.controller.deadline, self.controller.timing),
            LoopParts {
                car: &mut car,
                sensor: &mut measure,
                perception: &mut perceive,
            },
            self.duration_s,
        );
        let mut metrics = judge(
            &trace.true_states,
            &plant.params,
            &self.body,
            &self.scenario,
            trace.command_counts(),
        );
        metrics.rejected_jitter = rejected_jitter;
        let record = RunRecord {
            index,
            seeds,
            plant: draw,
            passed: metrics.passed(),
            criteria: metrics.criteria(),
            peak_slip_deg: metrics.peak_slip_deg(),
            metrics,
            final_estimate: controller.estimator().estimate(),
            iterations: super::SolverIterations::of(&trace.cycles),
            replay: self.replay_command(index, replay_out),
        };
        Ok(RunOutcome {
            record,
            trace,
            plant,
        })
    }
}
