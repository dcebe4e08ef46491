//! Classic fourth-order Runge–Kutta step of the model, with the step's
//! exact Jacobians for forward sensitivities.

use crate::model::{derivative, derivative_and_jacobian};
use crate::params::VehicleParams;
use crate::state::{StateVector, SteeringRates, DELTA_F, DELTA_R, NX};

/// One RK4 step of length `step_s` with the steering rates held constant.
pub fn step(
    params: &VehicleParams,
    state: &StateVector,
    rates: &SteeringRates,
    step_s: f64,
) -> StateVector {
    let k1 = derivative(params, state, rates);
    let k2 = derivative(params, &axpy(state, 0.5 * step_s, &k1), rates);
    let k3 = derivative(params, &axpy(state, 0.5 * step_s, &k2), rates);
    let k4 = derivative(params, &axpy(state, step_s, &k3), rates);
    let mut next = *state;
    for i in 0..NX {
        next[i] += step_s / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
    next
}

/// Jacobians of one RK4 step: `d next / d state` (8x8, row-major) and
/// `d next / d rates` (8x2).
#[derive(Debug, Clone, Copy)]
pub struct StepJacobian {
    pub d_state: [[f64; NX]; NX],
    pub d_rates: [[f64; 2]; NX],
}

/// One RK4 step and its exact Jacobians (the chain rule through the four stages).
pub fn step_with_jacobian(
    params: &VehicleParams,
    state: &StateVector,
    rates: &SteeringRates,
    step_s: f64,
) -> (StateVector, StepJacobian) {
    let h = step_s;
    let (k1, a1) = derivative_and_jacobian(params, state, rates);
    let s2 = axpy(state, 0.5 * h, &k1);
    let (k2, a2) = derivative_and_jacobian(params, &s2, rates);
    let s3 = axpy(state, 0.5 * h, &k2);
    let (k3, a3) = derivative_and_jacobian(params, &s3, rates);
    let s4 = axpy(state, h, &k3);
    let (k4, a4) = derivative_and_jacobian(params, &s4, rates);

    // Stage sensitivities M_k = d k_k / d x and N_k = d k_k / d u, with the
    // control entering f as the identity on the two steering rows (B).
    let b = control_matrix();
    let m1 = a1;
    let m2 = mat_mul(&a2, &identity_plus(0.5 * h, &m1));
    let m3 = mat_mul(&a3, &identity_plus(0.5 * h, &m2));
    let m4 = mat_mul(&a4, &identity_plus(h, &m3));
    let n1 = b;
    let n2 = add_b(&mat_mul_n(&a2, &n1, 0.5 * h));
    let n3 = add_b(&mat_mul_n(&a3, &n2, 0.5 * h));
    let n4 = add_b(&mat_mul_n(&a4, &n3, h));

    let mut next = *state;
    let mut jac = StepJacobian {
        d_state: [[0.0; NX]; NX],
        d_rates: [[0.0; 2]; NX],
    };
    let w = h / 6.0;
    for i in 0..NX {
        next[i] += w * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        for j in 0..NX {
            jac.d_state[i][j] = w * (m1[i][j] + 2.0 * m2[i][j] + 2.0 * m3[i][j] + m4[i][j]);
        }
        jac.d_state[i][i] += 1.0;
        for j in 0..2 {
            jac.d_rates[i][j] = w * (n1[i][j] + 2.0 * n2[i][j] + 2.0 * n3[i][j] + n4[i][j]);
        }
    }
    (next, jac)
}

fn axpy(state: &StateVector, scale: f64, rate: &StateVector) -> StateVector {
    let mut out = *state;
    for i in 0..NX {
        out[i] += scale * rate[i];
    }
    out
}

fn control_matrix() -> [[f64; 2]; NX] {
    let mut b = [[0.0; 2]; NX];
    b[DELTA_F][0] = 1.0;
    b[DELTA_R][1] = 1.0;
    b
}

fn add_b(n: &[[f64; 2]; NX]) -> [[f64; 2]; NX] {
    let mut out = *n;
    out[DELTA_F][0] += 1.0;
    out[DELTA_R][1] += 1.0;
    out
}

fn identity_plus(scale: f64, m: &[[f64; NX]; NX]) -> [[f64; NX]; NX] {
    let mut out = [[0.0; NX]; NX];
    for i in 0..NX {
        for j in 0..NX {
            out[i][j] = scale * m[i][j];
        }
        out[i][i] += 1.0;
    }
    out
}

fn mat_mul(a: &[[f64; NX]; NX], b: &[[f64; NX]; NX]) -> [[f64; NX]; NX] {
    let mut out = [[0.0; NX]; NX];
    for i in 0..NX {
        for k in 0..NX {
            let aik = a[i][k];
            if aik != 0.0 {
                for j in 0..NX {
                    out[i][j] += aik * b[k][j];
                }
            }
        }
    }
    out
}

fn mat_mul_n(a: &[[f64; NX]; NX], n: &[[f64; 2]; NX], scale: f64) -> [[f64; 2]; NX] {
    let mut out = [[0.0; 2]; NX];
    for i in 0..NX {
        for k in 0..NX {
            let aik = a[i][k] * scale;
            out[i][0] += aik * n[k][0];
            out[i][1] += aik * n[k][1];
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::state::U;

    #[test]
    fn step_jacobian_matches_central_differences() {
        let params = VehicleParams::default();
        let state = [1.0, 0.5, 0.05, 35.0, -0.3, -0.06, 0.03, -0.01];
        let rates = [0.2, -0.1];
        let h = 0.01;
        let (next, jac) = step_with_jacobian(&params, &state, &rates, h);
        assert_eq!(next, step(&params, &state, &rates, h));
        for j in 0..NX {
            let eps = 1e-6;
            let (mut plus, mut minus) = (state, state);
            plus[j] += eps;
            minus[j] -= eps;
            let (fp, fm) = (
                step(&params, &plus, &rates, h),
                step(&params, &minus, &rates, h),
            );
            for i in 0..NX {
                let numeric = (fp[i] - fm[i]) / (2.0 * eps);
                assert!(
                    (jac.d_state[i][j] - numeric).abs() < 1e-7 * numeric.abs().max(1.0),
                    "d x{i}/d x{j}"
                );
            }
        }
        for j in 0..2 {
            let eps = 1e-6;
            let (mut plus, mut minus) = (rates, rates);
            plus[j] += eps;
            minus[j] -= eps;
            let (fp, fm) = (
                step(&params, &state, &plus, h),
                step(&params, &state, &minus, h),
            );
            for i in 0..NX {
                let numeric = (fp[i] - fm[i]) / (2.0 * eps);
                assert!(
                    (jac.d_rates[i][j] - numeric).abs() < 1e-9,
                    "d x{i}/d rate{j}"
                );
            }
        }
        assert_eq!(next[U], state[U], "the model holds the speed constant");
    }
}
