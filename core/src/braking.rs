//! The braking check a collision-imminent steering system makes first: does
//! braking alone, in the car's lane, avoid the obstacle? The seed's premise
//! is to steer only when it does not ("inside the safe braking distance").
//!
//! Model: after a dead time (the brake's build-up; a linear build-up over
//! `T` is, to first order, a dead time of `T/2`) the car decelerates along
//! its lane until it stops or matches the obstacle's speed. The obstacle
//! keeps a constant speed along the same lane. On a straight lane the
//! deceleration is `A = fraction * mu * g`. On a curve of curvature `k` the
//! tires first hold the car on the lane (`k u^2` of lateral acceleration)
//! and brake with what the friction circle leaves, `sqrt(A^2 - (k u^2)^2)`
//! (lateral demand first, as the plant's brakes do; with the plant's
//! per-axle friction and brake share the plant brakes at least this hard
//! when both axles have the same friction): less at speed, the
//! full `A` as the car slows.

use serde::{Deserialize, Serialize};

use crate::params::{VehicleParams, GRAVITY_M_S2};

/// Upper bound of the accepted friction coefficient (racing slicks reach
/// about 1.7; beyond that a value is more likely a typo than a tire).
pub const MAX_FRICTION_MU: f64 = 2.0;
/// Upper bound of the accepted brake delay, s.
pub const MAX_DELAY_S: f64 = 2.0;
/// The default brake delay, s: a hydraulic brake's pressure build-up
/// under an automatic emergency-braking command, as a dead time.
pub const DEFAULT_DELAY_S: f64 = 0.2;

/// A braking input outside its documented range, named by its field.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{name} = {value}: {why}")]
pub struct BrakingError {
    pub name: &'static str,
    pub value: f64,
    pub why: &'static str,
}

fn check(name: &'static str, value: f64, ok: bool, why: &'static str) -> Result<(), BrakingError> {
    if value.is_finite() && ok {
        Ok(())
    } else {
        Err(BrakingError { name, value, why })
    }
}

/// How the car brakes: its deceleration and the delay before it starts.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BrakingModel {
    /// The tire-road friction the planner assumes, in (0, 2].
    pub friction_mu: f64,
    /// The share of that friction the brakes use, in (0, 1] (1 = full ABS braking).
    pub deceleration_fraction: f64,
    /// Dead time from the decision to full deceleration, s, in [0, 2].
    pub delay_s: f64,
}

impl BrakingModel {
    /// A checked model; each error names the field and its range.
    pub fn new(
        friction_mu: f64,
        deceleration_fraction: f64,
        delay_s: f64,
    ) -> Result<Self, BrakingError> {
        check(
            "friction_mu",
            friction_mu,
            friction_mu > 0.0 && friction_mu <= MAX_FRICTION_MU,
            "must be in (0, 2]",
        )?;
        check(
            "deceleration_fraction",
            deceleration_fraction,
            deceleration_fraction > 0.0 && deceleration_fraction <= 1.0,
            "must be in (0, 1]",
        )?;
        check(
            "delay_s",
            delay_s,
            (0.0..=MAX_DELAY_S).contains(&delay_s),
            "must be in [0, 2] s",
        )?;
        Ok(Self {
            friction_mu,
            deceleration_fraction,
            delay_s,
        })
    }

    /// The model with the friction the planner's vehicle parameters assume.
    /// With different front and rear friction, the axle loads weight them
    /// (ideal brake balance on static loads).
    pub fn for_vehicle(
        params: &VehicleParams,
        deceleration_fraction: f64,
        delay_s: f64,
    ) -> Result<Self, BrakingError> {
        Self::new(braking_friction(params), deceleration_fraction, delay_s)
    }

    /// The deceleration once the brakes are on, on a straight lane, m/s^2.
    pub fn deceleration_m_s2(&self) -> f64 {
        self.deceleration_fraction * self.friction_mu * GRAVITY_M_S2
    }

    /// The deceleration at `speed_m_s` on a lane of curvature
    /// `curvature_1_m` (either sign), m/s^2: what the friction circle
    /// leaves once the lane's lateral acceleration is held; 0 when the
    /// curve takes all of it.
    pub fn deceleration_on_curve_m_s2(&self, speed_m_s: f64, curvature_1_m: f64) -> f64 {
        let full = self.deceleration_m_s2();
        let lateral = curvature_1_m.abs() * speed_m_s * speed_m_s;
        (full * full - lateral * lateral).max(0.0).sqrt()
    }

    /// Distance from the decision to standstill from `speed_m_s`, m: the
    /// delay at constant speed plus `v^2 / (2 a)`.
    pub fn stopping_distance_m(&self, speed_m_s: f64) -> Result<f64, BrakingError> {
        check_speed("speed_m_s", speed_m_s)?;
        Ok(self.closing(speed_m_s, 0.0))
    }

    /// How much the gap to an obstacle ahead shrinks before the car has
    /// slowed to the obstacle's speed, m (for a stationary obstacle, the
    /// stopping distance). An obstacle as fast or faster never gets closer.
    pub fn closing_distance_m(
        &self,
        speed_m_s: f64,
        obstacle_speed_m_s: f64,
    ) -> Result<f64, BrakingError> {
        check_speed("speed_m_s", speed_m_s)?;
        check_speed("obstacle_speed_m_s", obstacle_speed_m_s)?;
        Ok(self.closing(speed_m_s, obstacle_speed_m_s))
    }

    /// [`Self::closing_distance_m`] on a lane of curvature `curvature_1_m`
    /// (either sign; 0 = straight), m; infinite where the curve leaves the
    /// brakes nothing at this speed.
    pub fn closing_distance_on_curve_m(
        &self,
        speed_m_s: f64,
        obstacle_speed_m_s: f64,
        curvature_1_m: f64,
    ) -> Result<f64, BrakingError> {
        check_speed("speed_m_s", speed_m_s)?;
        check_speed("obstacle_speed_m_s", obstacle_speed_m_s)?;
        check("curvature_1_m", curvature_1_m, true, "must be finite (1/m)")?;
        Ok(self.closing_on_curve(speed_m_s, obstacle_speed_m_s, curvature_1_m))
    }

    fn closing(&self, speed_m_s: f64, obstacle_speed_m_s: f64) -> f64 {
        // In the obstacle's frame the car closes at the speed difference and
        // the deceleration is the same: the minimum gap comes when it is 0.
        let closing_m_s = (speed_m_s - obstacle_speed_m_s).max(0.0);
        closing_m_s * self.delay_s + closing_m_s * closing_m_s / (2.0 * self.deceleration_m_s2())
    }

    /// The gap's fall from `u0` down to the obstacle's speed `v`, with
    /// `a(u) = sqrt(A^2 - k^2 u^4)`: the delay's part plus
    /// `int_v^u0 (u - v) / a(u) du`. The `u / a` part has a closed form
    /// (`w = u^2`: `asin(k w / A) / 2k`); the `v / a` part is integrated by
    /// two-point Gauss-Legendre after `u = u0 - (u0 - v) s^2`, which keeps
    /// the integrand bounded as `k u0^2` nears `A` (`1 / a` is singular
    /// there like an inverse square root; the rule never evaluates the
    /// end, where the bounded integrand still has a sharp knee). Never
    /// less than on a straight lane: `a(u) <= A`.
    fn closing_on_curve(&self, u0: f64, v: f64, curvature_1_m: f64) -> f64 {
        let k = curvature_1_m.abs();
        if k == 0.0 || u0 <= v {
            return self.closing(u0, v);
        }
        let full = self.deceleration_m_s2();
        if k * u0 * u0 >= full {
            return f64::INFINITY;
        }
        let travelled = ((k * u0 * u0 / full).asin() - (k * v * v / full).asin()) / (2.0 * k);
        let mut time_s = 0.0;
        if v > 0.0 {
            const INTERVALS: usize = 64;
            let h = 1.0 / INTERVALS as f64;
            let node = 0.5 / 3f64.sqrt();
            // dt = du / a(u) with du = 2 (u0 - v) s ds.
            let integrand = |s: f64| {
                let u = u0 - (u0 - v) * s * s;
                2.0 * (u0 - v) * s / self.deceleration_on_curve_m_s2(u, k)
            };
            let gauss = |from: f64, to: f64| {
                let width = to - from;
                (integrand(from + (0.5 - node) * width) + integrand(from + (0.5 + node) * width))
                    * width
                    / 2.0
            };
            // Near the limit the integrand rises from 0 to its plateau within
            // a sliver of the first interval: halve it down to 2^-40 of h so
            // that the knee is resolved, not averaged over (which
            // overestimated the time, so underestimated the distance).
            const HALVINGS: usize = 40;
            let mut first = 0.0;
            let mut upper = h;
            for _ in 0..HALVINGS {
                first += gauss(0.5 * upper, upper);
                upper *= 0.5;
            }
            first += gauss(0.0, upper);
            let rest: f64 = (1..INTERVALS)
                .map(|i| gauss(i as f64 * h, (i + 1) as f64 * h))
                .sum();
            time_s = first + rest;
        }
        let curve = (u0 - v) * self.delay_s + travelled - v * time_s;
        curve.max(self.closing(u0, v))
    }
}

/// The friction a car's brakes can use: the tires' friction, weighted by
/// the axle loads (ideal brake balance on static loads).
pub fn braking_friction(params: &VehicleParams) -> f64 {
    let (front, rear) = (params.front_axle_load_kg, params.rear_axle_load_kg);
    (params.front_tire.friction_mu * front + params.rear_tire.friction_mu * rear) / (front + rear)
}

/// Speeds are along the lane, forwards: an obstacle coming towards the car
/// never stops in this model, so braking could never avoid it.
fn check_speed(name: &'static str, value: f64) -> Result<(), BrakingError> {
    check(
        name,
        value,
        value >= 0.0,
        "must be finite and >= 0 m/s (forwards along the lane)",
    )
}

/// The encounter to judge: where the obstacle is and how both move.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Encounter {
    /// Distance from the car's front bumper to the obstacle's rear, along
    /// the lane, m (<= 0: already touching).
    pub gap_m: f64,
    /// The car's speed, m/s, >= 0.
    pub speed_m_s: f64,
    /// The obstacle's constant speed along the same lane, m/s, >= 0.
    pub obstacle_speed_m_s: f64,
    /// The lane's curvature, 1/m (either sign; 0 = straight).
    #[serde(default)]
    pub lane_curvature_1_m: f64,
}

/// Whether braking alone avoids the obstacle, and by how much.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BrakingVerdict {
    pub avoids: bool,
    /// The smallest gap while braking, m: positive = stops short (or
    /// matches the obstacle's speed) with this room; negative = how much
    /// more room braking would need.
    pub margin_m: f64,
    /// How much the gap shrinks while braking, m.
    pub closing_distance_m: f64,
    /// Distance from the decision to standstill, m.
    pub stopping_distance_m: f64,
    /// The deceleration at the encounter's speed on its lane, m/s^2.
    pub deceleration_m_s2: f64,
}

/// Judges braking alone against `encounter`; errors name the bad field.
pub fn braking_avoids(
    model: &BrakingModel,
    encounter: &Encounter,
) -> Result<BrakingVerdict, BrakingError> {
    check(
        "gap_m",
        encounter.gap_m,
        true,
        "must be finite (metres along the lane)",
    )?;
    let curvature = encounter.lane_curvature_1_m;
    let closing_distance_m = model.closing_distance_on_curve_m(
        encounter.speed_m_s,
        encounter.obstacle_speed_m_s,
        curvature,
    )?;
    let margin_m = encounter.gap_m - closing_distance_m;
    Ok(BrakingVerdict {
        avoids: margin_m > 0.0,
        margin_m,
        closing_distance_m,
        stopping_distance_m: model.closing_on_curve(encounter.speed_m_s, 0.0, curvature),
        deceleration_m_s2: model.deceleration_on_curve_m_s2(encounter.speed_m_s, curvature),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol
    }

    #[test]
    fn stopping_distance_is_the_textbook_value_plus_the_delay() {
        let no_delay = BrakingModel::new(0.8, 1.0, 0.0).unwrap();
        // 35^2 / (2 * 0.8 * 9.81) = 1225 / 15.696 = 78.046 m.
        let d = no_delay.stopping_distance_m(35.0).unwrap();
        assert!(close(d, 78.046, 1e-3), "{d}");
        // 0.2 s at 35 m/s adds 7 m.
        let delayed = BrakingModel::new(0.8, 1.0, 0.2).unwrap();
        let d = delayed.stopping_distance_m(35.0).unwrap();
        assert!(close(d, 85.046, 1e-3), "{d}");
        // Half the deceleration doubles the braking part: 20^2 / (0.8 * 9.81) = 50.968 m.
        let gentle = BrakingModel::new(0.8, 0.5, 0.0).unwrap();
        let d = gentle.stopping_distance_m(20.0).unwrap();
        assert!(close(d, 50.968, 1e-3), "{d}");
        assert_eq!(delayed.stopping_distance_m(0.0).unwrap(), 0.0);
    }

    #[test]
    fn the_vehicle_friction_is_the_planners() {
        let model = BrakingModel::for_vehicle(&VehicleParams::default(), 1.0, 0.0).unwrap();
        assert!(close(model.friction_mu, 0.8, 1e-12));
        assert!(close(model.deceleration_m_s2(), 7.848, 1e-9));
        // Front 0.9 on 1016 kg, rear 0.5 on 966 kg: (914.4 + 483) / 1982 = 0.70504.
        let mut params = VehicleParams::default();
        params.front_tire.friction_mu = 0.9;
        params.rear_tire.friction_mu = 0.5;
        let model = BrakingModel::for_vehicle(&params, 1.0, 0.0).unwrap();
        assert!(
            close(model.friction_mu, 0.70504, 1e-5),
            "{}",
            model.friction_mu
        );
    }

    #[test]
    fn a_moving_obstacle_closes_only_the_speed_difference() {
        let model = BrakingModel::new(0.8, 1.0, 0.5).unwrap();
        // 35 m/s behind 15 m/s: 20 m/s closing, 10 m in the delay, 400 / 15.696 = 25.484 m.
        let d = model.closing_distance_m(35.0, 15.0).unwrap();
        assert!(close(d, 35.484, 1e-3), "{d}");
        assert_eq!(model.closing_distance_m(20.0, 25.0).unwrap(), 0.0);
        let verdict = braking_avoids(
            &model,
            &Encounter {
                gap_m: 40.0,
                speed_m_s: 35.0,
                obstacle_speed_m_s: 15.0,
                lane_curvature_1_m: 0.0,
            },
        )
        .unwrap();
        assert!(verdict.avoids);
        assert!(close(verdict.margin_m, 4.516, 1e-3), "{}", verdict.margin_m);
        // The same gap to a stationary obstacle: 17.5 + 78.046 m needed.
        let stationary = braking_avoids(
            &model,
            &Encounter {
                gap_m: 40.0,
                speed_m_s: 35.0,
                obstacle_speed_m_s: 0.0,
                lane_curvature_1_m: 0.0,
            },
        )
        .unwrap();
        assert!(!stationary.avoids);
        assert!(close(stationary.margin_m, 40.0 - 95.546, 1e-3));
        assert!(close(stationary.stopping_distance_m, 95.546, 1e-3));
    }

    /// The gap's fall by stepping `du/dt = -a(u)`, `ds/dt = u - v` at 0.1 ms
    /// (midpoint rule): an independent check of the closed form and the quadrature.
    fn stepped_closing(model: &BrakingModel, u0: f64, v: f64, k: f64) -> f64 {
        let h = 1e-4;
        let (mut u, mut s) = (u0, (u0 - v) * model.delay_s);
        while u > v {
            let mid = u - 0.5 * h * model.deceleration_on_curve_m_s2(u, k);
            let next = u - h * model.deceleration_on_curve_m_s2(mid, k);
            if next <= v {
                // The last part step, to where u reaches v.
                let fraction = (u - v) / (u - next);
                s += fraction * h * 0.5 * (u - v);
                break;
            }
            s += h * (mid - v);
            u = next;
        }
        s
    }

    #[test]
    fn on_a_curve_the_brakes_get_what_the_lane_leaves() {
        let model = BrakingModel::new(0.8, 1.0, 0.2).unwrap();
        // Straight: the textbook values.
        let straight = model.closing_distance_on_curve_m(35.0, 0.0, 0.0).unwrap();
        assert!(close(straight, 85.046, 1e-3), "{straight}");
        // r = 500 m: 2.45 of 7.848 m/s^2 hold the car on the lane at 35 m/s.
        let k = 1.0 / 500.0;
        assert!(close(
            model.deceleration_on_curve_m_s2(35.0, -k),
            (7.848f64.powi(2) - 2.45f64.powi(2)).sqrt(),
            1e-9
        ));
        for (u0, v, k) in [
            (35.0, 0.0, 1.0 / 500.0),
            (35.0, 0.0, -1.0 / 250.0),
            (35.0, 15.0, 1.0 / 250.0),
            (30.0, 20.0, 1.0 / 500.0),
        ] {
            let d = model.closing_distance_on_curve_m(u0, v, k).unwrap();
            let stepped = stepped_closing(&model, u0, v, k);
            assert!(
                close(d, stepped, 1e-3),
                "{u0} {v} {k}: {d} against {stepped}"
            );
            assert!(d > model.closing_distance_m(u0, v).unwrap(), "{u0} {v} {k}");
        }
        // Near the tires' limit, where 1 / a(u) is singular at the start of
        // braking: still the stepped ODE's distance, and never less than on
        // a straight lane.
        for (u0, v, ratio) in [
            (35.0, 20.0, 0.999),
            (35.0, 20.0, 0.9999),
            (35.0, 20.0, 1.0 - 1e-8),
            (60.0, 57.0, 1.0 - 2.5e-7),
        ] {
            let k = ratio * 7.848 / (u0 * u0);
            let d = model.closing_distance_on_curve_m(u0, v, k).unwrap();
            let stepped = stepped_closing(&model, u0, v, k);
            assert!(close(d, stepped, 0.01), "{ratio}: {d} against {stepped}");
            assert!(d > model.closing_distance_m(u0, v).unwrap(), "{ratio}");
        }
        // A curve taken beyond the tires' limit leaves nothing to brake with.
        let limit = model.closing_distance_on_curve_m(35.0, 0.0, 1.001 * 7.848 / (35.0 * 35.0));
        assert_eq!(limit.unwrap(), f64::INFINITY);
        let error = model
            .closing_distance_on_curve_m(35.0, 0.0, f64::NAN)
            .unwrap_err();
        assert_eq!(error.name, "curvature_1_m");
    }

    #[test]
    fn the_margin_decides_at_the_boundary() {
        let model = BrakingModel::new(0.8, 1.0, 0.0).unwrap();
        let at = |gap_m| {
            braking_avoids(
                &model,
                &Encounter {
                    gap_m,
                    speed_m_s: 20.0,
                    obstacle_speed_m_s: 0.0,
                    lane_curvature_1_m: 0.0,
                },
            )
            .unwrap()
        };
        // 400 / 15.696 = 25.484 m.
        assert!(at(25.5).avoids);
        assert!(!at(25.45).avoids);
        assert!(!at(-1.0).avoids);
    }

    #[test]
    fn bad_inputs_are_named() {
        for (model, name) in [
            (BrakingModel::new(0.0, 1.0, 0.2), "friction_mu"),
            (BrakingModel::new(f64::NAN, 1.0, 0.2), "friction_mu"),
            (BrakingModel::new(0.8, 1.5, 0.2), "deceleration_fraction"),
            (BrakingModel::new(0.8, 1.0, -0.1), "delay_s"),
        ] {
            let error = model.unwrap_err();
            assert_eq!(error.name, name, "{error}");
        }
        let model = BrakingModel::new(0.8, 1.0, 0.2).unwrap();
        let error = model.closing_distance_m(35.0, -5.0).unwrap_err();
        assert_eq!(error.name, "obstacle_speed_m_s");
        assert!(error.to_string().contains("-5"), "{error}");
        let error = braking_avoids(
            &model,
            &Encounter {
                gap_m: f64::INFINITY,
                speed_m_s: 35.0,
                obstacle_speed_m_s: 0.0,
                lane_curvature_1_m: 0.0,
            },
        )
        .unwrap_err();
        assert_eq!(error.name, "gap_m");
    }
}
