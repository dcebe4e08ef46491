//! The link between the two hosts goes down for 2 s in the middle of the
//! seed run. The local loop on host A does not notice (it does not depend
//! on Zenoh); the monitor on host B resumes by itself and its sequence
//! accounting says exactly what it missed.

use std::process::Stdio;

use cis_tests::netns::NamespacePair;
use cis_tests::{bin_dir, Processes};

#[test]
fn a_two_second_link_cut_leaves_the_local_loop_alone() {
    let hosts = NamespacePair::new("c", 96);
    let mut processes = Processes::new("linkcut");
    let endpoint_a = format!("tcp/{}:7447", hosts.address_a);
    let bin = bin_dir();
    let in_a = |processes: &Processes, binary: &str| {
        let mut command = hosts.command_in(&hosts.a, &bin.join(binary));
        command
            .env("CIS_IPC_NAMESPACE", &processes.namespace)
            .env("RUST_LOG", "warn")
            .current_dir(&processes.dir);
        command
    };
    let mut bridge = in_a(&processes, "bridge");
    bridge.args(["--vehicle-id", "veh6", "--listen", &endpoint_a]);
    processes.spawn("bridge", bridge);
    let monitor = hosts
        .command_in(&hosts.b, &bin.join("cis-monitor"))
        .args([
            "--connect",
            &endpoint_a,
            "--vehicle-id",
            "veh6",
            "--json",
            "--cycles",
            "31",
            "--idle-timeout",
            "8",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("start cis-monitor");
    std::thread::sleep(std::time::Duration::from_millis(1500));
    processes.spawn("perception", in_a(&processes, "perception-stub"));
    let mut planner = in_a(&processes, "planner");
    planner.args(["--lockstep", "--audit", "audit.jsonl"]);
    processes.spawn("planner", planner);
    let sim = in_a(&processes, "vehicle-sim")
        .args(["--lockstep", "--run", "3", "--out", "trajectory.json"])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();

    std::thread::sleep(std::time::Duration::from_millis(1000));
    hosts.set_link(false).unwrap();
    std::thread::sleep(std::time::Duration::from_secs(2));
    hosts.set_link(true).unwrap();

    let sim = sim.wait_with_output().unwrap();
    let monitor = monitor.wait_with_output().unwrap();
    processes.stop();

    // Host A: the run is unaffected: every cycle planned and verified, on time.
    assert_eq!(
        sim.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&sim.stdout)
    );
    let local: Vec<serde_json::Value> = processes
        .read("audit.jsonl")
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(local.len(), 31);
    assert!(local
        .iter()
        .all(|l| l["kind"] == "plan" && l["deadline_met"] == true));

    // Host B: what arrived, and what the sequence numbers say is missing, add up.
    let text = String::from_utf8_lossy(&monitor.stdout);
    let lines: Vec<serde_json::Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let (summary, cycles) = lines.split_last().expect("monitor summary");
    let audit = &summary["summary"]["keys"]["audit"];
    let received = audit["received"].as_u64().unwrap();
    let lost = audit["lost"].as_u64().unwrap();
    assert_eq!(received as usize, cycles.len());
    let last_cycle = cycles
        .last()
        .map(|c| c["cycle"].as_u64().unwrap())
        .unwrap_or(0);
    assert_eq!(
        received + lost,
        last_cycle + 1,
        "received {received} + lost {lost} covers cycles 0..={last_cycle}"
    );
    assert_eq!(audit["reordered"], 0);
    assert!(received > 0);
    assert!(
        lost > 0,
        "the cut overlapped the run (else this test tests nothing)"
    );
    println!(
        "link cut 2 s: monitor received {received} of 31 cycles, {lost} reported lost; summary {}",
        summary["summary"]
    );
}
