//! Property tests of tube generation and validation: every generated tube
//! is valid, and any mutation of one is either valid or rejected with a
//! typed error, never a panic.

use cis_core::road::{generate, plain_road, LaneChangeSide, RoadSpec, Turn};
use cis_core::tube::DEFAULT_MAX_QUADRANGLES;
use cis_core::{DrivableTube, VehicleParams};
use proptest::prelude::*;

fn spec() -> impl Strategy<Value = RoadSpec> {
    (
        prop_oneof![Just(None), (250.0f64..3000.0).prop_map(Some)],
        prop_oneof![Just(Turn::Right), Just(Turn::Left)],
        prop_oneof![Just(LaneChangeSide::Outside), Just(LaneChangeSide::Inside)],
        3.0f64..4.5,
        20.0f64..120.0,
        0.5f64..5.0,
    )
        .prop_map(
            |(radius_m, turn, side, lane_width_m, obstacle_m, step_m)| RoadSpec {
                radius_m,
                turn,
                side,
                lane_width_m,
                obstacle_m,
                step_m,
                end_m: obstacle_m + 150.0,
                ..RoadSpec::default()
            },
        )
}

#[derive(Debug, Clone)]
enum Mutation {
    Move {
        left: bool,
        index: usize,
        dx: f64,
        dy: f64,
    },
    Set {
        left: bool,
        index: usize,
        value: f64,
    },
    Remove {
        index: usize,
    },
    Duplicate {
        index: usize,
    },
    Swap,
    Truncate {
        keep: usize,
    },
}

fn mutation() -> impl Strategy<Value = Mutation> {
    let special = prop_oneof![
        Just(f64::NAN),
        Just(f64::INFINITY),
        Just(-f64::INFINITY),
        Just(0.0),
        Just(1e300)
    ];
    prop_oneof![
        (any::<bool>(), 0usize..400, -20.0f64..20.0, -20.0f64..20.0).prop_map(
            |(left, index, dx, dy)| Mutation::Move {
                left,
                index,
                dx,
                dy
            }
        ),
        (any::<bool>(), 0usize..400, special).prop_map(|(left, index, value)| Mutation::Set {
            left,
            index,
            value
        }),
        (0usize..400).prop_map(|index| Mutation::Remove { index }),
        (0usize..400).prop_map(|index| Mutation::Duplicate { index }),
        Just(Mutation::Swap),
        (0usize..8).prop_map(|keep| Mutation::Truncate { keep }),
    ]
}

fn apply(tube: &mut DrivableTube, m: &Mutation) {
    // Earlier mutations may leave the sides of different lengths (that is a
    // case validation must catch): index each side by its own length.
    match *m {
        Mutation::Move {
            left,
            index,
            dx,
            dy,
        } => {
            let side = if left {
                &mut tube.left
            } else {
                &mut tube.right
            };
            let n = side.len();
            if let Some(p) = side.get_mut(index % n.max(1)) {
                p[0] += dx;
                p[1] += dy;
            }
        }
        Mutation::Set { left, index, value } => {
            let side = if left {
                &mut tube.left
            } else {
                &mut tube.right
            };
            let n = side.len();
            if let Some(p) = side.get_mut(index % n.max(1)) {
                p[index % 2] = value;
            }
        }
        Mutation::Remove { index } => {
            let n = tube.left.len();
            if n > 0 {
                tube.left.remove(index % n);
            }
        }
        Mutation::Duplicate { index } => {
            let n = tube.left.len().min(tube.right.len());
            if n > 0 {
                let i = index % n;
                let p = tube.right[i];
                tube.right.insert(i, p);
                let q = tube.left[i];
                tube.left.insert(i, q);
            }
        }
        Mutation::Swap => std::mem::swap(&mut tube.left, &mut tube.right),
        Mutation::Truncate { keep } => {
            tube.left.truncate(keep);
            tube.right.truncate(keep);
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn generated_tubes_are_valid(spec in spec()) {
        let scenario = generate(&spec, &VehicleParams::default()).unwrap();
        prop_assert!(scenario.tube.validate(DEFAULT_MAX_QUADRANGLES).is_ok());
        prop_assert!(plain_road(&spec).unwrap().validate(DEFAULT_MAX_QUADRANGLES).is_ok());
        prop_assert!(scenario.tube.check_start([0.0, 0.0], 35.0 * 3.0, 0.0).is_ok());
    }

    #[test]
    fn mutated_tubes_pass_or_fail_cleanly(spec in spec(), mutations in prop::collection::vec(mutation(), 1..4)) {
        let mut tube = generate(&spec, &VehicleParams::default()).unwrap().tube;
        for m in &mutations {
            if tube.left.is_empty() || tube.right.is_empty() {
                break;
            }
            apply(&mut tube, m);
        }
        // Either outcome is fine; a panic fails the test.
        match tube.validate(DEFAULT_MAX_QUADRANGLES) {
            Ok(()) => {
                let _ = tube.check_start([0.0, 0.0], 105.0, 0.0);
            }
            Err(error) => prop_assert!(!error.to_string().is_empty()),
        }
    }
}
