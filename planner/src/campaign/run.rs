//! One campaign run: draw the plant from the run's stream, close the loop
//! in process, judge the true trajectory.

use cis_core::body::BodyGeometry;
use cis_core::jitter::{jittered_tube, JitterError, JitterSettings};
use cis_core::perception::inputs::ScenarioError;
use cis_core::perception::TubeSchedule;
use cis_core::plant::{ActuatorSettings, Plant, PlantSettings};
use cis_core::random::{stream, unit};
use cis_core::road::{generate, LaneChangeSide, RoadError, RoadSpec, Scenario};
use cis_core::sensor::{NoiseSigmas, Sensor, SensorError, SensorSettings};
use cis_core::state::{StateVector, SteeringRates, U, X, Y};
use cis_core::traffic::{self, arc_along_host, CarOnRoad};
use cis_core::wire::{CandidateSide, DecisionKind};
use cis_core::{SteeringLimits, VehicleParams};
use rand::Rng;

use super::distribution::{Distribution, PlantDraw};
use super::metrics::{judge_in, Surroundings};
use super::{RunDecisions, RunRecord, RunSeeds};
use crate::audit::DecisionTally;
use crate::closed_loop::{
    self, Car, ControllerConfig, LoopController, LoopParts, LoopTrace, Perceived,
};
use crate::decider::{BrakingSettings, Decider};
use crate::estimate::ModelEstimate;
use crate::PlanError;

/// How far the tube reaches past the obstacle, m: as `perception-stub`
/// publishes it, for a loop that re-plans 3 s ahead for several seconds.
pub use cis_core::perception::TUBE_LENGTH_PAST_OBSTACLE_M;

/// The campaign's road: the seed scenario with the tube `perception-stub`
/// publishes when the obstacle is there from the start.
pub fn campaign_scenario() -> Result<Scenario, RoadError> {
    campaign_scenario_at(RoadSpec::default())
}

/// The campaign's road from `seed` (the seed's, at another speed).
pub fn campaign_scenario_at(seed: RoadSpec) -> Result<Scenario, RoadError> {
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
    #[error("run {index}: {cause}")]
    Perception { index: u64, cause: ScenarioError },
    #[error("cannot start the planner: {0}")]
    Planner(PlanError),
}

/// A scenario file's perception (`perception-stub --scenario-file`): each
/// cycle's candidate tubes as perception-stub builds them, and the decision
/// layer of the `planner` process over them.
pub struct ScenarioPerception {
    pub schedule: TubeSchedule,
    /// Each of the road's neighbouring lanes with its lane change's
    /// scenario (in the run's frame, the obstacle where the car meets it),
    /// in the road's order.
    pub lanes: Vec<(LaneChangeSide, Scenario)>,
    /// With an obstacle that leaves room beside it: the pass in the host
    /// lane, as the first lane's scenario with the pass's tube.
    pub host_pass: Option<Scenario>,
}

impl ScenarioPerception {
    pub fn new(schedule: TubeSchedule) -> Result<Self, RoadError> {
        let lanes = schedule
            .traffic()
            .lanes
            .iter()
            .map(|&side| {
                let spec = RoadSpec {
                    side,
                    ..schedule.road().clone()
                };
                generate(&spec, &VehicleParams::default()).map(|s| (side, s))
            })
            .collect::<Result<Vec<_>, _>>()?;
        let road = schedule.road();
        let host_pass = road.host_lane_passage_m().and_then(|passage| {
            let tube = traffic::host_lane_pass(road, road.obstacle_m, passage, 0.0)?;
            Some(Scenario {
                tube,
                ..lanes[0].1.clone()
            })
        });
        Ok(Self {
            schedule,
            lanes,
            host_pass,
        })
    }

    /// The first lane's scenario: where the car starts, and the plots' road.
    pub fn first_lane(&self) -> &Scenario {
        &self.lanes[0].1
    }

    /// The lanes steered into (a verified or a recovery plan's side; the
    /// host lane, without a pass beside the obstacle, counts as the first
    /// lane), else the first lane.
    fn judged_lanes(&self, trace: &LoopTrace) -> Vec<CandidateSide> {
        let first = candidate_side(self.lanes[0].0);
        let mut sides = Vec::new();
        for record in trace.cycles.iter().filter_map(|c| c.decision.as_ref()) {
            let steered = matches!(
                record.decision,
                DecisionKind::Steer | DecisionKind::NoneFeasible
            );
            let side = match record.side.filter(|_| steered) {
                Some(CandidateSide::Host) if self.host_pass.is_none() => first,
                Some(side) => side,
                None => continue,
            };
            if !sides.contains(&side) {
                sides.push(side);
            }
        }
        if sides.is_empty() {
            sides.push(first);
        }
        sides
    }

    fn lane(&self, side: CandidateSide) -> &Scenario {
        let lane = match side {
            CandidateSide::Outside => LaneChangeSide::Outside,
            CandidateSide::Inside => LaneChangeSide::Inside,
            CandidateSide::Host => return self.host_pass.as_ref().unwrap_or(self.first_lane()),
        };
        self.lanes
            .iter()
            .find(|(s, _)| *s == lane)
            .map_or(self.first_lane(), |(_, scenario)| scenario)
    }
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
    /// With a scenario file: its perception and the decision layer, in
    /// place of one controller on `scenario`'s tube.
    pub perception: Option<ScenarioPerception>,
    /// The scenario file `perception` came from.
    pub scenario_file: Option<std::path::PathBuf>,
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

/// The run's sensor: the publication's step and the sensed state, measured.
type Measure<'a> = &'a mut dyn FnMut(u64, &StateVector) -> StateVector;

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
    fn brake(&mut self, on: bool) {
        self.0.brake(on);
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
        let mut car = PlantCar(Plant::new(plant.clone(), self.scenario.initial_state));
        let mut measure = |k: u64, sensed: &StateVector| sensor.measure(k, sensed);
        let jitter = jitter_settings(&draw, seeds.jitter);
        jitter
            .check()
            .map_err(|cause| RunError::Jitter { index, cause })?;
        let mut rejected_jitter = 0u64;
        let (trace, final_estimate, decisions) = match &self.perception {
            None => {
                let (trace, estimate) =
                    self.loop_single(&mut car, &mut measure, &jitter, &mut rejected_jitter)?;
                (trace, estimate, None)
            }
            Some(perception) => {
                let (trace, estimate, decisions) = self.loop_decider(
                    perception,
                    (&mut car, &mut measure),
                    (index, jitter),
                    &mut rejected_jitter,
                )?;
                (trace, estimate, Some(decisions))
            }
        };
        let around = match (&self.perception, &decisions) {
            (Some(p), Some(d)) => Surroundings {
                lanes: d
                    .judged_lanes
                    .iter()
                    .filter(|&&side| side != CandidateSide::Host)
                    .map(|&side| p.lane(side))
                    .collect(),
                host_pass: p
                    .host_pass
                    .as_ref()
                    .filter(|_| d.judged_lanes.contains(&CandidateSide::Host)),
                schedule: Some(&p.schedule),
            },
            _ => Surroundings {
                lanes: vec![&self.scenario],
                host_pass: None,
                schedule: None,
            },
        };
        let mut metrics = judge_in(
            &trace.true_states,
            &plant.params,
            &self.body,
            &around,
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
            final_estimate,
            iterations: super::SolverIterations::of(&trace.cycles),
            replay: self.replay_command(index, replay_out),
            decisions,
        };
        Ok(RunOutcome {
            record,
            trace,
            plant,
        })
    }

    /// Runs the loop of `controller` for the run's duration, with the
    /// planner process's deadline and timing.
    fn close_loop(
        &self,
        controller: &mut dyn LoopController,
        car: &mut PlantCar,
        sensor: Measure<'_>,
        perception: &mut dyn FnMut(u64, f64, &StateVector) -> Perceived,
    ) -> LoopTrace {
        let timing = (self.controller.deadline, self.controller.timing);
        let parts = LoopParts {
            car,
            sensor,
            perception,
        };
        closed_loop::run(controller, timing, parts, self.duration_s)
    }

    /// One controller on the scenario's tube (the campaign without a
    /// scenario file).
    fn loop_single(
        &self,
        car: &mut PlantCar,
        measure: Measure<'_>,
        jitter: &JitterSettings,
        rejected_jitter: &mut u64,
    ) -> Result<(LoopTrace, ModelEstimate), RunError> {
        let mut controller = self.controller.build().map_err(RunError::Planner)?;
        let tube = &self.scenario.tube;
        let mut perceive = |cycle: u64, _t_s: f64, _measured: &StateVector| {
            if jitter.is_off() {
                return Perceived::single(tube.clone(), true);
            }
            // As perception-stub: a jittered tube that is not valid is
            // counted and the exact one published.
            let tube = jittered_tube(&self.scenario.spec, true, &jitter.draw(cycle))
                .unwrap_or_else(|_| {
                    *rejected_jitter += 1;
                    tube.clone()
                });
            Perceived::single(tube, true)
        };
        let trace = self.close_loop(&mut controller, car, measure, &mut perceive);
        Ok((trace, controller.estimate()))
    }

    /// The `planner` process's decision layer (one controller per side)
    /// over the candidates perception-stub would publish each cycle.
    fn loop_decider(
        &self,
        perception: &ScenarioPerception,
        (car, measure): (&mut PlantCar, Measure<'_>),
        (index, jitter): (u64, JitterSettings),
        rejected_jitter: &mut u64,
    ) -> Result<(LoopTrace, ModelEstimate, RunDecisions), RunError> {
        let mut decider = Decider::new(|| self.controller.build(), BrakingSettings::default())
            .map_err(RunError::Planner)?;
        let schedule = perception
            .schedule
            .clone()
            .with_jitter(jitter)
            .map_err(|cause| RunError::Perception { index, cause })?;
        let mut perceive = |cycle: u64, t_s: f64, measured: &StateVector| {
            // As perception-stub: the car where its measured state says.
            let car = CarOnRoad {
                arc_m: arc_along_host(schedule.road(), [measured[X], measured[Y]]),
                speed_m_s: measured[U],
            };
            let seen = schedule.perceived_for(t_s, cycle, &car);
            *rejected_jitter += u64::from(seen.jitter_failure.is_some());
            Perceived {
                tube: seen.tube.into_owned(),
                obstacle_present: seen.obstacle_present,
                candidates: seen.candidates,
                obstacle: seen.obstacle,
            }
        };
        let trace = self.close_loop(&mut decider, car, measure, &mut perceive);
        let mut tally = DecisionTally::default();
        for record in trace.cycles.iter().filter_map(|c| c.decision.as_ref()) {
            tally.add(record);
        }
        let decisions = RunDecisions {
            tally,
            judged_lanes: perception.judged_lanes(&trace),
        };
        Ok((trace, decider.estimate(), decisions))
    }
}

/// A lane change's side as the decision names it.
fn candidate_side(side: LaneChangeSide) -> CandidateSide {
    match side {
        LaneChangeSide::Outside => CandidateSide::Outside,
        LaneChangeSide::Inside => CandidateSide::Inside,
    }
}
