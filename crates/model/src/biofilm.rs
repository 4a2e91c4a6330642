//! A running biofilm: the engine's dynamics (in one process, or cut over ranks) plus the
//! crosslink kinetics applied to its bonds every τ_G, and the model's observables. The
//! crosslinks are the engine's bonds of types `crosslink_pp` and `crosslink_pb`: nothing else
//! records who is bound to whom.
//!
//! On ranks every rank holds the whole `Biofilm` but its dynamics' one domain; the kinetics
//! object is held whole by every rank and, fed the same candidates and links (gathered from
//! every rank in tag order), draws the same events on all of them.

use crate::builder::{self, Built, Role, bond_types};
use crate::config::Config;
use crate::dynamics::{Decomposition, Dynamics};
use crate::kinetics::{Candidate, Channel, Crosslinker, Event, EventKind, Link};
use crate::rng_streams;
use biofilm_engine::domain::Decomposed;
use biofilm_engine::{Bonds, EngineError, Settings, Simulation, SimulationState};

/// The model's observables at one moment: one row of `timeseries.csv`.
pub use crate::files::timeseries::Row as Observables;

/// The crosslinks among `bonds` as (lower tag, higher tag, channel), by increasing first tag
/// (the order of the bond list depends on past removals; the kinetics must not).
fn crosslinks_in(bonds: &Bonds) -> Vec<(u32, u32, Channel)> {
    let mut links: Vec<(u32, u32, Channel)> = bonds
        .list()
        .iter()
        .filter_map(|bond| {
            let channel = match bond.kind {
                bond_types::CROSSLINK_PP => Channel::PolymerPolymer,
                bond_types::CROSSLINK_PB => Channel::PolymerBacterium,
                _ => return None,
            };
            Some((bond.a.min(bond.b), bond.a.max(bond.b), channel))
        })
        .collect();
    links.sort_by_key(|l| l.0);
    links
}

/// Applies a window's events to the crosslink bonds.
fn apply_events(events: &[Event], bonds: &mut Bonds) {
    for e in events {
        match e.kind {
            EventKind::Create => {
                let kind = match e.channel {
                    Channel::PolymerPolymer => bond_types::CROSSLINK_PP,
                    Channel::PolymerBacterium => bond_types::CROSSLINK_PB,
                };
                bonds.add(e.a, e.b, kind).expect("the kinetics only pairs free linkers");
            }
            EventKind::Break | EventKind::Forced => {
                bonds.remove(e.a, e.b).expect("a broken crosslink was a bond");
            }
        }
    }
}

/// The engine settings a configuration asks for.
fn engine_settings(config: &Config) -> Settings {
    Settings {
        dt: config.run.dt,
        integrator: config.run.integrator,
        bond_substeps: config.run.bond_substeps,
        skin: config.run.skin,
        seed: config.run.seed,
        threads: config.run.threads,
        bonded_pairs_interact: config.interactions.bonded_pairs_interact,
        ..Settings::default()
    }
}

/// The simulation and its crosslinks.
pub struct Biofilm<'c> {
    /// The engine's dynamics.
    pub sim: Dynamics<'c>,
    /// The configuration it was built from.
    pub config: Config,
    roles: Vec<Role>,
    kinetics: Crosslinker,
    window: u64,
    chains: Vec<Vec<u32>>,
}

impl<'c> Biofilm<'c> {
    /// Starts the simulation of a built system in this process, after letting it settle for
    /// `run.settle` with hardened shells (see [`crate::config::Run::settle`]): the settled
    /// positions and velocities are the state at step 0.
    pub fn new(config: &Config, built: Built) -> Result<Self, EngineError> {
        Self::new_on(config, built, Decomposition::Whole)
    }

    /// The same on `decomposition`. On ranks every rank builds the same system (the builder is
    /// deterministic) and settles it whole in its own process — the settling is short, and so
    /// every decomposition starts from the same bits — then takes its domain of it.
    pub fn new_on(config: &Config, built: Built, decomposition: Decomposition<'c>) -> Result<Self, EngineError> {
        let settings = engine_settings(config);
        let settle_steps = (config.run.settle / config.run.dt).round() as u64;
        let sim = if settle_steps > 0 {
            let hardened = builder::pair_force(config, Some(config.run.settle_repulsion))?;
            let settle = Settings { seed: rng_streams::settle(config.run.seed), ..settings.clone() };
            let mut sim = Simulation::new(built.system, hardened, settle)?;
            sim.run(settle_steps)?;
            match decomposition {
                Decomposition::Whole => Dynamics::One(sim.restart(built.dpd, settings)?),
                Decomposition::Ranks { comm, grid } => {
                    Dynamics::Ranks(Decomposed::new(comm, &sim.system, built.dpd, settings, grid, 0)?)
                }
            }
        } else {
            match decomposition {
                Decomposition::Whole => Dynamics::One(Simulation::new(built.system, built.dpd, settings)?),
                Decomposition::Ranks { comm, grid } => {
                    Dynamics::Ranks(Decomposed::new(comm, &built.system, built.dpd, settings, grid, 0)?)
                }
            }
        };
        Ok(Self::with_dynamics(config, built.roles, sim))
    }

    /// Continues from a checkpoint on `decomposition` (any number of ranks, whatever the number
    /// that wrote it): `built` is the freshly built model of `config` (for the roles and pair
    /// force; its system is not used), `state` the saved simulation (its shear protocol
    /// included), `window` the index of the next kinetics window. The saved simulation must hold
    /// as many particles as `config` builds (one role per bead).
    pub fn restore(
        config: &Config,
        built: Built,
        state: SimulationState,
        window: u64,
        decomposition: Decomposition<'c>,
    ) -> Result<Self, EngineError> {
        let (saved, n) = (state.system.particles.len(), built.roles.len());
        if saved != n {
            return Err(EngineError::invalid(
                "particles",
                saved,
                format!("{n}, the beads of the configuration (is the checkpoint from another configuration?)"),
            ));
        }
        let settings = engine_settings(config);
        let sim = match decomposition {
            Decomposition::Whole => Dynamics::One(Simulation::from_state(state, built.dpd, settings)?),
            Decomposition::Ranks { comm, grid } => {
                Dynamics::Ranks(Decomposed::from_state(comm, state, built.dpd, settings, grid)?)
            }
        };
        let mut bio = Self::with_dynamics(config, built.roles, sim);
        bio.window = window;
        Ok(bio)
    }

    fn with_dynamics(config: &Config, roles: Vec<Role>, sim: Dynamics<'c>) -> Self {
        let mut chains = vec![Vec::new(); config.polymers.chains];
        for (t, r) in roles.iter().enumerate() {
            if let Role::Polymer(c) = r {
                chains[*c as usize].push(t as u32);
            }
        }
        Self {
            kinetics: Crosslinker::new(&config.crosslinks, roles.len(), config.run.seed),
            sim,
            config: config.clone(),
            roles,
            window: 0,
            chains,
        }
    }

    /// Index of the next kinetics window.
    pub fn window(&self) -> u64 {
        self.window
    }

    /// Role of each tag.
    pub fn roles(&self) -> &[Role] {
        &self.roles
    }

    /// Channel of a crosslink between `a` and `b`, if their roles allow one.
    pub fn channel(&self, a: u32, b: u32) -> Option<Channel> {
        match (self.roles[a as usize], self.roles[b as usize]) {
            (Role::Polymer(c), Role::Polymer(d)) if c != d => Some(Channel::PolymerPolymer),
            (Role::Polymer(_), Role::Sticky(_)) | (Role::Sticky(_), Role::Polymer(_)) => {
                Some(Channel::PolymerBacterium)
            }
            _ => None,
        }
    }

    /// Eligible pairs (by type rules and distance r_min ≤ l ≤ r_max) from the neighbour list,
    /// by increasing tags (collective on ranks: gathered from every rank).
    pub fn candidates(&self) -> Vec<Candidate> {
        let (r_min, r_max) = (self.config.crosslinks.r_min, self.config.crosslinks.r_max);
        let candidate = |a: u32, b: u32, length: f64| {
            let channel = self.channel(a, b)?;
            (r_min..=r_max).contains(&length).then_some(Candidate { a: a.min(b), b: a.max(b), channel, length })
        };
        let mut out: Vec<Candidate> = match &self.sim {
            Dynamics::One(sim) => {
                let (p, bx) = (&sim.system.particles, &sim.system.bx);
                sim.neighbour_list()
                    .pairs()
                    .filter_map(|(i, j)| {
                        let (a, b) = (p.tag[i], p.tag[j]);
                        self.channel(a, b)?;
                        let d = bx.minimum_image(std::array::from_fn(|k| p.pos[i][k] - p.pos[j][k]));
                        candidate(a, b, (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt())
                    })
                    .collect()
            }
            Dynamics::Ranks(d) => d
                .pairs_within(r_max.next_up(), |a, b| self.channel(a, b).is_some())
                .into_iter()
                .filter_map(|(a, b, length)| candidate(a, b, length))
                .collect(),
        };
        // The pair list's order depends on the storage order; the kinetics must not.
        out.sort_by_key(|c| (c.a, c.b));
        out
    }

    /// The current crosslinks (the engine's crosslink bonds) with their lengths, by increasing
    /// first tag (the order of the bond list depends on past removals; the kinetics must not);
    /// collective on ranks.
    pub fn links(&self) -> Vec<Link> {
        let links = crosslinks_in(self.sim.bonds());
        let lengths: Vec<f64> = match &self.sim {
            Dynamics::One(sim) => {
                let (p, bx) = (&sim.system.particles, &sim.system.bx);
                links
                    .iter()
                    .map(|&(a, b, _)| {
                        let (i, j) = (p.index_of(a), p.index_of(b));
                        let d = bx.minimum_image(std::array::from_fn(|k| p.pos[i][k] - p.pos[j][k]));
                        (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
                    })
                    .collect()
            }
            Dynamics::Ranks(d) => d.bond_lengths(&links.iter().map(|l| (l.0, l.1)).collect::<Vec<_>>()),
        };
        links.iter().zip(lengths).map(|(&(a, b, channel), length)| Link { a, b, channel, length }).collect()
    }

    /// One kinetics update: runs the window and applies its events to the bonds (collective on
    /// ranks, where every rank draws the same events and applies them to its copy).
    pub fn update_crosslinks(&mut self) -> Vec<Event> {
        let (cands, links) = (self.candidates(), self.links());
        let events = self.kinetics.window(self.window, &cands, &links);
        self.window += 1;
        apply_events(&events, self.sim.bonds_mut());
        events
    }

    /// Number of (p–p, p–b) crosslinks.
    pub fn counts(&self) -> (usize, usize) {
        let bonds = self.sim.bonds().list();
        let of = |kind| bonds.iter().filter(|b| b.kind == kind).count();
        (of(bond_types::CROSSLINK_PP), of(bond_types::CROSSLINK_PB))
    }

    /// Mean radius of gyration of the chains, from unwrapped positions (collective on ranks).
    pub fn radius_of_gyration(&self) -> f64 {
        if self.chains.is_empty() {
            return 0.0;
        }
        let tags: Vec<u32> = self.chains.concat();
        let all = self.sim.unwrapped_positions(&tags);
        let mut total = 0.0;
        let mut at = 0;
        for chain in &self.chains {
            let r = &all[at..at + chain.len()];
            at += chain.len();
            let n = r.len() as f64;
            let c: [f64; 3] = std::array::from_fn(|k| r.iter().map(|x| x[k]).sum::<f64>() / n);
            total += (r.iter().map(|x| (0..3).map(|k| (x[k] - c[k]).powi(2)).sum::<f64>()).sum::<f64>() / n).sqrt();
        }
        total / self.chains.len() as f64
    }

    /// All observables now (the engine's virial and energies come from its last measured step;
    /// collective on ranks).
    pub fn observables(&self) -> Observables {
        let th = self.sim.thermo();
        let n = self.roles.len() as f64;
        let (n_pp, n_pb) = self.counts();
        let total = (n_pp + n_pb) as f64;
        let mut anchored = std::collections::BTreeSet::new();
        for l in self.sim.bonds().list().iter().filter(|b| b.kind == bond_types::CROSSLINK_PB) {
            for t in [l.a, l.b] {
                if let Role::Sticky(body) = self.roles[t as usize] {
                    anchored.insert(body);
                }
            }
        }
        let eb = &th.energies.bonds;
        Observables {
            step: self.sim.step(),
            time: self.sim.time(),
            temperature: th.temperature,
            pressure: th.pressure(),
            e_pair: th.energies.pair / n,
            e_backbone: eb.first().copied().unwrap_or(0.0) / n,
            e_crosslink: eb.iter().skip(1).sum::<f64>() / n,
            n_pp,
            n_pb,
            x: if total > 0.0 { n_pp as f64 / total } else { 0.0 },
            y: if total > 0.0 { n_pb as f64 / total } else { 0.0 },
            rg: self.radius_of_gyration(),
            anchored_bacteria: anchored.len(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::builder::build;
    use crate::snapshot::Snapshot;

    #[test]
    fn a_checkpoint_of_another_configuration_is_refused() {
        // Found probing what the `checkpoint` fuzz target restores: a checkpoint restored
        // against a configuration of fewer beads (e.g. an edited config.toml before
        // `biofilm run --resume`) panicked indexing the roles at the first kinetics window.
        let text = "[box]\nlength = 4.0\n[bacteria]\ncount = 1\nradius = 1.0\nlength = 1.0\nbeads = 40\n\
                    [polymers]\nchains = 2\nlength = 6\n[run]\nthreads = 1\n";
        let config = Config::from_toml(text).unwrap();
        let mut bio = Biofilm::new(&config, build(&config).unwrap()).unwrap();
        let snapshot = Snapshot::capture(&mut bio).unwrap();
        let mut other = config.clone();
        other.bx.density = 1.0;
        let e = snapshot.restore(&other, build(&other).unwrap()).err().expect("refused").to_string();
        assert!(e.contains("`particles`: 188") && e.contains("another configuration"), "{e}");
        assert!(snapshot.restore(&config, build(&config).unwrap()).is_ok());
    }
}
