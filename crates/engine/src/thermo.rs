//! Observables: temperature with rigid-body degrees of freedom, energies, and the pressure
//! tensor split into its contributions.
//!
//! Degrees of freedom: 3 per free particle, 6 per rigid body, minus 3 for the conserved total
//! momentum (LAMMPS `compute temp` uses the same 3N − 3). The pressure uses the molecular
//! virial for rigid bodies: bodies enter the kinetic part with their centre-of-mass velocity,
//! and the rigid contribution −Σ s ⊗ f removes the intra-body lever arms from the bead virial.
//! Under Lees–Edwards shear the kinetic tensor and the temperature use peculiar velocities,
//! v − u_x(z) x̂ with the streaming profile u_x(z) = γ̇ (z − Lz/2) of the box
//! ([`crate::PeriodicBox::streaming_velocity`]); bodies at their unwrapped centre height.

use crate::particles::NO_BODY;
use crate::system::System;
use crate::tensor::Sym3;
use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;
use rand_distr::{Distribution, StandardNormal};
use serde::Serialize;

/// Degrees of freedom of the system's kinetic energy.
pub fn degrees_of_freedom(sys: &System) -> f64 {
    let free = sys.particles.body.iter().filter(|&&b| b == NO_BODY).count();
    (3 * free + 6 * sys.bodies.len()) as f64 - 3.0
}

/// Σ m v ⊗ v over free particles plus Σ M V ⊗ V over bodies (twice the translational
/// kinetic-energy tensor), with peculiar velocities under shear.
pub fn kinetic_tensor(sys: &System) -> Sym3 {
    kinetic_tensor_kicked(sys, 0.0)
}

/// [`kinetic_tensor`] with the free particles' velocities kicked by their forces for a time
/// `h`, v + h F/m: with h = dt/2 the leapfrog half-step velocities of a step that ends with a
/// half kick (what [`crate::simulation::Integrator::ShardlowMidpoint`] reports). Such a
/// velocity belongs to the time t + h, so under shear it is taken relative to the streaming
/// velocity where it carries the particle by then, at z + h v_z (at z itself the flow's
/// gradient would add γ̇ h ρ kBT to the kinetic shear stress).
pub fn kinetic_tensor_kicked(sys: &System, h: f64) -> Sym3 {
    let p = &sys.particles;
    let bx = &sys.bx;
    let peculiar = |v: [f64; 3], z: f64| [v[0] - bx.streaming_velocity(z), v[1], v[2]];
    let mut t = Sym3::default();
    for i in 0..p.len() {
        if p.body[i] == NO_BODY {
            let m = sys.mass_of(i);
            let v: [f64; 3] = std::array::from_fn(|k| p.vel[i][k] + h / m * p.force[i][k]);
            t.add_outer(peculiar(v, p.pos[i][2] + h * v[2]), m);
        }
    }
    for b in &sys.bodies {
        t.add_outer(peculiar(b.vel, b.com[2]), b.mass);
    }
    t
}

/// Total rotational kinetic energy of the bodies.
pub fn rotational_energy(sys: &System) -> f64 {
    sys.bodies.iter().map(|b| b.rotational_energy()).sum()
}

/// Kinetic temperature 2 KE / dof.
pub fn kinetic_temperature(sys: &System) -> f64 {
    let dof = degrees_of_freedom(sys);
    if dof <= 0.0 {
        return 0.0;
    }
    (kinetic_tensor(sys).trace() + 2.0 * rotational_energy(sys)) / dof
}

/// Total linear momentum (free particles and bodies; velocities in the box frame, not
/// peculiar ones).
pub fn total_momentum(sys: &System) -> [f64; 3] {
    let p = &sys.particles;
    let mut m = [0.0; 3];
    for i in 0..p.len() {
        if p.body[i] == NO_BODY {
            let mi = sys.mass_of(i);
            for k in 0..3 {
                m[k] += mi * p.vel[i][k];
            }
        }
    }
    for b in &sys.bodies {
        for k in 0..3 {
            m[k] += b.mass * b.vel[k];
        }
    }
    m
}

/// Virials (W = Σ r ⊗ F) of one force evaluation, by contribution.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Virials {
    /// DPD conservative part.
    pub conservative: Sym3,
    /// DPD dissipative part.
    pub dissipative: Sym3,
    /// DPD random part.
    pub random: Sym3,
    /// Bonds, one entry per bond type.
    pub bonds: Vec<Sym3>,
    /// Rigid-body correction −Σ s ⊗ f.
    pub rigid: Sym3,
    /// The bodies' excluded-volume cores, Σ (r − R_com) ⊗ F ([`crate::body_core`]).
    pub core: Sym3,
}

/// Energies of one force evaluation (kBT).
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Energies {
    /// DPD conservative energy.
    pub pair: f64,
    /// Bond energy per bond type.
    pub bonds: Vec<f64>,
    /// Energy of the bodies' excluded-volume cores.
    pub core: f64,
}

/// The kinetic sums a [`Thermo`] is made of: Σ m v ⊗ v (peculiar velocities, bodies
/// included), the bodies' rotational energy and the degrees of freedom.
#[derive(Clone, Copy, Debug, Default)]
pub struct KineticSums {
    /// Twice the translational kinetic-energy tensor.
    pub tensor: Sym3,
    /// Rotational kinetic energy of the bodies.
    pub rotational: f64,
    /// Degrees of freedom.
    pub dof: f64,
}

/// A snapshot of the observables at one step.
#[derive(Clone, Debug, Serialize)]
pub struct Thermo {
    /// Step number.
    pub step: u64,
    /// Kinetic temperature (kBT).
    pub temperature: f64,
    /// Translational kinetic energy.
    pub kinetic_energy: f64,
    /// Rotational kinetic energy of the bodies.
    pub rotational_energy: f64,
    /// Potential energies.
    pub energies: Energies,
    /// Kinetic part of the pressure tensor.
    pub p_kinetic: Sym3,
    /// Conservative part of the pressure tensor.
    pub p_conservative: Sym3,
    /// Dissipative part.
    pub p_dissipative: Sym3,
    /// Random part.
    pub p_random: Sym3,
    /// Bond part, per bond type.
    pub p_bonds: Vec<Sym3>,
    /// Rigid-body part.
    pub p_rigid: Sym3,
    /// Part of the bodies' excluded-volume cores.
    pub p_core: Sym3,
}

impl Thermo {
    /// Builds the snapshot from the system's velocities and the virials of its last force
    /// evaluation.
    pub fn new(sys: &System, step: u64, virials: &Virials, energies: &Energies) -> Self {
        Self::kicked(sys, step, virials, energies, 0.0)
    }

    /// [`Self::new`] with the kinetic part from the free particles' velocities kicked for a
    /// time `h` ([`kinetic_tensor_kicked`]).
    pub fn kicked(sys: &System, step: u64, virials: &Virials, energies: &Energies, h: f64) -> Self {
        let sums = KineticSums {
            tensor: kinetic_tensor_kicked(sys, h),
            rotational: rotational_energy(sys),
            dof: degrees_of_freedom(sys),
        };
        Self::from_sums(step, sys.bx.volume(), &sums, virials, energies)
    }

    /// Builds the snapshot from sums already taken (over the ranks of a decomposed run) in a
    /// box of volume `volume`.
    pub fn from_sums(step: u64, volume: f64, kin: &KineticSums, virials: &Virials, energies: &Energies) -> Self {
        let inv_v = 1.0 / volume;
        let temperature = if kin.dof <= 0.0 { 0.0 } else { (kin.tensor.trace() + 2.0 * kin.rotational) / kin.dof };
        Thermo {
            step,
            temperature,
            kinetic_energy: 0.5 * kin.tensor.trace(),
            rotational_energy: kin.rotational,
            energies: energies.clone(),
            p_kinetic: kin.tensor * inv_v,
            p_conservative: virials.conservative * inv_v,
            p_dissipative: virials.dissipative * inv_v,
            p_random: virials.random * inv_v,
            p_bonds: virials.bonds.iter().map(|&w| w * inv_v).collect(),
            p_rigid: virials.rigid * inv_v,
            p_core: virials.core * inv_v,
        }
    }

    /// The total pressure tensor.
    pub fn pressure_tensor(&self) -> Sym3 {
        let mut p =
            self.p_kinetic + self.p_conservative + self.p_dissipative + self.p_random + self.p_rigid + self.p_core;
        for &b in &self.p_bonds {
            p += b;
        }
        p
    }

    /// Scalar pressure, a third of the trace of the pressure tensor.
    pub fn pressure(&self) -> f64 {
        self.pressure_tensor().trace() / 3.0
    }

    /// Total potential energy.
    pub fn potential_energy(&self) -> f64 {
        self.energies.pair + self.energies.bonds.iter().sum::<f64>() + self.energies.core
    }
}

/// Setting a system's temperature: here beside the temperature it sets, which the system's own
/// module does not need to know.
impl System {
    /// Draws Maxwell–Boltzmann velocities at `kt` for free particles and bodies (translation
    /// and rotation), removes the total momentum and rescales to exactly `kt` with the
    /// degrees of freedom of [`degrees_of_freedom`].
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
        let t = kinetic_temperature(self);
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
