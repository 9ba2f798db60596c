// SPDX-License-Identifier: MPL-2.0
// e^x − 1, ln(1 + x) and ln x over slices, four at a time. Making a unit's strips for the strip match
// takes an exponential and a logarithm for each level met in each strip (of the 48 units of a
// place not met for a while, at each frame there), and the C library's, called one value at a
// time, were two fifths of such a frame. These are branch-free, so the compiler vectorises them,
// and as accurate as the strips need: within a few units in the last place of the C library's
// (2 ulp in the tests), where a strip's δ is kept as an f32 and its masses are shares.
// Plain multiplications and additions, no fused ones: the scalar code and its AVX2 copy give
// the same bits.

/// 2^52: an integer below it added to it lands in the low bits of its mantissa.
const TWO_52: f64 = 4_503_599_627_370_496.0;
/// 1.5 · 2^52: `x + SHIFTER − SHIFTER` rounds x to the nearest integer (|x| < 2^51).
const SHIFTER: f64 = 6_755_399_441_055_744.0;

// ln 2 in two parts: the first has its low bits zero, so k·LN2_HI is exact for the exponents
// met (fdlibm's split).
const LN2_HI: f64 = 0.6931471803691238;
const LN2_LO: f64 = 1.9082149292705877e-10;

// fdlibm's ln(1 + f) = f − f²/2 + s·(f²/2 + R(s²)), s = f/(2 + f), for √2/2 ≤ 1 + f < √2.
const LG1: f64 = 0.6666666666666735;
const LG2: f64 = 0.3999999999940942;
const LG3: f64 = 0.2857142874366239;
const LG4: f64 = 0.22222198432149784;
const LG5: f64 = 0.1818357216161805;
const LG6: f64 = 0.15313837699209373;
const LG7: f64 = 0.14798198605116586;

/// The largest x `exp_m1s` takes: e^x − 1 stays far from overflow, and a strip's features
/// (`units::MAX_STEP` · 255 at most) are within it.
pub const MAX_EXP_ARGUMENT: f64 = 700.0;

/// e^x − 1 for each x in place, for 0 ≤ x ≤ `MAX_EXP_ARGUMENT` (what a strip's features are);
/// within 2 ulp of `f64::exp_m1` there.
pub fn exp_m1s(xs: &mut [f64]) {
    dispatch(
        xs,
        exp_m1s_scalar,
        #[cfg(target_arch = "x86_64")]
        exp_m1s_avx2,
    );
}

/// ln(1 + x) for each x in place, for finite x ≥ 0 (what a strip's δ are taken of); within
/// 2 ulp of `f64::ln_1p` there.
pub fn ln_1ps(xs: &mut [f64]) {
    dispatch(
        xs,
        ln_1ps_scalar,
        #[cfg(target_arch = "x86_64")]
        ln_1ps_avx2,
    );
}

/// ln x for each x in place, for finite x > 0 that are not subnormal (ratios of smoothed
/// shares); within 2 ulp of `f64::ln` there.
pub fn lns(xs: &mut [f64]) {
    dispatch(
        xs,
        lns_scalar,
        #[cfg(target_arch = "x86_64")]
        lns_avx2,
    );
}

/// `xs` through the AVX2 copy of a function where the CPU runs it, else through its scalar
/// code.
#[inline(always)]
fn dispatch(
    xs: &mut [f64],
    scalar: fn(&mut [f64]),
    #[cfg(target_arch = "x86_64")] avx2: unsafe fn(&mut [f64]),
) {
    #[cfg(target_arch = "x86_64")]
    if crate::simd::level().avx2() {
        // SAFETY: the CPU runs AVX2 (the dispatch checked it).
        unsafe { avx2(xs) };
        return;
    }
    scalar(xs);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn lns_avx2(xs: &mut [f64]) {
    lns_scalar(xs);
}

#[inline(always)]
fn lns_scalar(xs: &mut [f64]) {
    xs.iter_mut().for_each(|x| *x = ln(*x));
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn exp_m1s_avx2(xs: &mut [f64]) {
    exp_m1s_scalar(xs);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn ln_1ps_avx2(xs: &mut [f64]) {
    ln_1ps_scalar(xs);
}

#[inline(always)]
fn exp_m1s_scalar(xs: &mut [f64]) {
    xs.iter_mut().for_each(|x| *x = exp_m1(*x));
}

#[inline(always)]
fn ln_1ps_scalar(xs: &mut [f64]) {
    xs.iter_mut().for_each(|x| *x = ln_1p(*x));
}

/// e^x − 1 = 2^k·(e^r − 1) + (2^k − 1) with x = k·ln 2 + r, |r| ≤ ln 2 / 2, and e^r − 1 by
/// its series to r¹³ (the next term is below 2·10⁻¹⁶ of it): for k = 0, small x keep their
/// precision, as `exp_m1`'s do.
#[inline(always)]
fn exp_m1(x: f64) -> f64 {
    let x = x.clamp(0.0, MAX_EXP_ARGUMENT);
    let t = x * std::f64::consts::LOG2_E + SHIFTER;
    let k = t - SHIFTER;
    // The low bits of t's mantissa hold k (0 ≤ k ≤ 1010): 2^k is k + 1023 in the exponent.
    let scale = f64::from_bits(
        (t.to_bits()
            .wrapping_sub(SHIFTER.to_bits())
            .wrapping_add(1023))
            << 52,
    );
    let r = (x - k * LN2_HI) - k * LN2_LO;
    let mut p = 1.0 / 6_227_020_800.0;
    for f in [
        479_001_600.0,
        39_916_800.0,
        3_628_800.0,
        362_880.0,
        40_320.0,
        5_040.0,
        720.0,
        120.0,
        24.0,
        6.0,
        2.0,
    ] {
        p = p * r + 1.0 / f;
    }
    // e^r − 1 = r + r²·(1/2 + r/6 + …).
    let em1 = r + r * r * p;
    scale * em1 + (scale - 1.0)
}

/// ln(1 + x) = ln u + c for u = 1 + x rounded, c = (x − (u − 1))/u what the rounding of u
/// lost (a term below u's last place). Below u = 2, 1/u is taken as 1.5 − u/2 (within 13 %):
/// c needs no more, and it saves a division, the slowest step. From u = 2 on, c is below
/// ln u's last place and is left out. ln u by fdlibm's reduction and polynomial.
#[inline(always)]
fn ln_1p(x: f64) -> f64 {
    let u = 1.0 + x;
    let lost = x - (u - 1.0);
    let c = if u < 2.0 { lost * (1.5 - 0.5 * u) } else { 0.0 };
    ln(u) + c
}

/// ln u for u > 0, finite and normal: u = 2^k·(1 + f) with √2/2 ≤ 1 + f < √2.
#[inline(always)]
fn ln(u: f64) -> f64 {
    // Moving the mantissa's range from [1, 2) to [√2/2, √2) by an offset on the bits (musl's).
    const SQRT_HALF_BITS: u64 = 0x3fe6_a09e_667f_3bcd;
    const ONE_BITS: u64 = 0x3ff0_0000_0000_0000;
    let ix = u.to_bits().wrapping_add(ONE_BITS - SQRT_HALF_BITS);
    // The biased exponent as an f64, through the mantissa of 2^52 (no integer conversion,
    // which AVX2 does not have for 64-bit lanes).
    let k = f64::from_bits((ix >> 52) | TWO_52.to_bits()) - TWO_52 - 1023.0;
    let m = f64::from_bits((ix & 0x000f_ffff_ffff_ffff) + SQRT_HALF_BITS);
    let f = m - 1.0;
    let hfsq = 0.5 * f * f;
    let s = f / (2.0 + f);
    let z = s * s;
    let w = z * z;
    let t1 = w * (LG2 + w * (LG4 + w * LG6));
    let t2 = z * (LG1 + w * (LG3 + w * (LG5 + w * LG7)));
    let r = t2 + t1;
    s * (hfsq + r) + k * LN2_LO - hfsq + f + k * LN2_HI
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::simd;

    fn ulps(a: f64, b: f64) -> u64 {
        a.to_bits().abs_diff(b.to_bits())
    }

    /// Values over the ranges taken, densely near 0 where precision is hardest, and at their
    /// ends.
    fn arguments(top: f64) -> Vec<f64> {
        let mut xs = vec![0.0, f64::MIN_POSITIVE, 1e-300, 1e-17, 1e-16, top];
        let mut s = 0x9e37_79b9_7f4a_7c15u64;
        for _ in 0..200_000 {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            let u = (s >> 11) as f64 / (1u64 << 53) as f64;
            // Log-uniform from 1e-12 to `top`, and uniform over [0, 8].
            xs.push(
                (1e-12f64)
                    .ln()
                    .mul_add(1.0 - u, top.ln() * u)
                    .exp()
                    .min(top),
            );
            xs.push(8.0 * u);
        }
        for k in 0..2048 {
            xs.push(k as f64 * 7.0 / 255.0 / 8.0);
        }
        xs
    }

    /// The most ulp `ours` (the scalar code, or its AVX2 copy at that level) is from `library`
    /// over `xs`, at every level the CPU has, and where.
    fn worst_at_each_level(
        xs: &[f64],
        scalar: fn(&mut [f64]),
        #[cfg(target_arch = "x86_64")] avx2: unsafe fn(&mut [f64]),
        library: fn(f64) -> f64,
    ) -> Vec<(simd::Level, u64, f64)> {
        simd::levels()
            .map(|level| {
                let mut got = xs.to_vec();
                match level {
                    // SAFETY: the level is one the CPU runs.
                    #[cfg(target_arch = "x86_64")]
                    simd::Level::Avx2 => unsafe { avx2(&mut got) },
                    _ => scalar(&mut got),
                }
                let (u, x) = xs
                    .iter()
                    .zip(&got)
                    .map(|(&x, &y)| (ulps(y, library(x)), x))
                    .fold((0, 0.0), |w, e| if e.0 > w.0 { e } else { w });
                (level, u, x)
            })
            .collect()
    }

    fn assert_within_2_ulp(worst: &[(simd::Level, u64, f64)]) {
        for &(level, u, x) in worst {
            assert!(u <= 2, "{level:?}: {u} ulp at {x}");
        }
    }

    #[test]
    fn exp_m1s_are_within_2_ulp_of_the_library_s() {
        assert_within_2_ulp(&worst_at_each_level(
            &arguments(MAX_EXP_ARGUMENT),
            exp_m1s_scalar,
            #[cfg(target_arch = "x86_64")]
            exp_m1s_avx2,
            f64::exp_m1,
        ));
    }

    #[test]
    fn ln_1ps_are_within_2_ulp_of_the_library_s() {
        assert_within_2_ulp(&worst_at_each_level(
            &arguments(1e15),
            ln_1ps_scalar,
            #[cfg(target_arch = "x86_64")]
            ln_1ps_avx2,
            f64::ln_1p,
        ));
    }

    #[test]
    fn lns_are_within_2_ulp_of_the_library_s() {
        let mut xs = arguments(1e300);
        xs.retain(|&x| x >= f64::MIN_POSITIVE);
        // Below 1 too: ratios of shares go both ways.
        let below: Vec<f64> = xs
            .iter()
            .map(|&x| 1.0 / x)
            .filter(|x| x.is_normal())
            .collect();
        xs.extend(below);
        assert_within_2_ulp(&worst_at_each_level(
            &xs,
            lns_scalar,
            #[cfg(target_arch = "x86_64")]
            lns_avx2,
            f64::ln,
        ));
    }

    #[test]
    fn the_vector_code_gives_the_scalar_code_s_bits() {
        let xs = arguments(600.0);
        let (mut e, mut l, mut n) = (xs.clone(), xs.clone(), xs.clone());
        exp_m1s(&mut e);
        ln_1ps(&mut l);
        n.retain(|&x| x >= f64::MIN_POSITIVE);
        let mut n0 = n.clone();
        lns(&mut n);
        let (mut e0, mut l0) = (xs.clone(), xs);
        exp_m1s_scalar(&mut e0);
        ln_1ps_scalar(&mut l0);
        lns_scalar(&mut n0);
        assert!(e.iter().zip(&e0).all(|(a, b)| a.to_bits() == b.to_bits()));
        assert!(l.iter().zip(&l0).all(|(a, b)| a.to_bits() == b.to_bits()));
        assert!(n.iter().zip(&n0).all(|(a, b)| a.to_bits() == b.to_bits()));
    }

    #[test]
    fn the_ends_of_the_ranges() {
        let mut e = [0.0, -1.0, MAX_EXP_ARGUMENT];
        exp_m1s(&mut e);
        assert_eq!(e[0], 0.0);
        assert_eq!(e[1], 0.0, "below the range is its start");
        assert!(e[2].is_finite() && ulps(e[2], MAX_EXP_ARGUMENT.exp_m1()) <= 2);
        let mut l = [0.0, 1e-300, f64::MAX];
        ln_1ps(&mut l);
        assert_eq!(l[0], 0.0);
        assert_eq!(l[1], 1e-300);
        assert!(ulps(l[2], f64::MAX.ln_1p()) <= 2);
    }
}
