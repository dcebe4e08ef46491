//! The joint extended Kalman filter of the lateral velocity, the yaw rate
//! and the grip parameters, stepped at the sim's publication period: every
//! published state is a measurement, so the grip is learnt from the first
//! samples of the manoeuvre rather than once per planning interval.

use cis_core::state::{StateVector, OMEGA, V};
use nalgebra::{SMatrix, SVector};

use super::{Covariance, Grip};

/// The filtered vector: v (m/s), omega (rad/s), then the grip.
type Joint = SVector<f64, 5>;
type JointCovariance = SMatrix<f64, 5, 5>;
type Output = SVector<f64, 2>;

/// Forward-difference steps of the filtered elements.
const EPSILON: [f64; 5] = [1e-3, 1e-4, 1e-2, 1e-2, 1e-2];

/// Innovations beyond this many standard deviations (chi-square with two
/// degrees of freedom, 5 sigma) are outliers: the update skips them.
const INNOVATION_GATE_SQUARED: f64 = 25.0;

/// Standard deviations of the noise the filter assumes.
#[derive(Debug, Clone, Copy)]
pub(super) struct FilterNoise {
    /// Measurement noise of v (m/s) and omega (rad/s).
    pub measurement: [f64; 2],
    /// Process noise per step of v, omega, each friction and the inertia
    /// scale: model error and the steering sensor's noise.
    pub process: [f64; 5],
}

#[derive(Debug, Clone)]
pub(super) struct GripFilter {
    z: Joint,
    p: JointCovariance,
    /// The step of the last sample, and the full state there (v and omega
    /// replaced by the filter's).
    at: Option<(u64, StateVector)>,
}

impl GripFilter {
    pub fn new(grip: Grip, covariance: Covariance) -> Self {
        let mut z = Joint::zeros();
        z.fixed_rows_mut::<3>(2).copy_from(&grip);
        let mut p = JointCovariance::zeros();
        p.fixed_view_mut::<3, 3>(2, 2).copy_from(&covariance);
        Self { z, p, at: None }
    }

    pub fn grip(&self) -> Grip {
        self.z.fixed_rows::<3>(2).into_owned()
    }

    pub fn grip_covariance(&self) -> Covariance {
        self.p.fixed_view::<3, 3>(2, 2).into_owned()
    }

    pub fn last_step(&self) -> Option<u64> {
        self.at.map(|(step, _)| step)
    }

    /// Starts the state part afresh from a measurement (the first sample,
    /// or after a gap); the grip and its covariance carry on.
    pub fn restart(&mut self, step: u64, measured: &StateVector, noise: &FilterNoise) {
        self.z[0] = measured[V];
        self.z[1] = measured[OMEGA];
        for r in 0..2 {
            for c in 0..5 {
                self.p[(r, c)] = 0.0;
                self.p[(c, r)] = 0.0;
            }
            self.p[(r, r)] = noise.measurement[r].powi(2);
        }
        self.at = Some((step, *measured));
    }

    /// One step of the model, `model(state, grip)`, with its Jacobian by
    /// forward differences. A grip element with no variance is held.
    pub fn predict(
        &mut self,
        model: impl Fn(&StateVector, &Grip) -> StateVector,
        noise: &FilterNoise,
    ) {
        let Some((step, state)) = self.at else {
            return;
        };
        let evaluate = |z: &Joint| {
            let mut x = state;
            x[V] = z[0];
            x[OMEGA] = z[1];
            model(&x, &z.fixed_rows::<3>(2).into_owned())
        };
        let next = evaluate(&self.z);
        let f = |x: &StateVector| Output::new(x[V], x[OMEGA]);
        let base = f(&next);
        if !(base.iter().all(|v| v.is_finite())) {
            return;
        }
        let mut jacobian = JointCovariance::identity();
        for k in 0..5 {
            if self.p[(k, k)] == 0.0 {
                continue;
            }
            let mut shifted = self.z;
            shifted[k] += EPSILON[k];
            let d = (f(&evaluate(&shifted)) - base) / EPSILON[k];
            jacobian[(0, k)] = d[0];
            jacobian[(1, k)] = d[1];
        }
        let mut q = JointCovariance::zeros();
        for k in 0..5 {
            if self.p[(k, k)] != 0.0 {
                q[(k, k)] = noise.process[k].powi(2);
            }
        }
        self.p = jacobian * self.p * jacobian.transpose() + q;
        self.z[0] = base[0];
        self.z[1] = base[1];
        self.at = Some((step + 1, next));
    }

    /// The update with a measured state's v and omega, in Joseph form
    /// (symmetric and positive whatever the rounding). `false`: an outlier
    /// or a singular innovation, skipped.
    pub fn update(&mut self, measured: &StateVector, noise: &FilterNoise) -> bool {
        let Some((step, _)) = self.at else {
            return false;
        };
        let y = Output::new(measured[V], measured[OMEGA]);
        let residual = y - self.z.fixed_rows::<2>(0);
        let mut h = SMatrix::<f64, 2, 5>::zeros();
        h[(0, 0)] = 1.0;
        h[(1, 1)] = 1.0;
        let r = SMatrix::<f64, 2, 2>::from_diagonal(&Output::new(
            noise.measurement[0].powi(2),
            noise.measurement[1].powi(2),
        ));
        let pht = self.p * h.transpose();
        let accepted = (|| {
            let s_inv = (h * pht + r).try_inverse()?;
            let mahalanobis = (residual.transpose() * s_inv * residual)[(0, 0)];
            // NaN fails the comparison too.
            (mahalanobis <= INNOVATION_GATE_SQUARED).then_some(s_inv)
        })();
        let mut state = measured.to_owned();
        let Some(s_inv) = accepted else {
            state[V] = self.z[0];
            state[OMEGA] = self.z[1];
            self.at = Some((step, state));
            return false;
        };
        let k = pht * s_inv;
        let i_minus_kh = JointCovariance::identity() - k * h;
        self.p = i_minus_kh * self.p * i_minus_kh.transpose() + k * r * k.transpose();
        self.z += k * residual;
        state[V] = self.z[0];
        state[OMEGA] = self.z[1];
        self.at = Some((step, state));
        true
    }

    /// Keeps the grip within its ranges.
    pub fn clamp_grip(&mut self, clamp: impl Fn(Grip) -> Grip) {
        let grip = clamp(self.grip());
        self.z.fixed_rows_mut::<3>(2).copy_from(&grip);
    }
}
