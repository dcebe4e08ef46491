//! The JSON Schemas of every topic's JSON form, generated from the wire
//! types (`schemars`): committed under `deploy/schemas/`, declared as the
//! MCAP channel schemas and served on `cis/<id>/schema/<topic>`. This is
//! the one place that maps a topic to its type.

use std::path::{Path, PathBuf};

use cis_core::wire::{AuditRecord, CommandMsg, PlanMsg, StateMsg, TubeMsg, WIRE_VERSION};
use schemars::generate::SchemaSettings;
use schemars::JsonSchema;
use serde_json::Value;
use zenoh::bytes::Encoding;
use zenoh::key_expr::KeyExpr;
use zenoh::Wait;

use crate::channels::SlipSample;
use crate::ZenohError;

/// The command that rewrites the committed schemas from the types.
pub const REGENERATE: &str =
    "cargo run --release -p bridge --bin cis-schemas -- --write deploy/schemas";

/// The derived channels (`crate::channels`), in MCAP recordings and the
/// live view only (not on Zenoh): the slips, the Foxglove scene and the
/// car's transform.
pub const SLIP_CHANNEL: &str = "slip";
pub const SCENE_CHANNEL: &str = "scene";
pub const TF_CHANNEL: &str = "tf";

/// The MCAP schema name of a channel: Foxglove's well-known names for the
/// scene and the transform (Foxglove recognises them by name), `cis.<topic>` otherwise.
pub fn schema_name(topic: &str) -> String {
    match topic {
        SCENE_CHANNEL => "foxglove.SceneUpdate".into(),
        TF_CHANNEL => "foxglove.FrameTransform".into(),
        _ => format!("cis.{topic}"),
    }
}

/// The schema of `T` as serialised (what a subscriber reads), with an
/// `$id` naming the topic and the wire version.
fn schema_of<T: JsonSchema>(topic: &str) -> Value {
    let schema = SchemaSettings::draft2020_12()
        .for_serialize()
        .into_generator()
        .into_root_schema_for::<T>();
    let mut value = schema.to_value();
    if let Value::Object(map) = &mut value {
        map.insert(
            "$id".into(),
            Value::from(format!("urn:cis:{topic}:v{WIRE_VERSION}")),
        );
    }
    value
}

/// The schema of one topic's JSON form (a Zenoh topic of
/// [`crate::TOPICS`] or the recorder's `slip` channel).
pub fn topic_schema(topic: &str) -> Option<Value> {
    Some(match topic {
        "state" => schema_of::<StateMsg>(topic),
        "tube" => schema_of::<TubeMsg>(topic),
        "command" | "remote_applied" => schema_of::<CommandMsg>(topic),
        "plan" => schema_of::<PlanMsg>(topic),
        "audit" => schema_of::<AuditRecord>(topic),
        SLIP_CHANNEL => schema_of::<SlipSample>(topic),
        SCENE_CHANNEL => schema_of::<crate::foxglove::SceneUpdate>(topic),
        TF_CHANNEL => schema_of::<crate::foxglove::FrameTransform>(topic),
        _ => return None,
    })
}

/// Every schema, by file name stem: the Zenoh topics, then the recorder's.
pub fn all() -> Vec<(&'static str, Value)> {
    crate::TOPICS
        .iter()
        .copied()
        .chain([SLIP_CHANNEL, SCENE_CHANNEL, TF_CHANNEL])
        .map(|topic| {
            let schema = topic_schema(topic).expect("every listed topic has a schema");
            (topic, schema)
        })
        .collect()
}

/// A schema's file text: pretty JSON with a final newline, so that the
/// committed files diff line by line.
pub fn file_text(schema: &Value) -> String {
    let mut text = serde_json::to_string_pretty(schema).expect("a JSON value serialises");
    text.push('\n');
    text
}

/// `<topic>.schema.json`.
pub fn file_name(topic: &str) -> String {
    format!("{topic}.schema.json")
}

/// A schema directory or file that cannot be written.
#[derive(Debug, thiserror::Error)]
pub enum WriteError {
    #[error("cannot create {}: {cause}", dir.display())]
    Dir { dir: PathBuf, cause: std::io::Error },
    #[error("cannot write {}: {cause}", path.display())]
    File {
        path: PathBuf,
        cause: std::io::Error,
    },
}

/// Writes every schema into `dir` (created if missing).
pub fn write_dir(dir: &Path) -> Result<(), WriteError> {
    std::fs::create_dir_all(dir).map_err(|cause| WriteError::Dir {
        dir: dir.to_path_buf(),
        cause,
    })?;
    for (topic, schema) in all() {
        let path = dir.join(file_name(topic));
        std::fs::write(&path, file_text(&schema))
            .map_err(|cause| WriteError::File { path, cause })?;
    }
    Ok(())
}

/// The files in `dir` that are missing or differ from the types, and the
/// `*.schema.json` files there that no topic has.
pub fn stale_files(dir: &Path) -> Vec<String> {
    let expected: Vec<(String, String)> = all()
        .iter()
        .map(|(topic, schema)| (file_name(topic), file_text(schema)))
        .collect();
    let mut stale: Vec<String> = expected
        .iter()
        .filter(|(name, text)| std::fs::read_to_string(dir.join(name)).ok().as_ref() != Some(text))
        .map(|(name, _)| name.clone())
        .collect();
    if let Ok(entries) = std::fs::read_dir(dir) {
        for entry in entries.flatten() {
            let name = entry.file_name().to_string_lossy().into_owned();
            if name.ends_with(".schema.json") && !expected.iter().any(|(n, _)| *n == name) {
                stale.push(name);
            }
        }
    }
    stale.sort();
    stale
}

/// Answers `get`s on `cis/<vehicle>/schema/<topic>` (any selector that
/// intersects them, e.g. `cis/<vehicle>/schema/**`) with each matching
/// topic's schema as JSON. Undeclared when the returned handle drops.
pub fn serve(
    session: &zenoh::Session,
    vehicle_id: &str,
) -> Result<zenoh::query::Queryable<()>, ZenohError> {
    let replies = crate::TOPICS
        .iter()
        .map(|topic| {
            let key = KeyExpr::try_from(crate::schema_key(vehicle_id, topic))
                .map_err(|e| ZenohError::new(format!("schema key of {topic}"), e))?;
            let text = file_text(&topic_schema(topic).expect("every topic has a schema"));
            Ok((key, text))
        })
        .collect::<Result<Vec<(KeyExpr<'static>, String)>, ZenohError>>()?;
    session
        .declare_queryable(crate::schema_key(vehicle_id, "*"))
        .callback(move |query| {
            for (key, text) in &replies {
                if !query.key_expr().intersects(key) {
                    continue;
                }
                let reply = query
                    .reply(key.clone(), text.clone())
                    .encoding(Encoding::APPLICATION_JSON)
                    .wait();
                if let Err(e) = reply {
                    tracing::warn!(%key, %e, "cannot answer a schema query");
                }
            }
        })
        .wait()
        .map_err(|e| ZenohError::new("zenoh schema queryable", e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_topic_has_a_schema_naming_its_topic_and_version() {
        for (topic, schema) in all() {
            assert_eq!(
                schema["$id"],
                format!("urn:cis:{topic}:v{WIRE_VERSION}"),
                "{topic}"
            );
            assert_eq!(schema["type"], "object", "{topic}");
        }
        assert!(topic_schema("no-such-topic").is_none());
    }
}
