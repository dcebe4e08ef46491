//! The exact first derivatives of the OCP (forward sensitivities through
//! RK4) against central finite differences, for every formulation.

use cis_core::road::{generate, RoadSpec};
use cis_core::steady::steady_cornering;
use cis_planner::ocp::eval::{
    constraints, jacobian, objective, objective_gradient, ProblemData, Workspace,
};
use cis_planner::ocp::layout::Layout;
use cis_planner::{ConstraintForm, ObjectiveForm, PlannerOptions, RobustOptions};

fn check(options: PlannerOptions) {
    check_layout(&options, Layout::new(&options));
}

fn check_layout(options: &PlannerOptions, layout: Layout) {
    let options = options.clone();
    let scenario = generate(&RoadSpec::default(), &options.params).unwrap();
    let terminal = steady_cornering(
        &options.params,
        35.0,
        scenario.tube.target_lane.curvature_1_m(),
    )
    .unwrap();
    let mut data = ProblemData::new(
        &options,
        scenario.initial_state,
        scenario.tube.clone(),
        terminal,
    );
    // A lagged actuator starts mid-motion, so its carried rate matters too.
    data.actuator.start_rates = [0.05, -0.02];
    let mut ws = Workspace::new(&layout);
    // A generic point: a left-right steering pattern and, for the epigraph, s.
    let mut x: Vec<f64> = (0..layout.variables)
        .map(|i| 0.05 * ((i as f64) * 0.7).sin())
        .collect();
    if layout.epigraph {
        x[layout.epigraph_column()] = 3.0;
    }
    let (m, nnz) = (layout.constraints, layout.jacobian_nonzeros());
    let (mut rows, mut cols) = (vec![0; nnz], vec![0; nnz]);
    layout.structure(&mut rows, &mut cols);
    let mut values = vec![0.0; nnz];
    assert!(jacobian(&layout, &data, &mut ws, &x, &mut values));
    let mut dense = vec![vec![0.0; layout.variables]; m];
    for k in 0..nnz {
        dense[rows[k] as usize][cols[k] as usize] += values[k];
    }
    let mut gradient = vec![0.0; layout.variables];
    assert!(objective_gradient(
        &layout,
        &data,
        &mut ws,
        &x,
        &mut gradient
    ));

    let h = 1e-6;
    let (mut g_plus, mut g_minus) = (vec![0.0; m], vec![0.0; m]);
    let mut worst: f64 = 0.0;
    for j in 0..layout.variables {
        let (mut xp, mut xm) = (x.clone(), x.clone());
        xp[j] += h;
        xm[j] -= h;
        assert!(constraints(&layout, &data, &mut ws, &xp, &mut g_plus));
        let f_plus = objective(&layout, &data, &mut ws, &xp).unwrap();
        assert!(constraints(&layout, &data, &mut ws, &xm, &mut g_minus));
        let f_minus = objective(&layout, &data, &mut ws, &xm).unwrap();
        for i in 0..m {
            let numeric = (g_plus[i] - g_minus[i]) / (2.0 * h);
            let error = (dense[i][j] - numeric).abs() / numeric.abs().max(1.0);
            worst = worst.max(error);
            assert!(
                error < 1e-5,
                "row {i} col {j}: exact {} vs finite difference {numeric}",
                dense[i][j]
            );
        }
        let numeric = (f_plus - f_minus) / (2.0 * h);
        assert!(
            (gradient[j] - numeric).abs() < 1e-5 * numeric.abs().max(1.0),
            "objective col {j}: {} vs {numeric}",
            gradient[j]
        );
    }
    assert!(worst < 1e-5);
}

#[test]
fn epigraph_per_point_front_only() {
    check(PlannerOptions::default());
}

#[test]
fn epigraph_per_point_four_wheel() {
    check(PlannerOptions {
        four_wheel: true,
        ..PlannerOptions::default()
    });
}

#[test]
fn ks_objective_with_ks_constraints() {
    check(PlannerOptions {
        objective: ObjectiveForm::Ks { rho: 80.0 },
        slip_constraints: ConstraintForm::Ks { rho: 80.0 },
        edge_constraints: ConstraintForm::Ks { rho: 80.0 },
        ..PlannerOptions::default()
    });
}

#[test]
fn ks_objective_with_per_point_constraints_four_wheel() {
    check(PlannerOptions {
        objective: ObjectiveForm::Ks { rho: 80.0 },
        four_wheel: true,
        ..PlannerOptions::default()
    });
}

#[test]
fn epigraph_with_per_interval_ks_rows() {
    check(PlannerOptions {
        slip_constraints: ConstraintForm::KsPerInterval { rho: 80.0 },
        edge_constraints: ConstraintForm::KsPerInterval { rho: 80.0 },
        ..PlannerOptions::default()
    });
    check(PlannerOptions {
        four_wheel: true,
        objective: ObjectiveForm::Ks { rho: 80.0 },
        slip_constraints: ConstraintForm::KsPerInterval { rho: 80.0 },
        edge_constraints: ConstraintForm::KsPerInterval { rho: 80.0 },
        ..PlannerOptions::default()
    });
}

#[test]
fn a_working_set_of_points_keeps_the_derivatives_exact() {
    let options = PlannerOptions::default();
    let selected: Vec<bool> = (0..=300)
        .map(|p| p % 3 == 0 || (100..140).contains(&p))
        .collect();
    let layout = Layout::with_points(&options, &selected);
    assert!(!layout.has_all_points());
    assert!(layout.constraints < Layout::new(&options).constraints);
    check_layout(&options, layout);
}

#[test]
fn actuator_lag_and_tube_margin_keep_the_derivatives_exact() {
    let robust = RobustOptions {
        tube_margin_m: 0.1,
        margin_growth_s: 0.5,
        actuator_lag_s: 0.05,
        ..RobustOptions::OFF
    };
    for four_wheel in [false, true] {
        check(PlannerOptions {
            four_wheel,
            robust,
            ..PlannerOptions::default()
        });
    }
    check(PlannerOptions {
        objective: ObjectiveForm::Ks { rho: 80.0 },
        slip_constraints: ConstraintForm::KsPerInterval { rho: 80.0 },
        edge_constraints: ConstraintForm::KsPerInterval { rho: 80.0 },
        robust,
        ..PlannerOptions::default()
    });
}
