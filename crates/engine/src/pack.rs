//! Lane-packing tables for AVX2, which has no compress instruction: for each mask of four
//! lanes, the permutation that moves the kept lanes to the front of the vector, in order
//! (`vpermps` / `vpermilps` indices). The pair kernel and the neighbour build pack with them
//! what AVX-512 compresses, and mask the lanes past the end of a row with [`first_lanes`].

/// Lanes of f64 (or of their 32-bit indices) per AVX2 vector.
pub(crate) const W: usize = 4;

/// For each mask of four lanes, the lanes that are set, in order, then zeros: the permutation
/// that packs the kept 32-bit lanes to the front.
pub(crate) const PACK_32: [[u32; W]; 16] = {
    let mut table = [[0; W]; 16];
    let mut mask = 0;
    while mask < 16 {
        let (mut kept, mut lane) = (0, 0);
        while lane < W {
            if mask >> lane & 1 == 1 {
                table[mask][kept] = lane as u32;
                kept += 1;
            }
            lane += 1;
        }
        mask += 1;
    }
    table
};

/// [`PACK_32`] for four 64-bit lanes, as the eight 32-bit halves that move with them.
pub(crate) const PACK_64: [[u32; 2 * W]; 16] = {
    let mut table = [[0; 2 * W]; 16];
    let mut mask = 0;
    while mask < 16 {
        let mut k = 0;
        while k < W {
            table[mask][2 * k] = 2 * PACK_32[mask][k];
            table[mask][2 * k + 1] = 2 * PACK_32[mask][k] + 1;
            k += 1;
        }
        mask += 1;
    }
    table
};

/// The first `count` of four lanes (`count` ≤ 4), as 32-bit and as 64-bit masks.
#[target_feature(enable = "avx2")]
#[inline]
pub(crate) fn first_lanes(count: usize) -> (std::arch::x86_64::__m128i, std::arch::x86_64::__m256d) {
    use std::arch::x86_64::*;
    let m32 = _mm_cmpgt_epi32(_mm_set1_epi32(count as i32), _mm_setr_epi32(0, 1, 2, 3));
    (m32, _mm256_castsi256_pd(_mm256_cvtepi32_epi64(m32)))
}
