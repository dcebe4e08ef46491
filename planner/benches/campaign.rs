//! Campaign throughput: the wall time of one closed-loop run (3 s of a D1
//! plant: 30 MPC cycles and 3000 plant steps, judged), one thread. Prints
//! the median and p99 of a run's time and the runs per minute per core.
//! `cargo bench -p cis-planner --bench campaign [-- RUNS]` (default 20).

use std::path::Path;
use std::time::Instant;

use cis_core::body::BodyGeometry;
use cis_planner::campaign::distribution::Distribution;
use cis_planner::campaign::run::{campaign_scenario, CampaignSetup};
use cis_planner::closed_loop::ControllerConfig;

fn main() {
    let runs: u64 = std::env::args()
        .skip(1)
        .find_map(|a| a.parse().ok())
        .unwrap_or(20);
    let d1 = Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/campaign/d1.toml");
    let setup = CampaignSetup {
        distribution: Distribution::read(&d1).expect("d1.toml"),
        seed: 1,
        controller: ControllerConfig::default(),
        duration_s: 3.0,
        body: BodyGeometry::default(),
        scenario: campaign_scenario().expect("scenario"),
        perception: None,
        scenario_file: None,
        replay_prefix: String::new(),
    };
    let mut times_s: Vec<f64> = (0..runs)
        .map(|index| {
            let started = Instant::now();
            let outcome = setup.run(index, "unused").expect("run");
            std::hint::black_box(&outcome.record);
            started.elapsed().as_secs_f64()
        })
        .collect();
    times_s.sort_by(f64::total_cmp);
    let at = |q: f64| times_s[((q * runs as f64).ceil() as usize).clamp(1, times_s.len()) - 1];
    let median = at(0.5);
    println!(
        "campaign run (D1, seed 1, runs 0..{runs}, one thread): median {:.1} ms, p99 {:.1} ms, max {:.1} ms; {:.0} runs per minute per core (from the median)",
        median * 1e3,
        at(0.99) * 1e3,
        at(1.0) * 1e3,
        60.0 / median
    );
}
