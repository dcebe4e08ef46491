//! Experiment: 15 warm re-solves in a row along the seed plan (the state
//! 100 ms along, its lateral speed nudged by +-`NUDGE_M_S`, default 0.01),
//! stopped at IPOPT's "acceptable" level against the full tolerance:
//! iterations, time, and the verified peak's distance from the tight
//! re-solve's. `WARM_MU_INIT`, `WARM_PUSH` and `MU_STRATEGY` vary the
//! warm-start settings (README, Performance).
//!
//! `taskset -c 1 cargo run --release --example warm_acceptable`
use std::time::Instant;

use cis_core::road::{generate, RoadSpec};
use cis_planner::options::IpoptOption;
use cis_planner::{Planner, PlannerOptions};

fn main() {
    let base = PlannerOptions::default();
    let scenario = generate(&RoadSpec::default(), &base.params).unwrap();
    let settings: Vec<(&str, Vec<(String, IpoptOption)>)> = vec![
        ("tight", vec![]),
        ("acc 1e-4 x1", acceptable(1e-4, 1)),
        ("acc 1e-3 x1", acceptable(1e-3, 1)),
        ("acc 1e-4 x2", acceptable(1e-4, 2)),
        ("acc 1e-2 x1", acceptable(1e-2, 1)),
    ];
    let mut reference: Vec<f64> = Vec::new();
    for (name, mut extra) in settings {
        if let Ok(strategy) = std::env::var("MU_STRATEGY") {
            extra.push(("mu_strategy".into(), IpoptOption::Str(strategy)));
        }
        let env = |name: &str, default: f64| {
            std::env::var(name)
                .ok()
                .and_then(|v| v.parse().ok())
                .unwrap_or(default)
        };
        let options = PlannerOptions {
            ipopt_options: extra,
            warm_start_mu_init: env("WARM_MU_INIT", base.warm_start_mu_init),
            warm_start_push: env("WARM_PUSH", base.warm_start_push),
            ..base.clone()
        };
        let mut planner = Planner::new(options).unwrap();
        let cold = planner
            .solve(&scenario.initial_state, &scenario.tube, None)
            .unwrap();
        let mut previous = cold.clone();
        let (mut times, mut iterations, mut peaks) = (Vec::new(), Vec::new(), Vec::new());
        for step in 0..20 {
            // A small plant mismatch: the state 100 ms along, lateral speed nudged.
            let mut state = previous.states[10];
            state[4] += std::env::var("NUDGE_M_S")
                .ok()
                .and_then(|v| v.parse().ok())
                .unwrap_or(0.01)
                * if step % 2 == 0 { 1.0 } else { -1.0 };
            let started = Instant::now();
            match planner.solve(&state, &scenario.tube, Some(&previous)) {
                Ok(plan) => {
                    times.push(started.elapsed().as_secs_f64() * 1e3);
                    iterations.push(plan.info.iterations);
                    peaks.push(plan.peak_slip_deg);
                    previous = plan;
                }
                Err(e) => {
                    println!("{name}: step {step} failed: {e}");
                    break;
                }
            }
        }
        if std::env::var("SHOW_ITERATIONS").is_ok() {
            println!("{name}: iterations {iterations:?}");
        }
        if reference.is_empty() {
            reference = peaks.clone();
        }
        let worst = peaks
            .iter()
            .zip(&reference)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        let mut sorted = times.clone();
        sorted.sort_by(f64::total_cmp);
        let mut its = iterations.clone();
        its.sort();
        println!(
            "{name:12} n {:2} median {:6.1} ms max {:6.1} ms, iterations median {} max {}, worst |peak - tight| {:.4} deg",
            times.len(), sorted[sorted.len() / 2], sorted[sorted.len() - 1], its[its.len() / 2], its[its.len() - 1], worst
        );
    }
}

fn acceptable(tol: f64, iterations: i32) -> Vec<(String, IpoptOption)> {
    vec![
        ("acceptable_tol".into(), IpoptOption::Num(tol)),
        ("acceptable_iter".into(), IpoptOption::Int(iterations)),
        ("acceptable_constr_viol_tol".into(), IpoptOption::Num(1e-7)),
        ("acceptable_compl_inf_tol".into(), IpoptOption::Num(tol)),
        ("acceptable_dual_inf_tol".into(), IpoptOption::Num(1e10)),
    ]
}
