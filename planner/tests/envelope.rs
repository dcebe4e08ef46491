//! The CIS envelope through the library: the seed's point sits where the
//! paper puts it, a far obstacle is left to the brakes, and the parallel
//! run puts every cell where the grid says.

use cis_core::braking::DEFAULT_DELAY_S;
use cis_core::road::LaneChangeSide;
use cis_planner::envelope::{
    braking_boundary_m, run_envelope, solve_cell, CellSetup, Grid, MapKey,
};

fn setup() -> CellSetup {
    CellSetup::seed(1.0, DEFAULT_DELAY_S).expect("the seed's set-up")
}

#[test]
fn the_seed_point_is_inside_the_braking_distance_but_steering_is_feasible() {
    let setup = setup();
    let mut planner = setup.planner(false).expect("planner");
    let road = (Some(500.0), LaneChangeSide::Outside);
    let cell = solve_cell(&mut planner, &setup, road, 55.0, 35.0).expect("cell");
    // Braking alone does not avoid it: 0.2 s at 35 m/s plus, with w = u^2
    // and A = 0.8 * 9.81, asin(w / (500 A)) * 500 / 2 m on the curve (the
    // lane's lateral acceleration first), from a front bumper 2.46 m
    // ahead of the CG.
    assert!(!cell.braking.avoids, "{:?}", cell.braking);
    let full = 0.8 * 9.81;
    let needed_m = 35.0 * DEFAULT_DELAY_S + (35.0f64 * 35.0 / (500.0 * full)).asin() * 250.0;
    assert!((cell.braking.margin_m - (55.0 - 2.46 - needed_m)).abs() < 1e-9);
    assert!(braking_boundary_m(&setup, Some(500.0), 35.0).unwrap() > 55.0);
    // More than on a straight road (7 + 78.05 m).
    let straight_m = braking_boundary_m(&setup, None, 35.0).unwrap();
    assert!((straight_m - (2.46 + 85.046)).abs() < 1e-3, "{straight_m}");
    assert!(needed_m > straight_m - 2.46 + 1.0, "{needed_m}");
    // Steering is: the verifier accepts the plan, below the paper's "about 3 degrees".
    assert!(cell.feasible, "{cell:?}");
    let peak = cell.peak_slip_deg.expect("a verified plan's peak");
    assert!(peak > 0.0 && peak < 3.0, "{peak}");
}

#[test]
fn a_far_obstacle_is_avoided_by_braking() {
    let setup = setup();
    let mut planner = setup.planner(false).expect("planner");
    let road = (Some(500.0), LaneChangeSide::Outside);
    let cell = solve_cell(&mut planner, &setup, road, 100.0, 20.0).expect("cell");
    assert!(cell.braking.avoids, "{:?}", cell.braking);
    // 100 - 2.46 - (20 * 0.2 + 250 asin(400 / (500 * 7.848))) = 68.01 m to
    // spare (68.06 m on a straight road: at 20 m/s the curve takes little).
    let needed_m = 4.0 + (400.0f64 / (500.0 * 0.8 * 9.81)).asin() * 250.0;
    assert!(
        (cell.braking.margin_m - (100.0 - 2.46 - needed_m)).abs() < 1e-9,
        "{:?}",
        cell.braking
    );
    assert!(
        (cell.braking.margin_m - 68.01).abs() < 0.01,
        "{:?}",
        cell.braking
    );
    assert!(braking_boundary_m(&setup, Some(500.0), 20.0).unwrap() < 100.0);
}

#[test]
fn the_parallel_run_puts_every_cell_in_its_place() {
    let setup = setup();
    let grid = Grid {
        distances_m: vec![30.0, 55.0],
        speeds_m_s: vec![30.0, 35.0],
    };
    let maps = [MapKey {
        radius_m: Some(500.0),
        side: LaneChangeSide::Outside,
        four_wheel: false,
    }];
    let done = std::sync::atomic::AtomicUsize::new(0);
    let progress = |_: &cis_planner::envelope::CellResult| {
        done.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    };
    let result = run_envelope(&setup, &maps, &grid, 2, &progress).expect("envelope");
    assert_eq!(done.into_inner(), 4);
    assert_eq!(result.len(), 1);
    let cells = &result[0].cells;
    let places: Vec<(f64, f64)> = cells.iter().map(|c| (c.distance_m, c.speed_m_s)).collect();
    assert_eq!(
        places,
        [(30.0, 30.0), (55.0, 30.0), (30.0, 35.0), (55.0, 35.0)]
    );
    // Plans stop existing well before 30 m at these speeds; 55 m has one.
    assert!(!cells[0].feasible && !cells[2].feasible, "{cells:?}");
    assert!(cells[0].peak_slip_deg.is_none() && cells[0].reason.is_some());
    assert!(cells[1].feasible && cells[3].feasible, "{cells:?}");
    // A lone solve of a cell gives what the parallel run gave.
    let mut planner = setup.planner(false).unwrap();
    let alone = solve_cell(
        &mut planner,
        &setup,
        (Some(500.0), LaneChangeSide::Outside),
        55.0,
        35.0,
    )
    .unwrap();
    assert_eq!(alone.feasible, cells[3].feasible);
    assert_eq!(alone.peak_slip_deg, cells[3].peak_slip_deg);
}

#[test]
fn the_decision_at_the_seed_is_to_steer_and_far_away_to_brake() {
    use cis_core::road::{generate, RoadSpec};
    use cis_planner::decision::{decide, Candidate, Decision};
    let setup = setup();
    let mut planner = setup.planner(false).expect("planner");
    let candidates_at = |planner: &mut cis_planner::Planner, distance_m: f64, speed_m_s: f64| {
        [LaneChangeSide::Outside, LaneChangeSide::Inside].map(|side| {
            let spec = RoadSpec {
                side,
                obstacle_m: distance_m,
                ..RoadSpec::default()
            }
            .at_speed(speed_m_s, 3.0);
            let scenario = generate(&spec, &planner.options().params).expect("scenario");
            let result = planner.solve(&scenario.initial_state, &scenario.tube, None);
            Candidate::from_result(side, &result)
        })
    };
    let road = (Some(500.0), LaneChangeSide::Outside);
    let seed = solve_cell(&mut planner, &setup, road, 55.0, 35.0).expect("cell");
    let candidates = candidates_at(&mut planner, 55.0, 35.0);
    assert!(candidates.iter().all(|c| c.verified), "{candidates:?}");
    // Both lanes have verified plans; the outside one keeps more grip.
    match decide(&seed.braking, &candidates, None) {
        Decision::Steer {
            side,
            peak_slip_deg,
        } => {
            assert_eq!(side, LaneChangeSide::Outside);
            assert!(peak_slip_deg < candidates[1].peak_slip_deg);
        }
        other => panic!("expected to steer, got {other:?}"),
    }
    let far = solve_cell(&mut planner, &setup, road, 100.0, 20.0).expect("cell");
    let candidates = candidates_at(&mut planner, 100.0, 20.0);
    assert_eq!(decide(&far.braking, &candidates, None), Decision::Brake);
    // Too close for anything: full braking, flagged.
    let near = solve_cell(&mut planner, &setup, road, 30.0, 35.0).expect("cell");
    let candidates = candidates_at(&mut planner, 30.0, 35.0);
    assert!(matches!(
        decide(&near.braking, &candidates, None),
        Decision::NoneFeasible {
            least_violation: Some(_)
        }
    ));
}
