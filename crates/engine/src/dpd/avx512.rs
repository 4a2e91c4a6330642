//! The DPD pair kernel in AVX-512 lanes: eight candidates or pairs per instruction.
//!
//! The same batches and passes as the portable kernel ([`DpdForce::slab_kernel`]), with
//! (1) masked gathers of the partners' positions, the minimum image in lanes and the pairs
//! within the cutoff compressed in registers, (2) one pass that gathers velocities, types and
//! tags, draws the noise ([`pair_noise_x8`]) and evaluates the force vectors, and (3) the
//! portable kernel's [`scatter`] in list order. Every floating-point operation is the portable
//! one, in the same order and without fused multiply-adds, so the forces are the same to the last
//! bit (a test checks it).

use super::{BATCH, DpdForce, LaneScratch, LaneTally, PairInputs, PairTally, SharedForces, scatter};
use crate::neighbour::{NeighbourList, Slab};
use crate::noise::pair_noise_x8;
use std::arch::x86_64::*;

/// Lanes per vector.
const W: usize = 8;

/// The forces of one slab's pairs (see [`DpdForce::compute`]); `kinds` are the particle types
/// widened to 32 bits (for gathers). Without `thermo` (every γ zero) only the conservative force
/// is evaluated: no velocity, tag or noise is read.
///
/// # Safety
/// The CPU must support AVX-512 F, VL and DQ, BMI2 and POPCNT. `compute` must have checked what the portable
/// kernel relies on (lengths, neighbour and type indices in range), and 3 N < 2³¹.
#[target_feature(enable = "avx512f,avx512vl,avx512dq,avx2,bmi2,popcnt")]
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
    let inv_rc = _mm512_set1_pd(1.0 / rc);
    let rc2 = _mm512_set1_pd(rc * rc);
    let inv_sqrt_dt = _mm512_set1_pd(1.0 / inp.dt.sqrt());
    let half = _mm512_set1_pd(0.5);
    let rc_v = _mm512_set1_pd(rc);
    let one = _mm512_set1_pd(1.0);
    let zero = _mm512_setzero_pd();
    let u_shear = _mm512_set1_pd(inp.bx.shear_velocity());
    let nt = dpd.n_types as u32;
    let order = &nl.cell_order()[slab.members.clone()];
    let mut lanes_tally = LaneTally::default();
    let max_nbrs = slab.offsets.windows(2).map(|w| (w[1] - w[0]) as usize).max().unwrap_or(0);
    // A batch stops growing once it holds BATCH pairs; its last particle may add up to
    // max_nbrs, and every store writes W lanes.
    let mut sc = LaneScratch::new(BATCH + max_nbrs + W);
    let mut segments: Vec<(usize, usize)> = Vec::with_capacity(BATCH);
    let (pos, vel, tag) = (inp.pos.as_ptr().cast::<f64>(), inp.vel.as_ptr().cast::<f64>(), inp.tag.as_ptr());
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
            let p = [_mm512_set1_pd(pi[0]), _mm512_set1_pd(pi[1]), _mm512_set1_pd(pi[2])];
            let v = [_mm512_set1_pd(vi[0]), _mm512_set1_pd(vi[1]), _mm512_set1_pd(vi[2])];
            let tag_i = _mm256_set1_epi32(inp.tag[i] as i32);
            let row_i = _mm256_set1_epi32((inp.kind[i] as u32 * nt) as i32);
            let nbrs = &slab.neighbours[slab.offsets[k] as usize..slab.offsets[k + 1] as usize];
            let plain = slab.plain[k];
            let start = m;
            // Two vectors unconditionally when they hold all candidates (most particles): a
            // loop exit that depends on the candidate count is mispredicted often.
            let chunks = if nbrs.len() <= 2 * W { 2 } else { nbrs.len().div_ceil(W) };
            for ch in 0..chunks {
                let c = ch * W;
                let rest = nbrs.len().saturating_sub(c).min(W);
                let lanes: __mmask8 = _bzhi_u32(0xff, rest as u32) as u8;
                // SAFETY: the masked load reads neighbours c.. below nbrs.len() (none when
                // c ≥ nbrs.len()); the gathers read (masked) positions of neighbours, below N;
                // the stores write W lanes from m < BATCH + (neighbours of i so far), within
                // the scratch.
                unsafe {
                    let jv = _mm256_maskz_loadu_epi32(lanes, nbrs.as_ptr().wrapping_add(c).cast());
                    let j3 = _mm256_add_epi32(_mm256_add_epi32(jv, jv), jv);
                    let pj = [
                        _mm512_mask_i32gather_pd::<8>(zero, lanes, j3, pos),
                        _mm512_mask_i32gather_pd::<8>(zero, lanes, j3, pos.add(1)),
                        _mm512_mask_i32gather_pd::<8>(zero, lanes, j3, pos.add(2)),
                    ];
                    let mut d = [_mm512_sub_pd(p[0], pj[0]), _mm512_sub_pd(p[1], pj[1]), _mm512_sub_pd(p[2], pj[2])];
                    let mut nz = zero;
                    if !plain {
                        (d, nz) = inp.bx.minimum_image_with_count_x8(d);
                    }
                    let r2 = _mm512_add_pd(
                        _mm512_add_pd(_mm512_mul_pd(d[0], d[0]), _mm512_mul_pd(d[1], d[1])),
                        _mm512_mul_pd(d[2], d[2]),
                    );
                    let keep = _mm512_mask_cmp_pd_mask::<_CMP_LT_OQ>(lanes, r2, rc2)
                        & _mm512_cmp_pd_mask::<_CMP_GT_OQ>(r2, zero);
                    _mm256_storeu_si256(sc.j.as_mut_ptr().add(m).cast(), _mm256_maskz_compress_epi32(keep, jv));
                    for a in 0..3 {
                        _mm512_storeu_pd(sc.d[a].as_mut_ptr().add(m), _mm512_maskz_compress_pd(keep, d[a]));
                        _mm512_storeu_pd(sc.vi[a].as_mut_ptr().add(m), v[a]);
                    }
                    _mm512_storeu_pd(sc.r2.as_mut_ptr().add(m), _mm512_maskz_compress_pd(keep, r2));
                    if SHEAR {
                        let ux = _mm512_mul_pd(nz, u_shear);
                        _mm512_storeu_pd(sc.ux.as_mut_ptr().add(m), _mm512_maskz_compress_pd(keep, ux));
                    }
                    _mm256_storeu_si256(sc.tag_i.as_mut_ptr().add(m).cast(), tag_i);
                    _mm256_storeu_si256(sc.row_i.as_mut_ptr().add(m).cast(), row_i);
                    m += keep.count_ones() as usize;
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
            let rest = m - n;
            let lanes: __mmask8 = if rest >= W { 0xff } else { (1u8 << rest) - 1 };
            // SAFETY: every load reads W lanes from n < m within the scratch; the gathers read
            // (masked) velocities, types and tags of partners (below N) and type-pair
            // coefficients (row_i + kind_j < n_types²); the stores write W lanes from n.
            unsafe {
                let jv = _mm256_loadu_si256(sc.j.as_ptr().add(n).cast());
                let zi = _mm256_setzero_si256();
                let kind_j = _mm256_mmask_i32gather_epi32::<4>(zi, lanes, jv, kinds.as_ptr().cast());
                let t = _mm256_add_epi32(_mm256_loadu_si256(sc.row_i.as_ptr().add(n).cast()), kind_j);
                let a = _mm512_mask_i32gather_pd::<8>(zero, lanes, t, a_tab);
                let d = [
                    _mm512_loadu_pd(sc.d[0].as_ptr().add(n)),
                    _mm512_loadu_pd(sc.d[1].as_ptr().add(n)),
                    _mm512_loadu_pd(sc.d[2].as_ptr().add(n)),
                ];
                let r2 = _mm512_loadu_pd(sc.r2.as_ptr().add(n));
                let r = _mm512_sqrt_pd(r2);
                let inv_r = _mm512_div_pd(one, r);
                let w = _mm512_sub_pd(one, _mm512_mul_pd(r, inv_rc));
                let fc = _mm512_mul_pd(_mm512_mul_pd(a, w), inv_r);
                let (fd, fr) = if thermo {
                    let j3 = _mm256_add_epi32(_mm256_add_epi32(jv, jv), jv);
                    let vj = [
                        _mm512_mask_i32gather_pd::<8>(zero, lanes, j3, vel),
                        _mm512_mask_i32gather_pd::<8>(zero, lanes, j3, vel.add(1)),
                        _mm512_mask_i32gather_pd::<8>(zero, lanes, j3, vel.add(2)),
                    ];
                    let vjx = if SHEAR { _mm512_add_pd(vj[0], _mm512_loadu_pd(sc.ux.as_ptr().add(n))) } else { vj[0] };
                    let vi = [
                        _mm512_loadu_pd(sc.vi[0].as_ptr().add(n)),
                        _mm512_loadu_pd(sc.vi[1].as_ptr().add(n)),
                        _mm512_loadu_pd(sc.vi[2].as_ptr().add(n)),
                    ];
                    let ev = _mm512_add_pd(
                        _mm512_add_pd(
                            _mm512_mul_pd(d[0], _mm512_sub_pd(vi[0], vjx)),
                            _mm512_mul_pd(d[1], _mm512_sub_pd(vi[1], vj[1])),
                        ),
                        _mm512_mul_pd(d[2], _mm512_sub_pd(vi[2], vj[2])),
                    );
                    let g = _mm512_mask_i32gather_pd::<8>(zero, lanes, t, g_tab);
                    let s = _mm512_mask_i32gather_pd::<8>(zero, lanes, t, s_tab);
                    let tag_j = _mm256_mmask_i32gather_epi32::<4>(zi, lanes, jv, tag.cast());
                    let tag_i = _mm256_loadu_si256(sc.tag_i.as_ptr().add(n).cast());
                    let theta = pair_noise_x8(
                        inp.seed,
                        inp.step,
                        _mm256_min_epu32(tag_i, tag_j),
                        _mm256_max_epu32(tag_i, tag_j),
                    );
                    let neg_g = _mm512_xor_pd(g, _mm512_set1_pd(-0.0));
                    let fd = _mm512_mul_pd(
                        _mm512_mul_pd(_mm512_mul_pd(_mm512_mul_pd(_mm512_mul_pd(neg_g, w), w), ev), inv_r),
                        inv_r,
                    );
                    let fr =
                        _mm512_mul_pd(_mm512_mul_pd(_mm512_mul_pd(_mm512_mul_pd(s, w), theta), inv_sqrt_dt), inv_r);
                    (fd, fr)
                } else {
                    (zero, zero)
                };
                let sum = _mm512_add_pd(_mm512_add_pd(fc, fd), fr);
                for c in 0..3 {
                    _mm512_storeu_pd(sc.f[c].as_mut_ptr().add(n), _mm512_mul_pd(sum, d[c]));
                }
                if MEASURE {
                    // Lane l of the tally takes the pairs n ≡ l (mod W), as the portable kernel's.
                    let e = _mm512_mul_pd(_mm512_mul_pd(_mm512_mul_pd(_mm512_mul_pd(half, a), rc_v), w), w);
                    let acc = lanes_tally.energy.as_mut_ptr();
                    _mm512_storeu_pd(acc, _mm512_mask_add_pd(_mm512_loadu_pd(acc), lanes, _mm512_loadu_pd(acc), e));
                    for (v, s) in lanes_tally.virial.iter_mut().zip([fc, fd, fr]) {
                        let pairs = [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)];
                        for (acc, (p, q)) in v.iter_mut().zip(pairs) {
                            let term = _mm512_mul_pd(_mm512_mul_pd(s, d[p]), d[q]);
                            let acc = acc.as_mut_ptr();
                            _mm512_storeu_pd(
                                acc,
                                _mm512_mask_add_pd(_mm512_loadu_pd(acc), lanes, _mm512_loadu_pd(acc), term),
                            );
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
