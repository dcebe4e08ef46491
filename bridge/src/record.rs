//! MCAP recording of what a remote subscriber receives: one channel per
//! topic with JSON messages (the wire types' serde fields) and the topic's
//! JSON Schema (`crate::schema`), plus the derived channels of
//! `crate::channels` (the slips, Foxglove's scene and the car's transform),
//! so that Foxglove can plot the trajectory and the slips and its 3D panel
//! shows the tube, the plans, the path driven and the car.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

use crate::channels::{self, ChannelMessage};

pub struct Recorder {
    writer: mcap::Writer<BufWriter<File>>,
    channels: BTreeMap<&'static str, u16>,
    sequence: u32,
    vehicle_id: String,
}

impl Recorder {
    pub fn create(path: &Path, vehicle_id: &str) -> Result<Self, String> {
        let file =
            File::create(path).map_err(|e| format!("cannot create {}: {e}", path.display()))?;
        let options = mcap::WriteOptions::new().compression(None).profile("");
        let writer = options
            .create(BufWriter::new(file))
            .map_err(|e| format!("mcap {}: {e}", path.display()))?;
        Ok(Self {
            writer,
            channels: BTreeMap::new(),
            sequence: 0,
            vehicle_id: vehicle_id.to_owned(),
        })
    }

    fn channel(&mut self, channel: &'static str) -> Result<u16, String> {
        if let Some(&id) = self.channels.get(channel) {
            return Ok(id);
        }
        let schema = channels::channel_schema(channel).map_err(|e| format!("mcap: {e}"))?;
        let schema_id = self
            .writer
            .add_schema(&schema.name, schema.encoding, schema.text.as_bytes())
            .map_err(|e| format!("mcap schema: {e}"))?;
        let id = self
            .writer
            .add_channel(
                schema_id,
                &channels::topic_name(&self.vehicle_id, channel),
                "json",
                &BTreeMap::new(),
            )
            .map_err(|e| format!("mcap channel: {e}"))?;
        self.channels.insert(channel, id);
        Ok(id)
    }

    /// Records one channel message; `received_ns` is now.
    pub fn record(&mut self, message: &ChannelMessage, received_ns: u64) -> Result<(), String> {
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
            .map_err(|e| format!("mcap write: {e}"))
    }

    pub fn finish(mut self) -> Result<(), String> {
        self.writer
            .finish()
            .map(|_| ())
            .map_err(|e| format!("mcap finish: {e}"))
    }
}
