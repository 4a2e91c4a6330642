//! A whole run: equilibration and production (the crosslink kinetics running throughout, on
//! the schedule of [`CrosslinkUpdater`]), output files, checkpoints and resume, as one
//! configuration of the [`RunLoop`]; and the steady state and summary of a finished run.
//!
//! The output directory holds `config.toml`, `version.json`, `timeseries.csv`, `events.csv`,
//! `trajectory.gsd`, `checkpoint.json` and, once finished, `summary.json`. A checkpoint records
//! the exact state (every f64 round-trips) and the length of every output file at that moment;
//! `resume` cuts the files back to those lengths and continues, so a killed and resumed run
//! writes the same bytes as one that was never killed. Before each checkpoint the engine
//! re-sorts and rebuilds its neighbour list, which makes its future depend on the saved state
//! alone.
//!
//! A finished run ends with a checkpoint of its last step, so a longer production continues it
//! ([`extend`]; `biofilm run --resume DIR --production T`, or a sweep whose `run.production`
//! grew). When the old end is a multiple of `run.checkpoint_every` (a step at which the longer
//! run checkpoints too), the continued run writes the bytes the longer run writes.

use crate::biofilm::{Biofilm, Observables};
use crate::builder::{self, BuildReport};
use crate::config::Config;
use crate::dynamics::{Decomposition, Dynamics};
use crate::files::{events, timeseries, write_atomic, write_version};
use crate::kinetics::{Channel, EventKind};
use crate::operations::{CrosslinkUpdater, EventsWriter, ProgressReporter, TimeseriesWriter, TrajectoryWriter};
use crate::run_loop::{Checkpoint, RunLoop, RunState, StepBudget, Trigger};
use anyhow::{Context, Result, bail};
use biofilm_analysis::lifetimes::{self, LifetimeSummary};
use biofilm_analysis::stats::{
    EQUILIBRATION_CANDIDATES, Estimate, detect_equilibration, estimate_from, half_change, mean_stderr,
};
use serde::Serialize;
use std::collections::BTreeMap;
use std::fs;
use std::path::Path;

/// A plateau value: the mean over the steady-state window with its autocorrelation-corrected error.
#[derive(Clone, Debug, Serialize)]
pub struct Plateau {
    /// Mean.
    pub mean: f64,
    /// Standard error, √(σ² g / n) (see [`biofilm_analysis::stats::estimate_from`]).
    pub stderr: f64,
    /// Statistical inefficiency g (samples per independent sample).
    pub g: f64,
    /// Effective number of independent samples in the window.
    pub n_eff: f64,
}

impl From<Estimate> for Plateau {
    fn from(e: Estimate) -> Self {
        Self { mean: e.mean, stderr: e.stderr, g: e.g, n_eff: e.n_eff }
    }
}

/// The steady state of a run, found in its `timeseries.csv`.
#[derive(Clone, Debug, Serialize)]
pub struct SteadyState {
    /// Time from which the plateau values average (τ0).
    pub from_time: f64,
    /// How that time was found.
    pub window: String,
    /// Whether a steady state was reached (see `test`).
    pub reached: bool,
    /// How the steady state was judged, with the numbers.
    pub test: String,
    /// Polymer–polymer crosslinks.
    pub n_pp: Plateau,
    /// Polymer–bacterium crosslinks.
    pub n_pb: Plateau,
    /// Fraction x = N_pp / (N_pp + N_pb).
    pub x: Plateau,
    /// Fraction y = N_pb / (N_pp + N_pb).
    pub y: Plateau,
    /// Mean chain radius of gyration.
    pub rg: Plateau,
    /// Bacteria with at least one crosslink.
    pub anchored_bacteria: Plateau,
    /// Kinetic temperature.
    pub temperature: Plateau,
    /// N_pp's change over the whole production ([`half_change`]): this run's share of a sweep's
    /// [`drift_test`](biofilm_analysis::stats::drift_test) over its replicas.
    pub change_n_pp: f64,
    /// N_pb's change over the whole production, likewise.
    pub change_n_pb: f64,
}

/// Fewest effective samples in the window for a steady state to count as reached.
pub const MIN_EFFECTIVE_SAMPLES: f64 = 10.0;

/// Smallest share of production the window must cover for a steady state to count as reached: a
/// window squeezed into the last few samples means the series was still drifting.
pub const MIN_WINDOW_FRACTION: f64 = 0.25;

/// The steady state of the run in `out`: the window starts where automatic equilibration
/// detection (Chodera's maximum of the effective sample count) puts it for the slower of N_pp and
/// N_pb, within production; every plateau value is the mean over that window with an
/// autocorrelation-corrected error. It counts as reached when both N_pp and N_pb have at least
/// [`MIN_EFFECTIVE_SAMPLES`] effective samples in it, the means of its two halves agree within
/// three combined standard errors, and it covers at least [`MIN_WINDOW_FRACTION`] of production.
///
/// That verdict is a single run's and is conservative where the counts' correlation time is a
/// sizeable share of production: a pair of stationary AR(1) series with a correlation time of 25
/// samples passes it 49 % of the time at 500 samples and 77 % at 1500, while a linear drift of 4σ
/// over 500 samples still passes 22 % of the time (`docs/studies/paper-composition/
/// steady_calibration.py calibrate`). Whether a point of a sweep is steady is better asked of its
/// replicas together: `change_n_pp` and `change_n_pb` feed the sweep's
/// [`drift_test`](biofilm_analysis::stats::drift_test).
pub fn steady_state(out: &Path, equilibration: f64) -> Result<SteadyState> {
    let rows = timeseries::read(&out.join("timeseries.csv"))?;
    let production: Vec<&timeseries::Row> = rows.iter().filter(|r| r.time > equilibration + 1e-9).collect();
    if production.len() < 20 {
        bail!("only {} production samples: lengthen run.production or shorten run.thermo_every", production.len());
    }
    let column = |c: fn(&timeseries::Row) -> f64| production.iter().map(|r| c(r)).collect::<Vec<f64>>();
    let (pp, pb) = (column(|r| r.n_pp as f64), column(|r| r.n_pb as f64));
    let t0 = [&pp, &pb].map(|v| detect_equilibration(v, EQUILIBRATION_CANDIDATES).t0).into_iter().max().unwrap();
    let plateau = |v: &[f64]| Plateau::from(estimate_from(v, t0));
    let halves = |v: &[f64]| {
        let w = &v[t0..];
        let (a, b) = w.split_at(w.len() / 2);
        let ((ma, ea, _), (mb, eb, _)) = (mean_stderr(a), mean_stderr(b));
        ((ma - mb).abs() <= 3.0 * ea.hypot(eb), format!("{ma:.2} ± {ea:.2} vs {mb:.2} ± {eb:.2}"))
    };
    let ((pp_ok, pp_text), (pb_ok, pb_text)) = (halves(&pp), halves(&pb));
    let (n_pp, n_pb) = (plateau(&pp), plateau(&pb));
    let enough = n_pp.n_eff >= MIN_EFFECTIVE_SAMPLES && n_pb.n_eff >= MIN_EFFECTIVE_SAMPLES;
    let long = (production.len() - t0) as f64 >= MIN_WINDOW_FRACTION * production.len() as f64;
    let reached = pp_ok && pb_ok && enough && long;
    Ok(SteadyState {
        from_time: production[t0].time,
        window: format!(
            "t ≥ {:.1} τ0: {} of {} production samples, start detected on N_pp and N_pb",
            production[t0].time,
            production.len() - t0,
            production.len()
        ),
        reached,
        test: format!(
            "first vs second half of the window: N_pp {pp_text}, N_pb {pb_text} (agree within 3σ: {}); \
             effective samples N_pp {:.0}, N_pb {:.0} (at least {MIN_EFFECTIVE_SAMPLES}: {enough}); \
             window {:.0} % of production (at least {:.0} %: {long})",
            pp_ok && pb_ok,
            n_pp.n_eff,
            n_pb.n_eff,
            100.0 * (production.len() - t0) as f64 / production.len() as f64,
            100.0 * MIN_WINDOW_FRACTION
        ),
        n_pp,
        n_pb,
        x: plateau(&column(|r| r.x)),
        y: plateau(&column(|r| r.y)),
        rg: plateau(&column(|r| r.rg)),
        anchored_bacteria: plateau(&column(|r| r.anchored_bacteria as f64)),
        temperature: plateau(&column(|r| r.temperature)),
        change_n_pp: half_change(&pp),
        change_n_pb: half_change(&pb),
    })
}

/// What `summary.json` holds.
#[derive(Clone, Debug, Serialize)]
pub struct Summary {
    /// Program version.
    pub version: &'static str,
    /// Counts of the build.
    pub build: BuildReport,
    /// Steps run.
    pub steps: u64,
    /// Wall time over all sessions of the run (s).
    pub wall_s: f64,
    /// Share of the wall time spent in the crosslink kinetics.
    pub kinetics_fraction_of_wall: f64,
    /// Beads × steps / wall time.
    pub atom_steps_per_s: f64,
    /// The steady state and the plateau values.
    pub steady: SteadyState,
    /// Crosslinks created.
    pub events_created: usize,
    /// Crosslinks broken by the kinetics.
    pub events_broken: usize,
    /// Crosslinks broken for exceeding R_max.
    pub events_forced: usize,
    /// The events of the p–p channel.
    pub events_pp: ChannelEvents,
    /// The events of the p–b channel.
    pub events_pb: ChannelEvents,
    /// Crosslink lifetimes per channel (`pp`, `pb`), as `biofilm analyze` computes them: kept
    /// here so that a sweep's runs can be analysed without their `events.csv`.
    pub lifetimes: BTreeMap<String, RunLifetimes>,
}

/// The lifetimes of one channel over a run.
#[derive(Clone, Debug, Serialize)]
pub struct RunLifetimes {
    /// Counts and mean lifetimes (dynamics' clock).
    pub summary: LifetimeSummary,
    /// Crosslinks made and broken inside one window, not in the lifetimes.
    pub flickers: usize,
}

/// The events of one crosslink channel over a run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct ChannelEvents {
    /// Crosslinks created.
    pub created: usize,
    /// Crosslinks broken by the kinetics.
    pub broken: usize,
    /// Crosslinks broken for exceeding R_max (a break no creation balances: none form beyond
    /// r_max).
    pub forced: usize,
    /// Forced breaks among all breaks of the channel (NaN without breaks).
    pub forced_fraction: f64,
}

impl ChannelEvents {
    fn of(events: &[events::Row], channel: Channel) -> Self {
        let count = |kind: EventKind| events.iter().filter(|e| e.kind == kind && e.channel == channel).count();
        let (created, broken, forced) = (count(EventKind::Create), count(EventKind::Break), count(EventKind::Forced));
        Self { created, broken, forced, forced_fraction: forced as f64 / (broken + forced) as f64 }
    }
}

/// What a run tells its caller while it goes.
pub enum Report<'a> {
    /// Building: solvent beads placed so far and in all.
    Building(usize, usize),
    /// The system was built (or rebuilt for a resume): its counts.
    Built(&'a BuildReport),
    /// The run is cut over ranks: their number, the rank grid and this rank's ghosts.
    Ranks(usize, [usize; 3], usize),
    /// Steps done, steps in total, and the sample of this step if one was taken.
    Step(u64, u64, Option<&'a Observables>),
}

/// Progress callback.
pub type Progress<'a> = &'a mut dyn FnMut(Report);

/// Runs (or, with `resume`, continues) the run of `config` in `out`, in this process. `stop_after`
/// ends the session after that many steps in total without writing a summary, as a kill would.
///
/// The run is the [`RunLoop`] with, in this order, the crosslink updater, the events, trajectory
/// and time-series writers and the progress reporter, and a checkpoint every
/// `run.checkpoint_every` before the last step.
pub fn run(
    config: &Config,
    out: &Path,
    resume: bool,
    stop_after: Option<u64>,
    progress: Progress,
) -> Result<Option<Summary>> {
    run_on(Decomposition::Whole, config, out, resume, stop_after, progress)
}

/// [`run`] on `decomposition`. On ranks every rank calls it (collective): each builds the model,
/// reads the checkpoint of a resumed run (so `out` must be on a file system every rank sees, as
/// on a cluster) and runs its domain; rank 0 alone writes the files, from the frames, samples and
/// states gathered onto it, and returns the summary (the other ranks return `None`). The files
/// are those a run in one process writes, to round-off; a checkpoint written on any number of
/// ranks resumes on any other, or in one process.
pub fn run_on(
    decomposition: Decomposition,
    config: &Config,
    out: &Path,
    resume: bool,
    stop_after: Option<u64>,
    progress: Progress,
) -> Result<Option<Summary>> {
    let root = decomposition.is_root();
    let total = total_steps(config)?;
    let ckpt_every = config.steps("run.checkpoint_every", config.run.checkpoint_every)?.max(1);
    let [series, events, trajectory] = [out.join("timeseries.csv"), out.join("events.csv"), out.join("trajectory.gsd")];
    let ckpt_path = out.join("checkpoint.json");
    // What can be refused without the system is refused before it is built (at the paper's
    // size the build takes minutes): an output directory that holds a run, and a checkpoint
    // of another system than the configuration builds.
    let checkpoint = if resume {
        let ck = Checkpoint::read(&ckpt_path)?;
        let beads = builder::BeadCounts::of(config).total();
        if ck.state.beads() != beads {
            bail!(
                "{} holds {} beads, but the configuration builds {beads}: it no longer describes the run it would \
                 resume (its box, density, bacteria or chains changed); put back the run's config.toml, or start \
                 a new run with another --out",
                ckpt_path.display(),
                ck.state.beads()
            );
        }
        Some(ck)
    } else {
        if out.join("summary.json").exists() || ckpt_path.exists() {
            bail!("{} already holds a run; continue it with --resume or choose another --out", out.display());
        }
        None
    };
    let built = builder::build_reporting(config, &mut |placed, all| progress(Report::Building(placed, all)))?;
    let report = built.report.clone();
    progress(Report::Built(&report));
    if !resume && root {
        fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
        write_atomic(&out.join("config.toml"), &config.documented_toml())?;
    }
    let saved = |name: &str| checkpoint.as_ref().map(|ck| ck.operation(name));
    let state = match &checkpoint {
        Some(ck) => ck.restore(config, built, decomposition)?,
        None => RunState::new(Biofilm::new_on(config, built, decomposition)?),
    };
    if let Dynamics::Ranks(d) = &state.bio.sim {
        progress(Report::Ranks(d.grid().ranks(), d.grid().dims, d.ghosts()));
    }
    let report_step = ProgressReporter::new(|k, o: Option<&Observables>| progress(Report::Step(k, total, o)));
    // The kernels of this session (a resumed one times them again, on its own machine).
    if root {
        write_version(out, Some(&state.bio.sim))?;
    }
    // Only rank 0 (or the one process) has the files open.
    let [events, trajectory, series] = [&events, &trajectory, &series].map(|p| root.then_some(p.as_path()));
    let mut run = RunLoop::new(state)
        .with(CrosslinkUpdater::new(config)?)
        .with(EventsWriter::open(events, config, saved("events").as_ref())?)
        .with(TrajectoryWriter::open(trajectory, config, saved("trajectory").as_ref())?)
        .with(TimeseriesWriter::open(series, config, saved("timeseries").as_ref())?);
    if checkpoint.is_none() {
        run.begin()?;
    }
    let mut run = run
        .with(report_step)
        .checkpoint_to(ckpt_path, Trigger::periodic(ckpt_every).from(1).until(total.saturating_sub(1)));
    let last = stop_after.map_or(total, |s| s.min(total));
    run.run(last, &mut StepBudget::unlimited())?;
    if last == total {
        // The end's state, from which a longer production continues (`run --resume --production`).
        run.checkpoint()?;
    }
    let state = run.into_state();
    if last < total || !root {
        return Ok(None);
    }
    let summary = summarise(out, config, report, total, state.wall_s(), state.kinetics_wall_s)?;
    write_atomic(&out.join("summary.json"), &serde_json::to_string_pretty(&summary)?)?;
    Ok(Some(summary))
}

/// A SLURM batch script for the run of `config` in `out` as one job: on `tasks` MPI ranks (a
/// build with `--features mpi`; one task runs in one process) of `run.threads` threads each. A job
/// cut short (a time limit, a failure) continues from the last checkpoint when submitted again,
/// and one submitted after the run finished does nothing. The script reads `out/config.toml`,
/// which [`prepare_slurm_run`] writes; `grid` (PXxPYxPZ) is passed on as `--ranks-grid`.
pub fn slurm_script(config: &Config, out: &Path, exe: &str, tasks: usize, grid: Option<&str>) -> String {
    let dir = out.display();
    let grid = grid.map_or(String::new(), |g| format!(" --ranks-grid {g}"));
    let threads = config.run.threads.max(1);
    let launch = if tasks > 1 { format!("srun --mpi=pmix -n {tasks} ") } else { String::new() };
    format!(
        "#!/bin/bash\n\
         # biofilm run in {dir}: {tasks} MPI rank(s) × {threads} thread(s). Submit with `sbatch {dir}/run.slurm`,\n\
         # and again after a time limit or a failure: it continues from the last checkpoint (every\n\
         # run.checkpoint_every = {every} τ0). `--mpi=pmix` lets Open MPI (and MPICH) see srun's tasks;\n\
         # where MPI programs start with mpirun inside a job, write `mpirun -np {tasks}` for the srun.\n\
         #SBATCH --job-name=biofilm-run\n\
         #SBATCH --ntasks={tasks}\n\
         #SBATCH --cpus-per-task={threads}\n\
         #SBATCH --output={dir}/slurm-%j.out\n\
         set -euo pipefail\n\
         if [ -f {dir}/summary.json ]; then echo \"{dir}: the run has finished\"; exit 0; fi\n\
         if [ -f {dir}/checkpoint.json ]; then\n\
         \x20   {launch}{exe} run --resume {dir} --quiet{grid}\n\
         else\n\
         \x20   {launch}{exe} run {dir}/config.toml --out {dir} --quiet{grid}\n\
         fi\n",
        every = config.run.checkpoint_every,
    )
}

/// Writes `out/config.toml` (documented) and `out/run.slurm` ([`slurm_script`]) for the run of
/// `config`, refusing a directory that holds another configuration's run. Returns the script's
/// path.
pub fn prepare_slurm_run(
    config: &Config,
    out: &Path,
    exe: &str,
    tasks: usize,
    grid: Option<&str>,
) -> Result<std::path::PathBuf> {
    let path = out.join("config.toml");
    if let Ok(text) = fs::read_to_string(&path)
        && Config::from_stored_toml(&text).ok().as_ref() != Some(config)
    {
        bail!("{} holds the run of another configuration; choose another --out", out.display());
    }
    fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    write_atomic(&path, &config.documented_toml())?;
    let script = out.join("run.slurm");
    write_atomic(&script, &slurm_script(config, out, exe, tasks, grid))?;
    Ok(script)
}

/// Prepares the run in `out` (of `config`, as its `config.toml` holds it) to continue to a
/// production of `production` τ0: checks that it is no shorter than the run has reached, writes
/// the lengthened `config.toml` and removes the old `summary.json` (so that a run killed while
/// it continues does not look finished). Returns the lengthened configuration, to resume with.
pub fn extend(config: &Config, out: &Path, production: f64) -> Result<Config> {
    let ck = out.join("checkpoint.json");
    if !ck.exists() {
        bail!("{} has no checkpoint.json to continue from", out.display());
    }
    let mut longer = config.clone();
    longer.run.production = production;
    longer.validate().context("the lengthened run")?;
    let reached = Checkpoint::read(&ck)?.state.step();
    let end = total_steps(&longer)?;
    if end < reached {
        let into = (reached as f64 * config.run.dt - config.run.equilibration).max(0.0);
        bail!(
            "--production {production}: allowed: at least {into:.4} τ0 (the run's checkpoint is at step {reached}, \
             {into:.4} τ0 into production)"
        );
    }
    write_atomic(&out.join("config.toml"), &longer.documented_toml())?;
    let summary = out.join("summary.json");
    if summary.exists() {
        fs::remove_file(&summary).with_context(|| format!("removing {}", summary.display()))?;
    }
    Ok(longer)
}

/// Steps of equilibration and production of `config`.
pub fn total_steps(config: &Config) -> Result<u64> {
    Ok(config.steps("run.equilibration", config.run.equilibration)?
        + config.steps("run.production", config.run.production)?)
}

/// Plateau values and the steady-state test from the files of a finished run.
fn summarise(
    out: &Path,
    config: &Config,
    build: BuildReport,
    steps: u64,
    wall: f64,
    kinetics_wall: f64,
) -> Result<Summary> {
    let steady = steady_state(out, config.run.equilibration)?;
    let events = events::read(&out.join("events.csv"))?;
    let last = timeseries::read(&out.join("timeseries.csv"))?.last().map_or(0.0, |r| r.time);
    let lifetimes = crate::analyze::run_lifetimes(&events, config, last)?
        .into_iter()
        .map(|(ch, set)| (ch, RunLifetimes { summary: lifetimes::summarize(&set.lifetimes), flickers: set.flickers }))
        .collect();
    let count = |kind: EventKind| events.iter().filter(|e| e.kind == kind).count();
    Ok(Summary {
        version: env!("CARGO_PKG_VERSION"),
        atom_steps_per_s: build.n_beads as f64 * steps as f64 / wall,
        build,
        steps,
        wall_s: wall,
        kinetics_fraction_of_wall: kinetics_wall / wall,
        steady,
        events_created: count(EventKind::Create),
        events_broken: count(EventKind::Break),
        events_forced: count(EventKind::Forced),
        events_pp: ChannelEvents::of(&events, Channel::PolymerPolymer),
        events_pb: ChannelEvents::of(&events, Channel::PolymerBacterium),
        lifetimes,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Writes a time series whose N_pp and N_pb follow `f(k)` rounded down (plus ±1 alternating
    /// noise).
    fn series(name: &str, f: impl Fn(usize) -> f64) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("biofilm-steady-{name}-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        let mut text = format!("{}\n", timeseries::HEADER);
        for k in 0..400 {
            let v = f(k).floor() + if k % 2 == 0 { 1.0 } else { -1.0 };
            text += &format!("{k},{},1.0,5.0,0,0,0,{v},{v},0.5,0.5,2.0,1\n", k as f64 + 1.0);
        }
        fs::write(dir.join("timeseries.csv"), text).unwrap();
        dir
    }

    #[test]
    fn a_late_plateau_is_not_a_steady_state() {
        let flat = series("flat", |_| 50.0);
        let s = steady_state(&flat, 0.0).unwrap();
        assert!(s.reached, "{}", s.test);
        assert!((s.n_pp.mean - 50.0).abs() < 0.1 && s.from_time < 20.0, "{} from {}", s.n_pp.mean, s.from_time);
        // A ramp that levels off in the last 10 % of production.
        let late = series("late", |k| if k < 360 { 10.0 + k as f64 / 4.0 } else { 100.0 });
        let s = steady_state(&late, 0.0).unwrap();
        assert!(!s.reached && s.from_time > 300.0, "{} from {}", s.test, s.from_time);
        for d in [flat, late] {
            fs::remove_dir_all(d).unwrap();
        }
    }
}
