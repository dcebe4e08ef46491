//! Arbitrary bytes on `cis/audit`: decoding never panics, and whatever
//! decodes re-encodes to bytes that decode to the same message.
#![no_main]

use cis_core::wire::{decode, encode, AuditRecord};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|bytes: &[u8]| {
    if let Ok(message) = decode::<AuditRecord>(bytes) {
        let again: AuditRecord = decode(&encode(&message)).expect("re-encoded bytes decode");
        // NaN fields compare unequal to themselves; compare the encodings.
        assert_eq!(encode(&again), encode(&message));
    }
});
