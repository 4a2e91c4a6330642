//! `biofilm-engine`: a dissipative particle dynamics engine that knows nothing about biofilms.
//!
//! Plain data flows through a few stages, after OpenMM's System / Force / Integrator split:
//! a [`System`] (box, types, particles, bonds, rigid bodies) is what is simulated; the
//! [`DpdForce`] and the bond table are the forces; a [`Simulation`] owns the neighbour list
//! and integrates. Units: lengths in rc, energies in kBT, times in τ0, masses in m.

#![warn(missing_docs)]

pub mod body_core;
pub mod bonds;
pub mod core_grid;
pub mod cpu;
pub mod domain;
pub mod dpd;
pub mod error;
pub mod gsd;
pub mod neighbour;
pub mod noise;
#[cfg(target_arch = "x86_64")]
mod pack;
pub mod particles;
pub mod pbc;
pub mod rigid;
pub mod setup;
pub mod shardlow;
pub mod shear;
pub mod simulation;
pub mod snapshot;
pub mod system;
pub mod tensor;
pub mod thermo;
pub mod timing;
mod warm;

pub use body_core::Core;
pub use bonds::{Bond, BondType, Bonds, Wall};
pub use dpd::DpdForce;
pub use error::EngineError;
pub use particles::{NO_BODY, Particles};
pub use pbc::PeriodicBox;
pub use rigid::RigidBody;
pub use simulation::{Integrator, Settings, Simulation};
pub use snapshot::{BondTypeState, BoxState, ParticleState, SimulationState, SystemState};
pub use system::{ParticleType, System};
pub use tensor::Sym3;
pub use thermo::Thermo;
