//! `biofilm`: the command line of the biofilm simulator.

mod analyze;
mod bench;
mod check_kinetics;
mod common;
mod fit;
mod reference;
mod render;
mod rheo;
mod run;
mod sweep;

use biofilm_engine::domain::Comm;
use clap::{CommandFactory, Parser, Subcommand};
use std::process::ExitCode;

/// Mesoscale DPD simulator of bacterial biofilms with reversible crosslinks.
#[derive(Parser)]
#[command(name = "biofilm", version, about)]
struct Cli {
    /// On an error, print its full chain and where it arose (a backtrace); also set by the
    /// environment variable BIOFILM_DEBUG=1. Without it an error is one message, whatever
    /// RUST_BACKTRACE says.
    #[arg(long, global = true)]
    debug: bool,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Time a reference workload (the same physics as the LAMMPS inputs in bench/lammps) and print JSON.
    Bench(bench::BenchArgs),
    /// Run the biofilm model (built-in default without CONFIG) and write its output directory.
    Run(run::RunArgs),
    /// Print the full configuration with a comment on every key.
    Config(run::ConfigArgs),
    /// Run a grid of configurations with replicas (resumable; SLURM export) and tabulate them.
    Sweep(sweep::SweepArgs),
    /// Check whether each kinetics scheme's x, y depend on τ_G or E_a (a built-in sweep).
    CheckKinetics(check_kinetics::CheckKineticsArgs),
    /// Fit models to measured tables (the two-channel bond-fraction model) and print JSON.
    Fit(fit::FitArgs),
    /// Analyse a run directory: plateau values, crosslink lifetimes, network, plots and report.
    Analyze(analyze::AnalyzeArgs),
    /// Rheology under Lees–Edwards shear: steady viscosity, amplitude and frequency sweeps of
    /// G′, G″ (total and per stress part), or Green–Kubo; writes CSV tables to --out.
    Rheo(rheo::RheoArgs),
    /// Draw a trajectory frame (or a strip of frames) as a PNG or SVG: bacteria, sticky beads,
    /// chains and crosslinks by channel, the solvent hidden.
    Render(render::RenderArgs),
    /// Print a page of the user guide's reference (docs/guide/src/reference) as Markdown,
    /// generated from this binary: the command line or the configuration.
    Reference(reference::ReferenceArgs),
}

/// Whether BIOFILM_DEBUG asks for debugging output.
fn debug_from_env() -> bool {
    std::env::var_os("BIOFILM_DEBUG").is_some_and(|v| !v.is_empty() && v != "0")
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let debug = cli.debug || debug_from_env();
    if debug {
        // SAFETY: set before any other thread exists (rayon's pool starts later, in the command).
        unsafe { std::env::set_var("RUST_LIB_BACKTRACE", "1") };
    }
    #[cfg(feature = "mpi")]
    let mpi = match biofilm_engine::domain::MpiComm::launched().then(biofilm_engine::domain::MpiComm::init) {
        None => None,
        Some(Ok(comm)) => Some(comm),
        Some(Err(e)) => {
            eprintln!("error: {e:#}");
            return ExitCode::FAILURE;
        }
    };
    #[cfg(feature = "mpi")]
    let comm = mpi.as_ref().map(|c| c as &dyn Comm);
    #[cfg(not(feature = "mpi"))]
    let comm: Option<&dyn Comm> = None;
    match dispatch(cli.command, comm) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // The message and its causes on one line (with --debug, also where it arose; never
            // the backtrace RUST_BACKTRACE made). On ranks, the rank that failed says so and
            // ends every rank: the others would wait for its messages for ever.
            let rank = comm.filter(|c| c.size() > 1).map(|c| format!(" (rank {} of {})", c.rank(), c.size()));
            if debug {
                eprintln!("error{}: {e:?}", rank.as_deref().unwrap_or(""));
            } else {
                eprintln!("error{}: {e:#}", rank.as_deref().unwrap_or(""));
            }
            #[cfg(feature = "mpi")]
            if let Some(mpi) = mpi.as_ref().filter(|c| c.size() > 1) {
                mpi.abort(1);
            }
            ExitCode::FAILURE
        }
    }
}

/// The number of processes a launcher (`mpirun`, `mpiexec`, `srun`) started together with this
/// one, from the environment it sets, if any (`srun` sets its step's task count whether or not
/// it told MPI about them).
fn launched_ranks() -> Option<usize> {
    ["OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "PMIX_SIZE", "SLURM_STEP_NUM_TASKS"]
        .iter()
        .filter_map(|v| std::env::var(v).ok()?.trim().parse().ok())
        .max()
}

/// Refuses to run `command` as one of several processes of an MPI launch where each would run
/// the whole job on its own (and write the same files): only `bench`, `run` and one sweep
/// replica, in a build with the `mpi` feature, run across ranks.
fn check_launch(command: &Command, comm: Option<&dyn Comm>) -> anyhow::Result<()> {
    let Some(ranks) = launched_ranks().filter(|&n| n > 1) else { return Ok(()) };
    let world = comm.map_or(1, |c| c.size());
    if cfg!(feature = "mpi") && world != ranks {
        anyhow::bail!(
            "started as one of {ranks} processes, but MPI sees {world}: each would run the whole job alone; \
             under Slurm start with `srun --mpi=pmix` (or the MPI plugin of the site), or use mpirun"
        );
    }
    if !cfg!(feature = "mpi") {
        anyhow::bail!(
            "started as one of {ranks} MPI processes, but this biofilm was built without MPI: each process \
             would run the whole job alone; build with `cargo build --release -p biofilm-cli --features mpi` \
             (for `run` and `bench`), or run without mpirun and use threads"
        );
    }
    let on_ranks = match command {
        Command::Bench(_) | Command::Run(_) => true,
        Command::Sweep(args) => args.runs_one_replica(),
        _ => false,
    };
    if !on_ranks {
        anyhow::bail!(
            "started as one of {ranks} MPI processes: only `biofilm run`, `biofilm bench` and one sweep \
             replica (`biofilm sweep --point K --replica R`) run across MPI ranks; run this command without \
             mpirun (it uses threads: run.threads), or let `biofilm sweep --emit-slurm --tasks-per-point N` \
             start each replica on its ranks"
        );
    }
    Ok(())
}

fn dispatch(command: Command, comm: Option<&dyn Comm>) -> anyhow::Result<()> {
    check_launch(&command, comm)?;
    match command {
        Command::Bench(args) => bench::run(&args, comm),
        Command::Run(args) => run::run(&args, comm),
        Command::Config(args) => run::config(&args),
        Command::Sweep(args) => sweep::run(&args, comm),
        Command::CheckKinetics(args) => check_kinetics::run(&args),
        Command::Fit(args) => fit::run(&args),
        Command::Analyze(args) => analyze::run(&args),
        Command::Rheo(args) => rheo::run(&args),
        Command::Render(args) => render::run(&args),
        Command::Reference(args) => reference::run(&args, Cli::command()),
    }
}
