//! What `cis-monitor` keeps per vehicle: per-key receive counts, lost and
//! reordered messages, hop latencies, and the pairing of each cycle's audit
//! with its plan. One vehicle or a fleet (`--vehicle-id '*'`) is the same
//! bookkeeping, one [`VehicleWatch`] per vehicle id seen.

use std::collections::BTreeMap;

use cis_core::wire::{self, AuditRecord, StateMsg};

use crate::cycles::CyclePairing;
use crate::{VehicleIdError, TOPICS};

/// Sequence bookkeeping of one key: lost and reordered messages as the
/// stack's one definition counts them (`SequenceGate`, per publisher).
#[derive(Default)]
pub struct KeyStats {
    pub received: u64,
    pub rejected: u64,
    gate: wire::SequenceGate,
    hops_us: Vec<f64>,
}

impl KeyStats {
    pub fn record(&mut self, header: &wire::Header, now_ns: u64) {
        self.received += 1;
        self.hops_us
            .push(now_ns.saturating_sub(header.stamp_ns) as f64 * 1e-3);
        // Counted only: a late sample is still shown.
        self.gate.accept(header);
    }

    /// Messages skipped by the sequence numbers.
    pub fn lost(&self) -> u64 {
        self.gate.gaps
    }

    /// Messages that came after a later one of their publisher.
    pub fn reordered(&self) -> u64 {
        self.gate.dropped
    }

    /// The stack's one percentile definition (nearest rank), as `cis audit`.
    pub fn hop_percentile_us(&self, q: f64) -> Option<f64> {
        cis_core::stats::nearest_rank(&cis_core::stats::sorted(self.hops_us.clone()), q)
    }

    /// The counts and hop percentiles as one JSON object.
    pub fn summary_json(&self) -> serde_json::Value {
        serde_json::json!({
            "received": self.received,
            "lost": self.lost(),
            "reordered": self.reordered(),
            "rejected": self.rejected,
            "hop_us_p50": self.hop_percentile_us(0.5),
            "hop_us_p99": self.hop_percentile_us(0.99),
        })
    }
}

/// One vehicle as a monitor follows it.
pub struct VehicleWatch {
    /// Per topic, every topic of [`TOPICS`] present from the start.
    pub keys: BTreeMap<String, KeyStats>,
    pub latest_state: Option<StateMsg>,
    /// The audit's context: the latest state then, and the audit's hop, ns.
    pub pairing: CyclePairing<AuditRecord, (Option<StateMsg>, u64)>,
    /// Planning cycles reported.
    pub cycles: u64,
}

impl Default for VehicleWatch {
    fn default() -> Self {
        Self {
            keys: TOPICS
                .iter()
                .map(|t| (t.to_string(), KeyStats::default()))
                .collect(),
            latest_state: None,
            pairing: CyclePairing::default(),
            cycles: 0,
        }
    }
}

/// Which vehicles a monitor follows: one id, or every vehicle (`*`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum VehicleSelector {
    One(String),
    Fleet,
}

impl VehicleSelector {
    /// `*` follows the fleet; anything else must be one valid vehicle id.
    pub fn parse(text: &str) -> Result<Self, VehicleIdError> {
        if text == "*" {
            return Ok(Self::Fleet);
        }
        crate::check_vehicle_id(text)?;
        Ok(Self::One(text.to_owned()))
    }

    /// The key chunk in `cis/<chunk>/...` subscriptions.
    pub fn key_chunk(&self) -> &str {
        match self {
            Self::One(id) => id,
            Self::Fleet => "*",
        }
    }
}

/// `cis/<vehicle>/<topic>` split into its vehicle and topic, if it has that shape.
pub fn split_key(key: &str) -> Option<(&str, &str)> {
    let mut chunks = key.split('/');
    match (chunks.next(), chunks.next(), chunks.next(), chunks.next()) {
        (Some("cis"), Some(vehicle), Some(topic), None) => Some((vehicle, topic)),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header(publisher_id: u32, sequence: u64) -> wire::Header {
        wire::Header {
            version: wire::WIRE_VERSION,
            sequence,
            publisher_id,
            stamp_ns: 0,
        }
    }

    #[test]
    fn lost_and_reordered_are_counted_per_publisher() {
        let mut stats = KeyStats::default();
        // Two publishers interleaved (a restarted planner's old and new
        // streams): each is followed on its own.
        for (id, sequence) in [(1, 1), (2, 1), (1, 2), (2, 2)] {
            stats.record(&header(id, sequence), 0);
        }
        assert_eq!((stats.lost(), stats.reordered()), (0, 0));
        // Publisher 1 skips 3 while 2 goes on; then 1's 3 arrives late.
        for (id, sequence) in [(1, 4), (2, 3), (1, 3)] {
            stats.record(&header(id, sequence), 0);
        }
        assert_eq!((stats.lost(), stats.reordered()), (1, 1));
        assert_eq!(stats.received, 7);
    }

    #[test]
    fn the_fleet_selector_is_only_a_lone_star() {
        assert_eq!(VehicleSelector::parse("*"), Ok(VehicleSelector::Fleet));
        assert_eq!(
            VehicleSelector::parse("veh2"),
            Ok(VehicleSelector::One("veh2".into()))
        );
        assert!(VehicleSelector::parse("veh*").is_err());
        assert!(VehicleSelector::parse("**").is_err());
        assert_eq!(VehicleSelector::Fleet.key_chunk(), "*");
    }

    #[test]
    fn keys_split_into_vehicle_and_topic() {
        assert_eq!(split_key("cis/veh3/plan"), Some(("veh3", "plan")));
        assert_eq!(split_key("cis/veh3/json/plan"), None);
        assert_eq!(split_key("other/veh3/plan"), None);
    }
}
