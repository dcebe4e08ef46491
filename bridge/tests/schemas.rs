//! The JSON Schemas: the committed files are the types' schemas, every
//! message's JSON form has exactly the properties its schema names, and a
//! real bridge process serves them on its Zenoh queryable.

use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use cis_bridge::schema;
use cis_core::wire::{
    AuditRecord, CommandKind, CommandMsg, Header, PlanMsg, PlanStatus, StateMsg, TubeMsg,
    WIRE_VERSION,
};
use serde_json::Value;
use zenoh::Wait;

fn committed_dir() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../deploy/schemas"))
}

#[test]
fn committed_schemas_are_the_types_schemas() {
    let stale = schema::stale_files(&committed_dir());
    assert!(
        stale.is_empty(),
        "deploy/schemas differs from the types in {}; regenerate with `{}`",
        stale.join(", "),
        schema::REGENERATE
    );
}

fn header() -> Header {
    Header {
        version: WIRE_VERSION,
        sequence: 1,
        publisher_id: 2,
        stamp_ns: 3,
    }
}

/// One message of every topic, as its JSON form.
fn samples() -> Vec<(&'static str, Value)> {
    let scenario = cis_core::road::generate(
        &cis_core::road::RoadSpec::default(),
        &cis_core::VehicleParams::default(),
    )
    .expect("the seed road");
    let state = StateMsg {
        header: header(),
        sim_time_ns: 0,
        state: [0.0, 0.0, 0.0, 35.0, 0.5, -0.07, -0.006, 0.0],
        cycle_start: true,
        cycle: 0,
        applied_command: None,
        command_stale: false,
        clamped_commands: 0,
        command_latency_ns: Some(4),
    };
    let command = CommandMsg {
        header: header(),
        source_state_sequence: 9,
        source_state_stamp_ns: 10,
        cycle: 3,
        kind: CommandKind::Plan,
        steering_rates_rad_s: [0.1, 0.0],
        brake_request: false,
    };
    let plan = PlanMsg {
        header: header(),
        source_state_sequence: 9,
        source_state_stamp_ns: 10,
        cycle: 3,
        kind: CommandKind::Plan,
        controls_rad_s: vec![[0.1, 0.0]; 30],
        states: vec![state.state; 301],
        peak_slip_deg: 2.5,
        solve_status: PlanStatus::Converged,
        iterations: 6,
        solve_ns: 1,
        decision: cis_core::wire::DecisionRecord::cruise(),
    };
    let tube = TubeMsg {
        header: header(),
        candidates: vec![cis_core::wire::CandidateTube {
            side: cis_core::wire::CandidateSide::Outside,
            tube: scenario.tube.clone(),
        }],
        obstacle: Some(cis_core::wire::ObstacleTrack::on_host_lane(
            &scenario.spec,
            52.5,
            0.0,
            0.0,
        )),
        tube: scenario.tube,
        obstacle_present: true,
        cycle: 0,
    };
    vec![
        ("state", json(&state)),
        ("tube", json(&tube)),
        ("command", json(&command)),
        ("remote_applied", json(&command)),
        ("plan", json(&plan)),
        ("audit", json(&audit_sample())),
    ]
}

fn audit_sample() -> AuditRecord {
    AuditRecord {
        header: header(),
        cycle: 1,
        state_sequence: 2,
        kind: CommandKind::Plan,
        solve_status: PlanStatus::Converged,
        iterations: 6,
        warm_started: Some(true),
        feasible: Some(true),
        take_ns: Some(1),
        build_ns: Some(2),
        solve_ns: Some(3),
        verify_ns: Some(4),
        publish_ns: Some(5),
        cycle_ns: 6,
        state_to_take_ns: 7,
        state_to_command_ns: 8,
        deadline_ns: Some(9),
        deadline_met: true,
        dropped_stale_sequences: 0,
        rejected_messages: 0,
        command_to_apply_ns: None,
        decision: cis_core::wire::DecisionRecord::cruise(),
        planned_ahead: 0,
        model_mu_front: 0.8,
        model_mu_rear: 0.8,
        model_yaw_inertia_kg_m2: 2500.0,
        model_actuator_lag_ms: 0.0,
    }
}

fn json<T: serde::Serialize>(message: &T) -> Value {
    serde_json::to_value(message).expect("wire types serialise")
}

fn keys(value: &Value) -> Vec<String> {
    let mut keys: Vec<String> = value
        .as_object()
        .map(|m| m.keys().cloned().collect())
        .unwrap_or_default();
    keys.sort();
    keys
}

#[test]
fn every_json_form_has_exactly_its_schemas_properties() {
    for (topic, message) in samples() {
        let schema = schema::topic_schema(topic).expect("schema");
        let properties = keys(&schema["properties"]);
        assert_eq!(keys(&message), properties, "{topic}: message vs schema");
        let mut required: Vec<String> = schema["required"]
            .as_array()
            .expect("required list")
            .iter()
            .map(|v| v.as_str().expect("name").to_owned())
            .collect();
        required.sort();
        assert_eq!(required, properties, "{topic}: every property is required");
        assert_eq!(
            keys(&message["header"]),
            keys(&schema["$defs"]["Header"]["properties"]),
            "{topic}: header"
        );
    }
}

/// A free TCP port on the loopback (bound, read, released).
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free loopback port")
}

struct Killed(Child);

impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Every reply to `selector` within `limit`: (key, encoding, payload).
fn get_all(session: &zenoh::Session, selector: &str) -> Vec<(String, String, String)> {
    let replies = session
        .get(selector)
        .timeout(Duration::from_secs(2))
        .wait()
        .expect("zenoh get");
    let mut out = Vec::new();
    while let Ok(reply) = replies.recv() {
        let sample = reply.result().expect("a sample, not an error reply");
        let payload = String::from_utf8(sample.payload().to_bytes().to_vec()).expect("utf-8");
        out.push((
            sample.key_expr().to_string(),
            sample.encoding().to_string(),
            payload,
        ));
    }
    out.sort();
    out
}

#[test]
fn the_bridge_serves_every_topics_schema_on_zenoh() {
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let bridge = Command::new(env!("CARGO_BIN_EXE_bridge"))
        .args(["--vehicle-id", "veh3", "--listen", &endpoint])
        .env(
            cis_transport::services::NAMESPACE_ENV,
            format!("schema-test-{}", std::process::id()),
        )
        .env("RUST_LOG", "warn")
        .stdout(Stdio::null())
        .spawn()
        .expect("start the bridge");
    let _bridge = Killed(bridge);
    let session = cis_bridge::open_session(None, &[], std::slice::from_ref(&endpoint))
        .expect("a zenoh peer session");
    let deadline = Instant::now() + Duration::from_secs(30);
    let replies = loop {
        let replies = get_all(&session, "cis/veh3/schema/**");
        if replies.len() == cis_bridge::TOPICS.len() || Instant::now() > deadline {
            break replies;
        }
        std::thread::sleep(Duration::from_millis(200));
    };
    let served: Vec<&str> = replies.iter().map(|(k, _, _)| k.as_str()).collect();
    let mut expected: Vec<String> = cis_bridge::TOPICS
        .iter()
        .map(|t| cis_bridge::schema_key("veh3", t))
        .collect();
    expected.sort();
    assert_eq!(served, expected);
    for (key, encoding, payload) in &replies {
        let topic = key.rsplit('/').next().expect("topic");
        let committed = std::fs::read_to_string(committed_dir().join(schema::file_name(topic)))
            .expect("committed schema");
        assert_eq!(payload, &committed, "{key}");
        assert_eq!(encoding, "application/json", "{key}");
    }
    // One topic asked for, one answer; another vehicle's, none.
    assert_eq!(get_all(&session, "cis/veh3/schema/plan").len(), 1);
    assert!(get_all(&session, "cis/veh4/schema/**").is_empty());
    session.close().wait().expect("close");
}
