//! Publishing one topic: encode, loan a slice, send, notify.

use std::marker::PhantomData;

use cis_core::wire::{self, Header, WireMessage, WIRE_VERSION};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::{Publisher, PublisherCreateError};
use iceoryx2::prelude::*;

use crate::services;
use crate::{monotonic_ns, TransportError};

/// Publishes `M` on one topic with increasing sequence numbers.
pub struct Sender<M> {
    topic: &'static str,
    service: crate::receiver::TopicService,
    publisher: Publisher<ipc::Service, [u8], ()>,
    notifier: Notifier<ipc::Service>,
    publisher_id: u32,
    next_sequence: u64,
    buffer: Vec<u8>,
    _message: PhantomData<M>,
}

impl<M: WireMessage> Sender<M> {
    /// Opens (or creates) the topic's services and a publisher on them.
    pub fn new(
        node: &Node<ipc::Service>,
        topic: &'static str,
        publisher_id: u32,
    ) -> Result<Self, TransportError> {
        let service = crate::receiver::open_topic(node, topic)?;
        let create = || {
            service
                .publisher_builder()
                .initial_max_slice_len(services::initial_payload_bytes(topic))
                .allocation_strategy(AllocationStrategy::PowerOfTwo)
                .create()
        };
        let publisher = match create() {
            Err(PublisherCreateError::ExceedsMaxSupportedPublishers) => {
                // The slot may still be held by a process that died since
                // this node's creation cleaned up: clean up once more.
                let holders = publisher_holders(&service);
                if holders.iter().all(|h| !h.alive) {
                    let _ = crate::cleanup_dead_nodes();
                }
                create().map_err(|_| TransportError::TopicTaken {
                    service: topic.to_owned(),
                    holder: describe(&publisher_holders(&service)),
                })?
            }
            result => result.map_err(|e| TransportError::ipc("publisher creation", topic, e))?,
        };
        let notifier = crate::receiver::open_event(node, topic)?
            .notifier_builder()
            .create()
            .map_err(|e| TransportError::ipc("notifier creation", topic, e))?;
        Ok(Self {
            topic,
            service,
            publisher,
            notifier,
            publisher_id,
            next_sequence: 0,
            buffer: vec![0; cis_core::wire::MAX_MESSAGE_BYTES],
            _message: PhantomData,
        })
    }

    /// Subscribers connected to the topic now (all processes).
    pub fn subscribers(&self) -> usize {
        self.service.dynamic_config().number_of_subscribers()
    }

    /// The processes (by node name, without the namespace) with a
    /// subscriber on the topic now, alive ones only.
    pub fn subscriber_roles(&self) -> Vec<String> {
        let mut ids = Vec::new();
        self.service.dynamic_config().list_subscribers(|details| {
            ids.push(details.node_id);
            CallbackProgression::Continue
        });
        crate::port_owners(&ids)
            .into_iter()
            .filter(|owner| owner.alive)
            .map(|owner| owner.role)
            .collect()
    }

    /// The header the next message will carry (stamped now).
    pub fn next_header(&self) -> Header {
        Header {
            version: WIRE_VERSION,
            sequence: self.next_sequence,
            publisher_id: self.publisher_id,
            stamp_ns: monotonic_ns(),
        }
    }

    /// Sends `message` (whose header should come from [`Sender::next_header`])
    /// and wakes the subscribers.
    pub fn send(&mut self, message: &M) -> Result<Header, TransportError> {
        let header = *message.header();
        let bytes =
            wire::encode_into(message, &mut self.buffer).map_err(|e| TransportError::Encode {
                service: self.topic.to_owned(),
                reason: e.to_string(),
            })?;
        let sample = self
            .publisher
            .loan_slice_uninit(bytes.len())
            .map_err(|e| TransportError::ipc("loan", self.topic, e))?;
        let sample = sample.write_from_slice(bytes);
        sample
            .send()
            .map_err(|e| TransportError::ipc("send", self.topic, e))?;
        self.notifier
            .notify()
            .map_err(|e| TransportError::ipc("notify", self.topic, e))?;
        self.next_sequence = header.sequence + 1;
        Ok(header)
    }

    /// Sends raw bytes as a message of this topic (for fault-injection tests).
    pub fn send_raw(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
        let sample = self
            .publisher
            .loan_slice_uninit(bytes.len())
            .map_err(|e| TransportError::ipc("loan", self.topic, e))?;
        sample
            .write_from_slice(bytes)
            .send()
            .map_err(|e| TransportError::ipc("send", self.topic, e))?;
        self.notifier
            .notify()
            .map_err(|e| TransportError::ipc("notify", self.topic, e))?;
        Ok(())
    }
}

/// The processes whose nodes hold publishers of `service`.
fn publisher_holders(service: &crate::receiver::TopicService) -> Vec<crate::PortOwner> {
    let mut ids = Vec::new();
    service.dynamic_config().list_publishers(|details| {
        ids.push(details.node_id);
        CallbackProgression::Continue
    });
    crate::port_owners(&ids)
}

fn describe(holders: &[crate::PortOwner]) -> String {
    if holders.is_empty() {
        return "another process".into();
    }
    holders
        .iter()
        .map(|h| {
            if h.alive {
                h.to_string()
            } else {
                format!("{h} (dead, not yet cleaned up)")
            }
        })
        .collect::<Vec<_>>()
        .join(", ")
}
