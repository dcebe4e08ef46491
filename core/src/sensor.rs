//! The state sensor between the plant and the planner: Gaussian noise per
//! state element and a measurement delay, seeded. The noise of publication
//! `k` is a pure function of (seed, k) ([`crate::random`]), so a lockstep
//! retransmit and an in-process loop publish exactly the same measurement.
//! The true state is never touched: the sim judges that one.

use std::collections::VecDeque;

use serde::{Deserialize, Serialize};

use crate::random::{normal, stream_in, Domain};
use crate::state::{StateVector, NX};

/// The period of the published states, s; a delay is a multiple of it.
pub const PUBLICATION_PERIOD_S: f64 = 0.01;

/// The longest measurement delay accepted, s.
pub const MAX_DELAY_S: f64 = 1.0;

/// Standard deviation of the measurement noise per state element (SI).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct NoiseSigmas {
    pub x_m: f64,
    pub y_m: f64,
    pub psi_rad: f64,
    pub u_m_s: f64,
    pub v_m_s: f64,
    pub omega_rad_s: f64,
    pub delta_f_rad: f64,
    pub delta_r_rad: f64,
}

impl NoiseSigmas {
    /// Issue 12's distribution D1: 2 cm on position, 0.1 deg on heading,
    /// 0.02 m/s on v, 0.2 deg/s on yaw rate, 0.05 deg on the steering angles.
    pub fn d1() -> Self {
        Self {
            x_m: 0.02,
            y_m: 0.02,
            psi_rad: 0.1f64.to_radians(),
            u_m_s: 0.0,
            v_m_s: 0.02,
            omega_rad_s: 0.2f64.to_radians(),
            delta_f_rad: 0.05f64.to_radians(),
            delta_r_rad: 0.05f64.to_radians(),
        }
    }

    /// In state order `[x, y, psi, u, v, omega, delta_f, delta_r]`.
    pub fn as_array(&self) -> [f64; NX] {
        [
            self.x_m,
            self.y_m,
            self.psi_rad,
            self.u_m_s,
            self.v_m_s,
            self.omega_rad_s,
            self.delta_f_rad,
            self.delta_r_rad,
        ]
    }

    /// The field names, in state order (for messages).
    pub const FIELDS: [&'static str; NX] = [
        "x_m",
        "y_m",
        "psi_rad",
        "u_m_s",
        "v_m_s",
        "omega_rad_s",
        "delta_f_rad",
        "delta_r_rad",
    ];
}

/// The sensor's settings; the default is a perfect sensor.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct SensorSettings {
    pub sigma: NoiseSigmas,
    /// Age of a published measurement, s: a multiple of the publication
    /// period in [0, MAX_DELAY_S]. The message still carries its publication
    /// time (the delay is unknown to the planner).
    pub delay_s: f64,
    pub seed: u64,
}

/// Why sensor settings are unusable; each names its field.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SensorError {
    #[error("sensor sigma {field} must be finite and >= 0, got {value}")]
    Sigma { field: &'static str, value: f64 },
    #[error(
        "sensor delay_s must be a multiple of {PUBLICATION_PERIOD_S} s in [0, {MAX_DELAY_S}], got {0}"
    )]
    Delay(f64),
}

impl SensorSettings {
    /// The delay in publications, or why the settings are unusable.
    pub fn delay_samples(&self) -> Result<u64, SensorError> {
        for (field, value) in NoiseSigmas::FIELDS.into_iter().zip(self.sigma.as_array()) {
            if !(value.is_finite() && value >= 0.0) {
                return Err(SensorError::Sigma { field, value });
            }
        }
        let samples = self.delay_s / PUBLICATION_PERIOD_S;
        let whole = samples.round();
        let in_range =
            self.delay_s.is_finite() && (0.0..=MAX_DELAY_S + 1e-12).contains(&self.delay_s);
        if !in_range || (samples - whole).abs() > 1e-6 {
            return Err(SensorError::Delay(self.delay_s));
        }
        Ok(whole as u64)
    }

    pub fn is_perfect(&self) -> bool {
        self.delay_s == 0.0 && self.sigma == NoiseSigmas::default()
    }
}

/// The sensor: records the sensed true state of each publication and
/// returns the delayed, noisy measurement.
#[derive(Debug, Clone)]
pub struct Sensor {
    settings: SensorSettings,
    delay_samples: u64,
    /// (publication index, sensed state), oldest first, at most delay + 1.
    history: VecDeque<(u64, StateVector)>,
}

impl Sensor {
    pub fn new(settings: SensorSettings) -> Result<Self, SensorError> {
        let delay_samples = settings.delay_samples()?;
        Ok(Self {
            settings,
            delay_samples,
            history: VecDeque::new(),
        })
    }

    pub fn settings(&self) -> &SensorSettings {
        &self.settings
    }

    /// The noise added to publication `k`: a pure function of (seed, k).
    pub fn noise(&self, k: u64) -> StateVector {
        let mut rng = stream_in(Domain::SensorNoise, self.settings.seed, k);
        self.settings
            .sigma
            .as_array()
            .map(|sigma| normal(&mut rng, sigma))
    }

    /// The measurement published at index `k`, given `sensed`, the state the
    /// sensor sees now (the true state with the steering sensor's reading).
    /// The value is the one sensed `delay` publications ago (the first one
    /// recorded, before that many exist) plus the noise of `k`; calling it
    /// again for the same `k` (a retransmit) returns the same measurement.
    pub fn measure(&mut self, k: u64, sensed: &StateVector) -> StateVector {
        if self.history.back().is_none_or(|(last, _)| *last < k) {
            self.history.push_back((k, *sensed));
        }
        let source_k = k.saturating_sub(self.delay_samples);
        while self.history.len() > 1 && self.history[1].0 <= source_k {
            self.history.pop_front();
        }
        let source = self.history.front().map_or(*sensed, |(_, state)| *state);
        let noise = self.noise(k);
        std::array::from_fn(|i| source[i] + noise[i])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state(k: u64) -> StateVector {
        [k as f64, 0.0, 0.0, 35.0, 0.0, 0.0, 0.0, 0.0]
    }

    fn noisy(seed: u64, delay_s: f64) -> Sensor {
        Sensor::new(SensorSettings {
            sigma: NoiseSigmas::d1(),
            delay_s,
            seed,
        })
        .unwrap()
    }

    #[test]
    fn a_perfect_sensor_passes_the_state_through() {
        let mut sensor = Sensor::new(SensorSettings::default()).unwrap();
        assert!(sensor.settings().is_perfect());
        for k in 0..5 {
            assert_eq!(sensor.measure(k, &state(k)), state(k));
        }
    }

    #[test]
    fn noise_is_a_pure_function_of_seed_and_publication() {
        let (mut a, mut b) = (noisy(11, 0.0), noisy(11, 0.0));
        let first: Vec<_> = (0..20).map(|k| a.measure(k, &state(k))).collect();
        // A retransmit of publication 19 measures the same.
        assert_eq!(a.measure(19, &state(19)), first[19]);
        // A sensor that starts at publication 10 draws the same numbers there.
        for k in 10..20 {
            assert_eq!(b.measure(k, &state(k)), first[k as usize]);
        }
        assert_ne!(noisy(12, 0.0).noise(3), a.noise(3));
        assert_ne!(a.noise(3), a.noise(4));
        // One sigma changed leaves the others' draws alone.
        let mut louder = *a.settings();
        louder.sigma.x_m = 1.0;
        let louder = Sensor::new(louder).unwrap();
        assert_eq!(louder.noise(3)[1..], a.noise(3)[1..]);
        assert!((louder.noise(3)[0] / a.noise(3)[0] - 50.0).abs() < 1e-9);
    }

    #[test]
    fn noise_statistics_match_the_sigmas() {
        let sensor = noisy(5, 0.0);
        let n = 20_000;
        let sigmas = NoiseSigmas::d1().as_array();
        let (mut sum, mut sum_sq) = ([0.0; NX], [0.0; NX]);
        for k in 0..n {
            let noise = sensor.noise(k);
            for i in 0..NX {
                sum[i] += noise[i];
                sum_sq[i] += noise[i] * noise[i];
            }
        }
        for i in 0..NX {
            let mean = sum[i] / n as f64;
            let sigma = (sum_sq[i] / n as f64 - mean * mean).sqrt();
            if sigmas[i] == 0.0 {
                assert_eq!((mean, sigma), (0.0, 0.0), "element {i}");
                continue;
            }
            // Four standard errors of the mean; 3 % on the sigma (5 sigma of its error).
            assert!(
                mean.abs() < 4.0 * sigmas[i] / (n as f64).sqrt(),
                "mean {i}: {mean}"
            );
            assert!((sigma / sigmas[i] - 1.0).abs() < 0.03, "sigma {i}: {sigma}");
        }
        // Successive publications are uncorrelated.
        let lag_one: f64 = (0..n)
            .map(|k| sensor.noise(k)[0] * sensor.noise(k + 1)[0])
            .sum();
        let correlation = lag_one / n as f64 / (sigmas[0] * sigmas[0]);
        assert!(correlation.abs() < 0.03, "lag-1 correlation {correlation}");
    }

    #[test]
    fn the_delay_publishes_an_older_state() {
        let mut sensor = Sensor::new(SensorSettings {
            delay_s: 0.03,
            ..SensorSettings::default()
        })
        .unwrap();
        let measured: Vec<f64> = (0..8).map(|k| sensor.measure(k, &state(k))[0]).collect();
        // The first state until three exist, then three publications old.
        assert_eq!(measured, [0.0, 0.0, 0.0, 0.0, 1.0, 2.0, 3.0, 4.0]);
        // A retransmit of the last one is the same.
        assert_eq!(sensor.measure(7, &state(7))[0], 4.0);
    }

    #[test]
    fn bad_settings_name_the_field() {
        let mut settings = SensorSettings::default();
        settings.sigma.omega_rad_s = -1.0;
        let text = Sensor::new(settings).unwrap_err().to_string();
        assert!(
            text.contains("omega_rad_s") && text.contains("-1"),
            "{text}"
        );
        for delay_s in [0.015, -0.01, 2.0, f64::NAN] {
            let settings = SensorSettings {
                delay_s,
                ..SensorSettings::default()
            };
            let error = Sensor::new(settings).unwrap_err();
            assert!(matches!(error, SensorError::Delay(_)), "{delay_s}: {error}");
            assert!(error.to_string().contains("delay_s"));
        }
    }
}
