//! A finite-difference Hessian of the Lagrangian over the controls, in place
//! of the quasi-Newton matrix where BFGS lacks the curvature along the
//! active rows' null space (the inside change: steps rejected in turn and
//! the violation falling only linearly).

use nalgebra::{DMatrix, SymmetricEigen};

use super::Sqp;
use crate::ocp::eval::{self, ProblemData};

impl Sqp {
    /// Replaces the quasi-Newton matrix by the forward-difference Hessian of
    /// the Lagrangian at `u` with the last QP's multipliers, its eigenvalues
    /// made positive (the dual active-set QP needs a convex model). False,
    /// and the matrix untouched, if a perturbed point cannot be evaluated.
    pub(super) fn finite_difference_hessian(&mut self, data: &ProblemData, u: &[f64]) -> bool {
        let nc = self.layout.controls;
        lagrangian_gradient(self, Gradient::Current);
        self.fd_base.copy_from_slice(&self.fd_gradient);
        self.fd_point.copy_from_slice(u);
        for k in 0..nc {
            // Relative to the rate's scale: the Jacobian is exact, so the
            // difference's error is the step's truncation and rounding.
            let h = 1e-7 * (1.0 + u[k].abs());
            self.fd_point[k] = u[k] + h;
            let ok = eval::constraints(
                &self.layout,
                data,
                &mut self.fd_eval,
                &self.fd_point,
                &mut self.fd_g,
            ) && eval::jacobian(
                &self.layout,
                data,
                &mut self.fd_eval,
                &self.fd_point,
                &mut self.fd_sparse,
            );
            self.fd_point[k] = u[k];
            if !ok {
                return false;
            }
            for (&index, &value) in self.dense_index.iter().zip(&self.fd_sparse) {
                self.fd_jacobian[index] = value;
            }
            lagrangian_gradient(self, Gradient::Perturbed);
            for i in 0..nc {
                self.fd_columns[i * nc + k] = (self.fd_gradient[i] - self.fd_base[i]) / h;
            }
        }
        let symmetric = DMatrix::from_fn(nc, nc, |i, k| {
            0.5 * (self.fd_columns[i * nc + k] + self.fd_columns[k * nc + i])
        });
        let eigen = SymmetricEigen::new(symmetric);
        let largest = eigen.eigenvalues.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        // Mirrored negative curvature keeps the step's scale; the floor keeps
        // the QP strictly convex along the linear directions.
        let floor = (self.settings.hessian_floor_relative * largest).max(self.settings.hessian_floor);
        {
            let mut ev: Vec<f64> = eigen.eigenvalues.iter().copied().collect();
            ev.sort_by(f64::total_cmp);
            tracing::trace!(?ev, "fd hessian eigenvalues");
        }
        let modified = eigen.eigenvalues.map(|v| v.abs().max(floor));
        let matrix = &eigen.eigenvectors
            * DMatrix::from_diagonal(&modified)
            * eigen.eigenvectors.transpose();
        for i in 0..nc {
            for k in 0..nc {
                self.bfgs.matrix[i * nc + k] = matrix[(i, k)];
            }
        }
        true
    }
}

enum Gradient {
    Current,
    Perturbed,
}

/// The Lagrangian's control gradient, `-sum m_i a_i` over the last QP's
/// active relaxed rows (the peak's term is constant), into `fd_gradient`.
fn lagrangian_gradient(sqp: &mut Sqp, at: Gradient) {
    sqp.fd_gradient.fill(0.0);
    let jacobian = match at {
        Gradient::Current => &sqp.jacobian,
        Gradient::Perturbed => &sqp.fd_jacobian,
    };
    for (&row, &multiplier) in sqp.qp.active.iter().zip(&sqp.qp.multipliers) {
        sqp.rows
            .add_control_gradient(row, -multiplier, jacobian, &mut sqp.fd_gradient);
    }
}
