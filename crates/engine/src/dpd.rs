//! The Groot–Warren DPD pair force with per-type-pair A and γ.
//!
//! For a pair at distance r < rc, with r̂ pointing from j to i, w = 1 − r/rc:
//!
//! ```text
//! F_ij = [ A_ij w − γ_ij w² (r̂·v_ij) + σ_ij w θ_ij / √dt ] r̂,   σ_ij² = 2 γ_ij kBT,
//! U_ij = ½ A_ij rc w²   (energies in kBT, lengths in rc, times in τ0)
//! ```
//!
//! θ_ij comes from [`crate::noise::pair_noise`]. The three parts of the force are tallied
//! separately in the virial so that each contribution to the pressure tensor is available.
//! Under Lees–Edwards shear, r_ij is the sheared minimum image and v_ij the relative velocity of
//! that image pair, v_i − v_j − n_z u x̂ (n_z the image count across the sheared boundary, u the
//! velocity jump; the LAMMPS and HOOMD convention), so the dissipative force sees the flow.

#[cfg(target_arch = "x86_64")]
mod avx2;
#[cfg(target_arch = "x86_64")]
mod avx512;

use crate::cpu::{Simd, simd};
use crate::error::EngineError;
use crate::neighbour::NeighbourList;
use crate::neighbour::Slab;
use crate::noise::{LANES, pair_noise_lanes};
use crate::pbc::PeriodicBox;
use crate::shardlow::PairCache;
use crate::tensor::Sym3;

/// Pair coefficients for every pair of particle types.
#[derive(Clone, Debug)]
pub struct DpdForce {
    n_types: usize,
    cutoff: f64,
    kt: f64,
    a: Vec<f64>,
    gamma: Vec<f64>,
    sigma: Vec<f64>,
}

/// What one pair-force evaluation adds to the energy and the virial W = Σ_pairs r_ij ⊗ F_ij.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PairTally {
    /// Conservative potential energy Σ ½ A rc w².
    pub energy: f64,
    /// Virial of the conservative part.
    pub conservative: Sym3,
    /// Virial of the dissipative part.
    pub dissipative: Sym3,
    /// Virial of the random part.
    pub random: Sym3,
}

/// A [`PairTally`] kept in [`LANES`] partial sums, pair n of a batch going to lane n mod
/// LANES: the SIMD kernels add whole vectors, and every path sums in the same order.
#[derive(Clone, Copy, Debug, Default)]
#[repr(C, align(64))]
struct LaneTally {
    energy: [f64; LANES],
    /// xx, yy, zz, xy, xz, yz of the conservative, dissipative and random virials.
    virial: [[[f64; LANES]; 6]; 3],
}

impl LaneTally {
    /// Adds pair n's energy `e` and its virials s·d ⊗ d for s in `parts` (fc, fd, fr over r).
    #[inline(always)]
    fn add(&mut self, n: usize, d: [f64; 3], parts: [f64; 3], e: f64) {
        let l = n % LANES;
        self.energy[l] += e;
        for (v, s) in self.virial.iter_mut().zip(parts) {
            v[0][l] += s * d[0] * d[0];
            v[1][l] += s * d[1] * d[1];
            v[2][l] += s * d[2] * d[2];
            v[3][l] += s * d[0] * d[1];
            v[4][l] += s * d[0] * d[2];
            v[5][l] += s * d[1] * d[2];
        }
    }

    /// The lanes summed in lane order.
    fn total(&self) -> PairTally {
        let sum = |x: &[f64; LANES]| x.iter().fold(0.0, |a, b| a + b);
        let sym = |v: &[[f64; LANES]; 6]| Sym3(std::array::from_fn(|k| sum(&v[k])));
        PairTally {
            energy: sum(&self.energy),
            conservative: sym(&self.virial[0]),
            dissipative: sym(&self.virial[1]),
            random: sym(&self.virial[2]),
        }
    }
}

impl PairTally {
    fn add(&mut self, o: &PairTally) {
        self.energy += o.energy;
        self.conservative += o.conservative;
        self.dissipative += o.dissipative;
        self.random += o.random;
    }
}

/// Everything a pair-force evaluation reads.
pub struct PairInputs<'a> {
    /// The periodic box.
    pub bx: &'a PeriodicBox,
    /// Positions.
    pub pos: &'a [[f64; 3]],
    /// Velocities seen by the dissipative force.
    pub vel: &'a [[f64; 3]],
    /// Type of each particle.
    pub kind: &'a [u16],
    /// Tag of each particle (keys the pair noise).
    pub tag: &'a [u32],
    /// Step number (keys the pair noise).
    pub step: u64,
    /// Run seed (keys the pair noise).
    pub seed: u64,
    /// Time step (scales the random force by 1/√dt).
    pub dt: f64,
    /// Where to record the pairs within the cutoff for the thermostat sweep at the same
    /// positions ([`crate::shardlow::PairCache`]), if anywhere.
    pub record: Option<&'a PairCache>,
}

/// Raw force pointer shared by the slab tasks of one phase; see [`NeighbourList::phased`]
/// for why concurrent tasks never write the same element.
struct SharedForces(*mut [f64; 3]);
unsafe impl Sync for SharedForces {}
unsafe impl Send for SharedForces {}

impl DpdForce {
    /// Coefficients for `n_types` types, all A = γ = 0, at temperature `kt` and cutoff `cutoff`.
    pub fn new(n_types: usize, cutoff: f64, kt: f64) -> Result<Self, EngineError> {
        if !(cutoff > 0.0 && cutoff.is_finite()) {
            return Err(EngineError::invalid("cutoff", cutoff, "a positive finite length"));
        }
        if !(kt > 0.0 && kt.is_finite()) {
            return Err(EngineError::invalid("kT", kt, "a positive finite temperature"));
        }
        let n = n_types * n_types;
        Ok(Self { n_types, cutoff, kt, a: vec![0.0; n], gamma: vec![0.0; n], sigma: vec![0.0; n] })
    }

    /// Sets A and γ for the type pair (ti, tj), symmetrically.
    pub fn set_pair(&mut self, ti: usize, tj: usize, a: f64, gamma: f64) -> Result<(), EngineError> {
        if ti >= self.n_types || tj >= self.n_types {
            return Err(EngineError::invalid(
                "pair type",
                format!("({ti}, {tj})"),
                format!("type indices below {}", self.n_types),
            ));
        }
        if !a.is_finite() {
            return Err(EngineError::invalid(format!("A[{ti}][{tj}]"), a, "a finite repulsion"));
        }
        if !(gamma >= 0.0 && gamma.is_finite()) {
            return Err(EngineError::invalid(format!("gamma[{ti}][{tj}]"), gamma, "a finite friction γ ≥ 0"));
        }
        for (p, q) in [(ti, tj), (tj, ti)] {
            let k = p * self.n_types + q;
            self.a[k] = a;
            self.gamma[k] = gamma;
            self.sigma[k] = (2.0 * gamma * self.kt).sqrt();
        }
        Ok(())
    }

    /// Splits the thermostat between the pair force and a [`crate::shardlow::Sweep`]: the
    /// pairs of two types both marked in `swept` lose their dissipative and random forces in
    /// the copy returned, and their γ goes into the table returned (zero elsewhere).
    pub(crate) fn split_thermostat(&self, swept: &[bool]) -> (DpdForce, Vec<f64>) {
        assert_eq!(swept.len(), self.n_types);
        let mut forces = self.clone();
        let mut gamma = vec![0.0; self.gamma.len()];
        for ti in 0..self.n_types {
            for tj in 0..self.n_types {
                if swept[ti] && swept[tj] {
                    let k = ti * self.n_types + tj;
                    gamma[k] = self.gamma[k];
                    forces.gamma[k] = 0.0;
                    forces.sigma[k] = 0.0;
                }
            }
        }
        (forces, gamma)
    }

    /// Number of types.
    pub fn n_types(&self) -> usize {
        self.n_types
    }

    /// Interaction cutoff rc.
    pub fn cutoff(&self) -> f64 {
        self.cutoff
    }

    /// Thermostat temperature kBT.
    pub fn kt(&self) -> f64 {
        self.kt
    }

    /// A for a type pair.
    pub fn a(&self, ti: usize, tj: usize) -> f64 {
        self.a[ti * self.n_types + tj]
    }

    /// γ for a type pair.
    pub fn gamma(&self, ti: usize, tj: usize) -> f64 {
        self.gamma[ti * self.n_types + tj]
    }

    /// Adds the DPD forces of every listed pair to `force`; with `measure` it also returns the
    /// energy and the virial (otherwise a zero tally, and a faster loop).
    pub fn compute(&self, nl: &NeighbourList, inp: &PairInputs, force: &mut [[f64; 3]], measure: bool) -> PairTally {
        self.compute_with(simd(), nl, inp, force, measure)
    }

    /// [`Self::compute`] on the SIMD path `level`, which must not exceed what the CPU has.
    pub(crate) fn compute_with(
        &self,
        level: Simd,
        nl: &NeighbourList,
        inp: &PairInputs,
        force: &mut [[f64; 3]],
        measure: bool,
    ) -> PairTally {
        assert!(level <= crate::cpu::detected(), "SIMD level {level:?} not supported by this CPU");
        // The kernel reads without bounds checks; these are the facts it relies on. Neighbour
        // indices were below the particle count when the list was built, and the count is the same.
        let n = inp.pos.len();
        assert!(inp.vel.len() == n && inp.kind.len() == n && inp.tag.len() == n && force.len() == n);
        assert_eq!(nl.positions_at_build().len(), n, "the neighbour list is out of date");
        assert!(inp.kind.iter().all(|&t| (t as usize) < self.n_types), "particle type out of range");
        assert!(self.a.len() == self.n_types * self.n_types);
        let shared = SharedForces(force.as_mut_ptr());
        // The velocity correction across the sheared boundary is compiled in only when needed.
        let shear = inp.bx.shear_velocity() != 0.0;
        // Without a thermostat in the force (every γ zero: a conservative run, or one whose
        // thermostat is a separate sweep) the kernels skip the velocities and the noise.
        let thermo = self.gamma.iter().any(|&g| g != 0.0);
        let tally = |tallies: Vec<PairTally>| {
            let mut total = PairTally::default();
            for t in &tallies {
                total.add(t);
            }
            total
        };
        #[cfg(target_arch = "x86_64")]
        if level >= Simd::Avx2 && n < i32::MAX as usize / 3 {
            // Types widened to 32 bits, for gathers.
            let kinds: Vec<u32> = inp.kind.iter().map(|&k| u32::from(k)).collect();
            // The lane kernel of module `$m` with its const parameters chosen at run time.
            macro_rules! lane_kernel {
                ($m:ident) => {
                    tally(nl.phased(|slab| {
                        // SAFETY: the CPU has the module's instruction sets (`level` does not
                        // exceed what was detected), the facts above are checked, and 3 N < 2³¹.
                        unsafe {
                            match (measure, shear) {
                                (true, false) => {
                                    $m::slab_kernel::<true, false>(self, nl, slab, inp, &kinds, &shared, thermo)
                                }
                                (false, false) => {
                                    $m::slab_kernel::<false, false>(self, nl, slab, inp, &kinds, &shared, thermo)
                                }
                                (true, true) => {
                                    $m::slab_kernel::<true, true>(self, nl, slab, inp, &kinds, &shared, thermo)
                                }
                                (false, true) => {
                                    $m::slab_kernel::<false, true>(self, nl, slab, inp, &kinds, &shared, thermo)
                                }
                            }
                        }
                    }))
                };
            }
            return if level == Simd::Avx512 { lane_kernel!(avx512) } else { lane_kernel!(avx2) };
        }
        let tallies = nl.phased(|slab| match (measure, shear) {
            (true, false) => self.slab_kernel::<true, false>(nl, slab, inp, &shared, thermo),
            (false, false) => self.slab_kernel::<false, false>(nl, slab, inp, &shared, thermo),
            (true, true) => self.slab_kernel::<true, true>(nl, slab, inp, &shared, thermo),
            (false, true) => self.slab_kernel::<false, true>(nl, slab, inp, &shared, thermo),
        });
        tally(tallies)
    }

    /// Forces of one slab's pairs in batches of consecutive particles i holding at least
    /// [`BATCH`] pairs within the cutoff, in four passes per batch: (1) keep each i's
    /// neighbours within the cutoff (branch-free compaction) and gather what the force needs,
    /// (2) draw their noise `LANES` pairs at a time (the lanes stay full across particles),
    /// (3) evaluate the force magnitudes, (4) accumulate on each i and scatter to its partners.
    /// Every sum runs in the order of the list, so batching does not change a bit. Without
    /// `thermo` (every γ zero) only the conservative force is evaluated.
    #[inline(always)]
    fn slab_kernel<const MEASURE: bool, const SHEAR: bool>(
        &self,
        nl: &NeighbourList,
        slab: &Slab,
        inp: &PairInputs,
        shared: &SharedForces,
        thermo: bool,
    ) -> PairTally {
        let rc = self.cutoff;
        let rc2 = rc * rc;
        let inv_rc = 1.0 / rc;
        let inv_sqrt_dt = 1.0 / inp.dt.sqrt();
        let u_shear = inp.bx.shear_velocity();
        let nt = self.n_types;
        let order = &nl.cell_order()[slab.members.clone()];
        let mut lanes = LaneTally::default();
        let max_nbrs = slab.offsets.windows(2).map(|w| (w[1] - w[0]) as usize).max().unwrap_or(0);
        // A batch stops growing once it holds BATCH pairs; its last particle may add up to
        // max_nbrs (all written, not all kept), and pass 2 reads LANES past the end.
        let mut sc = Scratch::new(BATCH + max_nbrs + LANES);
        // The batch's particles i with pairs, each with the end of its pairs in the scratch.
        let mut segments: Vec<(usize, usize)> = Vec::with_capacity(BATCH);
        let (pos, vel, kind, tag) = (inp.pos, inp.vel, inp.kind, inp.tag);
        let mut next = 0;
        while next < order.len() {
            // Pass 1: compaction of the pairs within the cutoff, particle after particle.
            segments.clear();
            let mut m = 0;
            while next < order.len() && m < BATCH {
                let k = next;
                next += 1;
                let i = order[k] as usize;
                let pi = pos[i];
                let nbrs = &slab.neighbours[slab.offsets[k] as usize..slab.offsets[k + 1] as usize];
                let start = m;
                // The same loop twice: for a particle whose partners all lie in the box's own
                // image (most of them) r_i − r_j is already the minimum image.
                macro_rules! compact {
                    ($separation:expr) => {
                        for &j in nbrs {
                            // SAFETY: neighbour indices are below the particle count (checked
                            // in `compute`), and m < BATCH + (neighbours of i seen so far) ≤ the
                            // scratch length.
                            unsafe {
                                let pj = *pos.get_unchecked(j as usize);
                                let (d, nz): ([f64; 3], f64) =
                                    $separation([pi[0] - pj[0], pi[1] - pj[1], pi[2] - pj[2]]);
                                let r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
                                *sc.j.get_unchecked_mut(m) = j;
                                if SHEAR {
                                    *sc.ux.get_unchecked_mut(m) = nz * u_shear;
                                }
                                *sc.dx.get_unchecked_mut(m) = d[0];
                                *sc.dy.get_unchecked_mut(m) = d[1];
                                *sc.dz.get_unchecked_mut(m) = d[2];
                                *sc.r2.get_unchecked_mut(m) = r2;
                                m += (r2 < rc2 && r2 > 0.0) as usize;
                            }
                        }
                    };
                }
                if slab.plain[k] {
                    compact!(|d| (d, 0.0));
                } else {
                    compact!(|d| inp.bx.minimum_image_with_count(d));
                }
                if m > start {
                    segments.push((i, m));
                }
            }
            if m == 0 {
                continue;
            }
            if let Some(cache) = inp.record {
                let ux = SHEAR.then(|| &sc.ux[..m]);
                cache.record(nl, slab, &segments, &sc.j[..m], [&sc.dx[..m], &sc.dy[..m], &sc.dz[..m]], &sc.r2[..m], ux);
            }
            let (js, dx, dy, dz) = (&sc.j[..m], &sc.dx[..m], &sc.dy[..m], &sc.dz[..m]);
            let (ev, aa, gg, ss) = (&mut sc.ev[..m], &mut sc.a[..m], &mut sc.g[..m], &mut sc.s[..m]);
            let (lo, hi) = (&mut sc.lo[..m], &mut sc.hi[..m]);
            let mut first = 0;
            for &(i, end) in segments.iter().filter(|_| thermo) {
                let vi = vel[i];
                let ti = kind[i] as usize * nt;
                let tag_i = tag[i];
                for n in first..end {
                    // SAFETY: n < end ≤ m; neighbour indices and types were checked in
                    // `compute`; t < n_types².
                    unsafe {
                        let j = *js.get_unchecked(n) as usize;
                        let vj = *vel.get_unchecked(j);
                        // The x velocity of j's image across the sheared boundary.
                        let vjx = if SHEAR { vj[0] + *sc.ux.get_unchecked(n) } else { vj[0] };
                        *ev.get_unchecked_mut(n) = dx.get_unchecked(n) * (vi[0] - vjx)
                            + dy.get_unchecked(n) * (vi[1] - vj[1])
                            + dz.get_unchecked(n) * (vi[2] - vj[2]);
                        let t = ti + *kind.get_unchecked(j) as usize;
                        *aa.get_unchecked_mut(n) = *self.a.get_unchecked(t);
                        *gg.get_unchecked_mut(n) = *self.gamma.get_unchecked(t);
                        *ss.get_unchecked_mut(n) = *self.sigma.get_unchecked(t);
                        let tag_j = *tag.get_unchecked(j);
                        *lo.get_unchecked_mut(n) = tag_i.min(tag_j);
                        *hi.get_unchecked_mut(n) = tag_i.max(tag_j);
                    }
                }
                first = end;
            }
            // Pass 2: noise, LANES pairs at a time (the scratch has LANES spare entries).
            for c in (0..m).step_by(LANES).filter(|_| thermo) {
                let lo: &[u32; LANES] = sc.lo[c..c + LANES].try_into().expect("lane chunk");
                let hi: &[u32; LANES] = sc.hi[c..c + LANES].try_into().expect("lane chunk");
                let out: &mut [f64; LANES] = (&mut sc.theta[c..c + LANES]).try_into().expect("lane chunk");
                pair_noise_lanes(inp.seed, inp.step, lo, hi, out);
            }
            if !thermo {
                // Only A is needed: its gather (the thermostat's loop above does it too).
                let mut first = 0;
                for &(i, end) in &segments {
                    let ti = kind[i] as usize * nt;
                    for n in first..end {
                        sc.a[n] = self.a[ti + kind[sc.j[n] as usize] as usize];
                    }
                    first = end;
                }
            }
            // Pass 3: force magnitudes over r, (fc, fd, fr)/r.
            let (r2s, ev, aa, gg, ss, th) =
                (&sc.r2[..m], &sc.ev[..m], &sc.a[..m], &sc.g[..m], &sc.s[..m], &sc.theta[..m]);
            let (fx, fy, fz) = (&mut sc.fx[..m], &mut sc.fy[..m], &mut sc.fz[..m]);
            for n in 0..m {
                let r = r2s[n].sqrt();
                let inv_r = 1.0 / r;
                let w = 1.0 - r * inv_rc;
                let fc = aa[n] * w * inv_r;
                let (fd, fr) = if thermo {
                    (-gg[n] * w * w * ev[n] * inv_r * inv_r, ss[n] * w * th[n] * inv_sqrt_dt * inv_r)
                } else {
                    (0.0, 0.0)
                };
                let d = [sc.dx[n], sc.dy[n], sc.dz[n]];
                let s = fc + fd + fr;
                (fx[n], fy[n], fz[n]) = (s * d[0], s * d[1], s * d[2]);
                if MEASURE {
                    lanes.add(n, d, [fc, fd, fr], 0.5 * aa[n] * rc * w * w);
                }
            }
            // Pass 4: accumulation on each i and scatter to its partners.
            scatter(&segments, &sc.j[..m], [&sc.fx[..m], &sc.fy[..m], &sc.fz[..m]], shared);
        }
        lanes.total()
    }
}

/// Pairs within the cutoff that a kernel batch collects before drawing their noise.
const BATCH: usize = 64;

/// The last pass of every kernel: the force vectors `f` of a batch's pairs (partner `js[n]`)
/// summed on each particle i of `segments` (i with the end of its pairs) and subtracted from
/// its partners, in list order.
#[inline(always)]
fn scatter(segments: &[(usize, usize)], js: &[u32], f: [&[f64]; 3], shared: &SharedForces) {
    let out = shared.0;
    let mut first = 0;
    for &(i, end) in segments {
        let mut fi = [0.0f64; 3];
        for n in first..end {
            let fv = [f[0][n], f[1][n], f[2][n]];
            fi[0] += fv[0];
            fi[1] += fv[1];
            fi[2] += fv[2];
            // SAFETY: j is below the particle count (checked in `compute`) and lies in this
            // slab or the next one (see `neighbour`), which no concurrently running task of the
            // same phase touches.
            unsafe {
                let fj = &mut *out.add(js[n] as usize);
                fj[0] -= fv[0];
                fj[1] -= fv[1];
                fj[2] -= fv[2];
            }
        }
        // SAFETY: i belongs to this slab.
        unsafe {
            let fi_out = &mut *out.add(i);
            fi_out[0] += fi[0];
            fi_out[1] += fi[1];
            fi_out[2] += fi[2];
        }
        first = end;
    }
}

/// Per-slab work arrays of the AVX2 and AVX-512 kernels: one entry per pair within the cutoff
/// of the current batch (plus a vector's worth of slack, since every store writes whole
/// vectors).
#[cfg(target_arch = "x86_64")]
struct LaneScratch {
    j: Vec<u32>,
    tag_i: Vec<u32>,
    row_i: Vec<u32>,
    vi: [Vec<f64>; 3],
    ux: Vec<f64>,
    d: [Vec<f64>; 3],
    r2: Vec<f64>,
    f: [Vec<f64>; 3],
}

#[cfg(target_arch = "x86_64")]
impl LaneScratch {
    fn new(n: usize) -> Self {
        let z = || vec![0.0; n];
        Self {
            j: vec![0; n],
            tag_i: vec![0; n],
            row_i: vec![0; n],
            vi: [z(), z(), z()],
            ux: z(),
            d: [z(), z(), z()],
            r2: z(),
            f: [z(), z(), z()],
        }
    }
}

/// Per-slab work arrays of the kernel, one entry per neighbour of the current particle.
struct Scratch {
    j: Vec<u32>,
    ux: Vec<f64>,
    dx: Vec<f64>,
    dy: Vec<f64>,
    dz: Vec<f64>,
    r2: Vec<f64>,
    ev: Vec<f64>,
    a: Vec<f64>,
    g: Vec<f64>,
    s: Vec<f64>,
    lo: Vec<u32>,
    hi: Vec<u32>,
    theta: Vec<f64>,
    fx: Vec<f64>,
    fy: Vec<f64>,
    fz: Vec<f64>,
}

impl Scratch {
    fn new(n: usize) -> Self {
        let z = vec![0.0; n];
        Self {
            j: vec![0; n],
            ux: z.clone(),
            dx: z.clone(),
            dy: z.clone(),
            dz: z.clone(),
            r2: z.clone(),
            ev: z.clone(),
            a: z.clone(),
            g: z.clone(),
            s: z.clone(),
            lo: vec![0; n],
            hi: vec![0; n],
            theta: z.clone(),
            fx: z.clone(),
            fy: z.clone(),
            fz: z,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::noise::pair_noise;

    /// The slab kernel against a plain O(N²) loop over all pairs: forces, energy and the three
    /// virials agree to round-off; its SIMD paths agree with it bit for bit.
    #[test]
    fn kernel_matches_all_pairs_reference() {
        check_against_reference(0.0, 0.0, true);
    }

    /// As above without a thermostat in the force (every γ zero, as the Shardlow integrator's
    /// free pairs have): the kernels' conservative-only path, sheared.
    #[test]
    fn conservative_kernel_matches_all_pairs_reference() {
        check_against_reference(0.37, 0.8, false);
    }

    /// As above in a Lees–Edwards box: the sheared minimum image and the relative velocity of
    /// the image pair (v_i − v_j − n_z u x̂) in the dissipative force.
    #[test]
    fn sheared_kernel_matches_all_pairs_reference() {
        check_against_reference(0.37, 0.8, true);
    }

    fn check_against_reference(strain: f64, rate: f64, thermostat: bool) {
        let mut bx = PeriodicBox::new([6.3, 7.1, 8.4], 2.0).unwrap();
        bx.set_shear(strain, rate);
        let n = 1200;
        let mut state = 88172645463325252u64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let l = bx.lengths();
        let pos: Vec<[f64; 3]> = (0..n).map(|_| [next() * l[0], next() * l[1], next() * l[2]]).collect();
        let vel: Vec<[f64; 3]> = (0..n).map(|_| [next() - 0.5, next() - 0.5, next() - 0.5]).collect();
        let kind: Vec<u16> = (0..n).map(|i| (i % 3 == 0) as u16).collect();
        let tag: Vec<u32> = (0..n as u32).map(|t| (t * 7 + 3) % n as u32).collect();
        let mut dpd = DpdForce::new(2, 1.0, 1.0).unwrap();
        let g = if thermostat { 1.0 } else { 0.0 };
        dpd.set_pair(0, 0, 25.0, 4.5 * g).unwrap();
        dpd.set_pair(0, 1, 27.0, 3.0 * g).unwrap();
        dpd.set_pair(1, 1, 30.0, 6.0 * g).unwrap();
        let mut nl = NeighbourList::new(&bx, 1.0, 0.3);
        nl.build(&bx, &pos, &[], |_, _| false);
        let inp = PairInputs {
            bx: &bx,
            pos: &pos,
            vel: &vel,
            kind: &kind,
            tag: &tag,
            step: 12345,
            seed: 99,
            dt: 0.01,
            record: None,
        };
        let mut force = vec![[0.0; 3]; n];
        let tally = dpd.compute_with(Simd::Portable, &nl, &inp, &mut force, true);
        // Every SIMD path this CPU has gives the portable kernel's numbers to the last bit.
        for level in [Simd::Avx2, Simd::Avx512].into_iter().filter(|&l| l <= crate::cpu::detected()) {
            let mut f_simd = vec![[0.0; 3]; n];
            let t_simd = dpd.compute_with(level, &nl, &inp, &mut f_simd, true);
            let bits = |f: &[[f64; 3]]| f.iter().flatten().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert!(bits(&f_simd) == bits(&force), "{level:?} forces differ from the portable kernel's");
            assert_eq!(t_simd.energy.to_bits(), tally.energy.to_bits(), "{level:?} energy");
            for (a, b) in [
                (t_simd.conservative, tally.conservative),
                (t_simd.dissipative, tally.dissipative),
                (t_simd.random, tally.random),
            ] {
                assert!(a.0.iter().zip(&b.0).all(|(x, y)| x.to_bits() == y.to_bits()), "{level:?} virial");
            }
        }

        let mut f_ref = vec![[0.0f64; 3]; n];
        let mut t_ref = PairTally::default();
        for i in 0..n {
            for j in i + 1..n {
                let (d, nz) =
                    bx.minimum_image_with_count([pos[i][0] - pos[j][0], pos[i][1] - pos[j][1], pos[i][2] - pos[j][2]]);
                let r = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
                if r >= 1.0 {
                    continue;
                }
                let e = d.map(|x| x / r);
                let w = 1.0 - r;
                let vij =
                    [vel[i][0] - vel[j][0] - nz * bx.shear_velocity(), vel[i][1] - vel[j][1], vel[i][2] - vel[j][2]];
                let ev: f64 = (0..3).map(|c| e[c] * vij[c]).sum();
                let (ti, tj) = (kind[i] as usize, kind[j] as usize);
                let fc = dpd.a(ti, tj) * w;
                let fd = -dpd.gamma(ti, tj) * w * w * ev;
                let fr = (2.0 * dpd.gamma(ti, tj)).sqrt() * w * pair_noise(99, 12345, tag[i], tag[j]) / 0.01f64.sqrt();
                for c in 0..3 {
                    f_ref[i][c] += (fc + fd + fr) * e[c];
                    f_ref[j][c] -= (fc + fd + fr) * e[c];
                }
                t_ref.energy += 0.5 * dpd.a(ti, tj) * w * w;
                t_ref.conservative.add_outer(d, fc / r);
                t_ref.dissipative.add_outer(d, fd / r);
                t_ref.random.add_outer(d, fr / r);
            }
        }
        for i in 0..n {
            for c in 0..3 {
                assert!(
                    (force[i][c] - f_ref[i][c]).abs() < 1e-9 * (1.0 + f_ref[i][c].abs()),
                    "particle {i}: {:?} vs {:?}",
                    force[i],
                    f_ref[i]
                );
            }
        }
        assert!((tally.energy - t_ref.energy).abs() < 1e-9 * t_ref.energy);
        for (a, b) in [
            (tally.conservative, t_ref.conservative),
            (tally.dissipative, t_ref.dissipative),
            (tally.random, t_ref.random),
        ] {
            for k in 0..6 {
                assert!((a.0[k] - b.0[k]).abs() < 1e-8 * (1.0 + b.0[k].abs()), "virial {a:?} vs {b:?}");
            }
        }
    }
}
