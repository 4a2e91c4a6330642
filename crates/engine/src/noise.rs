//! The random numbers of the DPD thermostat: a pure function of (seed, step, pair).
//!
//! θ_ij comes from the counter-based generator Philox4x32-10 (Salmon et al., SC'11, as
//! used by HOOMD-blue), with the counter holding (lower tag, higher tag, step) and the key
//! holding the seed. The same pair at the same step always gets the same number, whichever
//! thread evaluates it and whichever of i, j comes first, which makes runs bit-identical for
//! any number of threads.

use rand_philox::philox4x32_10;

/// √3: scales a uniform number on (−1, 1) to unit variance.
const SQRT3: f64 = 1.732_050_807_568_877_2;

/// A zero-mean, unit-variance uniform random number for the pair of tags (a, b) at `step`.
/// Symmetric: `pair_noise(s, n, a, b) == pair_noise(s, n, b, a)`.
#[inline(always)]
pub fn pair_noise(seed: u64, step: u64, a: u32, b: u32) -> f64 {
    let (lo, hi) = if a < b { (a, b) } else { (b, a) };
    let w = philox4x32_10([lo, hi, step as u32, (step >> 32) as u32], [seed as u32, (seed >> 32) as u32]);
    // u uniform on (0, 1) excluding both ends: (w + 0.5) / 2^32.
    let u = (w[0] as f64 + 0.5) * (1.0 / 4_294_967_296.0);
    SQRT3 * (2.0 * u - 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Random123's published known-answer vectors for Philox4x32-10.
    #[test]
    fn philox_known_answers() {
        assert_eq!(philox4x32_10([0; 4], [0; 2]), [0x6627e8d5, 0xe169c58d, 0xbc57ac4c, 0x9b00dbd8]);
        assert_eq!(philox4x32_10([u32::MAX; 4], [u32::MAX; 2]), [0x408f276d, 0x41c83b0e, 0xa20bc7c6, 0x6d5451fd]);
        assert_eq!(
            philox4x32_10([0x243f6a88, 0x85a308d3, 0x13198a2e, 0x03707344], [0xa4093822, 0x299f31d0]),
            [0xd16cfe09, 0x94fdcceb, 0x5001e420, 0x24126ea1]
        );
    }

    #[test]
    fn symmetric_in_the_pair() {
        for (a, b) in [(0, 1), (17, 3), (1_000_000, 999_999)] {
            assert_eq!(pair_noise(42, 7, a, b), pair_noise(42, 7, b, a));
        }
    }

    /// Mean 0 and variance 1 within 5 standard errors over 10^6 draws, and no correlation
    /// between consecutive steps of one pair or neighbouring pairs at one step.
    #[test]
    fn moments_and_correlations() {
        let n = 1_000_000u64;
        let (mut s1, mut s2, mut c_step, mut c_pair) = (0.0, 0.0, 0.0, 0.0);
        for k in 0..n {
            let a = (k % 1000) as u32;
            let b = 1000 + (k / 1000) as u32;
            let x = pair_noise(9, k % 97, a, b);
            s1 += x;
            s2 += x * x;
            c_step += x * pair_noise(9, k % 97 + 1, a, b);
            c_pair += x * pair_noise(9, k % 97, a, b + 1);
        }
        let nf = n as f64;
        let mean = s1 / nf;
        let var = s2 / nf - mean * mean;
        // Uniform with unit variance: Var(x²) = E[x⁴] − 1 = 9/5 − 1 = 0.8.
        assert!(mean.abs() < 5.0 / nf.sqrt(), "mean {mean}");
        assert!((var - 1.0).abs() < 5.0 * (0.8f64 / nf).sqrt(), "variance {var}");
        assert!((c_step / nf).abs() < 5.0 / nf.sqrt(), "step correlation {}", c_step / nf);
        assert!((c_pair / nf).abs() < 5.0 / nf.sqrt(), "pair correlation {}", c_pair / nf);
    }
}

/// Number of pairs whose noise [`pair_noise_lanes`] computes at once.
pub const LANES: usize = 8;

/// [`pair_noise`] for `LANES` pairs at once, `lo[l] < hi[l]` being the tags of pair `l`:
/// Philox4x32-10 written lane-wise so that the compiler can keep the lanes in SIMD registers.
/// Bit-identical to `LANES` calls of [`pair_noise`] (a test checks it).
#[inline(always)]
pub fn pair_noise_lanes(seed: u64, step: u64, lo: &[u32; LANES], hi: &[u32; LANES], out: &mut [f64; LANES]) {
    const M0: u32 = 0xD251_1F53;
    const M1: u32 = 0xCD9E_8D57;
    const W0: u32 = 0x9E37_79B9;
    const W1: u32 = 0xBB67_AE85;
    let mut key = [seed as u32, (seed >> 32) as u32];
    let (mut x0, mut x1) = (*lo, *hi);
    let mut x2 = [step as u32; LANES];
    let mut x3 = [(step >> 32) as u32; LANES];
    for round in 0..10 {
        if round > 0 {
            key[0] = key[0].wrapping_add(W0);
            key[1] = key[1].wrapping_add(W1);
        }
        let mut n = [[0u32; LANES]; 4];
        for l in 0..LANES {
            let p0 = u64::from(x0[l]) * u64::from(M0);
            let p1 = u64::from(x2[l]) * u64::from(M1);
            n[0][l] = (p1 >> 32) as u32 ^ x1[l] ^ key[0];
            n[1][l] = x2[l].wrapping_mul(M1);
            n[2][l] = (p0 >> 32) as u32 ^ x3[l] ^ key[1];
            n[3][l] = x0[l].wrapping_mul(M0);
        }
        [x0, x1, x2, x3] = n;
    }
    for l in 0..LANES {
        let u = (x0[l] as f64 + 0.5) * (1.0 / 4_294_967_296.0);
        out[l] = SQRT3 * (2.0 * u - 1.0);
    }
}

#[cfg(test)]
mod lane_tests {
    use super::*;

    #[test]
    fn lanes_match_scalar() {
        for step in [0u64, 1, 77, u32::MAX as u64 + 5] {
            let lo: [u32; LANES] = std::array::from_fn(|l| (l * 7919) as u32);
            let hi: [u32; LANES] = std::array::from_fn(|l| (l * 7919 + 13 + l * l) as u32 + 1);
            let mut out = [0.0; LANES];
            pair_noise_lanes(0xDEAD_BEEF_1234, step, &lo, &hi, &mut out);
            for l in 0..LANES {
                assert_eq!(out[l].to_bits(), pair_noise(0xDEAD_BEEF_1234, step, lo[l], hi[l]).to_bits());
            }
        }
    }
}

/// [`pair_noise_lanes`] written with AVX2 intrinsics, four lanes at a time
/// ([`pair_noise_x4`]). Bit-identical to the portable version (a test checks it).
///
/// # Safety
/// The CPU must support AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
pub unsafe fn pair_noise_lanes_avx2(
    seed: u64,
    step: u64,
    lo: &[u32; LANES],
    hi: &[u32; LANES],
    out: &mut [f64; LANES],
) {
    use std::arch::x86_64::*;
    for half in 0..LANES / 4 {
        // SAFETY: all three arrays hold LANES = 8 words; the loads and the store touch words
        // 4·half .. 4·half + 3.
        unsafe {
            let lo = _mm_loadu_si128(lo.as_ptr().add(4 * half).cast());
            let hi = _mm_loadu_si128(hi.as_ptr().add(4 * half).cast());
            _mm256_storeu_pd(out.as_mut_ptr().add(4 * half), pair_noise_x4(seed, step, lo, hi));
        }
    }
}

/// [`pair_noise`] of four pairs in AVX2 lanes, the pairs' tags `lo < hi` in 32-bit lanes: each
/// Philox round is two 32 × 32 → 64-bit multiplies. Bit-identical to [`pair_noise`] (a test
/// checks it).
///
/// # Safety
/// Called from code not compiled for AVX2, the CPU must support it.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
pub fn pair_noise_x4(
    seed: u64,
    step: u64,
    lo: std::arch::x86_64::__m128i,
    hi: std::arch::x86_64::__m128i,
) -> std::arch::x86_64::__m256d {
    use std::arch::x86_64::*;
    const M0: i64 = 0xD251_1F53;
    const M1: i64 = 0xCD9E_8D57;
    const W0: u32 = 0x9E37_79B9;
    const W1: u32 = 0xBB67_AE85;
    let (m0, m1) = (_mm256_set1_epi64x(M0), _mm256_set1_epi64x(M1));
    let low = _mm256_set1_epi64x(0xFFFF_FFFF);
    let magic = _mm256_set1_epi64x(0x4330_0000_0000_0000);
    let two52 = _mm256_set1_pd(4_503_599_627_370_496.0);
    let (mut x0, mut x1) = (_mm256_cvtepu32_epi64(lo), _mm256_cvtepu32_epi64(hi));
    let mut x2 = _mm256_set1_epi64x(step as u32 as i64);
    let mut x3 = _mm256_set1_epi64x((step >> 32) as u32 as i64);
    let mut key = [seed as u32, (seed >> 32) as u32];
    for round in 0..10 {
        if round > 0 {
            key[0] = key[0].wrapping_add(W0);
            key[1] = key[1].wrapping_add(W1);
        }
        let p0 = _mm256_mul_epu32(x0, m0);
        let p1 = _mm256_mul_epu32(x2, m1);
        let n0 = _mm256_xor_si256(_mm256_xor_si256(_mm256_srli_epi64(p1, 32), x1), _mm256_set1_epi64x(key[0] as i64));
        let n2 = _mm256_xor_si256(_mm256_xor_si256(_mm256_srli_epi64(p0, 32), x3), _mm256_set1_epi64x(key[1] as i64));
        x1 = _mm256_and_si256(p1, low);
        x3 = _mm256_and_si256(p0, low);
        x0 = n0;
        x2 = n2;
    }
    // w as f64, exactly: put w in the mantissa of 2^52 and subtract 2^52.
    let w = _mm256_sub_pd(_mm256_castsi256_pd(_mm256_or_si256(x0, magic)), two52);
    let u = _mm256_mul_pd(_mm256_add_pd(w, _mm256_set1_pd(0.5)), _mm256_set1_pd(1.0 / 4_294_967_296.0));
    _mm256_mul_pd(_mm256_set1_pd(SQRT3), _mm256_sub_pd(_mm256_mul_pd(_mm256_set1_pd(2.0), u), _mm256_set1_pd(1.0)))
}

#[cfg(all(test, target_arch = "x86_64"))]
mod avx2_tests {
    use super::*;

    #[test]
    fn avx2_lanes_match_scalar() {
        if crate::cpu::detected() < crate::cpu::Simd::Avx2 {
            return;
        }
        for step in [0u64, 3, 1 << 33, u64::MAX - 1] {
            for seed in [0u64, 42, u64::MAX] {
                // Callers pass lo < hi (the lower tag first).
                let a: [u32; LANES] = std::array::from_fn(|l| (l as u32).wrapping_mul(2_654_435_761));
                let b: [u32; LANES] = std::array::from_fn(|l| (l as u32 + 1).wrapping_mul(40_503) | 1 << 31);
                let lo: [u32; LANES] = std::array::from_fn(|l| a[l].min(b[l]));
                let hi: [u32; LANES] = std::array::from_fn(|l| a[l].max(b[l]));
                let mut out = [0.0; LANES];
                // SAFETY: AVX2 was detected above.
                unsafe { pair_noise_lanes_avx2(seed, step, &lo, &hi, &mut out) };
                for l in 0..LANES {
                    assert_eq!(out[l].to_bits(), pair_noise(seed, step, lo[l], hi[l]).to_bits(), "lane {l}");
                }
            }
        }
    }
}

/// [`pair_noise`] of eight pairs in AVX-512 lanes, `lo[l] < hi[l]` being the tags of pair `l`.
/// Each Philox round is two 32 × 32 → 64-bit multiplies and two three-way XORs on 64-bit lanes
/// whose upper halves may hold junk (the multiplies read only the lower halves). Bit-identical
/// to [`pair_noise`] (a test checks it).
///
/// # Safety
/// Called from code not compiled for AVX-512 F and DQ, the CPU must support them.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512dq")]
#[inline]
pub fn pair_noise_x8(
    seed: u64,
    step: u64,
    lo: std::arch::x86_64::__m256i,
    hi: std::arch::x86_64::__m256i,
) -> std::arch::x86_64::__m512d {
    use std::arch::x86_64::*;
    const M0: i64 = 0xD251_1F53;
    const M1: i64 = 0xCD9E_8D57;
    const W0: u32 = 0x9E37_79B9;
    const W1: u32 = 0xBB67_AE85;
    let (m0, m1) = (_mm512_set1_epi64(M0), _mm512_set1_epi64(M1));
    let (mut x0, mut x1) = (_mm512_cvtepu32_epi64(lo), _mm512_cvtepu32_epi64(hi));
    let mut x2 = _mm512_set1_epi64(step as u32 as i64);
    let mut x3 = _mm512_set1_epi64((step >> 32) as u32 as i64);
    let mut key = [seed as u32, (seed >> 32) as u32];
    for round in 0..10 {
        if round > 0 {
            key[0] = key[0].wrapping_add(W0);
            key[1] = key[1].wrapping_add(W1);
        }
        let p0 = _mm512_mul_epu32(x0, m0);
        let p1 = _mm512_mul_epu32(x2, m1);
        // 0x96: a ^ b ^ c.
        let n0 = _mm512_ternarylogic_epi64::<0x96>(_mm512_srli_epi64::<32>(p1), x1, _mm512_set1_epi64(key[0] as i64));
        let n2 = _mm512_ternarylogic_epi64::<0x96>(_mm512_srli_epi64::<32>(p0), x3, _mm512_set1_epi64(key[1] as i64));
        x1 = p1;
        x3 = p0;
        x0 = n0;
        x2 = n2;
    }
    // The lower 32 bits of x0 as f64 (exact), then u on (0, 1) and the unit-variance number.
    let w = _mm512_cvtepu32_pd(_mm512_cvtepi64_epi32(x0));
    let u = _mm512_mul_pd(_mm512_add_pd(w, _mm512_set1_pd(0.5)), _mm512_set1_pd(1.0 / 4_294_967_296.0));
    _mm512_mul_pd(_mm512_set1_pd(SQRT3), _mm512_sub_pd(_mm512_mul_pd(_mm512_set1_pd(2.0), u), _mm512_set1_pd(1.0)))
}

#[cfg(all(test, target_arch = "x86_64"))]
mod avx512_tests {
    use super::*;

    #[test]
    fn avx512_lanes_match_scalar() {
        if crate::cpu::detected() < crate::cpu::Simd::Avx512 {
            return;
        }
        for step in [0u64, 3, 1 << 33, u64::MAX - 1] {
            for seed in [0u64, 42, u64::MAX] {
                let a: [u32; 8] = std::array::from_fn(|l| (l as u32).wrapping_mul(2_654_435_761));
                let b: [u32; 8] = std::array::from_fn(|l| (l as u32 + 1).wrapping_mul(40_503) | 1 << 31);
                let lo: [u32; 8] = std::array::from_fn(|l| a[l].min(b[l]));
                let hi: [u32; 8] = std::array::from_fn(|l| a[l].max(b[l]));
                let mut out = [0.0; 8];
                // SAFETY: AVX-512 F and DQ were detected above; the loads and the store touch
                // the eight elements of the arrays.
                unsafe {
                    use std::arch::x86_64::*;
                    let v = pair_noise_x8(
                        seed,
                        step,
                        _mm256_loadu_si256(lo.as_ptr().cast()),
                        _mm256_loadu_si256(hi.as_ptr().cast()),
                    );
                    _mm512_storeu_pd(out.as_mut_ptr(), v);
                }
                for l in 0..8 {
                    assert_eq!(out[l].to_bits(), pair_noise(seed, step, lo[l], hi[l]).to_bits(), "lane {l}");
                }
            }
        }
    }
}
