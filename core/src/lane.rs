//! The centre line of the target lane, which fixes the terminal conditions
//! (10)-(11) read with the notes: the CG ends on the lane centre and the
//! course angle `psi + atan(v/u)` is tangent to it.

use serde::{Deserialize, Serialize};
use std::f64::consts::{FRAC_PI_2, PI};

use crate::state::{StateVector, NX, PSI, U, V, X, Y};

/// Centre line of a lane: a circular arc or a straight line.
// Externally tagged (serde's default): postcard cannot decode internally
// tagged enums.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub enum LaneCentre {
    /// Arc about `centre_m` with radius `radius_m`, driven clockwise (a right
    /// turn) or counter-clockwise.
    Arc {
        centre_m: [f64; 2],
        radius_m: f64,
        clockwise: bool,
    },
    /// Straight line through `origin_m` with direction `heading_rad`.
    Line {
        origin_m: [f64; 2],
        heading_rad: f64,
    },
}

/// The two terminal residuals (zero at a stable end in the lane) and their
/// gradients with respect to the state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TerminalResiduals {
    /// Signed distance of the CG from the lane centre, m (positive to the left).
    pub offset_m: f64,
    /// Course angle minus the lane's tangent direction, wrapped to (-pi, pi], rad.
    pub course_error_rad: f64,
    pub offset_gradient: [f64; NX],
    pub course_gradient: [f64; NX],
}

impl LaneCentre {
    /// Signed curvature, 1/m: positive for a left (counter-clockwise) turn.
    pub fn curvature_1_m(&self) -> f64 {
        match *self {
            LaneCentre::Arc {
                radius_m,
                clockwise,
                ..
            } => {
                if clockwise {
                    -1.0 / radius_m
                } else {
                    1.0 / radius_m
                }
            }
            LaneCentre::Line { .. } => 0.0,
        }
    }

    pub fn is_finite(&self) -> bool {
        match *self {
            LaneCentre::Arc {
                centre_m, radius_m, ..
            } => centre_m.iter().all(|c| c.is_finite()) && radius_m.is_finite() && radius_m > 0.0,
            LaneCentre::Line {
                origin_m,
                heading_rad,
            } => origin_m.iter().all(|c| c.is_finite()) && heading_rad.is_finite(),
        }
    }

    /// Terminal residuals of `state` with respect to this lane.
    pub fn terminal_residuals(&self, state: &StateVector) -> TerminalResiduals {
        let (u, v) = (state[U], state[V]);
        // Course angle psi + atan(v/u) and its gradient.
        let course = state[PSI] + (v / u).atan();
        let d_atan = 1.0 / (1.0 + (v / u) * (v / u));
        let mut course_gradient = [0.0; NX];
        course_gradient[PSI] = 1.0;
        course_gradient[V] = d_atan / u;
        course_gradient[U] = -d_atan * v / (u * u);
        let mut offset_gradient = [0.0; NX];
        match *self {
            LaneCentre::Arc {
                centre_m,
                radius_m,
                clockwise,
            } => {
                let (dx, dy) = (state[X] - centre_m[0], state[Y] - centre_m[1]);
                let distance = dx.hypot(dy);
                let polar = dy.atan2(dx);
                // Clockwise travel: the tangent lags the polar angle by pi/2,
                // and the left side is the outside of the arc.
                let (tangent, left_sign) = if clockwise {
                    (polar - FRAC_PI_2, 1.0)
                } else {
                    (polar + FRAC_PI_2, -1.0)
                };
                offset_gradient[X] = left_sign * dx / distance;
                offset_gradient[Y] = left_sign * dy / distance;
                let r2 = distance * distance;
                course_gradient[X] += dy / r2;
                course_gradient[Y] -= dx / r2;
                TerminalResiduals {
                    offset_m: left_sign * (distance - radius_m),
                    course_error_rad: wrap_angle(course - tangent),
                    offset_gradient,
                    course_gradient,
                }
            }
            LaneCentre::Line {
                origin_m,
                heading_rad,
            } => {
                let (sin_h, cos_h) = heading_rad.sin_cos();
                let (dx, dy) = (state[X] - origin_m[0], state[Y] - origin_m[1]);
                offset_gradient[X] = -sin_h;
                offset_gradient[Y] = cos_h;
                TerminalResiduals {
                    offset_m: cos_h * dy - sin_h * dx,
                    course_error_rad: wrap_angle(course - heading_rad),
                    offset_gradient,
                    course_gradient,
                }
            }
        }
    }
}

/// Wraps an angle to (-pi, pi].
pub fn wrap_angle(angle_rad: f64) -> f64 {
    let wrapped = (angle_rad + PI).rem_euclid(2.0 * PI) - PI;
    if wrapped <= -PI {
        wrapped + 2.0 * PI
    } else {
        wrapped
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check_gradients(lane: &LaneCentre, state: &StateVector) {
        let r = lane.terminal_residuals(state);
        for j in 0..NX {
            let h = 1e-6;
            let (mut plus, mut minus) = (*state, *state);
            plus[j] += h;
            minus[j] -= h;
            let (rp, rm) = (
                lane.terminal_residuals(&plus),
                lane.terminal_residuals(&minus),
            );
            let d_offset = (rp.offset_m - rm.offset_m) / (2.0 * h);
            let d_course = (rp.course_error_rad - rm.course_error_rad) / (2.0 * h);
            assert!(
                (r.offset_gradient[j] - d_offset).abs() < 1e-7,
                "offset / x{j}"
            );
            assert!(
                (r.course_gradient[j] - d_course).abs() < 1e-7,
                "course / x{j}"
            );
        }
    }

    #[test]
    fn arc_residuals_vanish_on_the_lane_and_gradients_match() {
        let lane = LaneCentre::Arc {
            centre_m: [0.0, -500.0],
            radius_m: 503.7,
            clockwise: true,
        };
        // On the arc at polar angle 80 degrees, heading tangent (clockwise).
        let polar = 80f64.to_radians();
        let state = [
            503.7 * polar.cos(),
            -500.0 + 503.7 * polar.sin(),
            polar - FRAC_PI_2,
            35.0,
            0.0,
            -0.07,
            0.0,
            0.0,
        ];
        let r = lane.terminal_residuals(&state);
        assert!(r.offset_m.abs() < 1e-9 && r.course_error_rad.abs() < 1e-12);
        check_gradients(&lane, &[100.0, -7.0, -0.2, 35.0, -0.3, -0.07, -0.01, 0.0]);
        let ccw = LaneCentre::Arc {
            centre_m: [0.0, 500.0],
            radius_m: 496.3,
            clockwise: false,
        };
        check_gradients(&ccw, &[100.0, 7.0, 0.2, 35.0, 0.3, 0.07, 0.01, 0.0]);
    }

    #[test]
    fn line_offset_is_positive_to_the_left() {
        let lane = LaneCentre::Line {
            origin_m: [0.0, 3.7],
            heading_rad: 0.0,
        };
        let r = lane.terminal_residuals(&[90.0, 4.0, 0.0, 35.0, 0.0, 0.0, 0.0, 0.0]);
        assert!((r.offset_m - 0.3).abs() < 1e-12);
        check_gradients(&lane, &[90.0, 4.0, 0.01, 35.0, 0.2, 0.0, 0.0, 0.0]);
    }

    #[test]
    fn wrap_angle_range() {
        assert!((wrap_angle(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(-0.5) + 0.5).abs() < 1e-15);
        assert!((wrap_angle(2.0 * PI + 0.1) - 0.1).abs() < 1e-12);
    }
}
