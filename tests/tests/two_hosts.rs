//! Two hosts on one machine: the three processes and the bridge in network
//! namespace A, `cis-monitor` in namespace B, connected over the veth
//! addresses (never loopback across namespaces).

use std::process::Stdio;

use cis_tests::netns::NamespacePair;
use cis_tests::{bin_dir, Processes};

#[test]
fn monitor_on_host_b_receives_every_cycle_of_the_seed_run() {
    let hosts = NamespacePair::new("m", 91);
    let mut processes = Processes::new("twohosts");
    let endpoint_a = format!("tcp/{}:7447", hosts.address_a);
    let bin = bin_dir();
    let in_a = |processes: &Processes, binary: &str| processes.command_in(&hosts, &hosts.a, binary);
    let mut bridge = in_a(&processes, "bridge");
    bridge.args([
        "--vehicle-id",
        "veh7",
        "--listen",
        &endpoint_a,
        "--json-mirror",
    ]);
    processes.spawn("bridge", bridge);

    let monitor = hosts
        .command_in(&hosts.b, &bin.join("cis-monitor"))
        .args([
            "--connect",
            &endpoint_a,
            "--vehicle-id",
            "veh7",
            "--json",
            "--cycles",
            "31",
            "--idle-timeout",
            "20",
        ])
        .arg("--record")
        .arg(processes.dir.join("run.mcap"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start cis-monitor in namespace b");
    // Let the monitor connect before the run starts (the run must not be missed).
    std::thread::sleep(std::time::Duration::from_millis(1500));

    let perception = in_a(&processes, "perception-stub");
    processes.spawn("perception", perception);
    let mut planner = in_a(&processes, "planner");
    planner.args(["--lockstep", "--audit", "audit.jsonl"]);
    processes.spawn("planner", planner);
    let sim = in_a(&processes, "vehicle-sim")
        .args(["--lockstep", "--run", "3", "--out", "trajectory.json"])
        .output()
        .expect("run vehicle-sim in namespace a");
    assert_eq!(
        sim.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&sim.stdout)
    );

    let monitor = monitor.wait_with_output().expect("monitor finished");
    processes.stop();
    let stdout = String::from_utf8_lossy(&monitor.stdout);
    assert!(
        monitor.status.success(),
        "monitor: {}\n{}",
        stdout,
        String::from_utf8_lossy(&monitor.stderr)
    );
    let lines: Vec<serde_json::Value> = stdout
        .lines()
        .map(|l| serde_json::from_str(l).expect("JSON line"))
        .collect();
    let (summary, cycles) = lines.split_last().expect("output");
    assert_eq!(cycles.len(), 31, "one line per planning cycle");

    // In order, none lost, and equal to what the planner recorded locally.
    let local: Vec<serde_json::Value> = processes
        .read("audit.jsonl")
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(local.len(), 31);
    for (i, (remote, here)) in cycles.iter().zip(&local).enumerate() {
        assert_eq!(remote["cycle"], i as u64);
        assert_eq!(remote["cycle"], here["cycle"]);
        assert_eq!(remote["kind"], here["kind"]);
        assert_eq!(remote["solve_status"], here["solve_status"]);
        assert_eq!(remote["cycle_ns"], here["cycle_ns"]);
        assert!(
            remote["planned_peak_slip_deg"].as_f64().is_some(),
            "cycle {i} has its plan"
        );
    }
    for key in ["plan", "audit", "state"] {
        let stats = &summary["summary"]["keys"][key];
        assert_eq!(stats["lost"], 0, "{key}: {stats}");
        assert_eq!(stats["reordered"], 0, "{key}: {stats}");
        assert_eq!(stats["rejected"], 0, "{key}: {stats}");
    }
    assert_eq!(summary["summary"]["keys"]["plan"]["received"], 31);
    assert_eq!(summary["summary"]["keys"]["audit"]["received"], 31);

    // The MCAP recording: a channel per topic plus the derived slips, JSON
    // messages that parse, one plan and one audit per cycle.
    let bytes = std::fs::read(processes.dir.join("run.mcap")).expect("the monitor wrote run.mcap");
    let mut per_channel = std::collections::BTreeMap::<String, usize>::new();
    // The Foxglove scene: entities by id, and the first tube drawn against the first tube recorded.
    let mut scene_entities = std::collections::BTreeMap::<String, usize>::new();
    let (mut first_tube_left, mut first_scene_left) = (None, None);
    // The obstacle: each recorded tube's track and each scene's cube, by stamp.
    let mut tube_obstacles = std::collections::BTreeMap::<u64, serde_json::Value>::new();
    let mut scene_cubes = std::collections::BTreeMap::<u64, serde_json::Value>::new();
    for message in mcap::MessageStream::new(&bytes).expect("a valid MCAP file") {
        let message = message.expect("a valid MCAP message");
        assert_eq!(message.channel.message_encoding, "json");
        let value: serde_json::Value = serde_json::from_slice(&message.data).expect("JSON message");
        // Each channel declares its topic's committed JSON Schema.
        let topic = message.channel.topic.rsplit('/').next().unwrap();
        let schema = message.channel.schema.as_ref().expect("a channel schema");
        assert_eq!(schema.encoding, "jsonschema", "{topic}");
        let committed = std::fs::read(format!(
            "{}/../deploy/schemas/{topic}.schema.json",
            env!("CARGO_MANIFEST_DIR")
        ))
        .expect("a committed schema of the channel's topic");
        assert_eq!(*schema.data, committed, "{topic}");
        match topic {
            "scene" => assert_eq!(schema.name, "foxglove.SceneUpdate"),
            "tf" => assert_eq!(schema.name, "foxglove.FrameTransform"),
            _ => assert_eq!(schema.name, format!("cis.{topic}")),
        }
        match topic {
            "tube" => {
                if first_tube_left.is_none() {
                    first_tube_left = Some(value["tube"]["left"].clone());
                }
                let stamp_ns = value["header"]["stamp_ns"].as_u64().expect("stamp");
                tube_obstacles.insert(stamp_ns, value["obstacle"].clone());
            }
            "scene" => {
                for entity in value["entities"].as_array().expect("entities") {
                    let id = entity["id"].as_str().expect("entity id").to_owned();
                    if id == "tube" && first_scene_left.is_none() {
                        let left: Vec<serde_json::Value> = entity["lines"][0]["points"]
                            .as_array()
                            .expect("points")
                            .iter()
                            .map(|p| serde_json::json!([p["x"], p["y"]]))
                            .collect();
                        first_scene_left = Some(serde_json::Value::from(left));
                    }
                    if id == "obstacle" {
                        let stamp = &entity["timestamp"];
                        let stamp_ns = stamp["sec"].as_u64().expect("sec") * 1_000_000_000
                            + stamp["nsec"].as_u64().expect("nsec");
                        assert_eq!(entity["frame_id"], "world");
                        assert_eq!(entity["cubes"].as_array().map(Vec::len), Some(1));
                        scene_cubes.insert(stamp_ns, entity["cubes"][0].clone());
                    }
                    *scene_entities.entry(id).or_default() += 1;
                }
            }
            _ => {}
        }
        if message.channel.topic.ends_with("/slip") {
            assert!(
                value["alpha_f_deg"].is_f64() && value["x_m"].is_f64(),
                "{value}"
            );
        }
        *per_channel
            .entry(message.channel.topic.clone())
            .or_default() += 1;
    }
    assert_eq!(per_channel["/cis/veh7/plan"], 31, "{per_channel:?}");
    assert_eq!(per_channel["/cis/veh7/audit"], 31, "{per_channel:?}");
    assert_eq!(
        per_channel["/cis/veh7/slip"], per_channel["/cis/veh7/state"],
        "{per_channel:?}"
    );
    assert_eq!(
        per_channel["/cis/veh7/tf"], per_channel["/cis/veh7/state"],
        "one car transform per state: {per_channel:?}"
    );
    assert_eq!(scene_entities["planned"], 31, "{scene_entities:?}");
    assert_eq!(
        scene_entities["tube"], per_channel["/cis/veh7/tube"],
        "{scene_entities:?}"
    );
    assert!(scene_entities["actual"] >= 31, "{scene_entities:?}");
    assert!(first_tube_left.is_some());
    assert_eq!(
        first_scene_left, first_tube_left,
        "the scene's left edge is the tube's"
    );
    // The seed's obstacle is there from the start: every tube draws its
    // cube, at the tube's track, which is where the seed road puts it (its
    // rear 55 m along the host lane's centre, perception's default).
    assert_eq!(
        scene_cubes.keys().collect::<Vec<_>>(),
        tube_obstacles.keys().collect::<Vec<_>>(),
        "one obstacle cube per tube, by stamp"
    );
    let seed = cis_core::road::RoadSpec::default();
    let on_road = seed.point(55.0, 0.0);
    for (stamp_ns, track) in &tube_obstacles {
        let tracked = [&track["x_m"], &track["y_m"]].map(|v| v.as_f64().expect("a position"));
        let rear = cis_tests::cube_rear_m(&scene_cubes[stamp_ns]);
        for i in 0..2 {
            assert!(
                (rear[i] - tracked[i]).abs() < 1e-9 && (tracked[i] - on_road[i]).abs() < 1e-9,
                "at {stamp_ns}: cube's rear {rear:?}, tracked {tracked:?}, on the road {on_road:?}"
            );
        }
        assert_eq!(track["heading_rad"].as_f64(), Some(seed.heading_rad(55.0)));
    }
}

#[test]
fn json_mirror_decodes_with_a_generic_json_parser() {
    let hosts = NamespacePair::new("j", 92);
    let mut processes = Processes::new("jsonmirror");
    let endpoint_a = format!("tcp/{}:7447", hosts.address_a);
    let bin = bin_dir();
    let in_a = |processes: &Processes, binary: &str| processes.command_in(&hosts, &hosts.a, binary);
    let mut bridge = in_a(&processes, "bridge");
    bridge.args([
        "--vehicle-id",
        "veh8",
        "--listen",
        &endpoint_a,
        "--json-mirror",
    ]);
    processes.spawn("bridge", bridge);
    let monitor = hosts
        .command_in(&hosts.b, &bin.join("cis-monitor"))
        .args([
            "--connect",
            &endpoint_a,
            "--vehicle-id",
            "veh8",
            "--raw-json-mirror",
            "--idle-timeout",
            "3",
        ])
        .stdout(Stdio::piped())
        .spawn()
        .expect("start cis-monitor");
    std::thread::sleep(std::time::Duration::from_millis(1500));
    processes.spawn("perception", in_a(&processes, "perception-stub"));
    let mut planner = in_a(&processes, "planner");
    planner.args(["--lockstep", "--audit", "audit.jsonl"]);
    processes.spawn("planner", planner);
    let sim = in_a(&processes, "vehicle-sim")
        .args(["--lockstep", "--run", "0.5", "--out", "t.json"])
        .output()
        .unwrap();
    assert!(sim.status.code().is_some());
    let output = monitor.wait_with_output().unwrap();
    processes.stop();

    let text = String::from_utf8_lossy(&output.stdout);
    let mut seen = std::collections::BTreeSet::new();
    let mut mirrored_audits = Vec::new();
    for line in text.lines() {
        let mut fields = line.splitn(3, '\t');
        let (key, encoding, payload) = (
            fields.next().unwrap(),
            fields.next().unwrap(),
            fields.next().unwrap(),
        );
        assert_eq!(encoding, "application/json", "{line}");
        // serde_json::Value: a generic parser, none of the crate's types.
        let value: serde_json::Value =
            serde_json::from_str(payload).unwrap_or_else(|e| panic!("{key}: {e}: {payload}"));
        let topic = key.rsplit('/').next().unwrap().to_owned();
        assert!(value["header"]["sequence"].is_u64(), "{key}: {value}");
        match topic.as_str() {
            "state" => assert_eq!(value["state"].as_array().unwrap().len(), 8),
            "plan" => assert_eq!(value["states"].as_array().unwrap().len(), 301),
            "audit" => {
                assert!(value["cycle_ns"].is_u64());
                mirrored_audits.push(value.clone());
            }
            "tube" => assert!(value["tube"]["left"].as_array().unwrap().len() > 10),
            "command" => assert_eq!(value["steering_rates_rad_s"].as_array().unwrap().len(), 2),
            other => panic!("unexpected key {other}"),
        }
        seen.insert(topic);
    }
    assert_eq!(seen.len(), 5, "every topic mirrored: {seen:?}");
    // One type, one form: each mirrored audit is a line of the audit file.
    let local: Vec<serde_json::Value> = processes
        .read("audit.jsonl")
        .lines()
        .map(|l| serde_json::from_str(l).expect("audit line is JSON"))
        .collect();
    assert!(!mirrored_audits.is_empty());
    for audit in &mirrored_audits {
        assert!(
            local.contains(audit),
            "the mirrored audit is not a line of audit.jsonl: {audit}"
        );
    }
}
