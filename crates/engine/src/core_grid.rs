//! The excluded-volume cores at work: each step, the particles near the bodies' cores
//! ([`Core`]) are found on a grid of the box and pushed out by the core's law, the body taking
//! −F at the nearest point of its axis and the torque.
//!
//! Seen as a pair force between the particle and the body's centre of mass, the push's virial
//! is (r − R_com) ⊗ F (symmetrised): the molecular virial, as the rigid-body correction makes
//! the bead forces'. [`CoreGrid`] finds the particles near each core in O(N) a step.

use crate::body_core::Core;
use crate::pbc::PeriodicBox;
use crate::rigid::{RigidBody, cross};
use crate::tensor::Sym3;
use rayon::prelude::*;

type Vec3 = [f64; 3];

/// A core placed in space for one step: its ends, its first end wrapped into the box, its axis
/// vector, that end relative to the body's centre of mass, and the law.
#[derive(Clone, Copy)]
struct Placed<'a> {
    body: u32,
    /// The ends, unwrapped (for the test of how far the core moved).
    ends: [Vec3; 2],
    start: Vec3,
    axis: Vec3,
    axis2: f64,
    start_from_com: Vec3,
    core: &'a Core,
}

/// One particle inside a core: storage index, body, force on the particle, lever arm of the
/// reaction about the body's centre, the particle relative to the body's centre, energy.
struct Hit {
    index: usize,
    body: u32,
    force: Vec3,
    lever: Vec3,
    from_com: Vec3,
    energy: f64,
}

/// What one evaluation of the cores gave besides the forces.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CoreTally {
    /// Virial Σ (r − R_com) ⊗ F, symmetrised (the molecular virial of the wall forces).
    pub virial: Sym3,
    /// Energy (kBT).
    pub energy: f64,
    /// Particles inside some core.
    pub inside: usize,
}

/// The edge a grid cell aims at (rc): finer cells send fewer particles to the distance test
/// (only those in cells that can reach a core), coarser ones mark faster. At least the padding
/// the look-up needs (particles stray up to half a skin outside the box between rebuilds).
const CELL: f64 = 0.5;

/// How far the cores may move (their ends, plus the Lees–Edwards offset's change) before the
/// grid is marked again (rc): the cells are marked for a reach this much larger, so between
/// markings every particle inside a core is still in a cell listed for it. A body of hundreds
/// of beads moves about 0.002 rc a step at dt = 0.04, so a marking lasts tens of steps, while
/// the cells listed reach little beyond the first layer of fluid outside a shell.
const MARGIN: f64 = 0.1;

/// Particles per parallel task of the look-up.
const CHUNK: usize = 1024;

/// A grid over the box, one cell wider on every side (the padding holds the images of the
/// cells across each face, so a particle slightly outside the box needs no wrapping), that
/// lists per cell the cores that can reach into it: scratch kept between steps by whoever
/// evaluates the cores, marked again when the cores have moved farther than a margin (0.1 rc).
#[derive(Clone, Debug, Default)]
pub struct CoreGrid {
    /// Cells along each axis inside the box (the padded grid has two more).
    n: [usize; 3],
    /// n + 2 per axis, as floats (the look-up's bounds) and as the index strides.
    padded: Vec3,
    stride: [usize; 3],
    edge: Vec3,
    inverse: Vec3,
    /// Per padded cell, the start of its run in `bodies` (one more entry than cells).
    start: Vec<u32>,
    bodies: Vec<u32>,
    /// One bit per padded cell: whether any core can reach into it.
    occupied: Vec<u64>,
    /// (cell, body) pairs of the marking, and per cell the last body marked in it.
    marks: Vec<(u32, u32)>,
    last: Vec<u32>,
    /// The box lengths, the Lees–Edwards offset and each core's body and unwrapped ends at
    /// the last marking.
    marked_box: Vec3,
    marked_offset: f64,
    marked_ends: Vec<(u32, [Vec3; 2])>,
}

impl CoreGrid {
    /// Adds the core forces on the particles at `pos` (+ `origin`: a domain's frame) with the
    /// bodies `body` (`crate::NO_BODY` for free particles) into `force`, and returns each
    /// body's reaction (force, torque; six values per body, zero for bodies without a core)
    /// and the tally. A body's own members are never pushed by its core. Hits are summed in
    /// storage order, so the result does not depend on the thread count.
    pub fn compute(
        &mut self,
        bx: &PeriodicBox,
        bodies: &[RigidBody],
        pos: &[Vec3],
        origin: Vec3,
        body: &[u32],
        force: &mut [Vec3],
    ) -> (Vec<f64>, CoreTally) {
        let mut reaction = vec![0.0; 6 * bodies.len()];
        let placed: Vec<Placed> = bodies.iter().enumerate().filter_map(|(k, b)| place(bx, k, b)).collect();
        if placed.is_empty() {
            return (reaction, CoreTally::default());
        }
        if self.stale(bx, &placed) {
            self.mark(bx, &placed);
        }
        let grid = &*self;
        let by_body: Vec<usize> = {
            let mut v = vec![usize::MAX; bodies.len()];
            for (k, c) in placed.iter().enumerate() {
                v[c.body as usize] = k;
            }
            v
        };
        let (placed, by_body) = (&placed, &by_body);
        let chunks: Vec<Vec<Hit>> = pos
            .par_chunks(CHUNK)
            .enumerate()
            .map(|(c, chunk)| {
                let mut found = Vec::new();
                for (j, r) in chunk.iter().enumerate() {
                    let i = c * CHUNK + j;
                    let r: Vec3 = std::array::from_fn(|k| r[k] + origin[k]);
                    let cell = grid.cell_of(bx, r);
                    // Most cells reach no core: one bit each, a table that stays in cache.
                    if grid.occupied[cell / 64] & (1 << (cell % 64)) == 0 {
                        continue;
                    }
                    let (from, to) = (grid.start[cell] as usize, grid.start[cell + 1] as usize);
                    for &b in &grid.bodies[from..to] {
                        if b != body[i]
                            && let Some(h) = hit(bx, &placed[by_body[b as usize]], i, r)
                        {
                            found.push(h);
                        }
                    }
                }
                found
            })
            .collect();
        let hits: Vec<Hit> = chunks.into_iter().flatten().collect();
        let mut tally = CoreTally { inside: hits.len(), ..CoreTally::default() };
        for h in &hits {
            let (f, t) = reaction.split_at_mut(6 * h.body as usize).1.split_at_mut(3);
            let torque = cross(h.lever, h.force);
            for k in 0..3 {
                force[h.index][k] += h.force[k];
                f[k] -= h.force[k];
                t[k] -= torque[k];
            }
            tally.virial.add_sym_outer(h.from_com, h.force);
            tally.energy += h.energy;
        }
        (reaction, tally)
    }

    /// The padded cell of a point: directly when it lies within one cell of the box (as
    /// every particle between rebuilds does), else after wrapping it into the box.
    #[inline]
    fn cell_of(&self, bx: &PeriodicBox, r: Vec3) -> usize {
        // (r + e)/e ≥ 0 inside the padding, where truncation is the floor.
        let c: [f64; 3] = std::array::from_fn(|k| (r[k] + self.edge[k]) * self.inverse[k]);
        // Non-short-circuit: six compares without branches.
        let inside = (c[0] >= 0.0)
            & (c[0] < self.padded[0])
            & (c[1] >= 0.0)
            & (c[1] < self.padded[1])
            & (c[2] >= 0.0)
            & (c[2] < self.padded[2]);
        let c: [usize; 3] = if inside {
            // SAFETY: each value was just checked to lie in [0, n + 2), where truncation to an
            // integer is exact and in range (Rust's checked cast costs several instructions
            // more, on every particle every step).
            c.map(|x| unsafe { x.to_int_unchecked::<u32>() } as usize)
        } else {
            let w = bx.wrapped(r);
            std::array::from_fn(|k| ((w[k] * self.inverse[k]) as usize).min(self.n[k] - 1) + 1)
        };
        (c[2] * self.stride[1] + c[1]) * self.stride[0] + c[0]
    }

    /// Whether the grid must be marked again: another box or set of cores, or a core end (or
    /// the Lees–Edwards offset) moved more than [`MARGIN`] since the last marking. Any point of
    /// an axis moves at most as far as the farther of its ends.
    fn stale(&self, bx: &PeriodicBox, placed: &[Placed]) -> bool {
        if self.marked_box != bx.lengths() || self.marked_ends.len() != placed.len() {
            return true;
        }
        let lx = bx.lengths()[0];
        let d = bx.shear_offset() - self.marked_offset;
        let slide = (d - lx * (d / lx).round()).abs();
        placed.iter().zip(&self.marked_ends).any(|(c, (body, ends))| {
            let moved = c.ends.iter().zip(ends).map(|(a, b)| dot(sub(*a, *b), sub(*a, *b)).sqrt()).fold(0.0, f64::max);
            c.body != *body || moved + slide > MARGIN
        })
    }

    /// Lists, per padded cell, the cores whose capsule can reach into it: the cells of each
    /// capsule's bounding box whose centre lies within the radius plus half the cell's
    /// diagonal of the axis, at every image inside the padded grid (rows in another z period
    /// shifted along x by the Lees–Edwards offset).
    fn mark(&mut self, bx: &PeriodicBox, placed: &[Placed]) {
        let l = bx.lengths();
        self.n = std::array::from_fn(|k| ((l[k] / CELL).floor() as usize).max(1));
        self.edge = std::array::from_fn(|k| l[k] / self.n[k] as f64);
        self.inverse = self.edge.map(|e| 1.0 / e);
        self.padded = self.n.map(|n| (n + 2) as f64);
        self.stride = self.n.map(|n| n + 2);
        let n = self.n.map(|x| x as i64);
        let e = self.edge;
        let reach_pad = 0.5 * (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt() + MARGIN;
        let offset = bx.shear_offset();
        self.marked_box = l;
        self.marked_offset = offset;
        self.marked_ends = placed.iter().map(|c| (c.body, c.ends)).collect();
        // The images j + p·n of the unwrapped cell index j that fall in the padded range
        // [−1, n], with their period p.
        let images = |j: i64, n: i64| {
            let base = j.rem_euclid(n);
            let p = j.div_euclid(n);
            [(base, p), (base - n, p + 1), (base + n, p - 1)].into_iter().filter(move |&(b, _)| (-1..=n).contains(&b))
        };
        self.marks.clear();
        let cells = (self.n[0] + 2) * (self.n[1] + 2) * (self.n[2] + 2);
        self.last.clear();
        self.last.resize(cells, u32::MAX);
        for c in placed {
            let end = add(c.start, c.axis);
            let reach = c.core.radius + reach_pad;
            let lo: Vec3 = std::array::from_fn(|k| c.start[k].min(end[k]) - reach);
            let hi: Vec3 = std::array::from_fn(|k| c.start[k].max(end[k]) + reach);
            let cells = |k: usize, lo: f64, hi: f64| (lo / e[k]).floor() as i64..=(hi / e[k]).floor() as i64;
            for iz in cells(2, lo[2], hi[2]) {
                let zc = (iz as f64 + 0.5) * e[2];
                for (jz, pz) in images(iz, n[2]) {
                    // A row whose image is `pz` periods down holds the points shifted by pz
                    // times the offset along x: its cell jx covers unwrapped x from
                    // jx·e + pz·offset, in the body's frame of unwrapped coordinates.
                    let shift = pz as f64 * offset;
                    for iy in cells(1, lo[1], hi[1]) {
                        let yc = (iy as f64 + 0.5) * e[1];
                        // The row's line along x comes nearest the axis where its (y, z)
                        // projection does: a row farther than the reach holds no cell.
                        let (dy, dz) = (yc - c.start[1], zc - c.start[2]);
                        let (ay, az) = (c.axis[1], c.axis[2]);
                        let a2 = ay * ay + az * az;
                        let t = if a2 > 0.0 { ((dy * ay + dz * az) / a2).clamp(0.0, 1.0) } else { 0.0 };
                        if (dy - t * ay).powi(2) + (dz - t * az).powi(2) > reach * reach {
                            continue;
                        }
                        let ys = images(iy, n[1]);
                        // The cells within reach along the row are one run around the cell of
                        // that nearest point (the distance to a segment is convex).
                        let within = |ix: i64| {
                            let centre = [(ix as f64 + 0.5) * e[0] + shift, yc, zc];
                            segment_distance2(sub(centre, c.start), c.axis, c.axis2) <= reach * reach
                        };
                        let nearest = (((c.start[0] + t * c.axis[0] - shift) / e[0]).floor()) as i64;
                        let (mut first, mut last) = (nearest, nearest);
                        while within(first - 1) {
                            first -= 1;
                        }
                        while within(last + 1) {
                            last += 1;
                        }
                        // The nearest cell's centre may itself lie just beyond the reach.
                        for ix in first..=last {
                            if !within(ix) {
                                continue;
                            }
                            for (jy, _) in ys.clone() {
                                for (jx, _) in images(ix, n[0]) {
                                    let cell = (((jz + 1) * (n[1] + 2) + jy + 1) * (n[0] + 2) + jx + 1) as usize;
                                    // A capsule nearly as long as the box could reach a padded
                                    // cell from two unwrapped ones: list it once.
                                    if self.last[cell] != c.body {
                                        self.last[cell] = c.body;
                                        self.marks.push((cell as u32, c.body));
                                    }
                                }
                            }
                        }
                    }
                }
            }
        }
        // A counting sort by cell, stable: each cell's cores in body order.
        self.start.clear();
        self.start.resize(cells + 1, 0);
        self.occupied.clear();
        self.occupied.resize(cells.div_ceil(64), 0);
        for &(cell, _) in &self.marks {
            self.start[cell as usize + 1] += 1;
            self.occupied[cell as usize / 64] |= 1 << (cell % 64);
        }
        for k in 0..cells {
            self.start[k + 1] += self.start[k];
        }
        self.bodies.clear();
        self.bodies.resize(self.marks.len(), u32::MAX);
        let mut fill = self.start.clone();
        for &(cell, body) in &self.marks {
            let at = &mut fill[cell as usize];
            self.bodies[*at as usize] = body;
            *at += 1;
        }
    }
}

/// The core of body `k` placed in space, or None without one.
fn place<'a>(bx: &PeriodicBox, k: usize, b: &'a RigidBody) -> Option<Placed<'a>> {
    let core = b.core.as_ref()?;
    let [a, e] = core.ends.map(|x| b.offset_in_space(x));
    let start_unwrapped = add(b.com, a);
    let axis = sub(e, a);
    Some(Placed {
        body: k as u32,
        ends: [start_unwrapped, add(b.com, e)],
        start: bx.wrapped(start_unwrapped),
        axis,
        axis2: dot(axis, axis),
        start_from_com: a,
        core,
    })
}

/// The push of core `c` on the particle `i` at `r`, if it is inside.
#[inline]
fn hit(bx: &PeriodicBox, c: &Placed, i: usize, r: Vec3) -> Option<Hit> {
    let d = bx.minimum_image(sub(r, c.start));
    let t = if c.axis2 > 0.0 { (dot(d, c.axis) / c.axis2).clamp(0.0, 1.0) } else { 0.0 };
    let q: Vec3 = std::array::from_fn(|k| d[k] - t * c.axis[k]);
    let dist2 = dot(q, q);
    let radius = c.core.radius;
    if dist2 >= radius * radius {
        return None;
    }
    let dist = dist2.sqrt();
    let normal = if dist > 1e-12 * radius { q.map(|x| x / dist) } else { perpendicular(c.axis) };
    let (f, energy) = c.core.push(radius - dist);
    let lever: Vec3 = std::array::from_fn(|k| c.start_from_com[k] + t * c.axis[k]);
    Some(Hit { index: i, body: c.body, force: normal.map(|x| f * x), lever, from_com: add(lever, q), energy })
}

/// The squared distance from the point `d` (relative to a segment's start) to the segment
/// `axis` (with |axis|² = `axis2`).
#[inline]
fn segment_distance2(d: Vec3, axis: Vec3, axis2: f64) -> f64 {
    let t = if axis2 > 0.0 { (dot(d, axis) / axis2).clamp(0.0, 1.0) } else { 0.0 };
    let q: Vec3 = std::array::from_fn(|k| d[k] - t * axis[k]);
    dot(q, q)
}

/// A unit vector perpendicular to `v` (any one, chosen the same way every time): the way out
/// for a particle exactly on the axis.
fn perpendicular(v: Vec3) -> Vec3 {
    let k = (0..3).min_by(|&a, &b| v[a].abs().total_cmp(&v[b].abs())).unwrap_or(0);
    let mut e = [0.0; 3];
    e[k] = 1.0;
    let p = cross(v, e);
    let n = dot(p, p).sqrt();
    if n > 0.0 { p.map(|x| x / n) } else { e }
}

fn add(a: Vec3, b: Vec3) -> Vec3 {
    std::array::from_fn(|k| a[k] + b[k])
}

fn sub(a: Vec3, b: Vec3) -> Vec3 {
    std::array::from_fn(|k| a[k] - b[k])
}

fn dot(a: Vec3, b: Vec3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::NO_BODY;

    /// A rod of beads along x centred in a box of 10, with a core of radius 1 on its axis.
    fn rod() -> RigidBody {
        let positions: Vec<Vec3> = (0..5).map(|k| [3.0 + k as f64, 5.0, 5.0]).collect();
        let mut b = RigidBody::new((0..5).collect(), &positions, &[1.0; 5]).unwrap();
        let ends = [[4.0, 5.0, 5.0], [6.0, 5.0, 5.0]].map(|e| b.offset_in_body(e));
        b.core = Some(Core::new(ends, 1.0, 0.25, 40.0).unwrap());
        b
    }

    fn evaluate(bx: &PeriodicBox, b: &RigidBody, r: Vec3) -> (Vec3, Vec<f64>, CoreTally) {
        let mut force = vec![[0.0; 3]];
        let (reaction, tally) =
            CoreGrid::default().compute(bx, std::slice::from_ref(b), &[r], [0.0; 3], &[NO_BODY], &mut force);
        (force[0], reaction, tally)
    }

    #[test]
    fn the_push_follows_the_law_and_the_body_takes_the_reaction() {
        let bx = PeriodicBox::cubic(10.0, 2.0).unwrap();
        let b = rod();
        // Depth 0.1 below the cylinder's surface: a ramp force 40 · 0.1/0.25 = 16 along +y.
        let (f, reaction, tally) = evaluate(&bx, &b, [5.5, 5.9, 5.0]);
        assert!((f[1] - 16.0).abs() < 1e-9 && f[0].abs() < 1e-12 && f[2].abs() < 1e-12, "{f:?}");
        assert!((tally.energy - 0.5 * 40.0 * 0.01 / 0.25).abs() < 1e-9);
        assert!((reaction[1] + 16.0).abs() < 1e-9);
        // The reaction acts at the axis point (5.5, 5, 5): 0.5 from the centre along x, so the
        // torque about the centre is (0.5, 0, 0) × (0, −16, 0) = (0, 0, −8).
        assert!((reaction[5] + 8.0).abs() < 1e-9, "{reaction:?}");
        // The virial of the pair (particle, centre of mass): (r − R) ⊗ F with r − R = (0.5, 0.9,
        // 0), symmetrised: yy = 0.9 · 16, xy = ½ · 0.5 · 16.
        let w = tally.virial.0;
        assert!((w[1] - 14.4).abs() < 1e-9 && (w[3] - 4.0).abs() < 1e-9, "{w:?}");
        assert!(w[0].abs() < 1e-12 && w[2].abs() < 1e-12 && w[4].abs() < 1e-12 && w[5].abs() < 1e-12, "{w:?}");
        // Deep inside, in a cap: the full strength, and U = F_max (δ − w/2).
        let (f, _, tally) = evaluate(&bx, &b, [6.5, 5.0, 5.0]);
        assert!((f[0] - 40.0).abs() < 1e-9, "{f:?}");
        assert!((tally.energy - 40.0 * (0.5 - 0.125)).abs() < 1e-9);
        // Outside: nothing.
        let (f, reaction, tally) = evaluate(&bx, &b, [5.0, 6.01, 5.0]);
        assert_eq!((f, tally.inside), ([0.0; 3], 0));
        assert!(reaction.iter().all(|&x| x == 0.0));
    }

    #[test]
    fn the_force_is_minus_the_gradient_of_the_energy() {
        let bx = PeriodicBox::cubic(10.0, 2.0).unwrap();
        let b = rod();
        for r in [[5.2, 5.3, 5.6], [6.4, 5.2, 4.9], [4.1, 4.5, 5.3]] {
            let (f, _, _) = evaluate(&bx, &b, r);
            for k in 0..3 {
                let h = 1e-6;
                let mut up = r;
                up[k] += h;
                let mut down = r;
                down[k] -= h;
                let grad = (evaluate(&bx, &b, up).2.energy - evaluate(&bx, &b, down).2.energy) / (2.0 * h);
                assert!((f[k] + grad).abs() < 1e-5, "at {r:?}, axis {k}: force {} against −dU {}", f[k], -grad);
            }
        }
    }

    #[test]
    fn a_core_reaches_across_a_sheared_boundary() {
        // The rod near the top of a sheared box: a particle wrapped to the bottom, whose image
        // is shifted by the Lees–Edwards offset, is still found inside.
        let mut bx = PeriodicBox::cubic(10.0, 2.0).unwrap();
        bx.set_shear(0.33, 0.0);
        let positions: Vec<Vec3> = (0..5).map(|k| [3.0 + k as f64, 5.0, 9.8]).collect();
        let mut b = RigidBody::new((0..5).collect(), &positions, &[1.0; 5]).unwrap();
        b.core =
            Some(Core::new([[4.0, 5.0, 9.8], [6.0, 5.0, 9.8]].map(|e| b.offset_in_body(e)), 1.0, 0.25, 40.0).unwrap());
        // The point (5, 5, 10.3) is (5 − 3.3, 5, 0.3) in the box.
        let (f, _, tally) = evaluate(&bx, &b, [5.0 - 3.3, 5.0, 0.3]);
        assert_eq!(tally.inside, 1);
        assert!((f[2] - 40.0).abs() < 1e-9, "{f:?}");
    }

    #[test]
    fn a_core_that_moved_since_the_grid_was_marked_is_still_found() {
        // One grid kept across evaluations, as a simulation keeps it: the rod moves a little
        // (within the marking's margin: the grid is reused) and far (it is marked again), and a
        // particle just inside its new surface, outside the old one, is pushed each time.
        let bx = PeriodicBox::cubic(10.0, 2.0).unwrap();
        let mut b = rod();
        let mut grid = CoreGrid::default();
        let mut push = |b: &RigidBody, r: Vec3| {
            let mut force = vec![[0.0; 3]];
            grid.compute(&bx, std::slice::from_ref(b), &[r], [0.0; 3], &[NO_BODY], &mut force).1.inside
        };
        assert_eq!(push(&b, [5.0, 7.0, 5.0]), 0);
        for shift in [0.08, 1.3, 0.05] {
            b.com[1] += shift;
            let surface = b.com[1] + 1.0;
            assert_eq!(push(&b, [5.0, surface - 0.02, 5.0]), 1, "after a move of {shift}");
            assert_eq!(push(&b, [5.0, surface + 0.02, 5.0]), 0);
        }
    }

    #[test]
    fn members_are_not_pushed_by_their_own_core() {
        let bx = PeriodicBox::cubic(10.0, 2.0).unwrap();
        let b = rod();
        let mut force = vec![[0.0; 3]; 2];
        let (_, tally) = CoreGrid::default().compute(
            &bx,
            std::slice::from_ref(&b),
            &[[5.0, 5.2, 5.0], [5.0, 5.2, 5.0]],
            [0.0; 3],
            &[0, NO_BODY],
            &mut force,
        );
        assert_eq!(tally.inside, 1);
        assert_eq!(force[0], [0.0; 3]);
    }
}
