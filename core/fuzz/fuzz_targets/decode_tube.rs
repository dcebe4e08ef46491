//! Arbitrary bytes on `cis/tube`: decoding never panics; a decoded tube is
//! validated (typed error or Ok, never a panic), and a valid one answers
//! the geometric queries the planner and the verifier make.
#![no_main]

use cis_core::tube::DEFAULT_MAX_QUADRANGLES;
use cis_core::wire::{decode, encode, TubeMsg};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|bytes: &[u8]| {
    let Ok(message) = decode::<TubeMsg>(bytes) else {
        return;
    };
    let again: TubeMsg = decode(&encode(&message)).expect("re-encoded bytes decode");
    assert_eq!(encode(&again), encode(&message));
    let tube = &message.tube;
    if tube.validate(DEFAULT_MAX_QUADRANGLES).is_ok() {
        let probe = tube.left[0];
        let _ = tube.check_start(probe, 100.0, 1e-3);
        let _ = tube.distance_outside(probe);
        let _ = tube.station(probe, 0);
    }
});
