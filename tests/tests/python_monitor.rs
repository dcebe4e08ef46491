//! The Python example (`deploy/python/monitor.py`, eclipse-zenoh from the
//! pinned `deploy/python/requirements.txt`) against a real run: the seed
//! scenario in lockstep with a bridge mirroring JSON on the loopback. The
//! script fetches the schemas from the bridge's queryable, checks every
//! message against them, and must print all 31 cycles as the planner's
//! audit file has them, with nothing lost.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use cis_tests::{free_port, python, repo, Processes};

#[test]
fn python_monitor_prints_every_cycle_of_a_real_run_and_every_message_fits_its_schema() {
    let python = python();
    let mut processes = Processes::new("pymonitor");
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let mut bridge = processes.command("bridge");
    bridge.args([
        "--vehicle-id",
        "pyveh",
        "--listen",
        &endpoint,
        "--json-mirror",
    ]);
    processes.spawn("bridge", bridge);
    let err_path = processes.dir.join("monitor.err");
    let monitor = Command::new(&python)
        .arg(repo().join("deploy/python/monitor.py"))
        .args(["--connect", &endpoint, "--vehicle-id", "pyveh"])
        .args(["--cycles", "31", "--json", "--validate"])
        .args(["--idle-timeout", "20"])
        .stdout(Stdio::piped())
        .stderr(std::fs::File::create(&err_path).expect("stderr file"))
        .spawn()
        .expect("start monitor.py");
    // The run starts once the script has the schemas and its subscriber.
    let started = Instant::now();
    while !std::fs::read_to_string(&err_path)
        .unwrap_or_default()
        .contains("subscribed")
    {
        assert!(
            started.elapsed() < Duration::from_secs(40),
            "monitor.py did not subscribe: {}",
            std::fs::read_to_string(&err_path).unwrap_or_default()
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    std::thread::sleep(Duration::from_millis(500));
    processes.spawn("perception", processes.command("perception-stub"));
    let mut planner = processes.command("planner");
    planner.args(["--lockstep", "--audit", "audit.jsonl"]);
    processes.spawn("planner", planner);
    let sim = processes
        .command("vehicle-sim")
        .args(["--lockstep", "--run", "3", "--out", "trajectory.json"])
        .output()
        .expect("run vehicle-sim");
    assert_eq!(sim.status.code(), Some(0), "vehicle-sim");
    let output = monitor.wait_with_output().expect("monitor.py finished");
    processes.stop();
    let stderr = std::fs::read_to_string(&err_path).unwrap_or_default();
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        output.status.success(),
        "monitor.py exited {:?}: {stderr}",
        output.status
    );

    let lines: Vec<serde_json::Value> = stdout
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{e}: {l}")))
        .collect();
    let (summary, cycles) = lines.split_last().expect("monitor.py printed nothing");
    let local = processes.audit("audit.jsonl");
    assert_eq!(cycles.len(), 31, "cycles printed: {stdout}");
    assert_eq!(local.len(), 31);
    for (printed, here) in cycles.iter().zip(&local) {
        for key in [
            "cycle",
            "kind",
            "solve_status",
            "iterations",
            "cycle_ns",
            "deadline_met",
        ] {
            assert_eq!(printed[key], here[key], "{key} of cycle {}", here["cycle"]);
        }
        assert!(
            printed["planned_peak_slip_deg"].is_f64(),
            "cycle {} has its plan",
            here["cycle"]
        );
    }
    let topics = &summary["summary"]["topics"];
    for topic in ["state", "tube", "command", "plan", "audit"] {
        let stats = &topics[topic];
        assert!(stats["received"].as_u64() > Some(0), "{topic}: {stats}");
        for count in ["lost", "reordered", "invalid"] {
            assert_eq!(stats[count], 0, "{topic} {count}: {stats}");
        }
    }
    assert_eq!(topics["audit"]["received"], 31);
    assert_eq!(topics["plan"]["received"], 31);
    eprintln!("monitor.py received: {topics}");
}
