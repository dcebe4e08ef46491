//! Powell-damped BFGS approximation of the Lagrangian's Hessian over the
//! controls, kept positive definite so that every QP is strictly convex.

/// A dense symmetric `n x n` matrix, row-major.
#[derive(Debug, Clone)]
pub struct DampedBfgs {
    n: usize,
    pub matrix: Vec<f64>,
    bs: Vec<f64>,
    /// The matrix before a shift.
    previous: Vec<f64>,
    /// Updates skipped (a step too small to carry curvature).
    pub skipped: usize,
}

impl DampedBfgs {
    pub fn new(n: usize, initial_scale: f64) -> Self {
        let mut bfgs = Self {
            n,
            matrix: vec![0.0; n * n],
            bs: vec![0.0; n],
            previous: vec![0.0; n * n],
            skipped: 0,
        };
        bfgs.reset(initial_scale);
        bfgs
    }

    /// `v' B v`.
    pub fn quadratic_form(&self, v: &[f64]) -> f64 {
        let n = self.n;
        (0..n)
            .map(|i| v[i] * (0..n).map(|k| self.matrix[i * n + k] * v[k]).sum::<f64>())
            .sum()
    }

    /// `initial_scale` times the identity.
    pub fn reset(&mut self, initial_scale: f64) {
        self.matrix.fill(0.0);
        for i in 0..self.n {
            self.matrix[i * self.n + i] = initial_scale;
        }
    }

    /// The update with step `s` and gradient change `y` (changed in place
    /// by the damping: `y <- theta y + (1 - theta) B s`, so that `s'y >= 0.2 s'Bs`).
    pub fn update(&mut self, s: &[f64], y: &mut [f64]) {
        let n = self.n;
        for i in 0..n {
            self.bs[i] = (0..n).map(|k| self.matrix[i * n + k] * s[k]).sum();
        }
        let sbs: f64 = s.iter().zip(&self.bs).map(|(a, b)| a * b).sum();
        if sbs.is_nan() || sbs <= 1e-300 {
            self.skipped += 1;
            return;
        }
        let sy: f64 = s.iter().zip(y.iter()).map(|(a, b)| a * b).sum();
        if sy < 0.2 * sbs {
            let theta = 0.8 * sbs / (sbs - sy);
            for i in 0..n {
                y[i] = theta * y[i] + (1.0 - theta) * self.bs[i];
            }
        }
        let sy: f64 = s.iter().zip(y.iter()).map(|(a, b)| a * b).sum();
        for i in 0..n {
            for k in 0..n {
                self.matrix[i * n + k] += y[i] * y[k] / sy - self.bs[i] * self.bs[k] / sbs;
            }
        }
    }

    /// Moves every block of `block` variables one place towards its start
    /// (the receding horizon), restarting the freed last variable of each
    /// block at `initial_scale`.
    pub fn shift(&mut self, block: usize, initial_scale: f64) {
        let n = self.n;
        if block < 2 || !n.is_multiple_of(block) {
            return;
        }
        self.previous.copy_from_slice(&self.matrix);
        let old = &self.previous;
        let shifted = |i: usize| -> Option<usize> {
            let (b, k) = (i / block, i % block);
            (k + 1 < block).then_some(b * block + k + 1)
        };
        for i in 0..n {
            for k in 0..n {
                self.matrix[i * n + k] = match (shifted(i), shifted(k)) {
                    (Some(a), Some(b)) => old[a * n + b],
                    _ if i == k => initial_scale,
                    _ => 0.0,
                };
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// On a quadratic with Hessian H, the update satisfies the secant
    /// equation B s = y and stays symmetric positive definite.
    #[test]
    fn update_satisfies_the_secant_equation() {
        let h = [4.0, 1.0, 1.0, 3.0];
        let mut bfgs = DampedBfgs::new(2, 1.0);
        for s in [[1.0, 0.0], [0.3, 1.0], [-0.5, 0.7]] {
            let mut y = [h[0] * s[0] + h[1] * s[1], h[2] * s[0] + h[3] * s[1]];
            let want = y;
            bfgs.update(&s, &mut y);
            assert_eq!(y, want, "curvature positive: no damping");
            let m = &bfgs.matrix;
            let bs = [m[0] * s[0] + m[1] * s[1], m[2] * s[0] + m[3] * s[1]];
            assert!((bs[0] - y[0]).abs() < 1e-12 && (bs[1] - y[1]).abs() < 1e-12);
            assert!((m[1] - m[2]).abs() < 1e-12 && m[0] > 0.0 && m[0] * m[3] > m[1] * m[1]);
        }
    }

    #[test]
    fn negative_curvature_is_damped_to_stay_positive_definite() {
        let mut bfgs = DampedBfgs::new(2, 1.0);
        let s = [1.0, 1.0];
        let mut y = [-1.0, -1.0];
        bfgs.update(&s, &mut y);
        let m = &bfgs.matrix;
        assert!(m[0] > 0.0 && m[0] * m[3] - m[1] * m[2] > 0.0, "{m:?}");
    }

    #[test]
    fn shift_moves_each_block_and_restarts_its_last_entry() {
        let mut bfgs = DampedBfgs::new(4, 1.0);
        bfgs.matrix = (0..16).map(f64::from).collect();
        bfgs.shift(2, 9.0);
        // Block 0 = {0, 1}, block 1 = {2, 3}: entry (0, 2) comes from (1, 3).
        assert_eq!(bfgs.matrix[2], 7.0);
        assert_eq!(bfgs.matrix[0], 5.0);
        assert_eq!(bfgs.matrix[1], 0.0);
        assert_eq!(bfgs.matrix[5], 9.0);
    }
}
