//! A remote peer puts steering commands on the vehicle's command key. With
//! the bridge's remote command lane enabled and no access control, they
//! reach the local bus (the control experiment: the test can see them);
//! under the ACL config, the vehicle never sees one.

use std::process::Stdio;

use cis_core::wire::CommandMsg;
use cis_tests::netns::NamespacePair;
use cis_tests::{bin_dir, Processes};
use cis_transport::{services, Receiver};

fn injected_commands_seen(acl: bool, tag: &str, subnet: u8) -> usize {
    let hosts = NamespacePair::new(tag, subnet);
    let mut processes = Processes::new(&format!("inject{tag}"));
    let _namespace = cis_tests::namespace_lock(&processes.namespace);
    let node = cis_transport::create_node("injection-test").unwrap();
    let commands: Receiver<CommandMsg> = Receiver::new(&node, services::COMMAND).unwrap();

    let endpoint = format!("tcp/{}:7447", hosts.address_a);
    let bin = bin_dir();
    let mut bridge = hosts.command_in(&hosts.a, &bin.join("bridge"));
    bridge
        .env("CIS_IPC_NAMESPACE", &processes.namespace)
        .env("RUST_LOG", "warn")
        .current_dir(&processes.dir)
        .args([
            "--vehicle-id",
            "veh9",
            "--listen",
            &endpoint,
            "--allow-remote",
            "command",
        ]);
    if acl {
        let template = std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../deploy/zenoh/bridge-acl.json5"
        ))
        .unwrap();
        let config = template.replace("tcp/0.0.0.0:7447", &endpoint).replace(
            "interfaces: [\"eth0\"]",
            &format!("interfaces: [\"{}\"]", hosts.veth_a),
        );
        assert!(
            config.contains(&hosts.veth_a),
            "the ACL template names the interface"
        );
        let path = processes.dir.join("bridge-acl.json5");
        std::fs::write(&path, config).unwrap();
        bridge.arg("--zenoh-config").arg(&path);
    }
    processes.spawn("bridge", bridge);
    std::thread::sleep(std::time::Duration::from_millis(1000));

    let inject = hosts
        .command_in(&hosts.b, &bin.join("cis-inject"))
        .args([
            "--connect",
            &endpoint,
            "--vehicle-id",
            "veh9",
            "--count",
            "20",
        ])
        .stdout(Stdio::piped())
        .output()
        .expect("run cis-inject in namespace b");
    assert!(
        inject.status.success(),
        "{}",
        String::from_utf8_lossy(&inject.stderr)
    );
    std::thread::sleep(std::time::Duration::from_millis(300));
    assert!(
        processes.running("bridge"),
        "the bridge is still up (its config was accepted)"
    );
    let mut seen = 0;
    commands
        .drain(|c| seen += usize::from(c.steering_rates_rad_s[0] == 0.5))
        .unwrap();
    processes.stop();
    seen
}

#[test]
fn acl_keeps_remote_commands_out_of_the_vehicle() {
    let mut row = cis_tests::fault::FaultRow::new("remote command injection over Zenoh");
    let open = injected_commands_seen(false, "o", 93);
    assert!(
        open > 0,
        "control: without ACL the injected commands reach the bus"
    );
    let guarded = injected_commands_seen(true, "g", 94);
    assert_eq!(
        guarded, 0,
        "under the ACL no injected command reaches the vehicle"
    );
    row.behaviour =
        format!("without the ACL {open} injected commands reach the bus (control); with it, 0");
}
