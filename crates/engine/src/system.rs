//! What is simulated: box, particle types, particles, bonds and rigid bodies (plain data).
//!
//! A [`System`] does no computation; a [`crate::Simulation`] is built from it and advances it.

use crate::bonds::Bonds;
use crate::error::EngineError;
use crate::particles::{NO_BODY, Particles};
use crate::pbc::PeriodicBox;
use crate::rigid::RigidBody;
use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;
use rand_distr::{Distribution, StandardNormal};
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

    /// Draws Maxwell–Boltzmann velocities at `kt` for free particles and bodies (translation
    /// and rotation), removes the total momentum and rescales to exactly `kt` with the
    /// degrees of freedom of [`crate::thermo::degrees_of_freedom`].
    pub fn thermalize(&mut self, kt: f64, seed: u64) {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed ^ 0x7665_6c6f_6369_7479);
        let mut gauss = || -> f64 { StandardNormal.sample(&mut rng) };
        let mut momentum = [0.0; 3];
        let mut total_mass = 0.0;
        for i in 0..self.particles.len() {
            if self.particles.body[i] != NO_BODY {
                continue;
            }
            let m = self.mass_of(i);
            let s = (kt / m).sqrt();
            self.particles.vel[i] = [s * gauss(), s * gauss(), s * gauss()];
            for k in 0..3 {
                momentum[k] += m * self.particles.vel[i][k];
            }
            total_mass += m;
        }
        for b in &mut self.bodies {
            let s = (kt / b.mass).sqrt();
            b.vel = [s * gauss(), s * gauss(), s * gauss()];
            for k in 0..3 {
                momentum[k] += b.mass * b.vel[k];
            }
            total_mass += b.mass;
            let rot = crate::rigid::rotation_matrix(b.quat);
            let wb: [f64; 3] =
                std::array::from_fn(|k| if b.inertia[k] > 0.0 { (kt / b.inertia[k]).sqrt() * gauss() } else { 0.0 });
            let ws: [f64; 3] = std::array::from_fn(|r| rot[r][0] * wb[0] + rot[r][1] * wb[1] + rot[r][2] * wb[2]);
            b.set_omega(ws);
        }
        if total_mass > 0.0 {
            let vcm = momentum.map(|p| p / total_mass);
            for i in 0..self.particles.len() {
                if self.particles.body[i] == NO_BODY {
                    for k in 0..3 {
                        self.particles.vel[i][k] -= vcm[k];
                    }
                }
            }
            for b in &mut self.bodies {
                for k in 0..3 {
                    b.vel[k] -= vcm[k];
                }
            }
        }
        let t = crate::thermo::kinetic_temperature(self);
        if t > 0.0 {
            let s = (kt / t).sqrt();
            for i in 0..self.particles.len() {
                if self.particles.body[i] == NO_BODY {
                    self.particles.vel[i] = self.particles.vel[i].map(|v| v * s);
                }
            }
            for b in &mut self.bodies {
                b.vel = b.vel.map(|v| v * s);
                let w = b.omega();
                b.set_omega(w.map(|x| x * s));
            }
        }
        for b in &self.bodies {
            b.place_members(&self.bx, &mut self.particles);
        }
    }
}
