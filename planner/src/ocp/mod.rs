//! The optimal control problem (15) as an IPOPT [`Nlp`]: layout, cached
//! evaluation with exact first derivatives, and bounds.

pub mod eval;
pub mod ks;
pub mod layout;

use crate::ipopt::{Multipliers, Nlp, NlpSizes};
use crate::options::PlannerOptions;
use eval::{ProblemData, Workspace};
use layout::{Layout, SlipRows};

/// IPOPT's default "infinite" bound.
const INF: f64 = 1e19;

/// Lower bound of the epigraph variable `s`, degrees.
pub const MIN_PEAK_DEG: f64 = 1e-3;

/// One solve's view of the problem: layout, data, workspace, start point.
pub struct Ocp<'a> {
    pub layout: &'a Layout,
    pub data: &'a ProblemData,
    pub workspace: &'a mut Workspace,
    pub options: &'a PlannerOptions,
    pub start: &'a [f64],
    pub multipliers: Option<&'a Multipliers>,
}

impl Nlp for Ocp<'_> {
    fn sizes(&self) -> NlpSizes {
        NlpSizes {
            variables: self.layout.variables,
            constraints: self.layout.constraints,
            jacobian_nonzeros: self.layout.jacobian_nonzeros(),
            hessian_nonzeros: 0,
        }
    }

    fn bounds(
        &self,
        x_lower: &mut [f64],
        x_upper: &mut [f64],
        g_lower: &mut [f64],
        g_upper: &mut [f64],
    ) {
        let layout = self.layout;
        let limits = &self.options.limits;
        let rate_max = [limits.front_rate_max_rad_s, limits.rear_rate_max_rad_s];
        let angle_max = [limits.front_max_rad, limits.rear_max_rad];
        for axis in 0..layout.axes {
            for j in 0..layout.intervals {
                let c = layout.control_column(axis, j);
                x_lower[c] = -rate_max[axis];
                x_upper[c] = rate_max[axis];
            }
        }
        let slip_limit = self.data.slip_limit_deg;
        if layout.epigraph {
            // s > 0 keeps alpha / s defined; any manoeuvre slips more than this.
            x_lower[layout.epigraph_column()] = MIN_PEAK_DEG;
            x_upper[layout.epigraph_column()] = slip_limit;
        }
        let slip_rows = layout.edge_start - layout.slip_start;
        for r in 0..slip_rows {
            let row = layout.slip_start + r;
            let (lo, hi) = match layout.slip_rows {
                // -1 <= alpha / s <= 1
                SlipRows::Epigraph => (-1.0, 1.0),
                SlipRows::PerPoint => (-slip_limit, slip_limit),
                SlipRows::Ks => (-INF, slip_limit),
                SlipRows::IntervalKs if layout.epigraph => (-INF, 0.0),
                SlipRows::IntervalKs => (-INF, slip_limit),
            };
            g_lower[row] = lo;
            g_upper[row] = hi;
        }
        for row in layout.edge_start..layout.angle_start {
            g_lower[row] = -INF;
            g_upper[row] = 0.0;
        }
        for axis in 0..layout.axes {
            for knot in 0..layout.intervals {
                let row = layout.angle_start + axis * layout.intervals + knot;
                g_lower[row] = -angle_max[axis];
                g_upper[row] = angle_max[axis];
            }
        }
        for row in layout.terminal_start..layout.constraints {
            g_lower[row] = 0.0;
            g_upper[row] = 0.0;
        }
    }

    fn initial_point(&self, x: &mut [f64]) {
        x.copy_from_slice(self.start);
    }

    fn initial_multipliers(&self) -> Option<&Multipliers> {
        self.multipliers
    }

    fn jacobian_structure(&self, rows: &mut [i32], cols: &mut [i32]) {
        self.layout.structure(rows, cols);
    }

    fn objective(&mut self, x: &[f64]) -> Option<f64> {
        eval::objective(self.layout, self.data, self.workspace, x)
    }

    fn objective_gradient(&mut self, x: &[f64], gradient: &mut [f64]) -> bool {
        eval::objective_gradient(self.layout, self.data, self.workspace, x, gradient)
    }

    fn constraints(&mut self, x: &[f64], g: &mut [f64]) -> bool {
        eval::constraints(self.layout, self.data, self.workspace, x, g)
    }

    fn jacobian_values(&mut self, x: &[f64], values: &mut [f64]) -> bool {
        eval::jacobian(self.layout, self.data, self.workspace, x, values)
    }
}
