// SPDX-License-Identifier: MPL-2.0
// The custom metas, read and written both through the typed API and as the plain
// GstStructure a C or Python application sees (`gst_buffer_get_custom_meta`).

mod common;

use gst::meta::CustomMeta;
use gst::prelude::*;
use gstnovelty::core::detector::ThresholdSource;
use gstnovelty::core::histogram::{Balance, Gain, HistogramParams, Normalize};
use gstnovelty::core::paint::{Area, Unpainted};
use gstnovelty::meta::{
    HISTOGRAM_META_NAME, HistogramMeta, POSE_META_NAME, PoseMeta, ReferenceMeta, SCORE_META_NAME,
    ScoreMeta, StripScore, UNPAINTED_META_NAME, UnpaintedMeta,
};

/// Two areas of a 32×24 RGB frame, with their bytes.
fn unpainted() -> UnpaintedMeta {
    let areas = vec![
        Area {
            x0: 1,
            y0: 2,
            x1: 4,
            y1: 3,
        },
        Area {
            x0: 0,
            y0: 0,
            x1: 2,
            y1: 2,
        },
    ];
    UnpaintedMeta {
        width: 32,
        height: 24,
        format: "RGB".into(),
        unpainted: Unpainted {
            areas,
            bytes: (0..(3 + 4) * 3).map(|v| v as u8).collect(),
        },
    }
}

fn le_u32(values: &[u32]) -> glib::Bytes {
    glib::Bytes::from_owned(
        values
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect::<Vec<_>>(),
    )
}

fn sample_histogram() -> HistogramMeta {
    let params = HistogramParams {
        bins: 2,
        blur: 1,
        subsample: 1,
        columns: 2,
        rows: 1,
        normalize: Normalize::Gain,
    };
    let counts: Vec<u32> = (0..16).collect();
    HistogramMeta {
        params,
        pixels: counts.iter().map(|&c| u64::from(c)).sum(),
        counts: counts.into(),
        gain: Gain::nearest(1.25),
        balance: Balance::ONE,
        zoom: 1.0,
    }
}

#[test]
fn histogram_meta_as_a_plain_structure() {
    common::init();
    let mut buffer = gst::Buffer::with_size(16).unwrap();
    let h = sample_histogram();
    h.clone().add(buffer.get_mut().unwrap()).unwrap();

    // What a C or Python reader sees.
    let meta = CustomMeta::from_buffer(&buffer, HISTOGRAM_META_NAME).unwrap();
    let s = meta.structure();
    assert_eq!(s.get::<u32>("bins").unwrap(), 2);
    assert_eq!(s.get::<u32>("blur").unwrap(), 1);
    assert_eq!(s.get::<u32>("subsample").unwrap(), 1);
    assert_eq!(s.get::<u32>("columns").unwrap(), 2);
    assert_eq!(s.get::<&str>("normalize").unwrap(), "gain");
    assert_eq!(s.get::<f64>("gain").unwrap(), 1.25);
    assert_eq!(s.get::<u64>("pixels").unwrap(), 120);
    let bytes = s.get::<glib::Bytes>("counts").unwrap();
    assert_eq!(bytes.len(), 16 * 4);
    assert_eq!(&bytes[4..8], &1u32.to_le_bytes());
    assert_eq!(&bytes[60..64], &15u32.to_le_bytes());

    assert_eq!(HistogramMeta::read(&buffer).unwrap().unwrap(), h);
}

#[test]
fn a_histogram_meta_of_cells_carries_its_rows() {
    common::init();
    let mut buffer = gst::Buffer::with_size(16).unwrap();
    // 3 strips × 2 rows of 2³ bins, cell after cell.
    let counts: Vec<u32> = (0..48).collect();
    let h = HistogramMeta {
        params: HistogramParams {
            bins: 2,
            blur: 1,
            subsample: 1,
            columns: 3,
            rows: 2,
            normalize: Normalize::None,
        },
        pixels: counts.iter().map(|&c| u64::from(c)).sum(),
        counts: counts.into(),
        gain: Gain::ONE,
        balance: Balance::ONE,
        zoom: 1.0,
    };
    h.clone().add(buffer.get_mut().unwrap()).unwrap();
    let meta = CustomMeta::from_buffer(&buffer, HISTOGRAM_META_NAME).unwrap();
    assert_eq!(meta.structure().get::<u32>("rows").unwrap(), 2);
    // At zoom 1 the structure holds no zoom; a PTZ camera's zoom goes through.
    assert!(!meta.structure().has_field("zoom"));
    assert_eq!(HistogramMeta::read(&buffer).unwrap().unwrap(), h);
    let zoomed = HistogramMeta {
        zoom: 2.5,
        ..h.clone()
    };
    let mut zbuffer = gst::Buffer::with_size(16).unwrap();
    zoomed.clone().add(zbuffer.get_mut().unwrap()).unwrap();
    assert_eq!(HistogramMeta::read(&zbuffer).unwrap().unwrap(), zoomed);
    for bad in [0.0, -1.0, f64::NAN, 1e9] {
        {
            let b = zbuffer.get_mut().unwrap();
            let mut meta = CustomMeta::from_mut_buffer(b, HISTOGRAM_META_NAME).unwrap();
            meta.mut_structure().set("zoom", bad);
        }
        let err = HistogramMeta::read(&zbuffer).unwrap_err().to_string();
        assert!(err.contains("`zoom` is"), "{bad}: {err}");
    }

    // A white balance (normalize=memory only) goes through; a bad one is refused.
    let balanced = HistogramMeta {
        params: HistogramParams {
            normalize: Normalize::Memory,
            ..h.params
        },
        balance: Balance::nearest([0.92, 1.0, 1.1]),
        ..h.clone()
    };
    let mut bbuffer = gst::Buffer::with_size(16).unwrap();
    balanced.clone().add(bbuffer.get_mut().unwrap()).unwrap();
    assert_eq!(HistogramMeta::read(&bbuffer).unwrap().unwrap(), balanced);
    let set_balance = |buffer: &mut gst::Buffer, value: gst::glib::SendValue| {
        let b = buffer.get_mut().unwrap();
        let mut meta = CustomMeta::from_mut_buffer(b, HISTOGRAM_META_NAME).unwrap();
        meta.mut_structure().set_value("balance", value);
    };
    for (bad, why) in [
        (
            gst::Array::new([1.0, 1.0]).to_send_value(),
            "`balance` is [1.0, 1.0]",
        ),
        (
            gst::Array::new([0.5, 1.0, 2.0]).to_send_value(),
            "whose product is 1",
        ),
        (
            gst::Array::new([1.0, 1.0, 1.2]).to_send_value(),
            "whose product is 1",
        ),
        // Within a thousandth as written, not once each factor is rounded to what the meta
        // keeps: accepted, it would be written back as a balance that is refused (the fuzz
        // target's round trip found it).
        (
            gst::Array::new([1.0009997, 1.0, 1.0]).to_send_value(),
            "whose product is 1",
        ),
        (gst::Array::new(["red"]).to_send_value(), "not a double"),
        (1.0.to_send_value(), "`balance`:"),
    ] {
        let mut b = bbuffer.copy();
        set_balance(&mut b, bad);
        let err = HistogramMeta::read(&b).unwrap_err().to_string();
        assert!(err.contains(why), "{why}: {err}");
    }
    let mut unbalanced = gst::Buffer::with_size(16).unwrap();
    h.clone().add(unbalanced.get_mut().unwrap()).unwrap();
    set_balance(
        &mut unbalanced,
        gst::Array::new(Balance::nearest([0.92, 1.0, 1.1]).to_f64()).to_send_value(),
    );
    let err = HistogramMeta::read(&unbalanced).unwrap_err().to_string();
    assert!(err.contains("a balance with `normalize` none"), "{err}");

    // Rows the counts do not have, and rows out of range, are refused with what is wrong.
    for (rows, why) in [
        (
            1u32,
            "`counts` holds 192 bytes, 3×1 cells of 2³ u32 bins need 96",
        ),
        (9, "rows = 9 is outside 1..=8"),
    ] {
        let mut buffer = gst::Buffer::with_size(16).unwrap();
        h.clone().add(buffer.get_mut().unwrap()).unwrap();
        {
            let b = buffer.get_mut().unwrap();
            let mut meta = CustomMeta::from_mut_buffer(b, HISTOGRAM_META_NAME).unwrap();
            meta.mut_structure().set("rows", rows);
        }
        let err = HistogramMeta::read(&buffer).unwrap_err().to_string();
        assert!(err.contains(why), "rows {rows}: {err}");
    }
}

#[test]
fn histogram_meta_written_by_another_application_is_read() {
    common::init();
    let mut buffer = gst::Buffer::with_size(16).unwrap();
    {
        // As a Python script would write it: plain ints, no `columns` field.
        let mut meta = CustomMeta::add(buffer.get_mut().unwrap(), HISTOGRAM_META_NAME).unwrap();
        let s = meta.mut_structure();
        s.set("bins", 2i32);
        s.set("blur", 0i32);
        s.set("subsample", 1i32);
        s.set("pixels", 3u64);
        s.set("counts", le_u32(&[0, 1, 0, 0, 2, 0, 0, 0]));
    }
    let h = HistogramMeta::read(&buffer).unwrap().unwrap();
    assert_eq!((h.params.columns, h.params.rows), (1, 1));
    assert_eq!((h.params.normalize, h.gain), (Normalize::None, Gain::ONE));
    assert_eq!(h.counts, vec![0, 1, 0, 0, 2, 0, 0, 0]);
}

#[test]
fn histogram_counts_are_read_in_place_and_unaligned_ones_copied() {
    common::init();
    let h = sample_histogram();
    let mut buffer = gst::Buffer::with_size(16).unwrap();
    h.clone().add(buffer.get_mut().unwrap()).unwrap();
    let (a, b) = (
        HistogramMeta::read(&buffer).unwrap().unwrap(),
        HistogramMeta::read(&buffer).unwrap().unwrap(),
    );
    assert_eq!(a, h);
    // Both borrow the meta's bytes: no copy of the counts per reader.
    assert_eq!(a.counts.as_ptr(), b.counts.as_ptr());

    // Bytes that do not start on a u32's alignment (another application's) are copied.
    struct Unaligned(Vec<u8>);
    impl AsRef<[u8]> for Unaligned {
        fn as_ref(&self) -> &[u8] {
            &self.0[1..]
        }
    }
    let mut bytes = vec![0u8];
    bytes.extend(h.counts.iter().flat_map(|c| c.to_le_bytes()));
    let unaligned = glib::Bytes::from_owned(Unaligned(bytes));
    assert_ne!(unaligned.as_ref().as_ptr() as usize % 4, 0);
    {
        let b = buffer.get_mut().unwrap();
        let mut meta = CustomMeta::from_mut_buffer(b, HISTOGRAM_META_NAME).unwrap();
        meta.mut_structure().set("counts", unaligned);
    }
    let read = HistogramMeta::read(&buffer).unwrap().unwrap();
    assert_eq!(read, h);
}

#[test]
fn malformed_histogram_metas_are_errors_not_panics() {
    common::init();
    type Fill = fn(&mut gst::StructureRef);
    let cases: &[(Fill, &str)] = &[
        (
            |s| {
                s.set("bins", 2u32);
                s.set("blur", 0u32);
                s.set("subsample", 1u32);
                s.set("pixels", 0u64);
                s.set("counts", le_u32(&[0; 7]));
            },
            "holds 28 bytes",
        ),
        (
            |s| {
                s.set("bins", 99u32);
                s.set("blur", 0u32);
                s.set("subsample", 1u32);
                s.set("pixels", 0u64);
                s.set("counts", le_u32(&[]));
            },
            "bins = 99",
        ),
        (
            |s| {
                s.set("bins", 2u32);
                s.set("blur", 0u32);
                s.set("subsample", 1u32);
                s.set("pixels", 5u64);
                s.set("counts", le_u32(&[1; 8]));
            },
            "add up to 8",
        ),
        (
            |s| {
                s.set("bins", 2u32);
                s.set("blur", 0u32);
                s.set("pixels", 0u64);
                s.set("counts", le_u32(&[0; 8]));
            },
            "`subsample` is missing",
        ),
        (
            |s| {
                s.set("bins", -2i32);
                s.set("blur", 0u32);
                s.set("subsample", 1u32);
                s.set("pixels", 0u64);
                s.set("counts", "not bytes");
            },
            "`bins` is negative",
        ),
        (
            |s| {
                s.set("bins", 2u32);
                s.set("blur", 0u32);
                s.set("subsample", 1u32);
                s.set("normalize", "auto");
                s.set("pixels", 0u64);
                s.set("counts", le_u32(&[0; 8]));
            },
            "`normalize` is \"auto\"",
        ),
        (
            |s| {
                s.set("bins", 2u32);
                s.set("blur", 0u32);
                s.set("subsample", 1u32);
                s.set("normalize", "gain");
                s.set("gain", 9.0);
                s.set("pixels", 0u64);
                s.set("counts", le_u32(&[0; 8]));
            },
            "gain 9 is outside 0.25..=4",
        ),
        (
            |s| {
                s.set("bins", 2u32);
                s.set("blur", 0u32);
                s.set("subsample", 1u32);
                s.set("normalize", "gain");
                s.set("gain", f64::NAN);
                s.set("pixels", 0u64);
                s.set("counts", le_u32(&[0; 8]));
            },
            "`gain` is NaN",
        ),
        (
            |s| {
                s.set("bins", 2u32);
                s.set("blur", 0u32);
                s.set("subsample", 1u32);
                s.set("gain", 1.5);
                s.set("pixels", 0u64);
                s.set("counts", le_u32(&[0; 8]));
            },
            "a gain other than 1 with `normalize` none",
        ),
    ];
    for (fill, expected) in cases {
        let mut buffer = gst::Buffer::with_size(1).unwrap();
        {
            let mut meta = CustomMeta::add(buffer.get_mut().unwrap(), HISTOGRAM_META_NAME).unwrap();
            fill(meta.mut_structure());
        }
        let err = HistogramMeta::read(&buffer).unwrap_err();
        assert!(
            err.to_string().contains(expected),
            "expected “{expected}” in “{err}”"
        );
    }
    // No meta at all is not an error.
    assert_eq!(
        HistogramMeta::read(&gst::Buffer::with_size(1).unwrap()).unwrap(),
        None
    );
}

#[test]
fn pose_meta_as_a_plain_structure() {
    common::init();
    let mut buffer = gst::Buffer::with_size(1).unwrap();
    let pose = PoseMeta {
        x: 1.5,
        y: -2.0,
        z: 0.25,
        qx: 0.0,
        qy: 0.0,
        qz: std::f64::consts::FRAC_1_SQRT_2,
        qw: std::f64::consts::FRAC_1_SQRT_2,
        interpolated: true,
        zoom: 1.0,
    };
    pose.add(buffer.get_mut().unwrap()).unwrap();
    let meta = CustomMeta::from_buffer(&buffer, POSE_META_NAME).unwrap();
    let s = meta.structure();
    assert_eq!(s.get::<f64>("x").unwrap(), 1.5);
    assert_eq!(s.get::<f64>("y").unwrap(), -2.0);
    assert_eq!(s.get::<f64>("qz").unwrap(), std::f64::consts::FRAC_1_SQRT_2);
    assert!(s.get::<bool>("interpolated").unwrap());
    assert!(!s.has_field("zoom"), "no zoom at 1");
    assert_eq!(PoseMeta::read(&buffer).unwrap().unwrap(), pose);
    // A PTZ camera's zoom.
    let mut zbuffer = gst::Buffer::with_size(1).unwrap();
    pose.with_zoom(3.5).add(zbuffer.get_mut().unwrap()).unwrap();
    assert_eq!(PoseMeta::read(&zbuffer).unwrap().unwrap().zoom, 3.5);

    // Written by hand, with a NaN: refused.
    let mut buffer = gst::Buffer::with_size(1).unwrap();
    {
        let mut meta = CustomMeta::add(buffer.get_mut().unwrap(), POSE_META_NAME).unwrap();
        let s = meta.mut_structure();
        for f in ["x", "y", "z", "qx", "qy", "qz"] {
            s.set(f, 0.0f64);
        }
        s.set("qw", f64::NAN);
    }
    assert!(PoseMeta::read(&buffer).is_err());

    // Finite but absurd, as an application might write them: refused, naming the field.
    let absurd = [
        (PoseMeta { x: 1e38, ..pose }, "position x is 1e38"),
        (
            PoseMeta {
                qx: 1e200,
                qy: 0.0,
                qz: 0.0,
                qw: 0.0,
                ..pose
            },
            "quaternion qx is 1e200",
        ),
        (
            PoseMeta {
                qx: 0.0,
                qy: 0.0,
                qz: 0.0,
                qw: 0.0,
                ..pose
            },
            "quaternion is zero",
        ),
        (PoseMeta { zoom: 0.0, ..pose }, "`zoom` is 0"),
        (
            PoseMeta {
                zoom: f64::NAN,
                ..pose
            },
            "`zoom` is NaN",
        ),
    ];
    for (forged, needle) in absurd {
        let mut buffer = gst::Buffer::with_size(1).unwrap();
        forged.add(buffer.get_mut().unwrap()).unwrap();
        let err = PoseMeta::read(&buffer).unwrap_err().to_string();
        assert!(err.contains(needle), "“{err}” lacks “{needle}”");
        assert!(err.contains(POSE_META_NAME), "{err}");
    }
}

/// A buffer with a score meta written field by field, as an older version (or another
/// language) writes it: the fields every version has, a changed frame of two expected counts
/// matched to `unit`, and what `more` adds.
fn score_meta_of(unit: u32, more: impl FnOnce(&mut gst::StructureRef)) -> gst::Buffer {
    let mut buffer = gst::Buffer::with_size(1).unwrap();
    {
        let mut meta = CustomMeta::add(buffer.get_mut().unwrap(), SCORE_META_NAME).unwrap();
        let s = meta.mut_structure();
        s.set("score", 1.0);
        s.set("threshold", 0.5);
        s.set("changed", true);
        s.set("unit", unit);
        s.set("expected", glib::Bytes::from_owned(vec![0u8; 8]));
        more(s);
    }
    buffer
}

#[test]
fn score_meta_as_a_plain_structure() {
    common::init();
    let mut buffer = gst::Buffer::with_size(1).unwrap();
    let score = ScoreMeta {
        score: 0.75,
        threshold: 0.5,
        changed: true,
        unit: 42,
        expected: vec![1.0, 2.5, 0.0, 8.0],
        alarm: true,
        strips: vec![
            StripScore {
                score: 0.1,
                unit: 3,
                strip: 1,
            },
            StripScore {
                score: 0.75,
                unit: 42,
                strip: 0,
            },
        ],
        light: 0.97,
        threshold_rule: ThresholdSource::FalseAlarmRate,
        state: gstnovelty::core::detector::Judgement::Changed,
        ..ScoreMeta::default()
    };
    score.clone().add(buffer.get_mut().unwrap()).unwrap();
    let meta = CustomMeta::from_buffer(&buffer, SCORE_META_NAME).unwrap();
    let s = meta.structure();
    assert_eq!(s.get::<f64>("score").unwrap(), 0.75);
    assert_eq!(s.get::<f64>("threshold").unwrap(), 0.5);
    assert!(s.get::<bool>("changed").unwrap());
    assert_eq!(s.get::<u32>("unit").unwrap(), 42);
    let bytes = s.get::<glib::Bytes>("expected").unwrap();
    assert_eq!(&bytes[4..8], &2.5f32.to_le_bytes());
    assert!(s.get::<bool>("alarm").unwrap());
    assert_eq!(s.get::<f64>("light").unwrap(), 0.97);
    assert_eq!(s.get::<&str>("threshold-rule").unwrap(), "false-alarm-rate");
    assert_eq!(s.get::<&str>("state").unwrap(), "changed");
    assert_eq!(s.get::<f64>("explored").unwrap(), 1.0);
    assert!(!s.has_field("coverage"), "every cell explored: no coverage");
    let units = s.get::<glib::Bytes>("strip-units").unwrap();
    assert_eq!(&units[4..8], &42u32.to_le_bytes());
    let matches = s.get::<glib::Bytes>("strip-matches").unwrap();
    assert_eq!(&matches[..4], &1u32.to_le_bytes());
    let scores = s.get::<glib::Bytes>("strip-scores").unwrap();
    assert_eq!(&scores[4..8], &0.75f32.to_le_bytes());
    let read = ScoreMeta::read(&buffer).unwrap().unwrap();
    assert_eq!(read, score);
    assert_eq!(read.worst_strip(), Some(1));

    // A meta of an earlier version (or of `scoring=paper`), without the fields added since:
    // read with what those fields mean when absent.
    let old = score_meta_of(7, |_| {});
    let read = ScoreMeta::read(&old).unwrap().unwrap();
    assert!(!read.alarm && read.strips.is_empty() && read.coverage.is_empty());
    assert_eq!((read.light, read.explored), (1.0, 1.0));
    assert_eq!(read.threshold_rule, ThresholdSource::None);
    assert_eq!(read.state, gstnovelty::core::detector::Judgement::Changed);
    assert_eq!((read.unit, read.expected.len()), (7, 2));

    // Strip fields that do not go together are refused.
    let bad = score_meta_of(0, |s| {
        s.set("strip-scores", glib::Bytes::from_owned(vec![0u8; 8]));
        s.set("strip-units", glib::Bytes::from_owned(vec![0u8; 12]));
        s.set("strip-matches", glib::Bytes::from_owned(vec![0u8; 8]));
    });
    let err = ScoreMeta::read(&bad).unwrap_err();
    assert!(
        err.to_string().contains("2 strip scores, 3 strip units"),
        "{err}"
    );

    // Values that are not finite, as a fuzzer found them accepted: refused.
    let mut nan_expected = score.clone();
    nan_expected.expected[1] = f32::NAN;
    let mut negative = score.clone();
    negative.expected[0] = -1.0;
    let mut nan_strip = score.clone();
    nan_strip.strips[0].score = f32::NAN;
    let mut infinite = score.clone();
    infinite.score = f64::INFINITY;
    for (forged, needle) in [
        (nan_expected, "`expected` holds"),
        (negative, "`expected` holds"),
        (nan_strip, "`strip-scores` holds"),
        (infinite, "must be finite"),
    ] {
        let mut b = gst::Buffer::with_size(1).unwrap();
        forged.add(b.get_mut().unwrap()).unwrap();
        let err = ScoreMeta::read(&b).unwrap_err().to_string();
        assert!(err.contains(needle), "“{err}” lacks “{needle}”");
    }
}

#[test]
fn converters_keep_the_pose_and_drop_the_pixel_metas() {
    // The pose describes the camera, so it survives conversion and scaling; histogram and
    // score describe the pixels (tags video, colorspace, size), so a converter drops them.
    common::init();
    let pipeline = common::launch(
        "appsrc name=src format=time caps=video/x-raw,format=RGB,width=32,height=24,framerate=30/1 \
         ! videoconvert ! video/x-raw,format=I420 ! videoscale ! video/x-raw,width=16,height=12 \
         ! appsink name=sink sync=false",
    );
    let src = common::app_src(&pipeline, "src");
    let sink = common::app_sink(&pipeline, "sink");
    pipeline.set_state(gst::State::Playing).unwrap();

    let mut buffer = gst::Buffer::with_size(32 * 24 * 3).unwrap();
    {
        let b = buffer.get_mut().unwrap();
        b.set_pts(gst::ClockTime::ZERO);
        PoseMeta {
            x: 3.0,
            y: 4.0,
            z: 5.0,
            qx: 0.0,
            qy: 0.0,
            qz: 0.0,
            qw: 1.0,
            interpolated: false,
            zoom: 1.0,
        }
        .add(b)
        .unwrap();
        let mut h = sample_histogram();
        h.params.columns = 1;
        h.counts = h.counts[..8].to_vec().into();
        h.pixels = h.counts.iter().map(|&c| u64::from(c)).sum();
        h.add(b).unwrap();
        ScoreMeta {
            score: 1.0,
            threshold: 1.0,
            changed: false,
            unit: 0,
            expected: vec![0.0; 8],
            alarm: false,
            strips: Vec::new(),
            light: 1.0,
            threshold_rule: ThresholdSource::Fixed,
            ..ScoreMeta::default()
        }
        .add(b)
        .unwrap();
        unpainted().attach(b).unwrap();
    }
    src.push_buffer(buffer).unwrap();
    src.end_of_stream().unwrap();
    let sample = sink.pull_sample().unwrap();
    let out = sample.buffer().unwrap();
    assert_eq!(PoseMeta::read(out).unwrap().unwrap().x, 3.0);
    assert_eq!(HistogramMeta::read(out).unwrap(), None);
    assert_eq!(ScoreMeta::read(out).unwrap(), None);
    assert_eq!(UnpaintedMeta::read(out).unwrap(), None);
    pipeline.set_state(gst::State::Null).unwrap();
}

#[test]
fn reference_meta_as_a_plain_structure_and_what_is_refused() {
    common::init();
    let jpeg = vec![0xFF, 0xD8, 0xFF, 0xE0, 1, 2, 3];
    let mut buffer = gst::Buffer::with_size(1).unwrap();
    let r = ReferenceMeta {
        unit: 7,
        jpeg: jpeg.clone(),
    };
    r.add(buffer.get_mut().unwrap()).unwrap();
    let meta = CustomMeta::from_buffer(&buffer, "GstNoveltyReferenceMeta").unwrap();
    assert_eq!(meta.structure().get::<u32>("unit").unwrap(), 7);
    assert_eq!(
        &meta.structure().get::<glib::Bytes>("jpeg").unwrap()[..],
        &jpeg[..]
    );
    assert_eq!(ReferenceMeta::read(&buffer).unwrap(), Some(r));
    // Not a JPEG, or no bytes at all: an error naming the meta, not a panic.
    for bad in [
        gst::Structure::builder("x")
            .field("unit", 1u32)
            .field("jpeg", glib::Bytes::from(&b"\x89PNG"[..]))
            .build(),
        gst::Structure::builder("x").field("unit", 1u32).build(),
        gst::Structure::builder("x")
            .field("unit", -1i32)
            .field("jpeg", glib::Bytes::from(&jpeg[..]))
            .build(),
    ] {
        let mut b = gst::Buffer::with_size(1).unwrap();
        {
            let mut m = CustomMeta::add(b.get_mut().unwrap(), "GstNoveltyReferenceMeta").unwrap();
            for (f, v) in bad.iter() {
                m.mut_structure().set_value(f, v.clone());
            }
        }
        let e = ReferenceMeta::read(&b).unwrap_err();
        assert!(e.to_string().contains("GstNoveltyReferenceMeta"), "{e}");
    }
}

#[test]
fn unpainted_meta_as_a_plain_structure_and_what_is_refused() {
    common::init();
    let u = unpainted();
    let mut buffer = gst::Buffer::with_size(1).unwrap();
    u.clone().attach(buffer.get_mut().unwrap()).unwrap();
    let meta = CustomMeta::from_buffer(&buffer, UNPAINTED_META_NAME).unwrap();
    let s = meta.structure();
    assert_eq!(s.get::<u32>("width").unwrap(), 32);
    assert_eq!(s.get::<&str>("format").unwrap(), "RGB");
    assert_eq!(
        &s.get::<glib::Bytes>("areas").unwrap()[..],
        &le_u32(&[1, 2, 4, 3, 0, 0, 2, 2])[..]
    );
    assert_eq!(s.get::<glib::Bytes>("pixels").unwrap().len(), 21);
    assert_eq!(UnpaintedMeta::read(&buffer).unwrap(), Some(u));
    // Areas that are not whole quadruples of u32, a missing field: errors naming the meta.
    for (bad, says) in [
        (le_u32(&[1, 2, 3]), "not whole x0, y0, x1, y1"),
        (glib::Bytes::from(&[0u8; 5][..]), "not whole 4-byte values"),
    ] {
        let mut b = gst::Buffer::with_size(1).unwrap();
        {
            let mut m = CustomMeta::add(b.get_mut().unwrap(), UNPAINTED_META_NAME).unwrap();
            let s = m.mut_structure();
            s.set("width", 32u32);
            s.set("height", 24u32);
            s.set("format", "RGB");
            s.set("areas", bad);
            s.set("pixels", glib::Bytes::from(&[0u8; 4][..]));
        }
        let e = UnpaintedMeta::read(&b).unwrap_err().to_string();
        assert!(e.contains(UNPAINTED_META_NAME) && e.contains(says), "{e}");
    }
    let mut b = gst::Buffer::with_size(1).unwrap();
    {
        let mut m = CustomMeta::add(b.get_mut().unwrap(), UNPAINTED_META_NAME).unwrap();
        m.mut_structure().set("areas", le_u32(&[]));
    }
    let e = UnpaintedMeta::read(&b).unwrap_err().to_string();
    assert!(e.contains("`width`"), "{e}");
}
