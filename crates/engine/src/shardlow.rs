//! The DPD thermostat as a splitting step of its own (Shardlow 2003; Peters 2004): before each
//! velocity-Verlet step of the conservative forces, every pair within the cutoff has the
//! component of its relative velocity along r̂ updated by the exact solution of its pairwise
//! Ornstein–Uhlenbeck process, one pair after another.
//!
//! For a pair at distance r < rc (r̂ from j to i, w = 1 − r/rc, reduced mass μ = m_i m_j /
//! (m_i + m_j), u = r̂·v_ij with v_ij the relative velocity of the image pair, as the pair force
//! sees it under Lees–Edwards shear):
//!
//! ```text
//! du = −(γ w²/μ) u dt + (σ w/μ) dW,  σ² = 2 γ kBT   (the DPD dissipative and random forces)
//! u' = c u + √((1 − c²) kBT/μ) θ,    c = exp(−γ w² dt/μ)
//! v_i += (μ/m_i) (u' − u) r̂,   v_j −= (μ/m_j) (u' − u) r̂
//! ```
//!
//! with θ of zero mean and unit variance ([`crate::noise::pair_noise`], keyed by the step). Each
//! update conserves momentum exactly and keeps ⟨u²⟩ = kBT/μ whatever dt, so the thermostat adds
//! no time-step error of its own to the kinetic temperature: what remains is the conservative
//! dynamics' (the Groot–Warren integrator's dissipative force sees a lagged velocity, and its
//! temperature rises with dt). Pairs run in the neighbour list's order within a slab, and slabs
//! of one parity at once ([`NeighbourList::phased`]): the result is the same for any thread
//! count. The impulses' virial Σ r_ij ⊗ Δp_ij / dt is tallied (split into its dissipative part,
//! μ (c − 1) u, and its random part) so that the pressure tensor keeps the thermostat's stress.
//!
//! Units: lengths in rc, energies in kBT, times in τ0, masses in m.

use crate::cpu::Simd;
use crate::neighbour::{NeighbourList, Slab};
use crate::noise::{LANES, pair_noise_lanes};
use crate::pbc::PeriodicBox;
use crate::tensor::Sym3;

/// The pairs the sweep thermostats and their coefficients.
#[derive(Clone, Debug)]
pub struct Sweep {
    n_types: usize,
    cutoff: f64,
    kt: f64,
    /// γ per type pair (0 for pairs left to the pair force).
    gamma: Vec<f64>,
    /// 1/m per type.
    inv_mass: Vec<f64>,
}

/// What the sweep adds to the virial W = Σ r_ij ⊗ Δp_ij / dt.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SweepTally {
    /// Virial of the dissipative part of the impulses.
    pub dissipative: Sym3,
    /// Virial of the random part of the impulses.
    pub random: Sym3,
}

/// Which of the neighbour list's pairs a sweep updates: all of them (one process), or on a
/// rank of a decomposed run, whose storage holds its `n` owned particles first and then
/// ghosts, the pairs of two owned particles or those of an owned particle and a ghost (swept
/// at different stages, so that no two ranks update one particle at once:
/// [`crate::domain::Decomposed`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SweepPart<'a> {
    /// Every pair of the list.
    All,
    /// The pairs of two particles stored below `n`.
    Inner(usize),
    /// The pairs of one particle stored below `owned` and one at or above it, looked for in
    /// the rows `rows` marks only (an owned particle's row may be skipped when it cannot hold
    /// such a pair).
    Crossing {
        /// The owned particles' count.
        owned: usize,
        /// Per stored particle, whether its row is searched.
        rows: &'a [bool],
    },
}

impl SweepPart<'_> {
    /// For the particle stored at `i`: `None` if none of its pairs is taken, else
    /// `Some((n, below))`, taking a partner j exactly when (j < n) == below.
    #[inline(always)]
    fn rule(self, i: usize) -> Option<(usize, bool)> {
        match self {
            Self::All => Some((usize::MAX, true)),
            Self::Inner(n) => (i < n).then_some((n, true)),
            Self::Crossing { owned, rows } => rows[i].then_some((owned, i >= owned)),
        }
    }
}

/// Everything one sweep reads besides the velocities it updates.
pub struct SweepInputs<'a> {
    /// The periodic box (with its Lees–Edwards state at the sweep's step).
    pub bx: &'a PeriodicBox,
    /// Positions.
    pub pos: &'a [[f64; 3]],
    /// Type of each particle.
    pub kind: &'a [u16],
    /// Tag of each particle (keys the noise).
    pub tag: &'a [u32],
    /// Step number (keys the noise).
    pub step: u64,
    /// Run seed (keys the noise).
    pub seed: u64,
    /// Time step (τ0).
    pub dt: f64,
}

/// Raw velocity pointer shared by the slab tasks of one phase; tasks running together never
/// touch the same particle ([`NeighbourList::phased`]).
struct SharedVelocities(*mut [f64; 3]);
unsafe impl Sync for SharedVelocities {}
unsafe impl Send for SharedVelocities {}

impl Sweep {
    /// A sweep over the type pairs with `gamma[ti * n_types + tj] > 0` at temperature `kt`
    /// within `cutoff`, for particles of masses `masses` (per type).
    pub fn new(gamma: Vec<f64>, masses: &[f64], cutoff: f64, kt: f64) -> Self {
        let n_types = masses.len();
        assert_eq!(gamma.len(), n_types * n_types, "one γ per type pair");
        Self { n_types, cutoff, kt, gamma, inv_mass: masses.iter().map(|m| 1.0 / m).collect() }
    }

    /// Whether some type pair is thermostatted by the sweep.
    pub fn is_active(&self) -> bool {
        self.gamma.iter().any(|&g| g > 0.0)
    }

    /// Updates `vel` pair by pair over the pairs `part` selects; returns the impulses' virial
    /// when `measure` (else zeros). With `found` (and `part` = [`SweepPart::All`]), the pairs
    /// within the cutoff that the pair kernel recorded at these positions and this list
    /// ([`PairCache`]) are taken instead of searched for again; the result is the same to the
    /// last bit.
    #[allow(clippy::too_many_arguments)]
    pub fn apply(
        &self,
        level: Simd,
        nl: &NeighbourList,
        inp: &SweepInputs,
        vel: &mut [[f64; 3]],
        measure: bool,
        found: Option<&PairCache>,
        part: SweepPart<'_>,
    ) -> SweepTally {
        let n = inp.pos.len();
        assert!(inp.kind.len() == n && inp.tag.len() == n && vel.len() == n);
        assert_eq!(nl.positions_at_build().len(), n, "the neighbour list is out of date");
        assert!(inp.kind.iter().all(|&t| (t as usize) < self.n_types), "particle type out of range");
        if let Some(c) = found {
            assert_eq!(part, SweepPart::All, "the pair cache holds every pair");
            assert_eq!(c.slabs.len(), nl.slabs().len(), "the pair cache is of another list");
            // The sweep trusts the recorded partners to lie in the slab or the next and below N:
            // the kernel found them in this list, built for this many particles.
            assert_eq!(c.particles, n, "the pair cache is of another list");
        }
        let shared = SharedVelocities(vel.as_mut_ptr());
        let avx2 = level >= Simd::Avx2 && crate::cpu::detected() >= Simd::Avx2;
        let tallies = nl.phased_indexed(|k, slab| {
            let cached = found.map(|c| c.slabs[k].lock().expect("pair cache"));
            let cached = cached.as_deref();
            // The selection is compiled out of the one-process sweep (every pair).
            let filter = part != SweepPart::All;
            macro_rules! slab {
                ($m:literal, $f:literal) => {{
                    #[cfg(target_arch = "x86_64")]
                    if avx2 {
                        // SAFETY: AVX2 was detected on this CPU.
                        return unsafe { self.slab_avx2::<$m, $f>(slab, nl, inp, &shared, cached, part) };
                    }
                    self.slab::<$m, false, $f>(slab, nl, inp, &shared, cached, part)
                }};
            }
            match (measure, filter) {
                (true, true) => slab!(true, true),
                (true, false) => slab!(true, false),
                (false, true) => slab!(false, true),
                (false, false) => slab!(false, false),
            }
        });
        let mut total = SweepTally::default();
        for t in &tallies {
            total.dissipative += t.dissipative;
            total.random += t.random;
        }
        total
    }

    /// [`Self::slab`] compiled for AVX2 (no fused multiply-add is formed, so the results are
    /// the baseline build's, bit for bit).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn slab_avx2<const MEASURE: bool, const FILTER: bool>(
        &self,
        slab: &Slab,
        nl: &NeighbourList,
        inp: &SweepInputs,
        shared: &SharedVelocities,
        cached: Option<&SlabPairs>,
        part: SweepPart<'_>,
    ) -> SweepTally {
        self.slab::<MEASURE, true, FILTER>(slab, nl, inp, shared, cached, part)
    }

    /// One slab's pairs (those `part` takes; `FILTER` false for every pair), particle by
    /// particle in cell order, each particle's pairs in list order: (1) its partners within the
    /// cutoff, recorded by the pair kernel (`cached`) or found here (branch-free compaction, in
    /// batches of at least [`BATCH`] pairs), then per batch (2) their coefficients by type and
    /// noise keys, (3) each pair's decay c and noise amplitude, which depend on the geometry
    /// only (vectorised), (4) the noise, [`LANES`] pairs at a time, (5) the velocity updates,
    /// one pair after another. Neither the batching nor the source of the pairs changes a
    /// result: the updates run in the same order.
    #[inline(always)]
    fn slab<const MEASURE: bool, const AVX2: bool, const FILTER: bool>(
        &self,
        slab: &Slab,
        nl: &NeighbourList,
        inp: &SweepInputs,
        shared: &SharedVelocities,
        cached: Option<&SlabPairs>,
        part: SweepPart<'_>,
    ) -> SweepTally {
        let mut tally = SweepTally::default();
        let max_nbrs = slab.offsets.windows(2).map(|w| (w[1] - w[0]) as usize).max().unwrap_or(0);
        // A batch stops growing once it holds BATCH pairs; its last particle may add up to
        // max_nbrs (all written, not all kept), and pass 4 reads LANES past the end.
        let len = BATCH + max_nbrs + LANES;
        let mut work = Work::new(len);
        if let Some(c) = cached {
            // The record in batches of whole particles holding at least BATCH pairs.
            let (mut s0, mut from) = (0, 0);
            while s0 < c.segments.len() {
                let mut s1 = s0;
                while s1 < c.segments.len() && c.segments[s1].1 - from < BATCH {
                    s1 += 1;
                }
                let s1 = (s1 + 1).min(c.segments.len());
                let to = c.segments[s1 - 1].1;
                self.batch::<MEASURE, AVX2>(c, &c.segments[s0..s1], from, to, inp, shared, &mut work, &mut tally);
                (s0, from) = (s1, to);
            }
            return tally;
        }
        let rc = self.cutoff;
        let rc2 = rc * rc;
        let u_shear = inp.bx.shear_velocity();
        let order = &nl.cell_order()[slab.members.clone()];
        let mut found = SlabPairs::with_len(len);
        let mut next = 0;
        while next < order.len() {
            // Pass 1.
            found.segments.clear();
            let mut m = 0;
            while next < order.len() && m < BATCH {
                let k = next;
                next += 1;
                let i = order[k] as usize;
                let Some((n_below, below)) = (if FILTER { part.rule(i) } else { Some((usize::MAX, true)) }) else {
                    continue;
                };
                let pi = inp.pos[i];
                let nbrs = &slab.neighbours[slab.offsets[k] as usize..slab.offsets[k + 1] as usize];
                let start = m;
                // The same loop twice: for a particle whose partners all lie in the box's own
                // image (most of them) r_i − r_j is already the minimum image.
                macro_rules! compact {
                    ($separation:expr) => {
                        for &j in nbrs {
                            // SAFETY: neighbour indices are below the particle count (checked
                            // in `apply`), and m < BATCH + (neighbours of i seen so far) ≤ the
                            // scratch length.
                            unsafe {
                                let pj = *inp.pos.get_unchecked(j as usize);
                                let (d, nz): ([f64; 3], f64) =
                                    $separation([pi[0] - pj[0], pi[1] - pj[1], pi[2] - pj[2]]);
                                let r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
                                *found.j.get_unchecked_mut(m) = j;
                                *found.d[0].get_unchecked_mut(m) = d[0];
                                *found.d[1].get_unchecked_mut(m) = d[1];
                                *found.d[2].get_unchecked_mut(m) = d[2];
                                *found.r2.get_unchecked_mut(m) = r2;
                                *found.ux.get_unchecked_mut(m) = nz * u_shear;
                                m += (r2 < rc2 && r2 > 0.0 && (!FILTER || ((j as usize) < n_below) == below)) as usize;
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
                    found.segments.push((i, m));
                }
            }
            if m > 0 {
                self.batch::<MEASURE, AVX2>(&found, &found.segments, 0, m, inp, shared, &mut work, &mut tally);
            }
        }
        tally
    }

    /// Passes 2–5 of [`Self::slab`] over the pairs `from..to` of `pairs`, those of the
    /// particles `segments` (with the ends of their pairs in `pairs`).
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn batch<const MEASURE: bool, const AVX2: bool>(
        &self,
        pairs: &SlabPairs,
        segments: &[(usize, usize)],
        from: usize,
        to: usize,
        inp: &SweepInputs,
        shared: &SharedVelocities,
        w: &mut Work,
        tally: &mut SweepTally,
    ) {
        let nt = self.n_types;
        let m = to - from;
        let inv_rc = 1.0 / self.cutoff;
        let v = shared.0;
        // Pass 2. A pair the sweep leaves to the pair force has γ = 0, hence c = 1 and no
        // impulse.
        let mut first = from;
        for &(i, end) in segments {
            let ti = inp.kind[i] as usize * nt;
            let im_i = self.inv_mass[inp.kind[i] as usize];
            let tag_i = inp.tag[i];
            for n in first..end {
                let j = pairs.j[n] as usize;
                let kind_j = inp.kind[j] as usize;
                let q = n - from;
                w.g[q] = self.gamma[ti + kind_j];
                w.im_i[q] = im_i;
                w.im_j[q] = self.inv_mass[kind_j];
                let tag_j = inp.tag[j];
                w.lo[q] = tag_i.min(tag_j);
                w.hi[q] = tag_i.max(tag_j);
            }
            first = end;
        }
        // Pass 3.
        w.coefficients(
            m,
            [&pairs.d[0][from..to], &pairs.d[1][from..to], &pairs.d[2][from..to]],
            &pairs.r2[from..to],
            inv_rc,
            inp.dt,
            self.kt,
        );
        // Pass 4.
        for c in (0..m).step_by(LANES) {
            let l: &[u32; LANES] = w.lo[c..c + LANES].try_into().expect("lane chunk");
            let h: &[u32; LANES] = w.hi[c..c + LANES].try_into().expect("lane chunk");
            let out: &mut [f64; LANES] = (&mut w.theta[c..c + LANES]).try_into().expect("lane chunk");
            #[cfg(target_arch = "x86_64")]
            if AVX2 {
                // SAFETY: AVX2 is only requested by the AVX2 entry point, called after
                // detecting the feature.
                unsafe { crate::noise::pair_noise_lanes_avx2(inp.seed, inp.step, l, h, out) };
                continue;
            }
            pair_noise_lanes(inp.seed, inp.step, l, h, out);
        }
        // Pass 5.
        let mut first = from;
        for &(i, end) in segments {
            // SAFETY: i and its partners are below the particle count (checked in `apply`)
            // and belong to this slab or the next, which no task running at the same time
            // touches; no partner is i itself.
            let mut vi = unsafe { *v.add(i) };
            for n in first..end {
                let q = n - from;
                let e = [w.e[0][q], w.e[1][q], w.e[2][q]];
                let (im_i, im_j) = (w.im_i[q], w.im_j[q]);
                let vj = unsafe { &mut *v.add(pairs.j[n] as usize) };
                let u = e[0] * (vi[0] - vj[0] - pairs.ux[n]) + e[1] * (vi[1] - vj[1]) + e[2] * (vi[2] - vj[2]);
                let (dp_d, dp_r) = (w.kd[q] * u, w.kr[q] * w.theta[q]);
                let dp = dp_d + dp_r;
                for c in 0..3 {
                    vi[c] += dp * im_i * e[c];
                    vj[c] -= dp * im_j * e[c];
                }
                if MEASURE {
                    // r_ij ⊗ Δp r̂ / dt = (Δp / (r dt)) r_ij ⊗ r_ij.
                    let d = [pairs.d[0][n], pairs.d[1][n], pairs.d[2][n]];
                    tally.dissipative.add_outer(d, dp_d * w.per[q]);
                    tally.random.add_outer(d, dp_r * w.per[q]);
                }
            }
            // SAFETY: as above.
            unsafe { *v.add(i) = vi };
            first = end;
        }
    }
}

/// Pairs within the cutoff that a batch collects before its vectorised passes.
const BATCH: usize = 64;

/// The pairs within the cutoff of one slab, particle by particle in cell order, each
/// particle's in list order: what the sweep needs of the geometry.
#[derive(Clone, Debug, Default)]
pub struct SlabPairs {
    /// Each particle with pairs (storage index) and the end of its pairs.
    pub segments: Vec<(usize, usize)>,
    /// Partners (storage indices).
    pub j: Vec<u32>,
    /// r_i − r_j, minimum image.
    pub d: [Vec<f64>; 3],
    /// |r_i − r_j|².
    pub r2: Vec<f64>,
    /// The x velocity of j's image across the sheared boundary, n_z u.
    pub ux: Vec<f64>,
}

impl SlabPairs {
    fn with_len(n: usize) -> Self {
        let z = || vec![0.0; n];
        Self { segments: Vec::new(), j: vec![0; n], d: [z(), z(), z()], r2: z(), ux: z() }
    }

    fn clear(&mut self) {
        self.segments.clear();
        self.j.clear();
        for d in &mut self.d {
            d.clear();
        }
        self.r2.clear();
        self.ux.clear();
    }
}

/// The pairs within the cutoff that the pair kernel found at the current positions, slab by
/// slab in its order, so that the sweep at the same positions and list (the next step's first
/// stage) need not search for them again. Filled by the kernel through
/// [`crate::dpd::PairInputs::record`], sealed with the step and list build it holds for.
#[derive(Debug, Default)]
pub struct PairCache {
    slabs: Vec<std::sync::Mutex<SlabPairs>>,
    key: Option<(u64, u64)>,
    /// The particle count of the list the kernel read the pairs from (its partners lie below it).
    particles: usize,
}

impl PairCache {
    /// Empties the cache for a list of `n_slabs` slabs, before the kernel fills it.
    pub fn prepare(&mut self, n_slabs: usize) {
        self.slabs.resize_with(n_slabs, Default::default);
        for s in &mut self.slabs {
            s.get_mut().expect("pair cache").clear();
        }
        self.key = None;
    }

    /// Marks the cache as holding the pairs of step `step` at list build `build`, a list of
    /// `particles` particles.
    pub fn seal(&mut self, step: u64, build: u64, particles: usize) {
        self.key = Some((step, build));
        self.particles = particles;
    }

    /// Whether the cache holds the pairs of step `step` at list build `build`.
    pub fn holds(&self, step: u64, build: u64) -> bool {
        self.key == Some((step, build))
    }

    /// Appends one kernel batch of slab `slab`: its particles with their pair ends (in the
    /// batch) and the pairs' partners, separations, squared distances and image velocities
    /// (`ux`, or zeros without shear).
    #[allow(clippy::too_many_arguments)]
    pub fn record(
        &self,
        nl: &NeighbourList,
        slab: &Slab,
        segments: &[(usize, usize)],
        j: &[u32],
        d: [&[f64]; 3],
        r2: &[f64],
        ux: Option<&[f64]>,
    ) {
        let k = (slab as *const Slab as usize - nl.slabs().as_ptr() as usize) / std::mem::size_of::<Slab>();
        assert!(std::ptr::eq(&nl.slabs()[k], slab), "a slab of another list");
        let mut s = self.slabs[k].lock().expect("pair cache");
        let base = s.j.len();
        s.segments.extend(segments.iter().map(|&(i, end)| (i, base + end)));
        s.j.extend_from_slice(j);
        for (to, from) in s.d.iter_mut().zip(d) {
            to.extend_from_slice(from);
        }
        s.r2.extend_from_slice(r2);
        match ux {
            Some(ux) => s.ux.extend_from_slice(ux),
            None => {
                let n = s.j.len();
                s.ux.resize(n, 0.0);
            }
        }
    }
}

/// Per-batch work arrays of the sweep, one entry per pair (and [`LANES`] spare).
struct Work {
    e: [Vec<f64>; 3],
    g: Vec<f64>,
    im_i: Vec<f64>,
    im_j: Vec<f64>,
    kd: Vec<f64>,
    kr: Vec<f64>,
    per: Vec<f64>,
    lo: Vec<u32>,
    hi: Vec<u32>,
    theta: Vec<f64>,
}

impl Work {
    /// Pass 3 of the sweep over the first `m` pairs (separations `d`, squared distances `r2`):
    /// unit vectors, the dissipative factor μ (c − 1) and the noise amplitude
    /// μ √((1 − c²) kBT/μ), and 1/(r dt) for the virial. Every slice is cut to `m` first, so
    /// that the loop runs without bounds checks and vectorises.
    #[inline(always)]
    fn coefficients(&mut self, m: usize, d: [&[f64]; 3], r2: &[f64], inv_rc: f64, dt: f64, kt: f64) {
        let (r2, im_i, im_j, g) = (&r2[..m], &self.im_i[..m], &self.im_j[..m], &self.g[..m]);
        let (d0, d1, d2) = (&d[0][..m], &d[1][..m], &d[2][..m]);
        let [e0, e1, e2] = &mut self.e;
        let (e0, e1, e2) = (&mut e0[..m], &mut e1[..m], &mut e2[..m]);
        let (kd, kr, per) = (&mut self.kd[..m], &mut self.kr[..m], &mut self.per[..m]);
        let inv_dt = 1.0 / dt;
        for n in 0..m {
            let r = r2[n].sqrt();
            let inv_r = 1.0 / r;
            let w = 1.0 - r * inv_rc;
            let mu = 1.0 / (im_i[n] + im_j[n]);
            let c = exp_neg(g[n] * w * w * dt / mu);
            e0[n] = d0[n] * inv_r;
            e1[n] = d1[n] * inv_r;
            e2[n] = d2[n] * inv_r;
            kd[n] = mu * (c - 1.0);
            kr[n] = ((1.0 - c) * (1.0 + c) * kt * mu).sqrt();
            per[n] = inv_r * inv_dt;
        }
    }

    fn new(n: usize) -> Self {
        let z = || vec![0.0; n];
        Self {
            e: [z(), z(), z()],
            g: z(),
            im_i: z(),
            im_j: z(),
            kd: z(),
            kr: z(),
            per: z(),
            lo: vec![0; n],
            hi: vec![0; n],
            theta: z(),
        }
    }
}

/// e^(−a) for a ≥ 0 (to a relative 2·10⁻¹⁵; 0 below e^−700) in plain arithmetic that the
/// compiler can vectorise, unlike a call of `f64::exp`: e^−a = 2^k e^r with k the integer
/// nearest −a/ln 2, |r| ≤ ln 2 / 2, e^r by its Taylor series to r¹³, and 2^k built from its
/// bits.
#[inline(always)]
fn exp_neg(a: f64) -> f64 {
    const LOG2E: f64 = std::f64::consts::LOG2_E;
    // ln 2 in two parts (Cody–Waite), the first exact in few bits, so that k ln 2 is exact.
    const LN2_HI: f64 = 0.693_147_180_369_123_8;
    const LN2_LO: f64 = 1.908_214_929_270_587_7e-10;
    // 1.5 · 2^52: adding it rounds to an integer held in the low bits of the sum.
    const ROUND: f64 = 6_755_399_441_055_744.0;
    let x = -a.min(700.0);
    let t = x * LOG2E + ROUND;
    let k = t - ROUND;
    let r = (x - k * LN2_HI) - k * LN2_LO;
    // Horner on 1/n!, n = 13 … 0.
    let mut p = 1.0 / 6_227_020_800.0;
    for f in
        [479_001_600.0, 39_916_800.0, 3_628_800.0, 362_880.0, 40_320.0, 5_040.0, 720.0, 120.0, 24.0, 6.0, 2.0, 1.0, 1.0]
    {
        p = p * r + 1.0 / f;
    }
    // 2^k: the low 12 bits of t's bits hold k (mod 4096); k + 1023 ∈ [1, 2046] here.
    let two_k = f64::from_bits(t.to_bits().wrapping_add(1023) << 52);
    p * two_k
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exp_neg_matches_the_library_exponential() {
        let mut worst: f64 = 0.0;
        for k in 0..200_000 {
            let a = 700.0 * (k as f64 / 200_000.0).powi(3);
            let want = (-a).exp();
            worst = worst.max(((exp_neg(a) - want) / want).abs());
        }
        assert!(worst < 2e-15, "worst relative error {worst:e}");
        assert_eq!(exp_neg(0.0), 1.0);
        assert!(exp_neg(1e6) < 1e-303 && exp_neg(1e6) > 0.0);
    }
}
