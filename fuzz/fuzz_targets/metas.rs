// SPDX-License-Identifier: MPL-2.0
// The meta readers on any structure: the input's text (up to a NUL) parsed as a GstStructure,
// as an application might write one, and the bytes after it as every array field it lacks
// (structures in text cannot hold GBytes); its fields put on a buffer as each of our metas,
// and read: an error or a meta, never a panic. A meta read is written again and reads back
// the same.
#![no_main]

use std::str::FromStr;
use std::sync::Once;

use gst::glib;
use gst::meta::CustomMeta;
use gstnovelty::meta::{
    self, HISTOGRAM_META_NAME, HistogramMeta, POSE_META_NAME, PoseMeta, REFERENCE_META_NAME,
    ReferenceMeta, SCORE_META_NAME, ScoreMeta,
};
use libfuzzer_sys::fuzz_target;

const ARRAYS: [&str; 6] = [
    "counts",
    "expected",
    "strip-scores",
    "strip-units",
    "strip-matches",
    "jpeg",
];

fn with_meta(name: &str, fields: &gst::StructureRef) -> gst::Buffer {
    let mut buffer = gst::Buffer::with_size(1).unwrap();
    {
        let mut m = CustomMeta::add(buffer.get_mut().unwrap(), name).unwrap();
        let s = m.mut_structure();
        for (field, value) in fields.iter() {
            s.set_value(field, value.clone());
        }
    }
    buffer
}

fuzz_target!(|data: &[u8]| {
    static INIT: Once = Once::new();
    INIT.call_once(|| {
        gst::init().unwrap();
        meta::register();
    });
    let (text, tail) = match data.iter().position(|&b| b == 0) {
        Some(nul) => (&data[..nul], &data[nul + 1..]),
        None => (data, &[][..]),
    };
    let Ok(text) = std::str::from_utf8(text) else {
        return;
    };
    let Ok(mut fields) = gst::Structure::from_str(text) else {
        return;
    };
    for array in ARRAYS {
        if !fields.has_field(array) {
            fields.set(array, glib::Bytes::from(tail));
        }
    }
    if let Ok(Some(h)) = HistogramMeta::read(&with_meta(HISTOGRAM_META_NAME, &fields)) {
        let mut b = gst::Buffer::with_size(1).unwrap();
        h.clone().add(b.get_mut().unwrap()).unwrap();
        assert_eq!(HistogramMeta::read(&b).unwrap().unwrap(), h);
    }
    if let Ok(Some(s)) = ScoreMeta::read(&with_meta(SCORE_META_NAME, &fields)) {
        let mut b = gst::Buffer::with_size(1).unwrap();
        s.clone().add(b.get_mut().unwrap()).unwrap();
        assert_eq!(ScoreMeta::read(&b).unwrap().unwrap(), s);
    }
    if let Ok(Some(r)) = ReferenceMeta::read(&with_meta(REFERENCE_META_NAME, &fields)) {
        let mut b = gst::Buffer::with_size(1).unwrap();
        r.add(b.get_mut().unwrap()).unwrap();
        assert_eq!(ReferenceMeta::read(&b).unwrap().unwrap(), r);
    }
    let zoom = PoseMeta::read_zoom(&with_meta(POSE_META_NAME, &fields));
    assert!((1e-3..=1e3).contains(&zoom), "zoom {zoom}");
    if let Ok(Some(p)) = PoseMeta::read(&with_meta(POSE_META_NAME, &fields)) {
        p.pose().check().expect("a pose meta read is within bounds");
        let mut b = gst::Buffer::with_size(1).unwrap();
        p.add(b.get_mut().unwrap()).unwrap();
        assert_eq!(PoseMeta::read(&b).unwrap().unwrap(), p);
    }
});
