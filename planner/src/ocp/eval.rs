//! Evaluation of the OCP (15) by single shooting: RK4 maps the controls to
//! the trajectory, and forward sensitivities through the same RK4 steps give
//! the exact Jacobian. Two cached passes: values (cheap, also used by the
//! line search) and derivatives (on demand). Buffers are allocated once per
//! layout; a solve allocates nothing in its loop.

use cis_core::actuator::{ActuatorModel, LagStep};
use cis_core::lane::TerminalResiduals;
use cis_core::model::{slip_angle_gradient, slip_angles_rad};
use cis_core::rk4;
use cis_core::state::{StateVector, SteeringRates, DELTA_F, DELTA_R, NX, OMEGA, V, X, Y};
use cis_core::steady::SteadyCornering;
use cis_core::tube::{EdgeDistances, Station};
use cis_core::{DrivableTube, VehicleParams};

use super::ks::KsAggregate;
use super::layout::{EdgeRows, Layout, SlipRows};
use crate::options::{ConstraintForm, ObjectiveForm, PlannerOptions};

/// The data of one OCP instance.
#[derive(Debug, Clone)]
pub struct ProblemData {
    pub params: VehicleParams,
    pub initial_state: StateVector,
    /// The steering actuator between the controls (commanded rates) and
    /// the rates that move the wheels, with its rates at the start.
    pub actuator: ActuatorModel,
    /// Added to both edge distances at each integration point (0..=points):
    /// positive tightens the tube (back-off), negative relaxes it (recovery).
    pub edge_offset_m: Vec<f64>,
    pub tube: DrivableTube,
    pub terminal: SteadyCornering,
    pub step_s: f64,
    pub interval_s: f64,
    pub slip_limit_deg: f64,
    pub objective_rho: f64,
    pub slip_rho: f64,
    pub edge_rho: f64,
}

impl ProblemData {
    pub fn new(
        options: &PlannerOptions,
        initial_state: StateVector,
        tube: DrivableTube,
        terminal: SteadyCornering,
    ) -> Self {
        let rho = |form: ConstraintForm| match form {
            ConstraintForm::Ks { rho } | ConstraintForm::KsPerInterval { rho } => rho,
            ConstraintForm::PerPoint => f64::NAN,
        };
        let points = options.horizon.steps();
        Self {
            params: options.params,
            initial_state,
            actuator: ActuatorModel {
                lag_s: options.robust.actuator_lag_s,
                start_rates: [0.0, 0.0],
            },
            edge_offset_m: (0..=points)
                .map(|p| {
                    options
                        .robust
                        .tube_margin_at_m(p as f64 * options.horizon.step_s())
                })
                .collect(),
            tube,
            terminal,
            step_s: options.horizon.step_s(),
            interval_s: options.horizon.interval_s(),
            slip_limit_deg: options.verifier.slip_limit_deg,
            objective_rho: match options.objective {
                ObjectiveForm::Ks { rho } => rho,
                ObjectiveForm::Epigraph => f64::NAN,
            },
            slip_rho: rho(options.slip_constraints),
            edge_rho: rho(options.edge_constraints),
        }
    }
}

/// KS aggregates of one evaluation.
#[derive(Debug, Clone, Copy)]
struct Aggregates {
    objective: KsAggregate,
    slip: [KsAggregate; 2],
    edge: [KsAggregate; 2],
}

/// Scratch space and caches for evaluating one layout.
#[derive(Debug, Clone)]
pub struct Workspace {
    values_at: Vec<f64>,
    values_valid: bool,
    derivatives_at: Vec<f64>,
    derivatives_valid: bool,
    pub trajectory: Vec<StateVector>,
    slips_deg: Vec<[f64; 2]>,
    edges: Vec<EdgeDistances>,
    terminal: Option<TerminalResiduals>,
    aggregates: Option<Aggregates>,
    /// Per-interval KS of the slips and of the edges.
    interval_slip: Vec<KsAggregate>,
    interval_edge: Vec<KsAggregate>,
    /// Sensitivity d state / d controls, row-major `NX x controls`, and its successor.
    sensitivity: Vec<f64>,
    sensitivity_next: Vec<f64>,
    /// Per axis: d (actual rate at the step's start) / d commands, and
    /// d (mean rate over the step) / d commands (the actuator's lag).
    rate_sensitivity: [Vec<f64>; 2],
    mean_rate_sensitivity: [Vec<f64>; 2],
    row_gradient: Vec<f64>,
    /// Dense gradients of the aggregated rows and the objective.
    objective_gradient: Vec<f64>,
    slip_gradient: [Vec<f64>; 2],
    edge_gradient: [Vec<f64>; 2],
    jacobian: Vec<f64>,
}

const DEG_PER_RAD: f64 = 180.0 / std::f64::consts::PI;

impl Workspace {
    pub fn new(layout: &Layout) -> Self {
        let n = layout.controls;
        let points = layout.points + 1;
        Self {
            values_at: vec![f64::NAN; layout.variables],
            values_valid: false,
            derivatives_at: vec![f64::NAN; layout.variables],
            derivatives_valid: false,
            trajectory: vec![[0.0; NX]; points],
            slips_deg: vec![[0.0; 2]; points],
            edges: vec![
                EdgeDistances {
                    right_m: 0.0,
                    left_m: 0.0,
                    right_gradient: [0.0; 2],
                    left_gradient: [0.0; 2]
                };
                points
            ],
            terminal: None,
            aggregates: None,
            interval_slip: vec![KsAggregate::new(1.0); layout.intervals],
            interval_edge: vec![KsAggregate::new(1.0); layout.intervals],
            sensitivity: vec![0.0; NX * n],
            sensitivity_next: vec![0.0; NX * n],
            rate_sensitivity: [vec![0.0; layout.intervals], vec![0.0; layout.intervals]],
            mean_rate_sensitivity: [vec![0.0; layout.intervals], vec![0.0; layout.intervals]],
            row_gradient: vec![0.0; n],
            objective_gradient: vec![0.0; n],
            slip_gradient: [vec![0.0; n], vec![0.0; n]],
            edge_gradient: [vec![0.0; n], vec![0.0; n]],
            jacobian: vec![0.0; layout.jacobian_nonzeros()],
        }
    }

    /// Peak |slip| of the last values pass over every point, degrees.
    pub fn peak_slip_deg(&self) -> f64 {
        self.slips_deg
            .iter()
            .flatten()
            .fold(0.0, |peak, a| peak.max(a.abs()))
    }

    /// Forgets cached evaluations (new problem data).
    pub fn invalidate(&mut self) {
        self.values_valid = false;
        self.derivatives_valid = false;
    }
}

/// Steering rates of interval `interval` in the variable vector.
pub fn rates(layout: &Layout, x: &[f64], interval: usize) -> SteeringRates {
    let rear = if layout.axes == 2 {
        x[layout.control_column(1, interval)]
    } else {
        0.0
    };
    [x[layout.control_column(0, interval)], rear]
}

/// The values pass: trajectory, slips, active quadrangles, edge distances,
/// terminal residuals and KS aggregates. Returns false if the simulation
/// left the finite numbers.
pub fn ensure_values(layout: &Layout, data: &ProblemData, ws: &mut Workspace, x: &[f64]) -> bool {
    if ws.values_valid && ws.values_at == x {
        return true;
    }
    ws.values_valid = false;
    ws.derivatives_valid = false;
    ws.trajectory[0] = data.initial_state;
    let lag = LagStep::new(data.actuator.lag_s, data.step_s);
    let mut actual_rates = data.actuator.start_rates;
    for i in 0..layout.points {
        let interval = i / layout.steps_per_interval;
        let (mean_rates, end_rates) = lag.advance(&actual_rates, &rates(layout, x, interval));
        actual_rates = end_rates;
        ws.trajectory[i + 1] = rk4::step(&data.params, &ws.trajectory[i], &mean_rates, data.step_s);
    }
    if !ws.trajectory[layout.points].iter().all(|v| v.is_finite()) {
        return false;
    }
    let quadrangles = data.tube.quadrangles();
    let mut hint = 0;
    for (i, state) in ws.trajectory.iter().enumerate() {
        ws.slips_deg[i] = slip_angles_rad(&data.params, state).map(|a| a * DEG_PER_RAD);
        let p = [state[X], state[Y]];
        // Outside the tube's length, the end quadrangle's edges extend it.
        hint = match data.tube.station(p, hint) {
            Station::In(k) => k,
            Station::Before => 0,
            Station::After => quadrangles - 1,
        };
        ws.edges[i] = data.tube.edge_distances(hint, p);
        ws.edges[i].right_m += data.edge_offset_m[i];
        ws.edges[i].left_m += data.edge_offset_m[i];
    }
    ws.terminal = Some(
        data.tube
            .target_lane
            .terminal_residuals(&ws.trajectory[layout.points]),
    );

    let mut agg = Aggregates {
        objective: KsAggregate::new(data.objective_rho),
        slip: [KsAggregate::new(data.slip_rho); 2],
        edge: [KsAggregate::new(data.edge_rho); 2],
    };
    ws.interval_slip.fill(KsAggregate::new(data.slip_rho));
    ws.interval_edge.fill(KsAggregate::new(data.edge_rho));
    for pass in 0..2 {
        for i in 1..=layout.points {
            let interval = (i - 1) / layout.steps_per_interval;
            let slips = ws.slips_deg[i];
            let edges = [ws.edges[i].right_m, ws.edges[i].left_m];
            let feed = |ks: &mut KsAggregate, value: f64| {
                if pass == 0 {
                    ks.observe(value)
                } else {
                    ks.accumulate(value)
                }
            };
            // Only the aggregates the layout reads: each costs an
            // exponential per value.
            for axle in 0..2 {
                for sign in [1.0, -1.0] {
                    let slip = sign * slips[axle];
                    if layout.ks_objective {
                        feed(&mut agg.objective, slip);
                    }
                    match layout.slip_rows {
                        SlipRows::Ks => feed(&mut agg.slip[axle], slip),
                        SlipRows::IntervalKs => feed(&mut ws.interval_slip[interval], slip),
                        SlipRows::Epigraph | SlipRows::PerPoint => {}
                    }
                }
                match layout.edge_rows {
                    EdgeRows::Ks => feed(&mut agg.edge[axle], edges[axle]),
                    EdgeRows::IntervalKs => feed(&mut ws.interval_edge[interval], edges[axle]),
                    EdgeRows::PerPoint => {}
                }
            }
        }
    }
    ws.aggregates = Some(agg);
    ws.values_at.copy_from_slice(x);
    ws.values_valid = true;
    true
}

pub fn objective(
    layout: &Layout,
    data: &ProblemData,
    ws: &mut Workspace,
    x: &[f64],
) -> Option<f64> {
    if layout.epigraph {
        return Some(x[layout.epigraph_column()]);
    }
    debug_assert!(layout.ks_objective, "a layout without its objective");
    ensure_values(layout, data, ws, x)
        .then(|| ws.aggregates.expect("values pass ran").objective.value())
}

/// Fills the constraint values `g`, in row order.
pub fn constraints(
    layout: &Layout,
    data: &ProblemData,
    ws: &mut Workspace,
    x: &[f64],
    g: &mut [f64],
) -> bool {
    if !ensure_values(layout, data, ws, x) {
        return false;
    }
    let agg = ws.aggregates.expect("values pass ran");
    let s = if layout.epigraph {
        x[layout.epigraph_column()]
    } else {
        0.0
    };
    match layout.slip_rows {
        SlipRows::Epigraph => {
            for p in 1..=layout.points {
                let Some(slot) = layout.point_slot(p) else {
                    continue;
                };
                let [front, rear] = ws.slips_deg[p];
                let row = layout.slip_start + 2 * slot;
                g[row..row + 2].copy_from_slice(&[front / s, rear / s]);
            }
        }
        SlipRows::PerPoint => {
            for p in 1..=layout.points {
                let Some(slot) = layout.point_slot(p) else {
                    continue;
                };
                let row = layout.slip_start + 2 * slot;
                g[row..row + 2].copy_from_slice(&ws.slips_deg[p]);
            }
        }
        SlipRows::Ks => g[layout.slip_start..layout.slip_start + 2]
            .copy_from_slice(&[agg.slip[0].value(), agg.slip[1].value()]),
        SlipRows::IntervalKs => {
            for (j, ks) in ws.interval_slip.iter().enumerate() {
                g[layout.slip_start + j] = ks.value() - s;
            }
        }
    }
    match layout.edge_rows {
        EdgeRows::PerPoint => {
            for p in 1..=layout.points {
                let Some(slot) = layout.point_slot(p) else {
                    continue;
                };
                let row = layout.edge_start + 2 * slot;
                g[row..row + 2].copy_from_slice(&[ws.edges[p].right_m, ws.edges[p].left_m]);
            }
        }
        EdgeRows::Ks => g[layout.edge_start..layout.edge_start + 2]
            .copy_from_slice(&[agg.edge[0].value(), agg.edge[1].value()]),
        EdgeRows::IntervalKs => {
            for (j, ks) in ws.interval_edge.iter().enumerate() {
                g[layout.edge_start + j] = ks.value();
            }
        }
    }
    for axis in 0..layout.axes {
        let steer = if axis == 0 { DELTA_F } else { DELTA_R };
        for knot in 1..=layout.intervals {
            g[layout.angle_start + axis * layout.intervals + knot - 1] =
                ws.trajectory[knot * layout.steps_per_interval][steer];
        }
    }
    let end = ws.trajectory[layout.points];
    let residuals = ws.terminal.expect("values pass ran");
    let t = layout.terminal_start;
    g[t] = end[V] - data.terminal.v_m_s;
    g[t + 1] = end[OMEGA] - data.terminal.omega_rad_s;
    g[t + 2] = end[DELTA_F] - data.terminal.delta_f_rad;
    if layout.axes == 2 {
        g[t + 3] = end[DELTA_R] - data.terminal.delta_r_rad;
    }
    g[t + layout.terminal_rows - 2] = residuals.offset_m;
    g[t + layout.terminal_rows - 1] = residuals.course_error_rad;
    true
}

/// The derivatives pass: propagates `S = d state / d controls` through
/// every RK4 step and writes each row's gradient into the Jacobian.
pub fn ensure_derivatives(
    layout: &Layout,
    data: &ProblemData,
    ws: &mut Workspace,
    x: &[f64],
) -> bool {
    if !ensure_values(layout, data, ws, x) {
        return false;
    }
    if ws.derivatives_valid && ws.derivatives_at == x {
        return true;
    }
    let n = layout.controls;
    let agg = ws.aggregates.expect("values pass ran");
    ws.sensitivity.fill(0.0);
    ws.objective_gradient.fill(0.0);
    ws.slip_gradient.iter_mut().for_each(|g| g.fill(0.0));
    ws.edge_gradient.iter_mut().for_each(|g| g.fill(0.0));
    let positions = [data.params.front_axle_m, data.params.rear_axle_position_m()];
    let steers = [DELTA_F, DELTA_R];

    let lag = LagStep::new(data.actuator.lag_s, data.step_s);
    let mut actual_rates = data.actuator.start_rates;
    ws.rate_sensitivity.iter_mut().for_each(|d| d.fill(0.0));
    for i in 0..layout.points {
        let interval = i / layout.steps_per_interval;
        let (mean_rates, end_rates) = lag.advance(&actual_rates, &rates(layout, x, interval));
        actual_rates = end_rates;
        let (_, step) =
            rk4::step_with_jacobian(&data.params, &ws.trajectory[i], &mean_rates, data.step_s);
        if !lag.is_ideal() {
            propagate_rate_sensitivity(ws, &lag, interval, layout.axes);
        }
        // S_next = Phi_x S + Phi_u E_interval, over the columns that can be
        // nonzero, a row of S at a time (contiguous, so it vectorises);
        // Phi_x's structural zeros (x and y feed nothing back) are skipped.
        let active = interval + 1;
        for r in 0..NX {
            for axis in 0..layout.axes {
                let base = layout.control_column(axis, 0);
                let next = &mut ws.sensitivity_next[r * n + base..r * n + base + active];
                next.fill(0.0);
                for (k, &d) in step.d_state[r].iter().enumerate() {
                    if d == 0.0 {
                        continue;
                    }
                    let row = &ws.sensitivity[k * n + base..k * n + base + active];
                    for (out, &s) in next.iter_mut().zip(row) {
                        *out += d * s;
                    }
                }
                let d_rate = step.d_rates[r][axis];
                if lag.is_ideal() {
                    next[interval] += d_rate; // column control_column(axis, interval)
                } else if d_rate != 0.0 {
                    // The step's mean rate depends on every command so far.
                    for (out, &d) in next.iter_mut().zip(&ws.mean_rate_sensitivity[axis]) {
                        *out += d_rate * d;
                    }
                }
            }
        }
        std::mem::swap(&mut ws.sensitivity, &mut ws.sensitivity_next);

        let p = i + 1;
        let state = ws.trajectory[p];
        // Slip rows.
        for axle in 0..2 {
            let gradient = slip_angle_gradient(&state, positions[axle], steers[axle]);
            project(
                layout,
                &ws.sensitivity,
                &gradient,
                active,
                DEG_PER_RAD,
                &mut ws.row_gradient,
            );
            let alpha = ws.slips_deg[p][axle];
            match layout.slip_rows {
                SlipRows::Epigraph => {
                    // d(alpha / s) = d(alpha) / s - alpha / s^2 ds
                    let s = x[layout.epigraph_column()];
                    ws.row_gradient.iter_mut().for_each(|g| *g /= s);
                    if let Some(slot) = layout.point_slot(p) {
                        let row = layout.slip_start + 2 * slot + axle;
                        layout.write_row(&mut ws.jacobian, row, &ws.row_gradient, -alpha / (s * s));
                    }
                }
                SlipRows::PerPoint => {
                    if let Some(slot) = layout.point_slot(p) {
                        let row = layout.slip_start + 2 * slot + axle;
                        layout.write_row(&mut ws.jacobian, row, &ws.row_gradient, 0.0);
                    }
                }
                SlipRows::IntervalKs => {
                    let ks = &ws.interval_slip[interval];
                    let w = ks.weight(alpha) - ks.weight(-alpha);
                    axpy_prefix(
                        layout,
                        w,
                        &ws.row_gradient,
                        active,
                        &mut ws.slip_gradient[0],
                    );
                }
                SlipRows::Ks => {
                    let w = agg.slip[axle].weight(alpha) - agg.slip[axle].weight(-alpha);
                    axpy_prefix(
                        layout,
                        w,
                        &ws.row_gradient,
                        active,
                        &mut ws.slip_gradient[axle],
                    );
                }
            }
            if layout.ks_objective {
                let w = agg.objective.weight(alpha) - agg.objective.weight(-alpha);
                axpy_prefix(
                    layout,
                    w,
                    &ws.row_gradient,
                    active,
                    &mut ws.objective_gradient,
                );
            }
        }
        // Edge rows.
        let edge = ws.edges[p];
        for (side, gradient_xy) in [edge.right_gradient, edge.left_gradient]
            .into_iter()
            .enumerate()
        {
            let mut gradient = [0.0; NX];
            gradient[X] = gradient_xy[0];
            gradient[Y] = gradient_xy[1];
            project(
                layout,
                &ws.sensitivity,
                &gradient,
                active,
                1.0,
                &mut ws.row_gradient,
            );
            let value = if side == 0 { edge.right_m } else { edge.left_m };
            if layout.edge_rows == EdgeRows::PerPoint {
                if let Some(slot) = layout.point_slot(p) {
                    let row = layout.edge_start + 2 * slot + side;
                    layout.write_row(&mut ws.jacobian, row, &ws.row_gradient, 0.0);
                }
            } else if layout.edge_rows == EdgeRows::IntervalKs {
                let w = ws.interval_edge[interval].weight(value);
                axpy_prefix(
                    layout,
                    w,
                    &ws.row_gradient,
                    active,
                    &mut ws.edge_gradient[0],
                );
            } else {
                let w = agg.edge[side].weight(value);
                axpy_prefix(
                    layout,
                    w,
                    &ws.row_gradient,
                    active,
                    &mut ws.edge_gradient[side],
                );
            }
        }
        if !lag.is_ideal() && p % layout.steps_per_interval == 0 {
            write_angle_rows_from_sensitivity(layout, ws, p / layout.steps_per_interval);
        }
        // An interval's aggregated rows are complete at its last point.
        if p % layout.steps_per_interval == 0 {
            if layout.slip_rows == SlipRows::IntervalKs {
                let s_coefficient = if layout.epigraph { -1.0 } else { 0.0 };
                layout.write_row(
                    &mut ws.jacobian,
                    layout.slip_start + interval,
                    &ws.slip_gradient[0],
                    s_coefficient,
                );
                ws.slip_gradient[0].fill(0.0);
            }
            if layout.edge_rows == EdgeRows::IntervalKs {
                layout.write_row(
                    &mut ws.jacobian,
                    layout.edge_start + interval,
                    &ws.edge_gradient[0],
                    0.0,
                );
                ws.edge_gradient[0].fill(0.0);
            }
        }
    }
    if layout.slip_rows == SlipRows::Ks {
        for axle in 0..2 {
            layout.write_row(
                &mut ws.jacobian,
                layout.slip_start + axle,
                &ws.slip_gradient[axle],
                0.0,
            );
        }
    }
    if layout.edge_rows == EdgeRows::Ks {
        for side in 0..2 {
            layout.write_row(
                &mut ws.jacobian,
                layout.edge_start + side,
                &ws.edge_gradient[side],
                0.0,
            );
        }
    }
    // Steering angle at knot k: delta_0 + interval_s * (sum of the rates
    // before k) for the ideal actuator (with a lag, written in the loop).
    ws.row_gradient.fill(data.interval_s);
    for axis in (0..layout.axes).filter(|_| lag.is_ideal()) {
        for knot in 1..=layout.intervals {
            layout.write_row(
                &mut ws.jacobian,
                layout.angle_start + axis * layout.intervals + knot - 1,
                &ws.row_gradient,
                0.0,
            );
        }
    }
    // Terminal rows from the final sensitivity.
    let residuals = ws.terminal.expect("values pass ran");
    let unit = |index: usize| {
        let mut g = [0.0; NX];
        g[index] = 1.0;
        g
    };
    // Row order as in `constraints`: v, omega, delta_f, [delta_r], offset, course.
    let all_gradients = [
        unit(V),
        unit(OMEGA),
        unit(DELTA_F),
        unit(DELTA_R),
        residuals.offset_gradient,
        residuals.course_gradient,
    ];
    let terminal_gradients = all_gradients
        .iter()
        .enumerate()
        .filter(|&(i, _)| i != 3 || layout.axes == 2)
        .map(|(_, g)| g);
    for (k, gradient) in terminal_gradients.enumerate() {
        project(
            layout,
            &ws.sensitivity,
            gradient,
            layout.intervals,
            1.0,
            &mut ws.row_gradient,
        );
        layout.write_row(
            &mut ws.jacobian,
            layout.terminal_start + k,
            &ws.row_gradient,
            0.0,
        );
    }
    ws.derivatives_at.copy_from_slice(x);
    ws.derivatives_valid = true;
    true
}

pub fn objective_gradient(
    layout: &Layout,
    data: &ProblemData,
    ws: &mut Workspace,
    x: &[f64],
    out: &mut [f64],
) -> bool {
    if layout.epigraph {
        out.fill(0.0);
        out[layout.epigraph_column()] = 1.0;
        return true;
    }
    debug_assert!(layout.ks_objective, "a layout without its objective");
    if !ensure_derivatives(layout, data, ws, x) {
        return false;
    }
    out.copy_from_slice(&ws.objective_gradient);
    true
}

pub fn jacobian(
    layout: &Layout,
    data: &ProblemData,
    ws: &mut Workspace,
    x: &[f64],
    values: &mut [f64],
) -> bool {
    if !ensure_derivatives(layout, data, ws, x) {
        return false;
    }
    values.copy_from_slice(&ws.jacobian);
    true
}

/// Steps the actuator's rate sensitivities over one integration step of
/// `interval`: the mean rate's `(1 - a) D + a e_j` and the end rate's
/// `b D + (1 - b) e_j` (`D` = d actual rate / d commands of the same axis).
fn propagate_rate_sensitivity(ws: &mut Workspace, lag: &LagStep, interval: usize, axes: usize) {
    let (a, b) = (lag.mean_command_weight, lag.decay);
    for axis in 0..axes {
        let start = &mut ws.rate_sensitivity[axis][..=interval];
        let mean = &mut ws.mean_rate_sensitivity[axis][..=interval];
        for (m, d) in mean.iter_mut().zip(start.iter_mut()) {
            *m = (1.0 - a) * *d;
            *d *= b;
        }
        mean[interval] += a;
        start[interval] += 1.0 - b;
    }
}

/// The steering-angle rows at `knot` from the sensitivity's steering rows.
fn write_angle_rows_from_sensitivity(layout: &Layout, ws: &mut Workspace, knot: usize) {
    for (axis, steer) in [DELTA_F, DELTA_R].into_iter().enumerate().take(layout.axes) {
        let mut unit = [0.0; NX];
        unit[steer] = 1.0;
        project(
            layout,
            &ws.sensitivity,
            &unit,
            knot,
            1.0,
            &mut ws.row_gradient,
        );
        layout.write_row(
            &mut ws.jacobian,
            layout.angle_start + axis * layout.intervals + knot - 1,
            &ws.row_gradient,
            0.0,
        );
    }
}

/// `out[c] = scale * sum_k gradient[k] S[k][c]` over the first `active`
/// intervals of every axis; the rest is zero.
fn project(
    layout: &Layout,
    sensitivity: &[f64],
    gradient: &[f64; NX],
    active: usize,
    scale: f64,
    out: &mut [f64],
) {
    let n = layout.controls;
    out.fill(0.0);
    for (k, &g) in gradient.iter().enumerate() {
        if g == 0.0 {
            continue;
        }
        let g = g * scale;
        for axis in 0..layout.axes {
            let base = layout.control_column(axis, 0);
            let row = &sensitivity[k * n + base..k * n + base + active];
            for (o, &s) in out[base..base + active].iter_mut().zip(row) {
                *o += g * s;
            }
        }
    }
}

fn axpy_prefix(layout: &Layout, weight: f64, row: &[f64], active: usize, out: &mut [f64]) {
    for axis in 0..layout.axes {
        let base = layout.control_column(axis, 0);
        for c in base..base + active {
            out[c] += weight * row[c];
        }
    }
}
