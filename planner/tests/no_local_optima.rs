//! Issue 15 §3, no local optima: on every scenario of the list
//! (`common/scenarios.rs`) the SQP's own verified peak is within 0.01 deg
//! of IPOPT's on the same problem, and where IPOPT finds no plan neither
//! does the SQP. Both solvers run for real, cold, as `cis plan --robust off`.

mod common;

use cis_core::road::generate;
use cis_planner::{Plan, PlanError, Planner, PlannerOptions, SolvedBy, SolverKind};
use common::scenarios::{self, Scenario};

/// Issue 15's bound on the peak's distance from IPOPT's, degrees.
const PEAK_AGREEMENT_DEG: f64 = 0.01;

fn solve(scenario: &Scenario, solver: SolverKind) -> Result<Plan, PlanError> {
    let options = PlannerOptions::builder()
        .solver(solver)
        .four_wheel(scenario.four_wheel)
        .build();
    let road = generate(&scenario.spec, &options.params).expect(scenario.name);
    Planner::new(options)
        .unwrap()
        .solve(&road.initial_state, &road.tube, None)
}

/// Both verified peaks; panics, naming the scenario, if either has no
/// verified plan or the SQP's came from its IPOPT fallback.
fn verified_peaks(scenario: &Scenario) -> (f64, f64) {
    let name = scenario.name;
    let sqp = solve(scenario, SolverKind::Sqp)
        .unwrap_or_else(|e| panic!("{name}: the SQP found no verified plan: {e}"));
    assert!(sqp.feasible(), "{name}: {:?}", sqp.verdict);
    assert_eq!(
        sqp.info.solved_by,
        SolvedBy::Sqp,
        "{name}: the fallback solved it"
    );
    let ipopt = solve(scenario, SolverKind::Ipopt)
        .unwrap_or_else(|e| panic!("{name}: IPOPT found no verified plan: {e}"));
    assert!(ipopt.feasible(), "{name}: {:?}", ipopt.verdict);
    (sqp.peak_slip_deg, ipopt.peak_slip_deg)
}

#[test]
fn the_sqp_reaches_ipopts_peak_on_every_scenario() {
    let mut misses = Vec::new();
    for scenario in scenarios::feasible() {
        let (sqp, ipopt) = verified_peaks(&scenario);
        // Above IPOPT by more than the bound is a local optimum; below it,
        // IPOPT's.
        if (sqp - ipopt).abs() > PEAK_AGREEMENT_DEG {
            misses.push(format!(
                "{}: SQP {sqp:.4} vs IPOPT {ipopt:.4} deg",
                scenario.name
            ));
        }
    }
    assert!(misses.is_empty(), "peaks apart: {misses:#?}");
}

/// Where the results table has no plan (obstacle 12 m), the SQP says
/// infeasible by itself, and IPOPT's point is rejected too.
#[test]
fn neither_solver_verifies_a_plan_where_none_exists() {
    let scenario = scenarios::infeasible();
    for solver in [SolverKind::Sqp, SolverKind::Ipopt] {
        match solve(&scenario, solver) {
            Err(PlanError::Infeasible { rejected, .. }) => {
                assert!(!rejected.feasible(), "{solver:?}");
                if solver == SolverKind::Sqp {
                    assert_eq!(rejected.info.solved_by, SolvedBy::Sqp);
                }
            }
            other => panic!(
                "{solver:?}: expected no plan, got {:?}",
                other.map(|p| p.peak_slip_deg)
            ),
        }
    }
}

/// The envelope's edge cell (outside, 35 m/s, 42.5 m): the SQP used to call
/// it infeasible while IPOPT verified a plan, then (a larger penalty on the
/// trust region's boundary) stopped at a local optimum 0.46 deg above it.
#[test]
fn the_sqp_reaches_ipopts_peak_at_the_envelopes_edge() {
    let (sqp, ipopt) = verified_peaks(&scenarios::envelope_edge());
    assert!(
        (sqp - ipopt).abs() <= PEAK_AGREEMENT_DEG,
        "SQP {sqp} vs IPOPT {ipopt} deg"
    );
}
