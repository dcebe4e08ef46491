//! The 3-DoF bicycle model with Pacejka tires, eqs. (3), (4) and (12),
//! read with the reading notes: axle loads in kg times g, the rear axle at
//! the signed position -l_r in the tire kinematics and the slip, and the
//! positive arm l_r in the yaw equation. The longitudinal speed is held
//! constant (u_dot = 0), as in the paper.

use crate::params::{TireParams, VehicleParams};
use crate::state::{StateVector, SteeringRates, DELTA_F, DELTA_R, NX, OMEGA, PSI, U, V};

/// Time derivative of the state, eq. (3).
pub fn derivative(
    params: &VehicleParams,
    state: &StateVector,
    rates: &SteeringRates,
) -> StateVector {
    let (sin_psi, cos_psi) = state[PSI].sin_cos();
    let [front, rear] = axle_forces(params, state);
    rate_of_change(params, state, rates, sin_psi, cos_psi, &front, &rear)
}

/// Jacobian of [`derivative`] with respect to the state, row-major:
/// `a[i][j] = d f_i / d x_j`. The control enters linearly (only the two
/// steering-angle rows, with coefficient 1), so it needs no Jacobian.
pub fn state_jacobian(params: &VehicleParams, state: &StateVector) -> [[f64; NX]; NX] {
    derivative_and_jacobian(params, state, &[0.0, 0.0]).1
}

/// [`derivative`] and [`state_jacobian`] together, sharing the trigonometry
/// (which is most of their cost); RK4's sensitivities need both per stage.
pub fn derivative_and_jacobian(
    params: &VehicleParams,
    state: &StateVector,
    rates: &SteeringRates,
) -> (StateVector, [[f64; NX]; NX]) {
    let (sin_psi, cos_psi) = state[PSI].sin_cos();
    let (u, v, omega) = (state[U], state[V], state[OMEGA]);
    let [front, rear] = axle_forces(params, state);
    let rate = rate_of_change(params, state, rates, sin_psi, cos_psi, &front, &rear);
    let mut a = [[0.0; NX]; NX];
    a[0][PSI] = -u * sin_psi - v * cos_psi;
    a[0][U] = cos_psi;
    a[0][V] = -sin_psi;
    a[1][PSI] = u * cos_psi - v * sin_psi;
    a[1][U] = sin_psi;
    a[1][V] = cos_psi;
    a[2][OMEGA] = 1.0;
    // Lateral force per unit derivative, summed over the axles.
    let m = params.mass_kg;
    let izz = params.yaw_inertia_kg_m2;
    for (force, arm, steer) in [
        (&front, params.front_axle_m, DELTA_F),
        (&rear, -params.rear_axle_m, DELTA_R),
    ] {
        a[4][U] += force.d_du / m;
        a[4][V] += force.d_dv / m;
        a[4][OMEGA] += force.d_domega / m;
        a[4][steer] += force.d_ddelta / m;
        a[5][U] += force.d_du * arm / izz;
        a[5][V] += force.d_dv * arm / izz;
        a[5][OMEGA] += force.d_domega * arm / izz;
        a[5][steer] += force.d_ddelta * arm / izz;
    }
    a[4][U] -= omega;
    a[4][OMEGA] -= u;
    (rate, a)
}

/// The longitudinal force the tires have left at `state`, summed over the
/// axles, N: each axle's friction circle less its lateral force,
/// `sqrt((mu F_z)^2 - F_y^2)` (the lateral demand first). On a straight
/// run it is the whole `mu F_z` of both axles.
pub fn longitudinal_grip_left_n(params: &VehicleParams, state: &StateVector) -> f64 {
    axle_forces(params, state)
        .iter()
        .map(|axle| {
            (axle.peak_n * axle.peak_n - axle.tire_n * axle.tire_n)
                .max(0.0)
                .sqrt()
        })
        .sum()
}

fn axle_forces(params: &VehicleParams, state: &StateVector) -> [AxleForce; 2] {
    [
        axle_force(
            &params.front_tire,
            params.front_normal_force_n(),
            params.front_axle_m,
            state,
            DELTA_F,
        ),
        axle_force(
            &params.rear_tire,
            params.rear_normal_force_n(),
            params.rear_axle_position_m(),
            state,
            DELTA_R,
        ),
    ]
}

fn rate_of_change(
    params: &VehicleParams,
    state: &StateVector,
    rates: &SteeringRates,
    sin_psi: f64,
    cos_psi: f64,
    front: &AxleForce,
    rear: &AxleForce,
) -> StateVector {
    let (u, v, omega) = (state[U], state[V], state[OMEGA]);
    [
        u * cos_psi - v * sin_psi,
        u * sin_psi + v * cos_psi,
        omega,
        0.0,
        -u * omega + (front.lateral_n + rear.lateral_n) / params.mass_kg,
        (front.lateral_n * params.front_axle_m - rear.lateral_n * params.rear_axle_m)
            / params.yaw_inertia_kg_m2,
        rates[0],
        rates[1],
    ]
}

/// Tire slip angle of one axle, eq. (12): `alpha = delta - atan((v + omega L) / u)`,
/// with `L` the signed axle position (+l_f front, -l_r rear), rad.
pub fn slip_angle_rad(state: &StateVector, axle_position_m: f64, steer: usize) -> f64 {
    state[steer] - ((state[V] + state[OMEGA] * axle_position_m) / state[U]).atan()
}

/// Front and rear slip angles `[alpha_f, alpha_r]`, rad.
pub fn slip_angles_rad(params: &VehicleParams, state: &StateVector) -> [f64; 2] {
    [
        slip_angle_rad(state, params.front_axle_m, DELTA_F),
        slip_angle_rad(state, params.rear_axle_position_m(), DELTA_R),
    ]
}

/// Gradient of [`slip_angle_rad`] with respect to the state (nonzero in v, omega, delta).
pub fn slip_angle_gradient(state: &StateVector, axle_position_m: f64, steer: usize) -> [f64; NX] {
    let u = state[U];
    let ratio = (state[V] + state[OMEGA] * axle_position_m) / u;
    let d_atan = 1.0 / (1.0 + ratio * ratio);
    let mut gradient = [0.0; NX];
    gradient[U] = d_atan * ratio / u;
    gradient[V] = -d_atan / u;
    gradient[OMEGA] = -d_atan * axle_position_m / u;
    gradient[steer] = 1.0;
    gradient
}

/// Lateral axle force projected on the body y axis (`F_y cos(delta)`), with
/// its partial derivatives.
struct AxleForce {
    /// The tire's own lateral force `F_y` and its friction limit `mu F_z`, N.
    tire_n: f64,
    peak_n: f64,
    lateral_n: f64,
    d_du: f64,
    d_dv: f64,
    d_domega: f64,
    d_ddelta: f64,
}

/// Eq. (4) for one axle at signed position `axle_position_m`.
fn axle_force(
    tire: &TireParams,
    normal_force_n: f64,
    axle_position_m: f64,
    state: &StateVector,
    steer: usize,
) -> AxleForce {
    let (u, delta) = (state[U], state[steer]);
    let (sin_d, cos_d) = delta.sin_cos();
    let lateral_speed = state[V] + state[OMEGA] * axle_position_m;
    let vx = u * cos_d + lateral_speed * sin_d;
    let vy = -u * sin_d + lateral_speed * cos_d;
    let ratio = vy / vx;
    let inner = tire.shape_c * (tire.stiffness_b * ratio).atan();
    let (sin_inner, cos_inner) = inner.sin_cos();
    let peak = tire.friction_mu * normal_force_n;
    let force = -peak * sin_inner;
    let br = tire.stiffness_b * ratio;
    let d_force_d_ratio = -peak * cos_inner * tire.shape_c * tire.stiffness_b / (1.0 + br * br);
    // d(vy/vx) by the quotient rule.
    let d_ratio_du = (-sin_d - ratio * cos_d) / vx;
    let d_ratio_dlat = (cos_d - ratio * sin_d) / vx;
    let d_ratio_ddelta = -1.0 - ratio * ratio;
    let d_lat_dv = d_force_d_ratio * d_ratio_dlat * cos_d;
    AxleForce {
        tire_n: force,
        peak_n: peak,
        lateral_n: force * cos_d,
        d_du: d_force_d_ratio * d_ratio_du * cos_d,
        d_dv: d_lat_dv,
        d_domega: d_lat_dv * axle_position_m,
        d_ddelta: d_force_d_ratio * d_ratio_ddelta * cos_d - force * sin_d,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample_state() -> StateVector {
        [3.0, -1.0, 0.1, 35.0, -0.4, -0.07, 0.02, 0.01]
    }

    #[test]
    fn state_jacobian_matches_central_differences() {
        let params = VehicleParams::default();
        let state = sample_state();
        let rates = [0.1, -0.05];
        let analytic = state_jacobian(&params, &state);
        for j in 0..NX {
            let h = 1e-6 * state[j].abs().max(1.0);
            let (mut plus, mut minus) = (state, state);
            plus[j] += h;
            minus[j] -= h;
            let (fp, fm) = (
                derivative(&params, &plus, &rates),
                derivative(&params, &minus, &rates),
            );
            for i in 0..NX {
                let numeric = (fp[i] - fm[i]) / (2.0 * h);
                let scale = numeric.abs().max(1.0);
                assert!(
                    (analytic[i][j] - numeric).abs() <= 1e-6 * scale,
                    "d f{i}/d x{j}: analytic {} vs numeric {numeric}",
                    analytic[i][j]
                );
            }
        }
    }

    #[test]
    fn slip_gradient_matches_central_differences() {
        let params = VehicleParams::default();
        let state = sample_state();
        for (position, steer) in [
            (params.front_axle_m, DELTA_F),
            (params.rear_axle_position_m(), DELTA_R),
        ] {
            let analytic = slip_angle_gradient(&state, position, steer);
            for j in 0..NX {
                let h = 1e-6;
                let (mut plus, mut minus) = (state, state);
                plus[j] += h;
                minus[j] -= h;
                let numeric = (slip_angle_rad(&plus, position, steer)
                    - slip_angle_rad(&minus, position, steer))
                    / (2.0 * h);
                assert!((analytic[j] - numeric).abs() < 1e-8, "d alpha / d x{j}");
            }
        }
    }

    #[test]
    fn left_steer_turns_left() {
        let params = VehicleParams::default();
        let mut state = [0.0; NX];
        state[U] = 35.0;
        state[DELTA_F] = 0.01;
        let rate = derivative(&params, &state, &[0.0, 0.0]);
        assert!(rate[V] > 0.0, "lateral acceleration should point left");
        assert!(
            rate[OMEGA] > 0.0,
            "yaw acceleration should be counter-clockwise"
        );
    }

    #[test]
    fn rear_slip_uses_signed_axle_position() {
        let params = VehicleParams::default();
        let mut state = [0.0; NX];
        state[U] = 35.0;
        state[OMEGA] = 0.1;
        let [_, alpha_r] = slip_angles_rad(&params, &state);
        // A positive yaw rate swings the rear axle to the right: v_rear = -1.64 * 0.1.
        let expected = -((-1.64f64 * 0.1) / 35.0).atan();
        assert!((alpha_r - expected).abs() < 1e-15);
    }
}
