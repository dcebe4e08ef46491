//! The closed loop in one process, in lockstep, for the campaign: the same
//! order as the three processes of `vehicle-sim --lockstep`,
//! `perception-stub` and `planner --lockstep`, and the same
//! [`MpcController`]. Each 100 ms cycle:
//! 1. the sim has published its measured cycle-start state (it publishes
//!    one every 10 ms step; the sensor sees every one, so its noise and
//!    delay follow the same publications as in the process);
//! 2. perception gives the cycle's tube or candidate tubes (for the sim
//!    time and the measured position of that state);
//! 3. the planner runs [`MpcController::cycle`] on the one tube, or the
//!    decision layer ([`Decider::cycle`], as the `planner` process) over
//!    the candidates, for that cycle from the measured state;
//! 4. the sim applies the command and advances 10 steps of 10 ms.
//!
//! The planner process also plans the cycle-start state the sim publishes
//! last, whose command nobody applies; this loop skips it.

use std::time::Duration;

use cis_core::state::{StateVector, SteeringRates};
use cis_core::wire::{
    CandidateTube, CommandKind, DecisionRecord, Header, ObstacleTrack, TubeMsg, WIRE_VERSION,
};
use cis_core::DrivableTube;

use crate::campaign::metrics::CommandCounts;
use crate::decider::Decider;
use crate::estimate::ModelEstimate;
use crate::mpc::{CycleDecision, MpcController};
use crate::options::{IterationBudget, TimeBudget};
use crate::{Plan, PlanError, Planner, PlannerOptions, RobustOptions, SolverKind};

/// The options of the `planner` process that shape its commands.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControllerConfig {
    pub four_wheel: bool,
    pub solver: SolverKind,
    /// Bound on each solve (the lockstep planner has none by default).
    pub deadline: Option<Duration>,
    /// Back-off, actuator model and estimation (the process's `--robust`).
    pub robust: RobustOptions,
    /// SQP iterations per solve (`PlannerOptions::iteration_budget`).
    pub iteration_budget: Option<IterationBudget>,
    /// Wall time a solve may take (`PlannerOptions::time_budget`; the
    /// real-time process's `--warm-time-budget`, `--cold-time-budget`).
    pub time_budget: TimeBudget,
    /// When a cycle's command takes effect (the process's `--lockstep`).
    pub timing: LoopTiming,
}

/// When the command computed from cycle k's state takes effect.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum LoopTiming {
    /// At once: the sim waits for it (`planner --lockstep`).
    #[default]
    Lockstep,
    /// At cycle k+1's start, as in real time: the planner plans cycle k+1
    /// from its prediction of where the command under way takes the car,
    /// and the car runs that command through cycle k (the planner process's
    /// real-time path, without wall-clock effects).
    RealTime,
}

/// The real-time `planner` process's bound on each solve.
pub const REAL_TIME_DEADLINE: Duration = Duration::from_millis(80);

/// The real-time process's anytime bounds on a warm and a cold solve: about
/// twice a typical warm solve's, so that only the slow ones stop early; a
/// cold solve's leaves it one iteration before the deadline.
pub const REAL_TIME_BUDGET: TimeBudget = TimeBudget {
    warm: Some(Duration::from_millis(15)),
    cold: Some(Duration::from_millis(60)),
};

/// The real-time process's cap on each candidate's cold solve while the
/// decision is open ([`crate::decider::Decider::set_decision_time_budget`]).
pub const REAL_TIME_DECISION_BUDGET: Duration = Duration::from_millis(15);

/// The SQP iterations a cycle's solve may take (`--warm-iterations`,
/// `--cold-iterations`), chosen on the D1 campaign (README, Real time).
pub const DEFAULT_ITERATION_BUDGET: IterationBudget = IterationBudget { warm: 15, cold: 40 };

impl Default for ControllerConfig {
    fn default() -> Self {
        Self {
            four_wheel: false,
            solver: SolverKind::Sqp,
            deadline: None,
            robust: RobustOptions::CLOSED_LOOP,
            iteration_budget: Some(DEFAULT_ITERATION_BUDGET),
            time_budget: TimeBudget::default(),
            timing: LoopTiming::Lockstep,
        }
    }
}

impl ControllerConfig {
    /// The controller the `planner` process runs with these options: the one
    /// place it is built, for the process and the campaign alike.
    pub fn build(&self) -> Result<MpcController, PlanError> {
        let options = PlannerOptions {
            four_wheel: self.four_wheel,
            solver: self.solver,
            max_solve_time: self.deadline,
            robust: self.robust,
            iteration_budget: self.iteration_budget,
            time_budget: self.time_budget,
            ..PlannerOptions::default()
        };
        Ok(MpcController::new(Planner::new(options)?))
    }
}

/// The simulated car as the loop drives it (`cis_core::plant::Plant`).
pub trait Car {
    /// The true state.
    fn state(&self) -> &StateVector;
    /// What the sensors see: the true state with the steering sensor's angles.
    fn sensed_state(&self) -> StateVector;
    /// Steering rates from now on, rad/s.
    fn command(&mut self, rates: SteeringRates);
    /// Applies (`true`: the command requests braking) or releases the brakes.
    fn brake(&mut self, on: bool);
    fn advance(&mut self, duration_s: f64);
}

/// What perception publishes for one cycle: the tube and whether it holds
/// the obstacle, and (for the decision layer) the candidate tubes and the
/// obstacle's track.
pub struct Perceived {
    pub tube: DrivableTube,
    pub obstacle_present: bool,
    pub candidates: Vec<CandidateTube>,
    pub obstacle: Option<ObstacleTrack>,
}

impl Perceived {
    /// The one tube of a single-controller loop.
    pub fn single(tube: DrivableTube, obstacle_present: bool) -> Self {
        Self {
            tube,
            obstacle_present,
            candidates: Vec::new(),
            obstacle: None,
        }
    }
}

/// What the loop's planner is: one controller on one tube, or the
/// decision layer over the candidates (as the `planner` process runs it).
pub trait LoopController {
    /// A measured cycle-start state; returns the state to plan from.
    fn observe(&mut self, cycle: u64, measured: &StateVector) -> StateVector;
    /// A measured 10 ms publication between cycle starts.
    fn observe_sample(&mut self, step: u64, measured: &StateVector);
    fn set_deadline(&mut self, deadline: Option<Duration>);
    fn predict_next_interval(
        &self,
        cycle: u64,
        state: &StateVector,
        rates: &SteeringRates,
    ) -> StateVector;
    /// Plans `cycle` from `from` with what perception gave for `seen_cycle`;
    /// the decision layer's record too.
    fn plan(
        &mut self,
        cycle: u64,
        from: &StateVector,
        seen: &Perceived,
        seen_cycle: u64,
    ) -> (CycleDecision, Option<DecisionRecord>);
    fn estimate(&self) -> ModelEstimate;
}

/// The calls both planners answer alike: by their own methods of the name.
macro_rules! forward_loop_calls {
    ($planner:ty) => {
        fn observe(&mut self, cycle: u64, measured: &StateVector) -> StateVector {
            <$planner>::observe(self, cycle, measured)
        }
        fn observe_sample(&mut self, step: u64, measured: &StateVector) {
            <$planner>::observe_sample(self, step, measured);
        }
        fn set_deadline(&mut self, deadline: Option<Duration>) {
            <$planner>::set_deadline(self, deadline);
        }
        fn predict_next_interval(
            &self,
            cycle: u64,
            state: &StateVector,
            rates: &SteeringRates,
        ) -> StateVector {
            <$planner>::predict_next_interval(self, cycle, state, rates)
        }
        fn estimate(&self) -> ModelEstimate {
            self.estimator().estimate()
        }
    };
}

impl LoopController for MpcController {
    forward_loop_calls!(MpcController);
    fn plan(
        &mut self,
        cycle: u64,
        from: &StateVector,
        seen: &Perceived,
        _seen_cycle: u64,
    ) -> (CycleDecision, Option<DecisionRecord>) {
        let decision = self.cycle(cycle, from, &seen.tube, seen.obstacle_present);
        (decision, None)
    }
}

impl LoopController for Decider {
    forward_loop_calls!(Decider);
    fn plan(
        &mut self,
        cycle: u64,
        from: &StateVector,
        seen: &Perceived,
        seen_cycle: u64,
    ) -> (CycleDecision, Option<DecisionRecord>) {
        // The message perception-stub would publish for that cycle.
        let message = TubeMsg {
            header: Header {
                version: WIRE_VERSION,
                sequence: seen_cycle,
                publisher_id: 0,
                stamp_ns: 0,
            },
            tube: seen.tube.clone(),
            obstacle_present: seen.obstacle_present,
            cycle: seen_cycle,
            candidates: seen.candidates.clone(),
            obstacle: seen.obstacle,
        };
        let decided = self.cycle(cycle, from, &message);
        (decided.command, Some(decided.record))
    }
}

/// The sim's 10 ms publication period and the steps in a 100 ms cycle.
pub const STEP_S: f64 = 0.01;
pub const STEPS_PER_CYCLE: u64 = 10;

/// One cycle as the planner saw and decided it.
#[derive(Debug, Clone, PartialEq)]
pub struct CycleRecord {
    pub cycle: u64,
    pub measured: StateVector,
    pub kind: CommandKind,
    pub rates: SteeringRates,
    pub brake_request: bool,
    pub status: crate::PlanStatus,
    /// Solver iterations this cycle, and whether its full solve started warm.
    pub iterations: usize,
    pub warm_started: bool,
    /// Why the cycle has no verified plan of its own.
    pub failure: Option<String>,
    /// The estimator's belief the cycle planned with.
    pub model: ModelEstimate,
    /// The decision layer's record (none for a single controller).
    pub decision: Option<DecisionRecord>,
}

/// A run: the true state at every 10 ms step (the sim's samples) and the cycles.
#[derive(Debug, Clone, Default)]
pub struct LoopTrace {
    pub true_states: Vec<StateVector>,
    pub cycles: Vec<CycleRecord>,
    /// The first verified plan (for plots: planned against actual).
    pub first_plan: Option<Plan>,
}

impl LoopTrace {
    /// The applied commands by kind, and the brake requests.
    pub fn command_counts(&self) -> CommandCounts {
        let mut counts = CommandCounts::default();
        for c in &self.cycles {
            match c.kind {
                CommandKind::Plan => counts.plan += 1,
                CommandKind::Shifted => counts.shifted += 1,
                CommandKind::Fallback => counts.fallback += 1,
                CommandKind::Cruise => counts.cruise += 1,
                CommandKind::Recovery => counts.recovery += 1,
                CommandKind::Brake => counts.brake += 1,
            }
            counts.brake_requests += u64::from(c.brake_request);
        }
        counts
    }
}

/// The loop's parts: the car, the sensor (called at every publication with
/// the step index and the sensed state, returns the measured state) and
/// perception (called once per cycle with the cycle, its sim time and its
/// measured cycle-start state, as perception-stub receives it).
pub struct LoopParts<'a> {
    pub car: &'a mut dyn Car,
    pub sensor: &'a mut dyn FnMut(u64, &StateVector) -> StateVector,
    pub perception: &'a mut dyn FnMut(u64, f64, &StateVector) -> Perceived,
}

/// Runs `duration_s` of simulated time (as `vehicle-sim --run`), each
/// solve bounded by `deadline` (as the planner process sets it per cycle).
pub fn run(
    controller: &mut dyn LoopController,
    (deadline, timing): (Option<Duration>, LoopTiming),
    parts: LoopParts<'_>,
    duration_s: f64,
) -> LoopTrace {
    let LoopParts {
        car,
        sensor,
        perception,
    } = parts;
    let run_steps = (duration_s / STEP_S).round() as u64;
    let mut trace = LoopTrace::default();
    let mut step = 0u64;
    trace.true_states.push(*car.state());
    let mut measured = sensor(step, &car.sensed_state());
    // Real time: the command the car runs this cycle (decided the cycle before).
    let mut executing: SteeringRates = [0.0, 0.0];
    let mut executing_brake = false;
    while step < run_steps {
        let cycle = step / STEPS_PER_CYCLE;
        let sim_time_s = (step * 10_000_000) as f64 * 1e-9;
        let seen = perception(cycle, sim_time_s, &measured);
        controller.set_deadline(deadline);
        // As the planner process: every measured state feeds the estimator.
        let planning_state = controller.observe(cycle, &measured);
        let (plan_cycle, plan_from) = match timing {
            LoopTiming::Lockstep => (cycle, planning_state),
            LoopTiming::RealTime => (
                cycle + 1,
                controller.predict_next_interval(cycle, &planning_state, &executing),
            ),
        };
        let (decision, record) = controller.plan(plan_cycle, &plan_from, &seen, cycle);
        let brake = decision.brake_request;
        let (applied, applied_brake) = match timing {
            LoopTiming::Lockstep => (decision.rates, brake),
            LoopTiming::RealTime => (
                std::mem::replace(&mut executing, decision.rates),
                std::mem::replace(&mut executing_brake, brake),
            ),
        };
        car.command(applied);
        car.brake(applied_brake);
        if trace.first_plan.is_none() {
            trace.first_plan.clone_from(&decision.plan);
        }
        trace.cycles.push(CycleRecord {
            cycle,
            measured,
            kind: decision.kind,
            rates: applied,
            brake_request: decision.brake_request,
            status: decision.status,
            iterations: decision.iterations,
            warm_started: decision.warm_started,
            failure: decision.failure,
            model: controller.estimate(),
            decision: record,
        });
        for _ in 0..STEPS_PER_CYCLE {
            car.advance(STEP_S);
            step += 1;
            trace.true_states.push(*car.state());
            let published = sensor(step, &car.sensed_state());
            if step.is_multiple_of(STEPS_PER_CYCLE) {
                measured = published;
            } else {
                controller.observe_sample(step, &published);
            }
            if step >= run_steps {
                break;
            }
        }
    }
    trace
}
