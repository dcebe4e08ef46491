//! Shared-memory hop benchmark: publish -> event-woken take, across two
//! processes, for a state message (~150 B) and a plan message (~20 KB).
//! The child process subscribes and reports each sample's latency from the
//! publisher's CLOCK_MONOTONIC stamp to the end of its decode. Reports
//! medians and p99s. Run with `cargo bench -p cis-transport`.

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::Duration;

use cis_core::wire::{CommandKind, PlanMsg, PlanStatus, StateMsg, WireMessage};
use cis_transport::{monotonic_ns, services, Receiver, Sender};
use iceoryx2::prelude::*;

const SAMPLES: usize = 2000;

fn state(header: cis_core::wire::Header) -> StateMsg {
    StateMsg {
        header,
        sim_time_ns: 0,
        state: [1.0, 2.0, 0.1, 35.0, 0.5, -0.07, -0.006, 0.0],
        cycle_start: true,
        cycle: 0,
        applied_command: Some(3),
        command_stale: false,
        clamped_commands: 0,
        command_latency_ns: None,
    }
}

fn plan(header: cis_core::wire::Header) -> PlanMsg {
    PlanMsg {
        header,
        source_state_sequence: 1,
        source_state_stamp_ns: 1,
        cycle: 1,
        kind: CommandKind::Plan,
        controls_rad_s: vec![[0.1, 0.0]; 30],
        states: vec![[1.0, 2.0, 0.1, 35.0, 0.5, -0.07, -0.006, 0.0]; 301],
        peak_slip_deg: 2.5,
        solve_status: PlanStatus::Converged,
        iterations: 30,
        solve_ns: 1,
        decision: cis_core::wire::DecisionRecord::cruise(),
    }
}

/// Child: take every sample when woken and print its latency, ns.
fn subscribe<M: WireMessage>(topic: &'static str) {
    let node = cis_transport::create_node("hop-bench-sub").expect("node");
    let receiver: Receiver<M> = Receiver::new(&node, topic).expect("receiver");
    let waitset = WaitSetBuilder::new()
        .create::<ipc::Service>()
        .expect("waitset");
    let _guard = waitset
        .attach_notification(receiver.listener())
        .expect("attach");
    println!("ready");
    let mut seen = 0;
    waitset
        .wait_and_process(|_| {
            receiver
                .drain(|m| {
                    println!("{}", monotonic_ns().saturating_sub(m.header().stamp_ns));
                    seen += 1;
                })
                .expect("drain");
            if seen >= SAMPLES {
                CallbackProgression::Stop
            } else {
                CallbackProgression::Continue
            }
        })
        .expect("wait");
}

fn measure<M: WireMessage>(
    topic: &'static str,
    kind: &str,
    make: fn(cis_core::wire::Header) -> M,
) -> Vec<f64> {
    let namespace = format!("hop-bench-{}-{kind}", std::process::id());
    std::env::set_var(services::NAMESPACE_ENV, &namespace);
    let node = cis_transport::create_node("hop-bench-pub").expect("node");
    let mut sender: Sender<M> = Sender::new(&node, topic, 9).expect("sender");
    let mut child = Command::new(std::env::current_exe().expect("exe"))
        .args(["--child", kind])
        .env(services::NAMESPACE_ENV, &namespace)
        .stdout(Stdio::piped())
        .spawn()
        .expect("spawn the subscriber");
    let mut lines = BufReader::new(child.stdout.take().expect("stdout")).lines();
    assert_eq!(lines.next().expect("child output").expect("line"), "ready");
    for _ in 0..SAMPLES {
        let message = make(sender.next_header());
        sender.send(&message).expect("send");
        // 1 kHz: each message is its own wake-up, as at 100 Hz but faster.
        std::thread::sleep(Duration::from_millis(1));
    }
    let latencies: Vec<f64> = lines
        .take(SAMPLES)
        .map(|l| l.expect("line").parse::<f64>().expect("ns") * 1e-3)
        .collect();
    child.wait().expect("child");
    latencies
}

fn report(name: &str, mut us: Vec<f64>) {
    us.sort_by(f64::total_cmp);
    let at = |q: f64| cis_core::stats::nearest_rank(&us, q).unwrap_or(f64::NAN);
    println!(
        "{name:<28} n={:<5} median {:>7.1} us  p99 {:>7.1} us  max {:>8.1} us",
        us.len(),
        at(0.5),
        at(0.99),
        at(1.0)
    );
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if let Some(i) = args.iter().position(|a| a == "--child") {
        match args.get(i + 1).map(String::as_str) {
            Some("state") => subscribe::<StateMsg>(services::STATE),
            _ => subscribe::<PlanMsg>(services::PLAN),
        }
        return;
    }
    report(
        "state (~150 B) hop",
        measure(services::STATE, "state", state),
    );
    report("plan (~20 KB) hop", measure(services::PLAN, "plan", plan));
}
