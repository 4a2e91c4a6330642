//! Cell list plus half Verlet list with a skin, organised in slabs for deterministic threads.
//!
//! The box is cut into cells at least `cutoff + skin` wide; the z layers of cells are grouped
//! into slabs. Every pair closer than `cutoff + skin` is stored exactly once, by the particle
//! whose layer comes first along z (pairs in one layer: by the lower storage index). A particle
//! of slab `s` therefore only ever has neighbours in slab `s` or `s + 1`, so slabs of equal
//! parity can run concurrently without writing the same particle ([`NeighbourList::phased`]).
//! Each particle's force is then accumulated in an order fixed by the list alone: results are
//! bit-identical for any number of threads.
//!
//! The list is rebuilt when the two largest displacements since the last build add up to more
//! than the skin (no pair can then have closed in from beyond `cutoff + skin` to within
//! `cutoff`); rebuilds are counted. Under Lees–Edwards shear the pairs across the sheared z
//! boundary are searched in an x window shifted by the offset (the rebuild test under shear is
//! the simulation's, see [`crate::simulation`]).

use crate::pbc::PeriodicBox;
use rayon::prelude::*;
use std::ops::Range;

/// One slab: the particles of one or more z layers of cells and their half neighbour lists.
#[derive(Clone, Debug, Default)]
pub struct Slab {
    /// The slab's particles, as a range of [`NeighbourList::cell_order`].
    pub members: Range<usize>,
    /// `neighbours[offsets[k]..offsets[k + 1]]` are the neighbours of member `k`.
    pub offsets: Vec<u32>,
    /// Storage indices of neighbours.
    pub neighbours: Vec<u32>,
    /// Whether member `k` met all its neighbours in the box's own image at the build, so that
    /// until the next build (positions are wrapped only at builds) r_i − r_j needs no minimum
    /// image.
    pub plain: Vec<bool>,
}

/// Cell list and Verlet list over the particles of a periodic box.
#[derive(Clone, Debug)]
pub struct NeighbourList {
    cutoff: f64,
    skin: f64,
    grid: [usize; 3],
    cell_start: Vec<u32>,
    cell_order: Vec<u32>,
    cell_of: Vec<u32>,
    binned: [Vec<f64>; 3],
    slabs: Vec<Slab>,
    pos_at_build: Vec<[f64; 3]>,
    rebuilds: u64,
}

/// Appends to `out` the cell-order positions `k0 + n` of the candidates at
/// `(xs[n], ys[n], zs[n])` that lie closer than √`range2` to `q`, without a data-dependent
/// branch: every candidate is written and the length only advances for accepted ones.
#[inline(always)]
fn push_within(out: &mut Vec<u32>, q: [f64; 3], xs: &[f64], ys: &[f64], zs: &[f64], k0: usize, range2: f64) {
    let n = xs.len();
    let (ys, zs) = (&ys[..n], &zs[..n]);
    out.reserve(n);
    let base = out.len();
    let spare = &mut out.spare_capacity_mut()[..n];
    let mut m = 0;
    for c in 0..n {
        let d = [q[0] - xs[c], q[1] - ys[c], q[2] - zs[c]];
        let d2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
        // SAFETY: m ≤ c < n = spare.len().
        unsafe { spare.get_unchecked_mut(m) }.write((k0 + c) as u32);
        m += (d2 < range2) as usize;
    }
    // SAFETY: the first `base + m` elements are initialised: the old ones, and every accepted
    // candidate was written at its slot before `m` advanced past it.
    unsafe { out.set_len(base + m) };
}

/// [`push_within`] eight candidates at a time with AVX-512 masks, compressing the accepted
/// ones in a register and storing the whole vector: the same comparisons on the same numbers
/// (no fused multiply-add), so the same list.
///
/// # Safety
/// The CPU must support AVX-512F, AVX-512VL, BMI2 and POPCNT.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512vl,bmi2,popcnt")]
#[inline]
unsafe fn push_within_avx512(
    out: &mut Vec<u32>,
    q: [f64; 3],
    xs: &[f64],
    ys: &[f64],
    zs: &[f64],
    k0: usize,
    range2: f64,
) {
    use std::arch::x86_64::*;
    let n = xs.len();
    let (ys, zs) = (&ys[..n], &zs[..n]);
    // Every store writes 8 entries from base + m ≤ base + n.
    out.reserve(n + 8);
    let base = out.len();
    let dst = out.as_mut_ptr().wrapping_add(base);
    let mut m = 0;
    let (qx, qy, qz, r2) = (_mm512_set1_pd(q[0]), _mm512_set1_pd(q[1]), _mm512_set1_pd(q[2]), _mm512_set1_pd(range2));
    let mut idx = _mm256_add_epi32(_mm256_set1_epi32(k0 as i32), _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7));
    // Two vectors unconditionally when they hold the row (most rows): a loop exit that
    // depends on the row's length is mispredicted often.
    let rounds = if n <= 16 { 2 } else { n.div_ceil(8) };
    let mut c = 0;
    for _ in 0..rounds {
        let lanes = _bzhi_u32(0xff, n.saturating_sub(c).min(8) as u32) as __mmask8;
        // SAFETY: the masked loads touch only elements c..c + 8 that lie below n (none when
        // c ≥ n); the store writes 8 entries from base + m with m ≤ n, within the n + 8
        // reserved above.
        unsafe {
            let dx = _mm512_sub_pd(qx, _mm512_maskz_loadu_pd(lanes, xs.as_ptr().wrapping_add(c)));
            let dy = _mm512_sub_pd(qy, _mm512_maskz_loadu_pd(lanes, ys.as_ptr().wrapping_add(c)));
            let dz = _mm512_sub_pd(qz, _mm512_maskz_loadu_pd(lanes, zs.as_ptr().wrapping_add(c)));
            let d2 = _mm512_add_pd(_mm512_add_pd(_mm512_mul_pd(dx, dx), _mm512_mul_pd(dy, dy)), _mm512_mul_pd(dz, dz));
            let keep = _mm512_mask_cmp_pd_mask::<_CMP_LT_OQ>(lanes, d2, r2);
            _mm256_storeu_si256(dst.add(m).cast(), _mm256_maskz_compress_epi32(keep, idx));
            m += keep.count_ones() as usize;
        }
        idx = _mm256_add_epi32(idx, _mm256_set1_epi32(8));
        c += 8;
    }
    // SAFETY: the first base + m entries are initialised (the old ones and the compressed).
    unsafe { out.set_len(base + m) };
}

/// [`push_within`] four candidates at a time with AVX2, packing the accepted ones with a
/// permutation looked up from the lane mask ([`crate::pack`]) and storing the whole vector: the
/// same comparisons on the same numbers (no fused multiply-add), so the same list.
///
/// # Safety
/// The CPU must support AVX2 and POPCNT.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,popcnt")]
#[inline]
unsafe fn push_within_avx2(
    out: &mut Vec<u32>,
    q: [f64; 3],
    xs: &[f64],
    ys: &[f64],
    zs: &[f64],
    k0: usize,
    range2: f64,
) {
    use crate::pack::{PACK_32, W, first_lanes};
    use std::arch::x86_64::*;
    let n = xs.len();
    let (ys, zs) = (&ys[..n], &zs[..n]);
    // Every store writes W entries from base + m ≤ base + n.
    out.reserve(n + W);
    let base = out.len();
    let dst = out.as_mut_ptr().wrapping_add(base);
    let mut m = 0;
    let (qx, qy, qz, r2) = (_mm256_set1_pd(q[0]), _mm256_set1_pd(q[1]), _mm256_set1_pd(q[2]), _mm256_set1_pd(range2));
    let mut idx = _mm_add_epi32(_mm_set1_epi32(k0 as i32), _mm_setr_epi32(0, 1, 2, 3));
    // Four vectors unconditionally when they hold the row (most rows): a loop exit that
    // depends on the row's length is mispredicted often.
    let rounds = if n <= 4 * W { 4 } else { n.div_ceil(W) };
    let mut c = 0;
    for _ in 0..rounds {
        let (_, lanes) = first_lanes(n.saturating_sub(c).min(W));
        // SAFETY: the masked loads touch only elements c..c + 4 that lie below n (none when
        // c ≥ n); the store writes 4 entries from base + m with m ≤ n, within the n + 4
        // reserved above; the table is indexed by a 4-bit mask.
        unsafe {
            let load = |v: &[f64]| _mm256_maskload_pd(v.as_ptr().wrapping_add(c), _mm256_castpd_si256(lanes));
            let dx = _mm256_sub_pd(qx, load(xs));
            let dy = _mm256_sub_pd(qy, load(ys));
            let dz = _mm256_sub_pd(qz, load(zs));
            let d2 = _mm256_add_pd(_mm256_add_pd(_mm256_mul_pd(dx, dx), _mm256_mul_pd(dy, dy)), _mm256_mul_pd(dz, dz));
            let keep = _mm256_movemask_pd(_mm256_and_pd(_mm256_cmp_pd::<_CMP_LT_OQ>(d2, r2), lanes)) as usize;
            let pack = _mm_loadu_si128(PACK_32[keep].as_ptr().cast());
            _mm_storeu_si128(dst.add(m).cast(), _mm_castps_si128(_mm_permutevar_ps(_mm_castsi128_ps(idx), pack)));
            m += keep.count_ones() as usize;
        }
        idx = _mm_add_epi32(idx, _mm_set1_epi32(W as i32));
        c += W;
    }
    // SAFETY: the first base + m entries are initialised (the old ones and the packed).
    unsafe { out.set_len(base + m) };
}

/// The binned particles, scanned row by row for the partners of one particle.
struct RowScan<'a> {
    cell_start: &'a [u32],
    binned: &'a [Vec<f64>; 3],
    range2: f64,
}

impl RowScan<'_> {
    /// Appends the particles of cells `c0..=c1` of the row whose first cell is `row` (from
    /// cell-order position `from` on) that lie within the range of `q`.
    #[inline(always)]
    fn cells<const SIMD: u8>(&self, out: &mut Vec<u32>, row: usize, from: usize, c0: isize, c1: isize, q: [f64; 3]) {
        if c1 < c0 {
            return;
        }
        let k0 = (self.cell_start[row + c0 as usize] as usize).max(from);
        let k1 = self.cell_start[row + c1 as usize + 1] as usize;
        if k0 < k1 {
            let b = self.binned;
            let (xs, ys, zs) = (&b[0][k0..k1], &b[1][k0..k1], &b[2][k0..k1]);
            #[cfg(target_arch = "x86_64")]
            match SIMD {
                // SAFETY: SIMD is AVX512 only in callers compiled for AVX-512F, VL, BMI2 and
                // POPCNT, and AVX2 only in callers compiled for AVX2 and POPCNT, which run
                // where the CPU has them.
                AVX512 => unsafe { push_within_avx512(out, q, xs, ys, zs, k0, self.range2) },
                AVX2 => unsafe { push_within_avx2(out, q, xs, ys, zs, k0, self.range2) },
                _ => push_within(out, q, xs, ys, zs, k0, self.range2),
            }
            #[cfg(not(target_arch = "x86_64"))]
            push_within(out, q, xs, ys, zs, k0, self.range2);
        }
    }
}

/// The row scan's paths, as [`RowScan::cells`]'s const parameter.
const PORTABLE: u8 = 0;
/// See [`PORTABLE`].
const AVX2: u8 = 1;
/// See [`PORTABLE`].
const AVX512: u8 = 2;

/// Raw pointer to the cell order, written in parallel at distinct slots.
struct SharedSlots(*mut u32);
unsafe impl Sync for SharedSlots {}
unsafe impl Send for SharedSlots {}

/// Cells per pair range along x.
const X_SUBDIVISION: usize = 4;

/// The most cells a list's grid may have: 2^24, a cubic box of edge about 200 at cutoff + skin
/// = 1.3 (the paper's box of edge 45 has 1.7·10^5). [`crate::Simulation`] refuses a larger box
/// rather than allocate its grid.
pub const MAX_CELLS: f64 = (1u64 << 24) as f64;

/// The two largest squared displacements seen so far (NaN counts as infinitely large).
#[derive(Clone, Copy, Debug, Default)]
pub struct Top2(pub [f64; 2]);

impl Top2 {
    /// Includes displacement `d`.
    #[inline(always)]
    pub fn with(self, d: [f64; 3]) -> Self {
        let d2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
        let d2 = if d2.is_nan() { f64::INFINITY } else { d2 };
        let [a, b] = self.0;
        if d2 > a {
            Top2([d2, a])
        } else if d2 > b {
            Top2([a, d2])
        } else {
            self
        }
    }

    /// The two largest of both.
    pub fn merge(self, o: Self) -> Self {
        let mut v = [self.0[0], self.0[1], o.0[0], o.0[1]];
        v.sort_by(|x, y| y.total_cmp(x));
        Top2([v[0], v[1]])
    }

    /// Whether the two largest displacements add up to more than `skin`.
    pub fn exceeds(&self, skin: f64) -> bool {
        self.0[0].sqrt() + self.0[1].sqrt() > skin
    }
}

/// What the build of one slab reads: the binned particles and the geometry of the stencil.
struct BuildPlan<'a, F> {
    bx: &'a PeriodicBox,
    cell_start: &'a [u32],
    cell_order: &'a [u32],
    cell_of: &'a [u32],
    binned: &'a [Vec<f64>; 3],
    grid: [usize; 3],
    widths: [f64; 3],
    inv_wx: f64,
    /// For each row y of cells, the rows (y', y shift of its image) it meets.
    y_rows: Vec<Vec<(usize, f64)>>,
    layers_per_slab: usize,
    range2: f64,
    exact_shifts: bool,
    may_exclude: &'a [bool],
    excluded: F,
}

impl<F: Fn(usize, usize) -> bool + Sync> BuildPlan<'_, F> {
    /// [`Self::fill`] compiled for AVX-512, with the row scans inlined.
    ///
    /// # Safety
    /// The CPU must support AVX-512F, AVX-512VL, BMI2 and POPCNT.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx512vl,bmi2,popcnt")]
    unsafe fn fill_avx512(&self, s: usize, slab: &mut Slab) {
        self.fill::<AVX512>(s, slab);
    }

    /// [`Self::fill`] compiled for AVX2, with the row scans inlined.
    ///
    /// # Safety
    /// The CPU must support AVX2 and POPCNT.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,popcnt")]
    unsafe fn fill_avx2(&self, s: usize, slab: &mut Slab) {
        self.fill::<AVX2>(s, slab);
    }

    /// The rows of cells that particles of row (y, z) meet, with the image shifts of each.
    fn targets(&self, z: usize, y: usize) -> Vec<Target> {
        let [nx, ny, nz] = self.grid;
        let [_, _, lz] = self.bx.lengths();
        let layer_cells = nx * ny;
        // Same layer: pairs stored by the particle earlier in cell order; next layer (if there
        // are at least three): all pairs. Each plane: (layer, z shift of its image, same layer?,
        // x shift of its image).
        let mut planes = vec![(z, 0.0, true, 0.0)];
        if nz >= 3 {
            planes.push(if z == nz - 1 { (0, lz, false, self.bx.shear_offset()) } else { (z + 1, 0.0, false, 0.0) });
        }
        let mut out = Vec::with_capacity(6);
        for &(zz, sz, same, sx) in &planes {
            for (row_k, &(yy, sy)) in self.y_rows[y].iter().enumerate() {
                let gap = match (ny, row_k) {
                    (1, _) | (_, 1) => Gap::None,
                    (_, 0) => Gap::Below,
                    _ => Gap::Above,
                };
                out.push(Target { row: zz * layer_cells + yy * nx, shift: [sx, sy, sz], same, gap });
            }
        }
        out
    }

    /// Fills slab `s` with the members of its layers and their half neighbour lists.
    #[inline(always)]
    fn fill<const SIMD: u8>(&self, s: usize, slab: &mut Slab) {
        let (bx, cell_start, cell_order, binned) = (self.bx, self.cell_start, self.cell_order, self.binned);
        let [nx, ny, _] = self.grid;
        let [lx, _, _] = bx.lengths();
        let [_, wy, wz] = self.widths;
        let (inv_wx, range2, exact_shifts, may_exclude) =
            (self.inv_wx, self.range2, self.exact_shifts, self.may_exclude);
        let layer_cells = nx * ny;
        let check_exclusions = !may_exclude.is_empty();
        let layers = s * self.layers_per_slab..(s + 1) * self.layers_per_slab;
        let first = cell_start[layers.start * layer_cells] as usize;
        let last = cell_start[layers.end * layer_cells] as usize;
        slab.members = first..last;
        slab.offsets.clear();
        slab.neighbours.clear();
        slab.plain.clear();
        slab.offsets.push(0);
        let n = nx as isize;
        let scan = RowScan { cell_start, binned, range2 };
        for z in layers {
            for y in 0..ny {
                let targets = self.targets(z, y);
                // The particles of the row in cell order (one loop, not one per cell: cells
                // hold one or two particles, and a loop per cell costs a mispredicted exit).
                let row_first = z * layer_cells + y * nx;
                for ki in cell_start[row_first] as usize..cell_start[row_first + nx] as usize {
                    let i = cell_order[ki] as usize;
                    let x = self.cell_of[i] as isize - row_first as isize;
                    let pi = [binned[0][ki], binned[1][ki], binned[2][ki]];
                    // Squared distances from i to the rows below and above it and to the next
                    // layer of cells.
                    let below = (pi[1] - y as f64 * wy).max(0.0);
                    let above = ((y + 1) as f64 * wy - pi[1]).max(0.0);
                    let next = ((z + 1) as f64 * wz - pi[2]).max(0.0);
                    let start = slab.neighbours.len();
                    // Whether some partner was found in another image.
                    let mut imaged = !exact_shifts;
                    // The x windows of all target rows first, without branches (the
                    // square roots and conversions then overlap): the window
                    // [x_i − rx, x_i + rx] as cells, possibly wrapping around the box (at most
                    // X_SUBDIVISION away); floor() of numbers above −nx without a libm call
                    // (a hair wider than exact, so rounding never drops a partner). Across the
                    // sheared boundary the partners' image is displaced by the offset: the
                    // window is around x_i − δ (mod Lx).
                    let mut open = [0.0f64; MAX_TARGETS];
                    let mut qxs = [0.0f64; MAX_TARGETS];
                    let mut windows = [(0isize, 0isize); MAX_TARGETS];
                    for (k, t) in targets.iter().enumerate() {
                        let gy = match t.gap {
                            Gap::None => 0.0,
                            Gap::Below => below,
                            Gap::Above => above,
                        };
                        let gz = if t.same { 0.0 } else { next };
                        open[k] = range2 - gy * gy - gz * gz;
                        let rx = open[k].max(0.0).sqrt() * (1.0 + 1e-12) + 1e-12;
                        let sx = t.shift[0];
                        let (qx, xc) = if sx == 0.0 {
                            (pi[0], x)
                        } else {
                            let qx = pi[0] - sx;
                            let qx = if qx < 0.0 { qx + lx } else { qx };
                            (qx, ((qx * inv_wx) as isize).min(n - 1))
                        };
                        let lo = ((qx - rx) * inv_wx + nx as f64) as isize - n;
                        let hi = ((qx + rx) * inv_wx + nx as f64) as isize - n;
                        qxs[k] = qx;
                        windows[k] = (lo.max(xc - X_SUBDIVISION as isize), hi.min(xc + X_SUBDIVISION as isize));
                    }
                    for (k, t) in targets.iter().enumerate() {
                        if open[k] <= 0.0 {
                            continue;
                        }
                        let from = if t.same { ki + 1 } else { 0 };
                        let [sx, sy, sz] = t.shift;
                        let nbrs = &mut slab.neighbours;
                        if exact_shifts {
                            let (qx, (lo, hi)) = (qxs[k], windows[k]);
                            let q = [qx, pi[1] - sy, pi[2] - sz];
                            let before = nbrs.len();
                            scan.cells::<SIMD>(nbrs, t.row, from, lo.max(0), hi.min(n - 1), q);
                            imaged |= (sx != 0.0 || sy != 0.0 || sz != 0.0) && nbrs.len() > before;
                            let before = nbrs.len();
                            if lo < 0 {
                                scan.cells::<SIMD>(nbrs, t.row, from, lo + n, n - 1, [q[0] + lx, q[1], q[2]]);
                            }
                            if hi >= n {
                                scan.cells::<SIMD>(nbrs, t.row, from, 0, hi - n, [q[0] - lx, q[1], q[2]]);
                            }
                            imaged |= nbrs.len() > before;
                        } else {
                            let k0 = (cell_start[t.row] as usize).max(from);
                            let k1 = cell_start[t.row + nx] as usize;
                            for kj in k0..k1 {
                                let d = bx.minimum_image([
                                    pi[0] - binned[0][kj],
                                    pi[1] - binned[1][kj],
                                    pi[2] - binned[2][kj],
                                ]);
                                if d[0] * d[0] + d[1] * d[1] + d[2] * d[2] < range2 {
                                    nbrs.push(kj as u32);
                                }
                            }
                        }
                    }
                    // Translate cell-order positions to storage indices, dropping excluded
                    // pairs.
                    if check_exclusions && may_exclude[i] {
                        let mut keep = start;
                        for n in start..slab.neighbours.len() {
                            let j = cell_order[slab.neighbours[n] as usize];
                            if !(may_exclude[j as usize] && (self.excluded)(i, j as usize)) {
                                slab.neighbours[keep] = j;
                                keep += 1;
                            }
                        }
                        slab.neighbours.truncate(keep);
                    } else {
                        for v in &mut slab.neighbours[start..] {
                            *v = cell_order[*v as usize];
                        }
                    }
                    slab.offsets.push(slab.neighbours.len() as u32);
                    slab.plain.push(!imaged);
                }
            }
        }
        // Keep the slack of the growing list bounded (memory per bead).
        let len = slab.neighbours.len();
        if slab.neighbours.capacity() > len + len / 4 + 1024 {
            slab.neighbours.shrink_to(len + len / 8 + 1024);
        }
    }
}

/// Most rows of cells that the particles of one row meet (two layers of three rows).
const MAX_TARGETS: usize = 6;

/// A row of cells that the particles of another row meet.
struct Target {
    /// Index of the row's first cell.
    row: usize,
    /// Shift (x, y, z) of the row's image that the particles meet.
    shift: [f64; 3],
    /// Whether the row lies in the particles' own layer (then only later particles count).
    same: bool,
    /// Which gap in y separates the particles from the row.
    gap: Gap,
}

/// The gap in y between a particle and a row of cells.
#[derive(Clone, Copy)]
enum Gap {
    /// The particle's own row (or a single row in y).
    None,
    /// The row below.
    Below,
    /// The row above.
    Above,
}

impl NeighbourList {
    /// An empty list for pair interactions up to `cutoff`, keeping pairs up to `cutoff + skin`.
    pub fn new(bx: &PeriodicBox, cutoff: f64, skin: f64) -> Self {
        let grid = Self::grid_of(bx, cutoff + skin);
        let n_slabs = if grid[2] >= 4 { grid[2] } else { 1 };
        Self {
            cutoff,
            skin,
            grid,
            cell_start: Vec::new(),
            cell_order: Vec::new(),
            cell_of: Vec::new(),
            binned: [Vec::new(), Vec::new(), Vec::new()],
            slabs: vec![Slab::default(); n_slabs],
            pos_at_build: Vec::new(),
            rebuilds: 0,
        }
    }

    /// The number of cells [`Self::new`] cuts `bx` into, as a float (it need not fit a usize).
    pub fn cell_count(bx: &PeriodicBox, cutoff: f64, skin: f64) -> f64 {
        Self::grid_of(bx, cutoff + skin).iter().map(|&n| n as f64).product()
    }

    /// Cells along x, y, z for pairs up to `range`.
    fn grid_of(bx: &PeriodicBox, range: f64) -> [usize; 3] {
        let l = bx.lengths();
        let mut grid = [0usize; 3];
        for k in 1..3 {
            let n = (l[k] / range).floor() as usize;
            grid[k] = if n >= 3 { n } else { 1 };
        }
        // x (the fastest-varying cell index) is cut four times finer: a row of cells is
        // contiguous in memory, and narrow cells let each particle scan only the x window that
        // its distance to the neighbouring row and layer leaves open.
        let n = (l[0] / (range / X_SUBDIVISION as f64)).floor() as usize;
        grid[0] = if n > 2 * X_SUBDIVISION { n } else { 1 };
        // z layers: a multiple of 4 so that slabs split evenly into two parities and again
        // between two threads; with fewer than 4 layers there is a single slab.
        if grid[2] >= 4 {
            grid[2] -= grid[2] % 4;
        }
        grid
    }

    /// Pair cutoff the list was made for.
    pub fn cutoff(&self) -> f64 {
        self.cutoff
    }

    /// Verlet skin.
    pub fn skin(&self) -> f64 {
        self.skin
    }

    /// Number of builds so far.
    pub fn rebuilds(&self) -> u64 {
        self.rebuilds
    }

    /// Cells per axis.
    pub fn grid(&self) -> [usize; 3] {
        self.grid
    }

    /// The slabs of the last build.
    pub fn slabs(&self) -> &[Slab] {
        &self.slabs
    }

    /// Storage indices of all particles, ordered by cell at the last build.
    pub fn cell_order(&self) -> &[u32] {
        &self.cell_order
    }

    /// Every stored pair (i, j) as storage indices, each pair once.
    pub fn pairs(&self) -> impl Iterator<Item = (usize, usize)> + '_ {
        self.slabs.iter().flat_map(move |slab| {
            self.cell_order[slab.members.clone()].iter().enumerate().flat_map(move |(k, &i)| {
                slab.neighbours[slab.offsets[k] as usize..slab.offsets[k + 1] as usize]
                    .iter()
                    .map(move |&j| (i as usize, j as usize))
            })
        })
    }

    /// Total number of stored pairs.
    pub fn pair_count(&self) -> usize {
        self.slabs.iter().map(|s| s.neighbours.len()).sum()
    }

    /// Bins the (wrapped) positions into cells and returns the storage indices ordered by
    /// (cell, tag), without building the pair lists. Used to re-sort particle storage for
    /// locality; the order depends only on positions and tags, not on the storage order before,
    /// so a run restored from a checkpoint re-sorts exactly as the original did.
    pub fn sort_order(&mut self, bx: &PeriodicBox, pos: &[[f64; 3]], tag: &[u32]) -> Vec<u32> {
        self.bin(bx, pos);
        let mut order = self.cell_order.clone();
        for c in 0..self.cell_start.len() - 1 {
            let (a, b) = (self.cell_start[c] as usize, self.cell_start[c + 1] as usize);
            order[a..b].sort_unstable_by_key(|&i| tag[i as usize]);
        }
        order
    }

    /// Sets the build counter (when a run is restored from a checkpoint).
    pub fn set_rebuilds(&mut self, n: u64) {
        self.rebuilds = n;
    }

    fn bin(&mut self, bx: &PeriodicBox, pos: &[[f64; 3]]) {
        let n_cells = self.grid.iter().product::<usize>();
        self.cell_of.resize(pos.len(), 0);
        let (grid, l) = (self.grid, bx.lengths());
        self.cell_of.par_iter_mut().zip(pos.par_iter()).with_min_len(4096).for_each(|(c, r)| {
            let mut idx = [0usize; 3];
            for k in 0..3 {
                idx[k] = ((r[k] / l[k] * grid[k] as f64) as usize).min(grid[k] - 1);
            }
            *c = ((idx[2] * grid[1] + idx[1]) * grid[0] + idx[0]) as u32;
        });
        // Stable counting sort by cell, in parallel over contiguous chunks of particles: each
        // chunk counts its cells, the slots of chunk c in cell k follow those of the chunks
        // before it, so the order is that of a serial stable sort whatever the chunking.
        let n = pos.len();
        // One chunk per thread (each holds a count per cell); the order does not depend on it.
        let chunk = n.div_ceil(rayon::current_num_threads()).max(4096);
        let cell_of = &self.cell_of;
        let mut counts: Vec<Vec<u32>> = cell_of
            .par_chunks(chunk)
            .map(|part| {
                let mut h = vec![0u32; n_cells];
                for &c in part {
                    h[c as usize] += 1;
                }
                h
            })
            .collect();
        self.cell_start.clear();
        self.cell_start.resize(n_cells + 1, 0);
        let mut total = 0u32;
        for c in 0..n_cells {
            self.cell_start[c] = total;
            for h in counts.iter_mut() {
                let k = h[c];
                h[c] = total;
                total += k;
            }
        }
        self.cell_start[n_cells] = total;
        self.cell_order.resize(n, 0);
        let out = &SharedSlots(self.cell_order.as_mut_ptr());
        cell_of.par_chunks(chunk).zip(counts.par_iter_mut()).enumerate().for_each(|(part_k, (part, next))| {
            for (k, &c) in part.iter().enumerate() {
                let slot = &mut next[c as usize];
                // SAFETY: the slots handed out are a permutation of 0..n (the prefix sums
                // above), so every write goes to its own element of cell_order.
                unsafe { *out.0.add(*slot as usize) = (part_k * chunk + k) as u32 };
                *slot += 1;
            }
        });
        let order = &self.cell_order;
        for (k, b) in self.binned.iter_mut().enumerate() {
            b.resize(pos.len(), 0.0);
            b.par_iter_mut().zip(order.par_iter()).with_min_len(4096).for_each(|(x, &i)| *x = pos[i as usize][k]);
        }
    }

    /// Rebuilds cells and pair lists from wrapped positions. For pairs where both
    /// `may_exclude[i]` and `may_exclude[j]` hold (storage indices), `excluded(i, j)` decides
    /// whether the pair is left out (beads of one rigid body, bonded pairs); `may_exclude` may
    /// be empty when nothing is excluded.
    pub fn build(
        &mut self,
        bx: &PeriodicBox,
        pos: &[[f64; 3]],
        may_exclude: &[bool],
        excluded: impl Fn(usize, usize) -> bool + Sync,
    ) {
        self.build_with(crate::cpu::simd(), bx, pos, may_exclude, excluded);
    }

    /// [`Self::build`] on the SIMD path `level`.
    pub(crate) fn build_with(
        &mut self,
        level: crate::cpu::Simd,
        bx: &PeriodicBox,
        pos: &[[f64; 3]],
        may_exclude: &[bool],
        excluded: impl Fn(usize, usize) -> bool + Sync,
    ) {
        self.bin(bx, pos);
        let [nx, ny, nz] = self.grid;
        let [lx, ly, lz] = bx.lengths();
        let exact_shifts = nx > 2 * X_SUBDIVISION && ny >= 3 && nz >= 3;
        let (wx, wy, wz) = (lx / nx as f64, ly / ny as f64, lz / nz as f64);
        let inv_wx = 1.0 / wx;
        let y_rows: Vec<Vec<(usize, f64)>> = (0..ny)
            .map(|y| match ny {
                1 => vec![(0, 0.0)],
                _ => {
                    let below = if y == 0 { (ny - 1, -ly) } else { (y - 1, 0.0) };
                    let above = if y == ny - 1 { (0, ly) } else { (y + 1, 0.0) };
                    vec![below, (y, 0.0), above]
                }
            })
            .collect();
        let n_slabs = self.slabs.len();
        let plan = BuildPlan {
            bx,
            cell_start: &self.cell_start,
            cell_order: &self.cell_order,
            cell_of: &self.cell_of,
            binned: &self.binned,
            grid: self.grid,
            widths: [wx, wy, wz],
            inv_wx,
            y_rows,
            layers_per_slab: nz / n_slabs,
            range2: (self.cutoff + self.skin).powi(2),
            exact_shifts,
            may_exclude,
            excluded,
        };
        self.slabs.par_iter_mut().enumerate().for_each(|(s, slab)| match level {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: the CPU has AVX-512 F and VL, BMI2 and POPCNT (`cpu::detected`).
            crate::cpu::Simd::Avx512 => unsafe { plan.fill_avx512(s, slab) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: the CPU has AVX2 and POPCNT (`cpu::detected`).
            crate::cpu::Simd::Avx2 => unsafe { plan.fill_avx2(s, slab) },
            _ => plan.fill::<PORTABLE>(s, slab),
        });
        self.pos_at_build.resize(pos.len(), [0.0; 3]);
        self.pos_at_build.par_iter_mut().zip(pos.par_iter()).with_min_len(4096).for_each(|(a, p)| *a = *p);
        self.rebuilds += 1;
    }

    /// Positions at the last build (for displacement checks).
    pub fn positions_at_build(&self) -> &[[f64; 3]] {
        &self.pos_at_build
    }

    /// Runs `task` on every slab such that tasks running at the same time never touch the same
    /// particle: first all even slabs (in parallel), then all odd ones. Results come back in
    /// slab order, so reductions over them are deterministic.
    pub fn phased<R: Send>(&self, task: impl Fn(&Slab) -> R + Sync) -> Vec<R> {
        self.phased_indexed(|_, slab| task(slab))
    }

    /// [`Self::phased`] with each slab's index.
    pub fn phased_indexed<R: Send>(&self, task: impl Fn(usize, &Slab) -> R + Sync) -> Vec<R> {
        let n = self.slabs.len();
        if n == 1 {
            return vec![task(0, &self.slabs[0])];
        }
        let run = |(k, slab): (usize, &Slab)| task(k, slab);
        let even: Vec<R> = self.slabs.par_iter().enumerate().step_by(2).map(run).collect();
        let odd: Vec<R> = self.slabs.par_iter().enumerate().skip(1).step_by(2).map(run).collect();
        let mut out = Vec::with_capacity(n);
        let (mut e, mut o) = (even.into_iter(), odd.into_iter());
        for s in 0..n {
            out.push(if s % 2 == 0 { e.next() } else { o.next() }.expect("slab result"));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::collections::HashSet;

    proptest! {
        #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

        /// The AVX-512 row scan keeps exactly the candidates, in the same order, that the
        /// portable one keeps (every length, so each tail mask), appending after what is there.
        #[cfg(target_arch = "x86_64")]
        #[test]
        fn avx512_row_scan_matches_portable(
            pts in prop::collection::vec(prop::array::uniform3(-2.0f64..2.0), 0..40),
            q in prop::array::uniform3(-1.0f64..1.0),
            k0 in 0usize..1000,
            range2 in 0.1f64..4.0,
        ) {
            if crate::cpu::detected() == crate::cpu::Simd::Avx512 {
                let xs: Vec<f64> = pts.iter().map(|p| p[0]).collect();
                let ys: Vec<f64> = pts.iter().map(|p| p[1]).collect();
                let zs: Vec<f64> = pts.iter().map(|p| p[2]).collect();
                let (mut a, mut b) = (vec![7u32, 9], vec![7u32, 9]);
                push_within(&mut a, q, &xs, &ys, &zs, k0, range2);
                // SAFETY: the CPU has AVX-512F, VL, BMI2 and POPCNT (checked above).
                unsafe { push_within_avx512(&mut b, q, &xs, &ys, &zs, k0, range2) };
                prop_assert_eq!(a, b);
            }
        }

        /// The AVX2 row scan keeps exactly the candidates, in the same order, that the portable
        /// one keeps (every length, so each tail mask), appending after what is there.
        #[cfg(target_arch = "x86_64")]
        #[test]
        fn avx2_row_scan_matches_portable(
            pts in prop::collection::vec(prop::array::uniform3(-2.0f64..2.0), 0..40),
            q in prop::array::uniform3(-1.0f64..1.0),
            k0 in 0usize..1000,
            range2 in 0.1f64..4.0,
        ) {
            if crate::cpu::detected() >= crate::cpu::Simd::Avx2 {
                let xs: Vec<f64> = pts.iter().map(|p| p[0]).collect();
                let ys: Vec<f64> = pts.iter().map(|p| p[1]).collect();
                let zs: Vec<f64> = pts.iter().map(|p| p[2]).collect();
                let (mut a, mut b) = (vec![7u32, 9], vec![7u32, 9]);
                push_within(&mut a, q, &xs, &ys, &zs, k0, range2);
                // SAFETY: the CPU has AVX2 and POPCNT (checked above).
                unsafe { push_within_avx2(&mut b, q, &xs, &ys, &zs, k0, range2) };
                prop_assert_eq!(a, b);
            }
        }

        /// The list holds exactly the pairs within cutoff + skin (each once) that brute force
        /// finds, in boxes from a single cell up to many, so every stencil path is exercised,
        /// with and without a Lees–Edwards offset; the portable and the SIMD builds agree.
        #[test]
        fn list_matches_brute_force(
            l in prop::array::uniform3(2.7f64..14.0),
            density in 0.5f64..3.5,
            seed in any::<u64>(),
            strain in prop_oneof![Just(0.0), -3.0f64..3.0],
        ) {
            let mut bx = PeriodicBox::new(l, 2.0).unwrap();
            bx.set_shear(strain, 0.0);
            let n = ((density * bx.volume()) as usize).min(3000);
            let mut state = seed | 1;
            let mut next = || {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                (state >> 11) as f64 / (1u64 << 53) as f64
            };
            let pos: Vec<[f64; 3]> = (0..n).map(|_| [next() * l[0], next() * l[1], next() * l[2]]).collect();
            let mut nl = NeighbourList::new(&bx, 1.0, 0.3);
            nl.build(&bx, &pos, &[], |_, _| false);
            // Every SIMD build this CPU has gives the portable one's slabs, in the same order.
            for level in crate::cpu::available() {
                let mut other = NeighbourList::new(&bx, 1.0, 0.3);
                other.build_with(level, &bx, &pos, &[], |_, _| false);
                for (a, b) in nl.slabs().iter().zip(other.slabs()) {
                    prop_assert_eq!(&a.members, &b.members);
                    prop_assert_eq!((&a.offsets, &a.neighbours, &a.plain), (&b.offsets, &b.neighbours, &b.plain));
                }
            }
            // A member marked plain meets every partner without a minimum image.
            for slab in nl.slabs() {
                prop_assert_eq!(slab.plain.len(), slab.members.len());
                for (k, &i) in nl.cell_order()[slab.members.clone()].iter().enumerate() {
                    if slab.plain[k] {
                        for &j in &slab.neighbours[slab.offsets[k] as usize..slab.offsets[k + 1] as usize] {
                            let (a, b) = (pos[i as usize], pos[j as usize]);
                            let d = [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
                            prop_assert_eq!(bx.minimum_image(d), d, "plain member {} and {}", i, j);
                        }
                    }
                }
            }
            let mut listed = HashSet::new();
            for (i, j) in nl.pairs() {
                prop_assert!(i != j);
                prop_assert!(listed.insert((i.min(j), i.max(j))), "pair ({}, {}) listed twice", i, j);
            }
            let mut expected = HashSet::new();
            for i in 0..n {
                for j in i + 1..n {
                    let d = bx.minimum_image([pos[i][0] - pos[j][0], pos[i][1] - pos[j][1], pos[i][2] - pos[j][2]]);
                    if d[0] * d[0] + d[1] * d[1] + d[2] * d[2] < 1.3 * 1.3 {
                        expected.insert((i, j));
                    }
                }
            }
            let missing: Vec<_> = expected.difference(&listed).take(5).collect();
            let extra: Vec<_> = listed.difference(&expected).take(5).collect();
            prop_assert!(missing.is_empty() && extra.is_empty(), "grid {:?}: missing {:?}, extra {:?}", nl.grid(), missing, extra);
        }
    }
}
