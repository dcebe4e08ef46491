//! Remote -> local, for the topics the configuration allows. Each runs on
//! its own thread: it blocks on the Zenoh subscriber, validates the bytes
//! with the wire decoder, and republishes them on the local iceoryx2
//! service under the bridge's own publisher id. Remote commands go to
//! `cis/remote-command`, which the sim obeys only while no local planner is
//! alive; remote state and tube take the topic's one publisher slot, so
//! they work only where no local sim or perception-stub publishes.

use std::thread::JoinHandle;

use cis_bridge::ZenohError;
use cis_core::wire::{self, CommandMsg, StateMsg, TubeMsg, WireMessage};
use cis_transport::{services, Sender, TransportError};
use zenoh::sample::Locality;
use zenoh::Wait;

/// Why a remote lane stopped (logged: the local loop goes on).
#[derive(Debug, thiserror::Error)]
enum LaneError {
    #[error(transparent)]
    Transport(#[from] TransportError),
    #[error("remote {0} is not supported")]
    Unsupported(String),
}

pub struct ReverseLanes {
    _threads: Vec<JoinHandle<()>>,
}

pub fn start(
    session: &zenoh::Session,
    vehicle_id: &str,
    topics: &[String],
    publisher_id: u32,
) -> Result<ReverseLanes, ZenohError> {
    let mut threads = Vec::new();
    for topic in topics {
        let subscriber = session
            .declare_subscriber(cis_bridge::key(vehicle_id, topic))
            // Not our own puts: only samples from other peers.
            .allowed_origin(Locality::Remote)
            .wait()
            .map_err(|e| ZenohError::new(format!("zenoh subscriber for remote {topic}"), e))?;
        let topic = topic.clone();
        tracing::warn!(%topic, "remote peers may publish {topic} into this vehicle");
        let thread = std::thread::Builder::new()
            .name(format!("remote-{topic}"))
            .spawn(move || {
                let result = match topic.as_str() {
                    "state" => forward::<StateMsg>(&subscriber, services::STATE, publisher_id),
                    "tube" => forward::<TubeMsg>(&subscriber, services::TUBE, publisher_id),
                    // Not on cis/command (the planner's): the sim arbitrates.
                    "command" => {
                        forward::<CommandMsg>(&subscriber, services::REMOTE_COMMAND, publisher_id)
                    }
                    other => Err(LaneError::Unsupported(other.to_owned())),
                };
                if let Err(e) = result {
                    tracing::error!(%topic, "remote lane stopped: {e}");
                }
            })
            .map_err(|e| ZenohError::new("thread", e))?;
        threads.push(thread);
    }
    Ok(ReverseLanes { _threads: threads })
}

fn forward<M: WireMessage>(
    subscriber: &zenoh::pubsub::Subscriber<
        zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>,
    >,
    service: &'static str,
    publisher_id: u32,
) -> Result<(), LaneError> {
    let node = cis_transport::create_node("bridge-remote")?;
    let mut sender: Sender<M> = Sender::new(&node, service, publisher_id)?;
    let mut rejected = 0u64;
    let mut gate = cis_core::wire::SequenceGate::default();
    while let Ok(sample) = subscriber.recv() {
        let bytes = sample.payload().to_bytes();
        match wire::decode::<M>(&bytes) {
            Ok(mut message) => {
                // Remote repeats and reversals stop here, per remote publisher.
                if !gate.accept(message.header()) {
                    rejected += 1;
                    tracing::warn!(
                        service,
                        rejected,
                        "dropped a repeated or backwards remote message"
                    );
                    continue;
                }
                // Republished under the bridge's id, sequence and clock: the
                // remote host's CLOCK_MONOTONIC means nothing here, and the
                // local staleness checks need a local stamp.
                *message.header_mut() = sender.next_header();
                sender.send(&message)?;
            }
            Err(error) => {
                rejected += 1;
                tracing::warn!(service, %error, rejected, "rejected a remote message");
            }
        }
    }
    Ok(())
}
