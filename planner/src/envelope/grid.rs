//! The envelope's grid: evenly spaced obstacle distances and speeds, each
//! checked against its documented range.

use serde::Serialize;

/// An axis value or spacing outside its range, named by the caller's name
/// for it (the flag the user set).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{name} {value}: {why}")]
pub struct AxisError {
    pub name: String,
    pub value: f64,
    pub why: String,
}

/// Most points on one axis: a finer grid costs solves quadratically and
/// says little more.
pub const MAX_AXIS_POINTS: usize = 200;

/// Evenly spaced values from `from` to `to` (inclusive) by `step`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Axis {
    pub from: f64,
    pub to: f64,
    pub step: f64,
}

impl Axis {
    /// The axis's values; `names` are the names of `from`, `to` and `step`
    /// for errors, `range` their allowed interval.
    pub fn values(&self, names: [&str; 3], range: (f64, f64)) -> Result<Vec<f64>, AxisError> {
        let err = |name: &str, value: f64, why: String| AxisError {
            name: name.to_owned(),
            value,
            why,
        };
        let (low, high) = range;
        for (name, value) in [(names[0], self.from), (names[1], self.to)] {
            if !(value.is_finite() && (low..=high).contains(&value)) {
                return Err(err(name, value, format!("must be in [{low}, {high}]")));
            }
        }
        if self.to < self.from {
            return Err(err(
                names[1],
                self.to,
                format!("must not be below {} {}", names[0], self.from),
            ));
        }
        if !(self.step.is_finite() && self.step > 0.0) {
            return Err(err(names[2], self.step, "must be positive".to_owned()));
        }
        // A hair of slack so that `to` itself is a point despite round-off.
        let intervals = ((self.to - self.from) / self.step + 1e-9).floor();
        if intervals + 1.0 > MAX_AXIS_POINTS as f64 {
            return Err(err(
                names[2],
                self.step,
                format!(
                    "gives more than {MAX_AXIS_POINTS} points from {} to {}",
                    self.from, self.to
                ),
            ));
        }
        Ok((0..=intervals as usize)
            .map(|i| self.from + i as f64 * self.step)
            .collect())
    }
}

/// The envelope's grid, checked.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Grid {
    pub distances_m: Vec<f64>,
    pub speeds_m_s: Vec<f64>,
}

impl Grid {
    pub fn cells(&self) -> usize {
        self.distances_m.len() * self.speeds_m_s.len()
    }

    /// Cell `index` (speed-major) as (distance, speed).
    pub fn cell(&self, index: usize) -> (f64, f64) {
        let n = self.distances_m.len();
        (self.distances_m[index % n], self.speeds_m_s[index / n])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const NAMES: [&str; 3] = ["--distance-from", "--distance-to", "--distance-step"];

    #[test]
    fn values_include_both_ends() {
        let axis = Axis {
            from: 30.0,
            to: 90.0,
            step: 5.0,
        };
        let values = axis.values(NAMES, (5.0, 150.0)).unwrap();
        assert_eq!(values.len(), 13);
        assert_eq!(values[0], 30.0);
        assert_eq!(values[12], 90.0);
        // A step that does not divide the span stops short of `to`.
        let axis = Axis { step: 7.0, ..axis };
        assert_eq!(
            axis.values(NAMES, (5.0, 150.0)).unwrap().last(),
            Some(&86.0)
        );
        let single = Axis {
            from: 55.0,
            to: 55.0,
            step: 1.0,
        };
        assert_eq!(single.values(NAMES, (5.0, 150.0)).unwrap(), vec![55.0]);
    }

    #[test]
    fn bad_axes_name_the_flag_and_value() {
        let bad = |from, to, step| {
            Axis { from, to, step }
                .values(NAMES, (5.0, 150.0))
                .unwrap_err()
                .to_string()
        };
        assert_eq!(
            bad(1.0, 90.0, 5.0),
            "--distance-from 1: must be in [5, 150]"
        );
        assert!(bad(30.0, f64::NAN, 5.0).starts_with("--distance-to NaN"));
        assert!(bad(60.0, 30.0, 5.0).contains("must not be below --distance-from 60"));
        assert!(bad(30.0, 90.0, 0.0).starts_with("--distance-step 0: must be positive"));
        assert!(bad(5.0, 150.0, 0.1).starts_with("--distance-step 0.1: gives more than"));
    }
}
