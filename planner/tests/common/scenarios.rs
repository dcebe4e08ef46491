//! Issue 15 §3's scenario list, shared by the test `no_local_optima` and
//! the bench `solve`: the README's results table, inside and outside
//! changes at radii 250-1000 m, straight roads and obstacle distances
//! 42-70 m, front-only and four-wheel, all at the seed's 35 m/s.

use cis_core::road::{LaneChangeSide, RoadSpec};

pub struct Scenario {
    pub name: &'static str,
    pub spec: RoadSpec,
    pub four_wheel: bool,
}

fn scenario(
    name: &'static str,
    radius_m: Option<f64>,
    side: LaneChangeSide,
    obstacle_m: f64,
    four_wheel: bool,
) -> Scenario {
    Scenario {
        name,
        spec: RoadSpec {
            radius_m,
            side,
            obstacle_m,
            ..RoadSpec::default()
        },
        four_wheel,
    }
}

/// The scenarios with a verified plan, by both solvers.
pub fn feasible() -> Vec<Scenario> {
    use LaneChangeSide::{Inside, Outside};
    vec![
        scenario(
            "seed (outside, r 500, 55 m)",
            Some(500.0),
            Outside,
            55.0,
            false,
        ),
        scenario("seed, four-wheel", Some(500.0), Outside, 55.0, true),
        scenario("straight, 55 m", None, Outside, 55.0, false),
        scenario("inside, r 500", Some(500.0), Inside, 55.0, false),
        scenario("inside, r 500, four-wheel", Some(500.0), Inside, 55.0, true),
        scenario("outside, r 250", Some(250.0), Outside, 55.0, false),
        scenario(
            "outside, r 250, four-wheel",
            Some(250.0),
            Outside,
            55.0,
            true,
        ),
        scenario("inside, r 250, 70 m", Some(250.0), Inside, 70.0, false),
        scenario(
            "inside, r 750, 60 m, four-wheel",
            Some(750.0),
            Inside,
            60.0,
            true,
        ),
        scenario("outside, r 1000", Some(1000.0), Outside, 55.0, false),
        scenario("inside, r 1000", Some(1000.0), Inside, 55.0, false),
        scenario("straight, 45 m", None, Outside, 45.0, false),
        scenario("straight, 70 m, four-wheel", None, Outside, 70.0, true),
        scenario("outside, r 500, 42 m", Some(500.0), Outside, 42.0, false),
        scenario("outside, r 500, 70 m", Some(500.0), Outside, 70.0, false),
        scenario("inside, r 500, 48 m", Some(500.0), Inside, 48.0, false),
    ]
}

/// The envelope's edge cell where the SQP once found no plan, then a local
/// optimum above IPOPT's (outside, r 500, 42.5 m).
pub fn envelope_edge() -> Scenario {
    scenario(
        "outside, r 500, 42.5 m",
        Some(500.0),
        LaneChangeSide::Outside,
        42.5,
        false,
    )
}

/// The results table's infeasible row: no verified plan by either solver.
pub fn infeasible() -> Scenario {
    scenario(
        "obstacle 12 m",
        Some(500.0),
        LaneChangeSide::Outside,
        12.0,
        false,
    )
}
