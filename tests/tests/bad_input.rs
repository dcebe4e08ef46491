//! Bad input gets a typed error with a clear message, never a panic.

use cis_core::road::{generate, RoadSpec};
use cis_core::{DrivableTube, TubeError};
use cis_planner::{PlanError, Planner, PlannerOptions};
use cis_tests::fault::FaultRow;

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
    let mut row = FaultRow::new("bad state: NaN, infinity, speed <= 0");
    let (state, tube) = seed();
    let mut errors = Vec::new();
    for (index, value) in [(1, f64::NAN), (4, f64::INFINITY), (3, -5.0)] {
        let mut bad = state;
        bad[index] = value;
        let err = solve(&bad, &tube);
        assert!(matches!(err, PlanError::InvalidState(_)), "{err}");
        assert!(err.to_string().contains("state"), "{err}");
        errors.push(format!("\"{err}\""));
    }
    row.behaviour = format!("typed errors: {}", errors.join("; "));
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
    let mut row = FaultRow::new("bad tube: self-intersecting");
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
    row.behaviour = format!("typed error: \"{err}\"");
}

#[test]
fn branching_tube_is_rejected() {
    let mut row = FaultRow::new("bad tube: branching");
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
    row.behaviour = format!("typed error: \"{err}\"");
}

#[test]
fn too_few_quadrangles_and_too_short_tubes_are_rejected() {
    let mut row = FaultRow::new("bad tube: too short for the horizon");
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
    row.behaviour = format!("typed error: \"{err}\"");
}

#[test]
fn non_finite_and_swapped_tubes_are_rejected() {
    let mut row = FaultRow::new("bad tube: NaN corner, left and right swapped");
    let (state, tube) = seed();
    let mut nan = tube.clone();
    nan.right[7][1] = f64::NAN;
    let nan_err = solve(&state, &nan);
    assert!(matches!(
        nan_err,
        PlanError::InvalidTube(TubeError::NotFinite { index: 7, .. })
    ));
    let swapped = DrivableTube {
        left: tube.right.clone(),
        right: tube.left.clone(),
        target_lane: tube.target_lane,
    };
    let swapped_err = solve(&state, &swapped);
    assert!(matches!(
        swapped_err,
        PlanError::InvalidTube(TubeError::SwappedSides)
    ));
    row.behaviour = format!("typed errors: \"{nan_err}\"; \"{swapped_err}\"");
}

#[test]
fn zero_length_and_too_many_quadrangles_are_rejected() {
    let mut row = FaultRow::new("bad tube: zero-length quadrangle, too many quadrangles");
    let (state, tube) = seed();
    // Both sides stop for one quadrangle (only one side may, at a transition).
    let mut zero = tube.clone();
    zero.left[30] = zero.left[29];
    zero.right[30] = zero.right[29];
    let zero_err = solve(&state, &zero);
    assert!(
        matches!(
            zero_err,
            PlanError::InvalidTube(TubeError::ZeroLengthQuadrangle { quadrangle: 29, .. })
        ),
        "{zero_err}"
    );
    // More quadrangles than the planner accepts (the default maximum).
    let max = cis_core::tube::DEFAULT_MAX_QUADRANGLES;
    let step = |p: [f64; 2], k: usize| [p[0] + 0.05 * k as f64, p[1]];
    let long = DrivableTube {
        left: (0..max + 2).map(|k| step([0.0, 3.0], k)).collect(),
        right: (0..max + 2).map(|k| step([0.0, -3.0], k)).collect(),
        target_lane: tube.target_lane,
    };
    let long_err = solve(&state, &long);
    assert!(
        matches!(
            long_err,
            PlanError::InvalidTube(TubeError::TooManyQuadrangles { quadrangles, max: m })
                if quadrangles == max + 1 && m == max
        ),
        "{long_err}"
    );
    row.behaviour = format!("typed errors: \"{zero_err}\"; \"{long_err}\"");
}

#[test]
fn a_failed_planner_start_keeps_the_last_audit() {
    let mut row = FaultRow::new("planner started with bad values (--deadline nan, -5)");
    let processes = cis_tests::Processes::new("audit-kept");
    let previous = "{\"cycle\":0}\n";
    std::fs::write(processes.dir.join("audit.jsonl"), previous).unwrap();
    let mut messages = Vec::new();
    for (flag, value) in [
        ("--deadline", "nan"),
        ("--deadline", "-5"),
        ("--max-state-age", "-1"),
    ] {
        let out = processes
            .command("planner")
            .args(["--lockstep", "--audit", "audit.jsonl", flag, value])
            .output()
            .expect("run planner");
        let stderr = String::from_utf8_lossy(&out.stderr).trim().to_owned();
        assert_eq!(out.status.code(), Some(2), "{flag} {value}: {stderr}");
        // The value as the user typed it (NaN prints in Rust's spelling).
        let typed = stderr.to_lowercase().contains(&value.to_lowercase());
        assert!(stderr.contains(flag) && typed, "{stderr}");
        // Validated before the audit file was touched: the last run's audit stays.
        assert_eq!(processes.read("audit.jsonl"), previous, "{flag} {value}");
        messages.push(format!("\"{stderr}\""));
    }
    row.behaviour = format!(
        "refused at start, exit 2, the previous audit file kept whole: {}",
        messages.join("; ")
    );
}
