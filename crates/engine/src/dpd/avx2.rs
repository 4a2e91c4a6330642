//! The DPD pair kernel in AVX2 lanes: four candidates or pairs per instruction.
//!
//! The batches and passes of the AVX-512 kernel at half its width, for CPUs without AVX-512
//! (AMD before Zen 4, Intel client cores): (1) the partners' positions loaded row by row and
//! transposed into lanes ([`load_rows`]: cheaper than three gathers on these CPUs), the minimum
//! image in lanes and the pairs within the cutoff packed to the front of the vector by a
//! permutation looked up from the lane mask (AVX2 has no compress), (2) one pass that loads
//! velocities, types and tags the same way, draws the noise ([`pair_noise_x4`]) and evaluates
//! the force vectors, and (3) the portable kernel's [`scatter`] in list order. Every
//! floating-point operation is the portable one, in the same order and without fused
//! multiply-adds, so the forces are the same to the last bit (a test checks it).

use super::{BATCH, DpdForce, LaneScratch, LaneTally, PairInputs, PairTally, SharedForces, scatter};
use crate::neighbour::{NeighbourList, Slab};
use crate::noise::{LANES, pair_noise_x4};
use crate::pack::{PACK_32, PACK_64, first_lanes};
use std::arch::x86_64::*;

/// Lanes per vector.
const W: usize = crate::pack::W;

/// `rows[j]` for the four indices `j`, as their x, y and z lanes: four masked loads (the
/// fourth f64 of each row is never read) and a transpose, which costs less than three gathers
/// on the CPUs that take this path.
///
/// # Safety
/// Every index must be below `rows`' length.
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn load_rows(rows: *const [f64; 3], j: [u32; 4]) -> [__m256d; 3] {
    let first3 = _mm256_setr_epi64x(-1, -1, -1, 0);
    // SAFETY: each load reads the three f64 of one row below the length (the caller's
    // promise); the fourth lane is masked off.
    let [r0, r1, r2, r3] = j.map(|j| unsafe { _mm256_maskload_pd(rows.add(j as usize).cast(), first3) });
    // (x0 x1 z0 z1), (y0 y1 · ·), (x2 x3 z2 z3), (y2 y3 · ·)
    let (t0, t1) = (_mm256_unpacklo_pd(r0, r1), _mm256_unpackhi_pd(r0, r1));
    let (t2, t3) = (_mm256_unpacklo_pd(r2, r3), _mm256_unpackhi_pd(r2, r3));
    [
        _mm256_permute2f128_pd::<0x20>(t0, t2),
        _mm256_permute2f128_pd::<0x20>(t1, t3),
        _mm256_permute2f128_pd::<0x31>(t0, t2),
    ]
}

/// The forces of one slab's pairs (see [`DpdForce::compute`]); `kinds` are the particle types
/// widened to 32 bits (for gathers). Without `thermo` (every γ zero) only the conservative force
/// is evaluated: no velocity, tag or noise is read.
///
/// # Safety
/// The CPU must support AVX2. `compute` must have checked what the portable kernel relies on
/// (lengths, neighbour and type indices in range), and 3 N < 2³¹.
#[target_feature(enable = "avx2")]
pub(super) unsafe fn slab_kernel<const MEASURE: bool, const SHEAR: bool>(
    dpd: &DpdForce,
    nl: &NeighbourList,
    slab: &Slab,
    inp: &PairInputs,
    kinds: &[u32],
    shared: &SharedForces,
    thermo: bool,
) -> PairTally {
    let rc = dpd.cutoff;
    let inv_rc = _mm256_set1_pd(1.0 / rc);
    let rc2 = _mm256_set1_pd(rc * rc);
    let inv_sqrt_dt = _mm256_set1_pd(1.0 / inp.dt.sqrt());
    let half = _mm256_set1_pd(0.5);
    let rc_v = _mm256_set1_pd(rc);
    let one = _mm256_set1_pd(1.0);
    let zero = _mm256_setzero_pd();
    let u_shear = _mm256_set1_pd(inp.bx.shear_velocity());
    let nt = dpd.n_types as u32;
    let order = &nl.cell_order()[slab.members.clone()];
    let mut lanes_tally = LaneTally::default();
    let max_nbrs = slab.offsets.windows(2).map(|w| (w[1] - w[0]) as usize).max().unwrap_or(0);
    // A batch stops growing once it holds BATCH pairs; its last particle may add up to
    // max_nbrs, and every store writes W lanes.
    let mut sc = LaneScratch::new(BATCH + max_nbrs + W);
    let mut segments: Vec<(usize, usize)> = Vec::with_capacity(BATCH);
    let tag = inp.tag.as_ptr().cast::<i32>();
    let (a_tab, g_tab, s_tab) = (dpd.a.as_ptr(), dpd.gamma.as_ptr(), dpd.sigma.as_ptr());
    let mut next = 0;
    while next < order.len() {
        // Pass 1: the pairs within the cutoff, particle after particle, W candidates at a time.
        segments.clear();
        let mut m = 0;
        while next < order.len() && m < BATCH {
            let k = next;
            next += 1;
            let i = order[k] as usize;
            let (pi, vi) = (inp.pos[i], inp.vel[i]);
            let p = [_mm256_set1_pd(pi[0]), _mm256_set1_pd(pi[1]), _mm256_set1_pd(pi[2])];
            let v = [_mm256_set1_pd(vi[0]), _mm256_set1_pd(vi[1]), _mm256_set1_pd(vi[2])];
            let tag_i = _mm_set1_epi32(inp.tag[i] as i32);
            let row_i = _mm_set1_epi32((inp.kind[i] as u32 * nt) as i32);
            let nbrs = &slab.neighbours[slab.offsets[k] as usize..slab.offsets[k + 1] as usize];
            let plain = slab.plain[k];
            let start = m;
            for c in (0..nbrs.len()).step_by(W) {
                let (lanes32, lanes64) = first_lanes((nbrs.len() - c).min(W));
                // SAFETY: the masked load reads neighbours c.. below nbrs.len(); the rows
                // loaded are of neighbours or of particle 0, below N; the stores write W lanes
                // from m < BATCH + (neighbours of i so far), within the scratch; the tables
                // are indexed by 4-bit masks.
                unsafe {
                    // Lanes past the neighbours load index 0 (their results are dropped).
                    let jv = _mm_maskload_epi32(nbrs.as_ptr().add(c).cast(), lanes32);
                    let mut js = [0u32; W];
                    _mm_storeu_si128(js.as_mut_ptr().cast(), jv);
                    let pj = load_rows(inp.pos.as_ptr(), js);
                    let mut d = [_mm256_sub_pd(p[0], pj[0]), _mm256_sub_pd(p[1], pj[1]), _mm256_sub_pd(p[2], pj[2])];
                    let mut nz = zero;
                    if !plain {
                        (d, nz) = inp.bx.minimum_image_with_count_x4(d);
                    }
                    let r2 = _mm256_add_pd(
                        _mm256_add_pd(_mm256_mul_pd(d[0], d[0]), _mm256_mul_pd(d[1], d[1])),
                        _mm256_mul_pd(d[2], d[2]),
                    );
                    let keep = _mm256_and_pd(
                        _mm256_and_pd(_mm256_cmp_pd::<_CMP_LT_OQ>(r2, rc2), _mm256_cmp_pd::<_CMP_GT_OQ>(r2, zero)),
                        lanes64,
                    );
                    let bits = _mm256_movemask_pd(keep) as usize;
                    let pack64 = _mm256_loadu_si256(PACK_64[bits].as_ptr().cast());
                    let pack = |x: __m256d| _mm256_castps_pd(_mm256_permutevar8x32_ps(_mm256_castpd_ps(x), pack64));
                    let pack32 = _mm_loadu_si128(PACK_32[bits].as_ptr().cast());
                    let jp = _mm_castps_si128(_mm_permutevar_ps(_mm_castsi128_ps(jv), pack32));
                    _mm_storeu_si128(sc.j.as_mut_ptr().add(m).cast(), jp);
                    for a in 0..3 {
                        _mm256_storeu_pd(sc.d[a].as_mut_ptr().add(m), pack(d[a]));
                        _mm256_storeu_pd(sc.vi[a].as_mut_ptr().add(m), v[a]);
                    }
                    _mm256_storeu_pd(sc.r2.as_mut_ptr().add(m), pack(r2));
                    if SHEAR {
                        _mm256_storeu_pd(sc.ux.as_mut_ptr().add(m), pack(_mm256_mul_pd(nz, u_shear)));
                    }
                    _mm_storeu_si128(sc.tag_i.as_mut_ptr().add(m).cast(), tag_i);
                    _mm_storeu_si128(sc.row_i.as_mut_ptr().add(m).cast(), row_i);
                    m += bits.count_ones() as usize;
                }
            }
            if m > start {
                segments.push((i, m));
            }
        }
        if m == 0 {
            continue;
        }
        if let Some(cache) = inp.record {
            let d = [&sc.d[0][..m], &sc.d[1][..m], &sc.d[2][..m]];
            cache.record(nl, slab, &segments, &sc.j[..m], d, &sc.r2[..m], SHEAR.then(|| &sc.ux[..m]));
        }
        // Pass 2: relative velocities, coefficients, noise and force vectors, W pairs at a time.
        for n in (0..m).step_by(W) {
            let (_, lanes64) = first_lanes((m - n).min(W));
            // SAFETY: every load reads W lanes from n < m within the scratch, whose partner
            // indices are all below N (written from the list, or 0) and rows all row_i of a
            // particle; so the velocities, types and tags read are of particles, and the
            // coefficients row_i + kind_j < n_types²; the stores write W lanes from n; the
            // tally's lanes n % LANES .. + W lie within its LANES (a multiple of W).
            unsafe {
                // Lanes past the batch's pairs hold indices of earlier partners, or 0, and
                // the rows of earlier particles i.
                let js: [u32; W] = *sc.j.as_ptr().add(n).cast();
                let rows: [u32; W] = *sc.row_i.as_ptr().add(n).cast();
                let t: [u32; W] = std::array::from_fn(|l| rows[l] + *kinds.get_unchecked(js[l] as usize));
                let coefficient = |table: *const f64| {
                    _mm256_setr_pd(
                        *table.add(t[0] as usize),
                        *table.add(t[1] as usize),
                        *table.add(t[2] as usize),
                        *table.add(t[3] as usize),
                    )
                };
                let a = coefficient(a_tab);
                let d = [
                    _mm256_loadu_pd(sc.d[0].as_ptr().add(n)),
                    _mm256_loadu_pd(sc.d[1].as_ptr().add(n)),
                    _mm256_loadu_pd(sc.d[2].as_ptr().add(n)),
                ];
                let r2 = _mm256_loadu_pd(sc.r2.as_ptr().add(n));
                let r = _mm256_sqrt_pd(r2);
                let inv_r = _mm256_div_pd(one, r);
                let w = _mm256_sub_pd(one, _mm256_mul_pd(r, inv_rc));
                let fc = _mm256_mul_pd(_mm256_mul_pd(a, w), inv_r);
                let (fd, fr) = if thermo {
                    let vj = load_rows(inp.vel.as_ptr(), js);
                    let vjx = if SHEAR { _mm256_add_pd(vj[0], _mm256_loadu_pd(sc.ux.as_ptr().add(n))) } else { vj[0] };
                    let vi = [
                        _mm256_loadu_pd(sc.vi[0].as_ptr().add(n)),
                        _mm256_loadu_pd(sc.vi[1].as_ptr().add(n)),
                        _mm256_loadu_pd(sc.vi[2].as_ptr().add(n)),
                    ];
                    let ev = _mm256_add_pd(
                        _mm256_add_pd(
                            _mm256_mul_pd(d[0], _mm256_sub_pd(vi[0], vjx)),
                            _mm256_mul_pd(d[1], _mm256_sub_pd(vi[1], vj[1])),
                        ),
                        _mm256_mul_pd(d[2], _mm256_sub_pd(vi[2], vj[2])),
                    );
                    let (g, s) = (coefficient(g_tab), coefficient(s_tab));
                    let tag_j = _mm_setr_epi32(
                        *tag.add(js[0] as usize),
                        *tag.add(js[1] as usize),
                        *tag.add(js[2] as usize),
                        *tag.add(js[3] as usize),
                    );
                    let tag_i = _mm_loadu_si128(sc.tag_i.as_ptr().add(n).cast());
                    let theta =
                        pair_noise_x4(inp.seed, inp.step, _mm_min_epu32(tag_i, tag_j), _mm_max_epu32(tag_i, tag_j));
                    let neg_g = _mm256_xor_pd(g, _mm256_set1_pd(-0.0));
                    let fd = _mm256_mul_pd(
                        _mm256_mul_pd(_mm256_mul_pd(_mm256_mul_pd(_mm256_mul_pd(neg_g, w), w), ev), inv_r),
                        inv_r,
                    );
                    let fr =
                        _mm256_mul_pd(_mm256_mul_pd(_mm256_mul_pd(_mm256_mul_pd(s, w), theta), inv_sqrt_dt), inv_r);
                    (fd, fr)
                } else {
                    (zero, zero)
                };
                let sum = _mm256_add_pd(_mm256_add_pd(fc, fd), fr);
                for c in 0..3 {
                    _mm256_storeu_pd(sc.f[c].as_mut_ptr().add(n), _mm256_mul_pd(sum, d[c]));
                }
                if MEASURE {
                    // Lane l of the tally takes the pairs n ≡ l (mod LANES), as the portable
                    // kernel's; a lane past the batch's pairs is left as it was.
                    let lane = n % LANES;
                    let add = |acc: *mut f64, term: __m256d| {
                        let old = _mm256_loadu_pd(acc);
                        _mm256_storeu_pd(acc, _mm256_blendv_pd(old, _mm256_add_pd(old, term), lanes64));
                    };
                    let e = _mm256_mul_pd(_mm256_mul_pd(_mm256_mul_pd(_mm256_mul_pd(half, a), rc_v), w), w);
                    add(lanes_tally.energy.as_mut_ptr().add(lane), e);
                    for (v, s) in lanes_tally.virial.iter_mut().zip([fc, fd, fr]) {
                        let pairs = [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)];
                        for (acc, (p, q)) in v.iter_mut().zip(pairs) {
                            add(acc.as_mut_ptr().add(lane), _mm256_mul_pd(_mm256_mul_pd(s, d[p]), d[q]));
                        }
                    }
                }
            }
        }
        // Pass 3: accumulation on each i and scatter to its partners, in list order.
        scatter(&segments, &sc.j[..m], [&sc.f[0][..m], &sc.f[1][..m], &sc.f[2][..m]], shared);
    }
    lanes_tally.total()
}
