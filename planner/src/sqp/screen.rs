//! The QP's search for the most violated row, screened by a slack bound.

use super::qp::{QpError, Rows};

/// Finds the most violated row without evaluating every row at every
/// active-set change. Each row keeps its leading part's slack as it was when
/// last evaluated, and the distance the leading part of `x` has travelled
/// since (an upper bound on `|x_lead - x_then|_2` by the triangle
/// inequality). The trailing entries (the peak and the elastic variable,
/// which move most in a hard QP and enter nearly every row) are taken
/// exactly, so a row whose slack cannot have fallen below the tolerance,
/// `lead_then - |a_i,lead|_2 * travelled + a_i,trail' x_trail >= -tol`,
/// is skipped. Most rows are far from active, so most changes evaluate a
/// few of them instead of all; the chosen row is the one a full scan
/// picks, up to the slacks' rounding.
#[derive(Debug, Clone)]
pub(super) struct RowScreen {
    /// `a_i,lead' x_lead + b_i` when row `i` was last evaluated.
    leading_slack: Vec<f64>,
    /// The odometer reading when row `i` was last evaluated.
    evaluated_at: Vec<f64>,
    odometer: f64,
    active: Vec<bool>,
}

impl RowScreen {
    pub(super) fn new(m: usize) -> Self {
        Self {
            leading_slack: vec![0.0; m],
            evaluated_at: vec![0.0; m],
            odometer: 0.0,
            active: vec![false; m],
        }
    }

    /// Evaluates every row at `x`; an error if a row or `x` is not finite
    /// (a NaN slack would never look violated).
    pub(super) fn reset(&mut self, rows: &Rows<'_>, n: usize, x: &[f64]) -> Result<(), QpError> {
        self.odometer = 0.0;
        // One sum for the check, not a branch per row: a NaN or an infinity
        // anywhere makes it non-finite.
        let mut total = 0.0;
        for i in 0..rows.b.len() {
            self.leading_slack[i] = rows.leading_slack(i, n, x);
            self.evaluated_at[i] = 0.0;
            total += self.leading_slack[i] + rows.trailing_product(i, n, x) + rows.norms[i];
        }
        if total.is_finite() {
            Ok(())
        } else {
            Err(QpError::NotFinite)
        }
    }

    /// The leading part of `x` moved by `distance` in the 2-norm.
    pub(super) fn moved(&mut self, distance: f64) {
        // A step length that rounds below zero still moved x.
        self.odometer += distance.abs();
    }

    /// The most violated inactive row and its slack, if one is violated by
    /// more than `tolerance`. The rows were finite at [`Self::reset`], so the
    /// slacks are while `x` is: the caller checks `x`.
    pub(super) fn most_violated(
        &mut self,
        rows: &Rows<'_>,
        n: usize,
        x: &[f64],
        tolerance: f64,
        active: &[usize],
    ) -> Option<(usize, f64)> {
        // Flags set for this scan only, so the active set has one owner.
        for &i in active {
            self.active[i] = true;
        }
        // The bound is exact but for the slacks' own rounding (about 1e-13
        // here): a row violated by less than that beyond `tolerance` may be
        // skipped, as a full scan's rounding may miss it too. The SQP's rows
        // are judged at 1e-7, so this margin only keeps ties stable; a
        // relative margin per row cost 7% of a solve.
        let threshold = 1e-12 - tolerance;
        let mut worst: Option<(usize, f64)> = None;
        for i in 0..rows.b.len() {
            if self.active[i] {
                continue;
            }
            let trailing = rows.trailing_product(i, n, x);
            let travelled = self.odometer - self.evaluated_at[i];
            if self.leading_slack[i] - rows.norms[i] * travelled + trailing >= threshold {
                continue;
            }
            let leading = rows.leading_slack(i, n, x);
            self.leading_slack[i] = leading;
            self.evaluated_at[i] = self.odometer;
            let slack = leading + trailing;
            if slack < -tolerance && worst.is_none_or(|(_, w)| slack < w) {
                worst = Some((i, slack));
            }
        }
        for &i in active {
            self.active[i] = false;
        }
        worst
    }
}

#[cfg(test)]
mod tests {
    use super::super::qp::dot;
    use super::*;

    /// After any sequence of moves, the screened search over the rows'
    /// nonzeros names the same row as evaluating every row densely.
    #[test]
    fn the_screen_finds_the_row_a_full_scan_finds() {
        let (n, m) = (5, 200);
        let mut seed = 12345u64;
        let mut random = move || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        };
        // Causal rows as the SQP's: a nonzero prefix and the last two entries.
        let leading: Vec<usize> = (0..m).map(|i| i % (n - 1)).collect();
        let a: Vec<f64> = (0..m * n)
            .map(|k| {
                let (i, c) = (k / n, k % n);
                if c < leading[i] || c >= n - 2 {
                    random()
                } else {
                    0.0
                }
            })
            .collect();
        let b: Vec<f64> = (0..m).map(|_| 1.0 + random()).collect();
        let mut norms = vec![0.0; m];
        super::super::qp::row_norms(&a, n, 2, &mut norms);
        let rows = Rows {
            a: &a,
            b: &b,
            leading: &leading,
            trailing: 2,
            norms: &norms,
        };
        let mut x = vec![0.0; n];
        let mut screen = RowScreen::new(m);
        screen.reset(&rows, n, &x).expect("finite");
        let active = [3usize, 17];
        let mut found = 0;
        for _ in 0..300 {
            // The trailing entries move more, as the peak and elastic variables do.
            let step: Vec<f64> = (0..n)
                .map(|c| if c < n - 2 { 0.05 } else { 0.3 } * random())
                .collect();
            for (xi, d) in x.iter_mut().zip(&step) {
                *xi += d;
            }
            screen.moved(dot(&step[..n - 2], &step[..n - 2]).sqrt());
            let full = (0..m)
                .filter(|i| !active.contains(i))
                .map(|i| (i, dot(rows.row(i, n), &x) + b[i]))
                .filter(|&(_, slack)| slack < -1e-9)
                .min_by(|p, q| p.1.total_cmp(&q.1));
            let screened = screen.most_violated(&rows, n, &x, 1e-9, &active);
            assert_eq!(screened.map(|w| w.0), full.map(|w| w.0), "at x = {x:?}");
            found += usize::from(full.is_some());
        }
        assert!(found > 50, "the walk should violate rows often ({found})");
    }
}
