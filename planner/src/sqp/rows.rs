//! The SQP's QP rows, built from the OCP's per-point rows.
//!
//! QP variables: the control step `du`, the peak step `ds` (degrees) and
//! the elastic variable `t >= 0`, one for all rows (an l-infinity penalty):
//! every nonlinear row is relaxed by `t`, so each QP is feasible whatever the
//! linearisation. Each relaxed row reads
//! `sign * (g_r + J_r du) + s_coefficient * (s + ds) + constant + t >= 0`;
//! the rate bounds and the bounds on `s` stay hard (the iterates satisfy
//! them, and they are linear).

use crate::ocp::layout::Layout;

/// A relaxed QP row and the OCP row it comes from.
#[derive(Debug, Clone, Copy)]
pub struct RelaxedRow {
    pub ocp_row: usize,
    pub sign: f64,
    pub s_coefficient: f64,
    pub constant: f64,
}

impl RelaxedRow {
    /// The row's value at the current point (>= 0 when satisfied).
    pub fn value(&self, g: &[f64], s: f64) -> f64 {
        self.sign * g[self.ocp_row] + self.s_coefficient * s + self.constant
    }
}

/// The QP's rows: relaxed rows first, then rate bounds, bounds on `s` and `t >= 0`.
#[derive(Debug, Clone)]
pub struct QpRows {
    pub controls: usize,
    pub relaxed: Vec<RelaxedRow>,
    /// Row-major `rows x (controls + 2)`.
    pub a: Vec<f64>,
    pub b: Vec<f64>,
    /// Each row's nonzero control prefix (see [`super::qp::Rows`]).
    pub leading: Vec<usize>,
    /// `|a_i|_2` over the controls, refreshed by [`Self::fill`].
    pub norms: Vec<f64>,
}

impl QpRows {
    pub fn new(layout: &Layout, angle_max_rad: [f64; 2]) -> Self {
        let row = |ocp_row, sign, s_coefficient, constant| RelaxedRow {
            ocp_row,
            sign,
            s_coefficient,
            constant,
        };
        let mut relaxed = Vec::new();
        for r in layout.slip_start..layout.edge_start {
            // -s <= alpha <= s
            relaxed.extend([row(r, -1.0, 1.0, 0.0), row(r, 1.0, 1.0, 0.0)]);
        }
        for r in layout.edge_start..layout.angle_start {
            relaxed.push(row(r, -1.0, 0.0, 0.0)); // signed distance <= 0
        }
        for r in layout.angle_start..layout.terminal_start {
            let limit = angle_max_rad[(r - layout.angle_start) / layout.intervals];
            relaxed.extend([row(r, -1.0, 0.0, limit), row(r, 1.0, 0.0, limit)]);
        }
        for r in layout.terminal_start..layout.constraints {
            relaxed.extend([row(r, 1.0, 0.0, 0.0), row(r, -1.0, 0.0, 0.0)]);
        }
        let controls = layout.controls;
        let n = controls + 2;
        let rows = relaxed.len() + 2 * controls + 3;
        let mut ocp_row_leading = vec![0usize; layout.constraints];
        let mut row_index = vec![0i32; layout.jacobian_nonzeros()];
        let mut col_index = vec![0i32; layout.jacobian_nonzeros()];
        layout.structure(&mut row_index, &mut col_index);
        for (&r, &c) in row_index.iter().zip(&col_index) {
            let end = &mut ocp_row_leading[r as usize];
            *end = (*end).max(c as usize + 1);
        }
        // Rounded up to the dot product's four lanes (the entries are zeros).
        let lanes = |end: usize| end.next_multiple_of(4).min(controls);
        let mut leading: Vec<usize> = relaxed
            .iter()
            .map(|row| lanes(ocp_row_leading[row.ocp_row]))
            .collect();
        leading.extend((0..controls).flat_map(|c| [lanes(c + 1); 2]));
        leading.extend([0, 0, 0]);
        let mut qp_rows = Self {
            controls,
            relaxed,
            a: vec![0.0; rows * n],
            b: vec![0.0; rows],
            leading,
            norms: vec![0.0; rows],
        };
        // The fixed coefficients of the hard rows.
        let first_bound = qp_rows.relaxed.len();
        for c in 0..controls {
            qp_rows.a[(first_bound + 2 * c) * n + c] = -1.0;
            qp_rows.a[(first_bound + 2 * c + 1) * n + c] = 1.0;
        }
        let s_rows = first_bound + 2 * controls;
        qp_rows.a[s_rows * n + controls] = -1.0;
        qp_rows.a[(s_rows + 1) * n + controls] = 1.0;
        qp_rows.a[(s_rows + 2) * n + controls + 1] = 1.0;
        super::qp::row_norms(&qp_rows.a, n, 2, &mut qp_rows.norms);
        qp_rows
    }

    /// The rows as the QP reads them.
    pub fn qp_rows(&self) -> super::qp::Rows<'_> {
        super::qp::Rows {
            a: &self.a,
            b: &self.b,
            leading: &self.leading,
            trailing: 2,
            norms: &self.norms,
        }
    }

    /// Where each QP row moves when the horizon recedes by one interval
    /// (`None`: its point or interval leaves the horizon).
    pub fn shifted_rows(&self, layout: &Layout) -> Vec<Option<usize>> {
        let mut first_relaxed = vec![usize::MAX; layout.constraints];
        for (i, row) in self.relaxed.iter().enumerate().rev() {
            first_relaxed[row.ocp_row] = i;
        }
        let per_point_shift = 2 * layout.steps_per_interval;
        let shifted_ocp_row = |r: usize| -> Option<usize> {
            if r < layout.angle_start {
                let block_start = if r < layout.edge_start {
                    layout.slip_start
                } else {
                    layout.edge_start
                };
                (r >= block_start + per_point_shift).then(|| r - per_point_shift)
            } else if r < layout.terminal_start {
                (!(r - layout.angle_start).is_multiple_of(layout.intervals)).then(|| r - 1)
            } else {
                Some(r)
            }
        };
        let mut shifted: Vec<Option<usize>> = self
            .relaxed
            .iter()
            .enumerate()
            .map(|(i, row)| {
                let offset = i - first_relaxed[row.ocp_row];
                shifted_ocp_row(row.ocp_row).map(|r| first_relaxed[r] + offset)
            })
            .collect();
        let first_bound = self.relaxed.len();
        for c in 0..self.controls {
            for k in 0..2 {
                shifted.push((c % layout.intervals != 0).then(|| first_bound + 2 * (c - 1) + k));
            }
        }
        let s_rows = first_bound + 2 * self.controls;
        shifted.extend((s_rows..s_rows + 3).map(Some));
        shifted
    }

    pub fn variables(&self) -> usize {
        self.controls + 2
    }

    pub fn rows(&self) -> usize {
        self.b.len()
    }

    /// Largest violation of the relaxed rows (0 when all hold).
    pub fn violation(&self, g: &[f64], s: f64) -> f64 {
        self.relaxed
            .iter()
            .fold(0.0f64, |worst, row| worst.max(-row.value(g, s)))
    }

    /// The merit-optimal peak variable at OCP values `g`: `s` enters only
    /// the epigraph rows (`-s <= alpha <= s`), so the exact penalty
    /// `s + M * violation` (any `M > 1`) is least at `s = peak - other`, with
    /// `peak` the largest slip and `other` the largest violation of the
    /// rows without `s`. Then the slip rows are violated no more than the
    /// rest, and the merit never rises above that of any other `s`.
    pub fn best_peak(&self, g: &[f64]) -> f64 {
        let (mut peak, mut other) = (f64::NEG_INFINITY, 0.0f64);
        for row in &self.relaxed {
            if row.s_coefficient > 0.0 {
                peak = peak.max(-(row.sign * g[row.ocp_row] + row.constant) / row.s_coefficient);
            } else {
                other = other.max(-row.value(g, 0.0));
            }
        }
        peak - other
    }

    /// Fills the relaxed rows at the point `(u, s)` with OCP values `g` and
    /// dense Jacobian `jacobian` (row-major, `controls` columns).
    pub fn fill(&mut self, g: &[f64], jacobian: &[f64], s: f64) {
        let nc = self.controls;
        let n = nc + 2;
        for (i, row) in self.relaxed.iter().enumerate() {
            let a = &mut self.a[i * n..(i + 1) * n];
            let gradient = &jacobian[row.ocp_row * nc..(row.ocp_row + 1) * nc];
            for (coefficient, &d) in a[..nc].iter_mut().zip(gradient) {
                *coefficient = row.sign * d;
            }
            a[nc] = row.s_coefficient;
            a[nc + 1] = 1.0;
            self.b[i] = row.value(g, s);
        }
        let relaxed = self.relaxed.len();
        super::qp::row_norms(&self.a[..relaxed * n], n, 2, &mut self.norms[..relaxed]);
    }

    /// The hard rows: the rate bounds intersected with the trust region
    /// `|du| <= trust_radius`, and the bounds on `s`.
    pub fn fill_bounds(
        &mut self,
        u: &[f64],
        s: f64,
        rate_max: &[f64],
        trust_radius: f64,
        peak_bounds_deg: (f64, f64),
    ) {
        let nc = self.controls;
        let first_bound = self.relaxed.len();
        for c in 0..nc {
            self.b[first_bound + 2 * c] = (rate_max[c] - u[c]).min(trust_radius);
            self.b[first_bound + 2 * c + 1] = (rate_max[c] + u[c]).min(trust_radius);
        }
        let s_rows = first_bound + 2 * nc;
        self.b[s_rows] = peak_bounds_deg.1 - s;
        self.b[s_rows + 1] = s - peak_bounds_deg.0;
        self.b[s_rows + 2] = 0.0;
    }

    /// Adds `scale * sign * J_r` of a relaxed QP row to `out` (for the
    /// Lagrangian's gradient); nothing for the hard rows (constant normals).
    pub fn add_control_gradient(
        &self,
        qp_row: usize,
        scale: f64,
        jacobian: &[f64],
        out: &mut [f64],
    ) {
        let Some(row) = self.relaxed.get(qp_row) else {
            return;
        };
        let nc = self.controls;
        let gradient = &jacobian[row.ocp_row * nc..(row.ocp_row + 1) * nc];
        for (o, &d) in out.iter_mut().zip(gradient) {
            *o += scale * row.sign * d;
        }
    }
}
