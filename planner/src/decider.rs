//! The CIS decision layer of the planner process: every cycle, brake if
//! braking alone avoids the obstacle, else solve every candidate lane
//! change perception offers (one [`MpcController`] per side, in parallel on
//! scoped threads), verify each, and command the verified plan with the
//! lowest peak slip ([`crate::decision::decide`]), keeping a change under
//! way until its lane becomes infeasible; with no verified candidate,
//! brake fully and steer by the least-violating plan, flagged.
//!
//! The controllers are not changed, only wrapped: each keeps its own warm
//! start and estimator, and every controller is told the command actually
//! sent, so that its actuator model follows the car whichever side commands.
//!
//! Braking is latched once decided (a re-check with the assumed model
//! would count the brakes' dead time again), with one way out: once the
//! dead time has passed, the deceleration measured from the car's speed
//! ([`BrakingWatch`]) re-checks it, and if braking falls short (a road
//! slipperier than assumed) the decision steers instead, once.

use std::time::Duration;

use cis_core::braking::{braking_avoids, BrakingModel, BrakingVerdict, Encounter};
use cis_core::state::{StateVector, SteeringRates, U};
use cis_core::wire::{
    CandidateReport, CandidateSide, CandidateTube, CommandKind, DecisionKind, DecisionRecord,
    PlanStatus, TubeMsg,
};
use cis_core::{DrivableTube, LaneCentre};

use crate::braking_watch::BrakingWatch;
use crate::decision::{decide, Candidate, Decision};
use crate::estimate::PlantEstimator;
use crate::mpc::{CycleDecision, MpcController};
use crate::PlanError;

/// The sides a decider keeps a controller for, in this order.
pub const SIDES: [CandidateSide; 3] = [
    CandidateSide::Outside,
    CandidateSide::Inside,
    CandidateSide::Host,
];

/// One planning cycle's control interval, s.
const CYCLE_S: f64 = 0.1;

/// How the braking check judges: the brakes' dead time and the share of
/// the (estimated) friction they use.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BrakingSettings {
    pub delay_s: f64,
    pub deceleration_fraction: f64,
    /// From the CG to the front bumper, m: the bumper must stop short.
    pub front_bumper_m: f64,
}

impl Default for BrakingSettings {
    fn default() -> Self {
        let params = cis_core::VehicleParams::default();
        Self {
            delay_s: cis_core::braking::DEFAULT_DELAY_S,
            deceleration_fraction: 1.0,
            front_bumper_m: params.front_axle_m
                + cis_core::body::BodyGeometry::default().front_overhang_m,
        }
    }
}

/// What one cycle decided: the command (as a controller would have given
/// it) and the decision record for the plan and audit messages.
#[derive(Debug, Clone)]
pub struct DecidedCycle {
    pub command: CycleDecision,
    pub record: DecisionRecord,
}

impl DecidedCycle {
    /// The commanded candidate's solve outcome (`NotSolved` for cruise and
    /// brake).
    pub fn status(&self) -> PlanStatus {
        self.command.status
    }
}

/// Owns one controller per candidate side and decides between them.
pub struct Decider {
    controllers: Vec<(CandidateSide, MpcController)>,
    braking: BrakingSettings,
    triggered: bool,
    /// Braking was decided: it stays (see the module documentation)
    /// unless the measured deceleration falls short.
    braking_latched: bool,
    /// Braking was decided and fell short: it is not decided again.
    braking_fell_short: bool,
    watch: BrakingWatch,
    /// The side of the lane change under way (the last steered into).
    under_way: Option<CandidateSide>,
    /// The side whose controller gave the last command: only its own plan,
    /// shifted, is one the car followed.
    followed: Option<CandidateSide>,
    /// The last verified peak per side (a shifted plan's).
    last_peak_deg: [Option<f64>; 3],
    /// The cycle's solve deadline, if any.
    deadline: Option<Duration>,
    /// While no change is under way and several candidates are solved, the
    /// cap on each one's cold-solve time: the first command waits for the
    /// slowest candidate.
    decision_time_budget: Option<Duration>,
}

/// With a change under way, the other candidates' share of the deadline:
/// they matter only if the lane under way fails, and the command waits for
/// every candidate (an infeasible one otherwise runs to the deadline).
const OTHER_CANDIDATES_DEADLINE_SHARE: u32 = 4;

fn index(side: CandidateSide) -> usize {
    SIDES.iter().position(|s| *s == side).unwrap_or(0)
}

impl Decider {
    /// `build` makes one controller (the same options for every side).
    pub fn new(
        mut build: impl FnMut() -> Result<MpcController, PlanError>,
        braking: BrakingSettings,
    ) -> Result<Self, PlanError> {
        BrakingModel::new(0.8, braking.deceleration_fraction, braking.delay_s)
            .map_err(|e| PlanError::UnsupportedOptions(e.to_string()))?;
        let controllers = SIDES
            .iter()
            .map(|&side| build().map(|c| (side, c)))
            .collect::<Result<_, _>>()?;
        Ok(Self {
            controllers,
            watch: BrakingWatch::new(braking.delay_s, CYCLE_S),
            braking,
            triggered: false,
            braking_latched: false,
            braking_fell_short: false,
            under_way: None,
            followed: None,
            last_peak_deg: [None; 3],
            deadline: None,
            decision_time_budget: None,
        })
    }

    fn primary(&self) -> &MpcController {
        &self.controllers[0].1
    }

    /// The controller whose plans the car follows (else the first).
    fn leading(&mut self) -> &mut MpcController {
        let i = self.followed.map_or(0, index);
        &mut self.controllers[i].1
    }

    pub fn observe(&mut self, cycle: u64, measured: &StateVector) -> StateVector {
        let mut planning = *measured;
        for (i, (_, c)) in self.controllers.iter_mut().enumerate() {
            let state = c.observe(cycle, measured);
            if i == 0 {
                planning = state;
            }
        }
        planning
    }

    pub fn observe_sample(&mut self, step: u64, measured: &StateVector) {
        for (_, c) in &mut self.controllers {
            c.observe_sample(step, measured);
        }
    }

    pub fn estimator(&self) -> &PlantEstimator {
        self.primary().estimator()
    }

    /// A command sent for `cycle`: every controller's actuator model follows it.
    pub fn commanded(&mut self, cycle: u64, rates: SteeringRates) {
        for (_, c) in &mut self.controllers {
            c.commanded(cycle, rates);
        }
    }

    pub fn reset(&mut self) {
        for (_, c) in &mut self.controllers {
            c.reset();
        }
        self.triggered = false;
        self.braking_latched = false;
        self.braking_fell_short = false;
        self.watch = BrakingWatch::new(self.braking.delay_s, CYCLE_S);
        self.under_way = None;
        self.followed = None;
        self.last_peak_deg = [None; 3];
    }

    pub fn set_deadline(&mut self, deadline: Option<Duration>) {
        self.deadline = deadline;
        for (_, c) in &mut self.controllers {
            c.set_deadline(deadline);
        }
    }

    /// Caps each candidate's cycle while the decision is open (no change
    /// under way, several candidates): the cold solve stops at the cap (the
    /// stop is checked between SQP iterations, so it may overrun by one),
    /// a recovery solve gets only what the cap leaves, and the iterate is
    /// verified and counts as that candidate's answer: the first command
    /// comes within the cap plus an iteration and a verification. A candidate cut
    /// there may lose the choice to a slower-converging better one;
    /// `None` (the default) waits for every candidate.
    pub fn set_decision_time_budget(&mut self, budget: Option<Duration>) {
        self.decision_time_budget = budget;
    }

    fn apply_time_budgets(&mut self, candidates: usize) {
        let open = self.under_way.is_none() && candidates > 1;
        let cap = self.decision_time_budget.filter(|_| open);
        for (_, c) in &mut self.controllers {
            c.cap_cold_time_budget(cap);
        }
    }

    /// Each side's deadline this cycle: the whole one for the lane under
    /// way (or for all before a change begins), a share for the others.
    fn apply_deadlines(&mut self) {
        let Some(full) = self.deadline else { return };
        let under_way = self.under_way;
        for (side, c) in &mut self.controllers {
            let share = match under_way {
                Some(u) if u != *side => full / OTHER_CANDIDATES_DEADLINE_SHARE,
                _ => full,
            };
            c.set_deadline(Some(share));
        }
    }

    pub fn has_warm_start_for(&self, cycle: u64) -> bool {
        self.followed
            .is_some_and(|side| self.controllers[index(side)].1.has_warm_start_for(cycle))
    }

    pub fn predict_next_interval(
        &self,
        cycle: u64,
        state: &StateVector,
        rates: &SteeringRates,
    ) -> StateVector {
        self.primary().predict_next_interval(cycle, state, rates)
    }

    pub fn would_plan(&self, obstacle_present: bool) -> bool {
        self.triggered || obstacle_present
    }

    pub fn cold_solve_fits_a_cycle(&self) -> bool {
        self.primary().cold_solve_fits_a_cycle()
    }

    /// What to command while the solve runs a cycle ahead (IPOPT's cold
    /// solve): the followed plan shifted, else the fallback.
    pub fn bridge(
        &mut self,
        cycle: u64,
        state: &StateVector,
        tube: &DrivableTube,
    ) -> (CommandKind, SteeringRates, bool) {
        self.leading().bridge(cycle, state, tube)
    }

    /// The fallback's steering for a stale input (see
    /// [`MpcController::stale_input_rates`]), by the followed plan.
    pub fn stale_input_rates(
        &mut self,
        cycle: u64,
        state: Option<&StateVector>,
        tube: Option<&DrivableTube>,
    ) -> SteeringRates {
        let rates = self.leading().stale_input_rates(cycle, state, tube);
        // Any steering but the followed plan's made it forget that plan.
        let kept = self.followed.is_some_and(|side| {
            self.controllers[index(side)]
                .1
                .shifted_rates(cycle)
                .is_some()
        });
        if !kept {
            self.followed = None;
        }
        rates
    }

    /// The braking check from `state` for the obstacle `message` tracks;
    /// `None` without a track (then only steering is judged).
    pub fn braking_verdict(
        &self,
        cycle: u64,
        state: &StateVector,
        message: &TubeMsg,
    ) -> Option<BrakingVerdict> {
        let model = BrakingModel::for_vehicle(
            &self.estimator().params(),
            self.braking.deceleration_fraction,
            self.braking.delay_s,
        )
        .ok()?;
        self.verdict_with(
            &model,
            host_lane(message).curvature_1_m(),
            cycle,
            state,
            message,
        )
    }

    /// The braking check with `model` (the assumed or the measured braking)
    /// on a lane of curvature `curvature_1_m`.
    fn verdict_with(
        &self,
        model: &BrakingModel,
        curvature_1_m: f64,
        cycle: u64,
        state: &StateVector,
        message: &TubeMsg,
    ) -> Option<BrakingVerdict> {
        let track = message.obstacle?;
        let speed_m_s = state[U].max(0.0);
        // Planning ahead of the tube's state: the gap shrinks meanwhile.
        let ahead_s = cycle.saturating_sub(message.cycle) as f64 * CYCLE_S;
        let closing_m_s = speed_m_s - track.speed_m_s;
        let gap_m = track.distance_m - self.braking.front_bumper_m - closing_m_s * ahead_s;
        braking_avoids(
            model,
            &Encounter {
                gap_m,
                speed_m_s,
                obstacle_speed_m_s: track.speed_m_s.max(0.0),
                lane_curvature_1_m: curvature_1_m,
            },
        )
        .ok()
    }

    /// One planning cycle from `state` with perception's `message`.
    pub fn cycle(&mut self, cycle: u64, state: &StateVector, message: &TubeMsg) -> DecidedCycle {
        if !self.triggered && !message.obstacle_present {
            let mut command = None;
            for (_, c) in &mut self.controllers {
                let d = c.cycle(cycle, state, &message.tube, false);
                command.get_or_insert(d);
            }
            let mut command = command.expect("a decider has controllers");
            command.status = PlanStatus::NotSolved;
            return DecidedCycle {
                command,
                record: DecisionRecord::cruise(),
            };
        }
        self.triggered = true;
        let verdict = self.braking_verdict(cycle, state, message);
        let margin = verdict.map(|v| v.margin_m).filter(|m| m.is_finite());
        let avoids = verdict.is_some_and(|v| v.avoids);
        if self.braking_latched {
            // The measured deceleration, held constant (see `BrakingWatch`).
            let measured = self
                .watch
                .measured_model(cycle, state[U])
                .and_then(|model| self.verdict_with(&model, 0.0, cycle, state, message));
            match measured {
                Some(verdict) if !verdict.avoids => {
                    // Escalate to steering; the brakes are released, as the
                    // lane change is planned at a constant speed.
                    tracing::warn!(
                        cycle,
                        measured_deceleration_m_s2 = verdict.deceleration_m_s2,
                        margin_m = verdict.margin_m,
                        "braking falls short of the obstacle: steering instead"
                    );
                    self.braking_latched = false;
                    self.braking_fell_short = true;
                }
                _ => {
                    let margin = measured.map(|v| v.margin_m).or(margin);
                    return self.brake(cycle, state, message, margin);
                }
            }
        } else if self.under_way.is_none() && avoids && !self.braking_fell_short {
            self.braking_latched = true;
            self.watch.start(cycle);
            return self.brake(cycle, state, message, margin);
        }
        self.apply_deadlines();
        self.apply_time_budgets(message.candidates.len());
        let solved = self.solve_candidates(cycle, state, &message.candidates);
        let reports: Vec<CandidateReport> =
            solved.iter().map(|(s, d)| self.report(*s, d)).collect();
        let candidates: Vec<Candidate<CandidateSide>> = solved
            .iter()
            .zip(&reports)
            .map(|((side, _), report)| Candidate {
                side: *side,
                verified: report.verified,
                peak_slip_deg: report.peak_slip_deg.unwrap_or(f64::NAN),
                violation: self.violation(*side, cycle, report),
            })
            .collect();
        let no_braking = BrakingVerdict {
            avoids: false,
            ..verdict.unwrap_or(BrakingVerdict {
                avoids: false,
                margin_m: f64::NEG_INFINITY,
                closing_distance_m: f64::NAN,
                stopping_distance_m: f64::NAN,
                deceleration_m_s2: f64::NAN,
            })
        };
        let decision = decide(&no_braking, &candidates, self.under_way);
        let mut record = DecisionRecord {
            decision: DecisionKind::Steer,
            side: None,
            braking_margin_m: margin,
            candidates: reports,
        };
        let pick = |side: CandidateSide| solved.iter().position(|(s, _)| *s == side);
        match decision {
            Decision::Steer { side, .. } => {
                let i = pick(side).expect("decided among the solved");
                let command = solved[i].1.clone();
                let status = record.candidates[i].status;
                self.under_way = Some(side);
                self.followed = Some(side);
                record.side = Some(side);
                self.finish(cycle, command, record, status)
            }
            Decision::Brake | Decision::NoneFeasible { .. } => {
                let least = match decision {
                    Decision::NoneFeasible { least_violation } => least_violation,
                    _ => None,
                };
                self.none_feasible(cycle, state, message, &solved, least, record)
            }
        }
    }

    /// Solves every candidate that has a controller, in parallel.
    fn solve_candidates(
        &mut self,
        cycle: u64,
        state: &StateVector,
        tubes: &[CandidateTube],
    ) -> Vec<(CandidateSide, CycleDecision)> {
        let mut jobs: Vec<(CandidateSide, &mut MpcController, &DrivableTube)> = Vec::new();
        let mut seen = [false; 3];
        let mut slots: Vec<Option<&mut MpcController>> =
            self.controllers.iter_mut().map(|(_, c)| Some(c)).collect();
        for candidate in tubes {
            let i = index(candidate.side);
            if std::mem::replace(&mut seen[i], true) {
                continue; // a side given twice: the first counts
            }
            if let Some(controller) = slots[i].take() {
                jobs.push((candidate.side, controller, &candidate.tube));
            }
        }
        if jobs.len() == 1 {
            // One candidate: no thread (today's single-lane road).
            let (side, controller, tube) = jobs.pop().expect("one job");
            return vec![(side, controller.cycle(cycle, state, tube, true))];
        }
        // The solves' spans stay children of the cycle's (the audit sums
        // their stages over the candidates).
        let parent = tracing::Span::current();
        std::thread::scope(|scope| {
            let handles: Vec<_> = jobs
                .into_iter()
                .map(|(side, controller, tube)| {
                    let parent = &parent;
                    scope.spawn(move || {
                        parent.in_scope(|| (side, controller.cycle(cycle, state, tube, true)))
                    })
                })
                .collect();
            handles
                .into_iter()
                .map(|h| h.join().expect("a candidate's solve panicked"))
                .collect()
        })
    }

    fn report(&self, side: CandidateSide, d: &CycleDecision) -> CandidateReport {
        let verified = match d.kind {
            CommandKind::Plan => true,
            // Only the plan the car follows may be continued shifted.
            CommandKind::Shifted => self.followed == Some(side),
            _ => false,
        };
        let peak = match (&d.plan, d.kind) {
            (Some(plan), CommandKind::Plan) => Some(plan.peak_slip_deg),
            (_, CommandKind::Shifted) if verified => self.last_peak_deg[index(side)],
            _ => None,
        };
        CandidateReport {
            side,
            status: d.status,
            verified: verified && peak.is_some_and(f64::is_finite),
            peak_slip_deg: peak.filter(|p| p.is_finite()),
            iterations: u32::try_from(d.iterations).unwrap_or(u32::MAX),
            solve_ns: (d.solve_s * 1e9) as u64,
        }
    }

    /// A rejected candidate's worst violation relative to its tolerance:
    /// its recovery plan's, infinite without one.
    fn violation(&self, side: CandidateSide, cycle: u64, report: &CandidateReport) -> f64 {
        if report.verified {
            return 0.0;
        }
        let controller = &self.controllers[index(side)].1;
        match controller
            .recovery_plan(cycle)
            .and_then(|p| p.verdict.largest_violation())
        {
            Some(v) if v.excess.is_finite() && v.tolerance > 0.0 => v.excess / v.tolerance,
            _ => f64::INFINITY,
        }
    }

    fn brake(
        &mut self,
        cycle: u64,
        state: &StateVector,
        message: &TubeMsg,
        margin: Option<f64>,
    ) -> DecidedCycle {
        // Hold the lane as the car slows.
        let lane = host_lane(message);
        let rates = self.leading().lane_keeping_rates(state, &lane, CYCLE_S);
        let mut command = CycleDecision::fallback(PlanStatus::NotSolved, String::new(), rates);
        command.kind = CommandKind::Brake;
        command.failure = None;
        self.followed = None;
        self.finish_with(
            cycle,
            command,
            DecisionRecord {
                decision: DecisionKind::Brake,
                side: None,
                braking_margin_m: margin,
                candidates: Vec::new(),
            },
            PlanStatus::NotSolved,
        )
    }

    /// No verified candidate: full braking, and the least-violating
    /// candidate's recovery plan if it gave one, else hold the lane.
    fn none_feasible(
        &mut self,
        cycle: u64,
        state: &StateVector,
        message: &TubeMsg,
        solved: &[(CandidateSide, CycleDecision)],
        least: Option<CandidateSide>,
        mut record: DecisionRecord,
    ) -> DecidedCycle {
        record.decision = DecisionKind::NoneFeasible;
        let recovery = least.and_then(|side| {
            solved
                .iter()
                .position(|(s, d)| *s == side && d.kind == CommandKind::Recovery)
        });
        let (command, status) = match recovery {
            Some(i) => {
                let (side, d) = &solved[i];
                record.side = Some(*side);
                self.under_way = Some(*side);
                self.followed = Some(*side);
                (d.clone(), record.candidates[i].status)
            }
            None => {
                let rates = self.leading().fallback_rates(state, &message.tube);
                self.followed = None;
                let status = record
                    .candidates
                    .first()
                    .map_or(PlanStatus::NotSolved, |c| c.status);
                let why = if solved.is_empty() {
                    "no candidate lane".to_owned()
                } else {
                    "no verified candidate and no usable recovery plan".to_owned()
                };
                (CycleDecision::fallback(status, why, rates), status)
            }
        };
        let mut command = command;
        command.brake_request = true;
        self.finish_with(cycle, command, record, status)
    }

    fn finish(
        &mut self,
        cycle: u64,
        command: CycleDecision,
        record: DecisionRecord,
        status: PlanStatus,
    ) -> DecidedCycle {
        if let (Some(side), Some(plan)) = (record.side, &command.plan) {
            self.last_peak_deg[index(side)] = Some(plan.peak_slip_deg);
        }
        self.finish_with(cycle, command, record, status)
    }

    fn finish_with(
        &mut self,
        cycle: u64,
        command: CycleDecision,
        record: DecisionRecord,
        status: PlanStatus,
    ) -> DecidedCycle {
        self.commanded(cycle, command.rates);
        let mut command = command;
        command.status = status;
        DecidedCycle { command, record }
    }

    /// The side of the change under way, if one has begun.
    pub fn under_way(&self) -> Option<CandidateSide> {
        self.under_way
    }
}

/// The host lane's centre: the lanes are concentric, and the obstacle
/// sits on the host lane's centre (a line through it along its heading on
/// a straight road). Without a track, the target lane's.
fn host_lane(message: &TubeMsg) -> LaneCentre {
    let lane = message.tube.target_lane;
    let Some(track) = message.obstacle else {
        return lane;
    };
    match lane {
        LaneCentre::Arc {
            centre_m,
            clockwise,
            ..
        } => LaneCentre::Arc {
            centre_m,
            radius_m: (track.x_m - centre_m[0]).hypot(track.y_m - centre_m[1]),
            clockwise,
        },
        LaneCentre::Line { .. } => LaneCentre::Line {
            origin_m: [track.x_m, track.y_m],
            heading_rad: track.heading_rad,
        },
    }
}
