//! Service names and the settings every participant opens them with (they
//! must agree, so they live here once).

/// Plant state, 100 Hz, from `vehicle-sim`.
pub const STATE: &str = "cis/state";
/// Drivable tube, 10 Hz, from `perception-stub`.
pub const TUBE: &str = "cis/tube";
/// Steering command, 10 Hz, from `planner`.
pub const COMMAND: &str = "cis/command";
/// Verified plan, 10 Hz, from `planner`.
pub const PLAN: &str = "cis/plan";
/// Per-cycle audit record, 10 Hz, from `planner`.
pub const AUDIT: &str = "cis/audit";

/// All topics.
pub const ALL: [&str; 5] = [STATE, TUBE, COMMAND, PLAN, AUDIT];

/// The event service that wakes the subscribers of `topic`.
pub fn event_name(topic: &str) -> String {
    format!("{}/event", service_name(topic))
}

/// Initial slice size per topic, bytes. Publishers preallocate
/// `subscribers x (queue + borrowed)` chunks of it in shared memory, so it
/// is sized to the usual message; larger ones grow the segment (power of two).
pub fn initial_payload_bytes(topic: &str) -> usize {
    match topic {
        TUBE | PLAN => 64 * 1024,
        _ => 1024,
    }
}

/// Samples a subscriber queues before the oldest is overwritten.
pub fn queue_depth(topic: &str) -> usize {
    match topic {
        STATE => 256,
        _ => 8,
    }
}

/// Environment variable naming a namespace put in front of every service
/// name, so that parallel runs, such as tests, do not see each other.
/// (iceoryx2's own file prefix did not carry over to event wake-ups in 0.10.)
pub const NAMESPACE_ENV: &str = "CIS_IPC_NAMESPACE";

/// The iceoryx2 service name of `topic` in this run's namespace.
pub fn service_name(topic: &str) -> String {
    match std::env::var(NAMESPACE_ENV) {
        Ok(namespace) if !namespace.is_empty() => format!("{namespace}/{topic}"),
        _ => topic.to_owned(),
    }
}

/// Participants per service: processes restarted after a crash, a bridge,
/// monitors and tests all need room.
pub const MAX_PUBLISHERS: usize = 4;
pub const MAX_SUBSCRIBERS: usize = 8;
pub const MAX_NODES: usize = 16;
