//! What a braking car's speed says about its brakes. The braking check
//! decides with the friction the planner assumes; on a slipperier road the
//! car decelerates less and would hit the obstacle. Once the brakes'
//! dead time has passed, the measured speed gives the deceleration the
//! road actually allows, and the decision re-checks braking with it.

use cis_core::braking::BrakingModel;
use cis_core::params::GRAVITY_M_S2;

/// Below this measured deceleration the brakes count as not working, m/s^2.
const NO_BRAKING_M_S2: f64 = 0.1;

/// Tracks the speed of a car since its brakes were applied.
#[derive(Debug, Clone)]
pub struct BrakingWatch {
    /// Cycles from the braking command until full deceleration is
    /// certain: the dead time, plus one cycle for a command applied a
    /// cycle late (real time).
    settle_cycles: u64,
    started_cycle: Option<u64>,
    /// The cycle and speed, m/s, where the measurement starts.
    reference: Option<(u64, f64)>,
    cycle_s: f64,
}

impl BrakingWatch {
    pub fn new(delay_s: f64, cycle_s: f64) -> Self {
        Self {
            settle_cycles: (delay_s / cycle_s).ceil() as u64 + 1,
            started_cycle: None,
            reference: None,
            cycle_s,
        }
    }

    /// The brakes were commanded at `cycle`.
    pub fn start(&mut self, cycle: u64) {
        self.started_cycle = Some(cycle);
        self.reference = None;
    }

    /// The model of the braking measured up to `cycle` at `speed_m_s`: the
    /// deceleration from the speed's fall since the dead time, held
    /// constant, with no dead time left; judge it as on a straight lane.
    /// On a curve the measured deceleration is already what the lane's
    /// lateral demand leaves. It would grow as the car slows if the brakes
    /// used the whole friction circle, but a speed's fall cannot tell a
    /// slippery road from weak brakes, and with weak brakes it stays near
    /// what was measured: holding it constant is the bound that is safe in
    /// both cases. `None` until a cycle past the dead time.
    pub fn measured_model(&mut self, cycle: u64, speed_m_s: f64) -> Option<BrakingModel> {
        let started = self.started_cycle?;
        if cycle < started + self.settle_cycles {
            return None;
        }
        let (from_cycle, from_speed) = *self.reference.get_or_insert((cycle, speed_m_s));
        if cycle == from_cycle {
            return None;
        }
        let deceleration = (from_speed - speed_m_s) / ((cycle - from_cycle) as f64 * self.cycle_s);
        let friction = (deceleration.max(NO_BRAKING_M_S2) / GRAVITY_M_S2)
            .min(cis_core::braking::MAX_FRICTION_MU);
        BrakingModel::new(friction, 1.0, 0.0).ok()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_deceleration_is_measured_after_the_dead_time() {
        let mut watch = BrakingWatch::new(0.2, 0.1);
        watch.start(10);
        // Dead time (cycles 10-12): no measurement.
        for cycle in 10..13 {
            assert!(watch.measured_model(cycle, 35.0).is_none(), "{cycle}");
        }
        // 6 m/s^2 from cycle 13 on.
        assert!(watch.measured_model(13, 35.0).is_none());
        let model = watch.measured_model(15, 35.0 - 1.2).unwrap();
        assert!((model.deceleration_m_s2() - 6.0).abs() < 1e-9);
        assert_eq!(model.delay_s, 0.0);
        // Brakes that do nothing: the smallest deceleration, not an error.
        let mut watch = BrakingWatch::new(0.2, 0.1);
        watch.start(0);
        watch.measured_model(3, 35.0);
        let model = watch.measured_model(4, 35.0).unwrap();
        assert!((model.deceleration_m_s2() - NO_BRAKING_M_S2).abs() < 1e-12);
    }
}
