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

/// Steering commands from remote peers, republished by the bridge (only
/// with `--allow-remote command`). Not `cis/command`: that topic's one
/// publisher is the planner, and the sim arbitrates between the two.
pub const REMOTE_COMMAND: &str = "cis/remote-command";
/// The remote commands the sim applied, as it applied them, from
/// `vehicle-sim` (the bridge forwards them, so remote monitors see them).
pub const REMOTE_APPLIED: &str = "cis/remote-command/applied";

/// All topics.
pub const ALL: [&str; 7] = [
    STATE,
    TUBE,
    COMMAND,
    PLAN,
    AUDIT,
    REMOTE_COMMAND,
    REMOTE_APPLIED,
];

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

/// One publisher per topic, enforced by iceoryx2: two planners (or sims, or
/// perception-stubs) in one namespace would otherwise both be obeyed. A
/// restarted process gets the slot back: node creation cleans up dead nodes.
pub const MAX_PUBLISHERS: usize = 1;
/// Subscribers and nodes: a bridge, monitors and tests all need room.
pub const MAX_SUBSCRIBERS: usize = 8;
pub const MAX_NODES: usize = 16;
