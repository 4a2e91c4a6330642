//! What a biofilm's dynamics run on: the whole system in this process ([`Simulation`]), or one
//! rank's domain of a system cut over the ranks of a communicator ([`Decomposed`], issue 12).
//! The kinetics, the observables, the writers and the checkpoints of a run go through
//! [`Dynamics`], so that `biofilm run` is the same loop in one process and under `mpirun`.
//!
//! On ranks, the methods marked *collective* exchange messages: every rank must call them
//! together, in the same order (every rank runs the same loop, so they do).

use biofilm_engine::cpu::Kernels;
use biofilm_engine::domain::{Comm, Decomposed, RankGrid};
use biofilm_engine::{Bonds, DpdForce, EngineError, PeriodicBox, Simulation, SimulationState, System, Thermo};
use std::borrow::Cow;

/// Where a biofilm's dynamics run.
#[derive(Clone, Copy)]
pub enum Decomposition<'c> {
    /// The whole system in this process (threads: `run.threads`).
    Whole,
    /// Cut over the ranks of `comm`, on `grid` or the grid with the fewest ghosts.
    Ranks {
        /// The ranks (MPI processes, or threads in tests).
        comm: &'c dyn Comm,
        /// The rank grid, if given (`--ranks-grid`).
        grid: Option<RankGrid>,
    },
}

impl Decomposition<'_> {
    /// Whether this process writes a run's files: the one process, or rank 0.
    pub fn is_root(&self) -> bool {
        match self {
            Self::Whole => true,
            Self::Ranks { comm, .. } => comm.rank() == 0,
        }
    }
}

/// The dynamics of a biofilm: one process's simulation, or this rank's part of a decomposed one.
// One value per run, never moved in a loop: the variants' sizes do not matter.
#[allow(clippy::large_enum_variant)]
pub enum Dynamics<'c> {
    /// The whole system in this process.
    One(Simulation),
    /// This rank's domain.
    Ranks(Decomposed<'c>),
}

impl<'c> Dynamics<'c> {
    /// The one-process simulation, if that is what runs, to change (what only one process
    /// does: a shear protocol started mid-run).
    pub fn one_mut(&mut self) -> Option<&mut Simulation> {
        match self {
            Self::One(s) => Some(s),
            Self::Ranks(_) => None,
        }
    }

    /// Whether this process writes the run's files: always in one process, rank 0 on ranks.
    pub fn is_root(&self) -> bool {
        match self {
            Self::One(_) => true,
            Self::Ranks(d) => d.rank() == 0,
        }
    }

    /// Advances one step, recording virials and energies when `measure` (collective).
    pub fn advance(&mut self, measure: bool) -> Result<(), EngineError> {
        match self {
            Self::One(s) => s.advance(measure),
            Self::Ranks(d) => d.advance(measure),
        }
    }

    /// Advances `n` steps, the last one measured (collective).
    pub fn run(&mut self, n: u64) -> Result<(), EngineError> {
        match self {
            Self::One(s) => s.run(n),
            Self::Ranks(d) => d.run(n),
        }
    }

    /// The step reached.
    pub fn step(&self) -> u64 {
        match self {
            Self::One(s) => s.step(),
            Self::Ranks(d) => d.step(),
        }
    }

    /// The time reached (τ0).
    pub fn time(&self) -> f64 {
        match self {
            Self::One(s) => s.time(),
            Self::Ranks(d) => d.time(),
        }
    }

    /// Strain γ and strain rate γ̇ of the shear protocol at the current step.
    pub fn strain(&self) -> (f64, f64) {
        match self {
            Self::One(s) => s.strain(),
            Self::Ranks(d) => d.strain(),
        }
    }

    /// The whole system's periodic box.
    pub fn bx(&self) -> &PeriodicBox {
        match self {
            Self::One(s) => &s.system.bx,
            Self::Ranks(d) => d.global_box(),
        }
    }

    /// The pair force.
    pub fn dpd(&self) -> &DpdForce {
        match self {
            Self::One(s) => s.dpd(),
            Self::Ranks(d) => d.dpd(),
        }
    }

    /// Temperature, pressure tensor and energies of the last measured step (collective).
    pub fn thermo(&self) -> Thermo {
        match self {
            Self::One(s) => s.thermo(),
            Self::Ranks(d) => d.thermo(),
        }
    }

    /// The exact state, as a checkpoint holds it; on ranks the same on every rank and
    /// readable on any number of ranks (collective).
    pub fn state(&mut self) -> Result<SimulationState, EngineError> {
        match self {
            Self::One(s) => Ok(s.state()),
            Self::Ranks(d) => d.state(),
        }
    }

    /// The SIMD paths the pair kernel and neighbour build run on (rank 0's on ranks).
    pub fn kernels(&self) -> &Kernels {
        match self {
            Self::One(s) => s.kernels(),
            Self::Ranks(d) => d.kernels(),
        }
    }

    /// Every bond of the system (each rank holds them all).
    pub fn bonds(&self) -> &Bonds {
        match self {
            Self::One(s) => &s.system.bonds,
            Self::Ranks(d) => d.bonds(),
        }
    }

    /// The bonds, to change between steps; every rank must make the same changes.
    pub fn bonds_mut(&mut self) -> &mut Bonds {
        match self {
            Self::One(s) => &mut s.system.bonds,
            Self::Ranks(d) => d.bonds_mut(),
        }
    }

    /// The whole system (collective on ranks, where it is gathered onto every rank).
    pub fn system(&self) -> Cow<'_, System> {
        match self {
            Self::One(s) => Cow::Borrowed(&s.system),
            Self::Ranks(d) => Cow::Owned(d.system()),
        }
    }

    /// The unwrapped positions of the particles `tags`, in their order (collective).
    pub fn unwrapped_positions(&self, tags: &[u32]) -> Vec<[f64; 3]> {
        match self {
            Self::One(s) => {
                let (p, bx) = (&s.system.particles, &s.system.bx);
                tags.iter().map(|&t| bx.unwrap(p.pos[p.index_of(t)], p.image[p.index_of(t)])).collect()
            }
            Self::Ranks(d) => d.unwrapped_positions(tags),
        }
    }
}
