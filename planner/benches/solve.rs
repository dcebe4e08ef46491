//! Solve-time benchmark of the seed case: cold solves, warm re-solves along
//! the plan (the MPC loop), and the alternative formulations once each.
//! Reports medians and p99s. Run on one core, e.g.
//! `taskset -c 1 cargo bench -p cis-planner`.

use std::time::Instant;

#[path = "../tests/common/scenarios.rs"]
#[allow(dead_code)]
mod scenarios;

use cis_core::road::{generate, RoadSpec};
use cis_planner::{
    ConstraintForm, ObjectiveForm, Plan, PlanError, Planner, PlannerOptions, SolverKind, SEED_RHO,
};

fn percentile(samples: &mut [f64], q: f64) -> f64 {
    samples.sort_by(f64::total_cmp);
    cis_core::stats::nearest_rank(samples, q).unwrap_or(f64::NAN)
}

fn report(name: &str, times_ms: &mut [f64], iterations: &mut [f64], peak: f64) {
    let peak = if peak.is_nan() {
        "no plan".to_owned()
    } else {
        format!("peak {peak:.3} deg")
    };
    let n = times_ms.len();
    let (median, p99) = (percentile(times_ms, 0.5), percentile(times_ms, 0.99));
    let iters = percentile(iterations, 0.5);
    println!("{name:<50} n={n:<3} median {median:>8.1} ms  p99 {p99:>8.1} ms  median iterations {iters:>5.0}  {peak}");
}

fn main() {
    // `cargo bench` passes --bench; a filter argument is ignored.
    let samples: usize = std::env::var("CIS_BENCH_SAMPLES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(20);
    let base = PlannerOptions::default();
    if std::env::var_os("CIS_BENCH_DECISION_ONLY").is_some() {
        decision_latency(samples);
        decision_over_scenarios(samples);
        return;
    }
    scenario_list(&base, samples);
    if std::env::var_os("CIS_BENCH_SCENARIOS_ONLY").is_some() {
        return;
    }
    let scenario = generate(&RoadSpec::default(), &base.params).expect("seed scenario");
    // Both solvers in one run: compare their ratio, not absolute figures.
    for (label, solver) in [("sqp", SolverKind::Sqp), ("ipopt", SolverKind::Ipopt)] {
        let options = PlannerOptions {
            solver,
            ..base.clone()
        };
        cold_and_warm(label, &options, &scenario, samples);
        infeasible_cycle(label, &options, samples);
    }

    let variants = [
        (
            "sqp, cold, four-wheel steering",
            PlannerOptions {
                four_wheel: true,
                ..base.clone()
            },
        ),
        (
            "ipopt, cold, four-wheel steering",
            PlannerOptions {
                four_wheel: true,
                solver: SolverKind::Ipopt,
                ..base.clone()
            },
        ),
        (
            "ipopt, cold, KS edges (rho 80)",
            PlannerOptions {
                edge_constraints: ConstraintForm::Ks { rho: SEED_RHO },
                solver: SolverKind::Ipopt,
                ..base.clone()
            },
        ),
        (
            "ipopt, cold, KS objective, 3000 it",
            PlannerOptions {
                objective: ObjectiveForm::Ks { rho: SEED_RHO },
                solver: SolverKind::Ipopt,
                max_iterations: 3000,
                ..base.clone()
            },
        ),
    ];
    for (name, variant) in variants {
        let mut planner = Planner::new(variant).expect("planner");
        let started = Instant::now();
        let result = planner.solve(&scenario.initial_state, &scenario.tube, None);
        let ms = started.elapsed().as_secs_f64() * 1e3;
        match result {
            Ok(plan) => report(name, &mut [ms], &mut [plan.info.iterations as f64], plan.peak_slip_deg),
            Err(PlanError::Infeasible { rejected, status, .. }) => println!(
                "{name:<40} n=1   {ms:>8.1} ms  {} iterations, status {status}, NOT verified (peak {:.3} deg, {})",
                rejected.info.iterations,
                rejected.peak_slip_deg,
                rejected.verdict.largest_violation().map(|v| v.to_string()).unwrap_or_default()
            ),
            Err(e) => println!("{name:<40} failed: {e}"),
        }
    }
}

/// Cold solves of the seed, then warm re-solves: the state advanced 100 ms
/// along the previous plan, the previous plan shifted as the initial guess,
/// ten in a row along the manoeuvre (the MPC loop).
fn cold_and_warm(
    label: &str,
    options: &PlannerOptions,
    scenario: &cis_core::road::Scenario,
    samples: usize,
) {
    let mut planner = Planner::new(options.clone()).expect("planner");
    let (mut cold_ms, mut cold_iters) = (Vec::new(), Vec::new());
    let mut cold_plan: Option<Plan> = None;
    for _ in 0..samples {
        let started = Instant::now();
        let plan = planner
            .solve(&scenario.initial_state, &scenario.tube, None)
            .expect("cold solve");
        cold_ms.push(started.elapsed().as_secs_f64() * 1e3);
        cold_iters.push(plan.info.iterations as f64);
        cold_plan = Some(plan);
    }
    let cold_plan = cold_plan.expect("at least one sample");
    report(
        &format!("{label}, cold, epigraph"),
        &mut cold_ms,
        &mut cold_iters,
        cold_plan.peak_slip_deg,
    );
    let (mut warm_ms, mut warm_iters) = (Vec::new(), Vec::new());
    let mut peak = 0.0;
    for _ in 0..samples.div_ceil(10) {
        let mut previous = cold_plan.clone();
        for _ in 0..10 {
            let state = previous.states[10];
            let started = Instant::now();
            let plan = planner
                .solve(&state, &scenario.tube, Some(&previous))
                .expect("warm solve");
            warm_ms.push(started.elapsed().as_secs_f64() * 1e3);
            warm_iters.push(plan.info.iterations as f64);
            peak = plan.peak_slip_deg;
            previous = plan;
        }
    }
    report(
        &format!("{label}, warm re-solve, 100 ms later"),
        &mut warm_ms,
        &mut warm_iters,
        peak,
    );
}

/// One MPC cycle that meets an infeasible scenario (obstacle 12 m) with the
/// real-time 80 ms deadline: how long until it has commanded the fallback
/// (or the recovery plan).
fn infeasible_cycle(label: &str, options: &PlannerOptions, samples: usize) {
    let spec = RoadSpec {
        obstacle_m: 12.0,
        ..RoadSpec::default()
    };
    let close = generate(&spec, &options.params).expect("infeasible scenario");
    let deadline = PlannerOptions {
        max_solve_time: Some(std::time::Duration::from_millis(80)),
        ..options.clone()
    };
    let mut mpc = cis_planner::mpc::MpcController::new(Planner::new(deadline).expect("planner"));
    let (mut cycle_ms, mut iterations) = (Vec::new(), Vec::new());
    for _ in 0..samples {
        mpc.reset();
        let started = Instant::now();
        let decision = mpc.cycle(0, &close.initial_state, &close.tube, true);
        cycle_ms.push(started.elapsed().as_secs_f64() * 1e3);
        // No verified plan: the flagged recovery plan, or the fallback.
        use cis_core::wire::CommandKind::{Fallback, Recovery};
        assert!(
            matches!(decision.kind, Fallback | Recovery),
            "{:?}",
            decision.kind
        );
        iterations.push(decision.iterations as f64);
    }
    report(
        &format!("{label}, infeasible cycle -> fallback"),
        &mut cycle_ms,
        &mut iterations,
        f64::NAN,
    );
}

/// Cold SQP solves over issue 15's scenario list, each with a fresh
/// planner (nothing carried over between samples but the allocations).
fn scenario_list(base: &PlannerOptions, samples: usize) {
    let mut list = scenarios::feasible();
    list.push(scenarios::envelope_edge());
    for scenario in list {
        let options = PlannerOptions {
            four_wheel: scenario.four_wheel,
            ..base.clone()
        };
        let road = generate(&scenario.spec, &options.params).expect(scenario.name);
        let (mut times_ms, mut iterations) = (Vec::new(), Vec::new());
        let mut peak = f64::NAN;
        for _ in 0..samples {
            let mut planner = Planner::new(options.clone()).expect("planner");
            let started = Instant::now();
            let result = planner.solve(&road.initial_state, &road.tube, None);
            times_ms.push(started.elapsed().as_secs_f64() * 1e3);
            match result {
                Ok(plan) => {
                    iterations.push(plan.info.iterations as f64);
                    peak = plan.peak_slip_deg;
                }
                // Reported as "no plan", with the rejected solve's iterations.
                Err(PlanError::Infeasible { rejected, .. }) => {
                    iterations.push(rejected.info.iterations as f64);
                    peak = f64::NAN;
                }
                Err(e) => panic!("{}: {e}", scenario.name),
            }
        }
        report(
            &format!("sqp, cold, {}", scenario.name),
            &mut times_ms,
            &mut iterations,
            peak,
        );
    }
}

/// The decision's latency (issue 15): from the first tube with the
/// obstacle to the first command, with the outside and inside candidates
/// solved cold and verified in parallel (the planner process's defaults:
/// robust planning, the 80 ms real-time deadline), a fresh decider each
/// sample. The wire hop around it is not included (tens of microseconds).
fn decision_latency(samples: usize) {
    use cis_planner::closed_loop::{
        ControllerConfig, REAL_TIME_BUDGET, REAL_TIME_DEADLINE, REAL_TIME_DECISION_BUDGET,
    };
    use cis_planner::decider::{BrakingSettings, Decider};
    // The real-time process's bounds: its deadline and time budgets, with
    // and without the decision's cap on each candidate (the same run, so
    // compare the ratio).
    let config = ControllerConfig {
        deadline: Some(REAL_TIME_DEADLINE),
        time_budget: REAL_TIME_BUDGET,
        ..ControllerConfig::default()
    };
    let caps = [None, Some(REAL_TIME_DECISION_BUDGET)];
    for (obstacle_m, cap) in [55.0, 65.0]
        .into_iter()
        .flat_map(|m| caps.map(|cap| (m, cap)))
    {
        let mut times_ms = Vec::new();
        let mut decided = String::new();
        for _ in 0..samples {
            let road = RoadSpec {
                obstacle_m,
                ..RoadSpec::default()
            };
            let (message, outside) = two_candidates(&road, 0.0);
            let mut decider =
                Decider::new(|| config.build(), BrakingSettings::default()).expect("decider");
            decider.set_decision_time_budget(cap);
            let started = Instant::now();
            let result = decider.cycle(0, &outside.initial_state, &message);
            times_ms.push(started.elapsed().as_secs_f64() * 1e3);
            decided = format!(
                "{:?} {:?}; {}",
                result.record.decision,
                result.record.side,
                result
                    .record
                    .candidates
                    .iter()
                    .map(|c| format!(
                        "{:?} {:?} {:?} deg {} it",
                        c.side, c.status, c.peak_slip_deg, c.iterations
                    ))
                    .collect::<Vec<_>>()
                    .join(", ")
            );
        }
        let n = times_ms.len();
        let (median, p99) = (
            percentile(&mut times_ms, 0.5),
            percentile(&mut times_ms, 0.99),
        );
        println!(
            "decision, obstacle {obstacle_m} m, outside + inside in parallel, cap {cap:?}: n={n:<3} median {median:>8.1} ms  p99 {p99:>8.1} ms  ({decided})"
        );
    }
}

/// A decision's message: the outside and inside candidates of `road`'s
/// variant (its side ignored), the obstacle `travelled_m` closer.
fn two_candidates(
    road: &RoadSpec,
    travelled_m: f64,
) -> (cis_core::wire::TubeMsg, cis_core::road::Scenario) {
    use cis_core::road::LaneChangeSide;
    use cis_core::wire::{CandidateSide, CandidateTube, Header, ObstacleTrack, TubeMsg};
    let params = PlannerOptions::default().params;
    let variant = |side| {
        generate(
            &RoadSpec {
                side,
                ..road.clone()
            },
            &params,
        )
        .expect("scenario variant")
    };
    let (outside, inside) = (
        variant(LaneChangeSide::Outside),
        variant(LaneChangeSide::Inside),
    );
    let message = TubeMsg {
        header: Header {
            version: cis_core::wire::WIRE_VERSION,
            sequence: 0,
            publisher_id: 1,
            stamp_ns: 0,
        },
        tube: outside.tube.clone(),
        obstacle_present: true,
        cycle: 0,
        candidates: vec![
            CandidateTube {
                side: CandidateSide::Outside,
                tube: outside.tube.clone(),
            },
            CandidateTube {
                side: CandidateSide::Inside,
                tube: inside.tube,
            },
        ],
        obstacle: Some(ObstacleTrack::on_host_lane(
            &outside.spec,
            road.obstacle_m,
            travelled_m,
            0.0,
        )),
    };
    (message, outside)
}

/// The decision over issue 15's scenario list: each road of the list with
/// both neighbouring lanes as candidates, front-only or four-wheel as
/// listed, under the real-time process's bounds and the decision's cap.
/// The first cycle's latency (a fresh decider per sample), then one run of
/// ten cycles with the car moved by the planner's model under each command
/// (lockstep: a command acts at once), to see when the first verified
/// steering command comes when the first cycle gives none.
fn decision_over_scenarios(samples: usize) {
    use cis_planner::closed_loop::{
        ControllerConfig, REAL_TIME_BUDGET, REAL_TIME_DEADLINE, REAL_TIME_DECISION_BUDGET,
    };
    use cis_planner::decider::{BrakingSettings, Decider};
    let mut roads: Vec<(String, RoadSpec, bool)> = Vec::new();
    let mut list = scenarios::feasible();
    list.push(scenarios::envelope_edge());
    for scenario in list {
        let key = |spec: &RoadSpec| (spec.radius_m.map(f64::to_bits), spec.obstacle_m.to_bits());
        if roads
            .iter()
            .any(|(_, r, w)| key(r) == key(&scenario.spec) && *w == scenario.four_wheel)
        {
            continue;
        }
        let road = match scenario.spec.radius_m {
            Some(r) => format!("r {r}"),
            None => "straight".into(),
        };
        let steering = if scenario.four_wheel {
            ", four-wheel"
        } else {
            ""
        };
        roads.push((
            format!("{road}, {} m{steering}", scenario.spec.obstacle_m),
            scenario.spec,
            scenario.four_wheel,
        ));
    }
    let mut all_ms = Vec::new();
    for (name, road, four_wheel) in &roads {
        let config = ControllerConfig {
            four_wheel: *four_wheel,
            deadline: Some(REAL_TIME_DEADLINE),
            time_budget: REAL_TIME_BUDGET,
            ..ControllerConfig::default()
        };
        let new_decider = || {
            let mut decider =
                Decider::new(|| config.build(), BrakingSettings::default()).expect("decider");
            decider.set_decision_time_budget(Some(REAL_TIME_DECISION_BUDGET));
            decider
        };
        let (message, scenario) = two_candidates(road, 0.0);
        let mut times_ms = Vec::new();
        let mut first = String::new();
        for _ in 0..samples {
            let mut decider = new_decider();
            let started = Instant::now();
            let result = decider.cycle(0, &scenario.initial_state, &message);
            times_ms.push(started.elapsed().as_secs_f64() * 1e3);
            first = describe(&result.record);
        }
        all_ms.extend_from_slice(&times_ms);
        let later = cycles_to_steer(new_decider(), road, &scenario);
        let n = times_ms.len();
        let (median, p99) = (
            percentile(&mut times_ms, 0.5),
            percentile(&mut times_ms, 0.99),
        );
        println!(
            "decision over the list, {name:<24} n={n:<3} median {median:>6.1} ms  p99 {p99:>6.1} ms  first: {first}; {later}"
        );
    }
    let n = all_ms.len();
    let (median, p99) = (percentile(&mut all_ms, 0.5), percentile(&mut all_ms, 0.99));
    println!("decision over the list, all first cycles      n={n:<3} median {median:>6.1} ms  p99 {p99:>6.1} ms");
}

/// "steer Outside 2.653 deg (outside converged 7 it, inside ...)".
fn describe(record: &cis_core::wire::DecisionRecord) -> String {
    let candidates = record
        .candidates
        .iter()
        .map(|c| {
            let peak = c
                .peak_slip_deg
                .map(|p| format!(" {p:.3} deg"))
                .unwrap_or_default();
            let solve_ms = c.solve_ns as f64 * 1e-6;
            format!(
                "{:?} {:?}{peak} {} it {solve_ms:.1} ms",
                c.side, c.status, c.iterations
            )
        })
        .collect::<Vec<_>>()
        .join(", ");
    format!("{:?} {:?} ({candidates})", record.decision, record.side)
}

/// Runs ten cycles from the scenario's start, the car moved by the
/// planner's model under each cycle's command, and says at which cycle
/// the first verified steering plan came.
fn cycles_to_steer(
    mut decider: cis_planner::decider::Decider,
    road: &RoadSpec,
    scenario: &cis_core::road::Scenario,
) -> String {
    use cis_core::wire::{CommandKind, DecisionKind};
    let options = PlannerOptions::default();
    let horizon = options.horizon;
    // CIS_BENCH_TRACE=1 prints every cycle's command and candidates.
    let trace = std::env::var_os("CIS_BENCH_TRACE").is_some();
    let mut state = scenario.initial_state;
    for cycle in 0..10u64 {
        let travelled_m = state[cis_core::state::U] * cycle as f64 * horizon.interval_s();
        let (mut message, _) = two_candidates(road, travelled_m);
        // This cycle's tube: the braking check counts no planning ahead.
        message.cycle = cycle;
        message.header.sequence = cycle;
        let result = decider.cycle(cycle, &state, &message);
        if trace {
            println!(
                "  cycle {cycle}: {:?} {} | {}",
                result.command.kind,
                describe(&result.record),
                result.command.failure.as_deref().unwrap_or("")
            );
        }
        if result.record.decision == DecisionKind::Steer && result.command.kind == CommandKind::Plan
        {
            return format!(
                "first verified steer at cycle {cycle}: {}",
                describe(&result.record)
            );
        }
        for _ in 0..horizon.steps_per_interval {
            state = cis_core::rk4::step(
                &options.params,
                &state,
                &result.command.rates,
                horizon.step_s(),
            );
        }
    }
    "no verified steer in 10 cycles".into()
}
