//! MCAP recording of what a remote subscriber receives: one channel per
//! topic with JSON messages (the wire types' serde fields) and the topic's
//! JSON Schema (`crate::schema`), plus a derived `slip` channel (position
//! and front/rear slip angles from each state) so that Foxglove can plot the
//! trajectory and the slips, and Foxglove's well-known scene and transform
//! channels (`crate::foxglove`) so that its 3D panel shows the tube, the
//! plans, the path driven and the car.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use cis_core::model::slip_angles_rad;
use cis_core::wire::{PlanMsg, StateMsg, TubeMsg};
use cis_core::VehicleParams;

use crate::{foxglove, schema};

pub struct Recorder {
    writer: mcap::Writer<BufWriter<File>>,
    channels: BTreeMap<String, u16>,
    sequence: u32,
    vehicle_id: String,
    /// The CG path driven so far, one point per cycle-start state.
    path: Vec<(f64, f64)>,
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

/// Why a recording failed. The causes are in the messages, not `source`s,
/// so that a chain prints each once.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("cannot create {}: {cause}", path.display())]
    Create {
        path: PathBuf,
        cause: std::io::Error,
    },
    #[error("mcap {}: {cause}", path.display())]
    Start {
        path: PathBuf,
        cause: mcap::McapError,
    },
    #[error("mcap: no schema for topic {0:?}")]
    NoSchema(String),
    /// Writing a schema, a channel or a message, or finishing the file.
    #[error("mcap {what}: {cause}")]
    Write {
        what: &'static str,
        cause: mcap::McapError,
    },
    #[error("mcap: JSON of a message: {0}")]
    Json(String),
}

fn json_of<T: serde::Serialize>(value: &T) -> Result<serde_json::Value, RecordError> {
    serde_json::to_value(value).map_err(|e| RecordError::Json(e.to_string()))
}

impl Recorder {
    pub fn create(path: &Path, vehicle_id: &str) -> Result<Self, RecordError> {
        let file = File::create(path).map_err(|cause| RecordError::Create {
            path: path.to_path_buf(),
            cause,
        })?;
        let options = mcap::WriteOptions::new().compression(None).profile("");
        let writer = options
            .create(BufWriter::new(file))
            .map_err(|cause| RecordError::Start {
                path: path.to_path_buf(),
                cause,
            })?;
        Ok(Self {
            writer,
            channels: BTreeMap::new(),
            sequence: 0,
            vehicle_id: vehicle_id.to_owned(),
            path: Vec::new(),
        })
    }

    fn channel(&mut self, topic: &str) -> Result<u16, RecordError> {
        if let Some(&id) = self.channels.get(topic) {
            return Ok(id);
        }
        let schema =
            schema::topic_schema(topic).ok_or_else(|| RecordError::NoSchema(topic.to_owned()))?;
        let schema_id = self
            .writer
            .add_schema(
                &schema::schema_name(topic),
                "jsonschema",
                schema::file_text(&schema).as_bytes(),
            )
            .map_err(|cause| RecordError::Write {
                what: "schema",
                cause,
            })?;
        let id = self
            .writer
            .add_channel(
                schema_id,
                &format!("/cis/{}/{topic}", self.vehicle_id),
                "json",
                &BTreeMap::new(),
            )
            .map_err(|cause| RecordError::Write {
                what: "channel",
                cause,
            })?;
        self.channels.insert(topic.to_owned(), id);
        Ok(id)
    }

    /// Records one message; `published_ns` is the source stamp, `received_ns` now.
    pub fn record(
        &mut self,
        topic: &str,
        message: &serde_json::Value,
        published_ns: u64,
        received_ns: u64,
    ) -> Result<(), RecordError> {
        let channel_id = self.channel(topic)?;
        self.sequence += 1;
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence: self.sequence,
            log_time: received_ns,
            publish_time: published_ns,
        };
        self.writer
            .write_to_known_channel(&header, message.to_string().as_bytes())
            .map_err(|cause| RecordError::Write {
                what: "write",
                cause,
            })
    }

    /// Records a state and its derived slip angles.
    pub fn record_state(&mut self, state: &StateMsg, received_ns: u64) -> Result<(), RecordError> {
        let value = json_of(state)?;
        self.record("state", &value, state.header.stamp_ns, received_ns)?;
        let [alpha_f, alpha_r] = slip_angles_rad(&VehicleParams::default(), &state.state);
        let slip = SlipSample {
            t_s: state.sim_time_ns as f64 * 1e-9,
            x_m: state.state[0],
            y_m: state.state[1],
            alpha_f_deg: alpha_f.to_degrees(),
            alpha_r_deg: alpha_r.to_degrees(),
            delta_f_deg: state.state[6].to_degrees(),
        };
        let slip = json_of(&slip)?;
        self.record(
            schema::SLIP_CHANNEL,
            &slip,
            state.header.stamp_ns,
            received_ns,
        )?;
        let stamp_ns = state.header.stamp_ns;
        let tf = json_of(&foxglove::car_transform(state))?;
        self.record(schema::TF_CHANNEL, &tf, stamp_ns, received_ns)?;
        if state.cycle_start {
            self.path.push((state.state[0], state.state[1]));
            let scene = json_of(&foxglove::actual_scene(&self.path, stamp_ns))?;
            self.record(schema::SCENE_CHANNEL, &scene, stamp_ns, received_ns)?;
        }
        Ok(())
    }

    /// Records a tube and its edges in the scene.
    pub fn record_tube(&mut self, tube: &TubeMsg, received_ns: u64) -> Result<(), RecordError> {
        let stamp_ns = tube.header.stamp_ns;
        self.record("tube", &json_of(tube)?, stamp_ns, received_ns)?;
        let scene = json_of(&foxglove::tube_scene(tube))?;
        self.record(schema::SCENE_CHANNEL, &scene, stamp_ns, received_ns)
    }

    /// Records a plan and its predicted path in the scene.
    pub fn record_plan(&mut self, plan: &PlanMsg, received_ns: u64) -> Result<(), RecordError> {
        let stamp_ns = plan.header.stamp_ns;
        self.record("plan", &json_of(plan)?, stamp_ns, received_ns)?;
        let scene = json_of(&foxglove::plan_scene(plan))?;
        self.record(schema::SCENE_CHANNEL, &scene, stamp_ns, received_ns)
    }

    pub fn finish(mut self) -> Result<(), RecordError> {
        self.writer
            .finish()
            .map(|_| ())
            .map_err(|cause| RecordError::Write {
                what: "finish",
                cause,
            })
    }
}
