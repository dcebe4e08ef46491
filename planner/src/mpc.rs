//! The receding-horizon loop's decision logic, free of any transport: one
//! call per 100 ms planning cycle turns the newest state and tube into a
//! steering command. It never commands from a plan the verifier rejected:
//! it uses this cycle's verified plan, else the previous verified plan
//! shifted, else an explicit fallback (hold the lane, brake).
//!
//! A solve cut short by the deadline leaves an iterate the verifier
//! rejected. It is never commanded, but the next cycle's solve starts from
//! it (shifted), so a manoeuvre whose first solve needs more than one
//! cycle's budget converges over two or three cycles instead of never.

use std::time::Duration;

use cis_core::rk4;
use cis_core::state::{StateVector, SteeringRates};
use cis_core::wire::CommandKind;
use cis_core::DrivableTube;

use crate::error::PlanError;
use crate::ipopt::SolveStatus;
use crate::plan::Plan;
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
    /// IPOPT status or the reason no solve ran.
    pub status: String,
    pub iterations: usize,
    pub build_s: f64,
    pub solve_s: f64,
    pub verify_s: f64,
    /// Why this cycle did not produce a verified plan, for the log.
    pub failure: Option<String>,
}

impl CycleDecision {
    /// The flagged fallback (brake request), with no solve behind it.
    pub fn fallback(status: &str, reason: String, rates: SteeringRates) -> Self {
        Self {
            kind: CommandKind::Fallback,
            rates,
            brake_request: true,
            plan: None,
            source_plan_cycle: None,
            status: status.into(),
            iterations: 0,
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
    triggered: bool,
}

impl MpcController {
    pub fn new(planner: Planner) -> Self {
        Self {
            planner,
            last_verified: None,
            last_iterate: None,
            triggered: false,
        }
    }

    /// Whether the manoeuvre has started (the first tube with the obstacle arrived).
    pub fn triggered(&self) -> bool {
        self.triggered
    }

    /// Forgets the previous plan and the trigger (a new run: the plant restarted).
    pub fn reset(&mut self) {
        self.last_verified = None;
        self.last_iterate = None;
        self.triggered = false;
    }

    /// Forgets the verified plan and the cut iterate, keeping the trigger:
    /// after a command that is not the plan's (the fallback), the car no
    /// longer follows it, so neither shifting it nor warm-starting from it
    /// is sound.
    pub fn forget_plans(&mut self) {
        self.last_verified = None;
        self.last_iterate = None;
    }

    /// The state one control interval ahead under constant steering rates,
    /// by the planner's own model (RK4 at its integration step): where the
    /// plant will be when a command computed now takes effect.
    pub fn predict_next_interval(&self, state: &StateVector, rates: &SteeringRates) -> StateVector {
        let options = self.planner.options();
        let horizon = &options.horizon;
        (0..horizon.steps_per_interval).fold(*state, |x, _| {
            rk4::step(&options.params, &x, rates, horizon.step_s())
        })
    }

    /// Bounds each solve's time (the cycle's deadline).
    pub fn set_deadline(&mut self, deadline: Option<Duration>) {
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
            status: "not_started".into(),
            iterations: 0,
            build_s: 0.0,
            solve_s: 0.0,
            verify_s: 0.0,
            failure: None,
        };
        if !self.triggered && !obstacle_present {
            return decision;
        }
        self.triggered = true;
        // Warm-start only from the previous cycle's plan (its shift
        // matches). From the iterate the deadline cut, only its controls
        // (shifted) are the guess of a cold solve: its multipliers belong to
        // an unfinished barrier problem and mislead a warm start.
        // An iterate may be two cycles old (planning two ahead): shift it by its age.
        let iterate = self.last_iterate.as_ref().and_then(|(plan, from)| {
            let age = usize::try_from(cycle.checked_sub(*from)?).ok()?;
            (1..plan.controls.len())
                .contains(&age)
                .then_some((plan, age))
        });
        let result = match (previous(&self.last_verified, cycle), iterate) {
            (Some(verified), _) => self.planner.solve(state, tube, Some(verified)),
            (None, Some((iterate, age))) => {
                // `age` is in 1..len, so the tail is not empty.
                let n = iterate.controls.len();
                let mut guess = iterate.controls[age..].to_vec();
                guess.resize(n, iterate.controls[n - 1]);
                self.planner.solve_from_guess(state, tube, &guess)
            }
            (None, None) => self.planner.solve(state, tube, None),
        };
        self.last_iterate = None;
        match result {
            Ok(plan) => {
                decision.kind = CommandKind::Plan;
                decision.rates = plan.controls[0];
                decision.status = plan.info.status.to_string();
                decision.iterations = plan.info.iterations;
                decision.build_s = plan.info.build_s;
                decision.solve_s = plan.info.solve_time_s;
                decision.verify_s = plan.info.verify_s;
                decision.source_plan_cycle = Some(cycle);
                self.last_verified = Some((plan.clone(), cycle));
                decision.plan = Some(plan);
            }
            Err(error) => {
                decision.failure = Some(error.to_string());
                if let PlanError::Infeasible {
                    status,
                    iterations,
                    rejected,
                    ..
                } = error
                {
                    decision.status = status.to_string();
                    decision.iterations = iterations;
                    decision.build_s = rejected.info.build_s;
                    decision.solve_s = rejected.info.solve_time_s;
                    decision.verify_s = rejected.info.verify_s;
                    if status == SolveStatus::DeadlineExceeded {
                        self.last_iterate = Some((*rejected, cycle));
                    }
                } else {
                    decision.status = "invalid_input".into();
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
        }
        decision
    }
}

/// The plan in `slot` if it was made for the cycle before `cycle`.
fn previous(slot: &Option<(Plan, u64)>, cycle: u64) -> Option<&Plan> {
    slot.as_ref()
        .filter(|(_, from)| from + 1 == cycle)
        .map(|(plan, _)| plan)
}
