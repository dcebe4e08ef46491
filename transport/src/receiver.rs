//! Subscribing to one topic: an event listener to attach to a WaitSet, and
//! a drain that decodes, validates and orders what arrived.

use std::cell::{Cell, RefCell};
use std::marker::PhantomData;

use cis_core::wire::{self, SequenceGate, WireMessage};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::builder::event::{EventCreateError, EventOpenError, EventOpenOrCreateError};
use iceoryx2::service::builder::publish_subscribe::{
    PublishSubscribeCreateError, PublishSubscribeOpenError, PublishSubscribeOpenOrCreateError,
};
use iceoryx2::service::port_factory::{event, publish_subscribe};

use crate::recovery;
use crate::services;
use crate::TransportError;

/// A topic's publish-subscribe service.
pub(crate) type TopicService = publish_subscribe::PortFactory<ipc::Service, [u8], ()>;

pub(crate) fn open_topic(
    node: &Node<ipc::Service>,
    topic: &'static str,
) -> Result<TopicService, TransportError> {
    let full_name = services::service_name(topic);
    let name: ServiceName = full_name
        .as_str()
        .try_into()
        .map_err(|e| TransportError::ipc("service name", topic, e))?;
    let open = || {
        node.service_builder(&name)
            .publish_subscribe::<[u8]>()
            // A slow subscriber loses the oldest samples; a publisher never blocks.
            .enable_safe_overflow(true)
            .history_size(0)
            .subscriber_max_buffer_size(services::queue_depth(topic))
            .subscriber_max_borrowed_samples(2)
            .max_publishers(services::MAX_PUBLISHERS)
            .max_subscribers(services::MAX_SUBSCRIBERS)
            .max_nodes(services::MAX_NODES)
            .open_or_create()
    };
    // The ways 0.10 reports a service whose creator died half-way, depending
    // on where it died and on timing.
    let hangs = |e: &PublishSubscribeOpenOrCreateError| {
        use PublishSubscribeCreateError as C;
        use PublishSubscribeOpenError as O;
        use PublishSubscribeOpenOrCreateError as E;
        matches!(
            e,
            E::SystemInFlux
                | E::PublishSubscribeOpenError(
                    O::HangsInCreation
                        | O::DoesNotExist
                        | O::ServiceInCorruptedState
                        | O::IsMarkedForDestruction
                )
                | E::PublishSubscribeCreateError(
                    C::HangsInCreation
                        | C::AlreadyExists
                        | C::IsBeingCreatedByAnotherInstance
                        | C::ServiceInCorruptedState
                )
        )
    };
    with_recovery(
        node,
        topic,
        &name,
        MessagingPattern::PublishSubscribe,
        open,
        hangs,
    )
    .map_err(|e| TransportError::ipc("service open", topic, e))
}

pub(crate) fn open_event(
    node: &Node<ipc::Service>,
    topic: &str,
) -> Result<event::PortFactory<ipc::Service>, TransportError> {
    let event_name = services::event_name(topic);
    let name: ServiceName = event_name
        .as_str()
        .try_into()
        .map_err(|e| TransportError::ipc("service name", topic, e))?;
    let open = || {
        node.service_builder(&name)
            .event()
            .max_notifiers(services::MAX_PUBLISHERS)
            .max_listeners(services::MAX_SUBSCRIBERS)
            .max_nodes(services::MAX_NODES)
            .open_or_create()
    };
    let hangs = |e: &EventOpenOrCreateError| {
        use EventCreateError as C;
        use EventOpenError as O;
        use EventOpenOrCreateError as E;
        matches!(
            e,
            E::SystemInFlux
                | E::EventOpenError(
                    O::HangsInCreation
                        | O::DoesNotExist
                        | O::ServiceInCorruptedState
                        | O::IsMarkedForDestruction
                )
                | E::EventCreateError(
                    C::AlreadyExists
                        | C::IsBeingCreatedByAnotherInstance
                        | C::ServiceInCorruptedState
                )
        )
    };
    with_recovery(node, topic, &name, MessagingPattern::Event, open, hangs)
        .map_err(|e| TransportError::ipc("event service open", topic, e))
}

/// Runs `open`; if it fails as a service does whose creator died while
/// creating it (see [`crate::recovery`]), removes the orphan if there is one
/// and opens once more.
fn with_recovery<T, E: std::fmt::Debug>(
    node: &Node<ipc::Service>,
    topic: &str,
    name: &ServiceName,
    pattern: MessagingPattern,
    open: impl Fn() -> Result<T, E>,
    hangs: impl Fn(&E) -> bool,
) -> Result<T, E> {
    match open() {
        Err(e) if hangs(&e) => {
            match recovery::remove_orphaned_creation(node, topic, name, pattern) {
                Ok(found) => tracing::warn!(
                    service = name.as_str(),
                    first_error = ?e,
                    ?found,
                    "service open failed as if its creator had died; opening again"
                ),
                Err(error) => {
                    tracing::warn!(%error, "could not check the service for a dead creator");
                    return Err(e);
                }
            }
            open()
        }
        result => result,
    }
}

/// What a drain found besides valid messages.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ReceiveCounters {
    pub received: u64,
    /// Undecodable, wrong-version or non-finite messages (each logged).
    pub rejected: u64,
    /// Repeated or backwards sequence numbers.
    pub out_of_order: u64,
    /// Sequence numbers skipped (lost messages).
    pub gaps: u64,
}

/// Receives `M` from one topic.
pub struct Receiver<M> {
    topic: &'static str,
    service: TopicService,
    subscriber: Subscriber<ipc::Service, [u8], ()>,
    listener: Listener<ipc::Service>,
    // Interior mutability: a WaitSet guard borrows the listener while the
    // callback drains, so draining takes `&self`.
    gate: RefCell<SequenceGate>,
    rejected: Cell<u64>,
    received: Cell<u64>,
    _message: PhantomData<M>,
}

impl<M: WireMessage> Receiver<M> {
    pub fn new(node: &Node<ipc::Service>, topic: &'static str) -> Result<Self, TransportError> {
        let service = open_topic(node, topic)?;
        let subscriber = service
            .subscriber_builder()
            .create()
            .map_err(|e| TransportError::ipc("subscriber creation", topic, e))?;
        let listener = open_event(node, topic)?
            .listener_builder()
            .create()
            .map_err(|e| TransportError::ipc("listener creation", topic, e))?;
        Ok(Self {
            topic,
            service,
            subscriber,
            listener,
            gate: RefCell::new(SequenceGate::default()),
            rejected: Cell::new(0),
            received: Cell::new(0),
            _message: PhantomData,
        })
    }

    /// Publishers connected to the topic now (a dead process's stays
    /// until dead-node cleanup removes it).
    pub fn publishers(&self) -> usize {
        self.service.dynamic_config().number_of_publishers()
    }

    /// The listener to attach to a WaitSet (`attach_notification`).
    pub fn listener(&self) -> &Listener<ipc::Service> {
        &self.listener
    }

    /// Consumes the pending wake-ups and hands every valid, in-order message
    /// to `handle`, oldest first. Invalid ones are logged and counted.
    pub fn drain(&self, mut handle: impl FnMut(M)) -> Result<(), TransportError> {
        self.listener
            .try_wait(|_| {})
            .map_err(|e| TransportError::ipc("listener wait", self.topic, e))?;
        loop {
            let sample = match self.subscriber.receive() {
                Ok(Some(sample)) => sample,
                Ok(None) => return Ok(()),
                Err(e) => return Err(TransportError::ipc("receive", self.topic, e)),
            };
            match wire::decode::<M>(sample.payload()) {
                Ok(message) => {
                    let accepted = self.gate.borrow_mut().accept(message.header());
                    if accepted {
                        self.received.set(self.received.get() + 1);
                        handle(message);
                    } else {
                        tracing::warn!(
                            topic = self.topic,
                            sequence = message.header().sequence,
                            "dropped a repeated or backwards sequence number"
                        );
                    }
                }
                Err(error) => {
                    self.rejected.set(self.rejected.get() + 1);
                    tracing::warn!(topic = self.topic, %error, "rejected a message");
                }
            }
        }
    }

    /// Drains and keeps only the newest valid message.
    pub fn latest(&self) -> Result<Option<M>, TransportError> {
        let mut newest = None;
        self.drain(|m| newest = Some(m))?;
        Ok(newest)
    }

    pub fn counters(&self) -> ReceiveCounters {
        let gate = self.gate.borrow();
        ReceiveCounters {
            received: self.received.get(),
            rejected: self.rejected.get(),
            out_of_order: gate.dropped,
            gaps: gate.gaps,
        }
    }
}
