//! Wire types of the CIS processes, shared by every publisher and
//! subscriber. All topics travel as `postcard` bytes behind a versioned
//! [`Header`]: one decoder validates every message that enters a process
//! (version, finiteness, sizes), the variable-size tube and plan need bytes
//! anyway, and a ~200-byte state encodes in well under a microsecond, so a
//! separate zero-copy `#[repr(C)]` path for the fixed-size topics would buy
//! nothing measurable and add a second, unvalidated decoding path.

use serde::{Deserialize, Serialize};

use crate::road::RoadSpec;
use crate::state::{StateVector, SteeringRates};
use crate::tube::DrivableTube;

/// Version of the wire format; bumped on every incompatible change.
pub const WIRE_VERSION: u16 = 6;

/// Largest encoded message accepted, bytes (a tube of the default maximum
/// quadrangles is about 130 KiB; a tube message carries up to four: its
/// single tube and three candidates).
pub const MAX_MESSAGE_BYTES: usize = 1024 * 1024;

/// Carried by every message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct Header {
    pub version: u16,
    /// Per-publisher sequence number, starting at 0, +1 per message.
    pub sequence: u64,
    /// Identifies the publishing process instance.
    pub publisher_id: u32,
    /// `CLOCK_MONOTONIC` at publication, ns (shared by all processes on a host).
    pub stamp_ns: u64,
}

/// The plant state, published by `vehicle-sim` at 100 Hz.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct StateMsg {
    pub header: Header,
    /// Simulated time since the start, ns.
    pub sim_time_ns: u64,
    pub state: StateVector,
    /// True on the first state of each 100 ms planning cycle.
    pub cycle_start: bool,
    /// Planning cycle index (sim time / 100 ms).
    pub cycle: u64,
    /// Sequence of the command being applied, if any.
    pub applied_command: Option<u64>,
    /// The last command is older than the staleness bound: the sim holds the steering.
    pub command_stale: bool,
    /// Steering-rate commands clamped to the limits so far.
    pub clamped_commands: u64,
    /// Command published -> applied in the sim, for the last applied command, ns.
    pub command_latency_ns: Option<u64>,
}

/// Which lane a candidate manoeuvre ends in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub enum CandidateSide {
    /// The neighbouring lane away from the curve's centre (left on a straight road).
    Outside,
    /// The neighbouring lane towards the curve's centre (right on a straight road).
    Inside,
    /// The host lane itself, when the obstacle leaves room for the horizon.
    Host,
}

impl CandidateSide {
    pub fn name(self) -> &'static str {
        match self {
            Self::Outside => "outside",
            Self::Inside => "inside",
            Self::Host => "host",
        }
    }
}

/// One candidate manoeuvre's drivable tube (its `target_lane` the lane of `side`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct CandidateTube {
    pub side: CandidateSide,
    pub tube: DrivableTube,
}

/// The obstacle in the host lane as perception tracks it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct ObstacleTrack {
    /// From the car's CG to the obstacle's rear, along the host lane, m,
    /// at the state the tube was generated for.
    pub distance_m: f64,
    /// The obstacle's speed along its lane, m/s (constant over the horizon).
    pub speed_m_s: f64,
    /// Where the obstacle is in the road's (the run's) frame, m: the middle
    /// of its rear, on the host lane's centre (the point `distance_m`
    /// measures to). Added in version 5.
    pub x_m: f64,
    pub y_m: f64,
    /// Its heading there, rad: the host lane's, which it drives along.
    /// Added in version 5.
    pub heading_rad: f64,
    /// The footprint perception assumes, m (it measures none): along its
    /// heading from the rear, and across. Added in version 5.
    pub assumed_length_m: f64,
    pub assumed_width_m: f64,
    /// The footprint's centre across, from the host lane's centre, m (+
    /// left of its heading; 0: centred, the width the lane's blocks it).
    /// Added in version 6.
    pub assumed_offset_m: f64,
}

impl ObstacleTrack {
    /// The obstacle with its rear at arc length `obstacle_m` of the host
    /// lane's centre of `road`, tracked from a car whose CG is at arc
    /// length `car_arc_m`, with the footprint the road generator gives it
    /// ([`crate::road::OBSTACLE_LENGTH_M`] long, the road's obstacle width
    /// and offset).
    pub fn on_host_lane(road: &RoadSpec, obstacle_m: f64, car_arc_m: f64, speed_m_s: f64) -> Self {
        let [x_m, y_m] = road.point(obstacle_m, 0.0);
        Self {
            distance_m: obstacle_m - car_arc_m,
            speed_m_s,
            x_m,
            y_m,
            heading_rad: road.heading_rad(obstacle_m),
            assumed_length_m: crate::road::OBSTACLE_LENGTH_M,
            assumed_width_m: road.obstacle_width(),
            assumed_offset_m: road.obstacle_offset_m,
        }
    }
}

/// Most candidates a tube message carries (outside, inside, host).
pub const MAX_CANDIDATES: usize = 3;

/// The drivable tubes, published by `perception-stub` at 10 Hz.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct TubeMsg {
    pub header: Header,
    /// The single tube of a one-candidate consumer: the plain road before
    /// the obstacle appears, then the first candidate's tube (the host lane
    /// up to the obstacle when no candidate remains).
    pub tube: DrivableTube,
    /// The obstacle is in this tube (before it appears the tube is the plain road).
    pub obstacle_present: bool,
    /// The planning cycle of the state this tube was generated for.
    pub cycle: u64,
    /// Every lane change that other road users leave open, each with its
    /// side, in perception's order of preference (empty before the
    /// obstacle). Added in version 3.
    pub candidates: Vec<CandidateTube>,
    /// The obstacle, once it appears. Added in version 3.
    pub obstacle: Option<ObstacleTrack>,
}

/// Where a command came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub enum CommandKind {
    /// The first interval of a plan verified this cycle.
    Plan,
    /// The previous verified plan shifted by one interval (solve failed or late).
    Shifted,
    /// No verified plan: hold the lane (zero steering rate) and brake.
    Fallback,
    /// No obstacle in the tube: keep cruising.
    Cruise,
    /// No plan holds every constraint from here (the car is outside the
    /// tube, or the problem has no feasible plan): the first interval of the
    /// soft-constrained recovery plan, which brings the car back with the
    /// least violation; flagged, with a brake request. Added in version 2.
    Recovery,
    /// Braking alone avoids the obstacle: hold the lane and brake fully,
    /// no lane change. Added in version 3.
    Brake,
}

/// How a solve ended, whichever solver ran it (the SQP, or IPOPT behind
/// it): one type from the solver through the wire to the audit. Added in
/// version 3; `time_budget_spent` and its use in the plan and the audit in
/// version 4.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub enum PlanStatus {
    /// The solver converged (its plan may still fail the verifier).
    Converged,
    /// The solver found no point that holds every constraint.
    Infeasible,
    /// The cycle's deadline stopped the solve.
    DeadlineExceeded,
    /// The iteration budget (or limit) stopped the solve.
    IterationLimit,
    /// Any other solver failure.
    SolverFailed,
    /// The inputs could not be posed: the tube too short for the horizon,
    /// the car outside it, a state the model rejects.
    InvalidInput,
    /// No solve ran for this candidate this cycle.
    NotSolved,
    /// The time budget of the solve stopped it after at least one
    /// iteration (an anytime stop; its point may still be verified).
    TimeBudgetSpent,
}

impl PlanStatus {
    /// The solver reached its convergence test.
    pub fn converged(self) -> bool {
        self == Self::Converged
    }

    /// The snake_case name, as in the JSON form.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Converged => "converged",
            Self::Infeasible => "infeasible",
            Self::DeadlineExceeded => "deadline_exceeded",
            Self::IterationLimit => "iteration_limit",
            Self::SolverFailed => "solver_failed",
            Self::InvalidInput => "invalid_input",
            Self::NotSolved => "not_solved",
            Self::TimeBudgetSpent => "time_budget_spent",
        }
    }
}

impl std::fmt::Display for PlanStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        // `pad`, so that widths in a table's format string apply.
        f.pad(self.as_str())
    }
}

/// What the decision layer chose this cycle. Added in version 3.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub enum DecisionKind {
    /// No obstacle yet: keep cruising.
    Cruise,
    /// Braking alone avoids the obstacle: no lane change.
    Brake,
    /// A verified lane change (its side in [`DecisionRecord::side`]).
    Steer,
    /// Neither braking nor any verified candidate avoids it: full braking
    /// and the least-violating steering plan, flagged.
    NoneFeasible,
    /// The state or the tube is missing or stale: no decision was made
    /// (the followed plan shifted, else the flagged fallback).
    NoInput,
}

/// One candidate's solve this cycle.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct CandidateReport {
    pub side: CandidateSide,
    pub status: PlanStatus,
    /// The verifier accepted this cycle's plan (or the change under way
    /// follows its previous verified plan, shifted).
    pub verified: bool,
    /// The verified plan's peak slip, deg.
    pub peak_slip_deg: Option<f64>,
    pub iterations: u32,
    pub solve_ns: u64,
}

/// The cycle's decision and every candidate behind it. Added in version 3.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct DecisionRecord {
    pub decision: DecisionKind,
    /// The lane steered into (`steer`), or the least-violating plan's
    /// (`none_feasible`, flagged).
    pub side: Option<CandidateSide>,
    /// The braking check's margin, m (negative: braking alone falls short).
    pub braking_margin_m: Option<f64>,
    pub candidates: Vec<CandidateReport>,
}

impl DecisionRecord {
    /// Before the obstacle appears.
    pub fn cruise() -> Self {
        Self {
            decision: DecisionKind::Cruise,
            side: None,
            braking_margin_m: None,
            candidates: Vec::new(),
        }
    }

    fn check(&self, topic: &'static str) -> Result<(), DecodeError> {
        let peaks = self
            .candidates
            .iter()
            .filter_map(|c| c.peak_slip_deg.as_ref());
        if !finite(peaks.chain(self.braking_margin_m.as_ref())) {
            return Err(DecodeError::NotFinite {
                topic,
                field: "decision",
            });
        }
        if self.candidates.len() > MAX_CANDIDATES {
            return Err(DecodeError::Malformed {
                topic,
                reason: format!(
                    "{} candidates, at most {MAX_CANDIDATES}",
                    self.candidates.len()
                ),
            });
        }
        Ok(())
    }
}

/// Steering command, published by `planner` once per 100 ms cycle.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct CommandMsg {
    pub header: Header,
    /// Sequence and stamp of the state the command was computed from.
    pub source_state_sequence: u64,
    pub source_state_stamp_ns: u64,
    pub cycle: u64,
    pub kind: CommandKind,
    pub steering_rates_rad_s: SteeringRates,
    pub brake_request: bool,
}

/// A verified plan, published by `planner` with each command.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct PlanMsg {
    pub header: Header,
    pub source_state_sequence: u64,
    pub source_state_stamp_ns: u64,
    pub cycle: u64,
    pub kind: CommandKind,
    pub controls_rad_s: Vec<SteeringRates>,
    /// Predicted states every 10 ms (301).
    pub states: Vec<StateVector>,
    pub peak_slip_deg: f64,
    /// How the solve behind this plan ended. A string before version 4.
    pub solve_status: PlanStatus,
    pub iterations: u32,
    pub solve_ns: u64,
    /// The decision this plan was commanded under. Added in version 3.
    pub decision: DecisionRecord,
}

/// One planning cycle's latency audit: published on `cis/audit` and, as
/// JSON, the planner's audit file (`audit.jsonl`), one record per line.
/// Version 3 carried the audit file's fields onto the wire (one type for
/// both) and made a stage the cycle did not run `None` (JSON `null`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct AuditRecord {
    pub header: Header,
    pub cycle: u64,
    pub state_sequence: u64,
    pub kind: CommandKind,
    /// How the cycle's solve ended (`not_solved` when none ran: the
    /// decision says why). A string before version 4.
    pub solve_status: PlanStatus,
    pub iterations: u32,
    /// The solve started from the previous plan; `None` when none ran.
    pub warm_started: Option<bool>,
    /// The verifier accepted the solve's plan; `None` when none was verified.
    pub feasible: Option<bool>,
    /// Stage durations, ns; `None` for a stage the cycle did not run.
    pub take_ns: Option<u64>,
    pub build_ns: Option<u64>,
    pub solve_ns: Option<u64>,
    pub verify_ns: Option<u64>,
    pub publish_ns: Option<u64>,
    pub cycle_ns: u64,
    /// State stamped in the sim -> taken by the planner, ns.
    pub state_to_take_ns: u64,
    /// State stamped in the sim -> command published, ns.
    pub state_to_command_ns: u64,
    /// The solve's time budget, ns; `None` without one.
    pub deadline_ns: Option<u64>,
    pub deadline_met: bool,
    /// Input messages dropped for going backwards or repeating, so far.
    pub dropped_stale_sequences: u64,
    /// Input messages rejected as undecodable or invalid, so far.
    pub rejected_messages: u64,
    /// The previous command's publish -> apply latency reported by the sim, ns.
    pub command_to_apply_ns: Option<u64>,
    /// The cycle's decision and its candidates. Added in version 3.
    pub decision: DecisionRecord,
    /// Cycles between the state and the command it gives (0 in lockstep).
    pub planned_ahead: u64,
    /// The model planned with (estimated online unless `--estimate off`):
    /// tire-road friction per axle, yaw inertia, steering actuator lag.
    pub model_mu_front: f64,
    pub model_mu_rear: f64,
    pub model_yaw_inertia_kg_m2: f64,
    pub model_actuator_lag_ms: f64,
}

/// Why bytes are not a valid message.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DecodeError {
    #[error("message of {len} bytes exceeds the limit of {max}")]
    TooLarge { len: usize, max: usize },
    #[error("undecodable {topic} message: {reason}")]
    Malformed { topic: &'static str, reason: String },
    #[error("{topic} message has wire version {got}, this build speaks version {expected}")]
    Version {
        topic: &'static str,
        got: u16,
        expected: u16,
    },
    #[error("{topic} message carries a non-finite value in {field}")]
    NotFinite {
        topic: &'static str,
        field: &'static str,
    },
}

/// A message type with its topic name and content checks.
pub trait WireMessage: Serialize + for<'de> Deserialize<'de> {
    const TOPIC: &'static str;
    fn header(&self) -> &Header;
    fn header_mut(&mut self) -> &mut Header;
    /// Checks beyond the encoding: finiteness and the like.
    fn check(&self) -> Result<(), DecodeError> {
        Ok(())
    }
}

fn finite<'a>(values: impl IntoIterator<Item = &'a f64>) -> bool {
    values.into_iter().all(|v| v.is_finite())
}

impl WireMessage for StateMsg {
    const TOPIC: &'static str = "state";
    fn header(&self) -> &Header {
        &self.header
    }
    fn header_mut(&mut self) -> &mut Header {
        &mut self.header
    }
    fn check(&self) -> Result<(), DecodeError> {
        if !finite(&self.state) {
            return Err(DecodeError::NotFinite {
                topic: Self::TOPIC,
                field: "state",
            });
        }
        Ok(())
    }
}

impl WireMessage for TubeMsg {
    const TOPIC: &'static str = "tube";
    fn header(&self) -> &Header {
        &self.header
    }
    fn header_mut(&mut self) -> &mut Header {
        &mut self.header
    }
    // Tube geometry is validated by `DrivableTube::validate` where it is used.
    fn check(&self) -> Result<(), DecodeError> {
        if self.candidates.len() > MAX_CANDIDATES {
            return Err(DecodeError::Malformed {
                topic: Self::TOPIC,
                reason: format!(
                    "{} candidates, at most {MAX_CANDIDATES}",
                    self.candidates.len()
                ),
            });
        }
        if let Some(track) = &self.obstacle {
            let values = [
                &track.distance_m,
                &track.speed_m_s,
                &track.x_m,
                &track.y_m,
                &track.heading_rad,
                &track.assumed_length_m,
                &track.assumed_width_m,
                &track.assumed_offset_m,
            ];
            if !finite(values) {
                return Err(DecodeError::NotFinite {
                    topic: Self::TOPIC,
                    field: "obstacle",
                });
            }
        }
        Ok(())
    }
}

impl WireMessage for CommandMsg {
    const TOPIC: &'static str = "command";
    fn header(&self) -> &Header {
        &self.header
    }
    fn header_mut(&mut self) -> &mut Header {
        &mut self.header
    }
    fn check(&self) -> Result<(), DecodeError> {
        if !finite(&self.steering_rates_rad_s) {
            return Err(DecodeError::NotFinite {
                topic: Self::TOPIC,
                field: "steering_rates_rad_s",
            });
        }
        Ok(())
    }
}

impl WireMessage for PlanMsg {
    const TOPIC: &'static str = "plan";
    fn header(&self) -> &Header {
        &self.header
    }
    fn header_mut(&mut self) -> &mut Header {
        &mut self.header
    }
    fn check(&self) -> Result<(), DecodeError> {
        if !finite(self.controls_rad_s.iter().flatten()) || !finite(self.states.iter().flatten()) {
            return Err(DecodeError::NotFinite {
                topic: Self::TOPIC,
                field: "controls or states",
            });
        }
        self.decision.check(Self::TOPIC)
    }
}

impl WireMessage for AuditRecord {
    const TOPIC: &'static str = "audit";
    fn header(&self) -> &Header {
        &self.header
    }
    fn header_mut(&mut self) -> &mut Header {
        &mut self.header
    }
    fn check(&self) -> Result<(), DecodeError> {
        self.decision.check(Self::TOPIC)
    }
}

/// Encodes a message to postcard bytes.
pub fn encode<M: WireMessage>(message: &M) -> Vec<u8> {
    postcard::to_allocvec(message).expect("in-memory postcard encoding of plain data cannot fail")
}

/// Encodes into `buffer`, returning the used prefix (no allocation when it fits).
pub fn encode_into<'b, M: WireMessage>(
    message: &M,
    buffer: &'b mut [u8],
) -> Result<&'b mut [u8], DecodeError> {
    postcard::to_slice(message, buffer).map_err(|e| DecodeError::Malformed {
        topic: M::TOPIC,
        reason: e.to_string(),
    })
}

/// Decodes and checks a message: size, encoding, version, content.
pub fn decode<M: WireMessage>(bytes: &[u8]) -> Result<M, DecodeError> {
    if bytes.len() > MAX_MESSAGE_BYTES {
        return Err(DecodeError::TooLarge {
            len: bytes.len(),
            max: MAX_MESSAGE_BYTES,
        });
    }
    // The header comes first: check its version before trusting the rest.
    let (header, _) =
        postcard::take_from_bytes::<Header>(bytes).map_err(|e| DecodeError::Malformed {
            topic: M::TOPIC,
            reason: e.to_string(),
        })?;
    if header.version != WIRE_VERSION {
        return Err(DecodeError::Version {
            topic: M::TOPIC,
            got: header.version,
            expected: WIRE_VERSION,
        });
    }
    let message: M = postcard::from_bytes(bytes).map_err(|e| DecodeError::Malformed {
        topic: M::TOPIC,
        reason: e.to_string(),
    })?;
    message.check()?;
    Ok(message)
}

/// Tracks the sequence numbers of every publisher of a topic: accepts only
/// increasing ones per publisher and counts the rest. Sequence 0 starts a
/// new stream (a publisher restarted with the same id).
#[derive(Debug, Clone, Default)]
pub struct SequenceGate {
    last: std::collections::BTreeMap<u32, u64>,
    pub dropped: u64,
    pub gaps: u64,
}

/// Publishers remembered per topic; beyond this the oldest entry goes.
const MAX_TRACKED_PUBLISHERS: usize = 64;

impl SequenceGate {
    /// True if the message should be used.
    pub fn accept(&mut self, header: &Header) -> bool {
        match self.last.get(&header.publisher_id).copied() {
            Some(last) if header.sequence != 0 && header.sequence <= last => {
                self.dropped = self.dropped.saturating_add(1);
                false
            }
            Some(last) if header.sequence != 0 => {
                self.gaps = self.gaps.saturating_add(header.sequence - last - 1);
                self.last.insert(header.publisher_id, header.sequence);
                true
            }
            _ => {
                if self.last.len() >= MAX_TRACKED_PUBLISHERS {
                    if let Some(&oldest) = self.last.keys().next() {
                        self.last.remove(&oldest);
                    }
                }
                self.last.insert(header.publisher_id, header.sequence);
                true
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plan_status_names_are_its_json_names() {
        use PlanStatus as P;
        let all = [
            P::Converged,
            P::Infeasible,
            P::DeadlineExceeded,
            P::IterationLimit,
            P::SolverFailed,
            P::InvalidInput,
            P::NotSolved,
            P::TimeBudgetSpent,
        ];
        for status in all {
            let json = serde_json::to_value(status).unwrap();
            assert_eq!(json, serde_json::Value::from(status.as_str()), "{status:?}");
            assert_eq!(status.to_string(), status.as_str());
        }
    }

    fn header(sequence: u64) -> Header {
        Header {
            version: WIRE_VERSION,
            sequence,
            publisher_id: 7,
            stamp_ns: 1,
        }
    }

    fn track() -> ObstacleTrack {
        ObstacleTrack {
            distance_m: 55.0,
            speed_m_s: 3.0,
            x_m: 54.7,
            y_m: -3.0,
            heading_rad: -0.11,
            assumed_length_m: crate::road::OBSTACLE_LENGTH_M,
            assumed_width_m: 3.7,
            assumed_offset_m: 0.0,
        }
    }

    fn state() -> StateMsg {
        StateMsg {
            header: header(3),
            sim_time_ns: 0,
            state: [0.0, 0.0, 0.0, 35.0, 0.5, -0.07, -0.006, 0.0],
            cycle_start: true,
            cycle: 0,
            applied_command: None,
            command_stale: false,
            clamped_commands: 0,
            command_latency_ns: None,
        }
    }

    #[test]
    fn round_trip_and_checks() {
        let bytes = encode(&state());
        assert_eq!(decode::<StateMsg>(&bytes).unwrap(), state());
        let mut bad = state();
        bad.state[4] = f64::NAN;
        assert!(matches!(
            decode::<StateMsg>(&encode(&bad)),
            Err(DecodeError::NotFinite { .. })
        ));
    }

    #[test]
    fn every_topic_round_trips() {
        let scenario = crate::road::generate(
            &crate::road::RoadSpec::default(),
            &crate::VehicleParams::default(),
        )
        .unwrap();
        let tube = TubeMsg {
            header: header(1),
            tube: scenario.tube.clone(),
            obstacle_present: true,
            cycle: 4,
            candidates: vec![CandidateTube {
                side: CandidateSide::Inside,
                tube: scenario.tube.clone(),
            }],
            obstacle: Some(track()),
        };
        assert_eq!(decode::<TubeMsg>(&encode(&tube)).unwrap(), tube);
        let command = CommandMsg {
            header: header(2),
            source_state_sequence: 9,
            source_state_stamp_ns: 10,
            cycle: 3,
            kind: CommandKind::Shifted,
            steering_rates_rad_s: [0.1, 0.0],
            brake_request: false,
        };
        assert_eq!(decode::<CommandMsg>(&encode(&command)).unwrap(), command);
        let plan = PlanMsg {
            header: header(3),
            source_state_sequence: 9,
            source_state_stamp_ns: 10,
            cycle: 3,
            kind: CommandKind::Plan,
            controls_rad_s: vec![[0.1, 0.0]; 30],
            states: vec![state().state; 301],
            peak_slip_deg: 2.5,
            solve_status: PlanStatus::Converged,
            iterations: 30,
            solve_ns: 1,
            decision: steer(),
        };
        assert_eq!(decode::<PlanMsg>(&encode(&plan)).unwrap(), plan);
        let audit = AuditRecord {
            header: header(4),
            cycle: 1,
            state_sequence: 2,
            kind: CommandKind::Fallback,
            solve_status: PlanStatus::NotSolved,
            iterations: 0,
            warm_started: None,
            feasible: None,
            take_ns: Some(1),
            build_ns: None,
            solve_ns: None,
            verify_ns: None,
            publish_ns: Some(5),
            cycle_ns: 6,
            state_to_take_ns: 7,
            state_to_command_ns: 8,
            deadline_ns: Some(9),
            deadline_met: true,
            dropped_stale_sequences: 0,
            rejected_messages: 0,
            command_to_apply_ns: Some(3),
            decision: DecisionRecord::cruise(),
            planned_ahead: 1,
            model_mu_front: 0.8,
            model_mu_rear: 0.8,
            model_yaw_inertia_kg_m2: 2500.0,
            model_actuator_lag_ms: 0.0,
        };
        assert_eq!(decode::<AuditRecord>(&encode(&audit)).unwrap(), audit);
    }

    fn steer() -> DecisionRecord {
        DecisionRecord {
            decision: DecisionKind::Steer,
            side: Some(CandidateSide::Outside),
            braking_margin_m: Some(-32.5),
            candidates: vec![CandidateReport {
                side: CandidateSide::Outside,
                status: PlanStatus::Converged,
                verified: true,
                peak_slip_deg: Some(2.5),
                iterations: 6,
                solve_ns: 5_000_000,
            }],
        }
    }

    #[test]
    fn candidates_and_decisions_are_checked() {
        let scenario = crate::road::generate(
            &crate::road::RoadSpec::default(),
            &crate::VehicleParams::default(),
        )
        .unwrap();
        let candidate = CandidateTube {
            side: CandidateSide::Outside,
            tube: scenario.tube.clone(),
        };
        let mut tube = TubeMsg {
            header: header(1),
            tube: scenario.tube,
            obstacle_present: true,
            cycle: 0,
            candidates: vec![candidate; MAX_CANDIDATES + 1],
            obstacle: None,
        };
        let text = decode::<TubeMsg>(&encode(&tube)).unwrap_err().to_string();
        assert!(text.contains("4 candidates, at most 3"), "{text}");
        tube.candidates.truncate(1);
        // The distance and, since version 5, the pose are checked.
        for bad in [
            ObstacleTrack {
                distance_m: f64::NAN,
                ..track()
            },
            ObstacleTrack {
                y_m: f64::INFINITY,
                ..track()
            },
        ] {
            tube.obstacle = Some(bad);
            assert!(matches!(
                decode::<TubeMsg>(&encode(&tube)),
                Err(DecodeError::NotFinite {
                    field: "obstacle",
                    ..
                })
            ));
        }
        let mut decision = steer();
        decision.candidates[0].peak_slip_deg = Some(f64::INFINITY);
        let plan = PlanMsg {
            header: header(3),
            source_state_sequence: 9,
            source_state_stamp_ns: 10,
            cycle: 3,
            kind: CommandKind::Plan,
            controls_rad_s: vec![[0.1, 0.0]; 30],
            states: vec![state().state; 301],
            peak_slip_deg: 2.5,
            solve_status: PlanStatus::Converged,
            iterations: 30,
            solve_ns: 1,
            decision,
        };
        assert!(matches!(
            decode::<PlanMsg>(&encode(&plan)),
            Err(DecodeError::NotFinite {
                field: "decision",
                ..
            })
        ));
    }

    #[test]
    fn truncated_and_garbage_bytes_are_errors() {
        let bytes = encode(&state());
        for len in 0..bytes.len() {
            assert!(
                decode::<StateMsg>(&bytes[..len]).is_err(),
                "prefix of {len} bytes decoded"
            );
        }
        assert!(decode::<StateMsg>(&[0xff; 40]).is_err());
    }

    #[test]
    fn version_mismatch_names_both_versions() {
        let mut old = state();
        old.header.version = WIRE_VERSION + 1;
        let err = decode::<StateMsg>(&encode(&old)).unwrap_err();
        let text = err.to_string();
        assert!(
            text.contains(&format!("version {}", WIRE_VERSION + 1))
                && text.contains(&format!("version {WIRE_VERSION}")),
            "{text}"
        );
        // An older tube (version 2 had no candidates) and an older audit
        // (version 3's status was a string) are refused by their headers alone.
        for (version, topic) in [(2, "tube"), (3, "audit")] {
            let mut old = state();
            old.header.version = version;
            let bytes = encode(&old);
            let text = match topic {
                "tube" => decode::<TubeMsg>(&bytes).unwrap_err().to_string(),
                _ => decode::<AuditRecord>(&bytes).unwrap_err().to_string(),
            };
            assert!(
                text.contains(&format!(
                    "{topic} message has wire version {version}, this build speaks version {WIRE_VERSION}"
                )),
                "{text}"
            );
        }
    }

    /// Version 4's obstacle: no pose, no size.
    #[derive(Serialize, Deserialize)]
    struct ObstacleTrackV4 {
        distance_m: f64,
        speed_m_s: f64,
    }

    #[derive(Serialize, Deserialize)]
    struct TubeMsgV4 {
        header: Header,
        tube: DrivableTube,
        obstacle_present: bool,
        cycle: u64,
        candidates: Vec<CandidateTube>,
        obstacle: Option<ObstacleTrackV4>,
    }

    #[test]
    fn a_version_4_tube_is_refused_by_its_header_and_unreadable_without_it() {
        let scenario = crate::road::generate(
            &crate::road::RoadSpec::default(),
            &crate::VehicleParams::default(),
        )
        .unwrap();
        let mut old = TubeMsgV4 {
            header: Header {
                version: 4,
                ..header(1)
            },
            tube: scenario.tube,
            obstacle_present: true,
            cycle: 4,
            candidates: Vec::new(),
            obstacle: Some(ObstacleTrackV4 {
                distance_m: 55.0,
                speed_m_s: 0.0,
            }),
        };
        let bytes = postcard::to_allocvec(&old).unwrap();
        let text = decode::<TubeMsg>(&bytes).unwrap_err().to_string();
        assert!(
            text.contains(&format!(
                "tube message has wire version 4, this build speaks version {WIRE_VERSION}"
            )),
            "{text}"
        );
        // Postcard is not self-describing: the same bytes under today's
        // version number are not a version-5 tube, which is why it changed.
        old.header.version = WIRE_VERSION;
        let bytes = postcard::to_allocvec(&old).unwrap();
        assert!(matches!(
            decode::<TubeMsg>(&bytes),
            Err(DecodeError::Malformed { topic: "tube", .. })
        ));
    }

    #[test]
    fn sequence_gate_drops_repeats_and_reversals() {
        let mut gate = SequenceGate::default();
        assert!(gate.accept(&header(1)));
        assert!(!gate.accept(&header(1)), "repeat");
        assert!(gate.accept(&header(4)));
        assert!(!gate.accept(&header(3)), "backwards");
        assert_eq!((gate.dropped, gate.gaps), (2, 2));
        // Another publisher has its own sequence.
        let other = Header {
            publisher_id: 8,
            ..header(2)
        };
        assert!(gate.accept(&other));
        assert!(gate.accept(&header(5)));
        // Sequence 0 is a restart, so a forged maximum cannot lock a publisher out.
        assert!(gate.accept(&Header {
            sequence: u64::MAX,
            ..header(0)
        }));
        assert!(gate.accept(&header(0)));
        assert!(gate.accept(&header(1)));
    }
}
