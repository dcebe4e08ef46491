//! A fleet through the Zenoh router (zenohd with its REST and storage
//! plugins, `deploy/zenohd.sh`), in network namespaces on one LAN: the
//! router on one host, vehicle stacks (the three processes and a bridge,
//! each with its own vehicle id and iceoryx2 namespace) on two more, and
//! the control room's monitors and Python client on a fourth.
//!
//! The tests share the two cores, so they run one at a time.

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use cis_tests::certs::{ca, leaf};
use cis_tests::netns::Lan;
use cis_tests::{bin_dir, python, repo, zenohd_dir, Processes};
use serde_json::Value;

const ROUTER: usize = 0;
const VEHICLES_A: usize = 1;
const VEHICLES_B: usize = 2;
const CONTROL: usize = 3;
const HOSTS: [&str; 4] = ["rt", "va", "vb", "ctl"];

static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

fn one_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    ONE_AT_A_TIME
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}

fn config(file: &str) -> String {
    repo().join("deploy/zenoh").join(file).display().to_string()
}

/// zenohd on the router host with `config`, its plugins from deploy/zenohd.sh.
fn zenohd(lan: &Lan, dir: &Path, config: &str) -> Command {
    let zenohd = zenohd_dir();
    let mut command = lan.command_in(ROUTER, &zenohd.join("bin/zenohd"));
    command
        .args(["-c", config, "--plugin-search-dir"])
        .arg(zenohd.join("lib"))
        .env("RUST_LOG", "warn")
        .current_dir(dir);
    command
}

/// An HTTP GET from the control host (Python's standard library).
fn http_get(lan: &Lan, url: &str) -> Option<String> {
    let output = lan
        .command_in(CONTROL, Path::new("python3"))
        .args([
            "-c",
            "import sys, urllib.request; print(urllib.request.urlopen(sys.argv[1], timeout=3).read().decode())",
            url,
        ])
        .stderr(Stdio::null())
        .output()
        .ok()?;
    output
        .status
        .success()
        .then(|| String::from_utf8_lossy(&output.stdout).into_owned())
}

/// Waits until the router's REST plugin answers (the router is up).
fn wait_for_rest(lan: &Lan) {
    let url = format!("http://{}:8000/cis/nobody/json/plan", lan.host(ROUTER).1);
    let started = Instant::now();
    while http_get(lan, &url).is_none() {
        assert!(
            started.elapsed() < Duration::from_secs(60),
            "zenohd's REST plugin never answered {url}"
        );
        std::thread::sleep(Duration::from_millis(200));
    }
}

/// CPU time (user + system) of a process so far, s.
fn cpu_s(pid: u32) -> f64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).expect("the process's stat");
    // Fields after the command name (which may hold spaces), from field 3.
    let fields: Vec<&str> = stat
        .rsplit_once(')')
        .expect("stat")
        .1
        .split_whitespace()
        .collect();
    let ticks: f64 = fields[11].parse::<f64>().unwrap() + fields[12].parse::<f64>().unwrap();
    let per_s = Command::new("getconf")
        .arg("CLK_TCK")
        .output()
        .ok()
        .and_then(|o| {
            String::from_utf8_lossy(&o.stdout)
                .trim()
                .parse::<f64>()
                .ok()
        })
        .expect("getconf CLK_TCK");
    ticks / per_s
}

/// One vehicle's stack on `host`: bridge (with `bridge_args`), perception-stub
/// and the planner, in the iceoryx2 namespace of its own `Processes`.
fn vehicle(lan: &Lan, host: usize, id: &str, bridge_args: &[&str], lockstep: bool) -> Processes {
    let mut processes = Processes::new(&format!("fleet-{id}"));
    let mut bridge = processes.command_on(lan, host, "bridge");
    bridge
        .args(["--vehicle-id", id, "--json-mirror"])
        .args(bridge_args);
    processes.spawn("bridge", bridge);
    let perception = processes.command_on(lan, host, "perception-stub");
    processes.spawn("perception", perception);
    let mut planner = processes.command_on(lan, host, "planner");
    planner.args(["--audit", "audit.jsonl"]);
    if lockstep {
        planner.arg("--lockstep");
    }
    processes.spawn("planner", planner);
    processes
}

/// A child process killed if the test fails before it is waited for, so
/// that a failed test leaves no monitor or sim running.
struct Watched(Option<Child>);

impl Watched {
    fn spawn(command: &mut Command, what: &str) -> Self {
        let child = command
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap_or_else(|e| panic!("start {what}: {e}"));
        Self(Some(child))
    }

    fn output(mut self) -> std::process::Output {
        let child = self.0.take().expect("waited for once");
        child.wait_with_output().expect("the process ends")
    }
}

impl Drop for Watched {
    fn drop(&mut self) {
        if let Some(child) = &mut self.0 {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

fn monitor(lan: &Lan, dir: &Path, args: &[&str]) -> Watched {
    let mut command = lan.command_in(CONTROL, &bin_dir().join("cis-monitor"));
    command.args(args).current_dir(dir).env("RUST_LOG", "warn");
    Watched::spawn(&mut command, "cis-monitor")
}

/// The monitor's JSON lines: the cycles and the summary (the last line).
fn finished(child: Watched, what: &str) -> (Vec<Value>, Value) {
    let output = child.output();
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        output.status.success(),
        "{what}: {}\n{stdout}",
        String::from_utf8_lossy(&output.stderr)
    );
    let mut lines: Vec<Value> = stdout
        .lines()
        .map(|l| serde_json::from_str(l).expect("JSON line"))
        .collect();
    let summary = lines.pop().expect("a summary line");
    (lines, summary)
}

fn run_sim(lan: &Lan, host: usize, processes: &Processes, args: &[&str]) -> Watched {
    let mut command = processes.command_on(lan, host, "vehicle-sim");
    command.args(args);
    Watched::spawn(&mut command, "vehicle-sim")
}

fn sim_succeeded(child: Watched, what: &str) -> String {
    let output = child.output();
    let stdout = String::from_utf8_lossy(&output.stdout).into_owned();
    assert_eq!(
        output.status.code(),
        Some(0),
        "{what}: {stdout}\n{}",
        String::from_utf8_lossy(&output.stderr)
    );
    stdout
}

#[test]
fn four_vehicles_through_the_router_lose_nothing_and_a_late_joiner_gets_their_latest() {
    let _serial = one_at_a_time();
    let lan = Lan::new("f", 93, &HOSTS);
    let mut control = Processes::new("fleet-control");
    let router_address = lan.host(ROUTER).1.to_owned();
    let router = format!("tcp/{router_address}:7447");
    control.spawn(
        "zenohd",
        zenohd(&lan, &control.dir, &config("router.json5")),
    );
    wait_for_rest(&lan);
    let router_pid = control.pid("zenohd").expect("zenohd's pid");

    // veh1 and veh2 on host A, veh3 and veh4 on host B, all clients of the
    // router. veh1's second bridge is a peer listening on host A, for the
    // direct hop in the same run.
    let direct = format!("tcp/{}:7450", lan.host(VEHICLES_A).1);
    let client = config("bridge-router.json5");
    let via_router = [
        "--zenoh-config",
        client.as_str(),
        "--connect",
        router.as_str(),
    ];
    let mut vehicles: Vec<(usize, &str, Processes)> = Vec::new();
    for (host, id) in [
        (VEHICLES_A, "veh1"),
        (VEHICLES_A, "veh2"),
        (VEHICLES_B, "veh3"),
        (VEHICLES_B, "veh4"),
    ] {
        vehicles.push((host, id, vehicle(&lan, host, id, &via_router, true)));
    }
    let mut direct_bridge = vehicles[0].2.command_on(&lan, VEHICLES_A, "bridge");
    direct_bridge.args(["--vehicle-id", "veh1", "--listen", &direct]);
    vehicles[0].2.spawn("bridge-direct", direct_bridge);

    let monitor_config = config("monitor-router.json5");
    let fleet = monitor(
        &lan,
        &control.dir,
        &[
            "--zenoh-config",
            &monitor_config,
            "--connect",
            &router,
            "--vehicle-id",
            "*",
            "--json",
            "--idle-timeout",
            "10",
            "--give-up-after",
            "120",
        ],
    );
    let peer = monitor(
        &lan,
        &control.dir,
        &[
            "--connect",
            &direct,
            "--vehicle-id",
            "veh1",
            "--json",
            "--idle-timeout",
            "10",
            "--give-up-after",
            "120",
        ],
    );
    let python_monitor = Watched::spawn(
        lan.command_in(CONTROL, &python())
            .arg(repo().join("deploy/python/monitor.py"))
            .args([
                "--mode",
                "client",
                "--connect",
                &router,
                "--vehicle-id",
                "veh2",
                "--json",
                "--idle-timeout",
                "10",
                "--give-up-after",
                "120",
            ]),
        "monitor.py",
    );
    // Let the monitors and bridges reach the router before the runs start.
    std::thread::sleep(Duration::from_secs(3));

    let cpu_before = cpu_s(router_pid);
    let started = Instant::now();
    let sims: Vec<Watched> = vehicles
        .iter()
        .map(|(host, _, processes)| {
            run_sim(
                &lan,
                *host,
                processes,
                // Lockstep for identical cycles, paced at the real rate: a
                // healthy fleet's load, not four sims flooding the router.
                &[
                    "--lockstep",
                    "--paced",
                    "--run",
                    "3",
                    "--out",
                    "trajectory.json",
                ],
            )
        })
        .collect();
    for (sim, (_, id, _)) in sims.into_iter().zip(&vehicles) {
        sim_succeeded(sim, id);
    }
    let run_s = started.elapsed().as_secs_f64();
    let router_cpu_s = cpu_s(router_pid) - cpu_before;

    let (fleet_cycles, fleet_summary) = finished(fleet, "fleet monitor");
    let (peer_cycles, peer_summary) = finished(peer, "direct monitor");
    let python_output = python_monitor.output();
    assert!(
        python_output.status.success(),
        "monitor.py: {}",
        String::from_utf8_lossy(&python_output.stderr)
    );

    // Every vehicle's every cycle, through the router, none lost, each as
    // its planner recorded it.
    for (_, id, processes) in &vehicles {
        let local = processes.audit("audit.jsonl");
        assert_eq!(local.len(), 31, "{id}: 31 planning cycles");
        let remote: Vec<&Value> = fleet_cycles
            .iter()
            .filter(|c| c["vehicle"] == *id)
            .collect();
        assert_eq!(remote.len(), local.len(), "{id} through the router");
        for (r, l) in remote.iter().zip(&local) {
            assert_eq!(r["cycle"], l["cycle"], "{id}");
            assert_eq!(r["solve_status"], l["solve_status"], "{id}");
        }
        let per_vehicle = &fleet_summary["summary"]["vehicles"][id];
        assert_eq!(per_vehicle["cycles"], 31, "{id}: {per_vehicle}");
        for key in ["state", "tube", "plan", "audit", "command"] {
            let stats = &per_vehicle["keys"][key];
            assert!(
                stats["received"].as_u64().unwrap() > 0,
                "{id} {key}: {stats}"
            );
            assert_eq!(stats["lost"], 0, "{id} {key}: {stats}");
            assert_eq!(stats["reordered"], 0, "{id} {key}: {stats}");
        }
    }
    assert_eq!(
        fleet_summary["summary"]["vehicles"]
            .as_object()
            .map(|v| v.len()),
        Some(4),
        "{fleet_summary}"
    );
    assert_eq!(peer_cycles.len(), 31, "veh1 straight from its bridge");
    let python_cycles = String::from_utf8_lossy(&python_output.stdout)
        .lines()
        .filter(|l| l.starts_with("{\"cycle\""))
        .count();
    assert_eq!(python_cycles, 31, "monitor.py through the router, veh2");

    // A late joiner: one get through the router, answered by its storage
    // with every vehicle's latest messages; and the same over REST.
    let latest = Command::new("ip")
        .args(["netns", "exec", lan.host(CONTROL).0])
        .arg(python())
        .arg(repo().join("deploy/python/monitor.py"))
        .args([
            "--mode",
            "client",
            "--connect",
            &router,
            "--vehicle-id",
            "*",
            "--latest",
            "--give-up-after",
            "5",
        ])
        .output()
        .expect("run monitor.py --latest");
    assert!(
        latest.status.success(),
        "monitor.py --latest: {}",
        String::from_utf8_lossy(&latest.stderr)
    );
    let latest: Vec<Value> = String::from_utf8_lossy(&latest.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).expect("JSON line"))
        .collect();
    for (_, id, processes) in &vehicles {
        let last_cycle = processes.audit("audit.jsonl").last().unwrap()["cycle"].clone();
        for topic in ["state", "plan", "audit"] {
            let key = format!("cis/{id}/json/{topic}");
            let entry = latest
                .iter()
                .find(|e| e["key"] == key.as_str())
                .unwrap_or_else(|| panic!("no latest {key} from the router's storage"));
            if topic != "state" {
                assert_eq!(entry["message"]["cycle"], last_cycle, "{key}");
            }
        }
    }
    let rest = http_get(
        &lan,
        &format!("http://{router_address}:8000/cis/veh1/json/plan"),
    )
    .expect("the REST plugin answers");
    let rest: Value = serde_json::from_str(&rest).expect("REST's JSON");
    let last_plan = vehicles[0].2.audit("audit.jsonl").last().unwrap()["cycle"].clone();
    assert_eq!(rest[0]["key"], "cis/veh1/json/plan", "{rest}");
    assert_eq!(rest[0]["value"]["cycle"], last_plan, "{rest}");

    let hop = |summary: &Value, q: &str| summary["keys"]["state"][q].as_f64().unwrap_or(f64::NAN);
    let routed = &fleet_summary["summary"]["vehicles"]["veh1"];
    let straight = &peer_summary["summary"];
    eprintln!(
        "fleet: 4 vehicles x 31 cycles, 0 lost; veh1 state hop through the router p50 {:.0} us p99 {:.0} us, \
         straight from the bridge p50 {:.0} us p99 {:.0} us; router CPU {:.2} s in {:.1} s ({:.0} %)",
        hop(routed, "hop_us_p50"),
        hop(routed, "hop_us_p99"),
        hop(straight, "hop_us_p50"),
        hop(straight, "hop_us_p99"),
        router_cpu_s,
        run_s,
        100.0 * router_cpu_s / run_s
    );
    for (_, _, processes) in &mut vehicles {
        processes.stop();
    }
    control.stop();
}

#[test]
fn the_router_killed_for_2_s_leaves_the_loop_alone_and_everyone_reconnects() {
    let _serial = one_at_a_time();
    let lan = Lan::new("r", 94, &HOSTS);
    let mut control = Processes::new("fleet-restart");
    let router = format!("tcp/{}:7447", lan.host(ROUTER).1);
    let router_config = config("router.json5");
    control.spawn("zenohd", zenohd(&lan, &control.dir, &router_config));
    wait_for_rest(&lan);
    let client = config("bridge-router.json5");
    let mut processes = vehicle(
        &lan,
        VEHICLES_A,
        "veh1",
        &["--zenoh-config", &client, "--connect", &router],
        false,
    );
    let monitor_config = config("monitor-router.json5");
    let watching = monitor(
        &lan,
        &control.dir,
        &[
            "--zenoh-config",
            &monitor_config,
            "--connect",
            &router,
            "--vehicle-id",
            "veh1",
            "--json",
            "--idle-timeout",
            "6",
            "--give-up-after",
            "60",
        ],
    );
    std::thread::sleep(Duration::from_secs(2));
    // Real time: the loop runs on whatever the router does.
    let sim = run_sim(
        &lan,
        VEHICLES_A,
        &processes,
        &[
            "--run",
            "7",
            "--out",
            "trajectory.json",
            "--wait-for",
            "planner,perception-stub",
        ],
    );
    std::thread::sleep(Duration::from_secs(2));
    control.kill("zenohd");
    std::thread::sleep(Duration::from_secs(2));
    control.spawn(
        "zenohd-restarted",
        zenohd(&lan, &control.dir, &router_config),
    );
    let stdout = sim_succeeded(sim, "vehicle-sim in real time");
    let (cycles, summary) = finished(watching, "monitor through the router");
    processes.stop();
    control.stop();

    // The local loop: every cycle answered within its deadline, the sim
    // never held stale commands.
    let audit = processes.audit("audit.jsonl");
    let report: Value =
        serde_json::from_str(&processes.read("trajectory.json")).expect("the sim's report");
    assert!(audit.len() >= 70, "{} cycles", audit.len());
    for (i, line) in audit.iter().enumerate() {
        assert_eq!(line["cycle"], i as u64, "no cycle skipped");
        assert_eq!(line["deadline_met"], true, "{line}");
    }
    assert_eq!(report["stale_command_s"], 0.0, "{stdout}");

    // The monitor saw cycles before and after the outage, and the gap in
    // the sequence numbers.
    let seen: Vec<u64> = cycles.iter().filter_map(|c| c["cycle"].as_u64()).collect();
    let last_cycle = audit.last().unwrap()["cycle"].as_u64().unwrap();
    assert!(seen.first().is_some_and(|&c| c < 20), "{seen:?}");
    assert_eq!(seen.last(), Some(&last_cycle), "{seen:?}");
    // Each real-time cycle is shown with its own plan: the plan's `cycle`
    // is one ahead of its audit's (it names the cycle its command is for),
    // so pairing them by cycle showed the previous cycle's plan.
    let mut paired = 0;
    for line in &cycles {
        let Some(peak) = line["planned_peak_slip_deg"].as_f64() else {
            continue;
        };
        let local = &audit[line["cycle"].as_u64().unwrap() as usize];
        if local["kind"] != "plan" {
            continue;
        }
        let decided = local["decision"]["candidates"]
            .as_array()
            .unwrap()
            .iter()
            .find(|c| c["side"] == local["decision"]["side"])
            .unwrap_or_else(|| panic!("the decided candidate: {local}"));
        assert_eq!(
            decided["peak_slip_deg"].as_f64(),
            Some(peak),
            "the monitor's line shows another cycle's plan: {line}\n{local}"
        );
        paired += 1;
    }
    assert!(paired >= 10, "only {paired} planned cycles compared");
    let audit_keys = &summary["summary"]["keys"]["audit"];
    let lost = audit_keys["lost"].as_u64().unwrap();
    assert!(lost > 0, "the outage's gap is reported: {audit_keys}");
    assert_eq!(
        audit_keys["received"].as_u64().unwrap() + lost,
        audit.len() as u64,
        "received + lost = every audit: {audit_keys}"
    );
    eprintln!(
        "router restart: {} cycles, all deadlines met, monitor received {} audits and reported {lost} lost",
        audit.len(),
        audit_keys["received"]
    );
}

/// Certificates for the router, two vehicles' clients, a monitor, and an
/// intruder whose certificate comes from another CA.
fn certificates(dir: &Path, router_address: &str) {
    let fleet_ca = ca("fleet-ca");
    std::fs::write(dir.join("ca.pem"), fleet_ca.pem()).unwrap();
    leaf(dir, &fleet_ca, "router", vec![router_address.into()], true);
    for client in ["veh1", "monitor"] {
        leaf(dir, &fleet_ca, client, vec![client.into()], false);
    }
    leaf(
        dir,
        &ca("foreign-ca"),
        "intruder",
        vec!["monitor".into()],
        false,
    );
}

/// A shipped TLS config with the example paths and endpoint replaced.
fn tls_config(dir: &Path, template: &str, endpoint: &str, client: &str) -> String {
    let text = std::fs::read_to_string(config(template)).unwrap();
    let d = dir.display();
    let text = text
        .replace("tls/0.0.0.0:7448", endpoint)
        .replace("tls/192.0.2.5:7448", endpoint)
        .replace("/etc/cis/tls/ca.pem", &format!("{d}/ca.pem"))
        .replace("/etc/cis/tls/router", &format!("{d}/router"))
        .replace("/etc/cis/tls/client", &format!("{d}/{client}"));
    let name = format!("{template}-{client}.json5");
    std::fs::write(dir.join(&name), text).unwrap();
    dir.join(name).display().to_string()
}

#[test]
fn through_the_router_a_vehicle_publishes_only_under_its_id_and_a_foreign_certificate_gets_nothing()
{
    let _serial = one_at_a_time();
    let lan = Lan::new("a", 96, &HOSTS);
    let mut control = Processes::new("fleet-acl");
    let dir = control.dir.clone();
    let router_address = lan.host(ROUTER).1.to_owned();
    certificates(&dir, &router_address);
    let endpoint = format!("tls/{router_address}:7448");
    let router_config = tls_config(&dir, "router-tls.json5", &endpoint, "");
    control.spawn("zenohd", zenohd(&lan, &dir, &router_config));
    wait_for_rest(&lan);

    // veh1's certificate, two bridges of the same stack: one under its own
    // id, one under veh2's (a put the router must refuse).
    let veh1 = tls_config(&dir, "router-client-tls.json5", &endpoint, "veh1");
    let mut processes = vehicle(&lan, VEHICLES_A, "veh1", &["--zenoh-config", &veh1], true);
    let mut impostor = processes.command_on(&lan, VEHICLES_A, "bridge");
    impostor.args(["--vehicle-id", "veh2", "--zenoh-config", &veh1]);
    processes.spawn("bridge-as-veh2", impostor);

    let watch = |client: &str| {
        let zenoh_config = tls_config(&dir, "router-client-tls.json5", &endpoint, client);
        monitor(
            &lan,
            &dir,
            &[
                "--zenoh-config",
                &zenoh_config,
                "--vehicle-id",
                "*",
                "--json",
                "--idle-timeout",
                "5",
                "--give-up-after",
                "20",
            ],
        )
    };
    let good = watch("monitor");
    let intruder = watch("intruder");
    std::thread::sleep(Duration::from_secs(3));
    let sim = run_sim(
        &lan,
        VEHICLES_A,
        &processes,
        &["--lockstep", "--run", "3", "--out", "trajectory.json"],
    );
    sim_succeeded(sim, "vehicle-sim");
    let (cycles, summary) = finished(good, "monitor with the fleet's certificate");
    let intruder = intruder.output();
    processes.stop();
    control.stop();

    let vehicles = summary["summary"]["vehicles"]
        .as_object()
        .expect("per vehicle");
    assert_eq!(
        vehicles.keys().collect::<Vec<_>>(),
        ["veh1"],
        "veh2's puts (veh1's certificate) are refused: {summary}"
    );
    assert_eq!(cycles.len(), 31, "veh1's own cycles pass");
    assert_eq!(
        intruder.status.code(),
        Some(3),
        "a foreign certificate gets nothing: {}",
        String::from_utf8_lossy(&intruder.stdout)
    );
}
