//! The live view (`cis-monitor --foxglove-ws`) against a real run: the seed
//! scenario in lockstep with the obstacle appearing late, a bridge, and a
//! Python client that speaks the Foxglove WebSocket protocol
//! (`deploy/python/foxglove_live.py`, websockets from the pinned
//! `deploy/python/requirements.txt`). Its tube edges must be
//! the tubes the bridge mirrored as JSON (read by a second monitor), its
//! obstacle cube at their obstacle, and its scene messages those of the
//! MCAP the same monitor records.

use std::collections::BTreeMap;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use cis_tests::{free_port, python, repo, Processes};
use serde_json::{json, Value};

/// Waits until `path` holds `text`; fails at once if `child` exits first.
fn wait_for(child: &mut std::process::Child, path: &std::path::Path, text: &str, what: &str) {
    let started = Instant::now();
    let read = || std::fs::read_to_string(path).unwrap_or_default();
    while !read().contains(text) {
        let exited = child.try_wait().expect("the client's status");
        assert!(
            exited.is_none() && started.elapsed() < Duration::from_secs(40),
            "{what} (exit {exited:?}): {}",
            read()
        );
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// The tube edges of a scene's `tube` entity, as `[[x, y], ...]` per edge.
fn scene_edges(scene: &Value) -> Option<(u64, Vec<Value>)> {
    let entity = &scene["entities"][0];
    if entity["id"] != "tube" {
        return None;
    }
    let stamp_ns = entity["timestamp"]["sec"].as_u64()? * 1_000_000_000
        + entity["timestamp"]["nsec"].as_u64()?;
    let edges = entity["lines"]
        .as_array()?
        .iter()
        .map(|line| {
            let points = line["points"].as_array().expect("points");
            Value::from(
                points
                    .iter()
                    .map(|p| json!([p["x"], p["y"]]))
                    .collect::<Vec<_>>(),
            )
        })
        .collect();
    Some((stamp_ns, edges))
}

/// What a tube's scene says of the obstacle, by the scene's stamp: the
/// rear of its cube (`None`: no cube), and whether it deletes the entity.
fn scene_obstacle(scene: &Value) -> Option<(u64, Option<[f64; 2]>, bool)> {
    let (stamp_ns, _) = scene_edges(scene)?;
    let entities = scene["entities"].as_array()?;
    let cubes: Vec<&Value> = entities
        .iter()
        .filter(|e| e["id"] == "obstacle")
        .flat_map(|e| e["cubes"].as_array().expect("cubes"))
        .collect();
    assert!(cubes.len() <= 1, "one cube at most: {scene}");
    let deleted = scene["deletions"]
        .as_array()?
        .iter()
        .any(|d| d["id"] == "obstacle" && d["type"] == 0);
    Some((
        stamp_ns,
        cubes.first().map(|c| cis_tests::cube_rear_m(c)),
        deleted,
    ))
}

#[test]
fn a_foxglove_websocket_client_sees_the_planners_tubes_live() {
    let python = python();
    let mut processes = Processes::new("foxlive");
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let vehicle = "foxveh";
    let mut bridge = processes.command("bridge");
    bridge.args([
        "--vehicle-id",
        vehicle,
        "--listen",
        &endpoint,
        "--json-mirror",
    ]);
    processes.spawn("bridge", bridge);

    let ws_address = format!("127.0.0.1:{}", free_port());
    let mut monitor = processes.command("cis-monitor");
    monitor
        .args(["--connect", &endpoint, "--vehicle-id", vehicle, "--json"])
        .args(["--foxglove-ws", &ws_address, "--record", "run.mcap"])
        // Ends (and closes the live view) once the run is over.
        .args(["--idle-timeout", "3"]);
    processes.spawn("monitor", monitor);
    // The oracle: the tubes as the bridge mirrors them, another code path.
    let mirror = processes
        .command("cis-monitor")
        .args(["--connect", &endpoint, "--vehicle-id", vehicle])
        .args(["--raw-json-mirror", "--idle-timeout", "3"])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("start the mirror monitor");

    let scene_topic = format!("/cis/{vehicle}/scene");
    let err_path = processes.dir.join("client.err");
    let mut client = Command::new(&python)
        .arg(repo().join("deploy/python/foxglove_live.py"))
        .args(["--url", &format!("ws://{ws_address}")])
        .args(["--topic", &scene_topic, "--validate"])
        .args(["--idle-timeout", "30"])
        .stdout(Stdio::piped())
        .stderr(std::fs::File::create(&err_path).expect("stderr file"))
        .spawn()
        .expect("start foxglove_live.py");
    wait_for(
        &mut client,
        &err_path,
        "subscribed",
        "the client did not subscribe",
    );
    // The Zenoh subscribers too (their sessions open in well under this).
    std::thread::sleep(Duration::from_millis(1500));

    // The obstacle appears half a second in: tubes before it and with it.
    let mut perception = processes.command("perception-stub");
    perception.args(["--obstacle-appears", "0.5"]);
    processes.spawn("perception", perception);
    let mut planner = processes.command("planner");
    planner.args(["--lockstep", "--audit", "audit.jsonl"]);
    processes.spawn("planner", planner);
    let sim = processes
        .command("vehicle-sim")
        .args(["--lockstep", "--run", "3.5", "--out", "trajectory.json"])
        .output()
        .expect("run vehicle-sim");
    assert_eq!(sim.status.code(), Some(0), "vehicle-sim");
    let client = client.wait_with_output().expect("the client finished");
    let mirror = mirror
        .wait_with_output()
        .expect("the mirror monitor finished");
    // The monitor stops by itself (idle); stop() only reaps it.
    let monitor_log = processes.dir.join("monitor.log");
    let started = Instant::now();
    while processes.running("monitor") && started.elapsed() < Duration::from_secs(20) {
        std::thread::sleep(Duration::from_millis(100));
    }
    let monitor_stopped = !processes.running("monitor");
    processes.stop();
    assert!(monitor_stopped, "cis-monitor did not stop when idle");
    let stderr = std::fs::read_to_string(&err_path).unwrap_or_default();
    assert!(
        client.status.success(),
        "foxglove_live.py exited {:?}: {stderr}\nmonitor: {}",
        client.status,
        std::fs::read_to_string(&monitor_log).unwrap_or_default()
    );

    let lines: Vec<Value> = String::from_utf8_lossy(&client.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{e}: {l}")))
        .collect();
    let info = &lines[0]["serverInfo"];
    assert_eq!(info["op"], "serverInfo", "{info}");
    assert_eq!(info["name"], format!("cis-monitor {vehicle}"));

    // Every channel of the recording, JSON with its committed schema.
    let advertised = lines[1]["advertise"].as_array().expect("advertise");
    let mut advertised_topics: Vec<&str> = advertised
        .iter()
        .map(|c| c["topic"].as_str().expect("topic"))
        .collect();
    advertised_topics.sort();
    let mut expected: Vec<String> = [
        "state",
        "tube",
        "command",
        "plan",
        "audit",
        "remote_applied",
        "slip",
        "scene",
        "tf",
    ]
    .iter()
    .map(|c| format!("/cis/{vehicle}/{c}"))
    .collect();
    expected.sort();
    assert_eq!(advertised_topics, expected);
    for channel in advertised {
        let name = channel["topic"]
            .as_str()
            .unwrap()
            .rsplit('/')
            .next()
            .unwrap();
        assert_eq!(channel["encoding"], "json", "{name}");
        assert_eq!(channel["schemaEncoding"], "jsonschema", "{name}");
        let committed =
            std::fs::read_to_string(repo().join(format!("deploy/schemas/{name}.schema.json")))
                .expect("a committed schema");
        assert_eq!(channel["schema"], committed, "{name}");
        let schema_name = match name {
            "scene" => "foxglove.SceneUpdate".to_owned(),
            "tf" => "foxglove.FrameTransform".to_owned(),
            _ => format!("cis.{name}"),
        };
        assert_eq!(channel["schemaName"], schema_name);
    }

    // The live scene, and its tubes by stamp.
    let live_scenes: Vec<(u64, &Value)> = lines[2..]
        .iter()
        .filter(|l| l["topic"] == scene_topic.as_str())
        .map(|l| (l["log_time_ns"].as_u64().expect("log time"), &l["message"]))
        .collect();
    let live_tubes: BTreeMap<u64, Vec<Value>> = live_scenes
        .iter()
        .filter_map(|(_, s)| scene_edges(s))
        .collect();

    // The tubes the bridge mirrored (what the planner got from perception).
    let mirrored: BTreeMap<u64, Value> = String::from_utf8_lossy(&mirror.stdout)
        .lines()
        .filter_map(|line| {
            let mut fields = line.splitn(3, '\t');
            let key = fields.next()?;
            let payload = fields.nth(1)?;
            if !key.ends_with("/json/tube") {
                return None;
            }
            let tube: Value = serde_json::from_str(payload).expect("a JSON tube");
            let stamp_ns = tube["header"]["stamp_ns"].as_u64().expect("stamp");
            Some((stamp_ns, tube))
        })
        .collect();
    let mirrored_tubes: BTreeMap<u64, Vec<Value>> = mirrored
        .iter()
        .map(|(stamp_ns, tube)| {
            let edges = vec![tube["tube"]["left"].clone(), tube["tube"]["right"].clone()];
            (*stamp_ns, edges)
        })
        .collect();
    assert!(
        !mirrored_tubes.is_empty(),
        "the mirror monitor saw no tube: is the run right?"
    );
    assert_eq!(
        live_tubes.keys().collect::<Vec<_>>(),
        mirrored_tubes.keys().collect::<Vec<_>>(),
        "one live tube per mirrored tube, by stamp"
    );
    for (stamp_ns, edges) in &mirrored_tubes {
        assert_eq!(
            &live_tubes[stamp_ns], edges,
            "the live tube's edges at stamp {stamp_ns} are the mirrored tube's"
        );
    }

    // The obstacle's cube: none (and the entity deleted) before it appears,
    // then at the mirrored track, which is where the seed road puts it: its
    // rear 55 m along the host lane's centre ahead of where the car,
    // cruising 35 m/s, is at 0.5 s (perception's default distance).
    let live_obstacles: BTreeMap<u64, (Option<[f64; 2]>, bool)> = live_scenes
        .iter()
        .filter_map(|(_, s)| scene_obstacle(s))
        .map(|(stamp_ns, rear, deleted)| (stamp_ns, (rear, deleted)))
        .collect();
    let on_road = cis_core::road::RoadSpec::default().point(55.0 + 35.0 * 0.5, 0.0);
    let (mut without, mut with) = (0, 0);
    for (stamp_ns, tube) in &mirrored {
        let (rear, deleted) = live_obstacles[stamp_ns];
        let track = &tube["obstacle"];
        if track.is_null() {
            assert!(rear.is_none() && deleted, "at {stamp_ns}: {rear:?}");
            without += 1;
            continue;
        }
        let tracked = [&track["x_m"], &track["y_m"]].map(|v| v.as_f64().expect("a position"));
        let rear = rear.unwrap_or_else(|| panic!("no cube at {stamp_ns}: {track}"));
        assert!(!deleted, "at {stamp_ns}");
        for i in 0..2 {
            assert!(
                (rear[i] - tracked[i]).abs() < 1e-9 && (tracked[i] - on_road[i]).abs() < 1e-9,
                "at {stamp_ns}: cube's rear {rear:?}, tracked {tracked:?}, on the road {on_road:?}"
            );
        }
        with += 1;
    }
    assert!(
        without > 0 && with > 0,
        "tubes before the obstacle ({without}) and with it ({with})"
    );

    // Live and recorded: the same scene messages with the same log times.
    let bytes = std::fs::read(processes.dir.join("run.mcap")).expect("the monitor wrote run.mcap");
    let recorded_scenes: Vec<(u64, Value)> = mcap::MessageStream::new(&bytes)
        .expect("a valid MCAP file")
        .map(|m| m.expect("a valid MCAP message"))
        .filter(|m| m.channel.topic == scene_topic)
        .map(|m| {
            let value = serde_json::from_slice(&m.data).expect("a JSON scene");
            (m.log_time, value)
        })
        .collect();
    assert!(
        live_scenes.len() > mirrored_tubes.len(),
        "plans and the path are drawn too"
    );
    assert_eq!(live_scenes.len(), recorded_scenes.len());
    for ((live_ns, live), (recorded_ns, recorded)) in live_scenes.iter().zip(&recorded_scenes) {
        assert_eq!(live_ns, recorded_ns);
        assert_eq!(*live, recorded);
    }
    eprintln!(
        "live view: {} scene messages, {} tubes; {}",
        live_scenes.len(),
        live_tubes.len(),
        lines.last().unwrap()
    );
}

/// A bad `--foxglove-ws` is refused before anything starts: exit 2, the
/// flag and the value named, and the file to record into left as it was.
#[test]
fn a_bad_foxglove_ws_address_is_refused_naming_it_before_anything_starts() {
    let processes = Processes::new("foxbad");
    let run = |address: &str| {
        let output = processes
            .command("cis-monitor")
            .args(["--connect", "tcp/127.0.0.1:9", "--record", "keep.mcap"])
            .args(["--foxglove-ws", address])
            .output()
            .expect("run cis-monitor");
        (
            output.status.code(),
            String::from_utf8_lossy(&output.stderr).into_owned(),
        )
    };
    let keep = processes.dir.join("keep.mcap");
    std::fs::write(&keep, b"an earlier recording").unwrap();

    let (code, stderr) = run("localhost-8765");
    assert_eq!(code, Some(2), "{stderr}");
    assert!(
        stderr.contains("--foxglove-ws") && stderr.contains("localhost-8765"),
        "{stderr}"
    );

    let taken = std::net::TcpListener::bind("127.0.0.1:0").expect("a loopback port");
    let address = taken.local_addr().unwrap().to_string();
    let (code, stderr) = run(&address);
    assert_eq!(code, Some(2), "{stderr}");
    assert!(
        stderr.contains(&format!("--foxglove-ws {address}")) && stderr.contains("listen"),
        "{stderr}"
    );
    assert_eq!(std::fs::read(&keep).unwrap(), b"an earlier recording");
}
