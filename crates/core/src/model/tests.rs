// SPDX-License-Identifier: MPL-2.0
// The model file: round trips, every damage refused, earlier formats read.

use super::*;
use crate::gng::SplitMix;

fn trained_with(growth: Growth) -> Memory {
    trained_cells(growth, 1)
}

/// Trained on histograms of 2 strips of 2³ bins, each cut into `rows`.
fn trained_cells(growth: Growth, rows: u32) -> Memory {
    let hist = HistogramParams {
        bins: 2,
        columns: 2,
        rows,
        ..HistogramParams::default()
    };
    let dims = hist.len();
    let layout = FeatureLayout {
        hist_dims: dims,
        pose_weight: 2.0,
        orientation_weight: 0.5,
    };
    let mut m = Memory::new(
        hist,
        layout,
        GngParams {
            lambda: 20,
            max_units: 30,
            ..GngParams::default()
        },
        growth,
        4,
    );
    let mut rng = SplitMix(2);
    for i in 0..2000 {
        let counts: Vec<u32> = (0..dims).map(|_| (rng.next_u64() % 50) as u32).collect();
        let total = counts.iter().map(|&c| u64::from(c)).sum();
        let pose = crate::pose::Pose {
            position: [rng.signed_unit() as f64, 0.0, 1.0],
            orientation: [0.0, 0.0, 0.0, 1.0],
        };
        m.learn(&counts, total, Some(&pose))
            .expect("a finite frame");
        let units = m.units();
        m.record(i % units, f64::from(rng.signed_unit().abs()));
    }
    m
}

fn trained() -> Memory {
    trained_with(Growth::Gwr { fraction: 0.5 })
}

/// The bytes a version 2 build wrote for `memory` (its units dense), for the tests of reading
/// earlier formats.
fn encode_v2(memory: &Memory) -> Vec<u8> {
    let g = memory.gng();
    let p = g.params();
    let h = memory.histogram;
    let l = memory.layout;
    let edges = g.edges();
    let mut out = Vec::new();
    out.extend_from_slice(&MAGIC);
    for v in [
        2,
        h.normalize.code(),
        h.bins,
        h.blur,
        h.subsample,
        h.columns,
    ] {
        put_u32(&mut out, v);
    }
    put_u32(&mut out, l.hist_dims as u32);
    put_u32(&mut out, POSE_DIMS as u32);
    for v in [
        l.pose_weight,
        l.orientation_weight,
        LOG_EPSILON,
        p.eps_b,
        p.eps_n,
    ] {
        put_f32(&mut out, v);
    }
    put_u32(&mut out, p.lambda);
    put_u32(&mut out, p.max_age);
    put_f32(&mut out, p.alpha);
    put_f32(&mut out, p.decay);
    put_u32(&mut out, p.max_units);
    out.extend_from_slice(&g.inputs().to_le_bytes());
    out.extend_from_slice(&g.rng_state().to_le_bytes());
    put_u32(&mut out, g.len() as u32);
    put_u32(&mut out, edges.len() as u32);
    let mut w = vec![0.0; g.weights().dim()];
    for u in 0..g.len() {
        g.weights().get(u, &mut w);
        for &v in &w {
            put_f32(&mut out, v);
        }
    }
    for e in g.errors() {
        out.extend_from_slice(&e.to_le_bytes());
    }
    for c in memory.calibration() {
        out.extend_from_slice(&c.stats.count.to_le_bytes());
        out.extend_from_slice(&c.stats.mean.to_le_bytes());
        out.extend_from_slice(&c.stats.m2.to_le_bytes());
    }
    for e in &edges {
        for v in [e.a, e.b, e.age] {
            put_u32(&mut out, v);
        }
    }
    let crc = crc32(&out);
    put_u32(&mut out, crc);
    out
}

/// `bytes` with the u32 at `offset` set to `value` and the checksum made right again.
fn patched(bytes: &[u8], offset: usize, value: u32) -> Vec<u8> {
    let mut b = bytes.to_vec();
    b[offset..offset + 4].copy_from_slice(&value.to_le_bytes());
    let n = b.len() - 4;
    let crc = crc32(&b[..n]);
    b[n..].copy_from_slice(&crc.to_le_bytes());
    b
}

#[test]
fn a_model_above_a_lowered_max_units_loads() {
    let mut m = trained();
    let n = m.units();
    m.set_gng_params(GngParams {
        max_units: 2,
        lambda: 20,
        ..GngParams::default()
    });
    let back = decode(&encode(&m)).expect("a model whose max-units was lowered");
    assert_eq!(back.units(), n);
}

#[test]
fn a_header_claiming_huge_counts_is_refused_without_allocating() {
    let bytes = encode(&trained());
    // 2³² − 1 units, the checksum made right: refused before anything is allocated for them.
    let err = decode(&patched(&bytes, 108, u32::MAX)).unwrap_err();
    assert!(matches!(err, ModelError::Invalid(_)), "{err}");
    // A stated length of 2⁶⁴ − 1.
    let mut b = bytes.clone();
    b[116..124].copy_from_slice(&u64::MAX.to_le_bytes());
    assert!(matches!(decode(&b), Err(ModelError::Corrupt)));
    // Version 2: 2³² − 1 units of 2³² − 1 histogram dimensions.
    let mut v2 = encode_v2(&trained());
    v2[32..36].copy_from_slice(&u32::MAX.to_le_bytes());
    v2[96..100].copy_from_slice(&u32::MAX.to_le_bytes());
    assert!(matches!(decode(&v2), Err(ModelError::Corrupt)));
}

#[test]
fn crc32_of_a_known_string() {
    assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
}

#[test]
fn a_model_round_trips_exactly() {
    for growth in [
        Growth::Gng,
        Growth::Gwr { fraction: 0.5 },
        Growth::Gwr { fraction: 0.2 },
    ] {
        let m = trained_with(growth);
        let bytes = encode(&m);
        let back = decode(&bytes).unwrap();
        assert!(
            back.gng() == m.gng(),
            "the network differs after a round trip"
        );
        assert_eq!(back.calibration(), m.calibration());
        assert_eq!(back.histogram, m.histogram);
        assert_eq!(back.layout, m.layout);
        assert_eq!(back.growth(), growth);
        assert_eq!(encode(&back), bytes);
    }
}

#[test]
fn every_truncation_and_every_flipped_byte_is_refused() {
    let bytes = encode(&trained());
    for len in 0..bytes.len() {
        assert!(decode(&bytes[..len]).is_err(), "{len} bytes accepted");
    }
    for i in (0..bytes.len()).step_by(7) {
        let mut b = bytes.clone();
        b[i] ^= 0x10;
        assert!(decode(&b).is_err(), "byte {i} flipped accepted");
    }
}

#[test]
fn errors_say_which_fault() {
    let bytes = encode(&trained());
    assert!(matches!(
        decode(b"PNG\x89 hello world"),
        Err(ModelError::Foreign)
    ));
    assert!(matches!(
        decode(&bytes[..bytes.len() - 10]),
        Err(ModelError::Truncated { .. })
    ));
    let mut newer = bytes.clone();
    newer[8..12].copy_from_slice(&(VERSION + 1).to_le_bytes());
    assert!(matches!(decode(&newer), Err(ModelError::NewerVersion(v)) if v == VERSION + 1));
    let mut corrupt = bytes.clone();
    corrupt[900] ^= 1;
    assert!(matches!(decode(&corrupt), Err(ModelError::Corrupt)));
    // Valid checksum over an impossible header: 3 histogram dims for 2 strips of bins 2.
    let err = decode(&patched(&bytes, 32, 3)).unwrap_err();
    assert!(err.to_string().contains("3 histogram dimensions"), "{err}");
    // A growth this build does not know.
    let err = decode(&patched(&bytes, 84, 9)).unwrap_err();
    assert!(err.to_string().contains("growth 9"), "{err}");
    let err = decode(&patched(&bytes, 88, f32::NAN.to_bits())).unwrap_err();
    assert!(err.to_string().contains("insertion threshold NaN"), "{err}");
}

/// Where a model of the current format's first unit starts: after the header (124 bytes), the
/// rows (4) and the camera (12).
const UNITS_AT: usize = HEADER_LEN + 4 + 12;

#[test]
fn absurd_values_with_a_valid_checksum_are_refused() {
    let bytes = encode(&trained());
    // A pose weight of 10²⁰ (offset 40) and an orientation weight of infinity (44).
    let err = decode(&patched(&bytes, 40, 1e20f32.to_bits())).unwrap_err();
    assert!(err.to_string().contains("pose weight"), "{err}");
    let err = decode(&patched(&bytes, 44, f32::INFINITY.to_bits())).unwrap_err();
    assert!(err.to_string().contains("orientation weight"), "{err}");
    // The first unit's first pose feature at ±3.4·10³⁸ (the first record starts after the
    // header, the rows and the camera).
    let err = decode(&patched(&bytes, UNITS_AT, f32::MAX.to_bits())).unwrap_err();
    assert!(err.to_string().contains("pose feature"), "{err}");
    // Its habituation at 2 (after the pose and the error).
    let at = UNITS_AT + 4 * POSE_DIMS + 8;
    let err = decode(&patched(&bytes, at, 2f32.to_bits())).unwrap_err();
    assert!(err.to_string().contains("habituation"), "{err}");
}

#[test]
fn the_normalisation_is_recorded_and_version_1_reads_as_none() {
    let mut m = trained();
    m.histogram.normalize = Normalize::Gain;
    let bytes = encode(&m);
    assert_eq!(decode(&bytes).unwrap().histogram.normalize, Normalize::Gain);
    let v2 = encode_v2(&m);
    assert_eq!(decode(&v2).unwrap().histogram.normalize, Normalize::Gain);
    // A version 1 file: the same layout as 2 with a flags word of 0 where the code now is.
    let v1 = patched(&patched(&v2, 8, 1), 12, 0);
    assert_eq!(decode(&v1).unwrap().histogram.normalize, Normalize::None);
    // An unknown code, with a valid checksum, is refused by name.
    let err = decode(&patched(&bytes, 12, 7)).unwrap_err();
    assert!(err.to_string().contains("normalisation code 7"), "{err}");
}

#[test]
fn a_version_2_model_loads_with_its_units_and_statistics() {
    let m = trained_with(Growth::Gng);
    let back = decode(&encode_v2(&m)).expect("a version 2 model");
    assert_eq!(back.units(), m.units());
    assert_eq!(back.growth(), Growth::Gng);
    assert_eq!(back.gng().edges().len(), m.gng().edges().len());
    // Its units are those of the model, as version 3 keeps them (they were so already).
    let dim = m.gng().weights().dim();
    let (mut a, mut b) = (vec![0.0; dim], vec![0.0; dim]);
    for u in 0..m.units() {
        m.gng().weights().get(u, &mut a);
        back.gng().weights().get(u, &mut b);
        assert_eq!(a, b, "unit {u}");
    }
    // The statistics stay, for the σ rule; there are no scores for the false-alarm rate.
    for (x, y) in back.calibration().iter().zip(m.calibration()) {
        assert_eq!(x.stats, y.stats);
        assert!(x.scores.is_empty());
    }
    assert!(!back.has_calibration_samples());
}

#[test]
fn save_is_atomic_and_a_failed_save_keeps_the_previous_model() {
    let dir = std::env::temp_dir().join(format!("novelty-model-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("m.gng");
    let m = trained();
    save(&m, &path).unwrap();
    let first = std::fs::read(&path).unwrap();
    // A save into a directory that vanished fails and leaves nothing behind.
    let gone = dir.join("gone/m.gng");
    assert!(save(&m, &gone).is_err());
    assert!(check_writable(&gone).is_err());
    assert!(check_writable(&path).is_ok());
    // The previous model is still whole.
    assert_eq!(std::fs::read(&path).unwrap(), first);
    assert!(load(&path).is_ok());
    let leftovers: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains(".tmp-"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn one_writer_holds_the_lock_and_stale_temps_are_removed() {
    let dir = std::env::temp_dir().join(format!("novelty-lock-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let model = dir.join("m.gng");
    let first = lock_for_writing(&model).unwrap();
    // A second writer, even in this process, is refused and told who holds the lock.
    match lock_for_writing(&model).unwrap_err() {
        ModelError::Locked { lock, holder } => {
            assert_eq!(holder, Some(std::process::id()));
            assert_eq!(lock, dir.join(".m.gng.lock"));
        }
        other => panic!("{other}"),
    }
    let err = lock_for_writing(&model).unwrap_err().to_string();
    assert!(
        err.contains(&format!("being written by process {}", std::process::id())),
        "{err}"
    );
    drop(first);
    let again = lock_for_writing(&model).unwrap();

    // Saves cut short by a kill leave `.NAME.tmp-PID`; nothing else is touched.
    for name in [
        ".m.gng.tmp-123",
        ".m.gng.tmp-4567",
        ".m.gng.tmp-x",
        ".other.gng.tmp-1",
        "m.gng",
    ] {
        std::fs::write(dir.join(name), b"x").unwrap();
    }
    let mut removed = remove_stale_temps(&model);
    removed.sort();
    assert_eq!(
        removed,
        [dir.join(".m.gng.tmp-123"), dir.join(".m.gng.tmp-4567")]
    );
    for kept in [".m.gng.tmp-x", ".other.gng.tmp-1", "m.gng", ".m.gng.lock"] {
        assert!(dir.join(kept).exists(), "{kept}");
    }
    drop(again);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn what_the_model_fuzzer_found_is_refused_or_saturates() {
    let m = trained();
    let bytes = encode(&m);
    // An edge count far beyond the file, with a valid checksum: refused before 12 GB are
    // allocated for it.
    let err = decode(&patched(&bytes, 112, u32::MAX)).unwrap_err();
    assert!(matches!(err, ModelError::Truncated { .. }), "{err}");
    // An input count at its largest, and the first unit's calibration count: learning and
    // calibrating on go on (the counts wrap and saturate) rather than overflow.
    let mut b = patched(&bytes, 92, u32::MAX);
    b = patched(&b, 96, u32::MAX);
    let unit_len = u32::from_le_bytes(b[UNITS_AT + 52..UNITS_AT + 56].try_into().unwrap()) as usize;
    let count = UNITS_AT + 56 + unit_len;
    b = patched(&b, count, u32::MAX);
    b = patched(&b, count + 4, u32::MAX);
    let mut again = decode(&b).expect("huge counts are counts");
    assert_eq!(again.calibration()[0].stats.count, u64::MAX);
    let pose = crate::pose::Pose {
        position: [0.1, 0.0, 1.0],
        orientation: [0.0, 0.0, 0.0, 1.0],
    };
    let counts = [3u32; 16];
    again
        .learn(&counts, 48, Some(&pose))
        .expect("a finite frame");
    again.record(0, 0.5);
    assert_eq!(again.calibration()[0].stats.count, u64::MAX);
    // Another unit's score on top: the counts summed over units saturate too (the fuzzer's
    // second find), and the thresholds pool them.
    again.record(1, 0.5);
    assert_eq!(again.calibration_scores(), u64::MAX);
    use crate::memory::calibration::ThresholdRule;
    let _ = again.threshold(0, ThresholdRule::FalseAlarmRate(0.01));
    let _ = again.threshold(1, ThresholdRule::Sigma(3.0));
}

#[test]
fn models_of_versions_3_and_4_load_with_or_without_thumbnails() {
    let plain = trained();
    let v3 = encode_as(&plain, 3);
    assert_eq!(u32::from_le_bytes(v3[8..12].try_into().unwrap()), 3);
    let back = decode(&v3).unwrap();
    assert!(back.thumbnails().is_empty());
    // Their pose features are the pose's x and z axes: a forward-x camera's.
    assert_eq!(
        back.geometry(),
        ViewGeometry {
            axes: CameraAxes::ForwardX,
            ..ViewGeometry::default()
        },
        "a forward-x camera, 60° across"
    );
    assert!(back.gng() == plain.gng());

    let mut m = trained();
    let jpeg = |b: u8| vec![0xFF, 0xD8, 0xFF, 0xE0, b, b, b];
    m.set_thumbnail(0, jpeg(1), 0.25);
    m.set_thumbnail(m.units() - 1, jpeg(2), 1.5);
    let v4 = encode_as(&m, 4);
    assert_eq!(u32::from_le_bytes(v4[8..12].try_into().unwrap()), 4);
    let again = decode(&v4).unwrap();
    assert_eq!(again.thumbnails(), m.thumbnails());
    assert_eq!(encode_as(&again, 4), v4);
    assert_eq!(again.thumbnails().count(), 2);
    // Damage is refused as anywhere else, and so is a thumbnail that is not a JPEG.
    for len in (0..v4.len()).step_by(3) {
        assert!(decode(&v4[..len]).is_err(), "{len} bytes accepted");
    }
    let at = v4
        .windows(4)
        .position(|w| w == [0xFF, 0xD8, 0xFF, 0xE0])
        .unwrap();
    let mut not_jpeg = v4.clone();
    not_jpeg[at] = 0x89;
    let n = not_jpeg.len() - 4;
    let crc = crc32(&not_jpeg[..n]);
    not_jpeg[n..].copy_from_slice(&crc.to_le_bytes());
    let err = decode(&not_jpeg).unwrap_err();
    assert!(err.to_string().contains("not a JPEG"), "{err}");
}

#[test]
fn a_model_of_cells_of_version_5_loads() {
    for with_thumbnails in [false, true] {
        let mut m = trained_cells(Growth::Gwr { fraction: 0.5 }, 3);
        if with_thumbnails {
            m.set_thumbnail(1, vec![0xFF, 0xD8, 0xFF, 0xE0, 7], 0.5);
        }
        let bytes = encode_as(&m, 5);
        assert_eq!(u32::from_le_bytes(bytes[8..12].try_into().unwrap()), 5);
        assert_eq!(u32::from_le_bytes(bytes[124..128].try_into().unwrap()), 3);
        let back = decode(&bytes).unwrap();
        assert_eq!(back.histogram.rows, 3);
        assert!(
            back.gng() == m.gng(),
            "the network differs after a round trip"
        );
        assert_eq!(back.thumbnails(), m.thumbnails());
        assert_eq!(encode_as(&back, 5), bytes);
        for len in (0..bytes.len()).step_by(5) {
            assert!(decode(&bytes[..len]).is_err(), "{len} bytes accepted");
        }
        // Rows that do not fit the units' dimensions, or out of range, are refused by name,
        // with a valid checksum.
        for (rows, why) in [
            (2, "cells of 2³ bins need"),
            (9, "rows = 9 is outside 1..=8"),
        ] {
            let err = decode(&patched(&bytes, 124, rows)).unwrap_err().to_string();
            assert!(err.contains(why), "rows {rows}: {err}");
        }
    }
}

#[test]
fn a_model_keeps_its_camera_and_both_calibrations() {
    let mut m = trained_cells(Growth::Gwr { fraction: 0.5 }, 3);
    let camera = ViewGeometry::new(CameraAxes::ForwardX, 72.5, 0.5625);
    m.set_geometry(camera);
    m.record_revisit(0, 0.25);
    m.record_revisit(0, 0.5);
    m.record(1, 0.125);
    m.set_thumbnail(1, vec![0xFF, 0xD8, 0xFF, 0xE0, 7], 0.5);
    let bytes = encode(&m);
    assert_eq!(u32::from_le_bytes(bytes[8..12].try_into().unwrap()), 6);
    assert_eq!(u32::from_le_bytes(bytes[124..128].try_into().unwrap()), 3);
    assert_eq!(u32::from_le_bytes(bytes[128..132].try_into().unwrap()), 1);
    let back = decode(&bytes).unwrap();
    assert_eq!(back.geometry(), camera);
    assert_eq!(back.revisits(), m.revisits());
    assert_eq!(back.calibration(), m.calibration());
    assert_eq!(back.revisits()[0].scores, [0.25, 0.5]);
    assert_eq!(back.thumbnails(), m.thumbnails());
    assert_eq!(encode(&back), bytes);
    // The camera's values are checked, under a valid checksum.
    for (offset, value, why) in [
        (128, 7, "camera axes code 7"),
        (132, f32::NAN.to_bits(), "field of view"),
        (136, 180f32.to_bits(), "field of view"),
    ] {
        let err = decode(&patched(&bytes, offset, value))
            .unwrap_err()
            .to_string();
        assert!(err.contains(why), "{offset}: {err}");
    }
    for len in (0..bytes.len()).step_by(3) {
        assert!(decode(&bytes[..len]).is_err(), "{len} bytes accepted");
    }
}

#[test]
fn a_model_is_opened_for_its_mode_or_refused_with_what_to_do() {
    use crate::detector::Mode;
    use crate::memory::calibration::ThresholdRule;
    let dir = std::env::temp_dir().join(format!("novelty-open-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("m.gng");
    let rate = Some(ThresholdRule::FalseAlarmRate(0.01));
    let text = |e: OpenError| e.to_string();

    // Nothing to read yet: learn starts afresh and holds the writer's lock; detect is told to
    // learn first.
    let learning = open(&path, Mode::Learn, rate).unwrap();
    assert!(learning.memory.is_none() && learning.lock.is_some());
    let err = open(&path, Mode::Detect, rate).unwrap_err();
    assert!(matches!(err, OpenError::Missing(..)), "{err:?}");
    assert!(text(err).contains("does not exist: learn one first with mode=learn"));
    // A second writer is refused while the first holds the lock; a reader is not.
    std::fs::write(&path, encode(&trained())).unwrap();
    let err = open(&path, Mode::Adapt, rate).unwrap_err();
    assert!(matches!(err, OpenError::Locked(..)), "{err:?}");
    assert!(text(err).contains("stop that writer or choose another model-location"));
    assert!(open(&path, Mode::Detect, rate).unwrap().lock.is_none());
    drop(learning);

    // Calibrate starts the calibration anew; detect keeps it; a model without one gives no
    // automatic threshold, but a fixed threshold (no rule) needs none.
    let stale = dir.join(".m.gng.tmp-99");
    std::fs::write(&stale, b"x").unwrap();
    let calibrating = open(&path, Mode::Calibrate, rate).unwrap();
    assert_eq!(calibrating.removed, vec![stale]);
    let cleared = calibrating.memory.unwrap();
    assert_eq!(cleared.calibration_scores(), 0);
    drop(calibrating.lock);
    assert!(
        open(&path, Mode::Detect, rate)
            .unwrap()
            .memory
            .unwrap()
            .calibration_scores()
            > 2
    );
    std::fs::write(&path, encode(&cleared)).unwrap();
    let err = open(&path, Mode::Detect, rate).unwrap_err();
    assert!(matches!(err, OpenError::NoCalibration(_)), "{err:?}");
    assert!(text(err).contains("run mode=calibrate on unchanged footage first"));
    assert!(open(&path, Mode::Detect, None).is_ok());

    // A damaged file is refused, never half-read; a directory cannot be written.
    let mut bytes = encode(&trained());
    bytes[200] ^= 1;
    std::fs::write(&path, &bytes).unwrap();
    let err = open(&path, Mode::Detect, None).unwrap_err();
    assert!(
        matches!(err, OpenError::Refused(_, ModelError::Corrupt)),
        "{err:?}"
    );
    assert!(text(err).starts_with(&format!("Refusing model file \"{}\"", path.display())));
    let err = open(&dir, Mode::Learn, rate).unwrap_err();
    assert!(text(err).ends_with("it is a directory"));
    std::fs::remove_dir_all(&dir).unwrap();
}
