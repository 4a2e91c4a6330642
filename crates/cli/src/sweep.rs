//! `biofilm sweep`: the thin command-line layer over [`biofilm_model::sweep`].

use crate::common::SimulationFlags;
use anyhow::{Context, Result, bail};
use biofilm_analysis::stats::{DRIFT_ALPHA, MIN_DRIFT_REPLICAS};
use biofilm_engine::domain::Comm;
use biofilm_model::dynamics::Decomposition;
use biofilm_model::sweep::{self, RunOptions, Sweep, SweepEvent};
use clap::Args;
use indicatif::{FormattedDuration, ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};

/// Arguments of `biofilm sweep`.
#[derive(Args, Debug)]
pub struct SweepArgs {
    /// Sweep file (TOML: `[sweep]`, `[set]`, `[grid]`; see the crate docs or README). Without it, the
    /// sweep.toml of --out DIR is used, which continues that sweep.
    sweep: Option<PathBuf>,
    /// A built-in sweep instead of a file: `sticky` (x, y against r for three K_CL) or `energies`
    /// (equal and decoupled binding energies).
    #[arg(long, conflicts_with = "sweep")]
    preset: Option<String>,
    /// Print the sweep file (of --preset, or the resolved one of SWEEP) and exit.
    #[arg(long)]
    print: bool,
    /// Sweep directory.
    #[arg(long, default_value = "biofilm-sweep")]
    out: PathBuf,
    /// Run only this grid point's replicas (one SLURM array task); no tables are written.
    #[arg(long, value_name = "K")]
    point: Option<usize>,
    /// With --point: only this replica of the point, in this process or, under `mpirun`/`srun`
    /// (a build with `--features mpi`), cut over the MPI ranks; the sweep directory must be
    /// prepared (by --emit-slurm, or an earlier sweep).
    #[arg(long, value_name = "R", requires = "point")]
    replica: Option<usize>,
    /// With --emit-slurm: run each replica on this many MPI ranks (of sweep.threads_per_run
    /// threads each) instead of one process.
    #[arg(long, value_name = "N", default_value_t = 1, requires = "emit_slurm")]
    tasks_per_point: usize,
    /// Runs at once (default: cores / sweep.threads_per_run).
    #[arg(long, default_value_t = 0)]
    jobs: usize,
    /// Write DIR/sweep.slurm, a SLURM job array with one task per point, and exit.
    #[arg(long, conflicts_with_all = ["point", "collect"])]
    emit_slurm: bool,
    /// Only gather the finished runs of DIR into results.csv and points.csv.
    #[arg(long, value_name = "DIR", conflicts_with_all = ["point", "sweep", "out"])]
    collect: Option<PathBuf>,
    #[command(flatten)]
    flags: SimulationFlags,
    /// Stop every run after this many steps, as if killed (for testing resume).
    #[arg(long, hide = true)]
    stop_after: Option<u64>,
}

fn load(spec: Option<&Path>, dir: &Path) -> Result<Sweep> {
    match spec {
        Some(p) => Sweep::from_file(p),
        None => {
            let own = dir.join("sweep.toml");
            if !own.exists() {
                bail!("no sweep file given and {} does not exist", own.display());
            }
            Sweep::from_file(&own)
        }
    }
}

impl SweepArgs {
    /// Whether the command runs one replica, which may be cut over MPI ranks.
    pub fn runs_one_replica(&self) -> bool {
        self.replica.is_some()
    }
}

/// Runs, continues, collects or exports a sweep; one replica (`--replica`) runs on the MPI ranks
/// `comm` it was launched on, if more than one.
pub fn run(args: &SweepArgs, comm: Option<&dyn Comm>) -> Result<()> {
    if let Some(dir) = &args.collect {
        let s = load(None, dir)?;
        let n = sweep::collect(&s, dir)?;
        // Of those, the runs that reached their steady state, and the points steady by their
        // replicas' drift tests (a rheology sweep has neither).
        let steady = biofilm_model::files::sweep_tables::Points::read(&dir.join("points.csv"))
            .ok()
            .filter(|_| s.rheo.is_none())
            .map(|p| {
                let runs = p.rows.iter().map(|r| r.steady_replicas).sum::<usize>();
                let verdicts: Vec<bool> = p.rows.iter().filter_map(|r| r.steady()).collect();
                let points = verdicts.iter().filter(|&&v| v).count();
                let drift = match verdicts.len() {
                    0 => format!("no point has the {MIN_DRIFT_REPLICAS} replicas a drift test needs"),
                    n => format!("{points} of {n} points show no drift of N_pp or N_pb at α = {DRIFT_ALPHA}"),
                };
                format!(" ({runs} reached their steady state; {drift})")
            });
        let total = s.n_points() * s.replicas;
        println!("{n} of {total} runs finished{}; tables in {}", steady.unwrap_or_default(), dir.display());
        return Ok(());
    }
    let s = match &args.preset {
        Some(name) => {
            let text = sweep::builtin(name)?;
            if args.print {
                print!("{text}");
                return Ok(());
            }
            Sweep::from_toml(text, Path::new("."))?
        }
        None => load(args.sweep.as_deref(), &args.out)?,
    };
    if args.print {
        print!("{}", s.resolved_toml());
        return Ok(());
    }
    if args.emit_slurm {
        for (p, r) in sweep::prepare(&s, &args.out)? {
            println!("point {p} replica {r}: {}", RESTART_NOTE);
        }
        let exe = std::env::current_exe().context("locating the biofilm binary")?;
        let out = std::fs::canonicalize(&args.out)?;
        let path = out.join("sweep.slurm");
        if args.tasks_per_point == 0 {
            bail!("--tasks-per-point 0: allowed: 1 (one process per replica) or more (MPI ranks per replica)");
        }
        let script = sweep::slurm_script(&s, &out, &exe.display().to_string(), args.tasks_per_point);
        biofilm_model::files::write_atomic(&path, &script)?;
        println!("wrote {} ({} array tasks); submit it with sbatch", path.display(), s.n_points());
        return Ok(());
    }
    if let (Some(point), Some(replica)) = (args.point, args.replica) {
        let decomposition = match comm.filter(|c| c.size() > 1) {
            None => Decomposition::Whole,
            Some(comm) => Decomposition::Ranks { comm, grid: None },
        };
        let mut restarted = |p: usize, r: usize| println!("point {p} replica {r}: {RESTART_NOTE}");
        let finished = sweep::run_replica_on(&s, &args.out, point, replica, decomposition, &mut restarted)?;
        if finished {
            println!(
                "point {point} replica {replica} done; gather with `biofilm sweep --collect {}`",
                args.out.display()
            );
        }
        return Ok(());
    }
    let opts = RunOptions {
        only_point: args.point,
        jobs: args.jobs,
        stop_after: args.stop_after,
        subset: None,
        skip_memory_check: args.flags.no_memory_check,
    };
    run_with_bar(&s, &args.out, &opts, args.flags.quiet)?;
    match args.point {
        Some(p) => println!("point {p} done; gather with `biofilm sweep --collect {}`", args.out.display()),
        None => println!("results in {}/results.csv and points.csv", args.out.display()),
    }
    Ok(())
}

/// What a run of a lengthened sweep without a checkpoint does instead of continuing.
const RESTART_NOTE: &str =
    "finished without a checkpoint.json to continue from; running it again from step 0 with its seed";

/// Runs a sweep with an overall progress bar (steps of all runs, with ETA). Where standard error
/// is no terminal (a background job's log, a batch system's output file) the bar does not draw,
/// and each finished run prints a line to standard output instead: which, how many of all, the
/// elapsed time and the ETA.
pub fn run_with_bar(s: &Sweep, out: &Path, opts: &RunOptions, quiet: bool) -> Result<()> {
    let bar = if quiet { ProgressBar::hidden() } else { ProgressBar::new(0) };
    let plain = !quiet && bar.is_hidden();
    bar.set_style(ProgressStyle::with_template(
        "{elapsed_precise} [{bar:40}] {percent}% of all steps (eta {eta}) {msg}",
    )?);
    let runs = std::sync::atomic::AtomicUsize::new(0);
    let done = std::sync::atomic::AtomicUsize::new(0);
    let report = |e: SweepEvent| match e {
        SweepEvent::Planned { runs: n, finished, total_steps, done_steps } => {
            runs.store(n, std::sync::atomic::Ordering::Relaxed);
            done.store(finished, std::sync::atomic::Ordering::Relaxed);
            bar.set_length(total_steps);
            bar.set_position(done_steps);
            bar.reset_eta();
            bar.set_message(format!("{finished}/{n} runs done"));
            if finished > 0 {
                bar.println(format!("{finished} of {n} runs already finished; continuing the rest"));
            }
        }
        SweepEvent::Steps(k) => bar.inc(k),
        SweepEvent::Finished(p, r) => {
            let d = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
            let n = runs.load(std::sync::atomic::Ordering::Relaxed);
            bar.set_message(format!("{d}/{n} runs done"));
            if plain {
                println!(
                    "point {p} replica {r} finished: {d} of {n} runs done, {} elapsed, eta {}",
                    FormattedDuration(bar.elapsed()),
                    FormattedDuration(bar.eta())
                );
            }
        }
        SweepEvent::Failed(p, r, msg) => bar.println(format!("point {p} replica {r} failed: {msg}")),
        SweepEvent::Restarted(p, r) => bar.println(format!("point {p} replica {r}: {RESTART_NOTE}")),
    };
    sweep::run(s, out, opts, &report)?;
    bar.finish();
    Ok(())
}
