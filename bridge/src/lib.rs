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
pub mod watch;

use cis_cli::exit::Failure;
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

/// A vehicle id that is not one key-expression chunk.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("vehicle id {0:?} must be a non-empty key chunk without / * $ ? #")]
pub struct VehicleIdError(pub String);

/// Checks that a vehicle id is one key-expression chunk.
pub fn check_vehicle_id(id: &str) -> Result<(), VehicleIdError> {
    if id.is_empty() || id.contains(['/', '*', '$', '?', '#']) {
        Err(VehicleIdError(id.to_owned()))
    } else {
        Ok(())
    }
}

/// A Zenoh operation that failed, with what it was for. Zenoh's errors are
/// boxed trait objects (no `Error` impl to chain): their text is kept.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{what}: {reason}")]
pub struct ZenohError {
    pub what: String,
    pub reason: String,
}

impl ZenohError {
    pub fn new(what: impl Into<String>, reason: impl std::fmt::Display) -> Self {
        Self {
            what: what.into(),
            reason: reason.to_string(),
        }
    }
}

/// Why a session could not be opened: the user's config and endpoints
/// (`Config`, `Setting`), or Zenoh itself (`Open`).
#[derive(Debug, thiserror::Error)]
pub enum SessionError {
    #[error(transparent)]
    Config(#[from] config::ConfigError),
    /// An endpoint or setting given on the command line that Zenoh refuses.
    #[error("zenoh config {key} = {value}: {reason}")]
    Setting {
        key: &'static str,
        value: String,
        reason: String,
    },
    #[error("cannot open the zenoh session: {0}")]
    Open(String),
}

/// Opens a Zenoh session from a config file plus endpoint overrides.
/// Without a file: a peer (it keeps retrying its connect endpoints, where a
/// client gives up at once) with multicast scouting off.
pub fn open_session(
    config: Option<&std::path::Path>,
    listen: &[String],
    connect: &[String],
) -> Result<zenoh::Session, SessionError> {
    let mut zconfig = match config {
        Some(path) => config::load(path)?,
        None => zenoh::Config::default(),
    };
    let set = |zconfig: &mut zenoh::Config, key: &'static str, value: String| {
        zconfig
            .insert_json5(key, &value)
            .map_err(|e| SessionError::Setting {
                key,
                reason: e.to_string(),
                value,
            })
    };
    // A list of strings always serialises.
    let list = |endpoints: &[String]| serde_json::Value::from(endpoints.to_vec()).to_string();
    if config.is_none() {
        // Without a file: a peer, no multicast scouting (slow, and it fails in containers).
        set(&mut zconfig, "mode", "\"peer\"".into())?;
        set(&mut zconfig, "scouting/multicast/enabled", "false".into())?;
    }
    if !listen.is_empty() {
        set(&mut zconfig, "listen/endpoints", list(listen))?;
    }
    if !connect.is_empty() {
        set(&mut zconfig, "connect/endpoints", list(connect))?;
    }
    zenoh::open(zconfig)
        .wait()
        .map_err(|e| SessionError::Open(e.to_string()))
}

// The exit code of each error, from its type (cis_cli::exit).
impl From<VehicleIdError> for Failure {
    fn from(error: VehicleIdError) -> Self {
        Failure::input(error)
    }
}

impl From<SessionError> for Failure {
    /// The user's config and endpoints refuse the start; Zenoh failing to
    /// open is the run's.
    fn from(error: SessionError) -> Self {
        match error {
            SessionError::Config(_) | SessionError::Setting { .. } => Failure::input(error),
            SessionError::Open(_) => Failure::runtime(error),
        }
    }
}

impl From<ZenohError> for Failure {
    fn from(error: ZenohError) -> Self {
        Failure::runtime(error)
    }
}

impl From<live::LiveError> for Failure {
    /// An address that cannot be listened on is the user's flag.
    fn from(error: live::LiveError) -> Self {
        match error {
            live::LiveError::Listen { .. } => Failure::input(error),
            live::LiveError::Channel { .. } => Failure::runtime(error),
        }
    }
}

impl From<outputs::OutputError> for Failure {
    fn from(error: outputs::OutputError) -> Self {
        match error {
            outputs::OutputError::Record(e) => e.into(),
            outputs::OutputError::Live(e) => e.into(),
            outputs::OutputError::Convert(_) => Failure::runtime(error),
        }
    }
}

impl From<record::RecordError> for Failure {
    /// A recording that cannot start is the user's path; one that breaks
    /// later is the run's.
    fn from(error: record::RecordError) -> Self {
        match error {
            record::RecordError::Create { .. } | record::RecordError::Start { .. } => {
                Failure::input(error)
            }
            _ => Failure::runtime(error),
        }
    }
}
