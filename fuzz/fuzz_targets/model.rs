// SPDX-License-Identifier: MPL-2.0
// The model decoder on any bytes: refused or decoded, never a panic; a decoded model
// re-encodes to bytes that decode to a model encoding to the same bytes.
#![no_main]

use gstnovelty::core::model::{decode, encode};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(memory) = decode(data) else {
        return;
    };
    let bytes = encode(&memory);
    let again = decode(&bytes).expect("a model's own encoding decodes");
    assert_eq!(encode(&again), bytes, "re-encoding is stable");
    assert_eq!(again.units(), memory.units());
});
