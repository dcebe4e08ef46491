//! `bridge`: carries the local iceoryx2 topics to Zenoh for remote
//! subscribers (dashboards, loggers, a second computer), event-woken, one
//! sample per message with the source header in the attachment. The remote
//! -> local direction is off unless enabled per topic, and its messages are
//! validated like any other input.

mod reverse;

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::anyhow;
use cis_bridge::{
    attachment, check_vehicle_id, json_key, key, open_session, postcard_encoding, ZenohError,
};
use cis_cli::exit::{Classify, Failure};
use cis_core::wire::{self, AuditRecord, CommandMsg, PlanMsg, StateMsg, TubeMsg, WireMessage};
use cis_transport::{services, Receiver, TransportError};
use clap::Parser;
use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::*;
use zenoh::bytes::Encoding;
use zenoh::qos::CongestionControl;
use zenoh::Wait;

/// Bridge the CIS topics between iceoryx2 on this host and Zenoh.
#[derive(Parser)]
#[command(name = "bridge", version)]
struct Args {
    /// Vehicle id: the second chunk of every key (`cis/<id>/...`).
    #[arg(long, default_value = "veh1")]
    vehicle_id: String,
    /// Zenoh configuration (JSON5), e.g. deploy/zenoh/bridge.json5.
    #[arg(long, value_name = "FILE")]
    zenoh_config: Option<PathBuf>,
    /// Listen on this Zenoh endpoint (overrides the config), e.g. tcp/10.0.0.1:7447.
    #[arg(long, value_name = "ENDPOINT")]
    listen: Vec<String>,
    /// Connect to this Zenoh endpoint (overrides the config), e.g. a router's
    /// tcp/10.0.0.5:7447 with deploy/zenoh/bridge-router.json5.
    #[arg(long, value_name = "ENDPOINT")]
    connect: Vec<String>,
    /// Also publish every message as JSON under cis/<id>/json/<topic>.
    #[arg(long)]
    json_mirror: bool,
    /// Accept this topic from remote peers into the local iceoryx2 service
    /// (repeatable; off by default). `command` must be named explicitly.
    #[arg(long, value_name = "TOPIC", value_parser = ["state", "tube", "command", "plan", "audit"])]
    allow_remote: Vec<String>,
}

fn main() -> ExitCode {
    // Before any iceoryx2 resource: a signal during start-up must not kill
    // by default and leave half-made services behind.
    if cis_transport::install_signal_handlers() {
        return ExitCode::SUCCESS;
    }
    cis_cli::logging::init(cis_cli::logging::PROCESS_DEFAULT);
    let args = Args::parse();
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(failure) => failure.report("bridge"),
    }
}

/// A topic already published refuses the start asked for; any other
/// transport failure is the run's.
fn transport_failure(error: TransportError) -> Failure {
    match error {
        TransportError::TopicTaken { .. } => Failure::input(error),
        _ => Failure::runtime(error),
    }
}

/// Why a lane could not be made.
#[derive(Debug, thiserror::Error)]
enum LaneError {
    #[error(transparent)]
    Transport(#[from] TransportError),
    #[error(transparent)]
    Zenoh(#[from] ZenohError),
}

fn lane_failure(error: LaneError) -> Failure {
    match error {
        LaneError::Transport(e) => transport_failure(e),
        LaneError::Zenoh(e) => e.into(),
    }
}

/// One local topic forwarded to Zenoh.
trait Lane {
    fn listener(&self) -> &Listener<ipc::Service>;
    fn pump(&self) -> Result<(), TransportError>;
}

struct TopicLane<M> {
    topic: &'static str,
    receiver: Receiver<M>,
    postcard: zenoh::pubsub::Publisher<'static>,
    json: Option<zenoh::pubsub::Publisher<'static>>,
    /// Messages the bridge itself injected from remote: not sent back.
    skip_publisher: u32,
}

impl<M: WireMessage + serde::Serialize> Lane for TopicLane<M> {
    fn listener(&self) -> &Listener<ipc::Service> {
        self.receiver.listener()
    }

    fn pump(&self) -> Result<(), TransportError> {
        let mut failure = None;
        self.receiver.drain(|message| {
            let header = *message.header();
            if header.publisher_id == self.skip_publisher {
                return;
            }
            let attached = attachment::encode(&header);
            if let Err(e) = self
                .postcard
                .put(wire::encode(&message))
                .attachment(attached.clone())
                .wait()
            {
                failure = Some(format!("zenoh put on {}: {e}", self.topic));
            }
            if let Some(json) = &self.json {
                match serde_json::to_vec(&message) {
                    Ok(bytes) => {
                        if let Err(e) = json.put(bytes).attachment(attached).wait() {
                            failure = Some(format!(
                                "zenoh put on the JSON mirror of {}: {e}",
                                self.topic
                            ));
                        }
                    }
                    Err(e) => tracing::warn!(topic = self.topic, %e, "cannot encode JSON"),
                }
            }
        })?;
        match failure {
            Some(message) => {
                // A lost remote link must not stop the local loop: log and go on.
                tracing::warn!("{message}");
                Ok(())
            }
            None => Ok(()),
        }
    }
}

fn lane<M: WireMessage + serde::Serialize + 'static>(
    node: &Node<ipc::Service>,
    session: &zenoh::Session,
    args: &Args,
    topic: &'static str,
    service: &'static str,
    skip_publisher: u32,
) -> Result<Box<dyn Lane>, LaneError> {
    let receiver: Receiver<M> = Receiver::new(node, service)?;
    // The 10 Hz topics (plan, audit, command, tube) wait for a slow
    // subscriber rather than drop; the 100 Hz state may drop under
    // congestion, which the sequence numbers then report.
    let congestion = if topic == "state" {
        CongestionControl::Drop
    } else {
        CongestionControl::Block
    };
    let postcard = session
        .declare_publisher(key(&args.vehicle_id, topic))
        .encoding(postcard_encoding(topic))
        .congestion_control(congestion)
        .wait()
        .map_err(|e| ZenohError::new(format!("zenoh publisher for {topic}"), e))?;
    let json = if args.json_mirror {
        Some(
            session
                .declare_publisher(json_key(&args.vehicle_id, topic))
                .encoding(Encoding::APPLICATION_JSON)
                .congestion_control(congestion)
                .wait()
                .map_err(|e| ZenohError::new(format!("zenoh JSON publisher for {topic}"), e))?,
        )
    } else {
        None
    };
    Ok(Box::new(TopicLane {
        topic,
        receiver,
        postcard,
        json,
        skip_publisher,
    }))
}

fn run(args: &Args) -> Result<(), Failure> {
    check_vehicle_id(&args.vehicle_id)?;
    let session = open_session(args.zenoh_config.as_deref(), &args.listen, &args.connect)?;
    let reverse_publisher = std::process::id() | 0x8000_0000;
    let _reverse = reverse::start(
        &session,
        &args.vehicle_id,
        &args.allow_remote,
        reverse_publisher,
    )?;

    let _schemas = cis_bridge::schema::serve(&session, &args.vehicle_id)?;

    let node = cis_transport::create_node("bridge").map_err(transport_failure)?;
    let lanes: Vec<Box<dyn Lane>> = vec![
        lane::<StateMsg>(
            &node,
            &session,
            args,
            "state",
            services::STATE,
            reverse_publisher,
        )
        .map_err(lane_failure)?,
        lane::<TubeMsg>(
            &node,
            &session,
            args,
            "tube",
            services::TUBE,
            reverse_publisher,
        )
        .map_err(lane_failure)?,
        lane::<CommandMsg>(
            &node,
            &session,
            args,
            "command",
            services::COMMAND,
            reverse_publisher,
        )
        .map_err(lane_failure)?,
        lane::<PlanMsg>(
            &node,
            &session,
            args,
            "plan",
            services::PLAN,
            reverse_publisher,
        )
        .map_err(lane_failure)?,
        lane::<AuditRecord>(
            &node,
            &session,
            args,
            "audit",
            services::AUDIT,
            reverse_publisher,
        )
        .map_err(lane_failure)?,
        // What a remote command did: the sim's echo of each one it applied.
        lane::<CommandMsg>(
            &node,
            &session,
            args,
            "remote_applied",
            services::REMOTE_APPLIED,
            reverse_publisher,
        )
        .map_err(lane_failure)?,
    ];
    let waitset = WaitSetBuilder::new()
        .create::<ipc::Service>()
        .map_err(|e| anyhow!("waitset: {e:?}"))
        .runtime()?;
    let guards = lanes
        .iter()
        .map(|l| {
            waitset
                .attach_notification(l.listener())
                .map_err(|e| anyhow!("waitset attach: {e:?}"))
        })
        .collect::<Result<Vec<_>, _>>()
        .runtime()?;
    let _recheck_guard = cis_transport::attach_termination_recheck(&waitset)
        .map_err(|e| anyhow!("{e}"))
        .runtime()?;
    tracing::info!(vehicle = %args.vehicle_id, json_mirror = args.json_mirror, allow_remote = ?args.allow_remote, zid = %session.zid(), "bridge forwards cis/* to zenoh");
    let mut failure = None;
    let result = waitset.wait_and_process(|id| {
        for (lane, guard) in lanes.iter().zip(&guards) {
            if id.has_event_from(guard) {
                if let Err(e) = lane.pump() {
                    failure = Some(e);
                    return CallbackProgression::Stop;
                }
            }
        }
        CallbackProgression::Continue
    });
    if let Some(error) = failure {
        return Err(Failure::runtime(error));
    }
    let outcome = result.map_err(|e| anyhow!("waitset: {e:?}")).runtime()?;
    tracing::info!(?outcome, "bridge stops");
    drop(guards);
    drop(lanes);
    session
        .close()
        .wait()
        .map_err(|e| ZenohError::new("zenoh close", e).into())
}
