//! Parameter sweeps: a base configuration, a grid over any of its keys and independent replicas
//! per grid point, run in parallel, resumable, and gathered into one results table.
//!
//! A sweep file is TOML:
//!
//! ```toml
//! [sweep]
//! preset = "default"        # or base = "base.toml" (relative to this file)
//! replicas = 3              # independent runs per point
//! seed = 1                  # master seed: run seeds derive from (seed, point, replica)
//! threads_per_run = 1       # run.threads of every run
//! [set]                     # keys set for every point
//! "run.production" = 200.0
//! [grid]                    # the axes; points are their Cartesian product, the last key fastest
//! "bacteria.sticky_fraction" = [0.0, 0.2, 0.5]
//! "crosslinks.k" = { start = 3.0, stop = 300.0, num = 3, log = true }
//! [[cases]]                 # optional: an outermost axis of hand-picked sets of keys
//! "crosslinks.tau_g" = 0.5  # (a one-at-a-time design); a `case` column numbers them
//! [[cases]]
//! "crosslinks.e_a" = 5.0
//! ```
//!
//! The sweep directory holds `sweep.toml` (the spec with its base folded in: the directory is
//! self-contained), `base.toml`, `version.json`, one run directory per point and replica under
//! `runs/` (see [`crate::runner`]), `results.csv` (one row per finished point and replica) and
//! `points.csv` (replica means per point). A run is finished when its `summary.json` exists
//! and counts the steps its configuration asks for; a rerun skips finished runs and resumes
//! interrupted ones from their checkpoints, and since runs are deterministic, a killed and rerun
//! sweep ends with the same results as an unbroken one. A sweep may be lengthened: rerun with
//! `run.production` raised (and nothing else changed), and every run continues from where it
//! ended (see [`crate::runner`]) rather than starting again.

use crate::config::Config;
use crate::dynamics::Decomposition;
use crate::files::rheology;
use crate::files::sweep_tables::{Model, PointMeans, Points, QUANTITIES, Results, RunResult};
use crate::files::{write_atomic, write_version};
use crate::rheo::Protocol;
use crate::rng_streams;
use crate::runner::{self, Report, total_steps};
use anyhow::{Context, Result, anyhow, bail};
use biofilm_analysis::stats::{combine_replicas, drift_test};
use biofilm_analysis::table::Table;
use serde::{Deserialize, Serialize};
use std::fs;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

/// The `[sweep]` section.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SweepSection {
    /// Base configuration file, relative to the sweep file (instead of `preset`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub base: Option<String>,
    /// Preset used as the base (`default` when neither this nor `base` is given).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub preset: Option<String>,
    /// Independent replicas per grid point.
    pub replicas: usize,
    /// Master seed; each run's `run.seed` derives from (seed, point, replica).
    pub seed: u64,
    /// `run.threads` of every run.
    pub threads_per_run: usize,
}

impl Default for SweepSection {
    fn default() -> Self {
        Self { base: None, preset: None, replicas: 1, seed: 1, threads_per_run: 1 }
    }
}

/// A sweep file as written.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SweepFile {
    /// Replicas, seeds, base.
    pub sweep: SweepSection,
    /// Keys set for every point.
    pub set: toml::Table,
    /// The axes of the grid: dotted key → list of values or `{ start, stop, num, log }`.
    pub grid: toml::Table,
    /// Hand-picked sets of keys, an axis outside the grid's (empty: no such axis).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub cases: Vec<toml::Table>,
    /// A rheology protocol (the fields of [`crate::rheo::Protocol`]): each run is then a
    /// `biofilm rheo` measurement instead of a `biofilm run`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rheo: Option<Protocol>,
}

/// The built-in sweeps (`biofilm sweep --preset NAME`): the paper's scans on the `study` preset.
pub const BUILTIN: [(&str, &str); 2] =
    [("sticky", include_str!("../studies/sticky.toml")), ("energies", include_str!("../studies/energies.toml"))];

/// The text of built-in sweep `name`, or an error listing the names.
pub fn builtin(name: &str) -> Result<&'static str> {
    BUILTIN
        .iter()
        .find(|b| b.0 == name)
        .map(|b| b.1)
        .ok_or_else(|| anyhow!("--preset {name}: allowed: {}", BUILTIN.map(|b| b.0).join(", ")))
}

/// The most grid points a sweep may have (cases × axis values). A larger grid is an error, not
/// an attempt to build its list of values and configurations in memory.
pub const MAX_POINTS: usize = 100_000;

/// One axis of the grid.
#[derive(Clone, Debug, PartialEq)]
pub struct Axis {
    /// Dotted configuration key.
    pub key: String,
    /// Values along the axis.
    pub values: Vec<toml::Value>,
}

/// A resolved sweep: the base configuration, the axes and the replicas.
#[derive(Clone, Debug)]
pub struct Sweep {
    /// Base configuration (with `[set]` applied).
    pub base: Config,
    /// Hand-picked sets of keys: the outermost axis when not empty.
    pub cases: Vec<toml::Table>,
    /// Grid axes in point order (the last fastest).
    pub axes: Vec<Axis>,
    /// Replicas per point.
    pub replicas: usize,
    /// Master seed.
    pub seed: u64,
    /// `run.threads` of each run.
    pub threads_per_run: usize,
    /// The rheology protocol of every run, when this is a rheology sweep.
    pub rheo: Option<Protocol>,
}

/// One run of the sweep: a grid point and a replica.
#[derive(Clone, Debug)]
pub struct Job {
    /// Grid point index.
    pub point: usize,
    /// Replica index within the point.
    pub replica: usize,
    /// The run's seed.
    pub seed: u64,
    /// The run's full configuration.
    pub config: Config,
    /// Its run directory.
    pub dir: PathBuf,
}

fn axis_values(key: &str, spec: &toml::Value) -> Result<Vec<toml::Value>> {
    let values = match spec {
        toml::Value::Array(a) => a.clone(),
        toml::Value::Table(t) => {
            let num = |name: &str| {
                t.get(name).and_then(|v| v.as_float().or(v.as_integer().map(|i| i as f64))).ok_or_else(|| {
                    anyhow!("grid.\"{key}\": a range needs a number `{name}` (keys start, stop, num, optional log)")
                })
            };
            for k in t.keys() {
                if !["start", "stop", "num", "log"].contains(&k.as_str()) {
                    bail!("grid.\"{key}\": unknown range key `{k}`; allowed: start, stop, num, log");
                }
            }
            let (start, stop, n) = (num("start")?, num("stop")?, num("num")?);
            let log = t.get("log").and_then(|v| v.as_bool()).unwrap_or(false);
            if !(1.0..=MAX_POINTS as f64).contains(&n) || n.fract() != 0.0 {
                bail!("grid.\"{key}\".num = {n}: allowed: a whole number from 1 to {MAX_POINTS}");
            }
            if log && !(start > 0.0 && stop > 0.0) {
                bail!("grid.\"{key}\": a log range needs start and stop > 0, got {start} and {stop}");
            }
            let n = n as usize;
            (0..n)
                .map(|i| {
                    let f = if n == 1 { 0.0 } else { i as f64 / (n - 1) as f64 };
                    let v = if log {
                        (start.ln() + f * (stop.ln() - start.ln())).exp()
                    } else {
                        start + f * (stop - start)
                    };
                    // Round away the last-bit noise of the interpolation (0.30000000000000004).
                    toml::Value::Float(format!("{v:.12}").parse().unwrap())
                })
                .collect()
        }
        other => bail!("grid.\"{key}\" = {other}: allowed: a list of values or {{ start, stop, num, log }}"),
    };
    if values.is_empty() {
        bail!("grid.\"{key}\" has no values");
    }
    Ok(values)
}

impl Sweep {
    /// Parses a sweep file; `dir` is where a relative `sweep.base` is looked up.
    pub fn from_toml(text: &str, dir: &Path) -> Result<Self> {
        let file: SweepFile = toml::from_str(text).map_err(|e| anyhow!("{e}"))?;
        let s = &file.sweep;
        if s.replicas == 0 {
            bail!("sweep.replicas = 0: allowed: at least 1");
        }
        if s.threads_per_run == 0 {
            bail!("sweep.threads_per_run = 0: allowed: at least 1");
        }
        let mut base = match (&s.base, &s.preset) {
            (Some(_), Some(_)) => bail!("sweep.base and sweep.preset both given: allowed: one of them"),
            (Some(path), None) => {
                let p = dir.join(path);
                let text = fs::read_to_string(&p).with_context(|| format!("reading sweep.base {}", p.display()))?;
                Config::from_toml(&text).with_context(|| format!("in {}", p.display()))?
            }
            (None, preset) => Config::preset(preset.as_deref().unwrap_or("default"))?,
        };
        base = base.with_overrides(file.set.iter().map(|(k, v)| (k.as_str(), v))).context("in [set]")?;
        let mut axes = Vec::new();
        for (key, spec) in &file.grid {
            if key == "run.seed" || key == "run.threads" {
                bail!("grid.\"{key}\": seeds and threads are set by the sweep (sweep.seed, sweep.threads_per_run)");
            }
            axes.push(Axis { key: key.clone(), values: axis_values(key, spec)? });
        }
        for (i, case) in file.cases.iter().enumerate() {
            if case.is_empty() {
                bail!("cases[{i}] sets no key");
            }
        }
        let sizes = std::iter::once(file.cases.len().max(1)).chain(axes.iter().map(|a| a.values.len()));
        if sizes.clone().try_fold(1usize, |n, k| n.checked_mul(k).filter(|&n| n <= MAX_POINTS)).is_none() {
            let sizes: Vec<String> = sizes.map(|k| k.to_string()).collect();
            bail!(
                "the sweep has {} grid points (cases × axis values): allowed: at most {MAX_POINTS}",
                sizes.join(" × ")
            );
        }
        if let Some(p) = &file.rheo {
            p.validate().context("in [rheo]")?;
        }
        let sweep = Self {
            base,
            rheo: file.rheo,
            cases: file.cases,
            axes,
            replicas: s.replicas,
            seed: s.seed,
            threads_per_run: s.threads_per_run,
        };
        for p in 0..sweep.n_points() {
            sweep.point_config(p).with_context(|| format!("grid point {p}"))?;
        }
        Ok(sweep)
    }

    /// Reads a sweep file.
    pub fn from_file(path: &Path) -> Result<Self> {
        let text = fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        Self::from_toml(&text, path.parent().unwrap_or(Path::new(".")))
            .with_context(|| format!("in sweep file {}", path.display()))
    }

    /// Number of grid points.
    pub fn n_points(&self) -> usize {
        self.cases.len().max(1) * self.axes.iter().map(|a| a.values.len()).product::<usize>()
    }

    /// The case of point `p` (none without cases) and its grid-axis values (the last fastest).
    pub fn point_values(&self, mut p: usize) -> (Option<usize>, Vec<&toml::Value>) {
        let mut out = Vec::with_capacity(self.axes.len());
        for axis in self.axes.iter().rev() {
            out.push(&axis.values[p % axis.values.len()]);
            p /= axis.values.len();
        }
        out.reverse();
        ((!self.cases.is_empty()).then_some(p), out)
    }

    /// The configuration of point `p` (seed not yet set).
    pub fn point_config(&self, p: usize) -> Result<Config> {
        let (case, values) = self.point_values(p);
        // The case's keys (with the case), then the grid's values, set together and validated
        // once.
        let case_keys = case.into_iter().flat_map(|i| self.cases[i].iter().map(move |(k, v)| (Some(i), k.as_str(), v)));
        let grid_keys = self.axes.iter().zip(values).map(|(axis, value)| (None, axis.key.as_str(), value));
        let keys: Vec<(Option<usize>, &str, &toml::Value)> = case_keys.chain(grid_keys).collect();
        let what = || {
            let named = keys.iter().map(|(case, k, v)| match case {
                Some(i) => format!("cases[{i}] \"{k}\" = {v}"),
                None => format!("grid.\"{k}\" = {v}"),
            });
            format!("point {p}: {}", named.collect::<Vec<_>>().join(", "))
        };
        let mut c = self.base.with_overrides(keys.iter().map(|&(_, k, v)| (k, v))).with_context(what)?;
        c.run.threads = self.threads_per_run;
        Ok(c)
    }

    /// Every run of the sweep (or of one point), with its directory under `out`.
    pub fn jobs(&self, out: &Path, only_point: Option<usize>) -> Result<Vec<Job>> {
        if let Some(p) = only_point
            && p >= self.n_points()
        {
            bail!("--point {p}: allowed: 0 to {} (the sweep has {} points)", self.n_points() - 1, self.n_points());
        }
        let mut jobs = Vec::new();
        for point in (0..self.n_points()).filter(|p| only_point.is_none_or(|q| q == *p)) {
            let config = self.point_config(point)?;
            for replica in 0..self.replicas {
                let seed = rng_streams::sweep_replica(self.seed, point, replica);
                let mut config = config.clone();
                config.run.seed = seed;
                let dir = out.join("runs").join(format!("p{point:04}-r{replica:02}"));
                jobs.push(Job { point, replica, seed, config, dir });
            }
        }
        Ok(jobs)
    }

    /// The self-contained sweep file written into the sweep directory (base in `base.toml`).
    pub fn resolved_toml(&self) -> String {
        let mut grid = toml::Table::new();
        for a in &self.axes {
            grid.insert(a.key.clone(), toml::Value::Array(a.values.clone()));
        }
        let file = SweepFile {
            sweep: SweepSection {
                base: Some("base.toml".into()),
                preset: None,
                replicas: self.replicas,
                seed: self.seed,
                threads_per_run: self.threads_per_run,
            },
            set: toml::Table::new(),
            grid,
            cases: self.cases.clone(),
            rheo: self.rheo.clone(),
        };
        format!(
            "# biofilm sweep, resolved: the base configuration is base.toml; {} points × {} replicas.\n{}",
            self.n_points(),
            self.replicas,
            toml::to_string(&file).expect("a sweep file serialises")
        )
    }
}

/// What a sweep tells its caller while it runs.
#[derive(Clone, Debug)]
pub enum SweepEvent {
    /// The work ahead: runs selected, runs already finished, steps in all selected runs, steps
    /// already done by the finished ones.
    Planned {
        /// Runs selected.
        runs: usize,
        /// Of which already finished.
        finished: usize,
        /// Steps of all selected runs.
        total_steps: u64,
        /// Steps of the finished ones.
        done_steps: u64,
    },
    /// A run advanced by this many steps.
    Steps(u64),
    /// A run finished (point, replica).
    Finished(usize, usize),
    /// A run failed (point, replica, error).
    Failed(usize, usize, String),
    /// A finished run of a lengthened sweep had no checkpoint to continue from and starts
    /// again from step 0 (point, replica).
    Restarted(usize, usize),
}

/// How to run a sweep.
#[derive(Clone, Debug, Default)]
pub struct RunOptions {
    /// Only this grid point (a SLURM array task); the tables are not rewritten.
    pub only_point: Option<usize>,
    /// Only these grid points (a part of the sweep); the tables are rewritten from the runs
    /// that have finished.
    pub subset: Option<Vec<usize>>,
    /// Runs at once (0: cores / threads per run).
    pub jobs: usize,
    /// Stop every run after this many steps, as a kill would (testing).
    pub stop_after: Option<u64>,
    /// Start even if the runs side by side need more memory than the machine has available
    /// (see [`crate::memory`]).
    pub skip_memory_check: bool,
}

impl Sweep {
    /// Whether `job` has finished: its `summary.json` exists and (but for a rheology run) counts
    /// the steps its configuration asks for, so a run of a lengthened sweep is not.
    pub fn is_finished(&self, job: &Job) -> bool {
        self.finished_summary(job).is_some()
    }

    /// The `summary.json` of `job` if it has finished (see [`Self::is_finished`]).
    fn finished_summary(&self, job: &Job) -> Option<serde_json::Value> {
        let text = fs::read_to_string(job.dir.join("summary.json")).ok()?;
        let summary: serde_json::Value = serde_json::from_str(&text).ok()?;
        let done = self.rheo.is_some()
            || summary["steps"].as_u64().is_some_and(|steps| Some(steps) == total_steps(&job.config).ok());
        done.then_some(summary)
    }
}

/// Whether `new` is `old` with a production at least as long (all a rerun may change).
fn lengthens(old: &Config, new: &Config) -> bool {
    let mut same = old.clone();
    same.run.production = new.run.production;
    same == *new && new.run.production >= old.run.production
}

/// Writes the sweep directory's spec files, or checks that `out` holds this same sweep. A run
/// of a lengthened sweep that finished but kept no `checkpoint.json` to continue from (a sweep
/// directory committed with its tables alone) cannot continue: its directory is removed so that
/// it starts again from step 0 with its seed. Returns those runs, as (point, replica).
pub fn prepare(sweep: &Sweep, out: &Path) -> Result<Vec<(usize, usize)>> {
    let (spec, base) = (sweep.resolved_toml(), sweep.base.documented_toml());
    let spec_path = out.join("sweep.toml");
    if spec_path.exists() {
        let old_spec = fs::read_to_string(&spec_path)?;
        // The base is compared as parameters, not text: a newer version documents new keys
        // (at defaults that leave the physics as it was) and may word its comments otherwise.
        // A longer production is allowed: the runs continue.
        // Keys its version did not write take the values it ran with (`Config::from_stored_toml`),
        // so a default changed since then shows as a difference instead of slipping into the
        // runs still to come.
        let stored = fs::read_to_string(out.join("base.toml")).ok().and_then(|t| Config::from_stored_toml(&t).ok());
        let Some(old_base) = stored.as_ref().filter(|b| old_spec == spec && lengthens(b, &sweep.base)) else {
            // Name what differs in the base, production aside (a longer one is allowed).
            let changed = stored
                .map(|old| {
                    let mut here = sweep.base.clone();
                    here.run.production = old.run.production;
                    here.differences(&old)
                })
                .filter(|keys| !keys.is_empty())
                .map_or(String::new(), |keys| format!("; in the base, here against there: {}", keys.join(", ")));
            bail!(
                "{} holds a different sweep (its sweep.toml or base.toml differ from this one{changed}; a rerun may \
                 only lengthen run.production, and a key the base leaves out takes today's default); choose another \
                 --out, set the keys in the base as the sweep ran them, or rerun with DIR's own sweep.toml",
                out.display()
            );
        };
        if old_base.run.production != sweep.base.run.production {
            write_atomic(&out.join("base.toml"), &base)?;
        }
        let mut restarted = Vec::new();
        for job in sweep.jobs(out, None)? {
            if job.dir.join("summary.json").exists()
                && !job.dir.join("checkpoint.json").exists()
                && !sweep.is_finished(&job)
            {
                fs::remove_dir_all(&job.dir).with_context(|| format!("removing {}", job.dir.display()))?;
                restarted.push((job.point, job.replica));
            }
        }
        return Ok(restarted);
    }
    fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    write_atomic(&out.join("base.toml"), &base)?;
    write_version(out, None)?;
    write_atomic(&spec_path, &spec)?;
    Ok(Vec::new())
}

/// Runs the sweep's unfinished runs (`opts.jobs` at a time), then, unless only one point was
/// asked for, rewrites the results tables. Failed runs are reported and leave no summary, so a
/// rerun retries them.
pub fn run(sweep: &Sweep, out: &Path, opts: &RunOptions, report: &(dyn Fn(SweepEvent) + Sync)) -> Result<()> {
    for (point, replica) in prepare(sweep, out)? {
        report(SweepEvent::Restarted(point, replica));
    }
    let mut jobs = sweep.jobs(out, opts.only_point)?;
    if let Some(subset) = &opts.subset {
        jobs.retain(|j| subset.contains(&j.point));
    }
    let finished = |j: &Job| sweep.is_finished(j);
    let mut total = 0;
    let mut done = 0;
    for j in &jobs {
        // A rheology run counts as one step: its length depends on its protocol's frequencies.
        let n = if sweep.rheo.is_some() { 1 } else { total_steps(&j.config)? };
        total += n;
        if finished(j) {
            done += n;
        }
    }
    let pending: Vec<&Job> = jobs.iter().filter(|j| !finished(j)).collect();
    report(SweepEvent::Planned {
        runs: jobs.len(),
        finished: jobs.len() - pending.len(),
        total_steps: total,
        done_steps: done,
    });
    let workers = if opts.jobs > 0 {
        opts.jobs
    } else {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        (cores / sweep.threads_per_run).max(1)
    };
    let side_by_side = workers.min(pending.len());
    if !opts.skip_memory_check
        && let Some(largest) = pending.iter().max_by_key(|j| crate::memory::Footprint::of(&j.config).beads)
    {
        crate::memory::check(&largest.config, side_by_side)
            .with_context(|| format!("sweep point {} (its largest system)", largest.point))?;
    }
    let next = AtomicUsize::new(0);
    let failures = Mutex::new(Vec::new());
    std::thread::scope(|s| {
        for _ in 0..side_by_side {
            s.spawn(|| {
                while let Some(job) = pending.get(next.fetch_add(1, Ordering::Relaxed)) {
                    match run_job(job, sweep.rheo.as_ref(), opts.stop_after, report) {
                        Ok(true) => report(SweepEvent::Finished(job.point, job.replica)),
                        Ok(false) => {}
                        Err(e) => {
                            let msg = format!("{e:#}");
                            let _ = write_atomic(&job.dir.join("error.txt"), &msg);
                            report(SweepEvent::Failed(job.point, job.replica, msg.clone()));
                            failures
                                .lock()
                                .unwrap()
                                .push(format!("point {} replica {}: {msg}", job.point, job.replica));
                        }
                    }
                }
            });
        }
    });
    if opts.only_point.is_none() {
        collect(sweep, out)?;
    }
    let failures = failures.into_inner().unwrap();
    if !failures.is_empty() {
        bail!("{} run(s) failed (rerun the sweep to retry them):\n{}", failures.len(), failures.join("\n"));
    }
    Ok(())
}

/// Runs (or resumes) one job; true when it finished.
fn run_job(
    job: &Job,
    rheo: Option<&Protocol>,
    stop_after: Option<u64>,
    report: &(dyn Fn(SweepEvent) + Sync),
) -> Result<bool> {
    if let Some(p) = rheo {
        let _ = fs::remove_file(job.dir.join("error.txt"));
        let finished = crate::rheo::run(&job.config, p, &job.dir, stop_after)?.is_some();
        if finished {
            report(SweepEvent::Steps(1));
        }
        return Ok(finished);
    }
    let _ = fs::remove_file(job.dir.join("error.txt"));
    let mut last = None;
    let mut progress = |r: Report| {
        if let Report::Step(k, _, _) = r {
            report(SweepEvent::Steps(k - last.unwrap_or(0)));
            last = Some(k);
        }
    };
    Ok(continue_job(job, Decomposition::Whole, stop_after, &mut progress)?.is_some())
}

/// Starts `job`, or continues it from its checkpoint: an interrupted run, or a finished one of
/// a lengthened sweep, which goes on from its end (rank 0 rewrites its directory for that).
fn continue_job(
    job: &Job,
    decomposition: Decomposition,
    stop_after: Option<u64>,
    progress: runner::Progress,
) -> Result<Option<runner::Summary>> {
    let resume = job.dir.join("checkpoint.json").exists();
    if decomposition.is_root() && job.dir.join("summary.json").exists() {
        runner::extend(&job.config, &job.dir, job.config.run.production)?;
    }
    runner::run_on(decomposition, &job.config, &job.dir, resume, stop_after, progress)
}

/// The columns that name a point: `case` (with cases), then the grid keys.
fn axis_header(sweep: &Sweep) -> Vec<String> {
    let case = (!sweep.cases.is_empty()).then(|| "case".to_string());
    case.into_iter().chain(sweep.axes.iter().map(|a| a.key.clone())).collect()
}

fn axis_columns(sweep: &Sweep, point: usize) -> Vec<String> {
    let (case, values) = sweep.point_values(point);
    case.map(|c| c.to_string()).into_iter().chain(values.into_iter().map(value_text)).collect()
}

fn value_text(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// Rewrites `results.csv` (one row per finished run) and `points.csv` (per point: the mean over
/// its finished replicas with the error of [`replica_mean`], and the drift test of N_pp and N_pb
/// over the replicas' changes); see [`crate::files::sweep_tables`].
/// The plateau values are recomputed from each run's time series by [`runner::steady_state`], so
/// every run of a sweep is judged by the same estimator. Returns the number of finished runs.
pub fn collect(sweep: &Sweep, out: &Path) -> Result<usize> {
    if sweep.rheo.is_some() {
        return collect_rheo(sweep, out);
    }
    let mut results = Results { axes: axis_header(sweep), rows: Vec::new() };
    let mut points = Points { axes: axis_header(sweep), rows: Vec::new() };
    let mut finished = 0;
    for point in 0..sweep.n_points() {
        let jobs = sweep.jobs(out, Some(point))?;
        let mut values: Vec<Vec<(f64, f64)>> = vec![Vec::new(); QUANTITIES.len()];
        let mut steady = 0;
        let mut changes: [Vec<f64>; 2] = [Vec::new(), Vec::new()];
        let axes = axis_columns(sweep, point);
        let model = Model::of(&jobs[0].config);
        for (job, s) in jobs.iter().filter_map(|j| Some((j, sweep.finished_summary(j)?))) {
            finished += 1;
            let st = runner::steady_state(&job.dir, job.config.run.equilibration)?;
            steady += usize::from(st.reached);
            changes[0].push(st.change_n_pp);
            changes[1].push(st.change_n_pb);
            let plateaus = [&st.n_pp, &st.n_pb, &st.x, &st.y, &st.rg, &st.anchored_bacteria, &st.temperature]
                .map(|p| (p.mean, p.stderr));
            for (k, p) in plateaus.iter().enumerate() {
                values[k].push(*p);
            }
            let count = |key: &str| s[key].as_u64().unwrap_or(0);
            results.rows.push(RunResult {
                point: job.point,
                replica: job.replica,
                seed: job.seed,
                axes: axes.clone(),
                model,
                steady_state: st.reached,
                t_steady: st.from_time,
                changes: [st.change_n_pp, st.change_n_pb],
                plateaus,
                events_created: count("events_created"),
                events_broken: count("events_broken"),
                events_forced: count("events_forced"),
                wall_s: s["wall_s"].as_f64().unwrap_or(f64::NAN),
            });
        }
        if values[0].is_empty() {
            continue;
        }
        let mut means = [(0.0, 0.0); QUANTITIES.len()];
        for (m, v) in means.iter_mut().zip(&values) {
            *m = replica_mean(v);
        }
        let drift = changes.each_ref().map(|c| drift_test(c));
        points.rows.push(PointMeans {
            point,
            axes,
            model,
            replicas: values[0].len(),
            steady_replicas: steady,
            means,
            drift,
        });
    }
    write_atomic(&out.join("results.csv"), &results.to_csv())?;
    write_atomic(&out.join("points.csv"), &points.to_csv())?;
    Ok(finished)
}

/// One finished run's rheology table: its seed, its replica, the table.
type RunTable = (u64, usize, Table);

/// The tables of a rheology sweep: `results.csv` has one row per run and measured point (ω, γ0
/// or γ̇) with the run's table (one of [`rheology::TABLES`]) after the point's columns;
/// `points.csv` averages the replicas row by row (a column `q` with a `q_err` partner gets the
/// error of [`replica_mean`], others their mean). Returns the number of finished runs.
fn collect_rheo(sweep: &Sweep, out: &Path) -> Result<usize> {
    let lead_header: Vec<String> = axis_header(sweep).into_iter().chain(Model::COLUMNS.map(String::from)).collect();
    // The runs' tables, by point; every run's has the columns of the first.
    let mut header: Option<Vec<String>> = None;
    let mut by_point: Vec<(usize, Vec<String>, Vec<RunTable>)> = Vec::new();
    let mut finished = 0;
    for point in 0..sweep.n_points() {
        let jobs = sweep.jobs(out, Some(point))?;
        let lead: Vec<String> =
            axis_columns(sweep, point).into_iter().chain(Model::of(&jobs[0].config).cells()).collect();
        let mut tables = Vec::new();
        for job in jobs.iter().filter(|j| sweep.is_finished(j)) {
            let path = rheology::TABLES
                .iter()
                .map(|f| job.dir.join(f))
                .find(|p| p.exists())
                .ok_or_else(|| anyhow!("{} has no rheology table", job.dir.display()))?;
            let table = Table::read(&path)?;
            match &header {
                None => header = Some(table.header.clone()),
                Some(h) if *h != table.header => {
                    bail!("{}: columns differ from the sweep's other rheology tables", path.display())
                }
                Some(_) => {}
            }
            finished += 1;
            tables.push((job.seed, job.replica, table));
        }
        by_point.push((point, lead, tables));
    }
    let names = header.unwrap_or_default();
    let mut results = Table::new("results.csv", {
        let mut h: Vec<String> = ["point", "replica", "seed"].map(String::from).to_vec();
        h.extend(lead_header.iter().cloned());
        h.extend(names.iter().cloned());
        h
    });
    let kept: Vec<(usize, Option<usize>)> = (0..names.len())
        .filter(|&c| !names[c].ends_with("_err"))
        .map(|c| (c, names.iter().position(|n| *n == format!("{}_err", names[c]))))
        .collect();
    let mut points = Table::new("points.csv", {
        let mut h = vec!["point".to_string()];
        h.extend(lead_header.iter().cloned());
        h.push("replicas".into());
        for &(c, e) in &kept {
            h.push(names[c].clone());
            h.extend(e.map(|e| names[e].clone()));
        }
        h
    });
    for (point, lead, tables) in &by_point {
        for (seed, replica, table) in tables {
            for row in &table.rows {
                let mut cells = vec![point.to_string(), replica.to_string(), seed.to_string()];
                cells.extend(lead.iter().cloned());
                cells.extend(row.cells().map(String::from));
                results.push(&cells);
            }
        }
        let Some((_, _, first)) = tables.first() else { continue };
        let number = |t: &Table, r: usize, c: usize| -> Result<Option<f64>> {
            t.rows.get(r).map(|row| t.value(row, c, "a number")).transpose().map_err(Into::into)
        };
        for r in 0..first.rows.len() {
            let mut cells = vec![point.to_string()];
            cells.extend(lead.iter().cloned());
            cells.push(tables.len().to_string());
            for &(c, e) in &kept {
                let mut vals = Vec::new();
                for (_, _, t) in tables {
                    vals.extend(number(t, r, c)?);
                }
                match e {
                    Some(e) => {
                        let mut errs = Vec::new();
                        for (_, _, t) in tables {
                            errs.extend(number(t, r, e)?);
                        }
                        let (m, err) = replica_mean(&vals.iter().copied().zip(errs).collect::<Vec<_>>());
                        cells.extend([m.to_string(), err.to_string()]);
                    }
                    None => cells.push((vals.iter().sum::<f64>() / vals.len() as f64).to_string()),
                }
            }
            points.push(&cells);
        }
    }
    write_atomic(&out.join("results.csv"), &results.to_csv())?;
    write_atomic(&out.join("points.csv"), &points.to_csv())?;
    Ok(finished)
}

/// Mean over replicas `(mean, stderr)` and its standard error: the larger of the error from the
/// replicas' scatter (s/√n, which with two to four replicas is itself uncertain by 35–70 % and can
/// come out near zero by chance) and the error the runs' own errors imply (√Σσ²/n). With one
/// replica, that run's own error.
pub fn replica_mean(v: &[(f64, f64)]) -> (f64, f64) {
    let (means, errs): (Vec<f64>, Vec<f64>) = v.iter().copied().unzip();
    let c = combine_replicas(&means, &errs);
    (c.mean, c.stderr.max(c.within_run_stderr))
}

/// A SLURM job-array script for the sweep in `out`: task K runs point K's replicas side by side,
/// each on `sweep.threads_per_run` threads, or, with `tasks_per_point` > 1, each cut over that
/// many MPI ranks (`srun -n` per replica; a build with `--features mpi`). Array tasks that are
/// cut short (a time limit, a failure) continue from their checkpoints when submitted again.
pub fn slurm_script(sweep: &Sweep, out: &Path, exe: &str, tasks_per_point: usize) -> String {
    let dir = out.display();
    let (points, reps, threads) = (sweep.n_points(), sweep.replicas, sweep.threads_per_run);
    let head = format!(
        "#!/bin/bash\n\
         # biofilm sweep: {points} points × {reps} replicas. Submit with `sbatch {dir}/sweep.slurm`\n\
         # (again, to continue what a time limit cut short); when every task has finished, gather the\n\
         # tables with `{exe} sweep --collect {dir}`.\n\
         #SBATCH --job-name=biofilm-sweep\n\
         #SBATCH --array=0-{last}\n\
         #SBATCH --output={dir}/slurm-%A_%a.out\n",
        last = points - 1,
    );
    if tasks_per_point <= 1 {
        return format!(
            "{head}#SBATCH --cpus-per-task={cpus}\n\
             set -euo pipefail\n\
             {exe} sweep {dir}/sweep.toml --out {dir} --point \"$SLURM_ARRAY_TASK_ID\" --jobs {reps} --quiet\n",
            cpus = reps * threads,
        );
    }
    format!(
        "{head}# Each replica runs on {tasks_per_point} MPI ranks of {threads} thread(s): {ntasks} tasks per array task.\n\
         # `--mpi=pmix` lets Open MPI (and MPICH) see srun's tasks; `--exact` (Slurm 21.08; before it,\n\
         # `--exclusive`) keeps the replicas' steps on their own cores. Where MPI programs start with\n\
         # mpirun inside a job, write `mpirun -np {tasks_per_point}` for the srun.\n\
         #SBATCH --ntasks={ntasks}\n\
         #SBATCH --cpus-per-task={threads}\n\
         set -uo pipefail\n\
         pids=()\n\
         for replica in $(seq 0 {last_rep}); do\n\
         \x20   srun --mpi=pmix --exact -n {tasks_per_point} -c {threads} {exe} sweep {dir}/sweep.toml --out {dir} \\\n\
         \x20       --point \"$SLURM_ARRAY_TASK_ID\" --replica \"$replica\" --quiet &\n\
         \x20   pids+=($!)\n\
         done\n\
         status=0\n\
         for pid in \"${{pids[@]}}\"; do wait \"$pid\" || status=1; done\n\
         exit $status\n",
        ntasks = reps * tasks_per_point,
        last_rep = reps - 1,
    )
}

/// Runs (or resumes) replica `replica` of point `point` of the sweep prepared in `out` on
/// `decomposition` (collective on ranks: every rank calls it; rank 0 writes). The directory
/// must already hold this sweep (`biofilm sweep --emit-slurm` prepares it), since ranks must not
/// race to write it. True when the run finished (or had finished before). `restarted` hears of
/// every run of a lengthened sweep that had finished without a checkpoint and is run again
/// from step 0 ([`prepare`]; on rank 0).
pub fn run_replica_on(
    sweep: &Sweep,
    out: &Path,
    point: usize,
    replica: usize,
    decomposition: Decomposition,
    restarted: &mut dyn FnMut(usize, usize),
) -> Result<bool> {
    if !out.join("sweep.toml").exists() {
        bail!(
            "{} holds no sweep: prepare it first (`biofilm sweep --emit-slurm`, or a run without --replica)",
            out.display()
        );
    }
    // Rank 0 checks the directory (and, for a lengthened sweep, rewrites base.toml): ranks must
    // not write the same file side by side, and an error there ends them all.
    if decomposition.is_root() {
        for (p, r) in prepare(sweep, out)? {
            restarted(p, r);
        }
    }
    if replica >= sweep.replicas {
        bail!("--replica {replica}: allowed: 0 to {} (the sweep has {} replicas)", sweep.replicas - 1, sweep.replicas);
    }
    let job = sweep.jobs(out, Some(point))?.swap_remove(replica);
    if sweep.is_finished(&job) {
        return Ok(true);
    }
    Ok(continue_job(&job, decomposition, None, &mut |_| {})?.is_some())
}

#[cfg(test)]
mod tests {
    use super::*;

    const SPEC: &str = r#"
        [sweep]
        replicas = 2
        seed = 7
        [set]
        "crosslinks.k" = 300
        [grid]
        "bacteria.sticky_fraction" = [0.0, 0.5]
        "crosslinks.e_pb" = { start = 1, stop = 6, num = 3 }
        "crosslinks.scheme" = ["paper", "ssa"]
    "#;

    #[test]
    fn grid_points_are_the_product_with_the_last_key_fastest() {
        let s = Sweep::from_toml(SPEC, Path::new(".")).unwrap();
        // toml tables keep keys sorted: bacteria.sticky_fraction, crosslinks.e_pb, crosslinks.scheme.
        assert_eq!(s.n_points(), 12);
        assert_eq!(s.axes[1].values, [1.0, 3.5, 6.0].map(toml::Value::Float));
        let c = s.point_config(7).unwrap(); // 7 = 1·6 + 0·2 + 1
        assert_eq!((c.bacteria.sticky_fraction, c.crosslinks.e_pb, c.crosslinks.k), (0.5, 1.0, 300.0));
        assert_eq!(c.crosslinks.scheme, crate::config::Scheme::Ssa);
        let jobs = s.jobs(Path::new("/tmp/x"), None).unwrap();
        assert_eq!(jobs.len(), 24);
        let mut seeds: Vec<u64> = jobs.iter().map(|j| j.seed).collect();
        seeds.sort();
        seeds.dedup();
        assert_eq!(seeds.len(), 24, "every run has its own seed");
        assert_eq!(jobs[15].config.run.seed, crate::rng_streams::sweep_replica(7, 7, 1));
        // The resolved file describes the same sweep.
        let again = Sweep::from_toml(&s.resolved_toml().replace("base.toml", "b.toml"), Path::new("/nonexistent"));
        assert!(again.unwrap_err().to_string().contains("b.toml"), "base is looked up next to the file");
    }

    #[test]
    fn cases_are_the_outermost_axis() {
        let text = "[grid]\n\"bacteria.sticky_fraction\" = [0.0, 0.7]\n\
                    [[cases]]\n\"crosslinks.tau_g\" = 0.4\n[[cases]]\n\"crosslinks.e_a\" = 5.0\n\"crosslinks.tau_g\" = 5.0\n";
        let s = Sweep::from_toml(text, Path::new(".")).unwrap();
        assert_eq!(s.n_points(), 4);
        let c = s.point_config(3).unwrap();
        assert_eq!((c.crosslinks.e_a, c.crosslinks.tau_g, c.bacteria.sticky_fraction), (5.0, 5.0, 0.7));
        let c = s.point_config(1).unwrap();
        assert_eq!((c.crosslinks.e_a, c.crosslinks.tau_g, c.bacteria.sticky_fraction), (4.0, 0.4, 0.7));
        assert_eq!(axis_columns(&s, 2), ["1", "0.0"]);
        let again = Sweep::from_toml(&s.resolved_toml().replace("base = \"base.toml\"\n", ""), Path::new(".")).unwrap();
        assert_eq!((&again.cases, again.n_points()), (&s.cases, 4));
    }

    #[test]
    fn builtin_sweeps_parse() {
        for (name, text) in BUILTIN {
            let s = Sweep::from_toml(text, Path::new(".")).unwrap_or_else(|e| panic!("{name}: {e:#}"));
            assert!(s.n_points() >= 10 && s.replicas >= 2, "{name}");
        }
        assert!(builtin("nope").unwrap_err().to_string().contains("sticky"));
    }

    #[test]
    fn bad_sweeps_name_the_problem() {
        let cases = [
            ("[grid]\n\"bacteria.stiky\" = [1.0]\n", "bacteria.stiky"),
            ("[grid]\n\"bacteria.sticky_fraction\" = [0.5, 1.5]\n", "bacteria.sticky_fraction"),
            ("[grid]\n\"run.seed\" = [1, 2]\n", "run.seed"),
            ("[grid]\n\"crosslinks.k\" = { start = 1, stop = 2 }\n", "num"),
            ("[grid]\n\"crosslinks.k\" = { start = 1, stop = 2, num = 2, step = 1 }\n", "step"),
            ("[grid]\n\"crosslinks.k\" = []\n", "crosslinks.k"),
            ("[sweep]\nreplicas = 0\n", "sweep.replicas"),
            ("[sweep]\nreplica = 2\n", "replica"),
            ("[set]\n\"crosslinks.e_a\" = -1.0\n", "crosslinks.e_a"),
            ("[[cases]]\n\"crosslinks.e_a\" = -1.0\n", "cases[0]"),
            // Found with the `sweep` fuzz target (fuzz/regressions/sweep/): a range of 10^18
            // values panicked allocating them, one of 10^8 ran out of memory, and axes whose
            // sizes multiply past usize overflowed the point count.
            ("[grid]\n\"crosslinks.k\" = { start = 3.0, stop = 300.0, num = 1e18 }\n", "from 1 to 100000"),
            ("[grid]\n\"crosslinks.k\" = { start = 3.0, stop = 300.0, num = 100000000 }\n", "crosslinks.k"),
            (
                "[grid]\n\"crosslinks.k\" = { start = 3.0, stop = 300.0, num = 1000 }\n\
                 \"crosslinks.e_a\" = { start = 1.0, stop = 5.0, num = 1000 }\n",
                "1 × 1000 × 1000 grid points",
            ),
        ];
        for (text, named) in cases {
            let e = format!("{:#}", Sweep::from_toml(text, Path::new(".")).unwrap_err());
            assert!(e.contains(named), "{text:?}: {e}");
        }
    }

    #[test]
    fn replica_means_use_the_scatter() {
        assert_eq!(replica_mean(&[(2.0, 0.1)]), (2.0, 0.1));
        let (m, e) = replica_mean(&[(1.0, 0.1), (3.0, 0.1)]);
        assert_eq!(m, 2.0);
        assert!((e - 1.0).abs() < 1e-12, "scatter: sd √2 over √2 replicas");
        let (_, e) = replica_mean(&[(1.0, 0.3), (1.01, 0.4)]);
        assert!((e - 0.25).abs() < 1e-12, "own errors: √(0.09 + 0.16)/2");
    }
}
