//! Which lane the run is judged against: the lane the planner decided, from
//! the audit record it publishes every cycle (`AuditRecord::decision`, and
//! the kind of command it sent), each stretch of the run against the tube
//! of the lane it was driven into.
//!
//! A cycle drives into a lane when its command follows a plan into it: a
//! verified plan, the previous one shifted, or a flagged recovery plan (the
//! least-violating candidate's, which the car follows too). A fallback, a
//! brake or a cruise command changes no lane. A stretch starts at the
//! command cycle of the first such decision into its lane and lasts until
//! one into another lane; the samples before the first (the cruise up to
//! the obstacle) belong to the first stretch. A stretch's tube is its
//! lane's candidate tube as last received when a decision into it arrived:
//! the tube the planner decided with. With no such decision at all
//! (braking, no obstacle, remote commands only, no audit received) the run
//! is judged, as before, against the tube perception lists first.

use std::collections::BTreeMap;

use cis_core::wire::{AuditRecord, CandidateSide, CommandKind, TubeMsg};
use cis_core::DrivableTube;

/// Why a stretch is judged against its tube.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Basis {
    /// The planner's plans steered into this lane.
    Decided,
    /// No plan decided a lane: perception's first tube.
    FirstCandidate,
}

impl Basis {
    pub fn name(self) -> &'static str {
        match self {
            Self::Decided => "decided",
            Self::FirstCandidate => "first_candidate",
        }
    }
}

/// One stretch of the run and the tube it is judged against.
#[derive(Debug, Clone, PartialEq)]
pub struct Stretch {
    /// The first planning cycle of the stretch (0 for the first stretch:
    /// it also covers the samples before the first plan).
    pub from_cycle: u64,
    /// The lane (`None`: perception's first tube had no candidate, such as
    /// the plain road before the obstacle).
    pub side: Option<CandidateSide>,
    pub basis: Basis,
    pub tube: DrivableTube,
}

/// What the sim learns from the tube and plan topics about the lanes.
#[derive(Debug, Default)]
pub struct JudgedLanes {
    /// The latest tube with the obstacle (before it, the plain road).
    latest: Option<TubeMsg>,
    /// Each lane's candidate tube as last received.
    by_side: BTreeMap<CandidateSide, DrivableTube>,
    /// The decided stretches, in order of cycles.
    decided: Vec<Stretch>,
}

impl JudgedLanes {
    pub fn on_tube(&mut self, tube: TubeMsg) {
        for candidate in &tube.candidates {
            self.by_side.insert(candidate.side, candidate.tube.clone());
        }
        if tube.obstacle_present || self.latest.is_none() {
            self.latest = Some(tube);
        }
    }

    /// A cycle's audit record from the planner: the command cycle it
    /// decided for, the command's kind and the decided side.
    pub fn on_audit(&mut self, audit: &AuditRecord) {
        let command_cycle = audit.cycle.saturating_add(audit.planned_ahead);
        self.on_decision(command_cycle, audit.kind, audit.decision.side);
    }

    /// A command of `kind` for `cycle` decided for `side`: a plan into the
    /// side starts a stretch (or renews the running one's tube). A side
    /// with no candidate tube received yet changes nothing.
    pub fn on_decision(&mut self, cycle: u64, kind: CommandKind, side: Option<CandidateSide>) {
        let follows_a_plan = matches!(
            kind,
            CommandKind::Plan | CommandKind::Shifted | CommandKind::Recovery
        );
        let Some(side) = side.filter(|_| follows_a_plan) else {
            return;
        };
        let Some(tube) = self.by_side.get(&side) else {
            tracing::warn!(
                cycle,
                side = side.name(),
                "a plan into a lane whose tube was never received: not judged against it"
            );
            return;
        };
        match self.decided.last_mut() {
            Some(last) if last.side == Some(side) => last.tube = tube.clone(),
            Some(last) if cycle <= last.from_cycle => {
                // A plan for an earlier cycle arriving late (real time):
                // the later decision stands.
            }
            _ => self.decided.push(Stretch {
                from_cycle: if self.decided.is_empty() { 0 } else { cycle },
                side: Some(side),
                basis: Basis::Decided,
                tube: tube.clone(),
            }),
        }
    }

    /// The stretches to judge; empty when no tube was received at all.
    pub fn stretches(&self) -> Vec<Stretch> {
        if !self.decided.is_empty() {
            return self.decided.clone();
        }
        self.latest
            .iter()
            .map(|t| Stretch {
                from_cycle: 0,
                side: t.candidates.first().map(|c| c.side),
                basis: Basis::FirstCandidate,
                tube: t.tube.clone(),
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cis_core::road::{generate, LaneChangeSide, RoadSpec};
    use cis_core::wire::{CandidateTube, Header};
    use cis_core::VehicleParams;

    fn tube_of(side: LaneChangeSide) -> DrivableTube {
        let spec = RoadSpec {
            side,
            ..RoadSpec::default()
        };
        generate(&spec, &VehicleParams::default()).unwrap().tube
    }

    fn header() -> Header {
        Header {
            version: cis_core::wire::WIRE_VERSION,
            sequence: 0,
            publisher_id: 1,
            stamp_ns: 0,
        }
    }

    fn tubes(sides: &[(CandidateSide, LaneChangeSide)]) -> TubeMsg {
        let candidates: Vec<CandidateTube> = sides
            .iter()
            .map(|&(side, lane)| CandidateTube {
                side,
                tube: tube_of(lane),
            })
            .collect();
        TubeMsg {
            header: header(),
            tube: candidates[0].tube.clone(),
            obstacle_present: true,
            cycle: 0,
            candidates,
            obstacle: None,
        }
    }

    /// A verified plan into `side` commanded for `cycle`.
    fn plan(lanes: &mut JudgedLanes, cycle: u64, side: CandidateSide) {
        lanes.on_decision(cycle, CommandKind::Plan, Some(side));
    }

    use CandidateSide::{Inside, Outside};

    #[test]
    fn without_a_plan_the_first_candidate_is_judged() {
        let mut lanes = JudgedLanes::default();
        assert!(lanes.stretches().is_empty());
        lanes.on_tube(tubes(&[
            (Outside, LaneChangeSide::Outside),
            (Inside, LaneChangeSide::Inside),
        ]));
        let stretches = lanes.stretches();
        assert_eq!(stretches.len(), 1);
        assert_eq!(stretches[0].side, Some(Outside));
        assert_eq!(stretches[0].basis, Basis::FirstCandidate);
        assert_eq!(stretches[0].tube, tube_of(LaneChangeSide::Outside));
    }

    #[test]
    fn the_decided_lane_is_judged_and_a_switch_starts_a_stretch() {
        let mut lanes = JudgedLanes::default();
        lanes.on_tube(tubes(&[
            (Outside, LaneChangeSide::Outside),
            (Inside, LaneChangeSide::Inside),
        ]));
        plan(&mut lanes, 0, Inside);
        plan(&mut lanes, 1, Inside);
        let stretches = lanes.stretches();
        assert_eq!(stretches.len(), 1);
        assert_eq!(
            (stretches[0].side, stretches[0].basis),
            (Some(Inside), Basis::Decided)
        );
        assert_eq!(stretches[0].tube, tube_of(LaneChangeSide::Inside));
        // From cycle 3 into the other lane: a second stretch from there.
        plan(&mut lanes, 3, Outside);
        let stretches = lanes.stretches();
        let starts: Vec<_> = stretches.iter().map(|s| (s.from_cycle, s.side)).collect();
        assert_eq!(starts, [(0, Some(Inside)), (3, Some(Outside))]);
        // A late plan for an earlier cycle does not undo the switch.
        plan(&mut lanes, 2, Inside);
        assert_eq!(lanes.stretches().len(), 2);
        // A recovery into the first lane is driven into it; a fallback
        // (hold the lane) or a brake is not.
        lanes.on_decision(5, CommandKind::Fallback, Some(Inside));
        lanes.on_decision(6, CommandKind::Brake, None);
        assert_eq!(lanes.stretches().len(), 2);
        lanes.on_decision(7, CommandKind::Recovery, Some(Inside));
        let starts: Vec<_> = lanes
            .stretches()
            .iter()
            .map(|s| (s.from_cycle, s.side))
            .collect();
        assert_eq!(
            starts,
            [(0, Some(Inside)), (3, Some(Outside)), (7, Some(Inside))]
        );
    }

    #[test]
    fn a_plan_into_a_lane_never_perceived_is_not_judged_against() {
        let mut lanes = JudgedLanes::default();
        lanes.on_tube(tubes(&[(Outside, LaneChangeSide::Outside)]));
        plan(&mut lanes, 0, Inside);
        assert_eq!(lanes.stretches()[0].basis, Basis::FirstCandidate);
    }
}
