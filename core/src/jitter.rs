//! Perception jitter: from cycle to cycle the perceived tube's edges and
//! the obstacle's position along the lane move by seeded random amounts, as
//! a perception stack's estimates do. The draws of cycle `k` are a pure
//! function of (seed, k) ([`crate::random`]), so `perception-stub` and an
//! in-process loop perceive the same tubes. A jittered tube is validated;
//! one that is not valid is an error and the caller keeps the exact tube.

use serde::{Deserialize, Serialize};

use crate::random::{normal, stream_in, Domain};
use crate::road::{generate, plain_road, RoadError, RoadSpec};
use crate::tube::{DrivableTube, Point, TubeError, DEFAULT_MAX_QUADRANGLES};
use crate::VehicleParams;

/// Largest accepted sigma of the edge jitter, m.
pub const MAX_EDGE_SIGMA_M: f64 = 0.1;
/// Largest accepted sigma of the obstacle's position jitter, m.
pub const MAX_OBSTACLE_SIGMA_M: f64 = 2.0;
/// Draws are Gaussian truncated at this many sigmas, so that a tube stays
/// usable: with the sigma limits, an edge moves by at most 0.3 m.
pub const TRUNCATION_SIGMAS: f64 = 3.0;

/// Jitter settings; the default is none.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct JitterSettings {
    /// Sigma of each boundary's lateral offset, m (one offset per boundary
    /// per cycle), in [0, MAX_EDGE_SIGMA_M].
    pub edge_sigma_m: f64,
    /// Sigma of the obstacle's position along the lane, m, in
    /// [0, MAX_OBSTACLE_SIGMA_M].
    pub obstacle_sigma_m: f64,
    pub seed: u64,
}

/// The jitter of one cycle.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct JitterDraw {
    /// Outward offset of the left boundary, m (negative: the tube narrows).
    pub left_edge_m: f64,
    /// Outward offset of the right boundary, m.
    pub right_edge_m: f64,
    /// Shift of the obstacle along the lane, m (positive: farther).
    pub obstacle_m: f64,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum JitterError {
    #[error("jitter {field} must be in [0, {max_m}] m, got {value}")]
    Sigma {
        field: &'static str,
        value: f64,
        max_m: f64,
    },
    #[error("jittered road: {0}")]
    Road(#[from] RoadError),
    #[error("jittered tube is invalid: {0}")]
    Tube(#[from] TubeError),
}

impl JitterSettings {
    /// Checks the sigmas against their ranges, naming the field.
    pub fn check(&self) -> Result<(), JitterError> {
        let sigmas = [
            ("edge_sigma_m", self.edge_sigma_m, MAX_EDGE_SIGMA_M),
            (
                "obstacle_sigma_m",
                self.obstacle_sigma_m,
                MAX_OBSTACLE_SIGMA_M,
            ),
        ];
        for (field, value, max_m) in sigmas {
            if !(value.is_finite() && (0.0..=max_m).contains(&value)) {
                return Err(JitterError::Sigma {
                    field,
                    value,
                    max_m,
                });
            }
        }
        Ok(())
    }

    pub fn is_off(&self) -> bool {
        self.edge_sigma_m == 0.0 && self.obstacle_sigma_m == 0.0
    }

    /// The jitter of cycle `cycle`: a pure function of (seed, cycle).
    pub fn draw(&self, cycle: u64) -> JitterDraw {
        let mut rng = stream_in(Domain::PerceptionJitter, self.seed, cycle);
        let mut truncated = |sigma: f64| {
            let bound = TRUNCATION_SIGMAS * sigma;
            normal(&mut rng, sigma).clamp(-bound, bound)
        };
        JitterDraw {
            left_edge_m: truncated(self.edge_sigma_m),
            right_edge_m: truncated(self.edge_sigma_m),
            obstacle_m: truncated(self.obstacle_sigma_m),
        }
    }
}

/// The tube with each boundary moved outward (negative: inward) along the
/// cross edges, which are lateral to the lane in generated tubes.
pub fn offset_edges(tube: &DrivableTube, left_m: f64, right_m: f64) -> DrivableTube {
    let moved = |from: Point, towards: Point, by_m: f64| -> Point {
        let (dx, dy) = (from[0] - towards[0], from[1] - towards[1]);
        let length = dx.hypot(dy);
        if length > 0.0 {
            [from[0] + dx / length * by_m, from[1] + dy / length * by_m]
        } else {
            from
        }
    };
    let (left, right) = tube
        .left
        .iter()
        .zip(&tube.right)
        .map(|(&l, &r)| (moved(l, r, left_m), moved(r, l, right_m)))
        .collect();
    DrivableTube {
        left,
        right,
        target_lane: tube.target_lane,
    }
}

/// The perceived tube of a road under `draw`: generated with the obstacle
/// shifted (the plain road when `with_obstacle` is false), its edges offset,
/// and validated.
pub fn jittered_tube(
    spec: &RoadSpec,
    with_obstacle: bool,
    draw: &JitterDraw,
) -> Result<DrivableTube, JitterError> {
    let exact = if with_obstacle {
        let shifted = RoadSpec {
            obstacle_m: spec.obstacle_m + draw.obstacle_m,
            ..spec.clone()
        };
        generate(&shifted, &VehicleParams::default())?.tube
    } else {
        plain_road(spec)?
    };
    let tube = offset_edges(&exact, draw.left_edge_m, draw.right_edge_m);
    tube.validate(DEFAULT_MAX_QUADRANGLES)?;
    Ok(tube)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tube::distance;

    fn settings(seed: u64) -> JitterSettings {
        JitterSettings {
            edge_sigma_m: 0.02,
            obstacle_sigma_m: 0.5,
            seed,
        }
    }

    #[test]
    fn draws_are_a_pure_function_of_seed_and_cycle() {
        let jitter = settings(3);
        assert_eq!(jitter.draw(17), jitter.draw(17));
        assert_ne!(jitter.draw(17), jitter.draw(18));
        assert_ne!(jitter.draw(17), settings(4).draw(17));
        assert_eq!(JitterSettings::default().draw(5), JitterDraw::default());
    }

    #[test]
    fn draws_have_the_sigmas_and_stay_truncated() {
        let jitter = settings(9);
        let n = 20_000;
        let (mut sum_sq, mut largest) = ([0.0; 3], [0.0f64; 3]);
        for k in 0..n {
            let d = jitter.draw(k);
            for (i, v) in [d.left_edge_m, d.right_edge_m, d.obstacle_m]
                .into_iter()
                .enumerate()
            {
                sum_sq[i] += v * v;
                largest[i] = largest[i].max(v.abs());
            }
        }
        let sigmas = [0.02, 0.02, 0.5];
        for i in 0..3 {
            let sigma = (sum_sq[i] / n as f64).sqrt();
            // Truncation at 3 sigma removes 2.7 % of the variance.
            assert!(
                (sigma / sigmas[i] - 0.987).abs() < 0.03,
                "sigma {i}: {sigma}"
            );
            assert!(largest[i] <= 3.0 * sigmas[i] + 1e-15, "bound {i}");
        }
    }

    #[test]
    fn offsets_move_the_boundaries_laterally() {
        let spec = RoadSpec::default();
        let exact = generate(&spec, &VehicleParams::default()).unwrap().tube;
        let wider = offset_edges(&exact, 0.1, 0.05);
        for k in [0, 40, exact.left.len() - 1] {
            let before = distance(exact.left[k], exact.right[k]);
            let after = distance(wider.left[k], wider.right[k]);
            assert!((after - before - 0.15).abs() < 1e-9, "width at {k}");
            assert!((distance(wider.left[k], exact.left[k]) - 0.1).abs() < 1e-12);
        }
    }

    #[test]
    fn jittered_tubes_are_valid_and_move_the_obstacle() {
        let spec = RoadSpec::default();
        let jitter = JitterSettings {
            edge_sigma_m: MAX_EDGE_SIGMA_M,
            obstacle_sigma_m: MAX_OBSTACLE_SIGMA_M,
            seed: 1,
        };
        // The transition's start, where the right edge steps to one lane.
        let step_index = |tube: &DrivableTube| {
            (1..tube.right.len())
                .find(|&k| distance(tube.right[k], tube.left[k]) < 2.0)
                .unwrap()
        };
        let exact = generate(&spec, &VehicleParams::default()).unwrap().tube;
        let mut moved = 0;
        for cycle in 0..200 {
            let draw = jitter.draw(cycle);
            let tube = jittered_tube(&spec, true, &draw).unwrap();
            let plain = jittered_tube(&spec, false, &draw).unwrap();
            plain.validate(DEFAULT_MAX_QUADRANGLES).unwrap();
            let along = |t: &DrivableTube| t.right[step_index(t)][0];
            if (along(&tube) - along(&exact)).abs() > 0.1 {
                moved += 1;
            }
        }
        assert!(
            moved > 100,
            "the obstacle moved in only {moved} of 200 cycles"
        );
    }

    #[test]
    fn sigmas_out_of_range_are_named() {
        let bad = JitterSettings {
            obstacle_sigma_m: -1.0,
            ..JitterSettings::default()
        };
        let text = bad.check().unwrap_err().to_string();
        assert!(
            text.contains("obstacle_sigma_m") && text.contains("-1"),
            "{text}"
        );
        assert!(settings(0).check().is_ok());
    }
}
