//! The QP's search for the most violated row, screened by a slack bound.

use super::qp::{dot, QpError, Rows};

/// Finds the most violated row without evaluating every row at every
/// active-set change. Each row keeps the slack it had when last evaluated and
/// the distance `x` has travelled since (an upper bound on `|x - x_then|_2`
/// by the triangle inequality); a row whose slack cannot have fallen below
/// the tolerance, `slack_then - |a_i|_2 * travelled >= -tol`, is skipped.
/// Most of the ~2000 rows are far from active, so most changes evaluate a
/// few hundred rows instead of all of them; the chosen row is the one a full
/// scan picks, up to the slacks' rounding.
#[derive(Debug, Clone)]
pub(super) struct RowScreen {
    slack: Vec<f64>,
    /// `|a_i|_2`.
    norm: Vec<f64>,
    /// The odometer reading when row `i` was last evaluated.
    evaluated_at: Vec<f64>,
    odometer: f64,
    active: Vec<bool>,
}

impl RowScreen {
    pub(super) fn new(m: usize) -> Self {
        Self {
            slack: vec![0.0; m],
            norm: vec![0.0; m],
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
            let a = rows.row(i, n);
            self.slack[i] = dot(a, x) + rows.b[i];
            self.norm[i] = dot(a, a).sqrt();
            self.evaluated_at[i] = 0.0;
            total += self.slack[i] + self.norm[i];
        }
        if total.is_finite() {
            Ok(())
        } else {
            Err(QpError::NotFinite)
        }
    }

    /// `x` moved by `distance` in the 2-norm.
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
            if self.active[i]
                || self.slack[i] - self.norm[i] * (self.odometer - self.evaluated_at[i])
                    >= threshold
            {
                continue;
            }
            let slack = dot(rows.row(i, n), x) + rows.b[i];
            self.slack[i] = slack;
            self.evaluated_at[i] = self.odometer;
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
    use super::*;

    /// After any sequence of moves, the screened search names the same row
    /// as evaluating every row.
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
        let a: Vec<f64> = (0..m * n).map(|_| random()).collect();
        let b: Vec<f64> = (0..m).map(|_| 1.0 + random()).collect();
        let rows = Rows { a: &a, b: &b };
        let mut x = vec![0.0; n];
        let mut screen = RowScreen::new(m);
        screen.reset(&rows, n, &x).expect("finite");
        let active = [3usize, 17];
        let mut found = 0;
        for _ in 0..300 {
            let step: Vec<f64> = (0..n).map(|_| 0.05 * random()).collect();
            for (xi, d) in x.iter_mut().zip(&step) {
                *xi += d;
            }
            screen.moved(dot(&step, &step).sqrt());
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
