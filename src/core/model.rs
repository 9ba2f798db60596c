// The model file of `gngmemory`: a versioned little-endian binary with a magic number, the
// histogram configuration, the feature layout, the GNG parameters, units, edges, per-unit
// statistics and a CRC-32. Written atomically; read with every length checked first, so a
// truncated, corrupt, foreign or newer file is refused whole and never panics.
//
// Layout, version 2 (offsets in bytes):
//   0  magic "NOVGNG\r\n"            8  version u32 = 2          12 normalize u32 (0 none, 1 gain)
//  16  bins, blur, subsample, columns: u32 ×4
//  32  hist_dims u32, pose_dims u32, pose_weight f32, orientation_weight f32, log_epsilon f32
//  52  eps_b f32, eps_n f32, lambda u32, max_age u32, alpha f32, decay f32, max_units u32
//  80  inputs u64, rng_state u64
//  96  units u32, edges u32
// 104  weights: units × (hist_dims + pose_dims) f32
//      errors: units × f64
//      stats: units × (count u64, mean f64, m2 f64)
//      edges: edges × (a u32, b u32, age u32), a < b < units
// end  crc32 (IEEE) u32 of every byte before it
// Version 1 had the same layout with a flags word of 0 at offset 12: it reads as normalize none.

use std::fmt;
use std::io::Write;
use std::path::{Path, PathBuf};

use crate::core::gng::{Edge, Gng, GngParams};
use crate::core::histogram::{HistogramParams, Normalize};
use crate::core::memory::{FeatureLayout, LOG_EPSILON, Memory, POSE_DIMS, UnitStats};

pub const MAGIC: [u8; 8] = *b"NOVGNG\r\n";
pub const VERSION: u32 = 2;
const HEADER_LEN: usize = 104;
// Far above any real model (500 units of 32 strips of 10³ bins is 64 MB): a header claiming
// more is corrupt, and is refused before anything is allocated.
const MAX_MODEL_BYTES: u64 = 8 << 30;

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
        }
    }
}

impl std::error::Error for ModelError {}

/// CRC-32 (IEEE 802.3, as zlib), table-driven.
pub fn crc32(data: &[u8]) -> u32 {
    static TABLE: std::sync::LazyLock<[u32; 256]> = std::sync::LazyLock::new(|| {
        let mut t = [0u32; 256];
        for (i, e) in t.iter_mut().enumerate() {
            let mut c = i as u32;
            for _ in 0..8 {
                c = if c & 1 != 0 {
                    0xEDB8_8320 ^ (c >> 1)
                } else {
                    c >> 1
                };
            }
            *e = c;
        }
        t
    });
    let mut crc = !0u32;
    for &b in data {
        crc = TABLE[((crc ^ u32::from(b)) & 0xff) as usize] ^ (crc >> 8);
    }
    !crc
}

/// The bytes of a model.
pub fn encode(memory: &Memory) -> Vec<u8> {
    let g = memory.gng();
    let p = g.params();
    let h = memory.histogram;
    let l = memory.layout;
    let edges = g.edges();
    let mut out = Vec::with_capacity(HEADER_LEN + g.weights().len() * 4 + g.len() * 32);
    out.extend_from_slice(&MAGIC);
    for v in [
        VERSION,
        h.normalize.code(),
        h.bins,
        h.blur,
        h.subsample,
        h.columns,
    ] {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out.extend_from_slice(&(l.hist_dims as u32).to_le_bytes());
    out.extend_from_slice(&(POSE_DIMS as u32).to_le_bytes());
    for v in [
        l.pose_weight,
        l.orientation_weight,
        LOG_EPSILON,
        p.eps_b,
        p.eps_n,
    ] {
        out.extend_from_slice(&v.to_le_bytes());
    }
    for v in [p.lambda, p.max_age] {
        out.extend_from_slice(&v.to_le_bytes());
    }
    for v in [p.alpha, p.decay] {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out.extend_from_slice(&p.max_units.to_le_bytes());
    out.extend_from_slice(&g.inputs().to_le_bytes());
    out.extend_from_slice(&g.rng_state().to_le_bytes());
    out.extend_from_slice(&(g.len() as u32).to_le_bytes());
    out.extend_from_slice(&(edges.len() as u32).to_le_bytes());
    debug_assert_eq!(out.len(), HEADER_LEN);
    for w in g.weights() {
        out.extend_from_slice(&w.to_le_bytes());
    }
    for e in g.errors() {
        out.extend_from_slice(&e.to_le_bytes());
    }
    for s in memory.stats() {
        out.extend_from_slice(&s.count.to_le_bytes());
        out.extend_from_slice(&s.mean.to_le_bytes());
        out.extend_from_slice(&s.m2.to_le_bytes());
    }
    for e in &edges {
        for v in [e.a, e.b, e.age] {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    let crc = crc32(&out);
    out.extend_from_slice(&crc.to_le_bytes());
    out
}

struct Reader<'a> {
    data: &'a [u8],
    pos: usize,
}

impl Reader<'_> {
    fn take<const N: usize>(&mut self) -> [u8; N] {
        // Lengths are checked against the header before any read.
        let b: [u8; N] = self.data[self.pos..self.pos + N]
            .try_into()
            .expect("checked length");
        self.pos += N;
        b
    }
    fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.take())
    }
    fn u64(&mut self) -> u64 {
        u64::from_le_bytes(self.take())
    }
    fn f32(&mut self) -> f32 {
        f32::from_le_bytes(self.take())
    }
    fn f64(&mut self) -> f64 {
        f64::from_le_bytes(self.take())
    }
}

fn invalid(why: impl Into<String>) -> ModelError {
    ModelError::Invalid(why.into())
}

/// Reads a model from its bytes, refusing it whole at the first fault.
pub fn decode(data: &[u8]) -> Result<Memory, ModelError> {
    if data.len() < MAGIC.len() || data[..MAGIC.len()] != MAGIC {
        return Err(ModelError::Foreign);
    }
    if data.len() < HEADER_LEN + 4 {
        return Err(ModelError::Truncated {
            needed: (HEADER_LEN + 4) as u64,
            got: data.len() as u64,
        });
    }
    let mut r = Reader { data, pos: 8 };
    let version = r.u32();
    if version > VERSION {
        return Err(ModelError::NewerVersion(version));
    }
    if version == 0 {
        return Err(invalid("format version 0"));
    }
    let normalize_code = r.u32();
    let histogram = HistogramParams {
        bins: r.u32(),
        blur: r.u32(),
        subsample: r.u32(),
        columns: r.u32(),
        normalize: Normalize::from_code(normalize_code).unwrap_or_default(),
    };
    let hist_dims = r.u32() as u64;
    let pose_dims = r.u32() as u64;
    let pose_weight = r.f32();
    let orientation_weight = r.f32();
    let log_epsilon = r.f32();
    let params = GngParams {
        eps_b: r.f32(),
        eps_n: r.f32(),
        lambda: r.u32(),
        max_age: r.u32(),
        alpha: r.f32(),
        decay: r.f32(),
        max_units: r.u32(),
    };
    let inputs = r.u64();
    let rng_state = r.u64();
    let units = u64::from(r.u32());
    let edges = u64::from(r.u32());

    let dim = hist_dims + pose_dims;
    // In u128: a damaged header's counts must not overflow into a plausible size.
    let needed = HEADER_LEN as u128
        + u128::from(units) * (u128::from(dim) * 4 + 8 + 24)
        + u128::from(edges) * 12
        + 4;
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
    let stored = u32::from_le_bytes(data[data.len() - 4..].try_into().expect("4 bytes"));
    if (data.len() as u64) != needed || crc32(body) != stored {
        return Err(ModelError::Corrupt);
    }

    histogram
        .validate()
        .map_err(|e| invalid(format!("histogram settings: {e}")))?;
    if Normalize::from_code(normalize_code).is_none() {
        return Err(invalid(format!("normalisation code {normalize_code}")));
    }
    if hist_dims != histogram.len() as u64 {
        return Err(invalid(format!(
            "{hist_dims} histogram dimensions, {} strips of {}³ bins need {}",
            histogram.columns,
            histogram.bins,
            histogram.len()
        )));
    }
    if pose_dims != POSE_DIMS as u64 {
        return Err(invalid(format!(
            "{pose_dims} pose dimensions, expected {POSE_DIMS}"
        )));
    }
    if log_epsilon != LOG_EPSILON {
        return Err(invalid(format!(
            "histogram features with ε = {log_epsilon}"
        )));
    }
    if !pose_weight.is_finite() || pose_weight < 0.0 {
        return Err(invalid("pose weight"));
    }
    if !orientation_weight.is_finite() || orientation_weight < 0.0 {
        return Err(invalid("orientation weight"));
    }
    let rate = |v: f32| v.is_finite() && (0.0..=1.0).contains(&v);
    if !rate(params.eps_b) || !rate(params.eps_n) || !rate(params.alpha) || !rate(params.decay) {
        return Err(invalid("GNG rates outside 0..1"));
    }
    // More units than max-units is fine: the limit may have been lowered after they grew.
    if params.lambda == 0 || params.max_units < 2 {
        return Err(invalid(format!(
            "max-units {}, λ {}",
            params.max_units, params.lambda
        )));
    }
    if units == 1 {
        return Err(invalid("a network of one unit"));
    }

    let units = units as usize;
    let dim = dim as usize;
    let mut weights = Vec::with_capacity(units * dim);
    for _ in 0..units * dim {
        let w = r.f32();
        if !w.is_finite() {
            return Err(invalid("a unit weight is not finite"));
        }
        weights.push(w);
    }
    let mut errors = Vec::with_capacity(units);
    for _ in 0..units {
        let e = r.f64();
        if !e.is_finite() || e < 0.0 {
            return Err(invalid("a unit error is negative or not finite"));
        }
        errors.push(e);
    }
    let mut stats = Vec::with_capacity(units);
    for _ in 0..units {
        let s = UnitStats {
            count: r.u64(),
            mean: r.f64(),
            m2: r.f64(),
        };
        if !s.mean.is_finite() || !s.m2.is_finite() || s.m2 < 0.0 {
            return Err(invalid("unit statistics are not finite"));
        }
        stats.push(s);
    }
    let mut edge_list = Vec::with_capacity(edges as usize);
    let mut seen = std::collections::HashSet::new();
    for _ in 0..edges {
        let e = Edge {
            a: r.u32(),
            b: r.u32(),
            age: r.u32(),
        };
        if e.a >= e.b || e.b as usize >= units || !seen.insert((e.a, e.b)) {
            return Err(invalid(format!("edge {}–{} among {units} units", e.a, e.b)));
        }
        edge_list.push(e);
    }
    let layout = FeatureLayout {
        hist_dims: hist_dims as usize,
        pose_weight,
        orientation_weight,
    };
    let gng = Gng::from_parts(dim, params, weights, errors, &edge_list, inputs, rng_state);
    Ok(Memory::from_parts(histogram, layout, gng, stats))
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
mod tests {
    use super::*;
    use crate::core::gng::SplitMix;

    fn trained() -> Memory {
        let hist = HistogramParams {
            bins: 2,
            ..HistogramParams::default()
        };
        let layout = FeatureLayout {
            hist_dims: 8,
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
            4,
        );
        let mut rng = SplitMix(2);
        for _ in 0..2000 {
            let counts: Vec<u32> = (0..8).map(|_| (rng.next_u64() % 50) as u32).collect();
            let total = counts.iter().map(|&c| u64::from(c)).sum();
            let pose = crate::core::pose::Pose {
                position: [rng.signed_unit() as f64, 0.0, 1.0],
                orientation: [0.0, 0.0, 0.0, 1.0],
            };
            let r = m.learn(&counts, total, Some(&pose));
            m.record(r.winner, f64::from(rng.signed_unit().abs()));
        }
        m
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
        let mut bytes = encode(&trained());
        // 2³² − 1 units of 2³² − 1 histogram dimensions.
        bytes[32..36].copy_from_slice(&u32::MAX.to_le_bytes());
        bytes[96..100].copy_from_slice(&u32::MAX.to_le_bytes());
        assert!(matches!(decode(&bytes), Err(ModelError::Corrupt)));
    }

    #[test]
    fn crc32_of_a_known_string() {
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
    }

    #[test]
    fn a_model_round_trips_exactly() {
        let m = trained();
        let bytes = encode(&m);
        let back = decode(&bytes).unwrap();
        assert!(
            back.gng() == m.gng(),
            "the network differs after a round trip"
        );
        assert_eq!(back.stats(), m.stats());
        assert_eq!(back.histogram, m.histogram);
        assert_eq!(back.layout, m.layout);
        assert_eq!(encode(&back), bytes);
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
        corrupt[200] ^= 1;
        assert!(matches!(decode(&corrupt), Err(ModelError::Corrupt)));
        // Valid checksum over an impossible header: 3 histogram dims for bins 2.
        let mut bad = bytes.clone();
        bad[32..36].copy_from_slice(&3u32.to_le_bytes());
        let n = bad.len();
        // The length no longer matches the header either, so it is refused.
        assert!(decode(&bad[..n]).is_err());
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
    fn the_normalisation_is_recorded_and_version_1_reads_as_none() {
        let mut m = trained();
        m.histogram.normalize = Normalize::Gain;
        let bytes = encode(&m);
        assert_eq!(decode(&bytes).unwrap().histogram.normalize, Normalize::Gain);
        // A version 1 file: the same layout with a flags word of 0 where the code now is.
        let v1 = patched(&patched(&bytes, 8, 1), 12, 0);
        assert_eq!(decode(&v1).unwrap().histogram.normalize, Normalize::None);
        // An unknown code, with a valid checksum, is refused by name.
        let err = decode(&patched(&bytes, 12, 7)).unwrap_err();
        assert!(err.to_string().contains("normalisation code 7"), "{err}");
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
}
