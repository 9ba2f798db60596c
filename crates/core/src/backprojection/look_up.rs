// SPDX-License-Identifier: MPL-2.0
// The mask's per-pixel step: each pixel's flag looked up by its bin in its cell's table. By
// scalar code it took about nine instructions a pixel (a load of the bin, the masking, the
// table's load, the store and the loop's own), most of what the mask cost on a frame
// back-projected whole (`changeoverlay always=true`); AVX2's gather looks up eight at once.

use crate::simd::Level;

/// Bytes a table must hold past its last entry: the gather reads four bytes at an entry.
pub const TABLE_PAD: usize = 3;

/// `out[i] = table[base + (bins[i] & mask)]` for every pixel of `bins` (as many as `out`
/// holds), at `level`.
///
/// # Panics
/// When `table` is shorter than `base + mask + 1 + TABLE_PAD`, or `out` than `bins`.
pub fn look_up(level: Level, table: &[u8], base: usize, mask: u16, bins: &[u16], out: &mut [u8]) {
    assert!(
        table.len() >= base + usize::from(mask) + 1 + TABLE_PAD,
        "a table of {} bytes for entries to {} and the gather's pad",
        table.len(),
        base + usize::from(mask)
    );
    assert!(out.len() >= bins.len(), "an output for every bin");
    #[allow(unused_mut)]
    let mut done = 0;
    #[cfg(target_arch = "x86_64")]
    if level.avx2() && i32::try_from(base + usize::from(mask)).is_ok() {
        // SAFETY: `avx2` is set only when the CPU has AVX2; the bounds are checked above.
        done = unsafe { look_up_avx2(table, base, mask, bins, out) };
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = level;
    look_up_scalar(&table[base..], mask, &bins[done..], &mut out[done..]);
}

/// The definition: one pixel at a time.
fn look_up_scalar(table: &[u8], mask: u16, bins: &[u16], out: &mut [u8]) {
    for (&bin, o) in bins.iter().zip(out) {
        *o = table[usize::from(bin & mask)];
    }
}

/// `look_up` of eight pixels at a time; returns how many it wrote. The caller has checked
/// that `table` holds `base + mask + 1 + TABLE_PAD` bytes, that `base + mask` fits in an
/// `i32` and that `out` is at least as long as `bins`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn look_up_avx2(table: &[u8], base: usize, mask: u16, bins: &[u16], out: &mut [u8]) -> usize {
    use std::arch::x86_64::*;
    let n = bins.len() / 8 * 8;
    let masks = _mm256_set1_epi32(i32::from(mask));
    let bases = _mm256_set1_epi32(base as i32);
    let low_byte = _mm256_set1_epi32(0xFF);
    for (bins, out) in bins[..n].chunks_exact(8).zip(out.chunks_exact_mut(8)) {
        // SAFETY: `bins` holds 8 u16 (16 bytes), read unaligned. Each index is at most
        // base + mask, and the table holds the 4 bytes read at each (its pad).
        let looked_up = unsafe {
            let b = _mm_loadu_si128(bins.as_ptr().cast());
            let at = _mm256_add_epi32(_mm256_and_si256(_mm256_cvtepu16_epi32(b), masks), bases);
            _mm256_i32gather_epi32::<1>(table.as_ptr().cast(), at)
        };
        // The low byte of each of the eight 32-bit lanes, packed: within each 128-bit half
        // the packs leave its four bytes first.
        let g = _mm256_and_si256(looked_up, low_byte);
        let g = _mm256_packus_epi32(g, g);
        let g = _mm256_packus_epi16(g, g);
        let low = _mm_cvtsi128_si32(_mm256_castsi256_si128(g)) as u32;
        let high = _mm_cvtsi128_si32(_mm256_extracti128_si256::<1>(g)) as u32;
        out.copy_from_slice(&(u64::from(low) | u64::from(high) << 32).to_le_bytes());
    }
    n
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_level_looks_up_what_the_scalar_definition_does() {
        // Tables of several cells, bins masked to a cell's span (bins past it as well), rows
        // of every length up to a few vectors: at each level the CPU has, against scalar.
        let mut state = 0x853c_49e6_748f_ea9bu64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        let span = 1024usize;
        let table: Vec<u8> = (0..3 * span + TABLE_PAD).map(|_| next() as u8).collect();
        for len in 0..40 {
            let bins: Vec<u16> = (0..len).map(|_| next() as u16).collect();
            for cell in 0..3 {
                let want: Vec<u8> = bins
                    .iter()
                    .map(|&b| table[cell * span + usize::from(b) % span])
                    .collect();
                for level in crate::simd::levels() {
                    let mut out = vec![0u8; len];
                    look_up(
                        level,
                        &table,
                        cell * span,
                        (span - 1) as u16,
                        &bins,
                        &mut out,
                    );
                    assert_eq!(out, want, "{level:?}, {len} bins, cell {cell}");
                }
            }
        }
    }

    #[test]
    #[should_panic(expected = "the gather's pad")]
    fn a_table_without_its_pad_is_refused() {
        let table = [0u8; 16];
        look_up(crate::simd::level(), &table, 0, 15, &[1, 2], &mut [0, 0]);
    }
}
