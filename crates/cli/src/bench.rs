//! `biofilm bench`: the LAMMPS reference workloads, timed.
//!
//! `solvent`: pure DPD fluid, ρ = 3, A = 25, γ = 4.5, kBT = 1, dt = 0.01, skin 0.3
//! (`../shared/bench/lammps/in.solvent`). `polymer`: the same with 10 % of the beads in
//! freely jointed chains of 100 (harmonic U = K (l − l0)², K = 50, l0 = 0.7), A_pp = 30, and
//! bonded pairs excluded from the pair force (`in.polymer`, `special_bonds lj/coul 0 1 1`).

use anyhow::{Context, Result};
use biofilm_engine::setup::FluidSpec;
use biofilm_engine::{Settings, Simulation};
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
}

#[derive(Serialize)]
struct BenchResult {
    workload: Workload,
    n_beads: usize,
    box_l: f64,
    steps: u64,
    threads: usize,
    wall_s: f64,
    atom_steps_per_s: f64,
    neighbour_rebuilds: u64,
    steps_per_rebuild: f64,
    pairs_per_bead: f64,
    temperature: f64,
    pressure: f64,
    samples: u64,
    peak_rss_bytes_per_bead: Option<f64>,
    /// Share of the timed wall time spent in crosslink updates (biofilm workload only).
    kinetics_fraction: Option<f64>,
    version: &'static str,
}

/// Builds the workload's simulation.
pub fn build(args: &BenchArgs) -> Result<Simulation> {
    let (workload, box_l, seed, threads, skin, sort_every) =
        (args.workload, args.box_l, args.seed, args.threads, args.skin, args.sort_every);
    let spec = match workload {
        Workload::Solvent => FluidSpec::solvent(box_l, seed),
        Workload::Polymer => FluidSpec::polymer(box_l, seed),
        Workload::Biofilm => unreachable!("the biofilm workload is built by run_biofilm"),
    };
    let (sys, dpd) = spec.build()?;
    // in.polymer: special_bonds lj/coul 0 1 1 (bonded pairs feel no pair force).
    let bonded_pairs_interact = matches!(workload, Workload::Solvent);
    let settings = Settings { dt: 0.01, seed, threads, skin, bonded_pairs_interact, sort_every, ..Settings::default() };
    Ok(Simulation::new(sys, dpd, settings)?)
}

fn peak_rss_bytes() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024.0)
}

/// Times the default biofilm: MD plus a kinetics update every τ_G.
fn run_biofilm(args: &BenchArgs) -> Result<()> {
    use biofilm_model::biofilm::Biofilm;
    use biofilm_model::config::Config;
    let mut config = Config::default();
    config.bx.length = args.box_l;
    config.run.seed = args.seed;
    config.run.threads = args.threads;
    config.run.skin = args.skin;
    config.validate()?;
    let mut bio = Biofilm::new(&config, biofilm_model::builder::build(&config)?)?;
    let n_g = config.steps("crosslinks.tau_g", config.crosslinks.tau_g)?;
    let every = args.sample_every.max(1);
    let step = |bio: &mut Biofilm, k: u64, measure: bool, kinetics: &mut f64| -> Result<()> {
        bio.sim.advance(measure)?;
        if k.is_multiple_of(n_g) {
            let clock = Instant::now();
            bio.update_crosslinks();
            *kinetics += clock.elapsed().as_secs_f64();
        }
        Ok(())
    };
    let mut kinetics = 0.0;
    for k in 1..=args.warmup {
        step(&mut bio, k, false, &mut kinetics)?;
    }
    let rebuilds0 = bio.sim.neighbour_list().rebuilds();
    let (mut t_sum, mut p_sum, mut samples) = (0.0, 0.0, 0u64);
    kinetics = 0.0;
    let start = Instant::now();
    for k in args.warmup + 1..=args.warmup + args.steps {
        let measure = k % every == 0;
        step(&mut bio, k, measure, &mut kinetics)?;
        if measure {
            let th = bio.sim.thermo();
            t_sum += th.temperature;
            p_sum += th.pressure();
            samples += 1;
        }
    }
    let wall = start.elapsed().as_secs_f64();
    let n = bio.sim.system.particles.len();
    let rebuilds = bio.sim.neighbour_list().rebuilds() - rebuilds0;
    let result = BenchResult {
        workload: args.workload,
        n_beads: n,
        box_l: args.box_l,
        steps: args.steps,
        threads: args.threads,
        wall_s: wall,
        atom_steps_per_s: n as f64 * args.steps as f64 / wall,
        neighbour_rebuilds: rebuilds,
        steps_per_rebuild: args.steps as f64 / rebuilds.max(1) as f64,
        pairs_per_bead: bio.sim.neighbour_list().pair_count() as f64 / n as f64,
        temperature: t_sum / samples.max(1) as f64,
        pressure: p_sum / samples.max(1) as f64,
        samples,
        peak_rss_bytes_per_bead: peak_rss_bytes().map(|b| b / n as f64),
        kinetics_fraction: Some(kinetics / wall),
        version: env!("CARGO_PKG_VERSION"),
    };
    println!("{}", serde_json::to_string_pretty(&result)?);
    Ok(())
}

/// Runs the benchmark and prints one JSON object.
pub fn run(args: &BenchArgs) -> Result<()> {
    if let Workload::Biofilm = args.workload {
        return run_biofilm(args);
    }
    let mut sim = build(args).context("building the workload")?;
    sim.run(args.warmup)?;
    let rebuilds0 = sim.neighbour_list().rebuilds();
    let every = args.sample_every.max(1);
    let (mut t_sum, mut p_sum, mut samples) = (0.0, 0.0, 0u64);
    let start = Instant::now();
    for k in 1..=args.steps {
        let measure = k % every == 0;
        sim.advance(measure)?;
        if measure {
            let th = sim.thermo();
            t_sum += th.temperature;
            p_sum += th.pressure();
            samples += 1;
        }
    }
    let wall = start.elapsed().as_secs_f64();
    let n = sim.system.particles.len();
    let rebuilds = sim.neighbour_list().rebuilds() - rebuilds0;
    let result = BenchResult {
        workload: args.workload,
        n_beads: n,
        box_l: args.box_l,
        steps: args.steps,
        threads: args.threads,
        wall_s: wall,
        atom_steps_per_s: n as f64 * args.steps as f64 / wall,
        neighbour_rebuilds: rebuilds,
        steps_per_rebuild: args.steps as f64 / rebuilds.max(1) as f64,
        pairs_per_bead: sim.neighbour_list().pair_count() as f64 / n as f64,
        temperature: t_sum / samples.max(1) as f64,
        pressure: p_sum / samples.max(1) as f64,
        samples,
        peak_rss_bytes_per_bead: peak_rss_bytes().map(|b| b / n as f64),
        kinetics_fraction: None,
        version: env!("CARGO_PKG_VERSION"),
    };
    println!("{}", serde_json::to_string_pretty(&result)?);
    Ok(())
}
