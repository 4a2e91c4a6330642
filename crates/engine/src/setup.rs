//! Helpers that place particles: uniform random fluids, random-walk chains and rigid
//! sphero-cylinder shells.

use crate::bonds::BondType;
use crate::error::EngineError;
use crate::system::System;
use rand::RngExt;

/// Adds `n` particles of type `kind` at uniformly random positions.
pub fn add_random_particles(
    sys: &mut System,
    n: usize,
    kind: u16,
    rng: &mut impl RngExt,
) -> Result<Vec<u32>, EngineError> {
    let l = sys.bx.lengths();
    (0..n)
        .map(|_| {
            sys.add_particle([rng.random::<f64>() * l[0], rng.random::<f64>() * l[1], rng.random::<f64>() * l[2]], kind)
        })
        .collect()
}

/// Adds a freely jointed chain of `n` beads of type `kind` starting at a random point, with
/// steps of length `step` in uniformly random directions, joined by bonds of type `bond_kind`.
/// Returns the tags in chain order.
pub fn add_random_walk_chain(
    sys: &mut System,
    n: usize,
    step: f64,
    kind: u16,
    bond_kind: u16,
    rng: &mut impl RngExt,
) -> Result<Vec<u32>, EngineError> {
    let l = sys.bx.lengths();
    let mut r = [rng.random::<f64>() * l[0], rng.random::<f64>() * l[1], rng.random::<f64>() * l[2]];
    let mut tags = Vec::with_capacity(n);
    for k in 0..n {
        if k > 0 {
            let u: f64 = rng.random_range(-1.0..1.0);
            let phi: f64 = rng.random_range(0.0..std::f64::consts::TAU);
            let s = (1.0 - u * u).sqrt();
            r = [r[0] + step * s * phi.cos(), r[1] + step * s * phi.sin(), r[2] + step * u];
        }
        let tag = sys.add_particle(r, kind)?;
        if let Some(&prev) = tags.last() {
            sys.bonds.add(prev, tag, bond_kind)?;
        }
        tags.push(tag);
    }
    Ok(tags)
}

/// Parameters of the reference DPD systems of `bench/lammps` (`in.solvent`,
/// `in.polymer`): a fluid at density `rho` with A = `a`, γ = `gamma`, kBT = 1, rc = 1, and
/// optionally a fraction of the beads in freely jointed chains.
#[derive(Clone, Debug)]
pub struct FluidSpec {
    /// Cubic box edge (rc).
    pub box_l: f64,
    /// Number density.
    pub rho: f64,
    /// Solvent–solvent and solvent–polymer repulsion A.
    pub a: f64,
    /// Polymer–polymer repulsion A.
    pub a_pp: f64,
    /// Friction γ for every pair.
    pub gamma: f64,
    /// Fraction of the beads in chains.
    pub polymer_fraction: f64,
    /// Beads per chain.
    pub chain_length: usize,
    /// Backbone bond stiffness K (U = K (l − l0)²).
    pub bond_k: f64,
    /// Backbone rest length l0 (also the random-walk step).
    pub bond_l0: f64,
    /// Seed of positions and velocities.
    pub seed: u64,
}

impl FluidSpec {
    /// The `in.solvent` system: ρ = 3, A = 25, γ = 4.5, no chains.
    pub fn solvent(box_l: f64, seed: u64) -> Self {
        Self {
            box_l,
            rho: 3.0,
            a: 25.0,
            a_pp: 30.0,
            gamma: 4.5,
            polymer_fraction: 0.0,
            chain_length: 100,
            bond_k: 50.0,
            bond_l0: 0.7,
            seed,
        }
    }

    /// The `in.polymer` system: the solvent with 10 % of the beads in chains of 100, K = 50,
    /// l0 = 0.7, A_pp = 30.
    pub fn polymer(box_l: f64, seed: u64) -> Self {
        Self { polymer_fraction: 0.1, ..Self::solvent(box_l, seed) }
    }

    /// Builds the system (types `S` and `P`, bond type `backbone`), thermalised at kBT = 1,
    /// and its pair force.
    pub fn build(&self) -> Result<(System, crate::DpdForce), EngineError> {
        use rand::SeedableRng;
        let bx = crate::PeriodicBox::cubic(self.box_l, 2.0)?;
        let n_total = (self.rho * self.box_l.powi(3)).round() as usize;
        let mut rng = rand::rngs::Xoshiro256PlusPlus::seed_from_u64(self.seed);
        let types = vec![
            crate::ParticleType { name: "S".into(), mass: 1.0 },
            crate::ParticleType { name: "P".into(), mass: 1.0 },
        ];
        let mut sys = System::new(bx, types)?;
        let mut dpd = crate::DpdForce::new(2, 1.0, 1.0)?;
        dpd.set_pair(0, 0, self.a, self.gamma)?;
        dpd.set_pair(0, 1, self.a, self.gamma)?;
        dpd.set_pair(1, 1, self.a_pp, self.gamma)?;
        let backbone = sys.bonds.add_type("backbone", BondType::harmonic(self.bond_k, self.bond_l0))?;
        let n_chains = (self.polymer_fraction * n_total as f64 / self.chain_length as f64).round() as usize;
        for _ in 0..n_chains {
            add_random_walk_chain(&mut sys, self.chain_length, self.bond_l0, 1, backbone, &mut rng)?;
        }
        let n_solvent = n_total.saturating_sub(sys.particles.len());
        add_random_particles(&mut sys, n_solvent, 0, &mut rng)?;
        sys.thermalize(1.0, self.seed);
        Ok((sys, dpd))
    }
}

/// `n` points spread evenly over the surface of a sphero-cylinder (a cylinder of radius
/// `radius` and length `length` along z, capped by two hemispheres), centred at the origin.
///
/// The surface area of both the cylinder and the caps is uniform in the axial coordinate
/// (2πR per unit length, Archimedes' hat-box theorem), so points at equally spaced z on a
/// golden-angle spiral cover the whole surface evenly.
pub fn spherocylinder_shell(radius: f64, length: f64, n: usize) -> Vec<[f64; 3]> {
    let height = length + 2.0 * radius;
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    (0..n)
        .map(|k| {
            let z = -0.5 * height + (k as f64 + 0.5) / n as f64 * height;
            let over = (z.abs() - 0.5 * length).max(0.0);
            let rho = (radius * radius - over * over).max(0.0).sqrt();
            let phi = k as f64 * golden;
            [rho * phi.cos(), rho * phi.sin(), z]
        })
        .collect()
}

/// Adds `n` rigid sphero-cylinder shells (radius `r`, cylinder length `lc`, `beads` beads of
/// type `kind`) at random-ish, well separated positions given by `centres`, with their axes
/// along a few different directions.
pub fn add_shells(
    sys: &mut System,
    centres: &[[f64; 3]],
    r: f64,
    lc: f64,
    beads: usize,
    kind: u16,
) -> Result<(), EngineError> {
    let shell = spherocylinder_shell(r, lc, beads);
    for (n, c) in centres.iter().enumerate() {
        // Rotate the z axis towards one of a few directions.
        let axis = [[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.6, 0.0, 0.8]][n % 4];
        let tags: Vec<u32> = shell
            .iter()
            .map(|p| {
                let q = rotate_z_to(*p, axis);
                sys.add_particle([c[0] + q[0], c[1] + q[1], c[2] + q[2]], kind)
            })
            .collect::<Result<_, _>>()?;
        sys.add_body(tags)?;
    }
    Ok(())
}

fn rotate_z_to(p: [f64; 3], a: [f64; 3]) -> [f64; 3] {
    // Rotation taking (0,0,1) to a, about the axis z × a.
    let (c, axis) = (a[2], [-a[1], a[0], 0.0]);
    let s = (axis[0] * axis[0] + axis[1] * axis[1]).sqrt();
    if s < 1e-12 {
        return if c > 0.0 { p } else { [p[0], -p[1], -p[2]] };
    }
    let k = [axis[0] / s, axis[1] / s, 0.0];
    let kxp = [k[1] * p[2] - k[2] * p[1], k[2] * p[0] - k[0] * p[2], k[0] * p[1] - k[1] * p[0]];
    let kdp = k[0] * p[0] + k[1] * p[1] + k[2] * p[2];
    std::array::from_fn(|i| p[i] * c + kxp[i] * s + k[i] * kdp * (1.0 - c))
}

/// Bonds the rigid-body bead `bead` (bond type `kind`) to its nearest free particle, so that the
/// bond starts near its rest length.
pub fn bond_to_nearest_free(sys: &mut System, bead: u32, kind: u16) -> Result<(), EngineError> {
    let p = &sys.particles;
    let at = p.pos[p.index_of(bead)];
    let nearest = (0..p.len())
        .filter(|&i| p.body[i] == crate::NO_BODY)
        .min_by(|&i, &j| {
            let d = |k: usize| {
                let d = sys.bx.minimum_image(std::array::from_fn(|c| p.pos[k][c] - at[c]));
                d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
            };
            d(i).total_cmp(&d(j))
        })
        .ok_or_else(|| EngineError::invalid("bond", bead, "a system with a free particle to bond to"))?;
    let tag = p.tag[nearest];
    sys.bonds.add(tag, bead, kind)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shell_points_lie_on_the_surface_and_are_spread() {
        let (r, l) = (2.0, 5.0);
        let pts = spherocylinder_shell(r, l, 440);
        for p in &pts {
            // Distance from the axis segment equals the radius.
            let zc = p[2].clamp(-0.5 * l, 0.5 * l);
            let d = (p[0] * p[0] + p[1] * p[1] + (p[2] - zc).powi(2)).sqrt();
            assert!((d - r).abs() < 1e-9, "{p:?} at distance {d}");
        }
        // Nearest-neighbour spacing close to sqrt(area / n) ≈ 0.51 everywhere.
        let area = 2.0 * std::f64::consts::PI * r * l + 4.0 * std::f64::consts::PI * r * r;
        let a = (area / 440.0).sqrt();
        for (i, p) in pts.iter().enumerate() {
            let nn = pts
                .iter()
                .enumerate()
                .filter(|&(j, _)| j != i)
                .map(|(_, q)| ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt())
                .fold(f64::INFINITY, f64::min);
            assert!(nn > 0.5 * a && nn < 1.5 * a, "bead {i}: nearest neighbour at {nn}, spacing {a}");
        }
    }
}
