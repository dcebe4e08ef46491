//! The Zenoh side of the CIS stack: key expressions, sample encodings and
//! the attachment that carries the source header. Zenoh appears in this
//! crate only.
//!
//! Keys: `cis/<vehicle-id>/<topic>` carry the `postcard` bytes of the wire
//! types (encoding `application/octet-stream;postcard/cis/<topic>/v<N>`);
//! `cis/<vehicle-id>/json/<topic>` carries the same message as JSON
//! (`application/json`) for clients in other languages, and
//! `cis/<vehicle-id>/schema/<topic>` answers a `get` with that JSON form's
//! JSON Schema (`schema`).

pub mod attachment;
pub mod channels;
pub mod config;
pub mod cycles;
pub mod foxglove;
pub mod live;
pub mod outputs;
pub mod record;
pub mod schema;

use cis_core::wire::WIRE_VERSION;
use zenoh::bytes::Encoding;
use zenoh::Wait;

/// The keys' topic names: the last part of the iceoryx2 service names, and
/// `remote_applied`, the remote commands the sim applied.
pub const TOPICS: [&str; 6] = [
    "state",
    "tube",
    "command",
    "plan",
    "audit",
    "remote_applied",
];

/// `cis/<vehicle>/<topic>`.
pub fn key(vehicle_id: &str, topic: &str) -> String {
    format!("cis/{vehicle_id}/{topic}")
}

/// `cis/<vehicle>/schema/<topic>`: the queryable of the topic's JSON Schema.
pub fn schema_key(vehicle_id: &str, topic: &str) -> String {
    format!("cis/{vehicle_id}/schema/{topic}")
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

/// Opens a Zenoh session from a config file plus endpoint overrides.
/// Without a file: a peer (it keeps retrying its connect endpoints, where a
/// client gives up at once) with multicast scouting off.
pub fn open_session(
    config: Option<&std::path::Path>,
    listen: &[String],
    connect: &[String],
) -> Result<zenoh::Session, String> {
    let mut zconfig = match config {
        Some(path) => config::load(path)?,
        None => zenoh::Config::default(),
    };
    let set = |zconfig: &mut zenoh::Config, path: &str, value: String| {
        zconfig
            .insert_json5(path, &value)
            .map_err(|e| format!("zenoh config {path} = {value}: {e}"))
    };
    if config.is_none() {
        // Without a file: a peer, no multicast scouting (slow, and it fails in containers).
        set(&mut zconfig, "mode", "\"peer\"".into())?;
        set(&mut zconfig, "scouting/multicast/enabled", "false".into())?;
    }
    if !listen.is_empty() {
        set(
            &mut zconfig,
            "listen/endpoints",
            serde_json::to_string(listen).map_err(|e| e.to_string())?,
        )?;
    }
    if !connect.is_empty() {
        set(
            &mut zconfig,
            "connect/endpoints",
            serde_json::to_string(connect).map_err(|e| e.to_string())?,
        )?;
    }
    zenoh::open(zconfig)
        .wait()
        .map_err(|e| format!("cannot open the zenoh session: {e}"))
}
