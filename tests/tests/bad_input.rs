//! Bad input gets a typed error with a clear message, never a panic.

use cis_core::road::{generate, RoadSpec};
use cis_core::{DrivableTube, TubeError};
use cis_planner::{PlanError, Planner, PlannerOptions};

fn seed() -> (cis_core::StateVector, DrivableTube) {
    let s = generate(&RoadSpec::default(), &PlannerOptions::default().params).unwrap();
    (s.initial_state, s.tube)
}

fn solve(state: &cis_core::StateVector, tube: &DrivableTube) -> PlanError {
    Planner::new(PlannerOptions::default())
        .unwrap()
        .solve(state, tube, None)
        .unwrap_err()
}

#[test]
fn non_finite_states_are_rejected() {
    let (state, tube) = seed();
    for (index, value) in [(1, f64::NAN), (4, f64::INFINITY), (3, -5.0)] {
        let mut bad = state;
        bad[index] = value;
        let err = solve(&bad, &tube);
        assert!(matches!(err, PlanError::InvalidState(_)), "{err}");
        assert!(err.to_string().contains("state"), "{err}");
    }
}

#[test]
fn a_start_outside_the_tube_is_rejected() {
    let (mut state, tube) = seed();
    state[1] = 6.0; // beyond the left edge at 4.1 m
    let err = solve(&state, &tube);
    assert!(
        matches!(err, PlanError::InvalidTube(TubeError::StartOutside { .. })),
        "{err}"
    );
    assert!(err.to_string().contains("outside the tube"), "{err}");
}

#[test]
fn self_intersecting_tube_is_rejected() {
    let (state, mut tube) = seed();
    // Drag one far-ahead left point across the right boundary.
    let k = 60;
    tube.left[k] = [tube.right[k - 3][0], tube.right[k - 3][1] - 2.0];
    let err = solve(&state, &tube);
    assert!(
        matches!(
            err,
            PlanError::InvalidTube(
                TubeError::SelfIntersecting { .. }
                    | TubeError::Folded { .. }
                    | TubeError::Branching { .. }
            )
        ),
        "{err}"
    );
}

#[test]
fn branching_tube_is_rejected() {
    let (state, mut tube) = seed();
    // Fan the right boundary back behind the left one: the cross edges cross.
    let k = 40;
    tube.right[k][0] -= 15.0;
    let err = solve(&state, &tube);
    assert!(
        matches!(
            err,
            PlanError::InvalidTube(
                TubeError::Branching { .. } | TubeError::SelfIntersecting { .. }
            )
        ),
        "{err}"
    );
}

#[test]
fn too_few_quadrangles_and_too_short_tubes_are_rejected() {
    let (state, tube) = seed();
    let tiny = DrivableTube {
        left: tube.left[..2].to_vec(),
        right: tube.right[..2].to_vec(),
        target_lane: tube.target_lane,
    };
    assert!(matches!(
        solve(&state, &tiny),
        PlanError::InvalidTube(TubeError::TooFewQuadrangles { quadrangles: 1 })
    ));
    let short = DrivableTube {
        left: tube.left[..40].to_vec(),
        right: tube.right[..40].to_vec(),
        target_lane: tube.target_lane,
    };
    let err = solve(&state, &short);
    assert!(
        matches!(err, PlanError::InvalidTube(TubeError::TooShort { .. })),
        "{err}"
    );
    assert!(err.to_string().contains("horizon needs"), "{err}");
}

#[test]
fn non_finite_and_swapped_tubes_are_rejected() {
    let (state, tube) = seed();
    let mut nan = tube.clone();
    nan.right[7][1] = f64::NAN;
    assert!(matches!(
        solve(&state, &nan),
        PlanError::InvalidTube(TubeError::NotFinite { index: 7, .. })
    ));
    let swapped = DrivableTube {
        left: tube.right.clone(),
        right: tube.left.clone(),
        target_lane: tube.target_lane,
    };
    assert!(matches!(
        solve(&state, &swapped),
        PlanError::InvalidTube(TubeError::SwappedSides)
    ));
}
