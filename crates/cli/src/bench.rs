//! `biofilm bench`: the LAMMPS reference workloads, timed.
//!
//! `solvent`: pure DPD fluid, ρ = 3, A = 25, γ = 4.5, kBT = 1, dt = 0.01, skin 0.3
//! (`bench/lammps/in.solvent`). `polymer`: the same with 10 % of the beads in
//! freely jointed chains of 100 (harmonic U = K (l − l0)², K = 50, l0 = 0.7), A_pp = 30, and
//! bonded pairs excluded from the pair force (`in.polymer`, `special_bonds lj/coul 0 1 1`).
//! `--shear RATE` runs either under steady Lees–Edwards shear (flow x, gradient z), started on
//! the streaming profile, to time what the sheared boundaries cost.

use anyhow::{Context, Result};
use biofilm_engine::cpu::Kernels;
use biofilm_engine::domain::{Comm, Decomposed, RankGrid, ThreadComm};
use biofilm_engine::setup::FluidSpec;
use biofilm_engine::simulation::Shear;
use biofilm_engine::timing::PhaseTimes;
use biofilm_engine::{DpdForce, Integrator, Settings, Simulation, System, Thermo};
use biofilm_model::biofilm::Biofilm;
use biofilm_model::builder;
use biofilm_model::config::{Config, CoreKind};
use biofilm_model::dynamics::{Decomposition, Dynamics};
use biofilm_model::files::variant_from_name;
use biofilm_model::operations::{CrosslinkUpdater, Sampler};
use biofilm_model::run_loop::{RunLoop, RunState, StepBudget, Trigger};
use clap::{Args, ValueEnum};
use serde::Serialize;
use std::time::Instant;

/// Which reference system to time.
#[derive(Clone, Copy, Debug, ValueEnum, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Workload {
    /// Pure DPD solvent.
    Solvent,
    /// Solvent with 10 % of the beads in chains of 100.
    Polymer,
    /// The default biofilm (`biofilm config`) with crosslink kinetics every τ_G; `--box`
    /// sets its box edge, the bacteria and chains keep the default counts.
    Biofilm,
}

/// Arguments of `biofilm bench`.
#[derive(Args, Debug)]
pub struct BenchArgs {
    /// Workload to run.
    #[arg(value_enum)]
    workload: Workload,
    /// Cubic box edge (rc); N = 3 L³ beads.
    #[arg(long = "box", default_value_t = 20.0)]
    box_l: f64,
    /// Timed steps.
    #[arg(long, default_value_t = 2000)]
    steps: u64,
    /// Untimed warm-up steps.
    #[arg(long, default_value_t = 200)]
    warmup: u64,
    /// Worker threads.
    #[arg(long, default_value_t = 1)]
    threads: usize,
    /// Random seed.
    #[arg(long, default_value_t = 4928459)]
    seed: u64,
    /// Verlet skin (rc).
    #[arg(long, default_value_t = 0.3)]
    skin: f64,
    /// Re-sort particle storage by cell every this many neighbour-list rebuilds.
    #[arg(long, default_value_t = Settings::default().sort_every)]
    sort_every: u64,
    /// Sample temperature and pressure every this many timed steps.
    #[arg(long, default_value_t = 10)]
    sample_every: u64,
    /// Steady Lees–Edwards shear rate γ̇ (1/τ0; solvent and polymer only; 0 = no shear).
    #[arg(long, default_value_t = 0.0)]
    shear: f64,
    /// Time step (τ0). Throughput per step barely depends on it, time to solution does: a
    /// longer step is fewer steps per τ0 (and more neighbour-list rebuilds per step).
    #[arg(long, default_value_t = 0.01)]
    dt: f64,
    /// How the DPD thermostat is integrated: `velocity-verlet` (as LAMMPS `pair dpd`),
    /// `shardlow` (an exact pairwise thermostat step before each step) or `shardlow-midpoint`
    /// (the same step between two half drifts; keeps g(r), D, η to dt = 0.04).
    #[arg(long, default_value = "velocity-verlet", value_parser = parse_integrator)]
    integrator: Integrator,
    /// Substeps of the bond forces per step (r-RESPA; 1 = none).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..))]
    bond_substeps: u32,
    /// Cut the box into this many domains, one rank each, run as threads of this process
    /// (each with --threads threads); solvent and polymer only. Under an MPI launcher
    /// (`mpirun -np N biofilm bench ...`, a build with `--features mpi`) the MPI ranks are
    /// used instead.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..))]
    ranks: u64,
    /// The rank grid, PXxPYxPZ (default: the grid that needs the fewest ghosts).
    #[arg(long)]
    ranks_grid: Option<String>,
    /// For `biofilm`: the default model with its bacteria and chain counts (`default`), or the
    /// paper's composition and kinetics scheme in a box near `--box` (`paper`: `biofilm config
    /// --preset paper --box L`).
    #[arg(long, value_enum, default_value = "default")]
    composition: Composition,
    /// For `biofilm`: the bacteria's excluded-volume core, `wall` (every preset's default) or
    /// `none` (the bead shell alone), to time what the core costs.
    #[arg(long, default_value = "wall", value_parser = parse_core)]
    core: CoreKind,
}

/// Which biofilm the `biofilm` workload builds.
#[derive(Clone, Copy, Debug, ValueEnum, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Composition {
    /// `biofilm config`: the default bacteria and chains, whatever the box.
    Default,
    /// `biofilm config --preset paper --box L`.
    Paper,
}

fn parse_core(name: &str) -> Result<CoreKind, String> {
    variant_from_name(name).ok_or_else(|| format!("`{name}` is not a core (wall, none)"))
}

fn parse_integrator(name: &str) -> Result<Integrator, String> {
    variant_from_name(name)
        .ok_or_else(|| format!("`{name}` is not an integrator (velocity-verlet, shardlow, shardlow-midpoint)"))
}

#[derive(Serialize)]
struct BenchResult {
    workload: Workload,
    n_beads: usize,
    box_l: f64,
    steps: u64,
    dt: f64,
    integrator: Integrator,
    bond_substeps: u32,
    /// The bacteria's core (the `biofilm` workload only).
    #[serde(skip_serializing_if = "Option::is_none")]
    core: Option<CoreKind>,
    threads: usize,
    /// Ranks the box was cut over (1: one process, no decomposition).
    ranks: usize,
    /// The rank grid, when decomposed.
    #[serde(skip_serializing_if = "Option::is_none")]
    rank_grid: Option<[usize; 3]>,
    /// Ghosts per rank at the end, mean over ranks, when decomposed.
    #[serde(skip_serializing_if = "Option::is_none")]
    ghosts_per_rank: Option<f64>,
    shear_rate: f64,
    wall_s: f64,
    atom_steps_per_s: f64,
    /// The same over the median block of the timed steps (see [`Blocks`]; solvent and
    /// polymer): less sensitive than the whole wall time to another tenant's burst on a shared
    /// host.
    #[serde(skip_serializing_if = "Option::is_none")]
    median_block_atom_steps_per_s: Option<f64>,
    neighbour_rebuilds: u64,
    steps_per_rebuild: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pairs_per_bead: Option<f64>,
    temperature: f64,
    pressure: f64,
    samples: u64,
    peak_rss_bytes_per_bead: Option<f64>,
    /// Share of the timed wall time spent in crosslink updates (biofilm workload only).
    kinetics_fraction: Option<f64>,
    /// The SIMD paths the kernels ran on, and how they were chosen (timed at start-up; rank 0's
    /// when decomposed).
    #[serde(skip_serializing_if = "Option::is_none")]
    kernels: Option<Kernels>,
    /// Milliseconds per timed step in each phase of the engine's step (one process only; the
    /// crosslink updates are outside them, see `kinetics_fraction`).
    #[serde(skip_serializing_if = "Option::is_none")]
    phase_ms_per_step: Option<PhaseMs>,
    version: &'static str,
}

/// [`PhaseTimes`] per step, in milliseconds.
#[derive(Serialize)]
struct PhaseMs {
    pair: f64,
    sweep: f64,
    neighbour: f64,
    bonds: f64,
    rigid: f64,
    core: f64,
    integrate: f64,
    total: f64,
}

impl PhaseMs {
    fn of(t: &PhaseTimes) -> Self {
        let per = |x: f64| 1e3 * x / t.steps.max(1) as f64;
        Self {
            pair: per(t.pair),
            sweep: per(t.sweep),
            neighbour: per(t.neighbour),
            bonds: per(t.bonds),
            rigid: per(t.rigid),
            core: per(t.core),
            integrate: per(t.integrate),
            total: per(t.total()),
        }
    }
}

impl BenchResult {
    /// What every run reports: `n` beads, `wall` seconds of timed steps with `rebuilds` list
    /// builds, the sampled `tally`, on one rank (the decomposed run overrides the rank fields).
    fn common(args: &BenchArgs, n: usize, wall: f64, rebuilds: u64, tally: &Tally) -> Self {
        BenchResult {
            workload: args.workload,
            n_beads: n,
            box_l: args.box_l,
            steps: args.steps,
            dt: args.dt,
            integrator: args.integrator,
            bond_substeps: args.bond_substeps,
            core: matches!(args.workload, Workload::Biofilm).then_some(args.core),
            threads: args.threads,
            ranks: 1,
            rank_grid: None,
            ghosts_per_rank: None,
            shear_rate: args.shear,
            wall_s: wall,
            atom_steps_per_s: n as f64 * args.steps as f64 / wall,
            median_block_atom_steps_per_s: None,
            neighbour_rebuilds: rebuilds,
            steps_per_rebuild: args.steps as f64 / rebuilds.max(1) as f64,
            pairs_per_bead: None,
            temperature: tally.temperature / tally.samples.max(1) as f64,
            pressure: tally.pressure / tally.samples.max(1) as f64,
            samples: tally.samples,
            peak_rss_bytes_per_bead: None,
            kinetics_fraction: None,
            kernels: None,
            phase_ms_per_step: None,
            version: env!("CARGO_PKG_VERSION"),
        }
    }
}

/// Builds the workload's system, pair force and settings.
fn workload(args: &BenchArgs) -> Result<(System, DpdForce, Settings)> {
    let (workload, box_l, seed, threads, skin, sort_every) =
        (args.workload, args.box_l, args.seed, args.threads, args.skin, args.sort_every);
    let spec = match workload {
        Workload::Solvent => FluidSpec::solvent(box_l, seed),
        Workload::Polymer => FluidSpec::polymer(box_l, seed),
        Workload::Biofilm => anyhow::bail!("the biofilm workload is built by time_biofilm"),
    };
    let (mut sys, dpd) = spec.build()?;
    // in.polymer: special_bonds lj/coul 0 1 1 (bonded pairs feel no pair force).
    let bonded_pairs_interact = matches!(workload, Workload::Solvent);
    let shear = if args.shear != 0.0 {
        let lz = sys.bx.lengths()[2];
        let p = &mut sys.particles;
        for i in 0..p.len() {
            p.vel[i][0] += args.shear * (p.pos[i][2] - 0.5 * lz);
        }
        Shear::Steady { rate: args.shear, start: 0.0 }
    } else {
        Shear::None
    };
    let settings = Settings {
        dt: args.dt,
        integrator: args.integrator,
        bond_substeps: args.bond_substeps,
        seed,
        threads,
        skin,
        bonded_pairs_interact,
        sort_every,
        shear,
        ..Settings::default()
    };
    Ok((sys, dpd, settings))
}

/// Builds the workload's simulation.
pub fn build(args: &BenchArgs) -> Result<Simulation> {
    let (sys, dpd, settings) = workload(args)?;
    Ok(Simulation::new(sys, dpd, settings)?)
}

fn peak_rss_bytes() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024.0)
}

/// Temperature and pressure summed over the measured steps.
#[derive(Default, Serialize)]
struct Tally {
    temperature: f64,
    pressure: f64,
    samples: u64,
}

impl Tally {
    fn add(&mut self, th: &Thermo) {
        self.temperature += th.temperature;
        self.pressure += th.pressure();
        self.samples += 1;
    }
}

/// What a timed run measured: its wall time (s), the list builds before it, the seconds spent in
/// the kinetics (this rank's, on ranks) and the median block's rate.
struct Timing {
    wall: f64,
    rebuilds0: u64,
    kinetics: Option<f64>,
    median_block: Option<f64>,
}

impl Timing {
    fn new(wall: f64, rebuilds0: u64) -> Self {
        Self { wall, rebuilds0, kinetics: None, median_block: None }
    }
}

/// The wall time of each block of the timed steps: twenty blocks (of at least 10 steps).
struct Blocks {
    steps: u64,
    times: Vec<f64>,
    since: Instant,
}

impl Blocks {
    fn new(timed_steps: u64) -> Self {
        Self { steps: (timed_steps / 20).max(10), times: Vec::new(), since: Instant::now() }
    }

    /// After the `done`-th timed step.
    fn tick(&mut self, done: u64) {
        if done.is_multiple_of(self.steps) {
            self.times.push(self.since.elapsed().as_secs_f64());
            self.since = Instant::now();
        }
    }

    /// Atom-steps per second of `n` beads over the median block, with `times` the blocks'
    /// (on ranks, each block's slowest rank).
    fn median_rate(&self, n: usize, times: &[f64]) -> Option<f64> {
        let mut t = times.to_vec();
        t.sort_by(f64::total_cmp);
        let median = *t.get(t.len() / 2)?;
        Some(n as f64 * self.steps as f64 / median)
    }
}

/// The engine workloads: warm-up, then the timed steps with samples every `sample_every`.
fn time_engine(args: &BenchArgs) -> Result<()> {
    let mut sim = build(args).context("building the workload")?;
    sim.run(args.warmup)?;
    sim.reset_phase_times();
    let rebuilds0 = sim.neighbour_list().rebuilds();
    let mut tally = Tally::default();
    let every = args.sample_every.max(1);
    let start = Instant::now();
    let mut blocks = Blocks::new(args.steps);
    for k in args.warmup + 1..=args.warmup + args.steps {
        let measure = k.is_multiple_of(every);
        sim.advance(measure)?;
        if measure {
            tally.add(&sim.thermo());
        }
        blocks.tick(k - args.warmup);
    }
    let median = blocks.median_rate(sim.system.particles.len(), &blocks.times);
    let timing = Timing { wall: start.elapsed().as_secs_f64(), rebuilds0, kinetics: None, median_block: median };
    report(args, &sim, &tally, timing)
}

/// A solvent or polymer workload cut over the ranks of `comm`, as [`time_engine`] would run it,
/// the wall time being the slowest rank's; rank 0 prints.
fn time_decomposed(args: &BenchArgs, comm: &dyn Comm) -> Result<()> {
    let grid = args.ranks_grid.as_deref().map(RankGrid::parse).transpose()?;
    let (sys, dpd, settings) = workload(args).context("building the workload")?;
    let n = sys.particles.len();
    let mut sim = Decomposed::new(comm, &sys, dpd, settings, grid, 0)?;
    drop(sys);
    sim.run(args.warmup)?;
    let rebuilds0 = sim.rebuilds();
    let mut tally = Tally::default();
    let every = args.sample_every.max(1);
    let start = Instant::now();
    let mut blocks = Blocks::new(args.steps);
    for k in args.warmup + 1..=args.warmup + args.steps {
        let measure = k.is_multiple_of(every);
        sim.advance(measure)?;
        if measure {
            tally.add(&sim.thermo());
        }
        blocks.tick(k - args.warmup);
    }
    let wall = start.elapsed().as_secs_f64();
    // Each block's slowest rank.
    let all = sim.comm().all_gather(&blocks.times);
    let slowest: Vec<f64> = (0..blocks.times.len()).map(|b| all.iter().map(|t| t[b]).fold(0.0, f64::max)).collect();
    let median = blocks.median_rate(n, &slowest);
    report_ranks(args, &sim, n, &tally, Timing { wall, rebuilds0, kinetics: None, median_block: median })
}

/// Prints (on rank 0) the JSON result of a run on ranks that ended in `sim`: the wall and
/// kinetics seconds of `t` are this rank's, and the slowest rank's are reported (collective).
fn report_ranks(args: &BenchArgs, sim: &Decomposed, n: usize, tally: &Tally, t: Timing) -> Result<()> {
    let comm = sim.comm();
    let wall = comm.max(t.wall);
    let kinetics = t.kinetics.map(|k| comm.max(k) / wall);
    let ghosts = comm.sum(&[sim.ghosts() as f64])[0] / comm.size() as f64;
    if comm.rank() != 0 {
        return Ok(());
    }
    let result = BenchResult {
        ranks: comm.size(),
        rank_grid: Some(sim.grid().dims),
        ghosts_per_rank: Some(ghosts),
        kernels: Some(sim.kernels().clone()),
        kinetics_fraction: kinetics,
        median_block_atom_steps_per_s: t.median_block,
        ..BenchResult::common(args, n, wall, sim.rebuilds() - t.rebuilds0, tally)
    };
    println!("{}", serde_json::to_string_pretty(&result)?);
    Ok(())
}

/// The default biofilm's configuration with the box edge, seed, threads, skin and integrator
/// of `args`.
fn biofilm_config(args: &BenchArgs) -> Result<Config> {
    let mut config = match args.composition {
        Composition::Default => {
            let mut c = Config::default();
            c.bx.length = args.box_l;
            c
        }
        Composition::Paper => Config::paper_at_box(args.box_l)?.0,
    };
    config.run.seed = args.seed;
    config.run.threads = args.threads;
    config.run.skin = args.skin;
    config.run.dt = args.dt;
    config.run.integrator = args.integrator;
    config.run.bond_substeps = args.bond_substeps;
    config.bacteria.core = args.core;
    config.validate()?;
    Ok(config)
}

/// The default biofilm (`biofilm config`) with its box edge, seed, threads and skin from `args`,
/// run by the model's run loop with its crosslink updater and a sampler, in this process or
/// cut over ranks (where every rank builds the same model and the kinetics stays one global
/// process); the kinetics' share of the timed wall time is reported.
fn time_biofilm(args: &BenchArgs, decomposition: Decomposition) -> Result<()> {
    let config = biofilm_config(args)?;
    let built = builder::build(&config).context("building the biofilm")?;
    let n = built.roles.len();
    let bio = Biofilm::new_on(&config, built, decomposition)?;
    let mut tally = Tally::default();
    let samples = Trigger::periodic(args.sample_every).from(args.warmup + 1);
    let mut run = RunLoop::new(RunState::new(bio)).with(CrosslinkUpdater::new(&config)?).with(Sampler::new(
        &mut tally,
        samples,
        |t: &mut Tally, s: &RunState| t.add(&s.bio.sim.thermo()),
    ));
    run.run(args.warmup, &mut StepBudget::unlimited())?;
    if let Dynamics::One(sim) = &mut run.state.bio.sim {
        sim.reset_phase_times();
    }
    let (rebuilds0, kinetics0) = (rebuilds(&run.state.bio.sim), run.state.kinetics_wall_s);
    let start = Instant::now();
    run.run(args.warmup + args.steps, &mut StepBudget::unlimited())?;
    let wall = start.elapsed().as_secs_f64();
    let state = run.into_state();
    let timing = Timing { kinetics: Some(state.kinetics_wall_s - kinetics0), ..Timing::new(wall, rebuilds0) };
    match &state.bio.sim {
        Dynamics::One(sim) => report(args, sim, &tally, timing),
        Dynamics::Ranks(d) => report_ranks(args, d, n, &tally, timing),
    }
}

/// Neighbour-list rebuilds so far.
fn rebuilds(sim: &Dynamics) -> u64 {
    match sim {
        Dynamics::One(s) => s.neighbour_list().rebuilds(),
        Dynamics::Ranks(d) => d.rebuilds(),
    }
}

/// Prints the JSON result of the timed steps `t` that ended in `sim`.
fn report(args: &BenchArgs, sim: &Simulation, tally: &Tally, t: Timing) -> Result<()> {
    let n = sim.system.particles.len();
    let rebuilds = sim.neighbour_list().rebuilds() - t.rebuilds0;
    let result = BenchResult {
        pairs_per_bead: Some(sim.neighbour_list().pair_count() as f64 / n as f64),
        peak_rss_bytes_per_bead: peak_rss_bytes().map(|b| b / n as f64),
        kinetics_fraction: t.kinetics.map(|k| k / t.wall),
        median_block_atom_steps_per_s: t.median_block,
        kernels: Some(sim.kernels().clone()),
        phase_ms_per_step: Some(PhaseMs::of(&sim.phase_times())),
        ..BenchResult::common(args, n, t.wall, rebuilds, tally)
    };
    println!("{}", serde_json::to_string_pretty(&result)?);
    Ok(())
}

/// Runs the benchmark and prints one JSON object: in this process, on the MPI ranks it was
/// launched on (`comm`), or on `--ranks` thread ranks.
pub fn run(args: &BenchArgs, comm: Option<&dyn Comm>) -> Result<()> {
    anyhow::ensure!(
        !(matches!(args.workload, Workload::Biofilm) && args.shear != 0.0),
        "--shear is for the solvent and polymer workloads"
    );
    let on = |comm: &dyn Comm| -> Result<()> {
        match args.workload {
            Workload::Biofilm => {
                let grid = args.ranks_grid.as_deref().map(RankGrid::parse).transpose()?;
                time_biofilm(args, Decomposition::Ranks { comm, grid })
            }
            _ => time_decomposed(args, comm),
        }
    };
    if let Some(comm) = comm {
        anyhow::ensure!(args.ranks == 1, "--ranks is for a run without MPI; under mpirun the MPI ranks are used");
        return on(comm);
    }
    if args.ranks > 1 || args.ranks_grid.is_some() {
        return ThreadComm::run(args.ranks as usize, |comm| on(comm)).into_iter().collect();
    }
    match args.workload {
        Workload::Biofilm => time_biofilm(args, Decomposition::Whole),
        _ => time_engine(args),
    }
}
