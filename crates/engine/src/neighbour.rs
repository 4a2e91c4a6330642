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
//! The list is rebuilt only when some particle has moved more than half the skin since the
//! last build ([`NeighbourList::needs_rebuild`]); rebuilds are counted.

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
    slabs: Vec<Slab>,
    pos_at_build: Vec<[f64; 3]>,
    rebuilds: u64,
}

impl NeighbourList {
    /// An empty list for pair interactions up to `cutoff`, keeping pairs up to `cutoff + skin`.
    pub fn new(bx: &PeriodicBox, cutoff: f64, skin: f64) -> Self {
        let range = cutoff + skin;
        let l = bx.lengths();
        let mut grid = [0usize; 3];
        for k in 0..3 {
            let n = (l[k] / range).floor() as usize;
            grid[k] = if n >= 3 { n } else { 1 };
        }
        // z layers: a multiple of 4 so that slabs split evenly into two parities and again
        // between two threads; with fewer than 4 layers there is a single slab.
        if grid[2] >= 4 {
            grid[2] -= grid[2] % 4;
        }
        let n_slabs = if grid[2] >= 4 { grid[2] } else { 1 };
        Self {
            cutoff,
            skin,
            grid,
            cell_start: Vec::new(),
            cell_order: Vec::new(),
            cell_of: Vec::new(),
            slabs: vec![Slab::default(); n_slabs],
            pos_at_build: Vec::new(),
            rebuilds: 0,
        }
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

    /// Total number of stored pairs.
    pub fn pair_count(&self) -> usize {
        self.slabs.iter().map(|s| s.neighbours.len()).sum()
    }

    /// Whether some particle has moved more than half the skin since the last build, or the
    /// particle count changed.
    pub fn needs_rebuild(&self, pos: &[[f64; 3]]) -> bool {
        if pos.len() != self.pos_at_build.len() {
            return true;
        }
        let limit = 0.25 * self.skin * self.skin;
        pos.par_iter()
            .zip(self.pos_at_build.par_iter())
            .with_min_len(4096)
            .any(|(p, q)| {
                let d = [p[0] - q[0], p[1] - q[1], p[2] - q[2]];
                // Written so that NaN also asks for a rebuild.
                !(d[0] * d[0] + d[1] * d[1] + d[2] * d[2] <= limit)
            })
    }

    /// Bins the (wrapped) positions into cells and returns the storage indices in cell order,
    /// without building the pair lists. Used to re-sort particle storage for locality.
    pub fn sort_order(&mut self, bx: &PeriodicBox, pos: &[[f64; 3]]) -> Vec<u32> {
        self.bin(bx, pos);
        self.cell_order.clone()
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
        // Counting sort by cell.
        self.cell_start.clear();
        self.cell_start.resize(n_cells + 1, 0);
        for &c in &self.cell_of {
            self.cell_start[c as usize + 1] += 1;
        }
        for c in 0..n_cells {
            self.cell_start[c + 1] += self.cell_start[c];
        }
        self.cell_order.resize(pos.len(), 0);
        let mut fill = self.cell_start.clone();
        for (i, &c) in self.cell_of.iter().enumerate() {
            let slot = &mut fill[c as usize];
            self.cell_order[*slot as usize] = i as u32;
            *slot += 1;
        }
    }

    /// Rebuilds cells and pair lists from wrapped positions. `excluded(i, j)` (storage indices)
    /// removes pairs that must not interact, e.g. beads of one rigid body.
    pub fn build(&mut self, bx: &PeriodicBox, pos: &[[f64; 3]], excluded: impl Fn(usize, usize) -> bool + Sync) {
        self.bin(bx, pos);
        let [nx, ny, nz] = self.grid;
        let layer_cells = nx * ny;
        // Distinct cells of the 3×3 in-layer stencil around each (x, y) cell.
        let stencil: Vec<Vec<usize>> = (0..layer_cells)
            .map(|c| {
                let (x, y) = ((c % nx) as isize, (c / nx) as isize);
                let mut v = Vec::with_capacity(9);
                for dy in -1..=1 {
                    for dx in -1..=1 {
                        let xx = (x + dx).rem_euclid(nx as isize) as usize;
                        let yy = (y + dy).rem_euclid(ny as isize) as usize;
                        let cc = yy * nx + xx;
                        if !v.contains(&cc) {
                            v.push(cc);
                        }
                    }
                }
                v
            })
            .collect();
        let n_slabs = self.slabs.len();
        let layers_per_slab = nz / n_slabs;
        let range2 = (self.cutoff + self.skin).powi(2);
        let (cell_start, cell_order) = (&self.cell_start, &self.cell_order);
        self.slabs.par_iter_mut().enumerate().for_each(|(s, slab)| {
            let layers = s * layers_per_slab..(s + 1) * layers_per_slab;
            let first = cell_start[layers.start * layer_cells] as usize;
            let last = cell_start[layers.end * layer_cells] as usize;
            slab.members = first..last;
            slab.offsets.clear();
            slab.neighbours.clear();
            slab.offsets.push(0);
            for z in layers {
                let forward = if nz >= 3 { Some((z + 1) % nz) } else { None };
                for c in 0..layer_cells {
                    let cell = z * layer_cells + c;
                    for k in cell_start[cell] as usize..cell_start[cell + 1] as usize {
                        let i = cell_order[k] as usize;
                        let pi = pos[i];
                        let consider = |j: usize, slab: &mut Slab| {
                            let pj = pos[j];
                            let d = bx.minimum_image([pi[0] - pj[0], pi[1] - pj[1], pi[2] - pj[2]]);
                            if d[0] * d[0] + d[1] * d[1] + d[2] * d[2] < range2 && !excluded(i, j) {
                                slab.neighbours.push(j as u32);
                            }
                        };
                        for &c2 in &stencil[c] {
                            let cell2 = z * layer_cells + c2;
                            for &j in &cell_order[cell_start[cell2] as usize..cell_start[cell2 + 1] as usize] {
                                if j as usize > i {
                                    consider(j as usize, slab);
                                }
                            }
                        }
                        if let Some(zf) = forward {
                            for &c2 in &stencil[c] {
                                let cell2 = zf * layer_cells + c2;
                                for &j in &cell_order[cell_start[cell2] as usize..cell_start[cell2 + 1] as usize] {
                                    consider(j as usize, slab);
                                }
                            }
                        }
                        slab.offsets.push(slab.neighbours.len() as u32);
                    }
                }
            }
        });
        self.pos_at_build.clear();
        self.pos_at_build.extend_from_slice(pos);
        self.rebuilds += 1;
    }

    /// Runs `task` on every slab such that tasks running at the same time never touch the same
    /// particle: first all even slabs (in parallel), then all odd ones. Results come back in
    /// slab order, so reductions over them are deterministic.
    pub fn phased<R: Send>(&self, task: impl Fn(&Slab) -> R + Sync) -> Vec<R> {
        let n = self.slabs.len();
        if n == 1 {
            return vec![task(&self.slabs[0])];
        }
        let even: Vec<R> = self.slabs.par_iter().step_by(2).map(&task).collect();
        let odd: Vec<R> = self.slabs.par_iter().skip(1).step_by(2).map(&task).collect();
        let mut out = Vec::with_capacity(n);
        let (mut e, mut o) = (even.into_iter(), odd.into_iter());
        for s in 0..n {
            out.push(if s % 2 == 0 { e.next() } else { o.next() }.expect("slab result"));
        }
        out
    }

    /// Approximate heap bytes held by the list.
    pub fn heap_bytes(&self) -> usize {
        let slabs: usize = self.slabs.iter().map(|s| 4 * (s.offsets.capacity() + s.neighbours.capacity())).sum();
        slabs + 4 * (self.cell_start.capacity() + self.cell_order.capacity() + self.cell_of.capacity()) + 24 * self.pos_at_build.capacity()
    }
}
