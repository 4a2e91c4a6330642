//! The saved state of a biofilm simulation: the engine's [`SimulationState`] (particles with
//! their forces and image counts, bonds — the crosslinks among them —, rigid bodies, the step,
//! the neighbour-list build count and the shear protocol) and the index of the next kinetics
//! window. It is what every checkpoint of the [`crate::run_loop`] holds; every f64
//! round-trips through JSON, so a restored biofilm continues bit for bit.

use crate::biofilm::Biofilm;
use crate::builder::Built;
use crate::config::Config;
use crate::dynamics::Decomposition;
use anyhow::Result;
use biofilm_engine::SimulationState;
use serde::{Deserialize, Serialize};

/// The state of a [`Biofilm`] at the end of a step.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Snapshot {
    simulation: SimulationState,
    window: u64,
}

impl Snapshot {
    /// Captures `bio` (collective on ranks, where every rank gets the whole state). The engine
    /// re-sorts and rebuilds its neighbour list first, as a restored simulation does, so that
    /// the one continued and the one restored take identical steps.
    pub fn capture(bio: &mut Biofilm) -> Result<Self> {
        Ok(Self { simulation: bio.sim.state()?, window: bio.window() })
    }

    /// Continues the saved simulation of `config` in this process (under the shear protocol it
    /// was saved with); `built` is the freshly built model of `config` (for its roles and pair
    /// force; its particles are not used).
    pub fn restore(&self, config: &Config, built: Built) -> Result<Biofilm<'static>> {
        self.restore_on(config, built, Decomposition::Whole)
    }

    /// The same on `decomposition`: any number of ranks, whatever the number that captured it.
    pub fn restore_on<'c>(
        &self,
        config: &Config,
        built: Built,
        decomposition: Decomposition<'c>,
    ) -> Result<Biofilm<'c>> {
        Ok(Biofilm::restore(config, built, self.simulation.clone(), self.window, decomposition)?)
    }

    /// The step at which the snapshot was taken.
    pub fn step(&self) -> u64 {
        self.simulation.step
    }

    /// The number of beads the snapshot holds.
    pub fn beads(&self) -> usize {
        self.simulation.system.particles.len()
    }
}
