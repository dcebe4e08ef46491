//! The live view: the recording's channels (`crate::channels`) served over
//! the Foxglove WebSocket protocol by Foxglove's own SDK (subprotocols
//! `foxglove.sdk.v1` and `v1.1`), for Foxglove's "Open connection". JSON messages with their JSON
//! Schemas, the same topic names as in the MCAP.

use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::sync::Arc;

use foxglove::{Context, PartialMetadata, RawChannel, Schema, WebSocketServerHandle};

use crate::channels::{self, ChannelMessage};

/// The flag whose value [`LiveView::start`] listens on, named in its errors.
pub const FLAG: &str = "--foxglove-ws";

pub struct LiveView {
    server: WebSocketServerHandle,
    channels: BTreeMap<&'static str, Arc<RawChannel>>,
    /// Owns the channels: our own, not the SDK's process-wide default.
    _context: Arc<Context>,
}

/// Why the live view failed.
#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    /// The address cannot be listened on: the user's `--foxglove-ws`.
    #[error("{FLAG} {address}: cannot listen: {cause}")]
    Listen { address: SocketAddr, cause: String },
    #[error("live view channel {channel}: {cause}")]
    Channel {
        channel: &'static str,
        cause: String,
    },
}

impl LiveView {
    /// Declares every channel, then listens on `address`; a client that
    /// connects is advertised all of them, before any message arrives.
    pub fn start(address: SocketAddr, vehicle_id: &str) -> Result<Self, LiveError> {
        let context = Context::new();
        let mut by_name = BTreeMap::new();
        for channel in channels::ALL {
            let schema = channels::channel_schema(channel).map_err(|e| LiveError::Channel {
                channel,
                cause: e.to_string(),
            })?;
            let raw = context
                .channel_builder(channels::topic_name(vehicle_id, channel))
                .message_encoding("json")
                .schema(Schema::new(
                    schema.name,
                    schema.encoding,
                    schema.text.into_bytes(),
                ))
                .build_raw()
                .map_err(|e| LiveError::Channel {
                    channel,
                    cause: e.to_string(),
                })?;
            by_name.insert(channel, raw);
        }
        // The SDK joins host and port as text: an IPv6 host needs brackets.
        let host = match address {
            SocketAddr::V4(v4) => v4.ip().to_string(),
            SocketAddr::V6(v6) => format!("[{}]", v6.ip()),
        };
        let server = context
            .websocket_server()
            .name(format!("cis-monitor {vehicle_id}"))
            .bind(host, address.port())
            .start_blocking()
            .map_err(|e| LiveError::Listen {
                address,
                cause: e.to_string(),
            })?;
        Ok(Self {
            server,
            channels: by_name,
            _context: context,
        })
    }

    /// The port listened on (the one asked for, or the one given for 0).
    pub fn port(&self) -> u16 {
        self.server.port()
    }

    /// Sends a message to the clients subscribed to its channel (none: no
    /// work); its log time is `received_ns`, as in the recording.
    pub fn publish(&self, message: &ChannelMessage, received_ns: u64) -> Result<(), LiveError> {
        let channel = self
            .channels
            .get(message.channel)
            .ok_or_else(|| LiveError::Channel {
                channel: message.channel,
                cause: "not declared".into(),
            })?;
        if channel.has_sinks() {
            channel.log_with_meta(
                message.json.to_string().as_bytes(),
                PartialMetadata::with_log_time(received_ns),
            );
        }
        Ok(())
    }

    /// Closes the clients' connections and waits for the server to stop.
    pub fn stop(self) {
        self.server.stop().wait_blocking();
    }
}
