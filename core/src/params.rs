//! Vehicle, tire and steering parameters (Tables I and II of the seed).

use serde::{Deserialize, Serialize};

/// Standard gravity, m/s^2. Table I's "vertical forces" are axle loads in kg.
pub const GRAVITY_M_S2: f64 = 9.81;

/// Single-axle Pacejka curve `F_y = mu F_z sin(C atan(B tan(alpha)))` (eq. 4).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TireParams {
    pub friction_mu: f64,
    pub stiffness_b: f64,
    pub shape_c: f64,
}

impl Default for TireParams {
    fn default() -> Self {
        Self {
            friction_mu: 0.8,
            stiffness_b: 13.0,
            shape_c: 1.285,
        }
    }
}

/// Parameters of the 3-DoF bicycle model (2018 BMW 740i, Table I).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct VehicleParams {
    pub mass_kg: f64,
    pub yaw_inertia_kg_m2: f64,
    /// Distance from the CG forward to the front axle, m (positive).
    pub front_axle_m: f64,
    /// Distance from the CG back to the rear axle, m (positive). Table I
    /// prints it signed (-1.64 m); see [`VehicleParams::rear_axle_position_m`].
    pub rear_axle_m: f64,
    /// Front axle load, kg (Table I's 1016; the force is this times g).
    pub front_axle_load_kg: f64,
    /// Rear axle load, kg (Table I's 966).
    pub rear_axle_load_kg: f64,
    pub width_m: f64,
    /// The front axle's tire curve (both wheels lumped).
    pub front_tire: TireParams,
    /// The rear axle's tire curve; the seed uses one curve for both axles,
    /// a plant may differ per axle (e.g. worn rear tires).
    pub rear_tire: TireParams,
}

impl Default for VehicleParams {
    fn default() -> Self {
        Self {
            mass_kg: 1982.0,
            yaw_inertia_kg_m2: 4892.0,
            front_axle_m: 1.56,
            rear_axle_m: 1.64,
            front_axle_load_kg: 1016.0,
            rear_axle_load_kg: 966.0,
            width_m: 1.9,
            front_tire: TireParams::default(),
            rear_tire: TireParams::default(),
        }
    }
}

impl VehicleParams {
    /// Signed position of the rear axle along the body x axis (-1.64 m): the
    /// value eqs. (4) and (12) use. The yaw equation (3) uses the positive arm.
    pub fn rear_axle_position_m(&self) -> f64 {
        -self.rear_axle_m
    }

    /// Both axles' friction coefficient set to `mu`.
    pub fn with_friction(mut self, mu: f64) -> Self {
        self.front_tire.friction_mu = mu;
        self.rear_tire.friction_mu = mu;
        self
    }

    /// The car at another mass with the same CG position: the axle loads
    /// scale with it (yaw inertia is its own parameter).
    pub fn with_mass(mut self, mass_kg: f64) -> Self {
        let scale = mass_kg / self.mass_kg;
        self.front_axle_load_kg *= scale;
        self.rear_axle_load_kg *= scale;
        self.mass_kg = mass_kg;
        self
    }

    /// The CG moved forward by `shift_m` (negative: back) at the same
    /// wheelbase; the axle loads follow the static moment balance.
    pub fn with_cg_shift(mut self, shift_m: f64) -> Self {
        let wheelbase = self.front_axle_m + self.rear_axle_m;
        self.front_axle_m -= shift_m;
        self.rear_axle_m += shift_m;
        let total_kg = self.front_axle_load_kg + self.rear_axle_load_kg;
        self.front_axle_load_kg = total_kg * self.rear_axle_m / wheelbase;
        self.rear_axle_load_kg = total_kg * self.front_axle_m / wheelbase;
        self
    }

    /// The tire curve of axle 0 (front) or 1 (rear).
    pub fn tire(&self, axle: usize) -> &TireParams {
        if axle == 0 {
            &self.front_tire
        } else {
            &self.rear_tire
        }
    }

    pub fn front_normal_force_n(&self) -> f64 {
        self.front_axle_load_kg * GRAVITY_M_S2
    }

    pub fn rear_normal_force_n(&self) -> f64 {
        self.rear_axle_load_kg * GRAVITY_M_S2
    }
}

/// Steering angle and rate limits (Sec. III-F).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SteeringLimits {
    pub front_max_rad: f64,
    pub front_rate_max_rad_s: f64,
    pub rear_max_rad: f64,
    pub rear_rate_max_rad_s: f64,
}

impl Default for SteeringLimits {
    fn default() -> Self {
        Self {
            front_max_rad: 35f64.to_radians(),
            front_rate_max_rad_s: 70f64.to_radians(),
            rear_max_rad: 10f64.to_radians(),
            rear_rate_max_rad_s: 35f64.to_radians(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn with_mass_scales_the_axle_loads_at_the_same_cg() {
        let nominal = VehicleParams::default();
        let heavy = nominal.with_mass(2279.3);
        assert_eq!(heavy.mass_kg, 2279.3);
        let total = heavy.front_axle_load_kg + heavy.rear_axle_load_kg;
        assert!((total - 2279.3).abs() < 1e-9, "loads sum to {total}");
        let share = |p: &VehicleParams| p.front_axle_load_kg / p.rear_axle_load_kg;
        assert!((share(&heavy) - share(&nominal)).abs() < 1e-12);
        assert_eq!(heavy.yaw_inertia_kg_m2, nominal.yaw_inertia_kg_m2);
    }

    #[test]
    fn with_cg_shift_moves_load_forward_at_the_same_wheelbase() {
        let nominal = VehicleParams::default();
        let shifted = nominal.with_cg_shift(0.1);
        assert!((shifted.front_axle_m - 1.46).abs() < 1e-12);
        assert!((shifted.rear_axle_m - 1.74).abs() < 1e-12);
        let total = shifted.front_axle_load_kg + shifted.rear_axle_load_kg;
        assert!((total - 1982.0).abs() < 1e-9);
        // Static moment balance about the CG.
        let moment = shifted.front_axle_load_kg * shifted.front_axle_m
            - shifted.rear_axle_load_kg * shifted.rear_axle_m;
        assert!(moment.abs() < 1e-9, "moment {moment}");
        assert!(shifted.front_axle_load_kg > nominal.front_axle_load_kg);
        // No shift keeps the balance the loads already have, within Table I's rounding.
        let same = nominal.with_cg_shift(0.0);
        assert!((same.front_axle_load_kg - nominal.front_axle_load_kg).abs() < 5.0);
    }
}
