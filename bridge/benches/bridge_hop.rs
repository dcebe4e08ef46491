//! Bridge hop benchmark: iceoryx2 take -> Zenoh publish -> receive on
//! another host, over a veth link between two network namespaces (needs
//! root). This process publishes synthetic 100 Hz states and 10 Hz plans
//! into iceoryx2 for 10 s; `bridge` runs in namespace A, `cis-monitor` in
//! namespace B reports the hop latencies (both share CLOCK_MONOTONIC).
//! Also reports the bridge's CPU use from /proc.
//!
//!   sudo cargo bench -p bridge --bench bridge_hop
//!
//! `CIS_BENCH_KEEP_AWAKE=1` also runs one SCHED_IDLE busy loop per CPU, so
//! that no vCPU halts between messages: it separates the software path from
//! the time a hypervisor takes to wake a halted vCPU (which on an idle VM is
//! most of the hop).

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use cis_core::wire::{CommandKind, PlanMsg, PlanStatus, StateMsg};
use cis_transport::{services, Sender};

fn ip(args: &[&str]) {
    let status = Command::new("ip")
        .args(args)
        .status()
        .expect("ip (iproute2)");
    assert!(
        status.success(),
        "ip {} failed (root needed)",
        args.join(" ")
    );
}

fn cpu_ticks(pid: u32) -> u64 {
    // utime + stime, fields 14 and 15 of /proc/<pid>/stat, of every thread.
    let mut total = 0;
    if let Ok(tasks) = std::fs::read_dir(format!("/proc/{pid}/task")) {
        for task in tasks.flatten() {
            if let Ok(stat) = std::fs::read_to_string(task.path().join("stat")) {
                let after = &stat[stat.rfind(')').unwrap_or(0) + 2..];
                let fields: Vec<&str> = after.split_whitespace().collect();
                total += fields
                    .get(11)
                    .and_then(|v| v.parse::<u64>().ok())
                    .unwrap_or(0);
                total += fields
                    .get(12)
                    .and_then(|v| v.parse::<u64>().ok())
                    .unwrap_or(0);
            }
        }
    }
    total
}

/// Busy loops at SCHED_IDLE (any other thread preempts them at once),
/// killed on drop.
struct KeepAwake(Vec<Child>);

impl KeepAwake {
    fn from_env() -> Self {
        if std::env::var_os("CIS_BENCH_KEEP_AWAKE").is_none() {
            return Self(Vec::new());
        }
        let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
        Self(
            (0..cpus)
                .map(|cpu| {
                    Command::new("chrt")
                        .args(["--idle", "0", "taskset", "-c", &cpu.to_string()])
                        .args(["sh", "-c", "while :; do :; done"])
                        .spawn()
                        .expect("chrt and taskset (util-linux)")
                })
                .collect(),
        )
    }
}

impl Drop for KeepAwake {
    fn drop(&mut self) {
        for child in &mut self.0 {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

fn main() {
    let id = std::process::id() % 10_000;
    let (a, b) = (format!("bha{id}"), format!("bhb{id}"));
    let (va, vb) = (format!("vbh{id}a"), format!("vbh{id}b"));
    ip(&["netns", "add", &a]);
    ip(&["netns", "add", &b]);
    ip(&["link", "add", &va, "type", "veth", "peer", "name", &vb]);
    ip(&["link", "set", &va, "netns", &a]);
    ip(&["link", "set", &vb, "netns", &b]);
    ip(&["-n", &a, "addr", "add", "10.98.0.1/24", "dev", &va]);
    ip(&["-n", &b, "addr", "add", "10.98.0.2/24", "dev", &vb]);
    for (ns, dev) in [(&a, &va), (&b, &vb)] {
        ip(&["-n", ns, "link", "set", dev, "up"]);
        ip(&["-n", ns, "link", "set", "lo", "up"]);
    }
    let namespace = format!("bridge-bench-{id}");
    std::env::set_var(services::NAMESPACE_ENV, &namespace);

    let mut bridge = Command::new("ip")
        .args([
            "netns",
            "exec",
            &a,
            env!("CARGO_BIN_EXE_bridge"),
            "--vehicle-id",
            "bench",
            "--listen",
            "tcp/10.98.0.1:7447",
        ])
        .args(zenoh_config_args())
        .env("RUST_LOG", "warn")
        .stderr(Stdio::null())
        .spawn()
        .expect("bridge");
    let monitor = Command::new("ip")
        .args([
            "netns",
            "exec",
            &b,
            env!("CARGO_BIN_EXE_cis-monitor"),
            "--connect",
            "tcp/10.98.0.1:7447",
            "--vehicle-id",
            "bench",
            "--json",
            "--idle-timeout",
            "3",
        ])
        .args(zenoh_config_args())
        .env("RUST_LOG", "error")
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("cis-monitor");
    let keep_awake = KeepAwake::from_env();
    std::thread::sleep(Duration::from_millis(2000));

    let node = cis_transport::create_node("bridge-bench").expect("node");
    let mut states: Sender<StateMsg> =
        Sender::new(&node, services::STATE, 1).expect("state sender");
    let mut plans: Sender<PlanMsg> = Sender::new(&node, services::PLAN, 2).expect("plan sender");
    // The bridge's pid inside `ip netns exec` is the exec'd process itself.
    let bridge_pid = bridge.id();
    let ticks_before = cpu_ticks(bridge_pid);
    let started = Instant::now();
    let seconds = 10;
    for step in 0..(seconds * 100) {
        let next = started + Duration::from_millis(10 * step);
        if let Some(wait) = next.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        let state = StateMsg {
            header: states.next_header(),
            sim_time_ns: step * 10_000_000,
            state: [step as f64 * 0.35, 0.0, 0.0, 35.0, 0.5, -0.07, -0.006, 0.0],
            cycle_start: step % 10 == 0,
            cycle: step / 10,
            applied_command: None,
            command_stale: false,
            clamped_commands: 0,
            command_latency_ns: None,
        };
        states.send(&state).expect("send state");
        if step % 10 == 0 {
            let plan = PlanMsg {
                header: plans.next_header(),
                source_state_sequence: state.header.sequence,
                source_state_stamp_ns: state.header.stamp_ns,
                cycle: step / 10,
                kind: CommandKind::Plan,
                controls_rad_s: vec![[0.1, 0.0]; 30],
                states: vec![state.state; 301],
                peak_slip_deg: 2.5,
                solve_status: PlanStatus::Converged,
                iterations: 20,
                solve_ns: 1,
                decision: cis_core::wire::DecisionRecord::cruise(),
            };
            plans.send(&plan).expect("send plan");
        }
    }
    let elapsed = started.elapsed().as_secs_f64();
    let ticks = cpu_ticks(bridge_pid).saturating_sub(ticks_before);
    let output = monitor.wait_with_output().expect("monitor output");
    let awake = !keep_awake.0.is_empty();
    drop(keep_awake);
    let _ = Command::new("kill")
        .args(["-TERM", &bridge_pid.to_string()])
        .status();
    let _ = bridge.wait();
    ip(&["netns", "del", &a]);
    ip(&["netns", "del", &b]);

    let text = String::from_utf8_lossy(&output.stdout);
    let summary: serde_json::Value = text
        .lines()
        .last()
        .and_then(|l| serde_json::from_str(l).ok())
        .expect("monitor summary");
    let ticks_per_s = 100.0; // USER_HZ
    println!(
        "bridge hop over veth (iceoryx2 take -> zenoh put -> remote receive), {seconds} s at 100 Hz state + 10 Hz plan{}:",
        if awake { ", CPUs kept awake" } else { "" }
    );
    for key in ["state", "plan"] {
        let k = &summary["summary"]["keys"][key];
        println!(
            "  {key:<6} received {:5}  lost {}  p50 {:>7.1} us  p99 {:>7.1} us",
            k["received"],
            k["lost"],
            k["hop_us_p50"].as_f64().unwrap_or(f64::NAN),
            k["hop_us_p99"].as_f64().unwrap_or(f64::NAN)
        );
    }
    println!(
        "  bridge CPU: {:.2}% of one core",
        100.0 * ticks as f64 / ticks_per_s / elapsed
    );
}

/// `CIS_BENCH_ZENOH_CONFIG=FILE` runs both ends with that Zenoh config (to
/// compare transport settings); the default is Zenoh's defaults.
fn zenoh_config_args() -> Vec<String> {
    match std::env::var("CIS_BENCH_ZENOH_CONFIG") {
        Ok(path) => vec!["--zenoh-config".into(), path],
        Err(_) => Vec::new(),
    }
}
