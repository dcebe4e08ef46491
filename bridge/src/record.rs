//! MCAP recording of what a remote subscriber receives: one channel per
//! topic with JSON messages (the wire types' serde fields) and the topic's
//! JSON Schema (`crate::schema`), plus the derived channels of
//! `crate::channels` (the slips, Foxglove's scene and the car's transform),
//! so that Foxglove can plot the trajectory and the slips and its 3D panel
//! shows the tube, the plans, the path driven and the car.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use crate::channels::{self, ChannelMessage};

pub struct Recorder {
    writer: mcap::Writer<BufWriter<File>>,
    channels: BTreeMap<&'static str, u16>,
    sequence: u32,
    vehicle_id: String,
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
    #[error("mcap: no schema for channel {0:?}")]
    NoSchema(String),
    /// Writing a schema, a channel or a message, or finishing the file.
    #[error("mcap {what}: {cause}")]
    Write {
        what: &'static str,
        cause: mcap::McapError,
    },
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
        })
    }

    fn channel(&mut self, channel: &'static str) -> Result<u16, RecordError> {
        if let Some(&id) = self.channels.get(channel) {
            return Ok(id);
        }
        let schema = channels::channel_schema(channel)
            .map_err(|_| RecordError::NoSchema(channel.to_owned()))?;
        let schema_id = self
            .writer
            .add_schema(&schema.name, schema.encoding, schema.text.as_bytes())
            .map_err(|cause| RecordError::Write {
                what: "schema",
                cause,
            })?;
        let id = self
            .writer
            .add_channel(
                schema_id,
                &channels::topic_name(&self.vehicle_id, channel),
                "json",
                &BTreeMap::new(),
            )
            .map_err(|cause| RecordError::Write {
                what: "channel",
                cause,
            })?;
        self.channels.insert(channel, id);
        Ok(id)
    }

    /// Records one channel message; `received_ns` is now.
    pub fn record(
        &mut self,
        message: &ChannelMessage,
        received_ns: u64,
    ) -> Result<(), RecordError> {
        let channel_id = self.channel(message.channel)?;
        self.sequence += 1;
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence: self.sequence,
            log_time: received_ns,
            publish_time: message.published_ns,
        };
        self.writer
            .write_to_known_channel(&header, message.json.to_string().as_bytes())
            .map_err(|cause| RecordError::Write {
                what: "write",
                cause,
            })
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
