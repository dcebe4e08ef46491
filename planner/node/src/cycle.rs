//! One planning cycle: take, plan (build, solve, verify inside the
//! planner), publish; each a span of the cycle's audit.

use std::time::Duration;

use cis_core::wire::{
    AuditRecord, CommandKind, CommandMsg, DecisionKind, DecisionRecord, PlanMsg, PlanStatus,
    StateMsg, TubeMsg,
};
use cis_planner::audit::AuditHandle;
use cis_planner::decider::{DecidedCycle, Decider};
use cis_transport::receiver::ReceiveCounters;
use cis_transport::{monotonic_ns, services, Sender, TransportError};
use iceoryx2::prelude::*;
use serde_json::Value;
use tracing::field::Empty;

use crate::Args;

/// What a cycle plans for: the cycle its command is for, the state it
/// plans from, and the solve's budget.
struct Target {
    cycle: u64,
    from: cis_core::StateVector,
    deadline: Option<Duration>,
}

/// The model a cycle planned with, for its audit record.
#[derive(Clone, Copy)]
struct ModelUsed {
    mu_front: f64,
    mu_rear: f64,
    yaw_inertia_kg_m2: f64,
    actuator_lag_ms: f64,
}

/// One planning cycle (a control interval).
const CYCLE: Duration = Duration::from_millis(100);

/// How long a real-time cycle waits for its own tube before planning with
/// the previous one (or the fallback, if there is none), ns.
const REAL_TIME_TUBE_WAIT_NS: u64 = 15_000_000;

pub struct Loop {
    lockstep: bool,
    max_state_age_ns: u64,
    max_tube_age_ns: u64,
    deadline: Option<Duration>,
    controller: Decider,
    commands: Sender<CommandMsg>,
    plans: Sender<PlanMsg>,
    audits: Sender<AuditRecord>,
    audit: AuditHandle,
    /// The audit file: each cycle's record as a JSON line.
    audit_lines: std::io::BufWriter<std::fs::File>,
    pending: Option<StateMsg>,
    tube: Option<TubeMsg>,
    last_answer: Option<CommandMsg>,
    state_publisher: Option<u32>,
    cycles: u64,
    dropped: u64,
    rejected: u64,
    /// Lockstep: the cycle whose tube is awaited, since when, and whether
    /// the wait was reported as long.
    tube_wait: Option<(u64, std::time::Instant, bool)>,
}

/// A lockstep wait for a tube longer than this is reported, once per cycle.
const LONG_TUBE_WAIT: Duration = Duration::from_secs(2);

impl Loop {
    pub fn new(
        node: &Node<ipc::Service>,
        args: &Args,
        controller: Decider,
        deadline: Option<Duration>,
        (audit, audit_lines): (AuditHandle, std::io::BufWriter<std::fs::File>),
    ) -> Result<Self, TransportError> {
        let id = args.publisher_id.unwrap_or_else(std::process::id);
        Ok(Self {
            lockstep: args.lockstep,
            max_state_age_ns: (args.max_state_age * 1e6) as u64,
            max_tube_age_ns: (args.max_tube_age * 1e6) as u64,
            deadline,
            controller,
            commands: Sender::new(node, services::COMMAND, id)?,
            plans: Sender::new(node, services::PLAN, id)?,
            audits: Sender::new(node, services::AUDIT, id)?,
            audit,
            audit_lines,
            pending: None,
            tube: None,
            last_answer: None,
            state_publisher: None,
            cycles: 0,
            dropped: 0,
            rejected: 0,
            tube_wait: None,
        })
    }

    pub fn cycles(&self) -> u64 {
        self.cycles
    }

    pub fn on_state(&mut self, state: StateMsg) {
        if self.state_publisher != Some(state.header.publisher_id) {
            // A new plant (a restarted sim): its cycles start again, and the
            // previous run's plans and answers do not apply to it.
            if self.state_publisher.is_some() {
                tracing::warn!(
                    publisher = state.header.publisher_id,
                    "a new state publisher: starting over"
                );
            }
            self.state_publisher = Some(state.header.publisher_id);
            self.last_answer = None;
            self.controller.reset();
        }
        if state.cycle_start {
            // Every cycle-start state, planned from or not (idempotent).
            self.controller.observe(state.cycle, &state.state);
            self.pending = Some(state);
        } else {
            // 10 ms publications: the estimator averages them.
            self.controller
                .observe_sample(state.sim_time_ns / 10_000_000, &state.state);
        }
    }

    pub fn on_tube(&mut self, tube: TubeMsg) {
        self.tube = Some(tube);
    }

    pub fn counters(&mut self, states: ReceiveCounters, tubes: ReceiveCounters) {
        self.dropped = states.out_of_order + tubes.out_of_order;
        self.rejected = states.rejected + tubes.rejected;
    }

    /// How much longer a real-time cycle waits for its tube, if one waits.
    pub fn tube_wait_left(&self) -> Option<Duration> {
        let state = self.pending.as_ref().filter(|_| !self.lockstep)?;
        if self.tube.as_ref().is_some_and(|t| t.cycle >= state.cycle) {
            return None;
        }
        let waited_ns = monotonic_ns().saturating_sub(state.header.stamp_ns);
        Some(Duration::from_nanos(
            REAL_TIME_TUBE_WAIT_NS.saturating_sub(waited_ns),
        ))
    }

    /// Plans the pending cycle if its inputs are there.
    pub fn try_plan(&mut self) -> Result<(), TransportError> {
        let Some(state) = self.pending else {
            return Ok(());
        };
        if let Some(answer) = self.last_answer {
            // Real time answers each state for the next cycle.
            let answered = answer.cycle.saturating_sub(u64::from(!self.lockstep));
            if state.cycle < answered {
                self.pending = None;
                return Ok(());
            }
            if state.cycle == answered && !self.lockstep {
                // Answered already, two ahead (see `run_cycle`).
                self.pending = None;
                return Ok(());
            }
            if state.cycle == answered {
                // The sim repeated the cycle's state: repeat the answer.
                self.pending = None;
                return self
                    .commands
                    .send(&CommandMsg {
                        header: self.commands.next_header(),
                        ..answer
                    })
                    .map(|_| ());
            }
        }
        let tube_behind = self.tube.as_ref().is_none_or(|t| t.cycle < state.cycle);
        if tube_behind {
            // perception-stub answers each cycle-start state with its tube:
            // wait for it (lockstep always; real time until the deadline of
            // `tube_wait_left`), then plan with what there is.
            let waited_ns = monotonic_ns().saturating_sub(state.header.stamp_ns);
            if self.lockstep {
                self.report_long_tube_wait(state.cycle);
                return Ok(());
            }
            if waited_ns < REAL_TIME_TUBE_WAIT_NS {
                return Ok(());
            }
        }
        self.pending = None;
        self.run_cycle(state)
    }

    /// Lockstep waits for the cycle's tube as long as it takes (the sim
    /// re-sends the state meanwhile); a long wait is said, once per cycle.
    fn report_long_tube_wait(&mut self, cycle: u64) {
        match &mut self.tube_wait {
            Some((waiting_for, since, reported)) if *waiting_for == cycle => {
                if !*reported && since.elapsed() > LONG_TUBE_WAIT {
                    *reported = true;
                    tracing::warn!(
                        cycle,
                        waited_s = since.elapsed().as_secs_f64(),
                        last_tube_cycle = self.tube.as_ref().map(|t| t.cycle),
                        "lockstep: still waiting for this cycle's tube on {} (is perception-stub running?)",
                        services::TUBE
                    );
                }
            }
            _ => self.tube_wait = Some((cycle, std::time::Instant::now(), false)),
        }
    }

    fn run_cycle(&mut self, state: StateMsg) -> Result<(), TransportError> {
        let taken_ns = monotonic_ns();
        // Every measured cycle-start state feeds the estimator, whatever
        // is then planned from it.
        let mut state = state;
        state.state = self.controller.observe(state.cycle, &state.state);
        let estimator = self.controller.estimator();
        let (friction, lag_s) = (estimator.friction(), estimator.lag_s());
        let yaw_inertia_kg_m2 = estimator.yaw_inertia_kg_m2();
        let model = ModelUsed {
            mu_front: friction[0],
            mu_rear: friction[1],
            yaw_inertia_kg_m2,
            actuator_lag_ms: lag_s * 1e3,
        };
        let span = tracing::info_span!(
            "cycle",
            cycle = state.cycle,
            state_sequence = state.header.sequence,
            kind = Empty,
            status = Empty,
            deadline_ns = self.deadline.map(|d| d.as_nanos() as u64).unwrap_or(0),
            deadline_met = Empty,
            state_to_take_ns = taken_ns.saturating_sub(state.header.stamp_ns),
            state_to_command_ns = Empty,
            command_to_apply_ns = state.command_latency_ns,
            dropped_stale_sequences = self.dropped,
            rejected_messages = self.rejected,
            // Cycles between the state and the command it gives.
            planned_ahead = u64::from(!self.lockstep),
            decision = Empty,
            side = Empty,
            braking_margin_m = Empty,
            outside_status = Empty,
            outside_verified = Empty,
            outside_peak_slip_deg = Empty,
            outside_iterations = Empty,
            outside_solve_ns = Empty,
            inside_status = Empty,
            inside_verified = Empty,
            inside_peak_slip_deg = Empty,
            inside_iterations = Empty,
            inside_solve_ns = Empty,
            host_status = Empty,
            host_verified = Empty,
            host_peak_slip_deg = Empty,
            host_iterations = Empty,
            host_solve_ns = Empty,
            // The model planned with (estimated online unless --estimate off).
            model_mu_front = model.mu_front,
            model_mu_rear = model.mu_rear,
            model_yaw_inertia_kg_m2 = model.yaw_inertia_kg_m2,
            model_actuator_lag_ms = model.actuator_lag_ms,
        );
        let entered = span.enter();
        let take = tracing::info_span!("take").entered();
        let tube = self.tube.clone();
        let stale = |stamp: u64, limit: u64| taken_ns.saturating_sub(stamp) > limit;
        let state_is_stale = stale(state.header.stamp_ns, self.max_state_age_ns);
        let input_problem = match &tube {
            None => Some("no tube received yet".to_owned()),
            Some(_) if state_is_stale => Some(format!(
                "state {} is {:.0} ms old",
                state.header.sequence,
                taken_ns.saturating_sub(state.header.stamp_ns) as f64 * 1e-6
            )),
            Some(t) if !self.lockstep && stale(t.header.stamp_ns, self.max_tube_age_ns) => {
                Some(format!(
                    "tube {} is {:.0} ms old",
                    t.header.sequence,
                    taken_ns.saturating_sub(t.header.stamp_ns) as f64 * 1e-6
                ))
            }
            _ => None,
        };
        drop(take);

        let target = match (&tube, &input_problem) {
            (Some(t), None) => self.target(&state, t)?,
            _ => Target {
                cycle: state.cycle + u64::from(!self.lockstep),
                from: state.state,
                deadline: self.deadline,
            },
        };
        if target.cycle > state.cycle + 1 {
            span.record("planned_ahead", target.cycle - state.cycle);
        }
        let (answer_cycle, plan_from, deadline) = (target.cycle, target.from, target.deadline);
        self.controller.set_deadline(deadline);
        let decided = match (&tube, input_problem) {
            (Some(tube), None) => self.controller.cycle(answer_cycle, &plan_from, tube),
            (tube, problem) => {
                let reason = problem.unwrap_or_default();
                tracing::warn!(cycle = state.cycle, %reason, "stale or missing input: fallback (hold the lane; brake once an obstacle is known)");
                let rates = self.controller.stale_input_rates(
                    answer_cycle,
                    (!state_is_stale).then_some(&plan_from),
                    tube.as_ref().map(|t| &t.tube),
                );
                let mut command =
                    cis_planner::mpc::CycleDecision::fallback(PlanStatus::NotSolved, reason, rates);
                // Brake only once an obstacle is known (the brakes act on
                // every brake request): a perception outage while cruising
                // holds the lane, it does not stop the car.
                command.brake_request = self
                    .controller
                    .would_plan(tube.as_ref().is_some_and(|t| t.obstacle_present));
                DecidedCycle {
                    command,
                    record: DecisionRecord {
                        decision: DecisionKind::NoInput,
                        ..DecisionRecord::cruise()
                    },
                }
            }
        };
        record_decision(&span, &decided.record);
        let decision = &decided.command;
        if let Some(why) = &decision.failure {
            match decision.kind {
                CommandKind::Shifted => {
                    tracing::warn!(cycle = state.cycle, %why, "no new verified plan: continuing on the previous one, shifted")
                }
                CommandKind::Fallback => {
                    tracing::warn!(cycle = state.cycle, %why, "no verified plan at all: fallback (hold the lane, brake)")
                }
                CommandKind::Recovery => {
                    tracing::warn!(cycle = state.cycle, %why, "no plan holds every constraint from here: recovery plan (back into the tube, brake)")
                }
                _ => {}
            }
        }

        let publish = tracing::info_span!("publish").entered();
        let command = self.send_command(
            &state,
            answer_cycle,
            decision.kind,
            decision.rates,
            decision.brake_request,
        )?;
        let published_ns = monotonic_ns();
        if let Some(plan) = &decision.plan {
            let message = PlanMsg {
                header: self.plans.next_header(),
                source_state_sequence: state.header.sequence,
                source_state_stamp_ns: state.header.stamp_ns,
                cycle: answer_cycle,
                kind: decision.kind,
                controls_rad_s: plan.controls.clone(),
                states: plan.states.clone(),
                peak_slip_deg: plan.peak_slip_deg,
                solve_status: decision.status,
                iterations: decision.iterations as u32,
                solve_ns: (decision.solve_s * 1e9) as u64,
                decision: decided.record.clone(),
            };
            self.plans.send(&message)?;
        }
        drop(publish);
        let state_to_command_ns = published_ns.saturating_sub(state.header.stamp_ns);
        let within =
            |limit: Duration| published_ns.saturating_sub(taken_ns) <= limit.as_nanos() as u64;
        let deadline_met =
            decided.status() != PlanStatus::DeadlineExceeded && deadline.is_none_or(within);
        span.record(
            "kind",
            format!("{:?}", decision.kind).to_lowercase().as_str(),
        );
        span.record("status", decision.status.as_str());
        span.record("deadline_met", deadline_met);
        span.record("state_to_command_ns", state_to_command_ns);
        drop(entered);
        drop(span);
        self.last_answer = Some(command);
        self.cycles += 1;
        self.publish_audit(&state, &decided, model)
    }

    /// Which cycle this state's command is for, planned from which state,
    /// with which solve budget. In real time a command takes effect at the
    /// next cycle's start, one interval after the state: plan from where the
    /// car will be then, under the command it executes now. With no verified
    /// plan to warm-start from, IPOPT's cold solve needs more than one
    /// cycle: command the next cycle at once (the old plan shifted, else the
    /// fallback) and plan the one after, from where that command takes the
    /// car, with one more cycle of time. The SQP's cold solve fits one
    /// cycle. Lockstep answers this cycle: the sim waits.
    fn target(&mut self, state: &StateMsg, tube: &TubeMsg) -> Result<Target, TransportError> {
        if self.lockstep {
            return Ok(Target {
                cycle: state.cycle,
                from: state.state,
                deadline: self.deadline,
            });
        }
        let executing = self
            .last_answer
            .filter(|a| a.cycle == state.cycle)
            .map_or([0.0, 0.0], |a| a.steering_rates_rad_s);
        let next = state.cycle + 1;
        let predicted =
            self.controller
                .predict_next_interval(state.cycle, &state.state, &executing);
        if !self.controller.would_plan(tube.obstacle_present)
            || self.controller.has_warm_start_for(next)
            || self.controller.cold_solve_fits_a_cycle()
        {
            return Ok(Target {
                cycle: next,
                from: predicted,
                deadline: self.deadline,
            });
        }
        let (kind, bridge, brake) = self.controller.bridge(next, &predicted, &tube.tube);
        self.send_command(state, next, kind, bridge, brake)?;
        tracing::warn!(
            cycle = state.cycle,
            bridge = ?kind,
            "no verified plan to warm-start from: bridging the next cycle, planning the one after"
        );
        Ok(Target {
            cycle: next + 1,
            from: self
                .controller
                .predict_next_interval(next, &predicted, &bridge),
            deadline: self.deadline.map(|d| d + CYCLE),
        })
    }

    fn send_command(
        &mut self,
        state: &StateMsg,
        cycle: u64,
        kind: CommandKind,
        rates: cis_core::state::SteeringRates,
        brake_request: bool,
    ) -> Result<CommandMsg, TransportError> {
        let command = CommandMsg {
            header: self.commands.next_header(),
            source_state_sequence: state.header.sequence,
            source_state_stamp_ns: state.header.stamp_ns,
            cycle,
            kind,
            steering_rates_rad_s: rates,
            brake_request,
        };
        self.commands.send(&command)?;
        self.controller.commanded(cycle, rates);
        Ok(command)
    }

    /// Publishes the cycle that just closed as its [`AuditRecord`] and
    /// writes the same record to the audit file.
    fn publish_audit(
        &mut self,
        state: &StateMsg,
        decided: &DecidedCycle,
        model: ModelUsed,
    ) -> Result<(), TransportError> {
        let decision = &decided.command;
        let Some(fields) = self.audit.take() else {
            return Ok(());
        };
        let u64_of = |key: &str| fields.get(key).and_then(Value::as_u64);
        let bool_of = |key: &str| fields.get(key).and_then(Value::as_bool);
        let message = AuditRecord {
            header: self.audits.next_header(),
            cycle: state.cycle,
            state_sequence: state.header.sequence,
            kind: decision.kind,
            solve_status: decision.status,
            iterations: decision.iterations as u32,
            warm_started: bool_of("warm_started"),
            feasible: bool_of("feasible"),
            take_ns: u64_of("take_ns"),
            build_ns: u64_of("build_ns"),
            solve_ns: u64_of("solve_ns"),
            verify_ns: u64_of("verify_ns"),
            publish_ns: u64_of("publish_ns"),
            cycle_ns: u64_of("cycle_ns").unwrap_or(0),
            state_to_take_ns: u64_of("state_to_take_ns").unwrap_or(0),
            state_to_command_ns: u64_of("state_to_command_ns").unwrap_or(0),
            deadline_ns: u64_of("deadline_ns").filter(|&ns| ns > 0),
            deadline_met: bool_of("deadline_met").unwrap_or(false),
            dropped_stale_sequences: self.dropped,
            rejected_messages: self.rejected,
            command_to_apply_ns: state.command_latency_ns,
            decision: decided.record.clone(),
            planned_ahead: u64_of("planned_ahead").unwrap_or(0),
            model_mu_front: model.mu_front,
            model_mu_rear: model.mu_rear,
            model_yaw_inertia_kg_m2: model.yaw_inertia_kg_m2,
            model_actuator_lag_ms: model.actuator_lag_ms,
        };
        // A full disk must not stop the planner; the loss shows as a missing line.
        if let Err(e) = cis_planner::audit::write_line(&mut self.audit_lines, &message) {
            tracing::warn!(cycle = state.cycle, %e, "cannot write the audit line");
        }
        self.audits.send(&message).map(|_| ())
    }
}

/// Records the decision on the cycle's span (so in the audit line): the
/// decision, its side, the braking margin and each candidate's solve.
fn record_decision(span: &tracing::Span, record: &DecisionRecord) {
    fn name(value: &impl serde::Serialize) -> String {
        serde_json::to_value(value)
            .ok()
            .and_then(|v| v.as_str().map(str::to_owned))
            .unwrap_or_default()
    }
    span.record("decision", name(&record.decision).as_str());
    if let Some(side) = record.side {
        span.record("side", side.name());
    }
    if let Some(margin) = record.braking_margin_m {
        span.record("braking_margin_m", margin);
    }
    for c in &record.candidates {
        // The span declares every side's fields; a name not declared is ignored.
        let key = |what: &str| format!("{}_{what}", c.side.name());
        span.record(key("status").as_str(), c.status.as_str());
        span.record(key("verified").as_str(), c.verified);
        if let Some(peak) = c.peak_slip_deg {
            span.record(key("peak_slip_deg").as_str(), peak);
        }
        span.record(key("iterations").as_str(), c.iterations);
        span.record(key("solve_ns").as_str(), c.solve_ns);
    }
}
