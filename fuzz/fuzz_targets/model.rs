// SPDX-License-Identifier: MPL-2.0
// The model decoder on any bytes: refused or decoded, never a panic; a decoded model
// re-encodes to bytes that decode to a model encoding to the same bytes, and it can be used:
// a frame (its colours and pose drawn from the input) is scored every way and learnt, each
// an answer or an error, never a panic. Built for fuzzing, the decoder skips the checksum, so
// that mutations reach the parser.
#![no_main]

use gstnovelty::core::histogram::Gain;
use gstnovelty::core::memory::light::LightMode;
use gstnovelty::core::memory::{Scoring, calibration::ThresholdRule};
use gstnovelty::core::model::{decode, encode};
use gstnovelty::core::pose::Pose;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(mut memory) = decode(data) else {
        return;
    };
    let bytes = encode(&memory);
    let again = decode(&bytes).expect("a model's own encoding decodes");
    assert_eq!(encode(&again), bytes, "re-encoding is stable");
    assert_eq!(again.units(), memory.units());

    let n = memory.histogram.len();
    let mut counts = vec![0u32; n];
    for (k, &b) in data.iter().rev().take(256).enumerate() {
        counts[(k * 131 + usize::from(b)) % n] += 1 + u32::from(b);
    }
    let pixels: u64 = counts.iter().map(|&c| u64::from(c)).sum::<u64>();
    let byte = |k: usize| f64::from(data[k % data.len()]);
    let pose = Pose {
        position: [byte(1) / 16.0 - 8.0, byte(2) / 16.0 - 8.0, byte(3) / 64.0],
        orientation: [
            byte(4) - 128.0,
            byte(5) - 128.0,
            byte(6) - 128.0,
            byte(7) + 1.0,
        ],
    };
    let strips = Scoring::Strips {
        neighbors: 1 + data.len() % 8,
        shift: data.len() % 3,
        vertical_shift: data.len() % 2,
        light_tolerance: 0.1,
    };
    for pose in [Some(&pose), None] {
        for scoring in [Scoring::Paper, strips] {
            for light in [
                LightMode::Off,
                LightMode::Relight,
                LightMode::Upstream { gain: Gain::ONE },
            ] {
                if let Ok(Some(a)) = memory.assess(&counts, pixels, pose, scoring, light) {
                    assert!(a.score.is_finite(), "an assessment's score is finite");
                    let _ = memory.threshold(a.unit, ThresholdRule::FalseAlarmRate(0.01));
                    let _ = memory.threshold(a.unit, ThresholdRule::Sigma(3.0));
                }
            }
        }
        let _ = memory.learn(&counts, pixels, pose);
    }
});
