//! The channels a remote subscriber shows: one per topic (the wire types'
//! JSON form) plus the derived `slip`, `scene` and `tf` channels. The MCAP
//! recording (`crate::record`) and the live Foxglove view (`crate::live`)
//! both take their messages from [`Channels::messages`] and their schemas
//! from [`channel_schema`], so that what is recorded and what is shown live
//! cannot drift apart.

use cis_core::model::slip_angles_rad;
use cis_core::wire::{PlanMsg, StateMsg, TubeMsg};
use cis_core::VehicleParams;

use crate::{foxglove, schema, TOPICS};

/// Every channel: the Zenoh topics, then the derived ones.
pub const ALL: [&str; 9] = [
    TOPICS[0],
    TOPICS[1],
    TOPICS[2],
    TOPICS[3],
    TOPICS[4],
    TOPICS[5],
    schema::SLIP_CHANNEL,
    schema::SCENE_CHANNEL,
    schema::TF_CHANNEL,
];

/// A decoded message as received from the bridge.
pub enum Received<'a> {
    State(&'a StateMsg),
    Tube(&'a TubeMsg),
    Plan(&'a PlanMsg),
    /// A topic shown as it is (commands, audits): its JSON and source stamp.
    Other {
        topic: &'a str,
        message: serde_json::Value,
        published_ns: u64,
    },
}

/// One message of one channel.
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelMessage {
    /// A name of [`ALL`].
    pub channel: &'static str,
    pub json: serde_json::Value,
    /// The source's stamp, ns.
    pub published_ns: u64,
}

/// One sample of the derived `slip` channel, from one state.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, schemars::JsonSchema)]
pub struct SlipSample {
    /// Simulated time since the start, s.
    pub t_s: f64,
    pub x_m: f64,
    pub y_m: f64,
    /// Front and rear tire slip angles, deg.
    pub alpha_f_deg: f64,
    pub alpha_r_deg: f64,
    /// Front steering angle, deg.
    pub delta_f_deg: f64,
}

/// A channel's schema as Foxglove reads it: its name, `jsonschema`, and
/// the schema's text (the committed file's, `deploy/schemas/`).
pub struct ChannelSchema {
    pub name: String,
    pub encoding: &'static str,
    pub text: String,
}

/// Why a message could not become channel messages.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ChannelError {
    #[error("no schema for channel {0:?}")]
    NoSchema(String),
    #[error("no channel for topic {0:?}")]
    NoChannel(String),
    #[error("JSON of a message: {0}")]
    Json(String),
}

/// The schema of a channel of [`ALL`].
pub fn channel_schema(channel: &str) -> Result<ChannelSchema, ChannelError> {
    let schema =
        schema::topic_schema(channel).ok_or_else(|| ChannelError::NoSchema(channel.to_owned()))?;
    Ok(ChannelSchema {
        name: schema::schema_name(channel),
        encoding: "jsonschema",
        text: schema::file_text(&schema),
    })
}

/// The channel's topic as recorded and served: `/cis/<vehicle>/<channel>`.
pub fn topic_name(vehicle_id: &str, channel: &str) -> String {
    format!("/cis/{vehicle_id}/{channel}")
}

fn json_of<T: serde::Serialize>(value: &T) -> Result<serde_json::Value, ChannelError> {
    serde_json::to_value(value).map_err(|e| ChannelError::Json(e.to_string()))
}

/// Turns received messages into channel messages; keeps what the derived
/// channels accumulate (the path driven).
#[derive(Default)]
pub struct Channels {
    /// The CG path driven so far, one point per cycle-start state.
    path: Vec<(f64, f64)>,
}

impl Channels {
    /// The channel messages of one received message: the topic's own, then
    /// what is derived from it.
    pub fn messages(
        &mut self,
        received: Received<'_>,
    ) -> Result<Vec<ChannelMessage>, ChannelError> {
        let message = |channel, json, published_ns| ChannelMessage {
            channel,
            json,
            published_ns,
        };
        Ok(match received {
            Received::State(state) => {
                let stamp_ns = state.header.stamp_ns;
                let mut out = vec![
                    message("state", json_of(state)?, stamp_ns),
                    message(schema::SLIP_CHANNEL, json_of(&slip(state))?, stamp_ns),
                    message(
                        schema::TF_CHANNEL,
                        json_of(&foxglove::car_transform(state))?,
                        stamp_ns,
                    ),
                ];
                if state.cycle_start {
                    self.path.push((state.state[0], state.state[1]));
                    let scene = foxglove::actual_scene(&self.path, stamp_ns);
                    out.push(message(schema::SCENE_CHANNEL, json_of(&scene)?, stamp_ns));
                }
                out
            }
            Received::Tube(tube) => {
                let stamp_ns = tube.header.stamp_ns;
                let scene = json_of(&foxglove::tube_scene(tube))?;
                vec![
                    message("tube", json_of(tube)?, stamp_ns),
                    message(schema::SCENE_CHANNEL, scene, stamp_ns),
                ]
            }
            Received::Plan(plan) => {
                let stamp_ns = plan.header.stamp_ns;
                let scene = json_of(&foxglove::plan_scene(plan))?;
                vec![
                    message("plan", json_of(plan)?, stamp_ns),
                    message(schema::SCENE_CHANNEL, scene, stamp_ns),
                ]
            }
            Received::Other {
                topic,
                message: json,
                published_ns,
            } => {
                let channel = TOPICS
                    .iter()
                    .copied()
                    .find(|t| *t == topic)
                    .ok_or_else(|| ChannelError::NoChannel(topic.to_owned()))?;
                vec![message(channel, json, published_ns)]
            }
        })
    }
}

fn slip(state: &StateMsg) -> SlipSample {
    let [alpha_f, alpha_r] = slip_angles_rad(&VehicleParams::default(), &state.state);
    SlipSample {
        t_s: state.sim_time_ns as f64 * 1e-9,
        x_m: state.state[0],
        y_m: state.state[1],
        alpha_f_deg: alpha_f.to_degrees(),
        alpha_r_deg: alpha_r.to_degrees(),
        delta_f_deg: state.state[6].to_degrees(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_channel_has_a_schema_and_unknown_topics_are_refused() {
        for channel in ALL {
            let schema = channel_schema(channel).unwrap();
            assert!(schema.text.contains(&format!("urn:cis:{channel}:")));
        }
        assert_eq!(
            channel_schema("scene").unwrap().name,
            "foxglove.SceneUpdate"
        );
        let error = Channels::default()
            .messages(Received::Other {
                topic: "no-such-topic",
                message: serde_json::Value::Null,
                published_ns: 0,
            })
            .unwrap_err();
        assert_eq!(error, ChannelError::NoChannel("no-such-topic".into()));
        assert!(error.to_string().contains("no-such-topic"), "{error}");
    }
}
