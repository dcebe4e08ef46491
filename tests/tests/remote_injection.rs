//! A remote peer puts steering commands on the vehicle's command key. The
//! bridge's remote command lane (`--allow-remote command`) republishes them
//! on `cis/remote-command`, never on the planner's `cis/command`; the sim
//! applies them only while no local planner is alive, counts each source,
//! and echoes what it applied so that a remote monitor sees it. Under the
//! ACL config the vehicle never sees one, and the injector says its puts
//! found no subscriber.

use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

use cis_core::wire::{CommandMsg, StateMsg};
use cis_tests::netns::NamespacePair;
use cis_tests::{bin_dir, Processes};
use cis_transport::{services, Receiver};
use iceoryx2::prelude::*;

/// Starts the bridge in namespace a, listening on `endpoint`, with the
/// remote command lane; under the ACL config if `acl`.
fn start_bridge(hosts: &NamespacePair, processes: &mut Processes, endpoint: &str, acl: bool) {
    let mut bridge = processes.command_in(hosts, &hosts.a, "bridge");
    bridge.args([
        "--vehicle-id",
        "veh9",
        "--listen",
        endpoint,
        "--allow-remote",
        "command",
    ]);
    if acl {
        let template = std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../deploy/zenoh/bridge-acl.json5"
        ))
        .unwrap();
        // Used as shipped but for the test's endpoint: no interface to name.
        let config = template.replace("tcp/0.0.0.0:7447", endpoint);
        assert!(config.contains(endpoint), "the ACL template's endpoint");
        let path = processes.dir.join("bridge-acl.json5");
        std::fs::write(&path, config).unwrap();
        bridge.arg("--zenoh-config").arg(&path);
    }
    processes.spawn("bridge", bridge);
}

/// Runs cis-inject in namespace b: `count` commands, one per 100 ms.
/// Returns its summary line.
fn inject(hosts: &NamespacePair, endpoint: &str, count: u32) -> String {
    let output = hosts
        .command_in(&hosts.b, &bin_dir().join("cis-inject"))
        .args(["--connect", endpoint, "--vehicle-id", "veh9"])
        .args(["--count", &count.to_string()])
        .output()
        .expect("run cis-inject in namespace b");
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    String::from_utf8_lossy(&output.stdout).trim().to_owned()
}

/// cis-monitor in namespace b, JSON, stopping 2 s after the last sample.
fn start_monitor(hosts: &NamespacePair, endpoint: &str) -> Child {
    hosts
        .command_in(&hosts.b, &bin_dir().join("cis-monitor"))
        .args(["--connect", endpoint, "--vehicle-id", "veh9", "--json"])
        .args(["--idle-timeout", "2", "--give-up-after", "30"])
        .env("RUST_LOG", "info")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start cis-monitor in namespace b")
}

/// Waits until `monitor` logs its first sample (its subscription has
/// reached the bridge), at most `timeout`; its log is drained after.
fn wait_until_receiving(monitor: &mut Child, timeout: Duration) -> bool {
    use std::io::BufRead;
    let stderr = monitor.stderr.take().expect("the monitor's log is piped");
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in std::io::BufReader::new(stderr)
            .lines()
            .map_while(Result::ok)
        {
            if line.contains("receiving") {
                let _ = tx.send(());
            }
        }
    });
    rx.recv_timeout(timeout).is_ok()
}

/// Waits (event-woken, bounded) for the first message on `receiver`.
fn first<M: cis_core::wire::WireMessage>(receiver: &Receiver<M>, timeout: Duration) -> Option<M> {
    let waitset = WaitSetBuilder::new().create::<ipc::Service>().unwrap();
    let _guard = waitset.attach_notification(receiver.listener()).unwrap();
    let deadline = Instant::now() + timeout;
    while Instant::now() < deadline {
        if let Some(message) = receiver.latest().unwrap() {
            return Some(message);
        }
        waitset
            .wait_and_process_once_with_timeout(
                |_| CallbackProgression::Continue,
                deadline.saturating_duration_since(Instant::now()),
            )
            .unwrap();
    }
    None
}

/// The number in `text` just before `word` (`"20 commands put"`, "commands").
fn count_before(text: &str, word: &str) -> u64 {
    let words: Vec<&str> = text.split_whitespace().collect();
    words
        .windows(2)
        .find(|w| w[1].starts_with(word))
        .and_then(|w| w[0].parse().ok())
        .unwrap_or_else(|| panic!("no count before {word:?} in {text:?}"))
}

fn injected_commands_seen(acl: bool, tag: &str, subnet: u8) -> (usize, String) {
    let hosts = NamespacePair::new(tag, subnet);
    let mut processes = Processes::new(&format!("inject{tag}"));
    let _namespace = cis_tests::namespace_lock(&processes.namespace);
    let node = cis_transport::create_node("injection-test").unwrap();
    let remote: Receiver<CommandMsg> = Receiver::new(&node, services::REMOTE_COMMAND).unwrap();
    let local: Receiver<CommandMsg> = Receiver::new(&node, services::COMMAND).unwrap();

    let endpoint = format!("tcp/{}:7447", hosts.address_a);
    start_bridge(&hosts, &mut processes, &endpoint, acl);
    std::thread::sleep(Duration::from_millis(1000));
    let summary = inject(&hosts, &endpoint, 20);
    std::thread::sleep(Duration::from_millis(300));
    assert!(
        processes.running("bridge"),
        "the bridge is still up (its config was accepted)"
    );
    let mut seen = 0;
    remote
        .drain(|c| seen += usize::from(c.steering_rates_rad_s[0] == 0.5))
        .unwrap();
    let mut on_planner_topic = 0;
    local.drain(|_| on_planner_topic += 1).unwrap();
    assert_eq!(on_planner_topic, 0, "nothing remote on the planner's topic");
    processes.stop();
    (seen, summary)
}

#[test]
fn acl_keeps_remote_commands_out_of_the_vehicle() {
    let mut row = cis_tests::fault::FaultRow::new("remote command injection over Zenoh");
    let (open, open_summary) = injected_commands_seen(false, "o", 93);
    assert!(
        open > 0,
        "control: without ACL the injected commands reach the bus"
    );
    let (guarded, guarded_summary) = injected_commands_seen(true, "g", 94);
    assert_eq!(
        guarded, 0,
        "under the ACL no injected command reaches the vehicle"
    );
    let refused = count_before(&guarded_summary, "refused");
    assert_eq!(
        refused, 20,
        "the injector counts its refused puts: {guarded_summary}"
    );
    row.behaviour = format!(
        "without the ACL {open} injected commands reach cis/remote-command (control; {open_summary:?}); with it, 0, and the injector counts {refused} of 20 puts refused (no matching subscriber)"
    );
}

/// One run: the bridge, perception-stub, the planner if `planner`, and the
/// real-time sim; 10 remote commands injected while it runs. Returns the
/// sim's report, its log and the remote monitor's summary.
fn run_with_injection(
    planner: bool,
    tag: &str,
    subnet: u8,
) -> (serde_json::Value, String, serde_json::Value) {
    let hosts = NamespacePair::new(tag, subnet);
    let mut processes = Processes::new(&format!("arbitrate{tag}"));
    let _namespace = cis_tests::namespace_lock(&processes.namespace);
    let node = cis_transport::create_node("arbitration-test").unwrap();
    let states: Receiver<StateMsg> = Receiver::new(&node, services::STATE).unwrap();
    let endpoint = format!("tcp/{}:7447", hosts.address_a);
    start_bridge(&hosts, &mut processes, &endpoint, false);
    processes.spawn("perception", processes.command("perception-stub"));
    let mut roles = "perception-stub,bridge";
    if planner {
        let mut command = processes.command("planner");
        command.args(["--audit", "audit.jsonl"]);
        processes.spawn("planner", command);
        roles = "planner,perception-stub,bridge";
    }
    let mut monitor = start_monitor(&hosts, &endpoint);
    let sim = processes
        .command("vehicle-sim")
        .args([
            "--run",
            "3",
            "--out",
            "trajectory.json",
            "--wait-for",
            roles,
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start vehicle-sim");
    first(&states, Duration::from_secs(20)).expect("the sim runs");
    // Commands sent before the monitor's subscription reaches the bridge
    // are applied but never echoed to it.
    assert!(
        wait_until_receiving(&mut monitor, Duration::from_secs(20)),
        "the remote monitor receives nothing"
    );
    let summary = inject(&hosts, &endpoint, 10);
    assert_eq!(count_before(&summary, "commands"), 10, "{summary}");
    let sim = sim.wait_with_output().expect("the sim ends");
    let monitor = monitor.wait_with_output().expect("the monitor ends");
    processes.stop();
    let report: serde_json::Value =
        serde_json::from_str(&processes.read("trajectory.json")).expect("the sim's report");
    let monitor_out = String::from_utf8_lossy(&monitor.stdout);
    let monitor_summary = monitor_out
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .find(|v| v.get("summary").is_some())
        .unwrap_or_else(|| panic!("the monitor's summary: {monitor_out}"));
    let log = String::from_utf8_lossy(&sim.stderr).into_owned();
    if planner {
        assert_eq!(
            sim.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&sim.stdout)
        );
    }
    (report, log, monitor_summary["summary"].clone())
}

#[test]
fn remote_commands_steer_only_while_no_local_planner_is_alive() {
    let mut row = cis_tests::fault::FaultRow::new("remote commands against a live planner");
    let (alone, _, monitor) = run_with_injection(false, "n", 95);
    let sources = &alone["command_sources"];
    let applied = sources["remote_applied"].as_u64().unwrap();
    assert!(applied > 0, "no planner: remote commands steer ({sources})");
    assert_eq!(sources["remote_refused"], 0, "{sources}");
    assert_eq!(sources["local_applied"], 0, "{sources}");
    let echoed = monitor["keys"]["remote_applied"]["received"]
        .as_u64()
        .unwrap();
    assert_eq!(
        echoed, applied,
        "the remote monitor sees every applied remote command: {monitor}"
    );

    let (guarded, log, _) = run_with_injection(true, "p", 96);
    let sources = &guarded["command_sources"];
    let received = sources["remote_received"].as_u64().unwrap();
    assert!(
        received > 0,
        "the remote commands reached the sim: {sources}"
    );
    assert_eq!(
        sources["remote_refused"].as_u64(),
        Some(received),
        "{sources}"
    );
    assert_eq!(sources["remote_applied"], 0, "{sources}");
    assert!(
        sources["local_applied"].as_u64().unwrap() >= 29,
        "{sources}"
    );
    assert!(log.contains("refused a remote command"), "{log}");
    assert_eq!(guarded["inside_tube"], true);
    row.behaviour = format!(
        "no planner: {applied} of {} remote commands applied, {echoed} seen by the remote monitor; a live planner: {received} of {received} refused and logged, the car inside the tube (peak {:.3} deg)",
        alone["command_sources"]["remote_received"],
        guarded["peak_slip_deg"].as_f64().unwrap_or(f64::NAN)
    );
}
