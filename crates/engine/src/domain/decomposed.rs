//! One system integrated by many ranks, each owning the particles of one domain.
//!
//! Each rank stores its owned particles first and then ghosts: copies of the other ranks'
//! particles within `cutoff + skin` of its domain, received axis by axis (x, then y, then z,
//! each pass forwarding what the earlier ones received, so edge and corner ghosts arrive
//! too). Along the last cut axis (the *half axis*) ghosts come from the upper neighbour only:
//! a half shell, as in LAMMPS' and HOOMD-blue's newton-on exchanges, which halves the ghosts
//! of a grid cut along one axis. Positions are kept in the rank's own frame, the domain's
//! lower corner less one ghost width along each cut axis, in a local periodic box one ghost
//! width larger than the domain on each side of a cut axis (an uncut axis keeps the global
//! box's periodicity). Pairs of two ghosts are left out of the neighbour list, which also
//! drops the false pairs the local periodicity makes; those between an owned particle and an
//! upper ghost through the empty lower layer are farther apart than a ghost width at the
//! build, so never listed.
//!
//! Every pair and bond is computed on one rank (newton on), and the ghosts' forces are then
//! sent back to their owners: a pair of an owned particle and a ghost from beyond the upper
//! face along the half axis on this rank (its owner holds no ghosts from below); one with a
//! ghost from across another face (whose owner holds this rank's particle as a ghost too) on
//! the rank that owns the lower tag. So the virial and energies of all ranks add up to the
//! whole system's. Sums over ranks are taken in a fixed order ([`Comm::sum`]), the same bits
//! on every rank.
//!
//! At a neighbour-list rebuild (decided on the largest displacements over all ranks) particles
//! that left their domain migrate to the neighbour's, and the ghosts are chosen anew; between
//! rebuilds only the ghosts' positions and velocities travel. Runs are bit-identical for any
//! number of threads per rank; across rank counts the forces are summed in other orders, so
//! trajectories agree to round-off growing at the dynamics' Lyapunov rate.
//!
//! Rigid bodies are held whole by every rank and integrated by each from the same forces: a
//! rank places the beads that lie within its domain (owned) or a ghost width of it (ghosts)
//! from the bodies, with no messages, and each body's force and torque is the sum over ranks
//! (in a fixed order) of what its beads' copies received there, each pair having been computed
//! on one rank only.
//!
//! Under Lees–Edwards shear (flow along x, gradient along z) x is never cut. When z is not cut
//! either, the local box carries the shear as the global one does; when it is, the ghosts sent
//! across the global z boundary carry it: their x is shifted by ±γ Lz (continuous in time, taken
//! modulo Lx once per build) and their x velocity by ±γ̇ Lz, and a particle migrating across it
//! is shifted as the global box's wrap would.
//!
//! The Shardlow sweeps (`shardlow`, `shardlow-midpoint`) update the velocities pair after pair,
//! so no two ranks may update one particle at once. A rank first sweeps the pairs of two of
//! its own particles (all ranks together); then, colour by colour of the rank grid
//! ([`RankGrid::colour`]: ranks of one colour are never neighbours, and a domain is at least
//! two cutoffs wide, so no particle lies within the cutoff of two of them), the ranks of that
//! colour sweep the pairs of an owned particle and a ghost that they keep (by the rule above),
//! the ghosts' velocity changes are sent back to their owners and the ghosts
//! refreshed. Each pair is swept once, seeing its particles' current velocities, as in one
//! process; only the order differs, which the splitting leaves free: runs are bit-identical for
//! any thread count on a fixed grid and statistically the same across grids (not to round-off,
//! unlike velocity Verlet's).
//!
//! With bond substeps (r-RESPA), each substep refreshes the ghosts, computes the bonds this
//! rank keeps, returns the ghosts' shares and sums the bodies' bond forces over the ranks.
//!
//! What is decomposed: free particles, rigid bodies, DPD pair forces, bonds, Lees–Edwards
//! shear, under velocity Verlet and both Shardlow sweeps, with or without bond substeps.

use super::comm::Comm;
use super::grid::RankGrid;
use crate::bonds::{BondTally, Bonds};
use crate::core_grid::{CoreGrid, CoreTally};
use crate::cpu::{self, Choice, Kernels, Simd};
use crate::dpd::{DpdForce, PairInputs, PairTally};
use crate::error::EngineError;
use crate::neighbour::{NeighbourList, Top2};
use crate::particles::{NO_BODY, Particles};
use crate::pbc::PeriodicBox;
use crate::rigid::RigidBody;
use crate::shardlow::{Sweep, SweepInputs, SweepPart, SweepTally};
use crate::shear::Shear;
use crate::simulation::{Integrator, Settings, thermostat_split};
use crate::snapshot::SimulationState;
use crate::system::{ParticleType, System};
use crate::tensor::Sym3;
use crate::thermo::{Energies, KineticSums, Thermo, Virials, degrees_of_freedom};
use std::ops::Range;

/// Values per migrating particle: tag, kind, position, velocity, image, force (the force is
/// the next half kick's when a state is taken).
const MIGRANT: usize = 14;
/// Values per new ghost: tag, kind, position, velocity.
const GHOST: usize = 8;
/// Values per ghost update: position, velocity.
const UPDATE: usize = 6;

/// One pass of the ghost exchange: this rank sends the particles `send` (their positions moved
/// into the receiver's frame by `shift` along `axis`) to rank `to`, and receives the ghosts
/// `recv` (storage indices) from rank `from`.
#[derive(Clone, Debug)]
struct Pass {
    axis: usize,
    shift: f64,
    /// Under Lees–Edwards shear, for a pass across the global z boundary: the image count
    /// along z the receiver sees (±1; 0 otherwise), and for each particle sent the multiple of
    /// Lx taken off its x at the build (so that its x moves continuously with the strain).
    nz: f64,
    xwrap: Vec<f64>,
    to: usize,
    from: usize,
    send: Vec<u32>,
    recv: Range<usize>,
    /// The particles of `send` with bonds (storage indices), and the ghosts of `recv` with
    /// bonds: what a bond substep refreshes and returns (chosen by tag on both sides, so in
    /// the same order).
    send_bonded: Vec<u32>,
    recv_bonded: Vec<usize>,
}

/// A rigid-body bead this rank holds: where, which body and member, and the image counts that
/// place it in the local frame (local = body position − image · L − origin).
#[derive(Clone, Copy, Debug)]
struct LocalBead {
    index: usize,
    body: usize,
    member: usize,
    image: [i32; 3],
}

/// A system cut into domains over the ranks of a [`Comm`]; see the module docs.
pub struct Decomposed<'c> {
    comm: &'c dyn Comm,
    grid: RankGrid,
    global: PeriodicBox,
    local: PeriodicBox,
    /// Global position = local position + origin.
    origin: [f64; 3],
    cut: [bool; 3],
    ghost: f64,
    types: Vec<ParticleType>,
    inv_mass: Vec<f64>,
    n_tags: usize,
    dof: f64,
    dpd: DpdForce,
    /// The pair force the kernel computes: `dpd`, less the thermostat of the pairs the sweep
    /// takes.
    kernel_dpd: DpdForce,
    /// The thermostat sweep of the Shardlow integrators (none under velocity Verlet).
    sweep: Option<Sweep>,
    /// This rank's colour in the grid's colouring and the number of colours.
    colour: (usize, usize),
    settings: Settings,
    /// Every bond of the system (each rank holds them all).
    bonds: Bonds,
    /// The bonds this rank computes: those it keeps ([`keeps`]).
    local_bonds: Bonds,
    /// Every rigid body (each rank integrates them all, from forces summed over the ranks).
    bodies: Vec<RigidBody>,
    /// The type of every bead, by tag (beads are placed, not migrated).
    bead_kind: Vec<u16>,
    /// The bodies' beads this rank holds, sorted by body and member.
    beads: Vec<LocalBead>,
    /// Storage: owned free particles, owned beads, free ghosts (by pass), ghost beads.
    particles: Particles,
    n_free: usize,
    n_owned: usize,
    passes: Vec<Pass>,
    nl: NeighbourList,
    may_exclude: Vec<bool>,
    /// Per stored particle: a ghost, or an owned particle within a ghost width of a cut face
    /// at the build (the only ones that can have a ghost within the cutoff before the next).
    border: Vec<bool>,
    /// Per stored particle: a ghost owned by a rank across the upper face along the half axis
    /// (no rank there holds this rank's particles as ghosts, so every pair with one is kept
    /// here).
    beyond: Vec<bool>,
    step: u64,
    /// The strain now and at the last build (0 without shear).
    strain: f64,
    strain_at_build: f64,
    built_bond_generation: u64,
    pool: rayon::ThreadPool,
    tally: (PairTally, BondTally, Sym3, CoreTally),
    /// Scratch of the bodies' excluded-volume cores.
    cores: CoreGrid,
    kernels: Kernels,
}

impl<'c> Decomposed<'c> {
    /// Cuts `system` (the same on every rank) over the ranks of `comm` on `grid` (or the grid
    /// [`RankGrid::choose`] picks) and evaluates the forces of step `step`.
    pub fn new(
        comm: &'c dyn Comm,
        system: &System,
        dpd: DpdForce,
        settings: Settings,
        grid: Option<RankGrid>,
        step: u64,
    ) -> Result<Self, EngineError> {
        let mut sim = Self::assemble(comm, system, dpd, settings, grid, step)?;
        sim.rebuild()?;
        sim.compute_forces(true);
        sim.choose_kernels();
        Ok(sim)
    }

    /// Continues a run from a state that [`Self::state`] (on any number of ranks) or
    /// [`crate::Simulation::state`] captured, on the ranks of `comm`: the saved forces are kept
    /// (they were evaluated with half-step velocities that no longer exist) and the storage
    /// sorted as at the capture, so that on the same ranks and grid the run continues bit for
    /// bit; on others, within round-off.
    pub fn from_state(
        comm: &'c dyn Comm,
        state: SimulationState,
        dpd: DpdForce,
        settings: Settings,
        grid: Option<RankGrid>,
    ) -> Result<Self, EngineError> {
        if state.bond_substeps != settings.bond_substeps {
            return Err(EngineError::invalid(
                "bond_substeps",
                settings.bond_substeps,
                format!("the checkpoint's {} (its forces were saved for that integration)", state.bond_substeps),
            ));
        }
        let (step, rebuilds) = (state.step, state.rebuilds);
        let settings = Settings { shear: state.shear, ..settings };
        let system = System::from_state(state.system)?;
        let mut sim = Self::assemble(comm, &system, dpd, settings, grid, step)?;
        sim.nl.set_rebuilds(rebuilds.saturating_sub(1));
        sim.resort()?;
        sim.choose_kernels();
        Ok(sim)
    }

    /// The run as plain data (collective; every rank gets it): particles by tag with their
    /// forces, bonds, bodies, the step and the build count. Positions are first put in the form
    /// [`Self::from_state`] reads them back in and storage is re-sorted, so that this run
    /// continued and the one restored take identical steps.
    pub fn state(&mut self) -> Result<SimulationState, EngineError> {
        // Migrate and sort, then take the positions back from the global form the state holds
        // (as a restore reads them) and sort again on those.
        self.resort()?;
        let gathered = self.gather();
        for i in 0..self.n_free {
            let j = gathered.index_of(self.particles.tag[i]);
            self.particles.pos[i] = std::array::from_fn(|k| gathered.pos[j][k] - self.origin[k]);
            self.particles.image[i] = gathered.image[j];
            self.particles.vel[i] = gathered.vel[j];
        }
        self.resort()?;
        let system = self.whole(gathered)?;
        Ok(SimulationState {
            system: system.state(),
            step: self.step,
            rebuilds: self.nl.rebuilds(),
            shear: self.settings.shear,
            bond_substeps: self.settings.bond_substeps,
        })
    }

    /// The whole system as one process would hold it, on every rank (collective): the
    /// particles by tag ([`Self::gather`]), every bond and body, in the global box. What a
    /// trajectory frame or an analysis of the whole system reads.
    pub fn system(&self) -> System {
        self.whole(self.gather()).expect("the box and types of a running system are valid")
    }

    /// The system of the gathered `particles`, with every bond and body.
    fn whole(&self, particles: Particles) -> Result<System, EngineError> {
        let mut system = System::new(self.global, self.types.clone())?;
        system.particles = particles;
        system.bonds = self.bonds.clone();
        system.bodies = self.bodies.clone();
        Ok(system)
    }

    /// A rebuild that re-sorts storage, keeping the forces.
    fn resort(&mut self) -> Result<(), EngineError> {
        let every = self.settings.sort_every;
        self.settings.sort_every = 1;
        let done = self.rebuild();
        self.settings.sort_every = every;
        done
    }

    /// Checks the inputs and takes this rank's share of `system`, with its saved forces;
    /// nothing is built yet.
    fn assemble(
        comm: &'c dyn Comm,
        system: &System,
        dpd: DpdForce,
        settings: Settings,
        grid: Option<RankGrid>,
        step: u64,
    ) -> Result<Self, EngineError> {
        settings.validate()?;
        let refuse = |field: &str, value: String, allowed: &str| Err(EngineError::invalid(field, value, allowed));
        if settings.lambda != 0.5 {
            return refuse("lambda", settings.lambda.to_string(), "0.5 on several ranks");
        }
        if dpd.n_types() != system.types.len() {
            return refuse("pair coefficients", dpd.n_types().to_string(), "one row per particle type");
        }
        let ghost = dpd.cutoff() + settings.skin;
        let lengths = system.bx.lengths();
        let sheared = settings.shear != Shear::None;
        let grid = match grid {
            Some(g) => {
                if g.ranks() != comm.size() {
                    return refuse(
                        "ranks-grid",
                        format!("{:?}", g.dims),
                        &format!("a grid of as many domains as ranks ({})", comm.size()),
                    );
                }
                g.check(lengths, ghost)?;
                if sheared && g.dims[0] > 1 {
                    return refuse(
                        "ranks-grid",
                        format!("{}x{}x{}", g.dims[0], g.dims[1], g.dims[2]),
                        "a grid that does not cut x (the flow direction) under Lees–Edwards shear",
                    );
                }
                g
            }
            None => RankGrid::choose(comm.size(), lengths, ghost, sheared)?,
        };
        let me = grid.coords(comm.rank());
        let cut: [bool; 3] = std::array::from_fn(|k| grid.dims[k] > 1);
        let origin: [f64; 3] =
            std::array::from_fn(|k| if cut[k] { grid.lower_edge(k, me[k], lengths[k]) - ghost } else { 0.0 });
        let local_lengths: [f64; 3] = std::array::from_fn(|k| {
            if cut[k] {
                grid.lower_edge(k, me[k] + 1, lengths[k]) - grid.lower_edge(k, me[k], lengths[k]) + 2.0 * ghost
            } else {
                lengths[k]
            }
        });
        let mut local = PeriodicBox::new(local_lengths, 2.0 * dpd.cutoff())?;
        // The Lees–Edwards state of this step; the local box carries it when z is not cut
        // (otherwise the ghosts across the sheared boundary carry it themselves).
        let (strain, rate) = settings.shear.at(step as f64 * settings.dt);
        let mut global = system.bx;
        global.set_shear(strain, rate);
        if !cut[2] {
            local.set_shear(strain, rate);
        }
        let strain = if sheared { strain } else { 0.0 };
        let pool = rayon::ThreadPoolBuilder::new().num_threads(settings.threads).build().map_err(|e| {
            EngineError::invalid("threads", settings.threads, format!("a thread count the OS allows ({e})"))
        })?;
        let (kernel_dpd, sweep) = thermostat_split(system, &dpd, settings.integrator)?;
        // The owned particles, wrapped into the global box and moved into the local frame.
        let mut particles = Particles::default();
        let src = &system.particles;
        for i in (0..src.len()).filter(|&i| src.body[i] == NO_BODY) {
            let (mut r, mut img, mut v) = (src.pos[i], src.image[i], src.vel[i]);
            global.wrap(&mut r, &mut img, &mut v);
            if (0..3).all(|k| grid.owner_along(k, r[k], lengths[k]) == me[k]) {
                let r = std::array::from_fn(|k| r[k] - origin[k]);
                particles.push_tagged(src.tag[i], src.kind[i], r, v, img);
                *particles.force.last_mut().expect("just pushed") = src.force[i];
            }
        }
        let n_free = particles.len();
        Ok(Self {
            comm,
            grid,
            global,
            local,
            origin,
            cut,
            ghost,
            types: system.types.clone(),
            inv_mass: system.types.iter().map(|t| 1.0 / t.mass).collect(),
            n_tags: src.len(),
            dof: degrees_of_freedom(system),
            nl: NeighbourList::new(&local, dpd.cutoff(), settings.skin),
            dpd,
            kernel_dpd,
            sweep,
            colour: grid.colour(comm.rank()),
            settings,
            bonds: system.bonds.clone(),
            local_bonds: Bonds::default(),
            bodies: system.bodies.clone(),
            bead_kind: (0..src.len() as u32).map(|t| src.kind[src.index_of(t)]).collect(),
            beads: Vec::new(),
            particles,
            n_free,
            n_owned: n_free,
            passes: Vec::new(),
            may_exclude: Vec::new(),
            border: Vec::new(),
            beyond: Vec::new(),
            step,
            strain,
            strain_at_build: strain,
            built_bond_generation: u64::MAX,
            pool,
            tally: Default::default(),
            kernels: Kernels::detected(),
            cores: CoreGrid::default(),
        })
    }

    /// Every bond of the system (each rank holds them all).
    pub fn bonds(&self) -> &Bonds {
        &self.bonds
    }

    /// The bonds, to change between steps (crosslinks made and broken). Every rank must make
    /// the same changes; the next step then rebuilds the domains' shares.
    pub fn bonds_mut(&mut self) -> &mut Bonds {
        &mut self.bonds
    }

    /// The pairs closer than `range` (at most the cutoff) for which `eligible(a, b)` holds,
    /// over the whole system, as (lower tag, higher tag, distance) sorted by tags: the same
    /// list on every rank (collective). Each pair is found on the one rank that computes its
    /// force, in that rank's neighbour list.
    pub fn pairs_within(&self, range: f64, eligible: impl Fn(u32, u32) -> bool) -> Vec<(u32, u32, f64)> {
        let p = &self.particles;
        let mut mine = Vec::new();
        for (i, j) in self.nl.pairs() {
            let (a, b) = (p.tag[i].min(p.tag[j]), p.tag[i].max(p.tag[j]));
            if !eligible(a, b) {
                continue;
            }
            let l = self.distance(i, j);
            if l < range {
                mine.extend([a as f64, b as f64, l]);
            }
        }
        let mut all: Vec<(u32, u32, f64)> = self
            .comm
            .all_gather(&mine)
            .iter()
            .flat_map(|part| part.chunks_exact(3).map(|r| (r[0] as u32, r[1] as u32, r[2])).collect::<Vec<_>>())
            .collect();
        all.sort_by_key(|&(a, b, _)| (a, b));
        all
    }

    /// The lengths of the bonds `pairs` (tags), in their order, the same on every rank
    /// (collective): each measured on the rank that computes it (NaN for a pair farther apart
    /// than the ghost width, which no rank holds both beads of).
    pub fn bond_lengths(&self, pairs: &[(u32, u32)]) -> Vec<f64> {
        let mut mine = Vec::new();
        for (k, &(a, b)) in pairs.iter().enumerate() {
            if let Some((i, j)) = self.bond_here(a, b) {
                mine.extend([k as f64, self.distance(i, j)]);
            }
        }
        let mut out = vec![f64::NAN; pairs.len()];
        for part in self.comm.all_gather(&mine) {
            for r in part.chunks_exact(2) {
                out[r[0] as usize] = r[1];
            }
        }
        out
    }

    /// The unwrapped positions (position plus image counts times the box) of the particles
    /// `tags`, in their order, the same on every rank (collective): each sent by its owner.
    /// Cheaper than [`Self::gather`] when only a part of the system is wanted (the chains).
    pub fn unwrapped_positions(&self, tags: &[u32]) -> Vec<[f64; 3]> {
        let mut mine = Vec::new();
        for (k, &t) in tags.iter().enumerate() {
            if let Some(i) = self.particles.find(t)
                && i < self.n_owned
            {
                let (r, img, _) = self.global_position(i);
                mine.push(k as f64);
                mine.extend(self.global.unwrap(r, img));
            }
        }
        let mut out = vec![[f64::NAN; 3]; tags.len()];
        for part in self.comm.all_gather(&mine) {
            for r in part.chunks_exact(4) {
                out[r[0] as usize] = [r[1], r[2], r[3]];
            }
        }
        out
    }

    /// The minimum-image distance between storage indices `i` and `j`.
    fn distance(&self, i: usize, j: usize) -> f64 {
        let p = &self.particles;
        let d = self.local.minimum_image(std::array::from_fn(|k| p.pos[i][k] - p.pos[j][k]));
        (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
    }

    /// The rank grid in use.
    pub fn grid(&self) -> RankGrid {
        self.grid
    }

    /// Number of particles this rank owns.
    pub fn owned(&self) -> usize {
        self.n_owned
    }

    /// Number of ghosts this rank holds.
    pub fn ghosts(&self) -> usize {
        self.particles.len() - self.n_owned
    }

    /// The step reached.
    pub fn step(&self) -> u64 {
        self.step
    }

    /// The time reached (τ0).
    pub fn time(&self) -> f64 {
        self.step as f64 * self.settings.dt
    }

    /// Strain γ and strain rate γ̇ of the shear protocol at the current step.
    pub fn strain(&self) -> (f64, f64) {
        self.settings.shear.at(self.time())
    }

    /// The whole system's periodic box.
    pub fn global_box(&self) -> &PeriodicBox {
        &self.global
    }

    /// The pair force.
    pub fn dpd(&self) -> &DpdForce {
        &self.dpd
    }

    /// This rank's index in the communicator (rank 0 writes a run's files).
    pub fn rank(&self) -> usize {
        self.comm.rank()
    }

    /// The communicator the ranks share (for the caller's own collective operations, in the
    /// same order on every rank).
    pub fn comm(&self) -> &'c dyn Comm {
        self.comm
    }

    /// Neighbour-list rebuilds so far.
    pub fn rebuilds(&self) -> u64 {
        self.nl.rebuilds()
    }

    /// Advances `n` steps; the last one records virial and energies for [`Self::thermo`].
    pub fn run(&mut self, n: u64) -> Result<(), EngineError> {
        for k in 0..n {
            self.advance(k + 1 == n)?;
        }
        Ok(())
    }

    /// Advances one step on every rank (all ranks call it together): velocity Verlet, with the
    /// thermostat sweep first under `shardlow`, or between two half drifts under
    /// `shardlow-midpoint`, and with `bond_substeps` = n the bonds integrated on n substeps
    /// inside the step (n/2 on each side of the midpoint sweep): the order of
    /// [`crate::Simulation`]'s steps.
    pub fn advance(&mut self, measure: bool) -> Result<(), EngineError> {
        let dt = self.settings.dt;
        let h = 0.5 * dt;
        let midpoint = self.settings.integrator == Integrator::ShardlowMidpoint;
        let n = self.settings.bond_substeps;
        // Bonds changed since the build (the kinetics between steps): the substeps integrate
        // the new ones, so this rank's share of them and its ghosts are chosen anew first.
        if n > 1 && self.bonds.generation() != self.built_bond_generation {
            self.rebuild()?;
        }
        // 0. The sweep at the positions and velocities of step n (shardlow).
        let mut swept = if self.settings.integrator == Integrator::Shardlow {
            self.sweep_stages(measure)
        } else {
            SweepTally::default()
        };
        let strain_next = self.settings.shear.at((self.step + 1) as f64 * dt).0;
        let mid = self.settings.shear.at((self.step as f64 + 0.5) * dt);
        // 1. Half kick and drift of the owned free particles (with substeps: the half kick by
        // the pair forces, and the substeps), all the way or with the midpoint sweep to the
        // half step, where the sweep runs at the half-step positions and strain, the list
        // rebuilt first if they moved past the skin.
        let first_end = if midpoint { mid.0 } else { strain_next };
        let halves = if midpoint { 2 } else { 1 };
        let (mut top, mut bad) = if n > 1 {
            for b in &mut self.bodies {
                b.kick(h);
            }
            let (_, kicked) = self.kick_drift(h, 0.0, 0.0);
            let (top, bad) = self.bond_substeps(0, n / halves, self.strain_gain(first_end));
            (top, bad.min(kicked))
        } else {
            self.kick_drift(h, if midpoint { h } else { dt }, self.strain_gain(first_end))
        };
        if midpoint {
            self.set_strain(mid);
            let reached = self.agree_motion(top, bad)?;
            let slack = 0.5 * self.ghost * self.strain_gain(mid.0).abs();
            if reached.exceeds(self.settings.skin - slack) {
                self.rebuild()?;
            }
            // (The sweep refreshes the ghosts itself before it reads them.)
            swept = self.sweep_stages(measure);
            let dg = self.strain_gain(strain_next);
            (top, bad) = if n > 1 { self.bond_substeps(n / 2, n / 2, dg) } else { self.kick_drift(0.0, h, dg) };
        }
        let dg = self.strain_gain(strain_next);
        // 2. The bodies, and the beads this rank holds placed at the new step.
        let range = self.ghost;
        for b in &mut self.bodies {
            if n == 1 {
                b.kick(h);
                b.drift(dt);
            }
            let d2: f64 = b.vel.iter().map(|v| (v * dt).powi(2)).sum();
            if d2.is_nan() || d2 >= range * range {
                bad = bad.min(b.members[0]);
            }
        }
        self.set_strain(self.settings.shear.at((self.step + 1) as f64 * dt));
        self.place_beads();
        let affine = self.affine(dg);
        let p = &self.particles;
        let at_build = self.nl.positions_at_build();
        for i in self.n_free..self.n_owned {
            top = top.with(affine(&p.pos[i], &at_build[i]));
        }
        let top = self.agree_motion(top, bad)?;
        // 3. Neighbours: a rebuild with migration, or the ghosts' new positions.
        let slack = 0.5 * range * dg.abs();
        // Changed bonds change the domains' shares of them and the exclusions (every rank
        // changed them alike, so all agree).
        let bonds_changed = self.bonds.generation() != self.built_bond_generation;
        if bonds_changed || top.exceeds(self.settings.skin - slack) {
            self.rebuild()?;
        } else {
            self.update_ghosts();
        }
        // 4. Forces at the new step, and the second half kick.
        self.step += 1;
        self.compute_forces(measure);
        if measure {
            self.tally.0.dissipative += swept.dissipative;
            self.tally.0.random += swept.random;
        }
        let p = &mut self.particles;
        for i in 0..self.n_free {
            let im = h * self.inv_mass[p.kind[i] as usize];
            for k in 0..3 {
                p.vel[i][k] += im * p.force[i][k];
            }
        }
        for b in &mut self.bodies {
            b.kick(h);
        }
        self.place_beads();
        Ok(())
    }

    /// r-RESPA's inner loop on ranks ([`Settings::bond_substeps`] = n): the velocity-Verlet
    /// substeps `from..from + count` of dt/n under the bond forces alone, as in one process.
    /// The owned free particles without bonds drift those substeps' time in one pass; those
    /// with bonds and the bodies take the substeps, the ghosts refreshed and the bond forces
    /// on ghosts and bead copies brought together at each (collective). Returns the two
    /// largest displacements since the build (less the affine flow of the strain `dg`) and the
    /// lowest tag that jumped too far (`u32::MAX` if none).
    fn bond_substeps(&mut self, from: u32, count: u32, dg: f64) -> (Top2, u32) {
        let n = self.settings.bond_substeps;
        let dt = self.settings.dt;
        let (delta, range) = (dt / n as f64, self.ghost);
        let hd = 0.5 * delta;
        let p = &mut self.particles;
        let bonds = &self.bonds;
        let (movers, rest): (Vec<usize>, Vec<usize>) = (0..self.n_free).partition(|&i| bonds.count_of(p.tag[i]) > 0);
        let mut bad = u32::MAX;
        let span = delta * count as f64;
        // The bead copies with bonds: the only ones the bonds push, and the only ones placed
        // between the substeps (the step places all of them after its substeps).
        let bonded_beads: Vec<LocalBead> =
            self.beads.iter().filter(|b| bonds.count_of(self.bodies[b.body].members[b.member]) > 0).copied().collect();
        for i in rest {
            let mut d2 = 0.0;
            for k in 0..3 {
                let d = span * p.vel[i][k];
                p.pos[i][k] += d;
                d2 += d * d;
            }
            if d2.is_nan() || d2 >= range * range {
                bad = bad.min(p.tag[i]);
            }
        }
        let (mut fast, mut body_ft) = self.bond_forces(&bonded_beads);
        let inv_mass = self.inv_mass.clone();
        let kick = |p: &mut Particles, fast: &[[f64; 3]]| {
            for &i in &movers {
                let im = hd * inv_mass[p.kind[i] as usize];
                for c in 0..3 {
                    p.vel[i][c] += im * fast[i][c];
                }
            }
        };
        for k in from..from + count {
            let p = &mut self.particles;
            kick(p, &fast);
            for &i in &movers {
                let mut d2 = 0.0;
                for c in 0..3 {
                    p.pos[i][c] += delta * p.vel[i][c];
                    d2 += (dt * p.vel[i][c]).powi(2);
                }
                if d2.is_nan() || d2 >= range * range {
                    bad = bad.min(p.tag[i]);
                }
            }
            for (b, ft) in self.bodies.iter_mut().zip(body_ft.chunks_exact(6)) {
                b.kick_with(hd, [ft[0], ft[1], ft[2]], [ft[3], ft[4], ft[5]]);
                b.drift(delta);
            }
            self.set_strain(self.settings.shear.at((self.step as f64 + (k + 1) as f64 / n as f64) * dt));
            self.place_beads_of(Some(&bonded_beads));
            self.update_bonded_ghosts();
            (fast, body_ft) = self.bond_forces(&bonded_beads);
            kick(&mut self.particles, &fast);
            for (b, ft) in self.bodies.iter_mut().zip(body_ft.chunks_exact(6)) {
                b.kick_with(hd, [ft[0], ft[1], ft[2]], [ft[3], ft[4], ft[5]]);
            }
            self.place_beads_of(Some(&bonded_beads));
        }
        let affine = self.affine(dg);
        let p = &self.particles;
        let at_build = self.nl.positions_at_build();
        let top = (0..self.n_free).fold(Top2([0.0; 2]), |t, i| t.with(affine(&p.pos[i], &at_build[i])));
        (top, bad)
    }

    /// The bond forces at the current positions (the ghosts' with bonds current): on every
    /// particle this rank stores, the ghosts' shares added to their owners', and each body's
    /// bond force and torque (six values per body) from its bead copies with bonds (`beads`),
    /// summed over the ranks (collective).
    fn bond_forces(&mut self, beads: &[LocalBead]) -> (Vec<[f64; 3]>, Vec<f64>) {
        let p = &self.particles;
        let mut fast = vec![[0.0; 3]; p.len()];
        let (bonds, local) = (&self.local_bonds, &self.local);
        self.pool.install(|| bonds.compute(local, p, &mut fast));
        self.return_bonded_to_owners(&mut fast);
        let (mine, _) = self.body_sums_of(&fast, beads);
        let total = if self.bodies.is_empty() { mine } else { self.comm.sum(&mine) };
        (fast, total)
    }

    /// The strain from the last build to `strain` (0 without shear).
    fn strain_gain(&self, strain: f64) -> f64 {
        if self.settings.shear == Shear::None { 0.0 } else { strain - self.strain_at_build }
    }

    /// Sets the Lees–Edwards state (strain, rate) of the global box, and of the local one when
    /// it carries the shear (z not cut).
    fn set_strain(&mut self, (strain, rate): (f64, f64)) {
        if self.settings.shear == Shear::None {
            return;
        }
        self.global.set_shear(strain, rate);
        if !self.cut[2] {
            self.local.set_shear(strain, rate);
        }
        self.strain = strain;
    }

    /// A particle's displacement since the build (local position `r`, then `q`) less the
    /// affine flow of the strain `dg` gained since.
    fn affine(&self, dg: f64) -> impl Fn(&[f64; 3], &[f64; 3]) -> [f64; 3] + use<> {
        let (half_lz, z0) = (0.5 * self.global.lengths()[2], self.origin[2]);
        move |r, q| [r[0] - q[0] - dg * (q[2] + z0 - half_lz), r[1] - q[1], r[2] - q[2]]
    }

    /// Kicks the owned free particles by their forces for a time `kick` and drifts them for
    /// `drift`; returns the two largest displacements since the build (less the affine flow
    /// of the strain `dg`) and the lowest tag of a particle that moved farther than cutoff +
    /// skin in the drift (`u32::MAX` if none).
    fn kick_drift(&mut self, kick: f64, drift: f64, dg: f64) -> (Top2, u32) {
        let range = self.ghost;
        let affine = self.affine(dg);
        let p = &mut self.particles;
        let at_build = self.nl.positions_at_build();
        let (mut top, mut bad) = (Top2([0.0; 2]), u32::MAX);
        for i in 0..self.n_free {
            let im = kick * self.inv_mass[p.kind[i] as usize];
            let mut d2 = 0.0;
            for k in 0..3 {
                p.vel[i][k] += im * p.force[i][k];
                let d = drift * p.vel[i][k];
                p.pos[i][k] += d;
                d2 += d * d;
            }
            if d2.is_nan() || d2 >= range * range {
                bad = bad.min(p.tag[i]);
            }
            top = top.with(affine(&p.pos[i], &at_build[i]));
        }
        (top, bad)
    }

    /// The largest displacements over all ranks, or on every rank the error of a particle
    /// (the lowest tag over the ranks' `bad`) that moved too far (collective).
    fn agree_motion(&self, top: Top2, bad: u32) -> Result<Top2, EngineError> {
        let all = self.comm.all_gather(&[top.0[0], top.0[1], bad as f64]);
        let bad = all.iter().map(|v| v[2] as u32).min().unwrap_or(u32::MAX);
        if bad != u32::MAX {
            return Err(EngineError::BlowUp {
                step: self.step,
                tag: bad,
                what: format!("moved more than cutoff + skin = {} rc in one step", self.ghost),
            });
        }
        Ok(all.iter().fold(Top2([0.0; 2]), |t, v| t.merge(Top2([v[0], v[1]]))))
    }

    /// The thermostat sweep in stages (see the module docs), on every rank together: the pairs
    /// of two owned particles; then the ghosts' positions and velocities refreshed; then for
    /// each colour of the grid, the crossing pairs of that colour's ranks, the ghosts' velocity
    /// changes added to their owners' and (but after the last) the ghosts refreshed. Expects
    /// the owned particles' positions of the sweep's step, not the ghosts'; returns this rank's
    /// share of the impulses' virial when `measure`.
    fn sweep_stages(&mut self, measure: bool) -> SweepTally {
        let mut tally = SweepTally::default();
        let n_owned = self.n_owned;
        let ghosts = n_owned..self.passes.last().map_or(n_owned, |p| p.recv.end);
        let (colour, colours) = self.colour;
        let level = self.kernels.pair;
        let mut stage = |sim: &mut Self, part: SweepPart| {
            let Some(sweep) = &sim.sweep else { return };
            let p = &mut sim.particles;
            let inputs = SweepInputs {
                bx: &sim.local,
                pos: &p.pos,
                kind: &p.kind,
                tag: &p.tag,
                step: sim.step,
                seed: sim.settings.seed,
                dt: sim.settings.dt,
            };
            let (nl, vel) = (&sim.nl, &mut p.vel);
            let t = sim.pool.install(|| sweep.apply(level, nl, &inputs, vel, measure, None, part));
            tally.dissipative += t.dissipative;
            tally.random += t.random;
        };
        stage(self, SweepPart::Inner(n_owned));
        if self.passes.is_empty() {
            return tally;
        }
        self.update_ghosts();
        if self.sweep.is_none() {
            return tally;
        }
        for c in 0..colours {
            let before: Vec<[f64; 3]> = self.particles.vel[ghosts.clone()].to_vec();
            if c == colour {
                let rows = std::mem::take(&mut self.border);
                stage(self, SweepPart::Crossing { owned: n_owned, rows: &rows });
                self.border = rows;
            }
            // The ghosts now hold what the stage added to them (zero on the other ranks).
            for (v, b) in self.particles.vel[ghosts.clone()].iter_mut().zip(&before) {
                *v = std::array::from_fn(|k| v[k] - b[k]);
            }
            let mut vel = std::mem::take(&mut self.particles.vel);
            self.return_to_owners(&mut vel);
            self.particles.vel = vel;
            if c + 1 < colours {
                self.update_ghosts();
            }
        }
        tally
    }

    /// How far the image `image` of the box lies: (nx Lx + nz γ Lz, ny Ly, nz Lz), with the
    /// strain γ itself rather than the offset reduced modulo Lx, so that a bead placed by it
    /// moves continuously between builds.
    fn bead_shift(bx: &PeriodicBox, strain: f64, image: [i32; 3]) -> [f64; 3] {
        let [lx, ly, lz] = bx.lengths();
        let n = image.map(f64::from);
        [n[0] * lx + n[2] * strain * lz, n[1] * ly, n[2] * lz]
    }

    /// Sets the positions and velocities of the beads this rank holds from their bodies.
    fn place_beads(&mut self) {
        self.place_beads_of(None);
    }

    /// [`Self::place_beads`] for the bead copies `which` (sorted by body) alone, or all of them.
    fn place_beads_of(&mut self, which: Option<&[LocalBead]>) {
        let beads = which.unwrap_or(&self.beads);
        let p = &mut self.particles;
        let mut k = 0;
        while k < beads.len() {
            let index = beads[k].body;
            let body = &self.bodies[index];
            let motion = body.motion_of_members();
            while k < beads.len() && beads[k].body == index {
                let bead = &beads[k];
                let (s, mut v) = motion(bead.member);
                let shift = Self::bead_shift(&self.global, self.strain, bead.image);
                for c in 0..3 {
                    p.pos[bead.index][c] = body.com[c] + s[c] - shift[c] - self.origin[c];
                }
                v[0] -= self.global.image_velocity(bead.image);
                p.vel[bead.index] = v;
                k += 1;
            }
        }
    }

    /// Pair and bond forces on the owned particles (the ghosts' shares sent to their owners);
    /// with bond substeps the pair forces alone (the bonds' then evaluated for the virial and
    /// energies only, when `measure`), as in one process.
    fn compute_forces(&mut self, measure: bool) {
        let substeps = self.settings.bond_substeps > 1;
        let pool = &self.pool;
        let p = &mut self.particles;
        let mut force = std::mem::take(&mut p.force);
        force.iter_mut().for_each(|f| *f = [0.0; 3]);
        let inputs = local_pair_inputs(&self.local, p, &self.settings, self.step);
        let (pair, bonds) = pool.install(|| {
            let pair = self.kernel_dpd.compute_with(self.kernels.pair, &self.nl, &inputs, &mut force, measure);
            let bonds =
                if substeps { BondTally::default() } else { self.local_bonds.compute(&self.local, p, &mut force) };
            (pair, bonds)
        });
        self.return_to_owners(&mut force);
        // The cores on the particles this rank owns (beads of other bodies included, whose
        // bodies then gather them); each body's reaction is summed over the ranks with its
        // beads' forces.
        let owned = self.n_owned;
        let p = &self.particles;
        let (reaction, core) = pool.install(|| {
            self.cores.compute(&self.global, &self.bodies, &p.pos[..owned], self.origin, &p.body[..owned], &mut force)
        });
        self.particles.force = force;
        let (mut mine, mut rigid) = self.body_sums(&self.particles.force);
        for (m, r) in mine.iter_mut().zip(&reaction) {
            *m += r;
        }
        if !self.bodies.is_empty() {
            let total = self.comm.sum(&mine);
            for (b, ft) in self.bodies.iter_mut().zip(total.chunks_exact(6)) {
                b.force = [ft[0], ft[1], ft[2]];
                b.torque = [ft[3], ft[4], ft[5]];
            }
        }
        if measure {
            let bonds = if substeps {
                let p = &self.particles;
                let mut fast = vec![[0.0; 3]; p.len()];
                let tally = pool.install(|| self.local_bonds.compute(&self.local, p, &mut fast));
                rigid += self.body_sums(&fast).1;
                tally
            } else {
                bonds
            };
            self.tally = (pair, bonds, rigid, core);
        }
    }

    /// Each body's force and torque (six values per body) from the forces `force` on the bead
    /// copies this rank holds (each holding what was computed on this rank), and this rank's
    /// share of the rigid-body virial correction; summed over the ranks (in a fixed order),
    /// the bodies' totals.
    fn body_sums(&self, force: &[[f64; 3]]) -> (Vec<f64>, Sym3) {
        self.body_sums_of(force, &self.beads)
    }

    /// [`Self::body_sums`] over the bead copies `beads` (sorted by body) alone.
    fn body_sums_of(&self, force: &[[f64; 3]], beads: &[LocalBead]) -> (Vec<f64>, Sym3) {
        let mut mine = vec![0.0; 6 * self.bodies.len()];
        let mut virial = Sym3::default();
        let mut k = 0;
        while k < beads.len() {
            let body = beads[k].body;
            let end = k + beads[k..].iter().take_while(|b| b.body == body).count();
            let forces = beads[k..end].iter().map(|b| (b.member, force[b.index]));
            let (f, t, w) = self.bodies[body].sum_member_forces(forces);
            for c in 0..3 {
                mine[6 * body + c] += f[c];
                mine[6 * body + 3 + c] += t[c];
            }
            virial += w;
            k = end;
        }
        (mine, virial)
    }

    /// The observables of the last measured step, summed over ranks in a fixed order. Under
    /// `shardlow-midpoint` the kinetic part is that of the half-step velocities, as in one
    /// process ([`crate::thermo::kinetic_tensor_kicked`]).
    pub fn thermo(&self) -> Thermo {
        let p = &self.particles;
        let mut kin = Sym3::default();
        let bx = &self.global;
        let peculiar = |v: [f64; 3], z: f64| [v[0] - bx.streaming_velocity(z), v[1], v[2]];
        let h = if self.settings.integrator == Integrator::ShardlowMidpoint { 0.5 * self.settings.dt } else { 0.0 };
        for i in 0..self.n_free {
            let m = self.types[p.kind[i] as usize].mass;
            let v: [f64; 3] = std::array::from_fn(|k| p.vel[i][k] + h / m * p.force[i][k]);
            kin.add_outer(peculiar(v, p.pos[i][2] + self.origin[2] + h * v[2]), m);
        }
        // The bodies (the same on every rank) count on rank 0.
        let mut rotational = 0.0;
        if self.comm.rank() == 0 {
            for b in &self.bodies {
                kin.add_outer(peculiar(b.vel, b.com[2]), b.mass);
                rotational += b.rotational_energy();
            }
        }
        let (pair, bonds, rigid, core) = &self.tally;
        let mut mine: Vec<f64> = kin.0.to_vec();
        mine.push(pair.energy);
        for w in [pair.conservative, pair.dissipative, pair.random] {
            mine.extend(w.0);
        }
        mine.extend(rigid.0);
        mine.push(rotational);
        for (e, w) in bonds.energy.iter().zip(&bonds.virial) {
            mine.push(*e);
            mine.extend(w.0);
        }
        // The cores' energy and virial last.
        mine.push(core.energy);
        mine.extend(core.virial.0);
        let total = self.comm.sum(&mine);
        let at_core = total.len() - 7;
        let sym = |at: usize| Sym3(std::array::from_fn(|k| total[at + k]));
        let kin = sym(0);
        let n_bond_types = bonds.energy.len();
        let virials = Virials {
            conservative: sym(7),
            dissipative: sym(13),
            random: sym(19),
            bonds: (0..n_bond_types).map(|t| sym(33 + 7 * t)).collect(),
            rigid: sym(25),
            core: sym(at_core + 1),
        };
        let rotational = total[31];
        let energies = Energies {
            pair: total[6],
            bonds: (0..n_bond_types).map(|t| total[32 + 7 * t]).collect(),
            core: total[at_core],
        };
        let kin = KineticSums { tensor: kin, rotational, dof: self.dof };
        Thermo::from_sums(self.step, self.global.volume(), &kin, &virials, &energies)
    }

    /// The whole system's particles, by tag, on every rank: positions wrapped into the global
    /// box with their image counts, velocities, forces, types and bodies.
    pub fn gather(&self) -> Particles {
        const ROW: usize = MIGRANT + 1;
        let p = &self.particles;
        let mut mine = Vec::with_capacity(self.n_owned * ROW);
        for i in 0..self.n_owned {
            let (r, img, v) = self.global_position(i);
            mine.extend([p.tag[i] as f64, p.kind[i] as f64]);
            mine.extend(r);
            mine.extend(v);
            mine.extend(img.map(f64::from));
            mine.extend(p.force[i]);
            mine.push(p.body[i] as f64);
        }
        let mut rows: Vec<&[f64]> = Vec::with_capacity(self.n_tags);
        let all = self.comm.all_gather(&mine);
        for part in &all {
            rows.extend(part.chunks_exact(ROW));
        }
        rows.sort_by_key(|r| r[0] as u32);
        let mut out = Particles::default();
        for r in rows {
            let image = [r[8] as i32, r[9] as i32, r[10] as i32];
            out.push_tagged(r[0] as u32, r[1] as u16, [r[2], r[3], r[4]], [r[5], r[6], r[7]], image);
            *out.force.last_mut().expect("just pushed") = [r[11], r[12], r[13]];
            *out.body.last_mut().expect("just pushed") = r[14] as u32;
        }
        out.index_tags(self.n_tags);
        out
    }

    /// Total linear momentum over all ranks.
    pub fn momentum(&self) -> [f64; 3] {
        let p = &self.particles;
        let mut m = [0.0; 3];
        for i in 0..self.n_free {
            let mass = self.types[p.kind[i] as usize].mass;
            for k in 0..3 {
                m[k] += mass * p.vel[i][k];
            }
        }
        if self.comm.rank() == 0 {
            for b in &self.bodies {
                for k in 0..3 {
                    m[k] += b.mass * b.vel[k];
                }
            }
        }
        let s = self.comm.sum(&m);
        [s[0], s[1], s[2]]
    }

    /// Owned particle `i`'s position in the global box (wrapped), its image counts and its
    /// velocity in the box frame (changed by a wrap across the sheared boundary).
    fn global_position(&self, i: usize) -> ([f64; 3], [i32; 3], [f64; 3]) {
        let p = &self.particles;
        let mut r: [f64; 3] = std::array::from_fn(|k| p.pos[i][k] + self.origin[k]);
        let (mut img, mut v) = (p.image[i], p.vel[i]);
        self.global.wrap(&mut r, &mut img, &mut v);
        (r, img, v)
    }

    /// Migration, new ghosts, this rank's bonds and the neighbour list.
    fn rebuild(&mut self) -> Result<(), EngineError> {
        self.particles.truncate(self.n_free);
        self.migrate()?;
        self.n_free = self.particles.len();
        let every = self.settings.sort_every;
        if every > 0 && self.nl.rebuilds().is_multiple_of(every) {
            let p = &mut self.particles;
            p.index_tags(self.n_tags);
            let order = self.nl.sort_order(&self.local, &p.pos, &p.tag);
            p.permute(&order);
        }
        let (owned_beads, ghost_beads) = self.find_beads();
        self.beads.clear();
        self.push_beads(owned_beads);
        self.n_owned = self.particles.len();
        self.make_ghosts();
        self.beyond.clear();
        self.beyond.resize(self.particles.len(), false);
        let half = self.grid.half_axis();
        for pass in self.passes.iter().filter(|p| Some(p.axis) == half) {
            self.beyond[pass.recv.clone()].fill(true);
        }
        self.beyond.extend(ghost_beads.iter().map(|&(_, beyond)| beyond));
        self.push_beads(ghost_beads.into_iter().map(|(b, _)| b).collect());
        self.beads.sort_by_key(|b| (b.body, b.member));
        self.place_beads();
        self.particles.index_tags(self.n_tags);
        self.local_bonds = self.bonds.subset(|b| self.bond_here(b.a, b.b).is_some());
        self.check_bonds_kept()?;
        self.build_list(self.kernels.neighbour);
        self.strain_at_build = self.strain;
        self.built_bond_generation = self.bonds.generation();
        Ok(())
    }

    /// The storage indices of the particles tagged `a` and `b` if this rank computes their pair
    /// or bond: both are here, at least one is owned, and [`keeps`] says so.
    fn bond_here(&self, a: u32, b: u32) -> Option<(usize, usize)> {
        let p = &self.particles;
        let (i, j) = (p.find(a)?, p.find(b)?);
        keeps(self.n_owned, &p.tag, &self.beyond, i, j).then_some((i, j))
    }

    /// Checks that every bond is computed on exactly one rank (collective): a bond longer than
    /// the ghost width has both beads on no rank, and so is computed nowhere.
    fn check_bonds_kept(&self) -> Result<(), EngineError> {
        let kept = self.comm.all_gather(&[self.local_bonds.len() as f64]);
        if kept.iter().map(|k| k[0]).sum::<f64>() == self.bonds.len() as f64 {
            return Ok(());
        }
        // Rare (a blow-up): name the first bond not kept exactly once.
        let mine: Vec<f64> = self.local_bonds.list().iter().flat_map(|b| [b.a as f64, b.b as f64]).collect();
        let mut count = std::collections::HashMap::<(u32, u32), usize>::new();
        for part in self.comm.all_gather(&mine) {
            for r in part.chunks_exact(2) {
                *count.entry((r[0] as u32, r[1] as u32)).or_default() += 1;
            }
        }
        let bad =
            self.bonds.list().iter().find(|b| count.get(&(b.a, b.b)) != Some(&1)).expect("a bond kept twice or never");
        Err(EngineError::BlowUp {
            step: self.step,
            tag: bad.a,
            what: format!(
                "is bonded to tag {} farther than cutoff + skin = {} rc away: a bond that long cannot be \
                 computed across domains",
                bad.b, self.ghost
            ),
        })
    }

    /// Builds the neighbour list on the SIMD path `level`: pairs of two ghosts are dropped,
    /// and a pair of an owned particle and a ghost is kept where [`keeps`] says.
    fn build_list(&mut self, level: Simd) {
        let n_owned = self.n_owned;
        let p = &self.particles;
        let bonded_interact = self.settings.bonded_pairs_interact;
        let bonds = &self.bonds;
        let g = self.ghost;
        let lengths = self.local.lengths();
        let cut = self.cut;
        let near_face = |r: &[f64; 3]| (0..3).any(|k| cut[k] && (r[k] < 2.0 * g || r[k] >= lengths[k] - 2.0 * g));
        self.border.clear();
        self.border.extend((0..p.len()).map(|i| i >= n_owned || near_face(&p.pos[i])));
        self.may_exclude.clear();
        self.may_exclude.extend((0..p.len()).map(|i| {
            i >= n_owned
                || near_face(&p.pos[i])
                || p.body[i] != NO_BODY
                || (!bonded_interact && bonds.count_of(p.tag[i]) > 0)
        }));
        let body = &p.body;
        let tags = &p.tag;
        let pool = &self.pool;
        let (nl, local, may_exclude, beyond) = (&mut self.nl, &self.local, &self.may_exclude, &self.beyond);
        pool.install(|| {
            nl.build_with(level, local, &p.pos, may_exclude, |i, j| {
                !keeps(n_owned, tags, beyond, i, j)
                    || (body[i] != NO_BODY && body[i] == body[j])
                    || (!bonded_interact && bonds.contains(tags[i], tags[j]))
            })
        });
    }

    /// Times each SIMD path of the pair kernel and of the neighbour build on this rank's domain
    /// (best of three calls) and keeps the fastest, unless `BIOFILM_SIMD` fixes them, as a
    /// one-process [`crate::Simulation`] does. Every path gives the same bits, so ranks may
    /// choose differently; the list is rebuilt from the same positions and its count restored.
    fn choose_kernels(&mut self) {
        if self.kernels.choice == Choice::Environment {
            return;
        }
        let rebuilds = self.nl.rebuilds();
        let neighbour_s: Vec<(Simd, f64)> = cpu::available()
            .into_iter()
            .map(|level| (level, cpu::best_of_three(&mut || self.build_list(level))))
            .collect();
        self.nl.set_rebuilds(rebuilds);
        let p = &self.particles;
        let mut scratch = vec![[0.0; 3]; p.len()];
        let inputs = local_pair_inputs(&self.local, p, &self.settings, self.step);
        let (dpd, nl, pool) = (&self.kernel_dpd, &self.nl, &self.pool);
        let pair_s: Vec<(Simd, f64)> = cpu::available()
            .into_iter()
            .map(|level| {
                let time = cpu::best_of_three(&mut || {
                    pool.install(|| std::hint::black_box(dpd.compute_with(level, nl, &inputs, &mut scratch, false)));
                });
                (level, time)
            })
            .collect();
        self.kernels.keep_fastest(pair_s, neighbour_s);
    }

    /// The SIMD paths this rank runs on and how they were chosen.
    pub fn kernels(&self) -> &Kernels {
        &self.kernels
    }

    /// Returns on every rank an error if any rank met one (so that no rank waits for a message
    /// that a failed rank will never send): this rank's own, or one naming the first rank's.
    fn agree(&self, mine: Option<EngineError>) -> Result<(), EngineError> {
        let tag = |e: &EngineError| match e {
            EngineError::BlowUp { tag, .. } => *tag as f64,
            EngineError::InvalidParameter { .. } => f64::from(u32::MAX),
        };
        let flags = self.comm.all_gather(&mine.as_ref().map_or(vec![], |e| vec![tag(e)]));
        match (mine, flags.iter().position(|f| !f.is_empty())) {
            (Some(e), _) => Err(e),
            (None, Some(r)) => Err(EngineError::BlowUp {
                step: self.step,
                tag: flags[r][0] as u32,
                what: format!("failed on rank {r} (that rank's error says how)"),
            }),
            (None, None) => Ok(()),
        }
    }

    /// The bodies' beads within this rank's domain (owned) and within a ghost width of it
    /// (ghosts; along the half axis on the upper side only, as the free ghosts), each with the
    /// image counts that place it in the local frame, and each ghost with whether it lies
    /// beyond the upper face along the half axis; every rank finds them itself from the
    /// bodies, which it holds whole.
    fn find_beads(&self) -> (Vec<LocalBead>, Vec<(LocalBead, bool)>) {
        let lengths = self.global.lengths();
        let local = self.local.lengths();
        let me = self.grid.coords(self.comm.rank());
        let half = self.grid.half_axis();
        let (mut owned, mut ghosts) = (Vec::new(), Vec::new());
        for (body, b) in self.bodies.iter().enumerate() {
            for (member, (s, _)) in b.member_motion().into_iter().enumerate() {
                let mut r: [f64; 3] = std::array::from_fn(|k| b.com[k] + s[k]);
                let mut image = [0i32; 3];
                let (mut inside, mut mine, mut beyond) = (true, true, false);
                // z first: under shear, the image one period up in z is shifted along x.
                for k in [2, 1, 0] {
                    if k == 0 {
                        r[0] -= Self::bead_shift(&self.global, self.strain, [0, 0, image[2]])[0];
                    }
                    let n = (r[k] / lengths[k]).floor();
                    let wrapped = r[k] - n * lengths[k];
                    image[k] = n as i32;
                    if !self.cut[k] {
                        continue;
                    }
                    let here = self.grid.owner_along(k, wrapped, lengths[k]) == me[k];
                    mine &= here;
                    // The one image (if any) that lies in the local box [0, W).
                    let at = [0.0, lengths[k], -lengths[k]]
                        .into_iter()
                        .find(|&shift| (0.0..local[k]).contains(&(wrapped + shift - self.origin[k])));
                    match at {
                        Some(shift) => image[k] -= (shift / lengths[k]).round() as i32,
                        None => inside = false,
                    }
                    if Some(k) == half && !here {
                        // A ghost layer along the half axis: the upper one (kept) or the lower.
                        let upper = at.is_some_and(|shift| wrapped + shift - self.origin[k] >= 0.5 * local[k]);
                        beyond = upper;
                        inside &= upper;
                    }
                }
                let bead = LocalBead { index: 0, body, member, image };
                if mine {
                    owned.push(bead);
                } else if inside {
                    ghosts.push((bead, beyond));
                }
            }
        }
        (owned, ghosts)
    }

    /// Appends `beads` to storage (their positions are set by [`Self::place_beads`]).
    fn push_beads(&mut self, beads: Vec<LocalBead>) {
        for mut bead in beads {
            let tag = self.bodies[bead.body].members[bead.member];
            bead.index = self.particles.len();
            self.particles.push_tagged(tag, self.bead_kind[tag as usize], [0.0; 3], [0.0; 3], bead.image);
            *self.particles.body.last_mut().expect("just pushed") = bead.body as u32;
            self.beads.push(bead);
        }
    }

    /// Wraps the owned particles along uncut axes and sends those that left the domain along a
    /// cut axis to the neighbour that owns them now.
    fn migrate(&mut self) -> Result<(), EngineError> {
        let lengths = self.global.lengths();
        let p = &mut self.particles;
        // Along an uncut axis the local box is the global one (sheared with it when z is not
        // cut); along a cut axis every owned particle still lies inside the local box, so the
        // wrap leaves it alone there.
        for i in 0..p.len() {
            self.local.wrap(&mut p.pos[i], &mut p.image[i], &mut p.vel[i]);
        }
        let (offset, jump) = (self.global.shear_offset(), self.global.shear_velocity());
        let rank = self.comm.rank();
        let me = self.grid.coords(rank);
        for axis in (0..3).filter(|&k| self.cut[k]) {
            let p = &mut self.particles;
            let pd = self.grid.dims[axis];
            let (down, up) = (self.grid.neighbour(rank, axis, false), self.grid.neighbour(rank, axis, true));
            let (mut to_down, mut to_up) = (Vec::new(), Vec::new());
            let mut keep = Vec::with_capacity(p.len());
            let mut lost = None;
            for i in 0..p.len() {
                let mut x = p.pos[i][axis] + self.origin[axis];
                let (mut img, mut r, mut v) = (p.image[i], p.pos[i], p.vel[i]);
                let crossing = if x < 0.0 {
                    -1.0
                } else if x >= lengths[axis] {
                    1.0
                } else {
                    0.0
                };
                if crossing != 0.0 {
                    x -= crossing * lengths[axis];
                    img[axis] += crossing as i32;
                    if axis == 2 && self.settings.shear != Shear::None {
                        // Across the sheared boundary (x is not cut under shear).
                        r[0] -= crossing * offset;
                        v[0] -= crossing * jump;
                        let n = (r[0] / lengths[0]).floor();
                        r[0] -= n * lengths[0];
                        img[0] += n as i32;
                    }
                }
                let c = self.grid.owner_along(axis, x, lengths[axis]);
                if c == me[axis] {
                    keep.push(i);
                    continue;
                }
                let out = if c == (me[axis] + pd - 1) % pd {
                    &mut to_down
                } else if c == (me[axis] + 1) % pd {
                    &mut to_up
                } else {
                    lost.get_or_insert(EngineError::BlowUp {
                        step: self.step,
                        tag: p.tag[i],
                        what: format!("left its domain by more than one neighbour along {}", ["x", "y", "z"][axis]),
                    });
                    continue;
                };
                // In the receiver's frame: its origin along `axis`.
                r[axis] = x - (self.grid.lower_edge(axis, c, lengths[axis]) - self.ghost);
                out.extend([p.tag[i] as f64, p.kind[i] as f64]);
                out.extend(r);
                out.extend(v);
                out.extend(img.map(f64::from));
                out.extend(p.force[i]);
            }
            if keep.len() < p.len() {
                let order: Vec<u32> = keep.iter().map(|&i| i as u32).collect();
                compact(p, &order);
            }
            self.agree(lost)?;
            let p = &mut self.particles;
            let from_up = self.comm.exchange(down, &to_down, up);
            let from_down = self.comm.exchange(up, &to_up, down);
            for r in from_up.chunks_exact(MIGRANT).chain(from_down.chunks_exact(MIGRANT)) {
                p.push_tagged(
                    r[0] as u32,
                    r[1] as u16,
                    [r[2], r[3], r[4]],
                    [r[5], r[6], r[7]],
                    [r[8] as i32, r[9] as i32, r[10] as i32],
                );
                *p.force.last_mut().expect("just pushed") = [r[11], r[12], r[13]];
            }
        }
        Ok(())
    }

    /// Chooses and receives the ghosts, axis by axis.
    fn make_ghosts(&mut self) {
        self.passes.clear();
        let lengths = self.global.lengths();
        let local = self.local.lengths();
        let rank = self.comm.rank();
        let me = self.grid.coords(rank);
        let g = self.ghost;
        for axis in (0..3).filter(|&k| self.cut[k]) {
            let pd = self.grid.dims[axis];
            let here = self.grid.lower_edge(axis, me[axis], lengths[axis]);
            let candidates = self.particles.len();
            // Along the half axis only the pass that receives the upper neighbour's lower layer.
            let directions: &[bool] = if Some(axis) == self.grid.half_axis() { &[false] } else { &[false, true] };
            for &up in directions {
                let to = self.grid.neighbour(rank, axis, up);
                let from = self.grid.neighbour(rank, axis, !up);
                let c = if up { (me[axis] + 1) % pd } else { (me[axis] + pd - 1) % pd };
                let wraps = if up { me[axis] == pd - 1 } else { me[axis] == 0 };
                let period = if wraps { if up { -lengths[axis] } else { lengths[axis] } } else { 0.0 };
                let shift = here - self.grid.lower_edge(axis, c, lengths[axis]) + period;
                let p = &self.particles;
                let send: Vec<u32> = (0..candidates as u32)
                    .filter(|&i| p.body[i as usize] == NO_BODY)
                    .filter(|&i| {
                        let x = p.pos[i as usize][axis];
                        if up { x >= local[axis] - 2.0 * g } else { x < 2.0 * g }
                    })
                    .collect();
                // Across the sheared boundary the receiver sees the image one period up (nz = 1)
                // or down, shifted along x by nz δ and moving by nz u.
                let nz = if axis == 2 && wraps && self.settings.shear != Shear::None {
                    if up { -1.0 } else { 1.0 }
                } else {
                    0.0
                };
                let (dx, du) = (nz * self.strain * lengths[2], nz * self.global.shear_velocity());
                let mut xwrap = Vec::with_capacity(if nz != 0.0 { send.len() } else { 0 });
                let mut data = Vec::with_capacity(send.len() * GHOST);
                for &i in &send {
                    let i = i as usize;
                    let (mut r, mut v) = (p.pos[i], p.vel[i]);
                    r[axis] += shift;
                    if nz != 0.0 {
                        let x = r[0] + dx;
                        let w = (x / lengths[0]).floor() * lengths[0];
                        xwrap.push(w);
                        r[0] = x - w;
                        v[0] += du;
                    }
                    data.extend([p.tag[i] as f64, p.kind[i] as f64]);
                    data.extend(r);
                    data.extend(v);
                }
                let got = self.comm.exchange(to, &data, from);
                let p = &mut self.particles;
                let start = p.len();
                for r in got.chunks_exact(GHOST) {
                    p.push_tagged(r[0] as u32, r[1] as u16, [r[2], r[3], r[4]], [r[5], r[6], r[7]], [0; 3]);
                }
                let bonded = |i: usize| self.bonds.count_of(p.tag[i]) > 0;
                let send_bonded = send.iter().copied().filter(|&i| bonded(i as usize)).collect();
                let recv_bonded = (start..p.len()).filter(|&k| bonded(k)).collect();
                let recv = start..p.len();
                self.passes.push(Pass { axis, shift, nz, xwrap, to, from, send, recv, send_bonded, recv_bonded });
            }
        }
    }

    /// Sends the owned particles' (and forwarded ghosts') positions and velocities to the
    /// ranks that hold them as ghosts, in the passes' order.
    fn update_ghosts(&mut self) {
        let lz = self.global.lengths()[2];
        for pass in &self.passes {
            let p = &self.particles;
            let (dx, du) = (pass.nz * self.strain * lz, pass.nz * self.global.shear_velocity());
            let mut data = Vec::with_capacity(pass.send.len() * UPDATE);
            for (k, &i) in pass.send.iter().enumerate() {
                let (mut r, mut v) = (p.pos[i as usize], p.vel[i as usize]);
                r[pass.axis] += pass.shift;
                if pass.nz != 0.0 {
                    r[0] += dx - pass.xwrap[k];
                    v[0] += du;
                }
                data.extend(r);
                data.extend(v);
            }
            let got = self.comm.exchange(pass.to, &data, pass.from);
            let p = &mut self.particles;
            for (k, r) in pass.recv.clone().zip(got.chunks_exact(UPDATE)) {
                p.pos[k] = [r[0], r[1], r[2]];
                p.vel[k] = [r[3], r[4], r[5]];
            }
        }
    }

    /// The ghosts' positions of the particles with bonds, sent by their owners in the passes'
    /// order: what a bond substep needs of the ghosts (collective).
    fn update_bonded_ghosts(&mut self) {
        let lz = self.global.lengths()[2];
        for pass in &self.passes {
            let p = &self.particles;
            let dx = pass.nz * self.strain * lz;
            let mut data = Vec::with_capacity(pass.send_bonded.len() * 3);
            let mut wraps = pass.send.iter().zip(&pass.xwrap);
            for &i in &pass.send_bonded {
                let mut r = p.pos[i as usize];
                r[pass.axis] += pass.shift;
                if pass.nz != 0.0 {
                    // The x wrap taken off this particle at the build (send_bonded follows send).
                    let w = wraps.find(|(j, _)| **j == i).map(|(_, w)| *w).expect("a bonded particle sent");
                    r[0] += dx - w;
                }
                data.extend(r);
            }
            let got = self.comm.exchange(pass.to, &data, pass.from);
            let p = &mut self.particles;
            for (&k, r) in pass.recv_bonded.iter().zip(got.chunks_exact(3)) {
                p.pos[k] = [r[0], r[1], r[2]];
            }
        }
    }

    /// [`Self::return_to_owners`] for the ghosts with bonds alone (the others hold no bond
    /// force).
    fn return_bonded_to_owners(&self, values: &mut [[f64; 3]]) {
        for pass in self.passes.iter().rev() {
            let data: Vec<f64> = pass.recv_bonded.iter().flat_map(|&k| values[k]).collect();
            let got = self.comm.exchange(pass.from, &data, pass.to);
            for (&i, f) in pass.send_bonded.iter().zip(got.chunks_exact(3)) {
                for k in 0..3 {
                    values[i as usize][k] += f[k];
                }
            }
        }
    }

    /// Sends what the ghosts hold in `values` (one entry per stored particle: forces, or the
    /// sweep's velocity changes) back along the passes, last pass first, and adds it to the
    /// particles they copy.
    fn return_to_owners(&self, values: &mut [[f64; 3]]) {
        for pass in self.passes.iter().rev() {
            let data: Vec<f64> = pass.recv.clone().flat_map(|k| values[k]).collect();
            let got = self.comm.exchange(pass.from, &data, pass.to);
            for (&i, f) in pass.send.iter().zip(got.chunks_exact(3)) {
                for k in 0..3 {
                    values[i as usize][k] += f[k];
                }
            }
        }
    }
}

/// Whether this rank computes the pair or bond of storage indices `i` and `j`: never for two
/// ghosts; always for two owned particles, or an owned particle and a ghost `beyond` the upper
/// face along the half axis (whose owner does not hold this rank's particles); else, for a
/// ghost of a neighbour across another face (which holds the owned one as a ghost too), when
/// the owned one has the lower tag.
fn keeps(n_owned: usize, tag: &[u32], beyond: &[bool], i: usize, j: usize) -> bool {
    match (i >= n_owned, j >= n_owned) {
        (false, false) => true,
        (true, true) => false,
        (false, true) => beyond[j] || tag[i] < tag[j],
        (true, false) => beyond[i] || tag[j] < tag[i],
    }
}

/// What the pair kernel reads of a rank's storage `p` in its local box at `step`.
fn local_pair_inputs<'a>(local: &'a PeriodicBox, p: &'a Particles, settings: &Settings, step: u64) -> PairInputs<'a> {
    PairInputs {
        bx: local,
        pos: &p.pos,
        vel: &p.vel,
        kind: &p.kind,
        tag: &p.tag,
        step,
        seed: settings.seed,
        dt: settings.dt,
        record: None,
    }
}

/// Keeps the particles at storage indices `order` (ascending), in that order, in place.
fn compact(p: &mut Particles, order: &[u32]) {
    fn pick<T: Copy>(v: &mut Vec<T>, order: &[u32]) {
        for (k, &i) in order.iter().enumerate() {
            v[k] = v[i as usize];
        }
        v.truncate(order.len());
    }
    pick(&mut p.pos, order);
    pick(&mut p.vel, order);
    pick(&mut p.force, order);
    pick(&mut p.image, order);
    pick(&mut p.tag, order);
    pick(&mut p.kind, order);
    pick(&mut p.body, order);
}
