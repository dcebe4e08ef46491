//! The Zenoh side of the CIS stack: key expressions, sample encodings and
//! the attachment that carries the source header. Zenoh appears in this
//! crate only.
//!
//! Keys: `cis/<vehicle-id>/<topic>` carry the `postcard` bytes of the wire
//! types (encoding `application/octet-stream;postcard/cis/<topic>/v<N>`);
//! `cis/<vehicle-id>/json/<topic>` carries the same message as JSON
//! (`application/json`) for clients in other languages.

pub mod attachment;
pub mod record;

use cis_core::wire::WIRE_VERSION;
use zenoh::bytes::Encoding;

/// The topic names (the last part of the iceoryx2 service names).
pub const TOPICS: [&str; 5] = ["state", "tube", "command", "plan", "audit"];

/// `cis/<vehicle>/<topic>`.
pub fn key(vehicle_id: &str, topic: &str) -> String {
    format!("cis/{vehicle_id}/{topic}")
}

/// `cis/<vehicle>/json/<topic>`.
pub fn json_key(vehicle_id: &str, topic: &str) -> String {
    format!("cis/{vehicle_id}/json/{topic}")
}

/// The encoding of a topic's postcard samples: the schema names the topic
/// and the wire version, so a decoder can refuse what it does not speak.
pub fn postcard_encoding(topic: &str) -> Encoding {
    Encoding::APPLICATION_OCTET_STREAM.with_schema(format!("postcard/cis/{topic}/v{WIRE_VERSION}"))
}

/// Checks that a vehicle id is one key-expression chunk.
pub fn check_vehicle_id(id: &str) -> Result<(), String> {
    if id.is_empty() || id.contains(['/', '*', '$', '?', '#']) {
        Err(format!(
            "vehicle id {id:?} must be a non-empty key chunk without / * $ ? #"
        ))
    } else {
        Ok(())
    }
}
