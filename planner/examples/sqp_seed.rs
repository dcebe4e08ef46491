//! Experiment: the dense SQP on the seed case, cold and warm along the plan.
//! `cargo run --release --example sqp_seed` (env: SQP_H0 initial Hessian
//! scale; SQP_RADIUS road radius, m, or `straight`; SQP_SIDE `inside`;
//! SQP_OBSTACLE distance, m).

use std::time::Instant;

use cis_core::road::{generate, RoadSpec};
use cis_core::state::U;
use cis_core::steady::steady_cornering;
use cis_planner::ocp::eval::ProblemData;
use cis_planner::sqp::{sqp_options, Sqp, SqpSettings};
use cis_planner::PlannerOptions;

fn main() {
    // RUST_LOG=cis_planner::sqp=trace shows every iteration.
    cis_cli::logging::init("error");
    let options = PlannerOptions::default();
    let env = |key: &str| std::env::var(key).ok();
    let mut spec = RoadSpec::default();
    if let Some(radius) = env("SQP_RADIUS") {
        spec.radius_m = radius.parse().ok();
    }
    if env("SQP_SIDE").as_deref() == Some("inside") {
        spec.side = cis_core::road::LaneChangeSide::Inside;
    }
    if let Some(m) = env("SQP_OBSTACLE").and_then(|v| v.parse().ok()) {
        spec.obstacle_m = m;
    }
    let scenario = generate(&spec, &options.params).expect("scenario");
    let mut settings = SqpSettings::default();
    if let Some(h) = std::env::var("SQP_H0").ok().and_then(|v| v.parse().ok()) {
        settings.initial_hessian = h;
    }
    let sqp_opts = sqp_options(&options);
    let mut sqp = Sqp::new(&options, settings);
    let terminal = steady_cornering(
        &options.params,
        scenario.initial_state[U],
        scenario.tube.target_lane.curvature_1_m(),
    )
    .expect("terminal");
    let data = ProblemData::new(
        &sqp_opts,
        scenario.initial_state,
        scenario.tube.clone(),
        terminal,
    );
    let mut u = vec![0.0; sqp.layout().controls];
    for _ in 0..5 {
        sqp.forget();
        u.fill(0.0);
        let started = Instant::now();
        let (s, info) = sqp.solve(&data, &mut u, None, Default::default());
        println!(
            "cold {:.2} ms peak {s:.4} {:?}",
            started.elapsed().as_secs_f64() * 1e3,
            info
        );
    }
    // Warm: the state 100 ms along the plan, the controls shifted.
    let mut peak = None;
    let mut cold_u = u.clone();
    let (_, info) = sqp.solve(&data, &mut cold_u, None, Default::default());
    assert!(matches!(
        info.status,
        cis_planner::sqp::SqpStatus::Converged
    ));
    let mut u = cold_u;
    let intervals = sqp.layout().intervals;
    for round in 0..10 {
        let state = sqp.workspace().trajectory[10];
        u.copy_within(1..intervals, 0);
        let data = ProblemData::new(&sqp_opts, state, scenario.tube.clone(), terminal);
        sqp.shift();
        let started = Instant::now();
        let (s, info) = sqp.solve(&data, &mut u, peak, Default::default());
        peak = Some(s);
        println!(
            "warm {round} {:.2} ms peak {s:.4} {:?}",
            started.elapsed().as_secs_f64() * 1e3,
            info
        );
    }
}
