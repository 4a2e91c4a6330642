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
