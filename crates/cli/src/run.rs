//! `biofilm run` and `biofilm config`: the thin command-line layer over
//! [`biofilm_model::runner`].

use anyhow::{Context, Result, bail};
use biofilm_engine::domain::{Comm, RankGrid};
use biofilm_model::config::{Config, ConfigError};
use biofilm_model::dynamics::Decomposition;
use biofilm_model::runner;
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use std::fs;
use std::path::PathBuf;

/// Arguments of `biofilm config`.
#[derive(Args, Debug)]
pub struct ConfigArgs {
    /// Preset to print (`default`, `paper` or `study`).
    #[arg(long, default_value = "default")]
    preset: String,
    /// With `--preset paper`: the paper's composition (bacteria's volume fraction, shell beads
    /// per polymer bead, chains of 100) in a box near this edge (rc).
    #[arg(long = "box", value_name = "L")]
    box_length: Option<f64>,
}

/// The preset `name`, scaled to the paper's composition near `box_length` if given, and the
/// comment that says how.
fn preset(name: &str, box_length: Option<f64>) -> Result<(Config, String)> {
    match box_length {
        None => Ok((Config::preset(name)?, String::new())),
        Some(l) if name == "paper" => {
            let (c, composition) = Config::paper_at_box(l)?;
            Ok((c, composition.comment()))
        }
        Some(_) => bail!("--box scales the paper's composition: use it with --preset paper, not --preset {name}"),
    }
}

/// Arguments of `biofilm run`.
#[derive(Args, Debug)]
pub struct RunArgs {
    /// TOML configuration (missing keys take the defaults); without it the preset runs.
    config: Option<PathBuf>,
    /// Preset used when no CONFIG is given (`default`, `paper` or `study`).
    #[arg(long, default_value = "default")]
    preset: String,
    /// With `--preset paper`: the paper's composition in a box near this edge (see `biofilm
    /// config --box`).
    #[arg(long = "box", value_name = "L", conflicts_with = "config")]
    box_length: Option<f64>,
    /// Output directory.
    #[arg(long, default_value = "biofilm-run")]
    out: PathBuf,
    /// Continue the run in this directory from its last checkpoint (uses its config.toml).
    #[arg(long, value_name = "DIR", conflicts_with_all = ["config", "out", "box_length"])]
    resume: Option<PathBuf>,
    /// With --resume: run to this production (τ0) instead of the run's own, at least as far as
    /// it has come; a finished run goes on from its last step (the directory's config.toml is
    /// rewritten with it).
    #[arg(long, value_name = "T", requires = "resume")]
    production: Option<f64>,
    /// Stop after this many steps in total, as if killed (for testing resume).
    #[arg(long, hide = true)]
    stop_after: Option<u64>,
    /// Hide the progress bar.
    #[arg(long)]
    quiet: bool,
    /// Build and run even if the estimated memory exceeds what this machine has available.
    #[arg(long)]
    no_memory_check: bool,
    /// Under `mpirun` (a build with `--features mpi`): the rank grid PXxPYxPZ (default: the
    /// grid with the fewest ghosts).
    #[arg(long, value_name = "PXxPYxPZ")]
    ranks_grid: Option<String>,
    /// Write OUT/config.toml and OUT/run.slurm, a SLURM job that runs (and, submitted again,
    /// continues) this run on --tasks MPI ranks of run.threads threads, and exit.
    #[arg(long, conflicts_with_all = ["resume", "stop_after"])]
    emit_slurm: bool,
    /// With --emit-slurm: MPI ranks (SLURM tasks) for the run.
    #[arg(long, value_name = "N", default_value_t = 1, requires = "emit_slurm")]
    tasks: usize,
}

/// Prints the documented configuration.
pub fn config(args: &ConfigArgs) -> Result<()> {
    let (config, comment) = preset(&args.preset, args.box_length)?;
    print!("{comment}{}", config.documented_toml());
    Ok(())
}

/// Reads the configuration at `path` with `parse`: `Config::from_toml` for a user's file,
/// `Config::from_stored_toml` for one this tool wrote into a run directory.
fn read_config(path: &PathBuf, parse: fn(&str) -> Result<Config, ConfigError>) -> Result<Config> {
    let text = fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    parse(&text).with_context(|| format!("in {}", path.display()))
}

/// Runs the model and writes the output directory: in this process, or cut over the MPI ranks
/// it was launched on (`comm`, of more than one rank), where rank 0 prints and writes.
pub fn run(args: &RunArgs, comm: Option<&dyn Comm>) -> Result<()> {
    let comm = comm.filter(|c| c.size() > 1);
    let grid = args.ranks_grid.as_deref().map(RankGrid::parse).transpose()?;
    if grid.is_some() && comm.is_none() && !args.emit_slurm {
        bail!("--ranks-grid cuts a run over MPI ranks: start it with `mpirun -np N` (a build with --features mpi)");
    }
    let decomposition = match comm {
        None => Decomposition::Whole,
        Some(comm) => Decomposition::Ranks { comm, grid },
    };
    let root = comm.is_none_or(|c| c.rank() == 0);
    let (config, out, resume) = match &args.resume {
        Some(dir) => {
            if !dir.join("checkpoint.json").exists() {
                bail!("{} has no checkpoint.json to resume from", dir.display());
            }
            let config = read_config(&dir.join("config.toml"), Config::from_stored_toml)?;
            let config = match args.production {
                // Rank 0 (or the one process) checks and rewrites the directory (an error there
                // ends every rank); the others take the same lengthened configuration.
                Some(t) if root => runner::extend(&config, dir, t)?,
                Some(t) => Config { run: biofilm_model::config::Run { production: t, ..config.run }, ..config },
                None => config,
            };
            (config, dir.clone(), true)
        }
        None => {
            let config = match &args.config {
                Some(path) => read_config(path, Config::from_toml)?,
                None => preset(&args.preset, args.box_length)?.0,
            };
            (config, args.out.clone(), false)
        }
    };
    if args.emit_slurm {
        if args.tasks == 0 {
            bail!("--tasks 0: allowed: 1 (one process) or more (MPI ranks)");
        }
        fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
        let out = fs::canonicalize(&out)?;
        let exe = std::env::current_exe().context("locating the biofilm binary")?;
        if let Some(g) = &grid
            && g.ranks() != args.tasks
        {
            bail!(
                "--ranks-grid {:?} needs {} ranks: allowed: a grid of --tasks {} ranks",
                g.dims,
                g.ranks(),
                args.tasks
            );
        }
        let grid = args.ranks_grid.as_deref();
        let script = runner::prepare_slurm_run(&config, &out, &exe.display().to_string(), args.tasks, grid)?;
        println!("wrote {}; submit it with sbatch", script.display());
        return Ok(());
    }
    if !args.no_memory_check {
        // On ranks, each one on this node builds and settles the whole system before it takes
        // its domain.
        let here = if comm.is_some() { ranks_on_this_node() } else { 1 };
        biofilm_model::memory::check(&config, here).with_context(|| match here {
            1 => String::from("checking the memory"),
            n => format!("{n} MPI ranks on this node, each building the whole system before it takes its domain"),
        })?;
    }
    let bar = if args.quiet || !root { ProgressBar::hidden() } else { ProgressBar::new(0) };
    let steps = ProgressStyle::with_template("{elapsed_precise} [{bar:40}] {pos}/{len} steps (eta {eta}) {msg}")?;
    bar.set_style(ProgressStyle::with_template("{elapsed_precise} [{bar:40}] {pos}/{len} solvent beads placed")?);
    let mut progress = |report: runner::Report| match report {
        runner::Report::Building(placed, all) => {
            bar.set_length(all as u64);
            bar.set_position(placed as u64);
        }
        runner::Report::Built(_) if !root => {}
        runner::Report::Built(r) => {
            bar.set_style(steps.clone());
            bar.suspend(|| eprintln!(
                "built {} beads: {} solvent, {} polymer, {} shell ({} sticky); bacteria fill {:.1} % of the box, density outside {:.3}",
            r.n_beads,
            r.n_solvent,
            r.n_polymer,
            r.n_shell,
            r.n_sticky,
            100.0 * r.bacteria_volume_fraction,
            r.density_outside
            ))
        }
        runner::Report::Ranks(n, [px, py, pz], ghosts) if root => {
            bar.suspend(|| eprintln!("cut over {n} MPI ranks on a {px}x{py}x{pz} grid ({ghosts} ghosts on rank 0)"))
        }
        runner::Report::Ranks(..) => {}
        runner::Report::Step(k, total, o) => {
            bar.set_length(total);
            bar.set_position(k);
            if let Some(o) = o {
                bar.set_message(format!("N_pp {} N_pb {} T {:.3}", o.n_pp, o.n_pb, o.temperature));
            }
        }
    };
    let summary = runner::run_on(decomposition, &config, &out, resume, args.stop_after, &mut progress)?;
    bar.finish();
    if let Some(s) = summary {
        println!("{}", serde_json::to_string_pretty(&s)?);
    }
    Ok(())
}

/// MPI ranks on this node, from the launcher's environment (Open MPI, MPICH, Slurm's largest
/// tasks per node); 1 when it says nothing.
fn ranks_on_this_node() -> usize {
    let var = |v: &str| std::env::var(v).ok();
    let slurm = || {
        // "4", "4(x2)", "4(x2),3": the counts per node, the largest first or not.
        var("SLURM_STEP_TASKS_PER_NODE")?
            .split(',')
            .filter_map(|part| part.split('(').next()?.trim().parse::<usize>().ok())
            .max()
    };
    ["OMPI_COMM_WORLD_LOCAL_SIZE", "MPI_LOCALNRANKS"]
        .iter()
        .find_map(|v| var(v)?.trim().parse().ok())
        .or_else(slurm)
        .unwrap_or(1)
        .max(1)
}
