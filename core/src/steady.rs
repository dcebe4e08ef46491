//! Steady cornering (Sec. III-A): the lateral velocity and front steering
//! angle that hold a circle of given curvature with `dv/dt = domega/dt = 0`,
//! the rear wheels straight, and `omega = kappa * sqrt(u^2 + v^2)`.

use crate::model::{derivative, state_jacobian};
use crate::params::VehicleParams;
use crate::state::{StateVector, DELTA_F, NX, OMEGA, U, V};

/// The steady-cornering part of a state: `v`, `omega`, `delta_f`, `delta_r`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SteadyCornering {
    pub v_m_s: f64,
    pub omega_rad_s: f64,
    pub delta_f_rad: f64,
    pub delta_r_rad: f64,
}

impl SteadyCornering {
    /// The state at the origin with this cornering equilibrium and the
    /// course (`psi + atan(v/u)`) along +x, tangent to the lane.
    ///
    /// Reading used: eq. (5) prints `psi_0 = 0`, but with the side slip of
    /// steady cornering (0.9 degrees on the seed curve) a zero yaw points the
    /// velocity off the lane and the car drifts 1.7 m across it in 3 s. The
    /// car holds its lane only with the course tangent, the same condition the
    /// notes give for the terminal state (11).
    pub fn state_at_origin(&self, u_m_s: f64) -> StateVector {
        let yaw_rad = -(self.v_m_s / u_m_s).atan();
        [
            0.0,
            0.0,
            yaw_rad,
            u_m_s,
            self.v_m_s,
            self.omega_rad_s,
            self.delta_f_rad,
            self.delta_r_rad,
        ]
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SteadyError {
    #[error("speed must be positive and finite, got {u_m_s} m/s")]
    BadSpeed { u_m_s: f64 },
    #[error("curvature must be finite, got {curvature_1_m} 1/m")]
    BadCurvature { curvature_1_m: f64 },
    #[error(
        "no steady cornering at {u_m_s} m/s on a {radius_m:.1} m radius: the tires cannot hold it"
    )]
    NoEquilibrium { u_m_s: f64, radius_m: f64 },
}

/// Solves for steady cornering at speed `u_m_s` on signed curvature
/// `curvature_1_m` (positive turns left, counter-clockwise; 0 is straight).
pub fn steady_cornering(
    params: &VehicleParams,
    u_m_s: f64,
    curvature_1_m: f64,
) -> Result<SteadyCornering, SteadyError> {
    if !(u_m_s.is_finite() && u_m_s > 0.0) {
        return Err(SteadyError::BadSpeed { u_m_s });
    }
    if !curvature_1_m.is_finite() {
        return Err(SteadyError::BadCurvature { curvature_1_m });
    }
    let no_equilibrium = || SteadyError::NoEquilibrium {
        u_m_s,
        radius_m: 1.0 / curvature_1_m.abs(),
    };
    if curvature_1_m == 0.0 {
        return Ok(SteadyCornering {
            v_m_s: 0.0,
            omega_rad_s: 0.0,
            delta_f_rad: 0.0,
            delta_r_rad: 0.0,
        });
    }
    // Newton on (v, delta_f); the residuals are (v_dot, omega_dot).
    let (mut v, mut delta_f) = (
        0.0,
        curvature_1_m * (params.front_axle_m + params.rear_axle_m),
    );
    for _ in 0..50 {
        let speed = (u_m_s * u_m_s + v * v).sqrt();
        let mut state = [0.0; NX];
        state[U] = u_m_s;
        state[V] = v;
        state[OMEGA] = curvature_1_m * speed;
        state[DELTA_F] = delta_f;
        let rate = derivative(params, &state, &[0.0, 0.0]);
        let residual = [rate[V], rate[OMEGA]];
        if residual[0].abs() < 1e-12 && residual[1].abs() < 1e-12 {
            return Ok(SteadyCornering {
                v_m_s: v,
                omega_rad_s: state[OMEGA],
                delta_f_rad: delta_f,
                delta_r_rad: 0.0,
            });
        }
        let a = state_jacobian(params, &state);
        let d_omega_d_v = curvature_1_m * v / speed;
        let j = [
            [a[V][V] + a[V][OMEGA] * d_omega_d_v, a[V][DELTA_F]],
            [
                a[OMEGA][V] + a[OMEGA][OMEGA] * d_omega_d_v,
                a[OMEGA][DELTA_F],
            ],
        ];
        let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
        if !det.is_finite() || det.abs() < 1e-300 {
            return Err(no_equilibrium());
        }
        let dv = (residual[0] * j[1][1] - residual[1] * j[0][1]) / det;
        let dd = (j[0][0] * residual[1] - j[1][0] * residual[0]) / det;
        v -= dv;
        delta_f -= dd;
        if !v.is_finite() || !delta_f.is_finite() || delta_f.abs() > 1.0 {
            return Err(no_equilibrium());
        }
    }
    Err(no_equilibrium())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::slip_angles_rad;

    #[test]
    fn seed_equilibrium_holds_the_curve() {
        let params = VehicleParams::default();
        let steady = steady_cornering(&params, 35.0, -1.0 / 500.0).unwrap();
        let state = steady.state_at_origin(35.0);
        let rate = derivative(&params, &state, &[0.0, 0.0]);
        assert!(rate[V].abs() < 1e-10 && rate[OMEGA].abs() < 1e-10);
        assert!(
            steady.delta_f_rad < 0.0,
            "a right-hand curve needs right steer"
        );
        let speed = (35.0f64.powi(2) + steady.v_m_s.powi(2)).sqrt();
        assert!((steady.omega_rad_s + speed / 500.0).abs() < 1e-12);
        // Lateral acceleration 2.45 m/s^2 = 0.25 g on tires with mu 0.8: about 1.1 degrees.
        let [alpha_f, alpha_r] = slip_angles_rad(&params, &state);
        assert!(alpha_f.to_degrees().abs() < 1.5 && alpha_r.to_degrees().abs() < 1.5);
    }

    #[test]
    fn mirrored_curve_gives_mirrored_equilibrium() {
        let params = VehicleParams::default();
        let right = steady_cornering(&params, 35.0, -1.0 / 500.0).unwrap();
        let left = steady_cornering(&params, 35.0, 1.0 / 500.0).unwrap();
        assert!((right.v_m_s + left.v_m_s).abs() < 1e-12);
        assert!((right.delta_f_rad + left.delta_f_rad).abs() < 1e-12);
    }

    #[test]
    fn too_tight_a_curve_has_no_equilibrium() {
        let params = VehicleParams::default();
        // 35 m/s on 50 m needs 24.5 m/s^2, three times what mu = 0.8 gives.
        assert!(matches!(
            steady_cornering(&params, 35.0, 1.0 / 50.0),
            Err(SteadyError::NoEquilibrium { .. })
        ));
    }
}
