//! Where a remote subscriber sends what it receives: the MCAP recording,
//! the live view, both or neither. Each received message is turned into
//! channel messages once (`crate::channels`) and each output gets the same.

use cis_core::wire::{PlanMsg, StateMsg, TubeMsg};

use crate::channels::{Channels, Received};
use crate::live::{LiveError, LiveView};
use crate::record::{RecordError, Recorder};

/// Why an output failed.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    #[error(transparent)]
    Record(#[from] RecordError),
    #[error(transparent)]
    Live(#[from] LiveError),
    /// A received message could not be turned into channel messages.
    #[error("channel message: {0}")]
    Convert(#[from] crate::channels::ChannelError),
}

pub struct Outputs {
    channels: Channels,
    recorder: Option<Recorder>,
    live: Option<LiveView>,
}

impl Outputs {
    pub fn new(recorder: Option<Recorder>, live: Option<LiveView>) -> Self {
        Self {
            channels: Channels::default(),
            recorder,
            live,
        }
    }

    /// Whether anything is recorded or served (else received messages need
    /// not be converted).
    pub fn any(&self) -> bool {
        self.recorder.is_some() || self.live.is_some()
    }

    fn send(&mut self, received: Received<'_>, received_ns: u64) -> Result<(), OutputError> {
        if !self.any() {
            return Ok(());
        }
        let messages = self.channels.messages(received)?;
        for message in messages {
            if let Some(recorder) = self.recorder.as_mut() {
                recorder.record(&message, received_ns)?;
            }
            if let Some(live) = &self.live {
                live.publish(&message, received_ns)?;
            }
        }
        Ok(())
    }

    /// A state, its slip angles, the car's transform and the path driven.
    pub fn record_state(&mut self, state: &StateMsg, received_ns: u64) -> Result<(), OutputError> {
        self.send(Received::State(state), received_ns)
    }

    /// A tube and its edges in the scene.
    pub fn record_tube(&mut self, tube: &TubeMsg, received_ns: u64) -> Result<(), OutputError> {
        self.send(Received::Tube(tube), received_ns)
    }

    /// A plan and its predicted path in the scene.
    pub fn record_plan(&mut self, plan: &PlanMsg, received_ns: u64) -> Result<(), OutputError> {
        self.send(Received::Plan(plan), received_ns)
    }

    /// A message of another topic, as it is; `published_ns` is the source stamp.
    pub fn record(
        &mut self,
        topic: &str,
        message: &serde_json::Value,
        published_ns: u64,
        received_ns: u64,
    ) -> Result<(), OutputError> {
        let received = Received::Other {
            topic,
            message: message.clone(),
            published_ns,
        };
        self.send(received, received_ns)
    }

    /// Finishes the recording and stops the live view.
    pub fn finish(self) -> Result<(), OutputError> {
        if let Some(live) = self.live {
            live.stop();
        }
        match self.recorder {
            Some(recorder) => Ok(recorder.finish()?),
            None => Ok(()),
        }
    }
}
