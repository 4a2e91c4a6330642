//! Helpers that place particles: uniform random fluids and random-walk chains.

use crate::error::EngineError;
use crate::system::System;
use rand::RngExt;

/// Adds `n` particles of type `kind` at uniformly random positions.
pub fn add_random_particles(sys: &mut System, n: usize, kind: u16, rng: &mut impl RngExt) -> Result<Vec<u32>, EngineError> {
    let l = sys.bx.lengths();
    (0..n).map(|_| sys.add_particle([rng.random::<f64>() * l[0], rng.random::<f64>() * l[1], rng.random::<f64>() * l[2]], kind)).collect()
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
