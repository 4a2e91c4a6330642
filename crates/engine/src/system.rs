//! What is simulated: box, particle types, particles, bonds and rigid bodies (plain data).
//!
//! A [`System`] does no computation; a [`crate::Simulation`] is built from it and advances it.

use crate::bonds::Bonds;
use crate::error::EngineError;
use crate::particles::{NO_BODY, Particles};
use crate::pbc::PeriodicBox;
use crate::rigid::RigidBody;
use serde::{Deserialize, Serialize};

/// A particle type: a name (for output) and a mass.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ParticleType {
    /// Name written to trajectories.
    pub name: String,
    /// Mass (in bead masses m).
    pub mass: f64,
}

/// Box, particles, bonds and bodies.
#[derive(Clone, Debug)]
pub struct System {
    /// Periodic box.
    pub bx: PeriodicBox,
    /// Particle types.
    pub types: Vec<ParticleType>,
    /// Particles.
    pub particles: Particles,
    /// Bonds between particles.
    pub bonds: Bonds,
    /// Rigid bodies.
    pub bodies: Vec<RigidBody>,
}

impl System {
    /// An empty system in `bx` with the given types.
    pub fn new(bx: PeriodicBox, types: Vec<ParticleType>) -> Result<Self, EngineError> {
        if types.is_empty() || types.len() > u16::MAX as usize {
            return Err(EngineError::invalid("types", types.len(), "between 1 and 65535 particle types"));
        }
        for t in &types {
            if !(t.mass > 0.0 && t.mass.is_finite()) {
                return Err(EngineError::invalid(format!("types.{}.mass", t.name), t.mass, "a positive finite mass"));
            }
        }
        Ok(Self { bx, types, particles: Particles::default(), bonds: Bonds::new(0), bodies: Vec::new() })
    }

    /// Index of the type called `name`.
    pub fn type_index(&self, name: &str) -> Result<u16, EngineError> {
        self.types.iter().position(|t| t.name == name).map(|k| k as u16).ok_or_else(|| {
            let known: Vec<&str> = self.types.iter().map(|t| t.name.as_str()).collect();
            EngineError::invalid("particle type", name, format!("one of {known:?}"))
        })
    }

    /// Adds a particle at `pos` (wrapped into the box) and returns its tag.
    pub fn add_particle(&mut self, pos: [f64; 3], kind: u16) -> Result<u32, EngineError> {
        if kind as usize >= self.types.len() {
            return Err(EngineError::invalid("particle type", kind, format!("an index below {}", self.types.len())));
        }
        if !pos.iter().all(|x| x.is_finite()) {
            return Err(EngineError::invalid("particle position", format!("{pos:?}"), "finite coordinates"));
        }
        let tag = self.particles.push(pos, kind);
        let i = self.particles.index_of(tag);
        let p = &mut self.particles;
        self.bx.wrap(&mut p.pos[i], &mut p.image[i], &mut p.vel[i]);
        self.bonds.resize(self.particles.len());
        Ok(tag)
    }

    /// Mass of the particle at storage index `i`.
    pub fn mass_of(&self, i: usize) -> f64 {
        self.types[self.particles.kind[i] as usize].mass
    }

    /// Makes the particles `tags` one rigid body, using their current unwrapped positions.
    pub fn add_body(&mut self, tags: Vec<u32>) -> Result<usize, EngineError> {
        let n = self.particles.len() as u32;
        let mut positions = Vec::with_capacity(tags.len());
        let mut masses = Vec::with_capacity(tags.len());
        for &t in &tags {
            if t >= n {
                return Err(EngineError::invalid("body member", t, format!("a tag below {n}")));
            }
            let i = self.particles.index_of(t);
            if self.particles.body[i] != NO_BODY {
                return Err(EngineError::invalid("body member", t, "a particle not yet in a body"));
            }
            positions.push(self.bx.unwrap(self.particles.pos[i], self.particles.image[i]));
            masses.push(self.mass_of(i));
        }
        let body = RigidBody::new(tags, &positions, &masses)?;
        let id = self.bodies.len();
        for &t in &body.members {
            let i = self.particles.index_of(t);
            self.particles.body[i] = id as u32;
        }
        self.bodies.push(body);
        Ok(id)
    }
}
