//! The link between the two hosts goes down for 2 s in the middle of the
//! seed run. The local loop on host A does not notice (it does not depend
//! on Zenoh); the monitor on host B resumes by itself and its sequence
//! accounting says exactly what it missed.

use std::process::Stdio;

use cis_tests::netns::NamespacePair;
use cis_tests::{bin_dir, Processes};

#[test]
fn a_two_second_link_cut_leaves_the_local_loop_alone() {
    let mut row = cis_tests::fault::FaultRow::new("network cut 2 s between the hosts");
    let hosts = NamespacePair::new("c", 96);
    let mut processes = Processes::new("linkcut");
    let endpoint_a = format!("tcp/{}:7447", hosts.address_a);
    let bin = bin_dir();
    let in_a = |processes: &Processes, binary: &str| processes.command_in(&hosts, &hosts.a, binary);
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
            "61",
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
        // 6 s, paced to the wall clock (lockstep alone now runs the 61
        // cycles in ~3 s, over before the link is back): the run goes on
        // well after the link returns.
        .args([
            "--lockstep",
            "--paced",
            "--run",
            "6",
            "--out",
            "trajectory.json",
        ])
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
    assert_eq!(local.len(), 61);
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
    // The monitor reconnected by itself: it saw the run's last cycle.
    assert_eq!(last_cycle, 60, "the monitor never got past the cut");
    // The cut overlapped the run (else this test tests nothing): what was
    // sent during it was either lost, or held back by TCP and delivered late
    // (Zenoh's lease is longer than the cut).
    let worst_hop_us = audit["hop_us_p99"].as_f64().unwrap_or(0.0);
    assert!(
        lost > 0 || worst_hop_us > 1e6,
        "the cut left no trace: lost {lost}, p99 hop {worst_hop_us} us"
    );
    row.behaviour = format!(
        "local loop: 61/61 cycles verified, on time; monitor reconnected by itself, received {received}, reported {lost} lost from the sequence numbers"
    );
    row.messages_lost = Some(lost);
    println!(
        "link cut 2 s: monitor received {received} of 61 cycles, {lost} reported lost; summary {}",
        summary["summary"]
    );
}
