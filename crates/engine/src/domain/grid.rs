//! The grid of ranks that cuts the periodic box into one brick-shaped domain per rank.
//!
//! Rank r sits at grid coordinates (x, y, z) with r = x + px (y + py z). Along an axis cut
//! into p > 1 domains, domain c holds the positions [c L/p, (c + 1) L/p); an axis with p = 1
//! is not cut and stays periodic inside the rank.

use crate::error::EngineError;

/// How many domains the box is cut into along x, y and z.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RankGrid {
    /// Domains along x, y and z.
    pub dims: [usize; 3],
}

impl RankGrid {
    /// Reads a grid written `PXxPYxPZ` (as `--ranks-grid 4x4x2`).
    pub fn parse(text: &str) -> Result<Self, EngineError> {
        let bad = || EngineError::invalid("ranks-grid", text, "three positive counts written PXxPYxPZ, as 4x4x2");
        let parts: Vec<usize> =
            text.split('x').map(|s| s.trim().parse::<usize>().map_err(|_| bad())).collect::<Result<_, _>>()?;
        match parts[..] {
            [px, py, pz] if px > 0 && py > 0 && pz > 0 => Ok(Self { dims: [px, py, pz] }),
            _ => Err(bad()),
        }
    }

    /// Number of ranks the grid needs.
    pub fn ranks(&self) -> usize {
        self.dims.iter().product()
    }

    /// The grid of `n` ranks over a box of edges `lengths` that needs the fewest ghosts: the
    /// least volume within `ghost` of a domain along its cut axes (on one side only along the
    /// last cut axis; edges and corners included; an uncut axis needs none), among the grids
    /// whose cut axes give domains at least 2 `ghost` wide (so that a particle is a ghost of a
    /// neighbour at most once per axis). Ties go to the grid that cuts z most, then y. With
    /// `keep_x`, x is not cut (the flow direction under Lees–Edwards shear).
    pub fn choose(n: usize, lengths: [f64; 3], ghost: f64, keep_x: bool) -> Result<Self, EngineError> {
        let mut best: Option<(f64, Self)> = None;
        for px in (1..=n).filter(|p| n.is_multiple_of(*p) && (!keep_x || *p == 1)) {
            for py in (1..=n / px).filter(|p| (n / px).is_multiple_of(*p)) {
                let grid = Self { dims: [px, py, n / px / py] };
                if grid.check(lengths, ghost).is_err() {
                    continue;
                }
                let cost = grid.ghost_volume(lengths, ghost);
                if best.is_none_or(|(c, _)| cost < c * (1.0 - 1e-12)) {
                    best = Some((cost, grid));
                }
            }
        }
        best.map(|(_, g)| g).ok_or_else(|| {
            EngineError::invalid(
                "ranks",
                n,
                format!(
                    "a rank count whose grid cuts the box {lengths:?} into domains at least {:.3} rc wide \
                     (twice the cutoff + skin) along every cut axis",
                    2.0 * ghost
                ),
            )
        })
    }

    /// Checks that every cut axis gives domains at least 2 `ghost` wide.
    pub fn check(&self, lengths: [f64; 3], ghost: f64) -> Result<(), EngineError> {
        for k in 0..3 {
            let p = self.dims[k];
            if p > 1 && lengths[k] / (p as f64) < 2.0 * ghost {
                return Err(EngineError::invalid(
                    "ranks-grid",
                    format!("{}x{}x{}", self.dims[0], self.dims[1], self.dims[2]),
                    format!(
                        "domains at least {:.3} rc wide (twice the cutoff + skin): along {} the box of {} allows at most {} domains",
                        2.0 * ghost,
                        ["x", "y", "z"][k],
                        lengths[k],
                        (lengths[k] / (2.0 * ghost)).floor()
                    ),
                ));
            }
        }
        Ok(())
    }

    /// The ghost region's volume (within `ghost` of the domain along cut axes, on the upper
    /// side only along the last cut axis: the half shell of [`crate::domain::Decomposed`]),
    /// summed over ranks.
    pub fn ghost_volume(&self, lengths: [f64; 3], ghost: f64) -> f64 {
        let w: [f64; 3] = std::array::from_fn(|k| lengths[k] / self.dims[k] as f64);
        let pad = |k: usize| match self.dims[k] {
            1 => 0.0,
            _ if Some(k) == self.half_axis() => ghost,
            _ => 2.0 * ghost,
        };
        let padded: f64 = (0..3).map(|k| w[k] + pad(k)).product();
        (padded - w.iter().product::<f64>()) * self.ranks() as f64
    }

    /// The last cut axis (none when nothing is cut): the half axis, along which a rank takes
    /// ghosts from its upper neighbour only ([`crate::domain::Decomposed`]).
    pub fn half_axis(&self) -> Option<usize> {
        (0..3).rev().find(|&k| self.dims[k] > 1)
    }

    /// Grid coordinates of `rank`.
    pub fn coords(&self, rank: usize) -> [usize; 3] {
        let [px, py, _] = self.dims;
        [rank % px, (rank / px) % py, rank / (px * py)]
    }

    /// The rank at grid coordinates `c`.
    pub fn rank_of(&self, c: [usize; 3]) -> usize {
        let [px, py, _] = self.dims;
        c[0] + px * (c[1] + py * c[2])
    }

    /// The rank one step along `axis` from `rank` (`up`: towards larger coordinates),
    /// periodically.
    pub fn neighbour(&self, rank: usize, axis: usize, up: bool) -> usize {
        let mut c = self.coords(rank);
        let p = self.dims[axis];
        c[axis] = if up { (c[axis] + 1) % p } else { (c[axis] + p - 1) % p };
        self.rank_of(c)
    }

    /// A colouring of the grid in which no two ranks of one colour are neighbours, across
    /// faces, edges or corners, periodically: `rank`'s colour and the number of colours. Along
    /// each axis the coordinates alternate between two colours (three when the count is odd
    /// and above 1, the last coordinate taking the third); an uncut axis has one. A stage of
    /// work that ranks of one colour run at once on their own particles and on their ghosts
    /// (which lie within a domain's width of theirs) touches no particle twice.
    pub fn colour(&self, rank: usize) -> (usize, usize) {
        let c = self.coords(rank);
        let (mut colour, mut count) = (0, 1);
        for k in (0..3).rev() {
            let p = self.dims[k];
            let (ck, n) = match p {
                1 => (0, 1),
                _ if p.is_multiple_of(2) => (c[k] % 2, 2),
                _ if c[k] == p - 1 => (2, 3),
                _ => (c[k] % 2, 3),
            };
            colour = colour * n + ck;
            count *= n;
        }
        (colour, count)
    }

    /// The domain coordinate along `axis` that owns the wrapped coordinate `x` of a box edge
    /// `length`.
    #[inline]
    pub fn owner_along(&self, axis: usize, x: f64, length: f64) -> usize {
        let p = self.dims[axis];
        ((x / length * p as f64).floor().max(0.0) as usize).min(p - 1)
    }

    /// The lower edge of domain `c` along `axis` of a box edge `length`.
    #[inline]
    pub fn lower_edge(&self, axis: usize, c: usize, length: f64) -> f64 {
        length * c as f64 / self.dims[axis] as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_and_rejects() {
        assert_eq!(RankGrid::parse("4x4x2").unwrap().dims, [4, 4, 2]);
        for bad in ["4x4", "0x1x1", "ax1x1", "1x1x1x1", ""] {
            let e = RankGrid::parse(bad).unwrap_err().to_string();
            assert!(e.contains("ranks-grid") && e.contains("PXxPYxPZ"), "{e}");
        }
    }

    #[test]
    fn chooses_the_least_surface() {
        let g = 1.3;
        assert_eq!(RankGrid::choose(1, [40.0; 3], g, false).unwrap().dims, [1, 1, 1]);
        // Two ranks in a cube: one cut, along z by the tie rule.
        assert_eq!(RankGrid::choose(2, [40.0; 3], g, false).unwrap().dims, [1, 1, 2]);
        // Eight ranks in a cube: slabs, each with one ghost layer (the half shell), need fewer
        // ghosts than pencils (2 + 1 layers) or bricks; sixty-four in a cube of 45: three cut
        // axes (2x4x8 ties with 4x4x4, and cuts z most).
        assert_eq!(RankGrid::choose(8, [40.0; 3], g, false).unwrap().dims, [1, 1, 8]);
        // A long box is cut along its long axis.
        assert_eq!(RankGrid::choose(4, [10.0, 10.0, 80.0], g, false).unwrap().dims, [1, 1, 4]);
        assert_eq!(RankGrid::choose(64, [45.0; 3], g, false).unwrap().dims, [2, 4, 8]);
        // Under shear x stays whole.
        assert_eq!(RankGrid::choose(8, [80.0, 40.0, 40.0], g, false).unwrap().dims, [8, 1, 1]);
        assert_eq!(RankGrid::choose(8, [80.0, 40.0, 40.0], g, true).unwrap().dims, [1, 1, 8]);
        assert_eq!(RankGrid::choose(4, [80.0, 10.0, 10.0], g, true).unwrap().dims, [1, 2, 2]);
        // Domains too thin for the ghosts are never chosen, and too many ranks are refused.
        let e = RankGrid::choose(3, [6.0, 6.0, 6.0], g, false).unwrap_err().to_string();
        assert!(e.contains("`ranks`") && e.contains("2.600"), "{e}");
        let e = RankGrid::parse("5x1x1").unwrap().check([10.0; 3], g).unwrap_err().to_string();
        assert!(e.contains("along x") && e.contains("at most 3"), "{e}");
    }

    #[test]
    fn no_two_neighbours_share_a_colour() {
        for dims in [[1, 1, 1], [2, 1, 1], [3, 1, 1], [1, 2, 2], [4, 3, 5], [2, 2, 2], [5, 1, 7]] {
            let grid = RankGrid { dims };
            let (_, count) = grid.colour(0);
            let mut used = vec![false; count];
            for r in 0..grid.ranks() {
                let (c, n) = grid.colour(r);
                assert_eq!(n, count);
                used[c] = true;
                let me = grid.coords(r);
                // Every rank within one step along each axis (26 neighbours, periodic).
                for d in 0..27usize {
                    let step = [d % 3, (d / 3) % 3, d / 9];
                    let other: [usize; 3] = std::array::from_fn(|k| (me[k] + dims[k] + step[k] - 1) % dims[k]);
                    let o = grid.rank_of(other);
                    if o != r {
                        assert_ne!(grid.colour(o).0, c, "{dims:?}: ranks {r} and {o} are neighbours");
                    }
                }
            }
            assert!(used.iter().all(|&u| u), "{dims:?}: a colour with no rank");
        }
    }

    #[test]
    fn coordinates_round_trip_and_neighbours_wrap() {
        let grid = RankGrid { dims: [3, 2, 4] };
        for r in 0..grid.ranks() {
            assert_eq!(grid.rank_of(grid.coords(r)), r);
            for axis in 0..3 {
                assert_eq!(grid.neighbour(grid.neighbour(r, axis, true), axis, false), r);
            }
        }
        assert_eq!(grid.neighbour(0, 0, false), 2);
        assert_eq!(grid.owner_along(0, 0.0, 9.0), 0);
        assert_eq!(grid.owner_along(0, 8.999_999, 9.0), 2);
        assert_eq!(grid.owner_along(0, 3.0, 9.0), 1);
    }
}
