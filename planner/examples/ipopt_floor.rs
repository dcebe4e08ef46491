//! Experiment behind the README's "IPOPT floor": IPOPT 3.11 + MUMPS's time
//! per iteration on the planner's sparsity (single shooting: each row couples
//! a dense prefix of the 30 controls) against a multiple-shooting one (each
//! row couples one node's 8 states and 1 control, plus 8 continuity rows per
//! interval), with the same row counts. The functions are synthetic and
//! smooth; only the time per iteration matters. `ROWS=k` sets the rows per
//! integration point (4 = front and rear slip, left and right edge).
//!
//! `taskset -c 1 cargo run --release --example ipopt_floor`
use cis_planner::ipopt::{IpoptSolver, Nlp, NlpSizes, OptionValue};

const INTERVALS: usize = 30;
const POINTS: usize = 300;
fn rows_per_point() -> usize {
    std::env::var("ROWS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(4)
}

struct Toy {
    pattern: Vec<(i32, i32)>,
    n: usize,
    m_eq: usize,
}

impl Toy {
    fn new(multiple_shooting: bool) -> Self {
        let mut pattern = Vec::new();
        let n = if multiple_shooting {
            INTERVALS + 1 + 8 * INTERVALS
        } else {
            INTERVALS + 1
        };
        let s = INTERVALS as i32;
        let node = |j: usize| (INTERVALS + 1 + 8 * j) as i32;
        let mut row = 0;
        for k in 0..POINTS {
            let j = k / 10;
            for r in 0..rows_per_point() {
                if multiple_shooting {
                    for c in 0..8 {
                        pattern.push((row, node(j) + c));
                    }
                    pattern.push((row, j as i32));
                } else {
                    for c in 0..=j {
                        pattern.push((row, c as i32));
                    }
                }
                if r < 2 {
                    pattern.push((row, s));
                }
                row += 1;
            }
        }
        let mut m_eq = 0;
        if multiple_shooting {
            for j in 0..INTERVALS - 1 {
                for i in 0..8 {
                    pattern.push((row, node(j + 1) + i));
                    for c in 0..8 {
                        pattern.push((row, node(j) + c));
                    }
                    pattern.push((row, j as i32));
                    row += 1;
                    m_eq += 1;
                }
            }
        }
        Self { pattern, n, m_eq }
    }
    fn m(&self) -> usize {
        POINTS * rows_per_point() + self.m_eq
    }
}

impl Nlp for Toy {
    fn sizes(&self) -> NlpSizes {
        NlpSizes {
            variables: self.n,
            constraints: self.m(),
            jacobian_nonzeros: self.pattern.len(),
            hessian_nonzeros: 0,
        }
    }
    fn bounds(&self, xl: &mut [f64], xu: &mut [f64], gl: &mut [f64], gu: &mut [f64]) {
        xl.fill(-10.0);
        xu.fill(10.0);
        let ineq = POINTS * rows_per_point();
        gl[..ineq].fill(-1.0);
        gu[..ineq].fill(1.0);
        gl[ineq..].fill(0.0);
        gu[ineq..].fill(0.0);
    }
    fn initial_point(&self, x: &mut [f64]) {
        x.fill(0.01);
    }
    fn jacobian_structure(&self, rows: &mut [i32], cols: &mut [i32]) {
        for (e, (r, c)) in self.pattern.iter().enumerate() {
            rows[e] = *r;
            cols[e] = *c;
        }
    }
    fn objective(&mut self, x: &[f64]) -> Option<f64> {
        Some(x[INTERVALS] + 0.01 * x.iter().map(|v| v * v).sum::<f64>())
    }
    fn objective_gradient(&mut self, x: &[f64], g: &mut [f64]) -> bool {
        for (gi, xi) in g.iter_mut().zip(x) {
            *gi = 0.02 * xi;
        }
        g[INTERVALS] += 1.0;
        true
    }
    fn constraints(&mut self, x: &[f64], g: &mut [f64]) -> bool {
        g.fill(0.0);
        for (e, (r, c)) in self.pattern.iter().enumerate() {
            let w = 0.3 + ((e * 7919) % 13) as f64 * 0.05;
            g[*r as usize] += (w * x[*c as usize]).sin();
        }
        true
    }
    fn jacobian_values(&mut self, x: &[f64], v: &mut [f64]) -> bool {
        for (e, (_, c)) in self.pattern.iter().enumerate() {
            let w = 0.3 + ((e * 7919) % 13) as f64 * 0.05;
            v[e] = w * (w * x[*c as usize]).cos();
        }
        true
    }
}

fn main() {
    for (name, ms) in [("single shooting", false), ("multiple shooting", true)] {
        for aug in ["extended", "sherman-morrison"] {
            for order in [3, 0, 5] {
                let settings = vec![
                    (
                        "hessian_approximation",
                        OptionValue::Str("limited-memory".into()),
                    ),
                    ("limited_memory_max_history", OptionValue::Int(6)),
                    ("limited_memory_aug_solver", OptionValue::Str(aug.into())),
                    ("mumps_pivot_order", OptionValue::Int(order)),
                    ("mu_strategy", OptionValue::Str("adaptive".into())),
                    ("tol", OptionValue::Num(1e-14)),
                    ("max_iter", OptionValue::Int(30)),
                    ("print_level", OptionValue::Int(0)),
                    ("sb", OptionValue::Str("yes".into())),
                ];
                let mut solver = IpoptSolver::new(&settings).unwrap();
                let mut toy = Toy::new(ms);
                let mut best = f64::MAX;
                let mut its = 0;
                for _ in 0..3 {
                    let sol = solver.solve(&mut toy, None).unwrap();
                    best = best.min(sol.solve_time_s);
                    its = sol.iterations;
                }
                println!(
                    "{name:18} {aug:16} order {order}: n {:4} m {:5} nnz {:6}: {:7.1} ms, {its} its, {:.2} ms/it",
                    toy.n, toy.m(), toy.pattern.len(), best * 1e3, best * 1e3 / its.max(1) as f64
                );
            }
        }
    }
}
