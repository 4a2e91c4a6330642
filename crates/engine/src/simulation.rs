//! A running simulation: a [`System`] advanced by the Groot–Warren velocity-Verlet integrator
//! under DPD pair forces, bonds and rigid-body constraints.
//!
//! One step (times in τ0):
//! 1. half kick and drift: v ← v + ½dt f/m, r ← r + dt v (bodies: NO_SQUISH);
//! 2. the velocities the dissipative force sees: ṽ = v + (λ − ½) dt f/m (λ = ½ is LAMMPS
//!    `fix nve`, for which ṽ is the half-step velocity itself);
//! 3. neighbour-list rebuild if some particle moved more than half the skin;
//! 4. forces at step n + 1;
//! 5. half kick: v ← v + ½dt f/m.
//!
//! Under a shear protocol ([`Shear`]) the box's Lees–Edwards offset and velocity jump are set
//! from γ(t_{n+1}) right after the drift. The rebuild test then uses displacements relative to
//! the affine flow since the build, p_i = Δr_i − Δγ (z_i,build − Lz/2) x̂ with Δγ the strain
//! since the build: for any pair and image, r_ij = S r_ij,build + p_i − p_j with the shear
//! S = 1 + Δγ x̂ẑᵀ, whose smallest singular value is at least 1 − |Δγ|/2, so no pair can come
//! from beyond R = `cutoff + skin` to within `cutoff` while the two largest |p| plus R |Δγ|/2
//! stay within the skin. (Plain displacements plus the offset's slide would also be a bound,
//! but a loose one: in steady flow the particles at the sheared boundary stream at ±u/2 while
//! their images slide by u, and the list would be rebuilt far more often.) Particles are wrapped (and
//! their velocity jumped) at rebuilds, as in LAMMPS and HOOMD: between rebuilds a particle that
//! left through the sheared boundary keeps the velocity of the image frame it moved into. Under
//! oscillatory shear that frame accelerates, so such a particle misses the frame's acceleration
//! γ0 ω² Lz for at most a rebuild interval (a few steps).

use crate::bonds::BondTally;
use crate::core_grid::CoreGrid;
use crate::cpu::{self, Choice, Kernels, Simd};
use crate::dpd::{DpdForce, PairInputs};
use crate::error::EngineError;
use crate::neighbour::{MAX_CELLS, NeighbourList, Top2};
use crate::particles::NO_BODY;
use crate::rigid;
use crate::shardlow::{PairCache, Sweep, SweepInputs, SweepPart, SweepTally};
/// The strain protocol the settings hold (owned by [`crate::shear`]).
pub use crate::shear::Shear;
use crate::snapshot::SimulationState;
use crate::system::System;
use crate::thermo::{Energies, Thermo, Virials};
use crate::timing::{Phase, PhaseClock, PhaseTimes};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// Integrator and bookkeeping settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Settings {
    /// Time step dt (τ0).
    pub dt: f64,
    /// How the DPD thermostat is integrated.
    pub integrator: Integrator,
    /// Groot–Warren λ of the velocity prediction (0.5 = plain velocity Verlet); it only acts on
    /// the pairs whose dissipative force is a force (all with [`Integrator::VelocityVerlet`],
    /// those with a rigid-body bead with [`Integrator::Shardlow`]).
    pub lambda: f64,
    /// Verlet skin (rc).
    pub skin: f64,
    /// Substeps of the bond forces per step (r-RESPA, Tuckerman et al. 1992): with n > 1 the
    /// pair forces kick the velocities at the step's start and end as usual, and inside the
    /// step n velocity-Verlet substeps of dt/n integrate the bonds (stiff crosslinks) alone.
    /// 1 is plain velocity Verlet.
    pub bond_substeps: u32,
    /// Seed of the pair noise.
    pub seed: u64,
    /// Worker threads (results do not depend on it).
    pub threads: usize,
    /// Whether bonded pairs keep their DPD pair force.
    pub bonded_pairs_interact: bool,
    /// Re-sort particle storage by cell every this many neighbour-list rebuilds (0 = never).
    pub sort_every: u64,
    /// Lees–Edwards shear protocol (flow along x, gradient along z).
    pub shear: Shear,
}

impl Default for Settings {
    fn default() -> Self {
        Self {
            dt: 0.01,
            integrator: Integrator::VelocityVerlet,
            lambda: 0.5,
            skin: 0.3,
            bond_substeps: 1,
            seed: 1,
            threads: 1,
            bonded_pairs_interact: true,
            sort_every: 20,
            shear: Shear::None,
        }
    }
}

/// The integrator of the DPD equations of motion.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Integrator {
    /// Velocity Verlet with the dissipative and random pair forces in the force (Groot–Warren,
    /// LAMMPS `pair dpd` with `fix nve`): the dissipative force sees a velocity half a step old,
    /// and the temperature rises with dt (at ρ = 3, A = 25, γ = 4.5: +0.4 % at dt = 0.01, +3 %
    /// at 0.04).
    #[default]
    VelocityVerlet,
    /// The thermostat split off as an exact pairwise Ornstein–Uhlenbeck sweep before each
    /// velocity-Verlet step of the conservative forces ([`crate::shardlow`]; Shardlow 2003, as
    /// LAMMPS `fix shardlow`), which adds no time-step error to the temperature. Pairs with a
    /// rigid-body bead keep their dissipative and random forces (a bead's velocity is its
    /// body's): every particle type must then be all rigid-body beads or all free particles.
    Shardlow,
    /// The same sweep placed between two half drifts of the free particles, at the half-step
    /// positions: kick, half drift, sweep, half drift, forces, kick (the BAOAB order of
    /// Leimkuhler and Matthews 2013 with the pairwise sweep as the O step). It samples
    /// configurations with a smaller time-step error than [`Self::Shardlow`]'s sweep before
    /// the step, at about 20 % more per step (the sweep finds its pairs itself at the half-step
    /// positions instead of reusing the force kernel's).
    ShardlowMidpoint,
}

impl Settings {
    /// Checks every field, naming the first bad one.
    pub fn validate(&self) -> Result<(), EngineError> {
        if !(self.dt > 0.0 && self.dt.is_finite()) {
            return Err(EngineError::invalid("dt", self.dt, "a positive finite time step"));
        }
        if !(0.0..=1.0).contains(&self.lambda) {
            return Err(EngineError::invalid("lambda", self.lambda, "a value in [0, 1]"));
        }
        if !(self.skin > 0.0 && self.skin.is_finite()) {
            return Err(EngineError::invalid("skin", self.skin, "a positive finite length"));
        }
        if self.threads == 0 {
            return Err(EngineError::invalid("threads", self.threads, "at least 1"));
        }
        if self.bond_substeps == 0 {
            return Err(EngineError::invalid("bond_substeps", self.bond_substeps, "at least 1"));
        }
        if self.integrator == Integrator::ShardlowMidpoint && self.bond_substeps > 1 && self.bond_substeps % 2 == 1 {
            return Err(EngineError::invalid(
                "bond_substeps",
                self.bond_substeps,
                "1 or an even number with the shardlow-midpoint integrator (half of the substeps run on each \
                 side of its sweep)",
            ));
        }
        self.shear.validate()
    }
}

/// A system together with its forces, neighbour list and integrator state.
pub struct Simulation {
    /// The simulated system. Between steps its velocities, bonds and bodies' momenta may be
    /// changed freely; positions changed by hand need [`Self::resort_now`] afterwards, since the
    /// neighbour list (and the pairs the thermostat sweep reuses) hold for the positions the
    /// step left.
    pub system: System,
    dpd: DpdForce,
    /// The pair force the kernel evaluates: `dpd`, less the thermostat of the swept pairs.
    kernel_dpd: DpdForce,
    /// With [`Integrator::Shardlow`], the thermostat sweep of the free particles' pairs.
    sweep: Option<Sweep>,
    /// The pairs the kernel found at the last force evaluation, for the sweep that follows.
    found: PairCache,
    settings: Settings,
    nl: NeighbourList,
    step: u64,
    pool: Arc<rayon::ThreadPool>,
    built_bond_generation: u64,
    predicted: Vec<[f64; 3]>,
    /// With bond substeps, the bond forces at the current positions (the particles' `force`
    /// then holds the pair forces alone).
    fast: Vec<[f64; 3]>,
    may_exclude: Vec<bool>,
    virials: Virials,
    energies: Energies,
    strain: f64,
    strain_at_build: f64,
    kernels: Kernels,
    /// Scratch of the bodies' excluded-volume cores.
    cores: CoreGrid,
    /// Wall time per phase of the steps so far.
    clock: PhaseClock,
    /// Re-sorts of the particles' storage so far (storage indices change only then).
    sorts: u64,
    /// Who takes part in the bond substeps, kept while the bonds and the storage order last.
    substep_plan: SubstepPlan,
}

/// The particles the bond substeps move, by storage index, for one bond set and storage order.
#[derive(Clone, Debug, Default)]
struct SubstepPlan {
    /// (bond generation, storage re-sorts, particle count) this plan holds for.
    key: Option<(u64, u64, usize)>,
    /// The free particles with bonds.
    movers: Vec<usize>,
    /// Per particle, whether it is one of `movers`.
    moving: Vec<bool>,
    /// Per body, its members with bonds as (member index, storage index).
    bonded: Vec<Vec<(usize, usize)>>,
    /// Every particle with a bond: the only entries of the bond forces the substeps write.
    touched: Vec<usize>,
}

impl SubstepPlan {
    /// The bond forces of `sys` at its current positions into the entries of `fast` of the
    /// particles with bonds (`touched`, the only ones bonds write), the others left as they
    /// were: what the substeps read, without clearing every particle's entry at every substep.
    fn bond_forces(&self, sys: &System, fast: &mut Vec<[f64; 3]>) {
        fast.resize(sys.particles.len(), [0.0; 3]);
        for &i in &self.touched {
            fast[i] = [0.0; 3];
        }
        sys.bonds.compute(&sys.bx, &sys.particles, fast);
    }
}

/// What the pair kernel reads of `sys` at `step`: the dissipative force sees the predicted
/// velocities when λ ≠ ½ (Groot–Warren), else the current ones.
fn pair_inputs<'a>(
    sys: &'a System,
    settings: &Settings,
    predicted: &'a [[f64; 3]],
    step: u64,
    record: Option<&'a PairCache>,
) -> PairInputs<'a> {
    PairInputs {
        bx: &sys.bx,
        pos: &sys.particles.pos,
        vel: if settings.lambda != 0.5 { predicted } else { &sys.particles.vel },
        kind: &sys.particles.kind,
        tag: &sys.particles.tag,
        step,
        seed: settings.seed,
        dt: settings.dt,
        record,
    }
}

/// The pair force the kernel computes under `integrator` and the thermostat sweep beside it:
/// `dpd` itself and none under velocity Verlet; under the Shardlow integrators `dpd` less the
/// thermostat of the pairs of free particles, which the sweep takes (none if no such pair has
/// a γ). The same for one process and for a rank's domain.
pub(crate) fn thermostat_split(
    system: &System,
    dpd: &DpdForce,
    integrator: Integrator,
) -> Result<(DpdForce, Option<Sweep>), EngineError> {
    Ok(match integrator {
        Integrator::VelocityVerlet => (dpd.clone(), None),
        Integrator::Shardlow | Integrator::ShardlowMidpoint => {
            let (forces, gamma) = dpd.split_thermostat(&free_types(system)?);
            let masses: Vec<f64> = system.types.iter().map(|t| t.mass).collect();
            let sweep = Sweep::new(gamma, &masses, dpd.cutoff(), dpd.kt());
            (forces, sweep.is_active().then_some(sweep))
        }
    })
}

/// The particle types that hold free particles only (a type with no particle counts as free),
/// or an error naming a type that holds both free particles and rigid-body beads.
fn free_types(system: &System) -> Result<Vec<bool>, EngineError> {
    let n = system.types.len();
    let (mut free, mut rigid) = (vec![false; n], vec![false; n]);
    let p = &system.particles;
    for (&kind, &body) in p.kind.iter().zip(&p.body) {
        if body == NO_BODY { free[kind as usize] = true } else { rigid[kind as usize] = true }
    }
    if let Some(t) = (0..n).find(|&t| free[t] && rigid[t]) {
        return Err(EngineError::invalid(
            "integrator",
            "shardlow",
            format!(
                "particle types that are all rigid-body beads or all free particles (type {} holds both)",
                system.types[t].name
            ),
        ));
    }
    Ok(rigid.iter().map(|r| !r).collect())
}

impl Simulation {
    /// Prepares `system` for integration and evaluates the forces of step 0.
    pub fn new(system: System, dpd: DpdForce, settings: Settings) -> Result<Self, EngineError> {
        Self::new_at(system, dpd, settings, 0)
    }

    /// As [`Self::new`], continuing from step `step` (the pair noise is keyed on the step, so a
    /// run split into phases must carry its step count across them).
    pub fn new_at(system: System, dpd: DpdForce, settings: Settings, step: u64) -> Result<Self, EngineError> {
        let mut sim = Self::assemble(system, dpd, settings, step)?;
        sim.start(true);
        Ok(sim)
    }

    /// This simulation's system started again at step 0 under another pair force and settings,
    /// as [`Self::new`] would start it, but keeping the SIMD paths this one chose (the system is
    /// the same, so timing them again would only cost time). For a model that settles its
    /// system under other forces before the run proper.
    pub fn restart(self, dpd: DpdForce, settings: Settings) -> Result<Self, EngineError> {
        let kernels = self.kernels;
        let mut sim = Self::assemble(self.system, dpd, settings, 0)?;
        sim.kernels = kernels;
        sim.start(false);
        Ok(sim)
    }

    /// Places the bodies' beads, builds the list and evaluates the forces of the current step;
    /// with `time_kernels`, first chooses the SIMD paths by timing them.
    fn start(&mut self, time_kernels: bool) {
        let pool = self.pool.clone();
        pool.install(|| {
            for b in &self.system.bodies {
                b.place_members(&self.system.bx, &mut self.system.particles);
            }
            self.rebuild();
            self.compute_forces(true);
            if time_kernels {
                self.choose_kernels();
            }
        });
    }

    /// Checks the inputs and puts the simulation together, without touching the state.
    fn assemble(system: System, dpd: DpdForce, settings: Settings, step: u64) -> Result<Self, EngineError> {
        settings.validate()?;
        if dpd.n_types() != system.types.len() {
            return Err(EngineError::invalid(
                "pair coefficients",
                dpd.n_types(),
                format!("one row per particle type ({})", system.types.len()),
            ));
        }
        let range = dpd.cutoff() + settings.skin;
        for (k, &l) in system.bx.lengths().iter().enumerate() {
            if l < 2.0 * dpd.cutoff() {
                return Err(EngineError::invalid(
                    ["box.lx", "box.ly", "box.lz"][k],
                    l,
                    format!("at least twice the cutoff, {}", 2.0 * dpd.cutoff()),
                ));
            }
            if l < 2.0 * range {
                return Err(EngineError::invalid(
                    "skin",
                    settings.skin,
                    format!("a skin small enough that cutoff + skin ≤ half the box ({:.3})", 0.5 * l - dpd.cutoff()),
                ));
            }
        }
        let cells = NeighbourList::cell_count(&system.bx, dpd.cutoff(), settings.skin);
        if cells > MAX_CELLS {
            return Err(EngineError::invalid(
                "box",
                format!("{:?}", system.bx.lengths()),
                format!(
                    "a box the neighbour list cuts into at most {MAX_CELLS} cells of edge cutoff + skin = {range} (this one: {cells:.3e})"
                ),
            ));
        }
        let pool = rayon::ThreadPoolBuilder::new().num_threads(settings.threads).build().map_err(|e| {
            EngineError::invalid("threads", settings.threads, format!("a thread count the OS allows ({e})"))
        })?;
        let nl = NeighbourList::new(&system.bx, dpd.cutoff(), settings.skin);
        let (kernel_dpd, sweep) = thermostat_split(&system, &dpd, settings.integrator)?;
        let mut system = system;
        let (strain, rate) = settings.shear.at(step as f64 * settings.dt);
        system.bx.set_shear(strain, rate);
        let strain = if settings.shear == Shear::None { 0.0 } else { strain };
        Ok(Self {
            system,
            dpd,
            kernel_dpd,
            sweep,
            found: PairCache::default(),
            settings,
            nl,
            step,
            pool: Arc::new(pool),
            built_bond_generation: u64::MAX,
            predicted: Vec::new(),
            fast: Vec::new(),
            may_exclude: Vec::new(),
            virials: Virials::default(),
            energies: Energies::default(),
            strain,
            strain_at_build: strain,
            kernels: Kernels::detected(),
            cores: CoreGrid::default(),
            clock: PhaseClock::default(),
            sorts: 0,
            substep_plan: SubstepPlan::default(),
        })
    }

    /// Times each SIMD path of the pair kernel and of the neighbour-list build on this system
    /// (the best of three calls each) and keeps the fastest, unless `BIOFILM_SIMD` fixes them.
    /// Every path gives the same results bit for bit, so this changes the speed only; the state
    /// is left as it was (the list is rebuilt unsorted from the same positions, its build count
    /// restored, and the pair kernel writes to scratch).
    fn choose_kernels(&mut self) {
        if self.kernels.choice == Choice::Environment {
            return;
        }
        let rebuilds = self.nl.rebuilds();
        let mut neighbour_s = Vec::new();
        for level in cpu::available() {
            self.kernels.neighbour = level;
            neighbour_s.push((level, cpu::best_of_three(&mut || self.rebuild_with(false))));
        }
        self.nl.set_rebuilds(rebuilds);
        let mut scratch = vec![[0.0; 3]; self.system.particles.len()];
        let inputs = pair_inputs(&self.system, &self.settings, &self.predicted, self.step, None);
        let pair_s: Vec<(Simd, f64)> = cpu::available()
            .into_iter()
            .map(|level| {
                (
                    level,
                    cpu::best_of_three(&mut || {
                        std::hint::black_box(self.kernel_dpd.compute_with(
                            level,
                            &self.nl,
                            &inputs,
                            &mut scratch,
                            false,
                        ));
                    }),
                )
            })
            .collect();
        self.kernels.keep_fastest(pair_s, neighbour_s);
    }

    /// Wall time per phase of the steps since the start or [`Self::reset_phase_times`].
    pub fn phase_times(&self) -> PhaseTimes {
        self.clock.times()
    }

    /// Forgets the phase times so far (after a warm-up).
    pub fn reset_phase_times(&mut self) {
        self.clock.reset();
    }

    /// The SIMD paths this simulation runs on and how they were chosen.
    pub fn kernels(&self) -> &Kernels {
        &self.kernels
    }

    /// Captures the simulation for a checkpoint. Wraps, re-sorts and rebuilds the list first
    /// ([`Self::resort_now`]), as [`Self::from_state`] does, so that this simulation continued
    /// and the one restored from the state take identical steps, bit for bit.
    pub fn state(&mut self) -> SimulationState {
        self.resort_now();
        SimulationState {
            system: self.system.state(),
            step: self.step,
            rebuilds: self.nl.rebuilds(),
            shear: self.settings.shear,
            bond_substeps: self.settings.bond_substeps,
        }
    }

    /// Continues a run from a state that [`Self::state`] captured, with the pair force `dpd` and
    /// `settings`, whose shear protocol is replaced by the state's (the protocol, switched live
    /// or not, belongs to the checkpoint, not to the caller or the step number). Unlike
    /// [`Self::new_at`] the forces are not recomputed (they were evaluated with half-step
    /// velocities that no longer exist) and the bodies do not place their beads again (that
    /// would round differently for beads wrapped since); the list is rebuilt sorted, as at
    /// the capture, and the build count restored. The box's offset and jump are set from the
    /// saved protocol at t = step · dt, as every step sets them (the saved bits for the run's dt).
    pub fn from_state(state: SimulationState, dpd: DpdForce, settings: Settings) -> Result<Self, EngineError> {
        if state.bond_substeps != settings.bond_substeps {
            // The saved forces are the pair forces alone with substeps, all forces without.
            return Err(EngineError::invalid(
                "bond_substeps",
                settings.bond_substeps,
                format!("the checkpoint's {} (its forces were saved for that integration)", state.bond_substeps),
            ));
        }
        let system = System::from_state(state.system)?;
        let settings = Settings { shear: state.shear, ..settings };
        let mut sim = Self::assemble(system, dpd, settings, state.step)?;
        sim.nl.set_rebuilds(state.rebuilds.saturating_sub(1));
        sim.resort_now();
        let pool = sim.pool.clone();
        pool.install(|| sim.choose_kernels());
        Ok(sim)
    }

    /// Gives back the system, the pair force and the step count, e.g. to continue with other
    /// settings through [`Self::new_at`].
    pub fn into_parts(self) -> (System, DpdForce, u64) {
        (self.system, self.dpd, self.step)
    }

    /// Current step number.
    pub fn step(&self) -> u64 {
        self.step
    }

    /// Simulated time (τ0).
    pub fn time(&self) -> f64 {
        self.step as f64 * self.settings.dt
    }

    /// Strain γ and strain rate γ̇ of the shear protocol at the current step.
    pub fn strain(&self) -> (f64, f64) {
        self.settings.shear.at(self.time())
    }

    /// The Lees–Edwards protocol the simulation runs under (the one [`Self::set_shear`] last
    /// set, or the settings' one).
    pub fn shear(&self) -> Shear {
        self.settings.shear
    }

    /// Switches the Lees–Edwards protocol of the running simulation, in place, at the current
    /// step n (same thread pool, same list, no force evaluation).
    ///
    /// The forces of step n stay as they were evaluated, under the old protocol; the next step
    /// is integrated under the new one: its first half kick uses those forces, and everything
    /// after the drift (the box's offset and jump from γ(t_{n+1}), the rebuild test, the wraps,
    /// the forces of step n + 1) follows the new protocol. Until then the box holds the new
    /// protocol's γ(t_n) Lz and γ̇(t_n) Lz (zero for [`Shear::None`]). No velocity is changed,
    /// so a flow switched on in a fluid at rest enters through the boundaries and fills the box
    /// in the momentum diffusion time L²ρ/η.
    ///
    /// If the switch changes the strain (a protocol that started in the past, or a sheared one
    /// switched off), the list is rebuilt at once for the new offset: positions are wrapped
    /// into the box with the new offset (a particle outside it changes its coordinates and its
    /// x velocity by the new jump), storage is not re-sorted, and the rebuild is counted. If
    /// the strain stays (the usual case: a protocol that starts now has γ = 0), nothing of the
    /// particles' state and nothing of the list changes.
    pub fn set_shear(&mut self, shear: Shear) -> Result<(), EngineError> {
        shear.validate()?;
        let (strain, rate) = shear.at(self.time());
        self.settings.shear = shear;
        self.system.bx.set_shear(strain, rate);
        if strain != self.strain {
            self.strain = strain;
            let pool = self.pool.clone();
            pool.install(|| self.rebuild_with(false));
        }
        Ok(())
    }

    /// The settings.
    pub fn settings(&self) -> &Settings {
        &self.settings
    }

    /// The pair force.
    pub fn dpd(&self) -> &DpdForce {
        &self.dpd
    }

    /// The neighbour list (for its rebuild count and statistics).
    pub fn neighbour_list(&self) -> &NeighbourList {
        &self.nl
    }

    /// Observables at the current step; the virial and energies come from the last step run
    /// with `measure = true` (or from construction).
    pub fn thermo(&self) -> Thermo {
        // The midpoint scheme's on-step velocities are those of BAOAB, whose temperature falls
        // with dt²; its leapfrog half-step velocities sample the thermal ensemble far better
        // (as OpenMM's LangevinMiddleIntegrator reports them).
        let h = if self.settings.integrator == Integrator::ShardlowMidpoint { 0.5 * self.settings.dt } else { 0.0 };
        Thermo::kicked(&self.system, self.step, &self.virials, &self.energies, h)
    }

    /// Advances `n` steps; the last one records virial and energies for [`Self::thermo`].
    pub fn run(&mut self, n: u64) -> Result<(), EngineError> {
        for k in 0..n {
            self.advance(k + 1 == n)?;
        }
        Ok(())
    }

    /// Advances one step; with `measure` the step also records virials and energies.
    pub fn advance(&mut self, measure: bool) -> Result<(), EngineError> {
        let pool = self.pool.clone();
        pool.install(|| {
            crate::warm::keep_workers_awake();
            self.advance_inner(measure)
        })
    }

    fn advance_inner(&mut self, measure: bool) -> Result<(), EngineError> {
        self.clock.begin();
        let dt = self.settings.dt;
        let h = 0.5 * dt;
        // A bead that moves farther than the list's range in one step has left every shell the
        // list knew of: the integration has blown up. (Shorter moves are safe: the rebuild test
        // below catches them.)
        let range = self.dpd.cutoff() + self.settings.skin;
        let jump2 = range * range;
        // 0. The thermostat sweep (Shardlow), at the positions and velocities of step n.
        let midpoint = self.settings.integrator == Integrator::ShardlowMidpoint;
        let swept = if midpoint { None } else { self.sweep_velocities(measure, true) };
        self.clock.cut(Phase::Sweep);
        let sys = &mut self.system;
        let inv_mass: Vec<f64> = sys.types.iter().map(|t| 1.0 / t.mass).collect();
        // 1. Half kick and drift of free particles (with bond substeps, the half kick by the
        // pair forces alone and the substeps); the first particle (by storage index) that moves
        // farther than cutoff + skin in one step, or to a non-finite place, stops the run.
        let substeps = self.settings.bond_substeps;
        let at_build = self.nl.positions_at_build();
        let same_count = at_build.len() == sys.particles.len();
        // Strain since the last build, for displacements relative to the affine flow.
        let strain_next = self.settings.shear.at((self.step + 1) as f64 * dt).0;
        let dg = strain_next - self.strain_at_build;
        let half_lz = 0.5 * sys.bx.lengths()[2];
        let p = &mut sys.particles;
        let motion = Motion { inv_mass: &inv_mass, dt, jump2, dg, half_lz };
        // With the midpoint sweep, the first half of the motion ends at the half step: the
        // rebuild test there measures against the affine flow of the strain at t + dt/2.
        let shear_mid = self.settings.shear.at((self.step as f64 + 0.5) * dt);
        let dg_first = if midpoint { shear_mid.0 - self.strain_at_build } else { dg };
        let first = Motion { dg: dg_first, ..motion };
        let drift = if substeps > 1 {
            0.0
        } else if midpoint {
            h
        } else {
            dt
        };
        let top_from = (same_count && substeps == 1).then_some(at_build);
        let (bad, top) =
            first.kick_drift(&mut p.pos, &mut p.vel, &p.kind, &p.body, Some((&p.force, h)), drift, None, top_from);
        if let Some(i) = bad {
            return Err(self.blow_up(i));
        }
        self.clock.cut(Phase::Integrate);
        // The bonded particles and the bodies with bond substeps: all of them, or with the
        // midpoint sweep the first half.
        let halves = if midpoint { 2 } else { 1 };
        let top = if substeps > 1 {
            for b in &mut self.system.bodies {
                b.kick(h);
            }
            match self.bond_substeps(&inv_mass, jump2, dg_first, half_lz, 0, substeps / halves) {
                (Some(i), _) => return Err(self.blow_up(i)),
                (None, top) => top,
            }
        } else {
            top
        };
        self.clock.cut(Phase::Bonds);
        let (top, swept) = if midpoint {
            // The sweep at the half-step positions and strain (the list rebuilt first if they
            // have moved past the skin), then the second half of the motion.
            if self.settings.shear != Shear::None {
                let (strain, rate) = shear_mid;
                self.system.bx.set_shear(strain, rate);
                self.strain = strain;
            }
            let slack = 0.5 * range * dg_first.abs();
            if !same_count || top.exceeds(self.settings.skin - slack) {
                self.rebuild();
            }
            self.clock.cut(Phase::Neighbour);
            let swept = self.sweep_velocities(measure, false);
            self.clock.cut(Phase::Sweep);
            // The strain since the build may have changed with a rebuild at the half step.
            let dg = strain_next - self.strain_at_build;
            let top = if substeps > 1 {
                let top = match self.bond_substeps(&inv_mass, jump2, dg, half_lz, substeps / 2, substeps / 2) {
                    (Some(i), _) => return Err(self.blow_up(i)),
                    (None, top) => top,
                };
                self.clock.cut(Phase::Bonds);
                top
            } else {
                let p = &mut self.system.particles;
                let at_build = self.nl.positions_at_build();
                let same = at_build.len() == p.len();
                let second = Motion { dg, ..motion };
                match second.kick_drift(
                    &mut p.pos,
                    &mut p.vel,
                    &p.kind,
                    &p.body,
                    None,
                    h,
                    None,
                    same.then_some(at_build),
                ) {
                    (Some(i), _) => return Err(self.blow_up(i)),
                    (None, top) => {
                        self.clock.cut(Phase::Integrate);
                        top
                    }
                }
            };
            (top, swept)
        } else {
            (top, swept)
        };
        let sys = &mut self.system;
        if substeps == 1 {
            // The Lees–Edwards state of the new step (before the bodies place their beads).
            if self.settings.shear != Shear::None {
                let (strain, rate) = self.settings.shear.at((self.step + 1) as f64 * dt);
                sys.bx.set_shear(strain, rate);
                self.strain = strain;
            }
            rigid::update_and_place(&mut sys.bodies, &sys.bx, &mut sys.particles, |b| {
                b.kick(h);
                b.drift(dt);
            });
        }
        let sys = &mut self.system;
        for b in &sys.bodies {
            let d2: f64 = b.vel.iter().map(|v| (v * dt).powi(2)).sum();
            if d2.is_nan() || d2 >= jump2 {
                let tag = b.members[0];
                return Err(EngineError::BlowUp {
                    step: self.step,
                    tag,
                    what: format!(
                        "(first bead of its rigid body) moved {:.3} rc in one step, more than cutoff + skin = {range}",
                        d2.sqrt(),
                    ),
                });
            }
        }
        self.clock.cut(Phase::Rigid);
        // 2. Velocities seen by the dissipative force.
        if self.settings.lambda != 0.5 {
            let c = (self.settings.lambda - 0.5) * dt;
            let p = &sys.particles;
            self.predicted.resize(p.len(), [0.0; 3]);
            self.predicted.par_iter_mut().enumerate().with_min_len(2048).for_each(|(i, out)| {
                let im = if p.body[i] == NO_BODY { c * inv_mass[p.kind[i] as usize] } else { 0.0 };
                *out = std::array::from_fn(|k| p.vel[i][k] + im * p.force[i][k]);
            });
        }
        self.clock.cut(Phase::Integrate);
        // 3. Neighbours.
        let exclusions_changed =
            !self.settings.bonded_pairs_interact && self.built_bond_generation != self.system.bonds.generation();
        let mut top = if same_count { top } else { Top2([f64::INFINITY; 2]) };
        let at_build = self.nl.positions_at_build();
        if same_count {
            let p = &self.system.particles;
            let each: Vec<Top2> = self
                .system
                .bodies
                .par_iter()
                .map(|b| {
                    b.members.iter().fold(Top2::default(), |top, &t| {
                        let i = p.index_of(t);
                        top.with(affine_displacement(&p.pos[i], at_build[i], dg, half_lz))
                    })
                })
                .collect();
            top = each.into_iter().fold(top, Top2::merge);
        }
        let slack = 0.5 * (self.dpd.cutoff() + self.settings.skin) * dg.abs();
        if exclusions_changed || top.exceeds(self.settings.skin - slack) {
            self.rebuild();
        }
        self.clock.cut(Phase::Neighbour);
        // 4. Forces at the new step.
        self.step += 1;
        self.compute_forces(measure);
        if let Some(t) = swept.filter(|_| measure) {
            self.virials.dissipative += t.dissipative;
            self.virials.random += t.random;
        }
        // 5. Second half kick.
        self.clock.cut(Phase::Rigid);
        let sys = &mut self.system;
        let p = &mut sys.particles;
        p.vel
            .par_iter_mut()
            .zip(p.force.par_iter())
            .zip(p.kind.par_iter().zip(p.body.par_iter()))
            .with_min_len(2048)
            .for_each(|((v, f), (&kind, &body))| {
                if body == NO_BODY {
                    let s = h * inv_mass[kind as usize];
                    for k in 0..3 {
                        v[k] += s * f[k];
                    }
                }
            });
        self.clock.cut(Phase::Integrate);
        rigid::update_and_place(&mut sys.bodies, &sys.bx, &mut sys.particles, |b| b.kick(h));
        self.clock.end(Phase::Rigid);
        Ok(())
    }

    /// The thermostat sweep (if the integrator has one) over the velocities at the current
    /// positions; with `reuse`, on the pairs within the cutoff that the force kernel recorded
    /// at these positions, when the cache holds them.
    fn sweep_velocities(&mut self, measure: bool, reuse: bool) -> Option<SweepTally> {
        let sweep = self.sweep.as_ref()?;
        let sys = &mut self.system;
        let p = &mut sys.particles;
        let inputs = SweepInputs {
            bx: &sys.bx,
            pos: &p.pos,
            kind: &p.kind,
            tag: &p.tag,
            step: self.step,
            seed: self.settings.seed,
            dt: self.settings.dt,
        };
        let found = (reuse && self.found.holds(self.step, self.nl.rebuilds())).then_some(&self.found);
        Some(sweep.apply(self.kernels.pair, &self.nl, &inputs, &mut p.vel, measure, found, SweepPart::All))
    }

    fn blow_up(&self, i: usize) -> EngineError {
        let p = &self.system.particles;
        let d: f64 = p.vel[i].iter().map(|v| (v * self.settings.dt).powi(2)).sum::<f64>().sqrt();
        let what = if d.is_finite() && p.pos[i].iter().all(|x| x.is_finite()) {
            format!(
                "moved {d:.3} rc in one step, more than cutoff + skin = {} (velocity {:?}, force {:?})",
                self.dpd.cutoff() + self.settings.skin,
                p.vel[i],
                p.force[i]
            )
        } else {
            format!("has a non-finite position or velocity (position {:?}, velocity {:?})", p.pos[i], p.vel[i])
        };
        EngineError::BlowUp { step: self.step, tag: p.tag[i], what }
    }

    /// Wraps positions, re-sorts storage now and then, and rebuilds the neighbour list.
    fn rebuild(&mut self) {
        let every = self.settings.sort_every;
        let sort = every > 0 && self.nl.rebuilds().is_multiple_of(every);
        self.rebuild_with(sort);
    }

    /// Wraps, re-sorts storage by (cell, tag) and rebuilds the neighbour list now. After this
    /// the run's future depends only on the particles' state (by tag), the bonds, the bodies,
    /// the step and the rebuild count: this is what a checkpoint captures.
    pub fn resort_now(&mut self) {
        let pool = self.pool.clone();
        pool.install(|| self.rebuild_with(true));
    }

    fn rebuild_with(&mut self, sort: bool) {
        let sys = &mut self.system;
        let bx = sys.bx;
        let p = &mut sys.particles;
        p.pos
            .par_iter_mut()
            .zip(p.image.par_iter_mut())
            .zip(p.vel.par_iter_mut())
            .with_min_len(4096)
            .for_each(|((r, img), v)| bx.wrap(r, img, v));
        if sort {
            let order = self.nl.sort_order(&bx, &p.pos, &p.tag);
            p.permute(&order);
            self.sorts += 1;
        }
        let p = &sys.particles;
        let bonds = &sys.bonds;
        let bonded_interact = self.settings.bonded_pairs_interact;
        let candidate = |i: usize| p.body[i] != NO_BODY || (!bonded_interact && bonds.count_of(p.tag[i]) > 0);
        self.may_exclude.clear();
        if !sys.bodies.is_empty() || (!bonded_interact && !bonds.is_empty()) {
            self.may_exclude.par_extend((0..p.len()).into_par_iter().with_min_len(4096).map(candidate));
        }
        self.nl.build_with(self.kernels.neighbour, &bx, &p.pos, &self.may_exclude, |i, j| {
            (p.body[i] != NO_BODY && p.body[i] == p.body[j]) || (!bonded_interact && bonds.contains(p.tag[i], p.tag[j]))
        });
        self.built_bond_generation = sys.bonds.generation();
        self.strain_at_build = self.strain;
    }

    /// The forces of the current step into the particles' `force` and the bodies' force and
    /// torque: all of them, or with bond substeps the pair forces alone (the bonds' are then
    /// evaluated for the virial and energies only, when `measure`).
    fn compute_forces(&mut self, measure: bool) {
        let substeps = self.settings.bond_substeps > 1;
        // The sweep that opens the next step runs at these positions on this list: the kernel
        // records the pairs it finds for it (the midpoint sweep runs at other positions and
        // searches its pairs itself).
        let record = self.sweep.is_some() && self.settings.integrator == Integrator::Shardlow;
        if record {
            self.found.prepare(self.nl.slabs().len());
        }
        let sys = &mut self.system;
        let mut force = std::mem::take(&mut sys.particles.force);
        force.par_iter_mut().with_min_len(4096).for_each(|f| *f = [0.0; 3]);
        let inputs = pair_inputs(sys, &self.settings, &self.predicted, self.step, record.then_some(&self.found));
        let pair = self.kernel_dpd.compute_with(self.kernels.pair, &self.nl, &inputs, &mut force, measure);
        if record {
            self.found.seal(self.step, self.nl.rebuilds(), sys.particles.len());
        }
        self.clock.cut(Phase::Pair);
        let mut bonds =
            if substeps { BondTally::default() } else { sys.bonds.compute(&sys.bx, &sys.particles, &mut force) };
        self.clock.cut(Phase::Bonds);
        // The cores push on particles (beads of other bodies included, which their bodies then
        // gather) and take the reaction on their own bodies.
        let p = &sys.particles;
        let (reaction, core) = self.cores.compute(&sys.bx, &sys.bodies, &p.pos, [0.0; 3], &p.body, &mut force);
        self.clock.cut(Phase::Core);
        sys.particles.force = force;
        let mut rigid = rigid::gather_all_forces(&mut sys.bodies, &sys.particles);
        for (b, r) in sys.bodies.iter_mut().zip(reaction.chunks_exact(6)) {
            for k in 0..3 {
                b.force[k] += r[k];
                b.torque[k] += r[3 + k];
            }
        }
        self.clock.cut(Phase::Rigid);
        if substeps && measure {
            bonds = self.compute_bonds();
            let sys = &self.system;
            for b in &sys.bodies {
                rigid += b.sum_forces(&sys.particles, &self.fast).2;
            }
            self.clock.cut(Phase::Bonds);
        }
        if measure {
            self.virials = Virials {
                conservative: pair.conservative,
                dissipative: pair.dissipative,
                random: pair.random,
                bonds: bonds.virial,
                rigid,
                core: core.virial,
            };
            self.energies = Energies { pair: pair.energy, bonds: bonds.energy, core: core.energy };
        }
    }

    /// The bond forces at the current positions into `fast`.
    fn compute_bonds(&mut self) -> BondTally {
        let sys = &self.system;
        self.fast.clear();
        self.fast.resize(sys.particles.len(), [0.0; 3]);
        sys.bonds.compute(&sys.bx, &sys.particles, &mut self.fast)
    }

    /// Brings [`SubstepPlan`] up to date with the bonds and the storage order.
    fn plan_substeps(&mut self) {
        let sys = &self.system;
        let p = &sys.particles;
        let key = Some((sys.bonds.generation(), self.sorts, p.len()));
        let plan = &mut self.substep_plan;
        if plan.key == key {
            return;
        }
        plan.key = key;
        plan.movers.clear();
        plan.movers.extend((0..p.len()).filter(|&i| p.body[i] == NO_BODY && sys.bonds.count_of(p.tag[i]) > 0));
        plan.moving.clear();
        plan.moving.resize(p.len(), false);
        for &i in &plan.movers {
            plan.moving[i] = true;
        }
        // The members with bonds of each body: the only ones whose forces and motion the
        // substeps read; all are placed once at the end.
        plan.bonded = sys
            .bodies
            .iter()
            .map(|b| {
                let with_bonds = |(k, &tag): (usize, &u32)| (sys.bonds.count_of(tag) > 0).then(|| (k, p.index_of(tag)));
                b.members.iter().enumerate().filter_map(with_bonds).collect()
            })
            .collect();
        plan.touched.clear();
        plan.touched.extend(plan.movers.iter().copied());
        plan.touched.extend(plan.bonded.iter().flatten().map(|&(_, i)| i));
    }

    /// r-RESPA's inner loop ([`Settings::bond_substeps`] = n): the velocity-Verlet substeps
    /// `from..from + count` of dt/n (all n, or one half of them around the midpoint sweep)
    /// under the bond forces alone, with the box's Lees–Edwards state set at each substep's
    /// time. Free particles without bonds feel no bond force, so they drift those substeps'
    /// time in one pass; the bonded ones (few: chains and crosslinked beads) and the bodies take
    /// the substeps. Returns the first particle (by storage index) found moving too far, or the
    /// two largest displacements since the last build at their end.
    #[allow(clippy::too_many_arguments)]
    fn bond_substeps(
        &mut self,
        inv_mass: &[f64],
        jump2: f64,
        dg: f64,
        half_lz: f64,
        from: u32,
        count: u32,
    ) -> (Option<usize>, Top2) {
        self.plan_substeps();
        let plan = &self.substep_plan;
        let n = self.settings.bond_substeps;
        let dt = self.settings.dt;
        let delta = dt / n as f64;
        let hd = 0.5 * delta;
        let (movers, moving, bonded) = (&plan.movers, &plan.moving, &plan.bonded);
        let sys = &mut self.system;
        let track = self.nl.positions_at_build().len() == sys.particles.len();
        // The others: one drift over these substeps.
        let p = &mut sys.particles;
        let motion = Motion { inv_mass, dt, jump2, dg, half_lz };
        let at_build = track.then(|| self.nl.positions_at_build());
        let span = delta * count as f64;
        let (bad, mut top) =
            motion.kick_drift(&mut p.pos, &mut p.vel, &p.kind, &p.body, None, span, Some(moving), at_build);
        if bad.is_some() {
            return (bad, top);
        }
        plan.bond_forces(&self.system, &mut self.fast);
        for k in from..from + count {
            let sys = &mut self.system;
            let p = &mut sys.particles;
            for &i in movers {
                let im = inv_mass[p.kind[i] as usize];
                let mut d2 = 0.0;
                for c in 0..3 {
                    p.vel[i][c] += hd * self.fast[i][c] * im;
                    let d = dt * p.vel[i][c];
                    p.pos[i][c] += delta * p.vel[i][c];
                    d2 += d * d;
                }
                if d2.is_nan() || d2 >= jump2 {
                    return (Some(i), top);
                }
            }
            for (b, list) in sys.bodies.iter_mut().zip(bonded) {
                let (f, t, _) = b.sum_member_forces(list.iter().map(|&(k, i)| (k, self.fast[i])));
                b.kick_with(hd, f, t);
                b.drift(delta);
            }
            if self.settings.shear != Shear::None {
                let time = (self.step as f64 + (k + 1) as f64 / n as f64) * dt;
                let (strain, rate) = self.settings.shear.at(time);
                sys.bx.set_shear(strain, rate);
                self.strain = strain;
            }
            for (b, list) in sys.bodies.iter().zip(bonded) {
                b.place_some_members(&sys.bx, &mut sys.particles, list);
            }
            plan.bond_forces(&self.system, &mut self.fast);
            let sys = &mut self.system;
            let p = &mut sys.particles;
            for &i in movers {
                let im = inv_mass[p.kind[i] as usize];
                for c in 0..3 {
                    p.vel[i][c] += hd * self.fast[i][c] * im;
                }
            }
            for (b, list) in sys.bodies.iter_mut().zip(bonded) {
                let (f, t, _) = b.sum_member_forces(list.iter().map(|&(k, i)| (k, self.fast[i])));
                b.kick_with(hd, f, t);
                b.place_some_members(&sys.bx, &mut sys.particles, list);
            }
        }
        let sys = &mut self.system;
        rigid::update_and_place(&mut sys.bodies, &sys.bx, &mut sys.particles, |_| {});
        if track {
            let at = self.nl.positions_at_build();
            let p = &self.system.particles;
            for &i in movers {
                let (r, q) = (p.pos[i], at[i]);
                top = top.with(affine_displacement(&r, q, dg, half_lz));
            }
        }
        (None, top)
    }
}

/// The displacement of a particle from `q` (its position at the last build) to `r`, relative to
/// the affine flow of the strain `dg` since the build (box height 2 `half_lz`): what the rebuild
/// test bounds.
#[inline(always)]
fn affine_displacement(r: &[f64; 3], q: [f64; 3], dg: f64, half_lz: f64) -> [f64; 3] {
    [r[0] - q[0] - dg * (q[2] - half_lz), r[1] - q[1], r[2] - q[2]]
}

/// What a kick-and-drift pass over the free particles reads besides the particles.
#[derive(Clone, Copy)]
struct Motion<'a> {
    /// 1/m per type.
    inv_mass: &'a [f64],
    /// The step dt (the blow-up test is on a whole step's move at the current velocity).
    dt: f64,
    /// The squared move in one step that counts as a blow-up.
    jump2: f64,
    /// Strain since the last build.
    dg: f64,
    /// Half the box height.
    half_lz: f64,
}

impl Motion<'_> {
    /// v += h · f/m with `kick` = (f, h), then r += drift · v, for every free particle not
    /// marked in `skip`. Returns the first one (by storage index) whose velocity would carry it
    /// farther than √jump2 in a step dt, or that is not finite, and, given the positions at the
    /// last build, the two largest displacements since then relative to the affine flow of
    /// strain `dg`.
    #[allow(clippy::too_many_arguments)]
    fn kick_drift(
        &self,
        pos: &mut [[f64; 3]],
        vel: &mut [[f64; 3]],
        kind: &[u16],
        body: &[u32],
        kick: Option<(&[[f64; 3]], f64)>,
        drift: f64,
        skip: Option<&[bool]>,
        at_build: Option<&[[f64; 3]]>,
    ) -> (Option<usize>, Top2) {
        let (dt, jump2, dg, half_lz) = (self.dt, self.jump2, self.dg, self.half_lz);
        pos.par_iter_mut()
            .zip(vel.par_iter_mut())
            .zip(kind.par_iter().zip(body.par_iter()))
            .enumerate()
            .with_min_len(2048)
            .fold(
                || (None::<usize>, Top2::default()),
                |(bad, top), (i, ((r, v), (&kind, &body)))| {
                    if body != NO_BODY || skip.is_some_and(|s| s[i]) {
                        return (bad, top);
                    }
                    let im = self.inv_mass[kind as usize];
                    let mut d2 = 0.0;
                    for k in 0..3 {
                        if let Some((f, h)) = kick {
                            v[k] += h * f[i][k] * im;
                        }
                        let d = dt * v[k];
                        r[k] += drift * v[k];
                        d2 += d * d;
                    }
                    let bad = if d2 < jump2 { bad } else { bad.or(Some(i)) };
                    let top = match at_build {
                        Some(at) => {
                            let q = at[i];
                            top.with(affine_displacement(r, q, dg, half_lz))
                        }
                        None => top,
                    };
                    (bad, top)
                },
            )
            .reduce(
                || (None, Top2::default()),
                |a, b| {
                    let bad = match (a.0, b.0) {
                        (Some(x), Some(y)) => Some(x.min(y)),
                        (x, y) => x.or(y),
                    };
                    (bad, a.1.merge(b.1))
                },
            )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::setup::FluidSpec;

    /// The sweep on the pairs the kernel recorded gives the run it gives on pairs it searches
    /// for itself, bit for bit, sheared or not (the image velocity across the boundary comes
    /// from the record then).
    #[test]
    fn the_sweep_on_recorded_pairs_is_the_sweep_on_searched_pairs() {
        for shear in [Shear::None, Shear::Steady { rate: 0.3, start: 0.0 }] {
            let run = |reuse: bool| {
                let (sys, dpd) = FluidSpec::polymer(8.0, 12).build().unwrap();
                let settings = Settings {
                    dt: 0.02,
                    threads: 2,
                    seed: 12,
                    integrator: Integrator::Shardlow,
                    bonded_pairs_interact: false,
                    shear,
                    ..Settings::default()
                };
                let mut sim = Simulation::new(sys, dpd, settings).unwrap();
                let mut used = 0;
                for _ in 0..100 {
                    used += sim.found.holds(sim.step, sim.nl.rebuilds()) as usize;
                    if !reuse {
                        sim.found = PairCache::default();
                    }
                    sim.advance(false).unwrap();
                }
                let p = &sim.system.particles;
                let bits: Vec<u64> =
                    (0..p.len()).flat_map(|i| p.pos[i].into_iter().chain(p.vel[i])).map(f64::to_bits).collect();
                (bits, used)
            };
            let (with, used) = run(true);
            let (without, _) = run(false);
            assert_eq!(used, 100, "every step's sweep should find the kernel's record");
            assert!(with == without, "the recorded pairs changed the run under {shear:?}");
        }
    }
}
