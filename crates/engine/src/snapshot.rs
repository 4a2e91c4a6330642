//! The state of a [`System`] and of a [`crate::Simulation`] as plain, serialisable data, for
//! checkpoints: everything a run needs to continue bit for bit (particles by tag with their
//! forces and image counts, bonds in list order, rigid bodies with their momenta, the box's
//! Lees–Edwards state; the step, the neighbour-list build count and the shear protocol).
//!
//! Every f64 is stored as it is, so it round-trips exactly through any format that writes
//! floats losslessly (serde_json with `float_roundtrip`, as this workspace builds it).
//! [`System::from_state`] checks what it reads and names the first bad field.

use crate::bonds::{Bond, BondType, Bonds, Wall};
use crate::error::EngineError;
use crate::particles::{NO_BODY, Particles};
use crate::pbc::PeriodicBox;
use crate::rigid::RigidBody;
use crate::shear::Shear;
use crate::system::{ParticleType, System};
use serde::{Deserialize, Serialize};

/// The periodic box: edge lengths (rc) and the Lees–Edwards offset and velocity jump as the
/// box holds them.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoxState {
    /// Edge lengths Lx, Ly, Lz (rc).
    pub lengths: [f64; 3],
    /// x offset δ of the image one period up in z, in [0, Lx) (rc).
    pub shear_offset: f64,
    /// x velocity jump u of the image one period up in z (rc/τ0).
    pub shear_velocity: f64,
}

/// One particle; its tag is its index in [`SystemState::particles`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParticleState {
    /// Position (rc), as stored (not necessarily wrapped).
    pub pos: [f64; 3],
    /// Velocity (rc/τ0).
    pub vel: [f64; 3],
    /// Force of the last evaluation (kBT/rc).
    pub force: [f64; 3],
    /// Periodic image counts.
    pub image: [i32; 3],
    /// Particle type index.
    pub kind: u16,
    /// Rigid body index, or [`NO_BODY`].
    pub body: u32,
}

/// One bond type: its name, coefficients of U = K (l − l0)² and its wall, if any.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BondTypeState {
    /// Name given to [`Bonds::add_type`].
    pub name: String,
    /// Stiffness K (kBT/rc²).
    pub k: f64,
    /// Rest length l0 (rc).
    pub l0: f64,
    /// The wall that keeps the bond short, if any (absent from the file when none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wall: Option<Wall>,
}

/// A [`System`] as plain data.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SystemState {
    /// The box.
    pub bx: BoxState,
    /// Particle types.
    pub types: Vec<ParticleType>,
    /// Every particle, by tag.
    pub particles: Vec<ParticleState>,
    /// Bond types.
    pub bond_types: Vec<BondTypeState>,
    /// Bonds in list order (the order the bond forces are added in).
    pub bonds: Vec<Bond>,
    /// Rigid bodies.
    pub bodies: Vec<RigidBody>,
}

/// A [`crate::Simulation`] as plain data: what [`crate::Simulation::state`] captures and
/// [`crate::Simulation::from_state`] continues from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimulationState {
    /// The system, re-sorted and wrapped at the neighbour-list build of the capture.
    pub system: SystemState,
    /// Step number (the pair noise is keyed on it).
    pub step: u64,
    /// Neighbour-list build count, the capture's build included (the re-sort schedule).
    pub rebuilds: u64,
    /// The Lees–Edwards protocol the simulation runs under.
    pub shear: Shear,
    /// The bond substeps it ran with: with more than one, the saved forces are the pair forces
    /// alone ([`crate::Settings::bond_substeps`]). Absent in older checkpoints: 1.
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub bond_substeps: u32,
}

fn one() -> u32 {
    1
}

fn is_one(n: &u32) -> bool {
    *n == 1
}

/// The error `e` with its field renamed to `field` (for the checks [`Bonds`] does itself).
fn renamed(e: EngineError, field: String) -> EngineError {
    match e {
        EngineError::InvalidParameter { value, allowed, .. } => EngineError::InvalidParameter { field, value, allowed },
        other => other,
    }
}

impl System {
    /// The system as plain data: particles by tag, bonds in list order, bodies as they are.
    pub fn state(&self) -> SystemState {
        let p = &self.particles;
        SystemState {
            bx: BoxState {
                lengths: self.bx.lengths(),
                shear_offset: self.bx.shear_offset(),
                shear_velocity: self.bx.shear_velocity(),
            },
            types: self.types.clone(),
            particles: (0..p.len() as u32)
                .map(|t| {
                    let i = p.index_of(t);
                    ParticleState {
                        pos: p.pos[i],
                        vel: p.vel[i],
                        force: p.force[i],
                        image: p.image[i],
                        kind: p.kind[i],
                        body: p.body[i],
                    }
                })
                .collect(),
            bond_types: self
                .bonds
                .types()
                .iter()
                .zip(self.bonds.type_names())
                .map(|(t, name)| BondTypeState { name: name.clone(), k: t.k, l0: t.l0, wall: t.wall })
                .collect(),
            bonds: self.bonds.list().to_vec(),
            bodies: self.bodies.clone(),
        }
    }

    /// Rebuilds a system from [`Self::state`]'s data with the same bits (particles stored in
    /// tag order), checking that it is consistent: positive finite box lengths, valid types,
    /// finite particle data, kinds, bond types and body indices in range, bonds between two
    /// different existing tags at most once, bodies whose members exist, belong to no other
    /// body and are exactly the particles that name the body.
    pub fn from_state(state: SystemState) -> Result<System, EngineError> {
        let SystemState { bx: b, types, particles, bond_types, bonds, bodies } = state;
        for (k, &l) in b.lengths.iter().enumerate() {
            if !(l > 0.0 && l.is_finite()) {
                return Err(EngineError::invalid(["box.lx", "box.ly", "box.lz"][k], l, "a positive finite length"));
            }
        }
        let mut bx = PeriodicBox::new(b.lengths, 0.0)?;
        bx.set_shear_state(b.shear_offset, b.shear_velocity)?;
        let mut sys = System::new(bx, types)?;
        let n = particles.len();
        if n > u32::MAX as usize {
            return Err(EngineError::invalid("particles", n, "fewer than 2^32 particles"));
        }
        let mut p = Particles::default();
        for (t, s) in particles.iter().enumerate() {
            if s.kind as usize >= sys.types.len() {
                return Err(EngineError::invalid(
                    format!("particles[{t}].kind"),
                    s.kind,
                    format!("a particle type index below {}", sys.types.len()),
                ));
            }
            if s.body != NO_BODY && s.body as usize >= bodies.len() {
                return Err(EngineError::invalid(
                    format!("particles[{t}].body"),
                    s.body,
                    format!("a body index below {} or {NO_BODY} (no body)", bodies.len()),
                ));
            }
            for (name, v) in [("pos", s.pos), ("vel", s.vel), ("force", s.force)] {
                if !v.iter().all(|x| x.is_finite()) {
                    return Err(EngineError::invalid(
                        format!("particles[{t}].{name}"),
                        format!("{v:?}"),
                        "finite components",
                    ));
                }
            }
            let tag = p.push(s.pos, s.kind);
            let i = p.index_of(tag);
            p.vel[i] = s.vel;
            p.force[i] = s.force;
            p.image[i] = s.image;
            p.body[i] = s.body;
        }
        let mut owner = vec![NO_BODY; n];
        for (k, body) in bodies.iter().enumerate() {
            body.check(&format!("bodies[{k}]"))?;
            for &t in &body.members {
                if t as usize >= n {
                    return Err(EngineError::invalid(
                        format!("bodies[{k}].members"),
                        t,
                        format!("a tag below {n} (the particle count)"),
                    ));
                }
                if owner[t as usize] != NO_BODY {
                    return Err(EngineError::invalid(
                        format!("bodies[{k}].members"),
                        t,
                        format!("a tag listed once (it is already a member of body {})", owner[t as usize]),
                    ));
                }
                owner[t as usize] = k as u32;
            }
        }
        for (t, s) in particles.iter().enumerate() {
            if s.body != owner[t] {
                return Err(EngineError::invalid(
                    format!("particles[{t}].body"),
                    s.body,
                    format!("{}, the body that lists it as a member ({NO_BODY} if none does)", owner[t]),
                ));
            }
        }
        let mut list = Bonds::new(n);
        for t in &bond_types {
            list.add_type(&t.name, BondType { k: t.k, l0: t.l0, wall: t.wall })?;
        }
        for (s, bond) in bonds.iter().enumerate() {
            for (end, tag) in [("a", bond.a), ("b", bond.b)] {
                if tag as usize >= n {
                    return Err(EngineError::invalid(
                        format!("bonds[{s}].{end}"),
                        tag,
                        format!("the tag of an existing particle (below {n})"),
                    ));
                }
            }
            if bond.kind as usize >= bond_types.len() {
                return Err(EngineError::invalid(
                    format!("bonds[{s}].kind"),
                    bond.kind,
                    format!("a bond type index below {}", bond_types.len()),
                ));
            }
            list.add(bond.a, bond.b, bond.kind).map_err(|e| renamed(e, format!("bonds[{s}]")))?;
        }
        sys.particles = p;
        sys.bonds = list;
        sys.bodies = bodies;
        Ok(sys)
    }
}
