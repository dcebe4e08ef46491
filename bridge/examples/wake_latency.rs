//! Machine probe: how long this host takes to wake a blocked thread, the
//! step a bridge hop repeats (the bridge's WaitSet thread, Zenoh's TX task,
//! the remote RX task), at 100 Hz like the state topic. Three placements:
//! waker and wakee on one CPU, on two CPUs (the wakee's CPU idle, so on a
//! VM it must be woken from a halt), and wherever the scheduler puts them.
//!
//!   cargo run --release -p bridge --example wake_latency

use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

const SAMPLES: usize = 500;

/// Pins the calling thread to one CPU (`None`: any).
fn pin(cpu: Option<usize>) {
    let Some(cpu) = cpu else { return };
    // SAFETY: a zeroed cpu_set_t is a valid empty set; CPU_SET and
    // sched_setaffinity(0, ...) only touch it and the calling thread.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(cpu, &mut set);
        if libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) != 0 {
            panic!(
                "cannot pin to CPU {cpu}: {}",
                std::io::Error::last_os_error()
            );
        }
    }
}

/// Wake latencies in us, sorted.
fn probe(waker_cpu: Option<usize>, wakee_cpu: Option<usize>) -> Vec<f64> {
    let slot: Arc<(Mutex<Option<Instant>>, Condvar)> = Arc::new((Mutex::new(None), Condvar::new()));
    let wakee_slot = Arc::clone(&slot);
    let wakee = std::thread::spawn(move || {
        pin(wakee_cpu);
        let (lock, ready) = &*wakee_slot;
        let mut latencies_us = Vec::with_capacity(SAMPLES);
        for _ in 0..SAMPLES {
            let mut sent = lock.lock().expect("lock");
            while sent.is_none() {
                sent = ready.wait(sent).expect("wait");
            }
            let stamp = sent.take().expect("stamp");
            latencies_us.push(stamp.elapsed().as_secs_f64() * 1e6);
        }
        latencies_us
    });
    let waker = std::thread::spawn(move || {
        pin(waker_cpu);
        let (lock, ready) = &*slot;
        for _ in 0..SAMPLES {
            std::thread::sleep(Duration::from_millis(10));
            *lock.lock().expect("lock") = Some(Instant::now());
            ready.notify_one();
        }
    });
    waker.join().expect("waker");
    let mut latencies_us = wakee.join().expect("wakee");
    latencies_us.sort_by(f64::total_cmp);
    latencies_us
}

fn main() {
    let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
    let mut placements = vec![("one CPU", Some(0), Some(0))];
    if cpus > 1 {
        placements.push(("two CPUs", Some(0), Some(1)));
    }
    placements.push(("scheduler's choice", None, None));
    println!("wake of a blocked thread, {SAMPLES} at 100 Hz ({cpus} CPUs):");
    for (name, waker, wakee) in placements {
        let l = probe(waker, wakee);
        let at = |q: f64| l[((l.len() - 1) as f64 * q).round() as usize];
        println!(
            "  {name:<20} p50 {:>6.1} us  p90 {:>6.1} us  p99 {:>6.1} us  max {:>7.1} us",
            at(0.5),
            at(0.9),
            at(0.99),
            at(1.0)
        );
    }
}
