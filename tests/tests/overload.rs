//! Overload: two busy-looping processes burn both cores for the whole
//! real-time run. Deadline misses are counted in the audit; on a miss the
//! planner continues on its previous verified plan shifted (or on the
//! deadline-cut iterate, if the verifier accepts it); it never commands an
//! unverified plan, and the sim is never blocked: it runs its 300 steps.
//!
//! Alone in its test binary, so the only load is the one it makes.

use std::process::{Command, Stdio};

use cis_tests::fault::FaultRow;
use cis_tests::Processes;

/// Busy loops, one per core, killed when dropped.
struct Burners(Vec<std::process::Child>);

impl Burners {
    fn start(count: usize) -> Self {
        Self(
            (0..count)
                .map(|_| {
                    Command::new("yes")
                        .stdout(Stdio::null())
                        .spawn()
                        .expect("start a CPU burner (`yes`)")
                })
                .collect(),
        )
    }
}

impl Drop for Burners {
    fn drop(&mut self) {
        for child in &mut self.0 {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

#[test]
fn both_cores_burning_counts_misses_and_never_blocks_the_sim() {
    let mut row = FaultRow::new("overload: both cores burnt during the real-time run");
    let mut processes = Processes::new("overload");
    processes.spawn_perception_and_planner(&["--audit", "audit.jsonl"]);
    // Let the planner open its ports before the load starts.
    std::thread::sleep(std::time::Duration::from_millis(500));

    let burners = Burners::start(2);
    let sim = processes
        .command("vehicle-sim")
        .args([
            "--run",
            "3",
            "--out",
            "trajectory.json",
            "--wait-for",
            "planner,perception-stub",
        ])
        .output()
        .expect("run vehicle-sim");
    drop(burners);
    processes.stop();

    let stdout = String::from_utf8_lossy(&sim.stdout);
    // Not blocked: the sim ran every step and judged the run (0 inside, 1 outside).
    assert!(
        matches!(sim.status.code(), Some(0 | 1)),
        "sim failed: {stdout}\n{}",
        String::from_utf8_lossy(&sim.stderr)
    );
    let report: serde_json::Value =
        serde_json::from_str(&processes.read("trajectory.json")).expect("sim report");
    let samples = report["trajectory"].as_array().map_or(0, Vec::len);
    assert_eq!(samples, 301, "the sim ran all its 10 ms steps");

    let audit: Vec<serde_json::Value> = processes
        .read("audit.jsonl")
        .lines()
        .map(|l| serde_json::from_str(l).expect("audit line is JSON"))
        .collect();
    assert!(audit.len() >= 20, "only {} cycles audited", audit.len());
    let misses: Vec<&serde_json::Value> = audit
        .iter()
        .filter(|l| l["deadline_met"] == false)
        .collect();
    let first_plan = audit
        .iter()
        .position(|l| l["kind"] == "plan")
        .expect("at least one verified plan under load");
    for line in &audit {
        // Never an unverified plan.
        if line["kind"] == "plan" {
            assert_eq!(line["feasible"], true, "{line}");
        }
    }
    for line in &audit[first_plan + 1..] {
        if line["deadline_met"] == false {
            // A miss after a verified plan: its shift, or the cut iterate
            // if the verifier took it; a fallback only once the old plan
            // has run out.
            let kind = line["kind"].as_str().unwrap_or_default();
            assert!(["shifted", "plan", "fallback"].contains(&kind), "{line}");
        }
    }
    let shifted = audit.iter().filter(|l| l["kind"] == "shifted").count();
    let fallback = audit.iter().filter(|l| l["kind"] == "fallback").count();
    eprintln!(
        "overload: {} of {} cycles missed the deadline; {shifted} shifted, {fallback} fallback; {}",
        misses.len(),
        audit.len(),
        stdout.lines().next().unwrap_or_default()
    );
    row.behaviour = format!(
        "{} of {} cycles missed the 80 ms deadline (counted in the audit); {shifted} ran on the previous plan shifted, {fallback} on the fallback; sim ran all 300 steps; {}",
        misses.len(),
        audit.len(),
        stdout
            .lines()
            .next()
            .unwrap_or_default()
            .trim_start_matches("vehicle-sim: ")
    );
    row.messages_lost = Some(0);
}
