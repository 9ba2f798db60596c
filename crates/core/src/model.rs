// SPDX-License-Identifier: MPL-2.0
// The model file of `gngmemory`: a versioned little-endian binary with a magic number, the
// histogram configuration, the feature layout, the GNG parameters and growth, the units (pose,
// compact histogram, learning state, calibration), the edges and a CRC-32. Written
// atomically; read with every length checked, so a truncated, corrupt, foreign or newer file is
// refused whole and never panics.
//
// Layout, version 3 (offsets in bytes):
//   0  magic "NOVGNG\r\n"            8  version u32 = 3          12 normalize u32 (0 none,
//                                                                   1 gain, 2 memory)
//  16  bins, blur, subsample, columns: u32 ×4
//  32  hist_dims u32, pose_dims u32, pose_weight f32, orientation_weight f32, log_epsilon f32,
//      levels u32 (255: a strip's features are levels of its largest / 255)
//  56  eps_b f32, eps_n f32, lambda u32, max_age u32, alpha f32, decay f32, max_units u32
//  84  growth u32 (0 gng, 1 gwr), insertion fraction f32 (gwr)
//  92  inputs u64, rng_state u64
// 108  units u32, edges u32, file length u64
// 124  units, each: pose 9 × f32, error f64, habituation f32, wins u32, histogram length u32
//      and bytes (per strip entries u16, per strip step f32, the entries' bins u16, their
//      levels u8), calibration count u64, mean f64, m2 f64, scores kept u16 and f32 each
//      edges × (a u32, b u32, age u32), a < b < units
//      versions 4 and 5: per unit a thumbnail, moved f32, length u32 (0: none) and JPEG bytes
// end  crc32 (IEEE) u32 of every byte before it
// Version 5 is version 4 with the histogram's `rows` u32 at 124, so that its units start at
// 128 (their histograms a cell after another, as strips are in versions 3 and 4).
// Version 6 is version 5 with the camera at 128 (axes u32: 0 optical, 1 forward-x; field of
// view across and down, f32 degrees), so that its units start at 140, and each unit's record
// followed by a second calibration of the same layout, the learning walk's revisits; its pose
// features are the camera's forward and up directions (the pose's own x and z under forward-x
// axes, its z and −y under optical ones). Every model is written as version 6; versions 1 to 5
// held the pose's x and z, so they read as forward-x cameras (60° across 4:3), with no
// revisits, and `encode_as` still writes versions 3 to 5, for the tests.
// Versions 1 and 2 stored the units dense (and no learning state or calibration scores); they
// still load, their units encoded as version 3 keeps them.

use std::fmt;
use std::io::Write;
use std::path::{Path, PathBuf};

use crate::gng::{Edge, Gng, GngParams, UnitState};
use crate::histogram::{HistogramParams, Normalize};
use crate::memory::Memory;
use crate::memory::calibration::{UnitCalibration, UnitStats};
use crate::memory::coverage::{CameraAxes, ViewGeometry};
use crate::memory::features::{FeatureLayout, LOG_EPSILON, POSE_DIMS};
use crate::memory::growth::Growth;
use crate::memory::thumbnails::{MAX_THUMBNAIL_BYTES, Thumbnail, Thumbnails, is_thumbnail_jpeg};
use crate::memory::units::{LEVELS, Units};

mod open;
pub use open::{OpenError, Opened, open};

pub const MAGIC: [u8; 8] = *b"NOVGNG\r\n";
pub const VERSION: u32 = 6;
/// The first version with the camera and the revisits' calibration.
const VERSION_WITH_CAMERA: u32 = 6;
/// The first version with the histogram's rows.
const VERSION_WITH_ROWS: u32 = 5;
/// The first version with thumbnails.
const VERSION_WITH_THUMBNAILS: u32 = 4;
/// The first compact version.
const VERSION_COMPACT: u32 = 3;
/// The header's length up to version 4; version 5 adds the rows.
const HEADER_LEN: usize = 124;
const LEGACY_HEADER_LEN: usize = 104;
// Far above any real model (a million units of 4 KB): a header claiming more is corrupt, and
// is refused before anything is allocated.
const MAX_MODEL_BYTES: u64 = 8 << 30;
// Calibration scores a unit may carry in a file (the memory keeps fewer; merged units more).
const MAX_FILE_SCORES: usize = 4096;

/// Why a model file was refused.
#[derive(Debug)]
pub enum ModelError {
    Io {
        path: PathBuf,
        error: std::io::Error,
    },
    /// Not a model of ours: the magic number is wrong.
    Foreign,
    /// Written by a newer version of the plugin.
    NewerVersion(u32),
    /// Shorter than its header says.
    Truncated { needed: u64, got: u64 },
    /// The checksum does not match: the bytes were damaged.
    Corrupt,
    /// Well-formed bytes that make no valid model.
    Invalid(String),
    /// Another writer holds the model's lock file (`holder`: its process id, when it says).
    Locked { lock: PathBuf, holder: Option<u32> },
}

impl fmt::Display for ModelError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ModelError::Io { path, error } => write!(f, "{}: {error}", path.display()),
            ModelError::Foreign => f.write_str("not a gngmemory model (wrong magic number)"),
            ModelError::NewerVersion(v) => write!(
                f,
                "written by a newer version of the plugin (model format {v}, this one reads \
                 up to {VERSION})"
            ),
            ModelError::Truncated { needed, got } => write!(
                f,
                "truncated: {got} bytes, its header needs {needed} (was it copied whole?)"
            ),
            ModelError::Corrupt => f.write_str("corrupt: the checksum does not match its content"),
            ModelError::Invalid(why) => write!(f, "invalid: {why}"),
            ModelError::Locked { lock, holder } => {
                match holder {
                    Some(pid) => write!(f, "being written by process {pid}")?,
                    None => f.write_str("being written by another process")?,
                }
                write!(f, " (it holds the lock on {})", lock.display())
            }
        }
    }
}

impl std::error::Error for ModelError {}

/// CRC-32 (IEEE 802.3, as zlib).
pub fn crc32(data: &[u8]) -> u32 {
    crc32fast::hash(data)
}

fn put_u32(out: &mut Vec<u8>, v: u32) {
    out.extend_from_slice(&v.to_le_bytes());
}

fn put_f32(out: &mut Vec<u8>, v: f32) {
    out.extend_from_slice(&v.to_le_bytes());
}

fn put_calibration(out: &mut Vec<u8>, c: &UnitCalibration) {
    out.extend_from_slice(&c.stats.count.to_le_bytes());
    out.extend_from_slice(&c.stats.mean.to_le_bytes());
    out.extend_from_slice(&c.stats.m2.to_le_bytes());
    let kept = c.scores.len().min(MAX_FILE_SCORES);
    out.extend_from_slice(&(kept as u16).to_le_bytes());
    for &s in &c.scores[..kept] {
        put_f32(out, s);
    }
}

/// The bytes of a model.
pub fn encode(memory: &Memory) -> Vec<u8> {
    encode_as(memory, VERSION)
}

/// The bytes of a model in format `version` (3 to `VERSION`), as the build that wrote it did:
/// what it does not hold (the camera, the revisits; thumbnails before 4; rows before 5) is
/// left out. For the tests of reading earlier formats.
///
/// # Panics
/// For a version outside 3..=`VERSION`, or one before 5 for a model of cells.
pub fn encode_as(memory: &Memory, version: u32) -> Vec<u8> {
    assert!(
        (VERSION_COMPACT..=VERSION).contains(&version)
            && (memory.histogram.rows == 1 || version >= VERSION_WITH_ROWS),
        "format {version} cannot hold this model"
    );
    let g = memory.gng();
    let h = memory.histogram;
    let units = g.weights();
    let mut out = Vec::with_capacity(HEADER_LEN + units.heap_bytes() + g.len() * 64);
    let length_at = put_header(&mut out, memory, version);
    let thumbnails = memory.thumbnails();
    let edges = g.edges();
    if version >= VERSION_WITH_ROWS {
        put_u32(&mut out, h.rows);
    }
    if version >= VERSION_WITH_CAMERA {
        let camera = memory.geometry();
        put_u32(&mut out, camera.axes.code());
        put_f32(&mut out, camera.horizontal);
        put_f32(&mut out, camera.vertical);
    }
    let revisits = memory.revisits();
    for (u, c) in memory.calibration().iter().enumerate() {
        for &v in units.pose(u) {
            put_f32(&mut out, v);
        }
        out.extend_from_slice(&g.errors()[u].to_le_bytes());
        put_f32(&mut out, g.habituation()[u]);
        put_u32(&mut out, g.wins()[u]);
        let hist = units.encoded(u);
        put_u32(&mut out, hist.len() as u32);
        out.extend_from_slice(hist);
        put_calibration(&mut out, c);
        if version >= VERSION_WITH_CAMERA {
            put_calibration(&mut out, &revisits[u]);
        }
    }
    for e in &edges {
        for v in [e.a, e.b, e.age] {
            put_u32(&mut out, v);
        }
    }
    if version >= VERSION_WITH_THUMBNAILS {
        for u in 0..g.len() {
            match thumbnails.get(u) {
                Some(t) => {
                    put_f32(&mut out, t.moved);
                    put_u32(&mut out, t.jpeg.len() as u32);
                    out.extend_from_slice(&t.jpeg);
                }
                None => {
                    put_f32(&mut out, 0.0);
                    put_u32(&mut out, 0);
                }
            }
        }
    }
    let length = out.len() as u64 + 4;
    out[length_at..length_at + 8].copy_from_slice(&length.to_le_bytes());
    let crc = crc32(&out);
    put_u32(&mut out, crc);
    out
}

/// The fixed header of format `version` into `out` (empty), its file length left 0: returns
/// where that length goes.
fn put_header(out: &mut Vec<u8>, memory: &Memory, version: u32) -> usize {
    let g = memory.gng();
    let p = g.params();
    let h = memory.histogram;
    let l = memory.layout;
    out.extend_from_slice(&MAGIC);
    for v in [
        version,
        h.normalize.code(),
        h.bins,
        h.blur,
        h.subsample,
        h.columns,
    ] {
        put_u32(out, v);
    }
    put_u32(out, l.hist_dims as u32);
    put_u32(out, POSE_DIMS as u32);
    for v in [l.pose_weight, l.orientation_weight, LOG_EPSILON] {
        put_f32(out, v);
    }
    put_u32(out, LEVELS);
    for v in [p.eps_b, p.eps_n] {
        put_f32(out, v);
    }
    put_u32(out, p.lambda);
    put_u32(out, p.max_age);
    put_f32(out, p.alpha);
    put_f32(out, p.decay);
    put_u32(out, p.max_units);
    let (growth, fraction) = match memory.growth() {
        Growth::Gng => (0, 0.0),
        Growth::Gwr { fraction } => (1, fraction),
    };
    put_u32(out, growth);
    put_f32(out, fraction);
    out.extend_from_slice(&g.inputs().to_le_bytes());
    out.extend_from_slice(&g.rng_state().to_le_bytes());
    put_u32(out, g.len() as u32);
    put_u32(out, g.edges().len() as u32);
    let length_at = out.len();
    out.extend_from_slice(&0u64.to_le_bytes());
    debug_assert_eq!(out.len(), HEADER_LEN);
    length_at
}

/// Reads little-endian values, refusing to read past the end.
struct Reader<'a> {
    data: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    fn bytes(&mut self, n: usize) -> Result<&'a [u8], ModelError> {
        let end = self
            .pos
            .checked_add(n)
            .filter(|&e| e <= self.data.len())
            .ok_or_else(|| invalid("a unit's record runs past the end of the file"))?;
        let b = &self.data[self.pos..end];
        self.pos = end;
        Ok(b)
    }
    fn take<const N: usize>(&mut self) -> Result<[u8; N], ModelError> {
        let b = self.bytes(N)?;
        let mut a = [0u8; N];
        a.copy_from_slice(b);
        Ok(a)
    }
    fn u16(&mut self) -> Result<u16, ModelError> {
        Ok(u16::from_le_bytes(self.take()?))
    }
    fn u32(&mut self) -> Result<u32, ModelError> {
        Ok(u32::from_le_bytes(self.take()?))
    }
    fn u64(&mut self) -> Result<u64, ModelError> {
        Ok(u64::from_le_bytes(self.take()?))
    }
    fn f32(&mut self) -> Result<f32, ModelError> {
        Ok(f32::from_le_bytes(self.take()?))
    }
    fn f64(&mut self) -> Result<f64, ModelError> {
        Ok(f64::from_le_bytes(self.take()?))
    }
}

fn invalid(why: impl Into<String>) -> ModelError {
    ModelError::Invalid(why.into())
}

/// What every version's header holds.
struct Header {
    histogram: HistogramParams,
    normalize_code: u32,
    hist_dims: u64,
    pose_dims: u64,
    layout: FeatureLayout,
    log_epsilon: f32,
    params: GngParams,
}

impl Header {
    /// Checks what the header says against itself and this build.
    fn check(&self) -> Result<(), ModelError> {
        self.histogram
            .validate()
            .map_err(|e| invalid(format!("histogram settings: {e}")))?;
        if Normalize::from_code(self.normalize_code).is_none() {
            return Err(invalid(format!(
                "normalisation code {}",
                self.normalize_code
            )));
        }
        if self.hist_dims != self.histogram.len() as u64 {
            return Err(invalid(format!(
                "{} histogram dimensions, {}×{} cells of {}³ bins need {}",
                self.hist_dims,
                self.histogram.columns,
                self.histogram.rows,
                self.histogram.bins,
                self.histogram.len()
            )));
        }
        if self.pose_dims != POSE_DIMS as u64 {
            return Err(invalid(format!(
                "{} pose dimensions, expected {POSE_DIMS}",
                self.pose_dims
            )));
        }
        if self.log_epsilon != LOG_EPSILON {
            return Err(invalid(format!(
                "histogram features with ε = {}",
                self.log_epsilon
            )));
        }
        // A pose weight past 10⁶ (the properties' maximum) makes distances of real poses
        // overflow.
        let weight = |w: f32| w.is_finite() && (0.0..=1e6).contains(&w);
        if !weight(self.layout.pose_weight) {
            return Err(invalid(format!("pose weight {}", self.layout.pose_weight)));
        }
        if !weight(self.layout.orientation_weight) {
            return Err(invalid(format!(
                "orientation weight {}",
                self.layout.orientation_weight
            )));
        }
        let p = &self.params;
        let rate = |v: f32| v.is_finite() && (0.0..=1.0).contains(&v);
        if !rate(p.eps_b) || !rate(p.eps_n) || !rate(p.alpha) || !rate(p.decay) {
            return Err(invalid("GNG rates outside 0..1"));
        }
        // More units than max-units is fine: the limit may have been lowered after they grew.
        if p.lambda == 0 || p.max_units < 2 {
            return Err(invalid(format!(
                "max-units {}, λ {}",
                p.max_units, p.lambda
            )));
        }
        Ok(())
    }
}

fn read_header(r: &mut Reader, with_levels: bool) -> Result<Header, ModelError> {
    let normalize_code = r.u32()?;
    let histogram = HistogramParams {
        bins: r.u32()?,
        blur: r.u32()?,
        subsample: r.u32()?,
        columns: r.u32()?,
        // Read after the fixed header, in version 5.
        rows: 1,
        normalize: Normalize::from_code(normalize_code).unwrap_or_default(),
    };
    let hist_dims = u64::from(r.u32()?);
    let pose_dims = u64::from(r.u32()?);
    let pose_weight = r.f32()?;
    let orientation_weight = r.f32()?;
    let log_epsilon = r.f32()?;
    if with_levels {
        let levels = r.u32()?;
        if levels != LEVELS {
            return Err(invalid(format!(
                "units quantised to {levels} levels, this build reads {LEVELS}"
            )));
        }
    }
    let params = GngParams {
        eps_b: r.f32()?,
        eps_n: r.f32()?,
        lambda: r.u32()?,
        max_age: r.u32()?,
        alpha: r.f32()?,
        decay: r.f32()?,
        max_units: r.u32()?,
    };
    Ok(Header {
        histogram,
        normalize_code,
        hist_dims,
        pose_dims,
        layout: FeatureLayout {
            hist_dims: hist_dims as usize,
            pose_weight,
            orientation_weight,
        },
        log_epsilon,
        params,
    })
}

/// Reads the edges, each between two units that exist, each once.
fn read_edges(r: &mut Reader, edges: u64, units: usize) -> Result<Vec<Edge>, ModelError> {
    // An edge takes 12 bytes: a count claiming more than the file holds is refused before
    // anything is allocated for it.
    let left = r.data.len() - r.pos;
    if edges.saturating_mul(12) > left as u64 {
        return Err(ModelError::Truncated {
            needed: (r.pos as u64).saturating_add(edges.saturating_mul(12)),
            got: r.data.len() as u64,
        });
    }
    let mut edge_list = Vec::with_capacity(edges as usize);
    let mut seen = std::collections::HashSet::new();
    for _ in 0..edges {
        let e = Edge {
            a: r.u32()?,
            b: r.u32()?,
            age: r.u32()?,
        };
        if e.a >= e.b || e.b as usize >= units || !seen.insert((e.a, e.b)) {
            return Err(invalid(format!("edge {}–{} among {units} units", e.a, e.b)));
        }
        edge_list.push(e);
    }
    Ok(edge_list)
}

fn check_stats(s: &UnitStats) -> Result<(), ModelError> {
    if !s.mean.is_finite() || !s.m2.is_finite() || s.m2 < 0.0 {
        return Err(invalid("unit statistics are not finite"));
    }
    Ok(())
}

/// One unit's calibration: its statistics and the scores it keeps.
fn read_calibration(r: &mut Reader, u: usize) -> Result<UnitCalibration, ModelError> {
    let stats = UnitStats {
        count: r.u64()?,
        mean: r.f64()?,
        m2: r.f64()?,
    };
    check_stats(&stats)?;
    let kept = usize::from(r.u16()?);
    if kept > MAX_FILE_SCORES || kept as u64 > stats.count {
        return Err(invalid(format!(
            "unit {u} keeps {kept} calibration scores of {}",
            stats.count
        )));
    }
    let mut scores = Vec::with_capacity(kept);
    for _ in 0..kept {
        let s = r.f32()?;
        if !s.is_finite() || s < 0.0 {
            return Err(invalid(format!("unit {u}'s calibration score {s}")));
        }
        scores.push(s);
    }
    Ok(UnitCalibration { stats, scores })
}

/// Reads a model from its bytes, refusing it whole at the first fault.
pub fn decode(data: &[u8]) -> Result<Memory, ModelError> {
    if data.len() < MAGIC.len() || data[..MAGIC.len()] != MAGIC {
        return Err(ModelError::Foreign);
    }
    if data.len() < 12 {
        return Err(ModelError::Truncated {
            needed: 12,
            got: data.len() as u64,
        });
    }
    let version = u32::from_le_bytes(data[8..12].try_into().expect("12 bytes checked above"));
    if version > VERSION {
        return Err(ModelError::NewerVersion(version));
    }
    match version {
        0 => Err(invalid("format version 0")),
        1 | 2 => decode_dense(data),
        _ => decode_compact(data, version),
    }
}

/// The thumbnails section of version 4: a JPEG (or none) a unit.
fn read_thumbnails(r: &mut Reader, units: usize) -> Result<Thumbnails, ModelError> {
    let mut slots = Vec::new();
    for u in 0..units {
        let moved = r.f32()?;
        let len = r.u32()? as usize;
        if !moved.is_finite() || moved < 0.0 || len > MAX_THUMBNAIL_BYTES {
            return Err(invalid(format!(
                "unit {u}'s thumbnail ({len} bytes, moved {moved})"
            )));
        }
        let jpeg = r.bytes(len)?;
        if len > 0 && !is_thumbnail_jpeg(jpeg) {
            return Err(invalid(format!("unit {u}'s thumbnail is not a JPEG")));
        }
        slots.push((len > 0).then(|| Thumbnail {
            jpeg: jpeg.into(),
            moved,
        }));
    }
    Ok(Thumbnails::from_slots(slots))
}

/// Checks the length a header states and the checksum.
fn check_whole(data: &[u8], needed: u128) -> Result<(), ModelError> {
    if needed > u128::from(MAX_MODEL_BYTES) {
        return Err(ModelError::Corrupt);
    }
    let needed = needed as u64;
    if (data.len() as u64) < needed {
        return Err(ModelError::Truncated {
            needed,
            got: data.len() as u64,
        });
    }
    let body = &data[..data.len() - 4];
    let stored = u32::from_le_bytes(
        data[data.len() - 4..]
            .try_into()
            .expect("a length of at least `needed` checked above"),
    );
    // A fuzzer cannot forge checksums: built for fuzzing (`cargo fuzz` sets `cfg(fuzzing)`),
    // the decoder skips the CRC so that mutated files reach the parsing and the checks past it.
    if (data.len() as u64) != needed || (crc32(body) != stored && !cfg!(fuzzing)) {
        return Err(ModelError::Corrupt);
    }
    Ok(())
}

/// The camera of a model of `version`: read from version 6 on; before it, the pose features
/// were the pose's x and z axes, a forward-x camera's.
fn read_geometry(r: &mut Reader<'_>, version: u32) -> Result<ViewGeometry, ModelError> {
    if version < VERSION_WITH_CAMERA {
        return Ok(ViewGeometry {
            axes: CameraAxes::ForwardX,
            ..ViewGeometry::default()
        });
    }
    let code = r.u32()?;
    let axes =
        CameraAxes::from_code(code).ok_or_else(|| invalid(format!("camera axes code {code}")))?;
    let g = ViewGeometry {
        axes,
        horizontal: r.f32()?,
        vertical: r.f32()?,
    };
    if !g.is_valid() {
        return Err(invalid(format!(
            "a field of view of {}° × {}°",
            g.horizontal, g.vertical
        )));
    }
    Ok(g)
}

fn decode_compact(data: &[u8], version: u32) -> Result<Memory, ModelError> {
    if data.len() < HEADER_LEN + 4 {
        return Err(ModelError::Truncated {
            needed: (HEADER_LEN + 4) as u64,
            got: data.len() as u64,
        });
    }
    let mut r = Reader { data, pos: 12 };
    let header = read_header(&mut r, true)?;
    let growth = match (r.u32()?, r.f32()?) {
        (0, _) => Growth::Gng,
        (1, f) if f.is_finite() && f > 0.0 && f <= 10.0 => Growth::Gwr { fraction: f },
        (g, f) => return Err(invalid(format!("growth {g} with insertion threshold {f}"))),
    };
    let inputs = r.u64()?;
    let rng_state = r.u64()?;
    let units = r.u32()? as usize;
    let edges = u64::from(r.u32()?);
    let length = r.u64()?;
    check_whole(data, u128::from(length))?;
    let mut header = header;
    if version >= VERSION_WITH_ROWS {
        header.histogram.rows = r.u32()?;
    }
    header.check()?;
    let geometry = read_geometry(&mut r, version)?;
    if units == 1 {
        return Err(invalid("a network of one unit"));
    }
    let h = header.histogram;
    let mut store = Units::new(h.cells(), h.bins_per_strip());
    // Each unit takes at least its fixed part: a count claiming more units is refused before
    // anything is allocated for them.
    let min_record = 4 * POSE_DIMS + 8 + 4 + 4 + 4 + 24 + 2;
    if (units as u64).saturating_mul(min_record as u64) > data.len() as u64 {
        return Err(invalid(format!("{units} units in {} bytes", data.len())));
    }
    let mut state = UnitState {
        errors: Vec::with_capacity(units),
        habituation: Vec::with_capacity(units),
        wins: Vec::with_capacity(units),
    };
    let mut calibration = Vec::with_capacity(units);
    let mut revisits = Vec::new();
    for u in 0..units {
        let mut pose = [0f32; POSE_DIMS];
        for v in &mut pose {
            *v = r.f32()?;
        }
        let error = r.f64()?;
        if !error.is_finite() || error < 0.0 {
            return Err(invalid("a unit error is negative or not finite"));
        }
        let habituation = r.f32()?;
        if !(0.0..=1.0).contains(&habituation) {
            return Err(invalid(format!("unit {u}'s habituation {habituation}")));
        }
        let wins = r.u32()?;
        let len = r.u32()? as usize;
        let hist = r.bytes(len)?;
        store
            .push_encoded(pose, hist.into())
            .map_err(|e| invalid(format!("unit {u}: {e}")))?;
        calibration.push(read_calibration(&mut r, u)?);
        if version >= VERSION_WITH_CAMERA {
            revisits.push(read_calibration(&mut r, u)?);
        }
        state.errors.push(error);
        state.habituation.push(habituation);
        state.wins.push(wins);
    }
    let edge_list = read_edges(&mut r, edges, units)?;
    let thumbnails = if version >= VERSION_WITH_THUMBNAILS {
        Some(read_thumbnails(&mut r, units)?)
    } else {
        None
    };
    if r.pos != data.len() - 4 {
        return Err(invalid("bytes after the last edge"));
    }
    let gng = Gng::from_parts(store, header.params, state, &edge_list, inputs, rng_state);
    let mut memory = Memory::from_parts(header.histogram, header.layout, gng, growth, calibration);
    memory.set_geometry(geometry);
    memory.set_revisits(revisits);
    if let Some(t) = thumbnails {
        memory.set_thumbnails(t);
    }
    Ok(memory)
}

/// Versions 1 and 2: dense units, Welford statistics, no learning state.
fn decode_dense(data: &[u8]) -> Result<Memory, ModelError> {
    if data.len() < LEGACY_HEADER_LEN + 4 {
        return Err(ModelError::Truncated {
            needed: (LEGACY_HEADER_LEN + 4) as u64,
            got: data.len() as u64,
        });
    }
    let mut r = Reader { data, pos: 12 };
    let header = read_header(&mut r, false)?;
    let inputs = r.u64()?;
    let rng_state = r.u64()?;
    let units = u64::from(r.u32()?);
    let edges = u64::from(r.u32()?);
    let dim = header.hist_dims + header.pose_dims;
    // In u128: a damaged header's counts must not overflow into a plausible size.
    let needed = LEGACY_HEADER_LEN as u128
        + u128::from(units) * (u128::from(dim) * 4 + 8 + 24)
        + u128::from(edges) * 12
        + 4;
    check_whole(data, needed)?;
    header.check()?;
    if units == 1 {
        return Err(invalid("a network of one unit"));
    }
    let units = units as usize;
    let dim = dim as usize;
    let h = header.histogram;
    let mut store = Units::new(h.cells(), h.bins_per_strip());
    let mut w = vec![0f32; dim];
    for _ in 0..units {
        for v in &mut w {
            *v = r.f32()?;
            if !v.is_finite() {
                return Err(invalid("a unit weight is not finite"));
            }
        }
        if w.iter()
            .any(|v| v.abs() > crate::memory::units::MAX_POSE_FEATURE)
        {
            return Err(invalid("a unit weight is out of range"));
        }
        store.push(&w);
    }
    let mut errors = Vec::with_capacity(units);
    for _ in 0..units {
        let e = r.f64()?;
        if !e.is_finite() || e < 0.0 {
            return Err(invalid("a unit error is negative or not finite"));
        }
        errors.push(e);
    }
    let mut calibration = Vec::with_capacity(units);
    for _ in 0..units {
        let stats = UnitStats {
            count: r.u64()?,
            mean: r.f64()?,
            m2: r.f64()?,
        };
        check_stats(&stats)?;
        calibration.push(UnitCalibration {
            stats,
            scores: Vec::new(),
        });
    }
    let edge_list = read_edges(&mut r, edges, units)?;
    // Units learnt by GNG: settled (habituated), each having won at least once.
    let state = UnitState {
        errors,
        habituation: vec![0.0; units],
        wins: vec![1; units],
    };
    let gng = Gng::from_parts(store, header.params, state, &edge_list, inputs, rng_state);
    Ok(Memory::from_parts(
        header.histogram,
        header.layout,
        gng,
        Growth::Gng,
        calibration,
    ))
}

/// Reads the model at `path`.
pub fn load(path: &Path) -> Result<Memory, ModelError> {
    let data = std::fs::read(path).map_err(|error| ModelError::Io {
        path: path.to_path_buf(),
        error,
    })?;
    decode(&data)
}

fn temp_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "model".into());
    path.with_file_name(format!(".{name}.tmp-{}", std::process::id()))
}

/// A writer's hold on a model: an advisory lock (`flock`) on `.NAME.lock` beside it, which
/// holds the writer's process id, kept until dropped. The model file itself is replaced by a
/// rename at every save, so it cannot carry the lock; readers never need it. The lock file
/// stays when released: removing it could let two writers lock two different files.
#[derive(Debug)]
pub struct WriterLock {
    _file: std::fs::File,
}

fn lock_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "model".into());
    path.with_file_name(format!(".{name}.lock"))
}

/// Takes the writer's lock of the model at `path`, or says which process holds it.
pub fn lock_for_writing(path: &Path) -> Result<WriterLock, ModelError> {
    let lock = lock_path(path);
    let io = |error| ModelError::Io {
        path: lock.clone(),
        error,
    };
    let mut file = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(&lock)
        .map_err(io)?;
    match file.try_lock() {
        Ok(()) => {}
        Err(std::fs::TryLockError::WouldBlock) => {
            let mut text = String::new();
            let _ = std::io::Read::read_to_string(&mut file, &mut text);
            return Err(ModelError::Locked {
                holder: text.trim().parse().ok(),
                lock,
            });
        }
        Err(std::fs::TryLockError::Error(e)) => return Err(io(e)),
    }
    file.set_len(0).map_err(io)?;
    write!(file, "{}", std::process::id()).map_err(io)?;
    Ok(WriterLock { _file: file })
}

/// Removes the temporary files a writer of the model at `path` left when it was killed
/// mid-save (`.NAME.tmp-PID`). Called with the writer's lock held, so that no other writer
/// of this model is saving. Returns the files removed.
pub fn remove_stale_temps(path: &Path) -> Vec<PathBuf> {
    let Some(name) = path.file_name().map(|n| n.to_string_lossy().into_owned()) else {
        return Vec::new();
    };
    let prefix = format!(".{name}.tmp-");
    let dir = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    entries
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .and_then(|n| n.strip_prefix(&prefix))
                .is_some_and(|pid| !pid.is_empty() && pid.bytes().all(|b| b.is_ascii_digit()))
        })
        .filter(|p| std::fs::remove_file(p).is_ok())
        .collect()
}

/// Checks, before hours of learning, that a model can be written at `path`: creates and
/// removes a temporary file beside it.
pub fn check_writable(path: &Path) -> Result<(), ModelError> {
    let tmp = temp_path(path);
    let io = |error| ModelError::Io {
        path: path.to_path_buf(),
        error,
    };
    std::fs::File::create(&tmp).map_err(io)?;
    std::fs::remove_file(&tmp).map_err(io)
}

/// Writes `memory` to `path` atomically: a temporary file beside it, fsync, rename, fsync of
/// the directory. A failure at any step leaves the previous file as it was.
pub fn save(memory: &Memory, path: &Path) -> Result<(), ModelError> {
    save_bytes(&encode(memory), path)
}

pub fn save_bytes(bytes: &[u8], path: &Path) -> Result<(), ModelError> {
    let tmp = temp_path(path);
    let io = |error| ModelError::Io {
        path: path.to_path_buf(),
        error,
    };
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)?;
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::File::open(dir)?.sync_all()?;
        }
        Ok(())
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result.map_err(io)
}

#[cfg(test)]
mod tests;
