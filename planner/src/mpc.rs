//! The receding-horizon loop's decision logic, free of any transport: one
//! call per 100 ms planning cycle turns the newest state and tube into a
//! steering command. It never commands a plan the verifier rejected as a
//! plan:
//! it uses this cycle's verified plan, else the previous verified plan
//! shifted, else an explicit fallback (hold the lane, brake). Where no plan
//! holds every constraint from the car's state (it is outside the tube, or
//! the problem is infeasible), a soft-constrained recovery plan from that
//! state steers it back, commanded as its own kind with a brake request.
//!
//! A solve cut short by the deadline leaves an iterate the verifier
//! rejected. It is never commanded, but the next cycle's solve starts from
//! it (shifted), so a manoeuvre whose first solve needs more than one
//! cycle's budget converges over two or three cycles instead of never.

use std::time::{Duration, Instant};

use cis_core::actuator::LagStep;
use cis_core::rk4;
use cis_core::state::{StateVector, SteeringRates, X, Y};
use cis_core::wire::CommandKind;
use cis_core::{DrivableTube, TubeError};

use crate::error::PlanError;
use crate::estimate::PlantEstimator;
use crate::plan::{Plan, PlanStatus};
use crate::planner::Planner;

/// What one cycle decided.
#[derive(Debug, Clone)]
pub struct CycleDecision {
    pub kind: CommandKind,
    /// Steering rates for the next interval, rad/s.
    pub rates: SteeringRates,
    pub brake_request: bool,
    /// This cycle's verified plan, if the solve produced one.
    pub plan: Option<Plan>,
    /// The plan the command comes from (this cycle's or the shifted one).
    pub source_plan_cycle: Option<u64>,
    /// How the cycle's solve ended (`NotSolved` when none ran; `failure`
    /// and the command's kind say why).
    pub status: PlanStatus,
    /// Solver iterations this cycle (the full problem's, plus a recovery's).
    pub iterations: usize,
    /// Whether the cycle's solve of the full problem started warm.
    pub warm_started: bool,
    pub build_s: f64,
    pub solve_s: f64,
    pub verify_s: f64,
    /// Why this cycle did not produce a verified plan, for the log.
    pub failure: Option<String>,
}

impl CycleDecision {
    /// The flagged fallback (brake request), with no solve behind it.
    pub fn fallback(status: PlanStatus, reason: String, rates: SteeringRates) -> Self {
        Self {
            kind: CommandKind::Fallback,
            rates,
            brake_request: true,
            plan: None,
            source_plan_cycle: None,
            status,
            iterations: 0,
            warm_started: false,
            build_s: 0.0,
            solve_s: 0.0,
            verify_s: 0.0,
            failure: Some(reason),
        }
    }
}

/// Cycle-to-cycle state of the controller.
pub struct MpcController {
    planner: Planner,
    last_verified: Option<(Plan, u64)>,
    /// The last rejected iterate of a solve the deadline stopped: a warm
    /// start only, never a command.
    last_iterate: Option<(Plan, u64)>,
    /// The last recovery plan: the next recovery's guess, never a command.
    last_recovery: Option<(Plan, u64)>,
    triggered: bool,
    deadline: Option<Duration>,
    /// The configured cold-solve time budget, before any cap.
    cold_time_budget: Option<Duration>,
    /// The decision's cap on this cycle's solving, recovery included.
    cap: Option<Duration>,
    /// The commands' history, the actuator's replay and the estimates.
    estimator: PlantEstimator,
}

impl MpcController {
    pub fn new(planner: Planner) -> Self {
        let options = planner.options();
        let estimator = PlantEstimator::new(
            options.robust.estimation,
            options.params,
            &options.horizon,
            options.robust.actuator_lag_s,
        );
        let deadline = options.max_solve_time;
        let cold_time_budget = options.time_budget.cold;
        Self {
            cold_time_budget,
            cap: None,
            planner,
            last_verified: None,
            last_iterate: None,
            last_recovery: None,
            triggered: false,
            deadline,
            estimator,
        }
    }

    /// A measured state at the start of `cycle` (every cycle's, whatever
    /// is planned from it): the estimator learns from it. Returns the
    /// state to plan from (the averaged estimate, see
    /// [`EstimatorOptions::average_states`]).
    pub fn observe(&mut self, cycle: u64, measured: &StateVector) -> StateVector {
        let steps = self.planner.options().horizon.steps_per_interval as u64;
        self.estimator
            .observe_sample(cycle.saturating_mul(steps), measured);
        self.estimator.observe(cycle, measured);
        self.estimator.planning_state(cycle, measured)
    }

    /// A published state between cycle starts, at 10 ms step `step` of the run.
    pub fn observe_sample(&mut self, step: u64, measured: &StateVector) {
        self.estimator.observe_sample(step, measured);
    }

    /// The estimator (its estimates, for the audit).
    pub fn estimator(&self) -> &PlantEstimator {
        &self.estimator
    }

    /// Records a command sent for `cycle` that did not come from
    /// [`MpcController::cycle`] (a bridge or stale-input fallback), so that
    /// the modelled actuator follows what the car was told.
    pub fn commanded(&mut self, cycle: u64, rates: SteeringRates) {
        self.estimator.record_command(cycle, rates);
    }

    /// Whether the manoeuvre has started (the first tube with the obstacle arrived).
    pub fn triggered(&self) -> bool {
        self.triggered
    }

    /// Forgets the previous plan and the trigger (a new run: the plant restarted).
    pub fn reset(&mut self) {
        self.last_verified = None;
        self.last_iterate = None;
        self.last_recovery = None;
        self.triggered = false;
        self.estimator.reset();
    }

    /// Forgets the verified plan and the cut iterate, keeping the trigger:
    /// after a command that is not the plan's (the fallback), the car no
    /// longer follows it, so neither shifting it nor warm-starting from it
    /// is sound.
    pub fn forget_plans(&mut self) {
        self.last_verified = None;
        self.last_iterate = None;
        self.last_recovery = None;
    }

    /// The state one control interval ahead of `cycle`'s start under
    /// constant steering rates, by the planner's own model (RK4 at its
    /// integration step, the modelled actuator): where the plant will be
    /// when a command computed now takes effect.
    pub fn predict_next_interval(
        &self,
        cycle: u64,
        state: &StateVector,
        rates: &SteeringRates,
    ) -> StateVector {
        let options = self.planner.options();
        let horizon = &options.horizon;
        let (params, lag_s) = if self.estimating() {
            (self.estimator.params(), self.estimator.lag_s())
        } else {
            (options.params, options.robust.actuator_lag_s)
        };
        let lag = LagStep::new(lag_s, horizon.step_s());
        let mut actual = self.estimator.actuator_rates_at(cycle);
        (0..horizon.steps_per_interval).fold(*state, |x, _| {
            let (mean, end) = lag.advance(&actual, rates);
            actual = end;
            rk4::step(&params, &x, &mean, horizon.step_s())
        })
    }

    fn estimating(&self) -> bool {
        let estimation = self.planner.options().robust.estimation;
        estimation.friction || estimation.yaw_inertia || estimation.lag
    }

    /// Caps the cycle's cold solving (`None`: the configured budget): the
    /// cold solve's time budget, and a recovery solve after it gets only
    /// what the cap leaves (none below [`MIN_RECOVERY_BUDGET`]).
    pub fn cap_cold_time_budget(&mut self, cap: Option<Duration>) {
        self.cap = cap;
        self.planner
            .set_cold_time_budget(self.capped_cold_budget(cap));
    }

    fn capped_cold_budget(&self, cap: Option<Duration>) -> Option<Duration> {
        match (self.cold_time_budget, cap) {
            (Some(own), Some(cap)) => Some(own.min(cap)),
            (own, cap) => own.or(cap),
        }
    }

    /// Bounds each solve's time (the cycle's deadline).
    pub fn set_deadline(&mut self, deadline: Option<Duration>) {
        self.deadline = deadline;
        self.planner.set_max_solve_time(deadline);
    }

    /// Whether a solve for `cycle` can warm-start from a verified plan of the
    /// cycle before (a warm solve fits one cycle; a cold one may not).
    pub fn has_warm_start_for(&self, cycle: u64) -> bool {
        previous(&self.last_verified, cycle).is_some()
    }

    /// The last verified plan's steering for `cycle`, if it still covers it,
    /// and the cycle that plan was made for.
    pub fn shifted_rates(&self, cycle: u64) -> Option<(SteeringRates, u64)> {
        self.last_verified.as_ref().and_then(|(plan, from)| {
            let age = usize::try_from(cycle.checked_sub(*from)?).ok()?;
            plan.controls.get(age).map(|rates| (*rates, *from))
        })
    }

    /// What to command for `cycle` while the solve runs for the one after:
    /// the last verified plan shifted if it covers it, else the fallback
    /// (steer back, brake). Returns the kind, the rates and the brake request.
    pub fn bridge(
        &self,
        cycle: u64,
        state: &StateVector,
        tube: &DrivableTube,
    ) -> (CommandKind, SteeringRates, bool) {
        match self.shifted_rates(cycle) {
            Some((rates, _)) => (CommandKind::Shifted, rates, false),
            None => (
                CommandKind::Fallback,
                self.fallback_rates(state, tube),
                true,
            ),
        }
    }

    /// Whether a cold solve fits in one cycle: the SQP's does (about 6 ms on
    /// the seed, 13 ms to call the 12 m obstacle infeasible); IPOPT's
    /// (110-130 ms) does not, so the node bridges a cycle for it.
    pub fn cold_solve_fits_a_cycle(&self) -> bool {
        self.planner.options().solver == crate::options::SolverKind::Sqp
    }

    /// Whether this cycle would start (or continue) the manoeuvre.
    pub fn would_plan(&self, obstacle_present: bool) -> bool {
        self.triggered || obstacle_present
    }

    /// Steering that holds the car in `lane` over the next `cycle_s` while
    /// its speed changes ([`crate::lane_keeping`]): the braking command's.
    pub fn lane_keeping_rates(
        &self,
        state: &StateVector,
        lane: &cis_core::LaneCentre,
        cycle_s: f64,
    ) -> SteeringRates {
        let options = self.planner.options();
        crate::lane_keeping::lane_keeping_rates(
            &options.params,
            &options.limits,
            if options.four_wheel { 2 } else { 1 },
            state,
            lane,
            cycle_s,
        )
    }

    /// The fallback's steering: back towards steady cornering in the target
    /// lane, rate-limited ("hold the lane"), rather than freezing a steering
    /// angle that may be mid-manoeuvre.
    pub fn fallback_rates(&self, state: &StateVector, tube: &DrivableTube) -> SteeringRates {
        self.planner.steer_back_guess(state, tube)[0]
    }

    /// The fallback's steering for a cycle whose input is stale, in order of
    /// trust. With a fresh `state` (`None`: stale), the last verified plan's
    /// while it still covers `cycle`: it was verified in the road's tube, and
    /// commanding it keeps the car on it. Else steer back by the last `tube`
    /// (the road does not move; a held mid-manoeuvre angle keeps turning the
    /// car), and with no fresh state or no tube, hold the wheel. Any steering
    /// but the plan's forgets the plan: a car that left it must not be
    /// steered by it later.
    pub fn stale_input_rates(
        &mut self,
        cycle: u64,
        state: Option<&StateVector>,
        tube: Option<&DrivableTube>,
    ) -> SteeringRates {
        if state.is_some() {
            if let Some((rates, _)) = self.shifted_rates(cycle) {
                return rates;
            }
        }
        self.forget_plans();
        match (state, tube) {
            (Some(state), Some(tube)) => self.fallback_rates(state, tube),
            _ => [0.0, 0.0],
        }
    }

    /// One planning cycle.
    pub fn cycle(
        &mut self,
        cycle: u64,
        state: &StateVector,
        tube: &DrivableTube,
        obstacle_present: bool,
    ) -> CycleDecision {
        let mut decision = CycleDecision {
            kind: CommandKind::Cruise,
            rates: [0.0, 0.0],
            brake_request: false,
            plan: None,
            source_plan_cycle: None,
            status: PlanStatus::NotSolved,
            iterations: 0,
            warm_started: false,
            build_s: 0.0,
            solve_s: 0.0,
            verify_s: 0.0,
            failure: None,
        };
        if !self.triggered && !obstacle_present {
            self.estimator.record_command(cycle, decision.rates);
            return decision;
        }
        self.triggered = true;
        let started = Instant::now();
        if self.estimating() {
            let (params, lag_s) = (self.estimator.params(), self.estimator.lag_s());
            self.planner.set_model(params, lag_s);
        }
        self.planner
            .set_actuator_rates(self.estimator.actuator_rates_at(cycle));
        // Right after a recovery the full problem seldom holds from here,
        // and finding that out costs a whole solve before the recovery's:
        // solve the recovery problem first. With the car back inside the
        // tube it is the full problem, so a verified answer is a plan.
        if previous(&self.last_recovery, cycle).is_some()
            && previous(&self.last_verified, cycle).is_none()
        {
            decision.failure = Some("recovering since the cycle before".into());
            if self.recover(&mut decision, cycle, state, tube, started) {
                self.estimator.record_command(cycle, decision.rates);
                return decision;
            }
            // The full problem gets what is left of the cycle's budget, and
            // of the decision's cap: the cap bounds the whole cycle.
            let left = self.deadline.map(|d| d.saturating_sub(started.elapsed()));
            self.planner.set_max_solve_time(left);
            if let Some(cap) = self.cap {
                let cap_left = cap.saturating_sub(started.elapsed());
                self.planner
                    .set_cold_time_budget(self.capped_cold_budget(Some(cap_left)));
            }
        }
        let result = self.solve_strict(cycle, state, tube);
        self.planner.set_max_solve_time(self.deadline);
        self.planner
            .set_cold_time_budget(self.capped_cold_budget(self.cap));
        decision.warm_started = match &result {
            Ok(plan) => plan.info.warm_started,
            Err(PlanError::Infeasible { rejected, .. }) => rejected.info.warm_started,
            Err(_) => false,
        };
        self.last_iterate = None;
        match result {
            Ok(plan) => {
                self.command_plan(&mut decision, plan, cycle);
                // A recovery tried first may have left its reason.
                decision.failure = None;
            }
            Err(error) => self.on_failure(&mut decision, error, cycle, state, tube, started),
        }
        self.estimator.record_command(cycle, decision.rates);
        decision
    }

    /// The cycle's solve of the full problem, warm from the previous
    /// cycle's plan, else from the iterate the deadline cut, else cold.
    fn solve_strict(
        &mut self,
        cycle: u64,
        state: &StateVector,
        tube: &DrivableTube,
    ) -> Result<Plan, PlanError> {
        // Warm-start only from the previous cycle's plan (its shift
        // matches). From the iterate the deadline cut, only its controls
        // (shifted) are the guess of a cold solve: its multipliers belong to
        // an unfinished barrier problem and mislead a warm start.
        // An iterate may be two cycles old (planning two ahead): shift it by its age.
        if let Some(verified) = previous(&self.last_verified, cycle) {
            return self.planner.solve(state, tube, Some(verified));
        }
        match shifted_guess(&self.last_iterate, cycle) {
            Some(guess) => self.planner.solve_from_guess(state, tube, &guess),
            None => self.planner.solve(state, tube, None),
        }
    }

    fn command_plan(&mut self, decision: &mut CycleDecision, plan: Plan, cycle: u64) {
        decision.kind = CommandKind::Plan;
        decision.rates = plan.controls[0];
        decision.brake_request = false;
        decision.status = plan.info.status;
        decision.iterations += plan.info.iterations;
        decision.build_s += plan.info.build_s;
        decision.solve_s += plan.info.solve_time_s;
        decision.verify_s += plan.info.verify_s;
        decision.source_plan_cycle = Some(cycle);
        self.last_verified = Some((plan.clone(), cycle));
        self.last_recovery = None;
        decision.plan = Some(plan);
    }

    /// No verified plan from the full problem: a recovery plan from where
    /// the car is when the car is outside the tube or the problem is
    /// infeasible, else (a cut solve) the previous plan shifted, else the
    /// flagged fallback.
    fn on_failure(
        &mut self,
        decision: &mut CycleDecision,
        error: PlanError,
        cycle: u64,
        state: &StateVector,
        tube: &DrivableTube,
        started: Instant,
    ) {
        decision.failure = Some(error.to_string());
        let mut least_violation = None;
        // Recover where no plan holds every constraint from here: the car
        // outside the tube, a problem the solver calls infeasible, or a
        // converged point the verifier rejects. A solver that failed or
        // was cut leaves the previous plan shifted in charge.
        let recoverable = match &error {
            PlanError::Infeasible { status, .. } => matches!(
                status,
                PlanStatus::Infeasible
                    | PlanStatus::IterationLimit
                    | PlanStatus::TimeBudgetSpent
                    | PlanStatus::Converged
            ),
            PlanError::InvalidTube(TubeError::StartOutside { .. }) => true,
            _ => false,
        };
        if let PlanError::Infeasible {
            status,
            iterations,
            rejected,
            ..
        } = error
        {
            decision.status = status;
            decision.iterations = iterations;
            decision.build_s = rejected.info.build_s;
            decision.solve_s = rejected.info.solve_time_s;
            decision.verify_s = rejected.info.verify_s;
            if status == PlanStatus::DeadlineExceeded {
                self.last_iterate = Some((*rejected, cycle));
            } else if matches!(
                status,
                PlanStatus::Infeasible | PlanStatus::IterationLimit | PlanStatus::TimeBudgetSpent
            ) {
                // Where the violation was still falling (the iteration
                // budget), the iterate is as far as the cycle can take it.
                least_violation = Some(*rejected);
            }
        } else {
            decision.status = PlanStatus::InvalidInput;
        }
        if recoverable {
            // With the car inside the tube the recovery problem is this
            // one: an infeasible solve's last iterate is already its least
            // violation, and a second solve would only repeat it.
            if let Some(plan) = least_violation
                .filter(|_| tube.distance_outside([state[X], state[Y]]) <= 0.0)
                .filter(recovery_usable)
            {
                self.command_recovery(decision, plan, cycle);
                return;
            }
            if self.recover(decision, cycle, state, tube, started) {
                return;
            }
        }
        match self.shifted_rates(cycle) {
            Some((rates, from)) => {
                decision.kind = CommandKind::Shifted;
                decision.rates = rates;
                decision.source_plan_cycle = Some(from);
            }
            _ => {
                // Hold the lane: steer back towards steady cornering
                // (rate-limited) rather than freeze a steering angle
                // that may be mid-manoeuvre, and brake.
                decision.kind = CommandKind::Fallback;
                decision.rates = self.fallback_rates(state, tube);
                decision.brake_request = true;
            }
        }
    }

    /// Commands `plan`, a least-violation plan the verifier rejects, as a
    /// flagged recovery with a brake request.
    fn command_recovery(&mut self, decision: &mut CycleDecision, plan: Plan, cycle: u64) {
        decision.kind = CommandKind::Recovery;
        decision.rates = plan.controls[0];
        decision.brake_request = true;
        decision.source_plan_cycle = Some(cycle);
        if let Some(v) = plan.verdict.largest_violation() {
            decision.failure = Some(format!(
                "{}; recovery plan: {v}",
                decision.failure.take().unwrap_or_default()
            ));
        }
        // The car leaves the verified plan's path: never shift it later.
        self.last_verified = None;
        self.last_recovery = Some((plan, cycle));
    }

    /// The soft-constrained recovery solve within what is left of the
    /// cycle's budget. Returns whether it gave the command: a verified plan
    /// (the back-off alone made the problem infeasible) or a recovery.
    fn recover(
        &mut self,
        decision: &mut CycleDecision,
        cycle: u64,
        state: &StateVector,
        tube: &DrivableTube,
        started: Instant,
    ) -> bool {
        let budget = match self.deadline {
            Some(deadline) => match deadline.checked_sub(started.elapsed()) {
                Some(left) if left >= MIN_RECOVERY_BUDGET => Some(left),
                _ => return false,
            },
            None => None,
        };
        // Under the decision's cap the recovery is an anytime solve in what
        // the cap leaves: the candidate's answer must not wait for it.
        let cap_left = match self.cap {
            Some(cap) => match cap.checked_sub(started.elapsed()) {
                Some(left) if left >= MIN_RECOVERY_BUDGET => Some(left),
                _ => return false,
            },
            None => None,
        };
        let guess = shifted_guess(&self.last_recovery, cycle)
            .or_else(|| previous(&self.last_verified, cycle).map(|p| shift_controls(p, 1)))
            .unwrap_or_else(|| self.planner.steer_back_guess(state, tube));
        self.planner.set_max_solve_time(budget);
        if cap_left.is_some() {
            self.planner
                .set_cold_time_budget(self.capped_cold_budget(cap_left));
        }
        let result = self.planner.solve_recovery(state, tube, &guess);
        self.planner.set_max_solve_time(self.deadline);
        self.planner
            .set_cold_time_budget(self.capped_cold_budget(self.cap));
        match result {
            Ok(plan) => {
                self.command_plan(decision, plan, cycle);
                decision.failure = None;
                true
            }
            Err(PlanError::Infeasible {
                status, rejected, ..
            }) if status != PlanStatus::DeadlineExceeded && recovery_usable(&rejected) => {
                decision.status = status;
                decision.iterations += rejected.info.iterations;
                decision.solve_s += rejected.info.solve_time_s;
                decision.verify_s += rejected.info.verify_s;
                self.command_recovery(decision, *rejected, cycle);
                true
            }
            Err(error) => {
                decision.failure = Some(format!(
                    "{}; recovery failed: {error}",
                    decision.failure.take().unwrap_or_default()
                ));
                false
            }
        }
    }
}

/// The least time a recovery solve is started with.
const MIN_RECOVERY_BUDGET: Duration = Duration::from_millis(5);

/// A recovery plan is commanded only if it keeps the steering within its
/// limits: the tube and the slips are what it may exceed.
fn recovery_usable(plan: &Plan) -> bool {
    use cis_core::verify::Constraint as C;
    plan.verdict
        .margins
        .iter()
        .filter(|m| {
            matches!(
                m.constraint,
                C::FrontSteeringAngle
                    | C::RearSteeringAngle
                    | C::FrontSteeringRate
                    | C::RearSteeringRate
                    | C::RearSteeringLocked
            )
        })
        .all(|m| !m.is_violated())
        && plan.controls.iter().flatten().all(|v| v.is_finite())
}

/// The controls of the plan in `slot` shifted by its age to `cycle`, the
/// last interval repeated; `None` if it is not from a cycle before.
fn shifted_guess(slot: &Option<(Plan, u64)>, cycle: u64) -> Option<Vec<SteeringRates>> {
    let (plan, from) = slot.as_ref()?;
    let age = usize::try_from(cycle.checked_sub(*from)?).ok()?;
    (1..plan.controls.len())
        .contains(&age)
        .then(|| shift_controls(plan, age))
}

/// `plan`'s controls moved `age` intervals ahead (`age` < their count).
fn shift_controls(plan: &Plan, age: usize) -> Vec<SteeringRates> {
    let n = plan.controls.len();
    let mut guess = plan.controls[age..].to_vec();
    guess.resize(n, plan.controls[n - 1]);
    guess
}

/// The plan in `slot` if it was made for the cycle before `cycle`.
fn previous(slot: &Option<(Plan, u64)>, cycle: u64) -> Option<&Plan> {
    slot.as_ref()
        .filter(|(_, from)| from + 1 == cycle)
        .map(|(plan, _)| plan)
}

impl MpcController {
    /// The recovery plan commanded for `cycle`, if that cycle's command
    /// was one (never verified: its verdict says by how much it violates).
    pub fn recovery_plan(&self, cycle: u64) -> Option<&Plan> {
        self.last_recovery
            .as_ref()
            .filter(|(_, from)| *from == cycle)
            .map(|(plan, _)| plan)
    }
}
