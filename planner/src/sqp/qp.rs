//! A dense, strictly convex QP by the dual active-set method of Goldfarb and
//! Idnani (1983), after the structure of `quadprog`:
//!
//! ```text
//! minimise 1/2 x' G x + g' x   subject to   a_i' x + b_i >= 0,  i = 1..m
//! ```
//!
//! It starts from the unconstrained minimum and adds the most violated row
//! until none is violated, keeping the dual feasible throughout; `J = L^-T`
//! and the upper-triangular `R` of the active normals are updated by Givens
//! rotations. Made for the SQP's subproblems: few variables (32 or 62), a
//! few thousand rows of which only the variables' number are ever active.
//! Buffers live in [`QpWorkspace`]; a solve allocates nothing.

use super::screen::RowScreen;

/// Why a QP has no solution.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum QpError {
    #[error("the QP's Hessian is not positive definite")]
    NotPositiveDefinite,
    #[error("the QP's constraints are inconsistent")]
    Infeasible,
    #[error("the QP's active constraints became linearly dependent")]
    Degenerate,
    #[error("the QP's rows or iterate are not finite")]
    NotFinite,
    #[error("the QP took more than {0} active-set changes")]
    IterationLimit(usize),
}

/// Scratch space for QPs of `n` variables and up to `m` rows.
#[derive(Debug, Clone)]
pub struct QpWorkspace {
    n: usize,
    /// `J = L^-T`, row-major `n x n`, then rotated as rows enter and leave.
    j: Vec<f64>,
    /// Upper-triangular `R`, row-major `n x n`; its first `active.len()` columns are in use.
    r: Vec<f64>,
    d: Vec<f64>,
    z: Vec<f64>,
    step: Vec<f64>,
    screen: RowScreen,
    /// Active rows and their multipliers, in entry order.
    pub active: Vec<usize>,
    pub multipliers: Vec<f64>,
    /// Active-set changes of the last solve.
    pub changes: usize,
}

impl QpWorkspace {
    pub fn new(n: usize, m: usize) -> Self {
        Self {
            n,
            j: vec![0.0; n * n],
            r: vec![0.0; n * n],
            d: vec![0.0; n],
            z: vec![0.0; n],
            step: vec![0.0; n],
            screen: RowScreen::new(m),
            active: Vec::with_capacity(n),
            multipliers: Vec::with_capacity(n),
            changes: 0,
        }
    }

    pub fn variables(&self) -> usize {
        self.n
    }
}

/// Rows `a` (row-major, `b.len() x n`) with offsets `b`: row `i` is `a_i' x + b_i >= 0`.
///
/// The SQP's rows are causal: a point's row depends on the controls up to
/// its interval, so most of each row is zero. `leading[i]` bounds row `i`'s
/// nonzeros to its first `leading[i]` and its last `trailing` entries (the
/// peak and elastic variables), and the slacks skip the rest.
pub struct Rows<'a> {
    pub a: &'a [f64],
    pub b: &'a [f64],
    pub leading: &'a [usize],
    pub trailing: usize,
    /// `|a_i|_2` over the first `n - trailing` entries, kept by the owner:
    /// the rows' normals change less often than `b`.
    pub norms: &'a [f64],
}

impl Rows<'_> {
    pub(super) fn row(&self, i: usize, n: usize) -> &[f64] {
        &self.a[i * n..(i + 1) * n]
    }

    /// `a_i' x + b_i` over the leading part of row `i`.
    #[inline]
    pub(super) fn leading_slack(&self, i: usize, n: usize, x: &[f64]) -> f64 {
        let lead = self.leading[i];
        dot(&self.a[i * n..i * n + lead], &x[..lead]) + self.b[i]
    }

    /// `a_i' x` over the trailing entries of row `i`.
    #[inline]
    pub(super) fn trailing_product(&self, i: usize, n: usize, x: &[f64]) -> f64 {
        let tail = n - self.trailing;
        match (&self.a[i * n + tail..(i + 1) * n], &x[tail..]) {
            ([a0, a1], [x0, x1]) => a0 * x0 + a1 * x1,
            (a, x) => dot(a, x),
        }
    }

    /// `a_i' x + b_i`.
    pub(super) fn slack(&self, i: usize, n: usize, x: &[f64]) -> f64 {
        self.leading_slack(i, n, x) + self.trailing_product(i, n, x)
    }
}

/// `|a_i|_2` over the first `n - trailing` entries of each row of a
/// row-major `a` with `n` columns.
pub fn row_norms(a: &[f64], n: usize, trailing: usize, norms: &mut [f64]) {
    for (norm, row) in norms.iter_mut().zip(a.chunks_exact(n)) {
        let lead = &row[..n - trailing];
        *norm = dot(lead, lead).sqrt();
    }
}

/// Solves the QP into `x`. `hessian` (row-major `n x n`, symmetric) is
/// overwritten by its Cholesky factor. `hint`: rows expected active (e.g.
/// the previous QP's); the solve starts from the largest dual-feasible part
/// of them instead of the unconstrained minimum. Returns the objective value.
#[allow(clippy::too_many_arguments)]
pub fn solve(
    ws: &mut QpWorkspace,
    hessian: &mut [f64],
    gradient: &[f64],
    rows: &Rows<'_>,
    hint: &[usize],
    feasibility_tolerance: f64,
    max_changes: usize,
    x: &mut [f64],
) -> Result<f64, QpError> {
    let n = ws.n;
    let m = rows.b.len();
    debug_assert_eq!(rows.a.len(), m * n);
    debug_assert!(rows.leading.len() == m && rows.norms.len() == m && rows.trailing <= n);
    cholesky(hessian, n)?;
    inverse_transpose_factor(hessian, &mut ws.j, n);
    // x = -G^-1 g = -J J' g
    mat_t_vec(&ws.j, gradient, &mut ws.d, n);
    for i in 0..n {
        x[i] = -(0..n).map(|k| ws.j[i * n + k] * ws.d[k]).sum::<f64>();
    }
    ws.r.fill(0.0);
    ws.active.clear();
    ws.multipliers.clear();
    ws.changes = 0;
    let mut r_norm = 1.0f64;
    let eps = f64::EPSILON;
    if !hint.is_empty() {
        start_from_hint(ws, gradient, rows, hint, &mut r_norm, x);
    }
    let mut objective = objective_value(hessian, gradient, x, n, &mut ws.d);
    ws.screen.reset(rows, n, x)?;

    loop {
        // A NaN slack would never look violated.
        if !x.iter().all(|v| v.is_finite()) {
            return Err(QpError::NotFinite);
        }
        let Some((entering, worst)) =
            ws.screen
                .most_violated(rows, n, x, feasibility_tolerance, &ws.active)
        else {
            return Ok(objective);
        };
        let normal = rows.row(entering, n);
        let mut entering_slack = worst;
        let mut entering_multiplier = 0.0;
        loop {
            ws.changes += 1;
            if ws.changes > max_changes {
                return Err(QpError::IterationLimit(max_changes));
            }
            let q = ws.active.len();
            // d = J' n; primal direction z = J2 d2; dual direction r = R^-1 d1.
            mat_t_vec(&ws.j, normal, &mut ws.d, n);
            for i in 0..n {
                ws.z[i] = (q..n).map(|k| ws.j[i * n + k] * ws.d[k]).sum();
            }
            for i in (0..q).rev() {
                let mut sum = ws.d[i];
                for k in i + 1..q {
                    sum -= ws.r[i * n + k] * ws.step[k];
                }
                ws.step[i] = sum / ws.r[i * n + i];
            }
            // Partial step: the first active multiplier to reach zero.
            let mut partial = f64::INFINITY;
            let mut leaving = None;
            for k in 0..q {
                if ws.step[k] > 0.0 {
                    let t = ws.multipliers[k] / ws.step[k];
                    if t < partial {
                        partial = t;
                        leaving = Some(k);
                    }
                }
            }
            let z_normal = dot(&ws.z, normal);
            let z_norm = ws.z.iter().fold(0.0f64, |a, v| a.max(v.abs()));
            let full = if z_norm > eps * 1e3 && z_normal > 0.0 {
                -entering_slack / z_normal
            } else {
                f64::INFINITY
            };
            let t = partial.min(full);
            if !t.is_finite() {
                return Err(QpError::Infeasible);
            }
            if !full.is_finite() {
                // A step in the dual only, then drop the blocking row.
                for k in 0..q {
                    ws.multipliers[k] -= t * ws.step[k];
                }
                entering_multiplier += t;
                delete_row(ws, leaving.expect("partial step is finite"));
                continue;
            }
            for i in 0..n {
                x[i] += t * ws.z[i];
            }
            let lead = &ws.z[..n - rows.trailing];
            ws.screen.moved(t * dot(lead, lead).sqrt());
            objective += t * z_normal * (0.5 * t + entering_multiplier);
            for k in 0..q {
                ws.multipliers[k] -= t * ws.step[k];
            }
            entering_multiplier += t;
            if t == full {
                if !add_row(ws, &mut r_norm) {
                    return Err(QpError::Degenerate);
                }
                ws.active.push(entering);
                ws.multipliers.push(entering_multiplier);
                break;
            }
            delete_row(ws, leaving.expect("partial step is finite"));
            entering_slack = rows.slack(entering, n, x);
        }
    }
}

/// Makes the hinted rows active (skipping dependent ones) and moves `x` to
/// the minimum on them; drops the most negative multiplier until all are
/// nonnegative, so that the dual method can go on from there.
fn start_from_hint(
    ws: &mut QpWorkspace,
    gradient: &[f64],
    rows: &Rows<'_>,
    hint: &[usize],
    r_norm: &mut f64,
    x: &mut [f64],
) {
    let n = ws.n;
    let m = rows.b.len();
    for &row in hint {
        if row >= m || ws.active.len() == n || ws.active.contains(&row) {
            continue;
        }
        mat_t_vec(&ws.j, rows.row(row, n), &mut ws.d, n);
        if add_row(ws, r_norm) {
            ws.active.push(row);
            ws.multipliers.push(0.0);
        }
    }
    loop {
        let q = ws.active.len();
        // With J = [J1 J2] and J1' N = R: x = -J2 J2' g - J1 R^-T b_A and
        // u = R^-1 (J1' g - R^-T b_A).
        mat_t_vec(&ws.j, gradient, &mut ws.d, n);
        for k in 0..q {
            let mut sum = rows.b[ws.active[k]];
            for i in 0..k {
                sum -= ws.r[i * n + k] * ws.step[i];
            }
            ws.step[k] = sum / ws.r[k * n + k];
        }
        for i in 0..n {
            let free: f64 = (q..n).map(|k| ws.j[i * n + k] * ws.d[k]).sum();
            let held: f64 = (0..q).map(|k| ws.j[i * n + k] * ws.step[k]).sum();
            x[i] = -free - held;
        }
        for k in 0..q {
            ws.z[k] = ws.d[k] - ws.step[k];
        }
        for k in (0..q).rev() {
            let mut sum = ws.z[k];
            for i in k + 1..q {
                sum -= ws.r[k * n + i] * ws.multipliers[i];
            }
            ws.multipliers[k] = sum / ws.r[k * n + k];
        }
        let most_negative = (0..q)
            .filter(|&k| ws.multipliers[k] < 0.0)
            .min_by(|&a, &b| ws.multipliers[a].total_cmp(&ws.multipliers[b]));
        match most_negative {
            Some(k) => delete_row(ws, k),
            None => return,
        }
    }
}

/// `1/2 x' G x + g' x` with `G = L L'` held in the lower triangle of `l`.
fn objective_value(l: &[f64], gradient: &[f64], x: &[f64], n: usize, scratch: &mut [f64]) -> f64 {
    for k in 0..n {
        scratch[k] = (k..n).map(|i| l[i * n + k] * x[i]).sum();
    }
    0.5 * dot(scratch, scratch) + dot(gradient, x)
}

/// In-place lower Cholesky factor `G = L L'` (the lower triangle holds `L`).
fn cholesky(g: &mut [f64], n: usize) -> Result<(), QpError> {
    for j in 0..n {
        let mut diagonal = g[j * n + j];
        for k in 0..j {
            diagonal -= g[j * n + k] * g[j * n + k];
        }
        if diagonal <= 0.0 || !diagonal.is_finite() {
            return Err(QpError::NotPositiveDefinite);
        }
        let l_jj = diagonal.sqrt();
        g[j * n + j] = l_jj;
        for i in j + 1..n {
            let mut sum = g[i * n + j];
            for k in 0..j {
                sum -= g[i * n + k] * g[j * n + k];
            }
            g[i * n + j] = sum / l_jj;
        }
    }
    Ok(())
}

/// `J = L^-T` (upper triangular) from the lower factor in `l`.
fn inverse_transpose_factor(l: &[f64], j: &mut [f64], n: usize) {
    j.fill(0.0);
    // Column c of L^-1 by forward substitution; J = (L^-1)', so it is row c of J.
    for c in 0..n {
        for i in c..n {
            let mut sum = if i == c { 1.0 } else { 0.0 };
            for k in c..i {
                sum -= l[i * n + k] * j[c * n + k];
            }
            j[c * n + i] = sum / l[i * n + i];
        }
    }
}

/// `out = M' v` for row-major `n x n` `M`.
fn mat_t_vec(m: &[f64], v: &[f64], out: &mut [f64], n: usize) {
    out.fill(0.0);
    for i in 0..n {
        let vi = v[i];
        if vi != 0.0 {
            for k in 0..n {
                out[k] += m[i * n + k] * vi;
            }
        }
    }
}

/// In four lanes, so that the compiler can vectorise it.
pub(super) fn dot(a: &[f64], b: &[f64]) -> f64 {
    debug_assert_eq!(a.len(), b.len());
    let mut lanes = [0.0; 4];
    let (a4, b4) = (a.chunks_exact(4), b.chunks_exact(4));
    let tail: f64 = a4
        .remainder()
        .iter()
        .zip(b4.remainder())
        .map(|(x, y)| x * y)
        .sum();
    for (x, y) in a4.zip(b4) {
        for k in 0..4 {
            lanes[k] += x[k] * y[k];
        }
    }
    (lanes[0] + lanes[2]) + (lanes[1] + lanes[3]) + tail
}

/// Rotates `d` so that only its first `q + 1` entries are nonzero (rotating
/// `J`'s columns alike) and appends it to `R`. False if the new normal
/// depends on the active ones.
fn add_row(ws: &mut QpWorkspace, r_norm: &mut f64) -> bool {
    let n = ws.n;
    let q = ws.active.len();
    for k in (q + 1..n).rev() {
        let Some((c, s)) = givens(&mut ws.d, k - 1, k) else {
            continue;
        };
        rotate_columns(&mut ws.j, n, n, k - 1, k, c, s);
    }
    for i in 0..=q {
        ws.r[i * n + q] = ws.d[i];
    }
    let pivot = ws.d[q].abs();
    *r_norm = r_norm.max(pivot);
    pivot > f64::EPSILON * *r_norm
}

/// Removes active row at position `position`, restoring `R`'s triangle.
fn delete_row(ws: &mut QpWorkspace, position: usize) {
    let n = ws.n;
    let q = ws.active.len();
    ws.active.remove(position);
    ws.multipliers.remove(position);
    for col in position..q - 1 {
        for i in 0..n {
            ws.r[i * n + col] = ws.r[i * n + col + 1];
        }
    }
    for i in 0..n {
        ws.r[i * n + q - 1] = 0.0;
    }
    let q = q - 1;
    for j in position..q {
        let (a, b) = (ws.r[j * n + j], ws.r[(j + 1) * n + j]);
        // Well-scaled entries: no need for hypot's overflow guard, which costs.
        let h = (a * a + b * b).sqrt();
        if h == 0.0 {
            continue;
        }
        let (mut c, mut s) = (a / h, b / h);
        ws.r[(j + 1) * n + j] = 0.0;
        if c < 0.0 {
            ws.r[j * n + j] = -h;
            c = -c;
            s = -s;
        } else {
            ws.r[j * n + j] = h;
        }
        let nu = s / (1.0 + c);
        for k in j + 1..q {
            let (t1, t2) = (ws.r[j * n + k], ws.r[(j + 1) * n + k]);
            ws.r[j * n + k] = t1 * c + t2 * s;
            ws.r[(j + 1) * n + k] = nu * (t1 + ws.r[j * n + k]) - t2;
        }
        rotate_columns(&mut ws.j, n, n, j, j + 1, c, s);
    }
}

/// A Givens rotation zeroing `v[k]` into `v[k - 1]`; `(c, s)` with `c >= 0`.
fn givens(v: &mut [f64], i: usize, k: usize) -> Option<(f64, f64)> {
    let (a, b) = (v[i], v[k]);
    if b == 0.0 {
        return None;
    }
    let h = (a * a + b * b).sqrt();
    let (mut c, mut s) = (a / h, b / h);
    v[k] = 0.0;
    if c < 0.0 {
        c = -c;
        s = -s;
        v[i] = -h;
    } else {
        v[i] = h;
    }
    Some((c, s))
}

/// Applies the rotation to columns `i` and `k` of a row-major matrix
/// (`quadprog`'s form, with `nu = s / (1 + c)`).
fn rotate_columns(m: &mut [f64], rows: usize, n: usize, i: usize, k: usize, c: f64, s: f64) {
    let nu = s / (1.0 + c);
    for row in 0..rows {
        let (t1, t2) = (m[row * n + i], m[row * n + k]);
        let new_i = t1 * c + t2 * s;
        m[row * n + i] = new_i;
        m[row * n + k] = nu * (t1 + new_i) - t2;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Calls `f` with `a`, `b` as dense rows (no structural zeros).
    fn with_dense_rows<R>(a: &[f64], b: &[f64], n: usize, f: impl FnOnce(&Rows<'_>) -> R) -> R {
        let leading = vec![n; b.len()];
        let mut norms = vec![0.0; b.len()];
        row_norms(a, n, 0, &mut norms);
        f(&Rows {
            a,
            b,
            leading: &leading,
            trailing: 0,
            norms: &norms,
        })
    }

    fn solve_small(g: &[f64], c: &[f64], a: &[f64], b: &[f64]) -> (Vec<f64>, QpWorkspace) {
        let n = c.len();
        let mut ws = QpWorkspace::new(n, b.len());
        let mut hessian = g.to_vec();
        let mut x = vec![0.0; n];
        with_dense_rows(a, b, n, |rows| {
            solve(&mut ws, &mut hessian, c, rows, &[], 1e-12, 100, &mut x)
        })
        .expect("solvable");
        (x, ws)
    }

    #[test]
    fn unconstrained_minimum_when_no_row_binds() {
        let (x, ws) = solve_small(&[2.0, 0.0, 0.0, 4.0], &[-2.0, -4.0], &[1.0, 0.0], &[5.0]);
        assert!((x[0] - 1.0).abs() < 1e-12 && (x[1] - 1.0).abs() < 1e-12);
        assert!(ws.active.is_empty());
    }

    /// quadprog's documented example: min -d'x + x'x/2 (G = I, d = (0, 5, 0))
    /// s.t. A'x >= b with solution (0.4762, 1.0476, 2.0952).
    #[test]
    fn matches_quadprogs_example() {
        let g = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
        let c = [0.0, -5.0, 0.0];
        // Columns of quadprog's Amat as rows; a_i' x - b_i >= 0.
        let a = [-4.0, -3.0, 0.0, 2.0, 1.0, 0.0, 0.0, -2.0, 1.0];
        let b = [8.0, -2.0, 0.0];
        let (x, ws) = solve_small(&g, &c, &a, &b);
        let expected = [0.476_190_5, 1.047_619, 2.095_238];
        for (got, want) in x.iter().zip(expected) {
            assert!((got - want).abs() < 1e-6, "{x:?}");
        }
        // Multipliers satisfy stationarity: G x + c = sum u_i a_i.
        let mut residual = [x[0], x[1] - 5.0, x[2]];
        for (&i, &u) in ws.active.iter().zip(&ws.multipliers) {
            assert!(u >= 0.0);
            for k in 0..3 {
                residual[k] -= u * a[i * 3 + k];
            }
        }
        assert!(residual.iter().all(|r| r.abs() < 1e-9), "{residual:?}");
    }

    /// Any hint, right, wrong or partly dependent, ends at the same optimum;
    /// the right one with no active-set change.
    #[test]
    fn a_hint_changes_the_path_not_the_optimum() {
        let g = [2.0, 0.5, 0.0, 0.5, 1.0, 0.0, 0.0, 0.0, 1.5];
        let c = [1.0, -5.0, 2.0];
        let a = [
            -4.0, -3.0, 0.0, 2.0, 1.0, 0.0, 0.0, -2.0, 1.0, 1.0, 1.0, 1.0, 2.0, 1.0, 0.0,
        ];
        let b = [8.0, -2.0, 0.0, -1.0, -2.0];
        let n = 3;
        let run = |hint: &[usize]| {
            let mut ws = QpWorkspace::new(n, b.len());
            let mut hessian = g.to_vec();
            let mut x = vec![0.0; n];
            let objective = with_dense_rows(&a, &b, n, |rows| {
                solve(&mut ws, &mut hessian, &c, rows, hint, 1e-12, 100, &mut x)
            })
            .expect("solvable");
            (x, objective, ws)
        };
        let (x0, f0, ws0) = run(&[]);
        assert!(!ws0.active.is_empty());
        let exact = ws0.active.clone();
        for hint in [
            exact.clone(),
            vec![0, 1, 2],
            vec![4, 4, 3, 0],
            vec![3, 1, 4],
        ] {
            let (x, f, ws) = run(&hint);
            for (p, q) in x.iter().zip(&x0) {
                assert!((p - q).abs() < 1e-9, "hint {hint:?}: {x:?} vs {x0:?}");
            }
            assert!((f - f0).abs() < 1e-9, "hint {hint:?}: {f} vs {f0}");
            if hint == exact {
                assert_eq!(ws.changes, 0);
            }
        }
    }

    /// min x^2 / 2 in one variable under the rows `a_i x + b_i >= 0`.
    fn solve_one_variable(a: &[f64], b: &[f64]) -> Result<f64, QpError> {
        let mut ws = QpWorkspace::new(1, b.len());
        let (mut hessian, mut x) = (vec![1.0], vec![0.0]);
        with_dense_rows(a, b, 1, |rows| {
            solve(&mut ws, &mut hessian, &[0.0], rows, &[], 1e-12, 100, &mut x)
        })
    }

    #[test]
    fn a_row_that_is_not_finite_is_an_error_not_a_satisfied_row() {
        // x >= 1 and a NaN row: a NaN slack compares as not violated.
        let result = solve_one_variable(&[1.0, f64::NAN], &[-1.0, 0.0]);
        assert_eq!(result, Err(QpError::NotFinite));
    }

    #[test]
    fn inconsistent_rows_are_reported() {
        // x >= 1 and x <= -1.
        let result = solve_one_variable(&[1.0, -1.0], &[-1.0, -1.0]);
        assert_eq!(result, Err(QpError::Infeasible));
    }
}
