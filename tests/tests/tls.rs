//! mTLS between the bridge (host A) and a monitor (host B), with
//! throw-away certificates made here: a monitor with a certificate from the
//! vehicle's CA receives the cycles; one with a foreign certificate gets
//! nothing.

use std::path::Path;
use std::process::Stdio;

use cis_tests::certs::{ca, leaf};
use cis_tests::netns::NamespacePair;
use cis_tests::{bin_dir, Processes};

fn config(template: &str, dir: &Path, endpoint: &str, client: &str) -> String {
    let text = std::fs::read_to_string(format!(
        "{}/../deploy/zenoh/{template}",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap();
    let d = dir.display();
    text.replace("tls/0.0.0.0:7448", endpoint)
        .replace("tls/192.0.2.10:7448", endpoint)
        .replace("/etc/cis/tls/ca.pem", &format!("{d}/ca.pem"))
        .replace("/etc/cis/tls/bridge", &format!("{d}/bridge"))
        .replace("/etc/cis/tls/monitor", &format!("{d}/{client}"))
}

#[test]
fn only_a_monitor_with_the_right_certificate_connects() {
    let hosts = NamespacePair::new("t", 95);
    let mut processes = Processes::new("tls");
    let dir = processes.dir.clone();
    let vehicle_ca = ca("vehicle-ca");
    std::fs::write(dir.join("ca.pem"), vehicle_ca.pem()).unwrap();
    leaf(
        &dir,
        &vehicle_ca,
        "bridge",
        vec![hosts.address_a.clone()],
        true,
    );
    leaf(&dir, &vehicle_ca, "monitor", vec!["monitor".into()], false);
    leaf(
        &dir,
        &ca("foreign-ca"),
        "intruder",
        vec!["intruder".into()],
        false,
    );
    let endpoint = format!("tls/{}:7448", hosts.address_a);
    for (name, template, client) in [
        ("bridge.json5", "bridge-tls.json5", ""),
        ("good.json5", "monitor-tls.json5", "monitor"),
        ("bad.json5", "monitor-tls.json5", "intruder"),
    ] {
        std::fs::write(dir.join(name), config(template, &dir, &endpoint, client)).unwrap();
    }

    let bin = bin_dir();
    let in_a = |processes: &Processes, binary: &str| processes.command_in(&hosts, &hosts.a, binary);
    let mut bridge = in_a(&processes, "bridge");
    bridge.args(["--vehicle-id", "veh5", "--zenoh-config", "bridge.json5"]);
    processes.spawn("bridge", bridge);
    let monitor = |config: &str| {
        hosts
            .command_in(&hosts.b, &bin.join("cis-monitor"))
            .current_dir(&dir)
            .args([
                "--zenoh-config",
                config,
                "--vehicle-id",
                "veh5",
                "--cycles",
                "3",
                "--give-up-after",
                "8",
            ])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start cis-monitor")
    };
    let good = monitor("good.json5");
    let bad = monitor("bad.json5");
    std::thread::sleep(std::time::Duration::from_millis(1500));
    processes.spawn("perception", in_a(&processes, "perception-stub"));
    let mut planner = in_a(&processes, "planner");
    planner.args(["--lockstep", "--audit", "audit.jsonl"]);
    processes.spawn("planner", planner);
    let sim = in_a(&processes, "vehicle-sim")
        .args(["--lockstep", "--run", "1", "--out", "t.json"])
        .output()
        .unwrap();
    assert_eq!(sim.status.code(), Some(0));

    let good = good.wait_with_output().unwrap();
    let bad = bad.wait_with_output().unwrap();
    processes.stop();
    assert!(
        good.status.success(),
        "monitor with the vehicle's certificate: {}",
        String::from_utf8_lossy(&good.stderr)
    );
    assert!(String::from_utf8_lossy(&good.stdout).contains("3 planning cycles"));
    assert_eq!(
        bad.status.code(),
        Some(3),
        "monitor with a foreign certificate: {}",
        String::from_utf8_lossy(&bad.stdout)
    );
}
