//! Wire types of the CIS processes, shared by every publisher and
//! subscriber. All topics travel as `postcard` bytes behind a versioned
//! [`Header`]: one decoder validates every message that enters a process
//! (version, finiteness, sizes), the variable-size tube and plan need bytes
//! anyway, and a ~200-byte state encodes in well under a microsecond, so a
//! separate zero-copy `#[repr(C)]` path for the fixed-size topics would buy
//! nothing measurable and add a second, unvalidated decoding path.

use serde::{Deserialize, Serialize};

use crate::state::{StateVector, SteeringRates};
use crate::tube::DrivableTube;

/// Version of the wire format; bumped on every incompatible change.
pub const WIRE_VERSION: u16 = 3;

/// Largest encoded message accepted, bytes (a tube of the default maximum
/// quadrangles is about 130 KiB).
pub const MAX_MESSAGE_BYTES: usize = 256 * 1024;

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

/// The drivable tube, published by `perception-stub` at 10 Hz.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct TubeMsg {
    pub header: Header,
    pub tube: DrivableTube,
    /// The obstacle is in this tube (before it appears the tube is the plain road).
    pub obstacle_present: bool,
    /// The planning cycle of the state this tube was generated for.
    pub cycle: u64,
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
    pub solve_status: String,
    pub iterations: u32,
    pub solve_ns: u64,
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
    /// The solver's status, or why no solve ran (e.g. `stale_input`).
    pub solve_status: String,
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
        Ok(())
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

    fn header(sequence: u64) -> Header {
        Header {
            version: WIRE_VERSION,
            sequence,
            publisher_id: 7,
            stamp_ns: 1,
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
            tube: scenario.tube,
            obstacle_present: true,
            cycle: 4,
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
            solve_status: "succeeded".into(),
            iterations: 30,
            solve_ns: 1,
        };
        assert_eq!(decode::<PlanMsg>(&encode(&plan)).unwrap(), plan);
        let audit = AuditRecord {
            header: header(4),
            cycle: 1,
            state_sequence: 2,
            kind: CommandKind::Fallback,
            solve_status: "x".into(),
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
            planned_ahead: 1,
            model_mu_front: 0.8,
            model_mu_rear: 0.8,
            model_yaw_inertia_kg_m2: 2500.0,
            model_actuator_lag_ms: 0.0,
        };
        assert_eq!(decode::<AuditRecord>(&encode(&audit)).unwrap(), audit);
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
