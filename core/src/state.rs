//! The 8-element state vector `[x, y, psi, u, v, omega, delta_f, delta_r]`
//! of eq. (1), in SI units and radians. A plain array keeps the hot loops
//! allocation-free; the index constants give the elements their names.

/// State vector `[x_m, y_m, psi_rad, u_m_s, v_m_s, omega_rad_s, delta_f_rad, delta_r_rad]`.
pub type StateVector = [f64; 8];

/// Number of states.
pub const NX: usize = 8;
/// Global x position of the CG, m.
pub const X: usize = 0;
/// Global y position of the CG, m.
pub const Y: usize = 1;
/// Yaw angle, rad.
pub const PSI: usize = 2;
/// Longitudinal velocity, m/s (held constant by the model).
pub const U: usize = 3;
/// Lateral velocity, m/s.
pub const V: usize = 4;
/// Yaw rate, rad/s.
pub const OMEGA: usize = 5;
/// Front steering angle, rad.
pub const DELTA_F: usize = 6;
/// Rear steering angle, rad.
pub const DELTA_R: usize = 7;

/// Names of the states, for messages.
pub const NAMES: [&str; NX] = ["x", "y", "psi", "u", "v", "omega", "delta_f", "delta_r"];

/// Steering rates `[front, rear]` in rad/s: the control of eq. (2).
pub type SteeringRates = [f64; 2];

/// Checks that every element is finite and the speed positive: the
/// preconditions of the model (it divides by `u`).
pub fn check_state(state: &StateVector) -> Result<(), StateError> {
    for (index, value) in state.iter().enumerate() {
        if !value.is_finite() {
            return Err(StateError::NotFinite {
                name: NAMES[index],
                value: *value,
            });
        }
    }
    if state[U] <= 0.0 {
        return Err(StateError::NonPositiveSpeed { u_m_s: state[U] });
    }
    Ok(())
}

/// Why a state vector cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StateError {
    #[error("state element {name} is not finite ({value})")]
    NotFinite { name: &'static str, value: f64 },
    #[error("longitudinal speed must be positive, got u = {u_m_s} m/s")]
    NonPositiveSpeed { u_m_s: f64 },
}
