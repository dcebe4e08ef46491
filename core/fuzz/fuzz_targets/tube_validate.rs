//! Tube validation on arbitrary geometry: the bytes are read as f64 corner
//! coordinates (NaN and infinities included), half for the left boundary and
//! half for the right. Validation returns Ok or a typed error, never panics;
//! a tube it accepts answers the geometric queries without panicking.
#![no_main]

use cis_core::lane::LaneCentre;
use cis_core::tube::{DrivableTube, DEFAULT_MAX_QUADRANGLES};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|bytes: &[u8]| {
    let values: Vec<f64> = bytes
        .chunks_exact(8)
        .map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes")))
        .collect();
    let points: Vec<[f64; 2]> = values.chunks_exact(2).map(|p| [p[0], p[1]]).collect();
    let half = points.len() / 2;
    let tube = DrivableTube {
        left: points[..half].to_vec(),
        right: points[half..2 * half].to_vec(),
        target_lane: LaneCentre::Line {
            origin_m: [0.0, 0.0],
            heading_rad: 0.0,
        },
    };
    if tube.validate(DEFAULT_MAX_QUADRANGLES).is_ok() {
        for probe in [tube.left[0], tube.right[half - 1], [0.0, 0.0]] {
            let _ = tube.check_start(probe, 50.0, 1e-3);
            let _ = tube.distance_outside(probe);
            let _ = tube.station(probe, 0);
        }
    }
});
