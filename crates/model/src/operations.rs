//! The operations of the [`crate::run_loop`]: the crosslink updater, the writers of the run's
//! files, a sampler for measurements, the start of a shear protocol and a progress reporter.
//!
//! Adding an operation: implement [`Operation`] (a name, a trigger, `act`, and `save` if it
//! must survive a checkpoint) and add it to a loop with `RunLoop::with`; [`Sampler`] and its
//! test (`a_sampler_sees_every_triggered_step`) are the smallest example.

use crate::biofilm::Observables;
use crate::builder::bond_types;
use crate::config::Config;
use crate::files::{events, timeseries};
use crate::run_loop::{Operation, RunState, Trigger};
use anyhow::{Context, Result};
use biofilm_engine::gsd::GsdWriter;
use biofilm_engine::simulation::Shear;
use serde::Serialize;
use std::fs::{File, OpenOptions};
use std::io::{Seek, Write};
use std::path::Path;
use std::time::Instant;

/// The crosslink kinetics: one window every τ_G, from the first step on (during equilibration
/// too), at the steps that are multiples of N_G = τ_G/dt. The one place this schedule lives.
pub struct CrosslinkUpdater {
    trigger: Trigger,
}

impl CrosslinkUpdater {
    /// The kinetics schedule of `config`: windows at steps N_G, 2 N_G, …
    pub fn schedule(config: &Config) -> Result<Trigger> {
        Ok(Trigger::periodic(config.steps("crosslinks.tau_g", config.crosslinks.tau_g)?.max(1)).from(1))
    }

    /// The updater on the schedule of `config`.
    pub fn new(config: &Config) -> Result<Self> {
        Ok(Self { trigger: Self::schedule(config)? })
    }

    /// The end of the kinetics' observation for a run whose last time-series row is at time
    /// `last_row` (τ0): the end of the last window applied by then. A window applies its events
    /// at its start t0; the `ssa` scheme logs them at t0 + offset with offsets up to τ_G, so its
    /// observation runs to t0 + τ_G. Without a window yet, `last_row`.
    pub fn observation_end(config: &Config, last_row: f64) -> Result<f64> {
        let dt = config.run.dt;
        let step = (last_row / dt + 1e-6).floor() as u64;
        Ok(match Self::schedule(config)?.last_at_or_before(step) {
            None => last_row,
            Some(s) => {
                let ssa = config.crosslinks.scheme == crate::config::Scheme::Ssa;
                s as f64 * dt + if ssa { config.crosslinks.tau_g } else { 0.0 }
            }
        })
    }
}

impl Operation for CrosslinkUpdater {
    fn name(&self) -> &'static str {
        "crosslinks"
    }
    fn trigger(&self) -> Trigger {
        self.trigger
    }
    fn act(&mut self, state: &mut RunState) -> Result<()> {
        let t0 = state.bio.sim.time();
        let clock = Instant::now();
        let events = state.bio.update_crosslinks();
        state.kinetics_wall_s += clock.elapsed().as_secs_f64();
        state.events.extend(events.into_iter().map(|e| (t0, e)));
        Ok(())
    }
}

/// An append-only text file whose length is saved at checkpoints and restored on resume.
struct LogFile {
    file: File,
}

impl LogFile {
    /// Creates `path` with its `header` line, or, with the value a checkpoint `saved` (what
    /// [`Self::save`] returned), reopens it cut back to the length it had then.
    fn open(path: &Path, header: &str, saved: Option<&serde_json::Value>) -> Result<Self> {
        let Some(saved) = saved else {
            let mut file = File::create(path).with_context(|| format!("creating {}", path.display()))?;
            writeln!(file, "{header}")?;
            return Ok(Self { file });
        };
        let len = saved.as_u64().with_context(|| format!("the checkpoint holds no length for {}", path.display()))?;
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .open(path)
            .with_context(|| format!("opening {}", path.display()))?;
        file.set_len(len)?;
        file.seek(std::io::SeekFrom::End(0))?;
        Ok(Self { file })
    }

    /// Makes the file durable and gives its length.
    fn save(&mut self) -> Result<serde_json::Value> {
        self.file.flush()?;
        self.file.sync_data()?;
        Ok(self.file.metadata()?.len().into())
    }
}

/// Opens a writer's log file at `path`, or none on a rank that writes nothing.
fn open_log(path: Option<&Path>, header: &str, saved: Option<&serde_json::Value>) -> Result<Option<LogFile>> {
    path.map(|p| LogFile::open(p, header, saved)).transpose()
}

/// Writes `events.csv`: every crosslink creation and breakage with its time.
pub struct EventsWriter {
    log: Option<LogFile>,
    trigger: Trigger,
}

impl EventsWriter {
    /// Writes `path` on the kinetics schedule of `config`: a new file, or the one a checkpoint
    /// `saved` continued. `None` on a rank that writes nothing (all but rank 0 of a run on
    /// ranks).
    pub fn open(path: Option<&Path>, config: &Config, saved: Option<&serde_json::Value>) -> Result<Self> {
        Ok(Self { log: open_log(path, events::HEADER, saved)?, trigger: CrosslinkUpdater::schedule(config)? })
    }
}

impl Operation for EventsWriter {
    fn name(&self) -> &'static str {
        "events"
    }
    fn trigger(&self) -> Trigger {
        self.trigger
    }
    fn act(&mut self, state: &mut RunState) -> Result<()> {
        if let Some(log) = &mut self.log {
            for (t0, e) in &state.events {
                events::write_event(&mut log.file, *t0, e)?;
            }
        }
        Ok(())
    }
    fn save(&mut self) -> Result<serde_json::Value> {
        self.log.as_mut().map_or(Ok(serde_json::Value::Null), LogFile::save)
    }
}

/// Writes `timeseries.csv`: the model's observables every `run.thermo_every`.
pub struct TimeseriesWriter {
    log: Option<LogFile>,
    trigger: Trigger,
}

impl TimeseriesWriter {
    /// The sampling schedule of `config`: every `run.thermo_every` from the first step on.
    fn schedule(config: &Config) -> Result<Trigger> {
        Ok(Trigger::periodic(config.steps("run.thermo_every", config.run.thermo_every)?).from(1))
    }

    /// Writes `path`: a new file, or the one a checkpoint `saved` continued; `None` on a rank
    /// that only takes part in the samples (collective on ranks).
    pub fn open(path: Option<&Path>, config: &Config, saved: Option<&serde_json::Value>) -> Result<Self> {
        Ok(Self { log: open_log(path, timeseries::HEADER, saved)?, trigger: Self::schedule(config)? })
    }
}

impl Operation for TimeseriesWriter {
    fn name(&self) -> &'static str {
        "timeseries"
    }
    fn trigger(&self) -> Trigger {
        self.trigger
    }
    fn measures(&self) -> bool {
        true
    }
    fn act(&mut self, state: &mut RunState) -> Result<()> {
        let o = state.bio.observables();
        if let Some(log) = &mut self.log {
            writeln!(log.file, "{}", timeseries::line(&o))?;
        }
        state.sample = Some(o);
        Ok(())
    }
    fn save(&mut self) -> Result<serde_json::Value> {
        self.log.as_mut().map_or(Ok(serde_json::Value::Null), LogFile::save)
    }
}

/// Writes `trajectory.gsd`: a frame every `run.trajectory_every`, step 0 included.
pub struct TrajectoryWriter {
    gsd: Option<GsdWriter>,
    trigger: Trigger,
}

impl TrajectoryWriter {
    fn schedule(config: &Config) -> Result<Trigger> {
        Ok(Trigger::periodic(config.steps("run.trajectory_every", config.run.trajectory_every)?))
    }

    /// Writes `path`: a new file, or the one a checkpoint `saved` (its frame count) continued;
    /// `None` on a rank that only helps gather the frames (collective on ranks).
    pub fn open(path: Option<&Path>, config: &Config, saved: Option<&serde_json::Value>) -> Result<Self> {
        let gsd = match (path, saved) {
            (None, _) => None,
            (Some(path), None) => Some(GsdWriter::create(path, concat!("biofilm ", env!("CARGO_PKG_VERSION")))?),
            (Some(path), Some(saved)) => {
                let frames = saved
                    .as_u64()
                    .with_context(|| format!("the checkpoint holds no frame count for {}", path.display()))?;
                Some(GsdWriter::append_keeping(path, frames)?)
            }
        };
        Ok(Self { gsd, trigger: Self::schedule(config)? })
    }
}

impl Operation for TrajectoryWriter {
    fn name(&self) -> &'static str {
        "trajectory"
    }
    fn trigger(&self) -> Trigger {
        self.trigger
    }
    fn act(&mut self, state: &mut RunState) -> Result<()> {
        let system = state.bio.sim.system();
        if let Some(gsd) = &mut self.gsd {
            gsd.write_frame(state.step(), &system, &bond_types::NAMES)?;
        }
        Ok(())
    }
    fn save(&mut self) -> Result<serde_json::Value> {
        Ok(self.gsd.as_ref().map_or(serde_json::Value::Null, |g| g.frames().into()))
    }
}

/// Records a measurement into a record the caller owns, at the steps `trigger` fires (with
/// the engine's virials of those steps), and saves the record at checkpoints.
pub struct Sampler<'r, R, F> {
    record: &'r mut R,
    trigger: Trigger,
    sample: F,
}

impl<'r, R, F: FnMut(&mut R, &RunState)> Sampler<'r, R, F> {
    /// Records into `record` (fresh, or restored from a checkpoint) with `sample`.
    pub fn new(record: &'r mut R, trigger: Trigger, sample: F) -> Self {
        Self { record, trigger, sample }
    }
}

impl<R: Serialize, F: FnMut(&mut R, &RunState)> Operation for Sampler<'_, R, F> {
    fn name(&self) -> &'static str {
        "sampler"
    }
    fn trigger(&self) -> Trigger {
        self.trigger
    }
    fn measures(&self) -> bool {
        true
    }
    fn act(&mut self, state: &mut RunState) -> Result<()> {
        (self.sample)(self.record, state);
        Ok(())
    }
    fn save(&mut self) -> Result<serde_json::Value> {
        Ok(serde_json::to_value(&*self.record)?)
    }
}

/// Switches the Lees–Edwards shear protocol on at one step (the live setting of the engine; the
/// protocol is part of every later checkpoint's state).
pub struct StartShear {
    at: u64,
    shear: Shear,
}

impl StartShear {
    /// `shear` from step `at` on.
    pub fn new(at: u64, shear: Shear) -> Self {
        Self { at, shear }
    }
}

impl Operation for StartShear {
    fn name(&self) -> &'static str {
        "start_shear"
    }
    fn trigger(&self) -> Trigger {
        Trigger::at(self.at)
    }
    fn act(&mut self, state: &mut RunState) -> Result<()> {
        let sim = state.bio.sim.one_mut().context("a shear protocol starts mid-run in one process only")?;
        Ok(sim.set_shear(self.shear)?)
    }
}

/// Calls back after every step with the step and the observables sampled at it, if any.
pub struct ProgressReporter<F> {
    report: F,
}

impl<F: FnMut(u64, Option<&Observables>)> ProgressReporter<F> {
    /// Reports through `report`.
    pub fn new(report: F) -> Self {
        Self { report }
    }
}

impl<F: FnMut(u64, Option<&Observables>)> Operation for ProgressReporter<F> {
    fn name(&self) -> &'static str {
        "progress"
    }
    fn trigger(&self) -> Trigger {
        Trigger::always()
    }
    fn act(&mut self, state: &mut RunState) -> Result<()> {
        (self.report)(state.step(), state.sample.as_ref());
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::biofilm::Biofilm;
    use crate::builder;
    use crate::run_loop::{RunLoop, StepBudget};

    #[test]
    fn observation_ends_with_the_last_window() {
        let mut c = Config::default();
        (c.run.equilibration, c.crosslinks.tau_g) = (5.0, 2.0);
        let end = |c: &Config, t: f64| CrosslinkUpdater::observation_end(c, t).unwrap();
        // Windows at t0 = 2, 4, …, 64 by t = 65 (equilibration included); ssa events of the
        // last one run to 66.
        c.crosslinks.scheme = crate::config::Scheme::Ssa;
        assert!((end(&c, 65.0) - 66.0).abs() < 1e-9 && (end(&c, 64.0) - 66.0).abs() < 1e-9);
        c.crosslinks.scheme = crate::config::Scheme::Paper;
        assert!((end(&c, 65.0) - 64.0).abs() < 1e-9 && (end(&c, 63.99) - 62.0).abs() < 1e-9);
        // No window yet: the last sample.
        assert_eq!(end(&c, 1.5), 1.5);
    }

    /// The smallest operation in use: a sampler beside the crosslink updater, recording at every
    /// step the step and the number of kinetics windows done. It shows the one kinetics
    /// schedule: windows at the multiples of N_G = τ_G/dt from the first step on.
    #[test]
    fn a_sampler_sees_every_triggered_step() {
        let mut config = Config { run: crate::config::Run::classic(), ..Config::default() };
        config.bx.length = 10.0;
        config.bacteria.count = 1;
        config.polymers.chains = 4;
        config.polymers.length = 20;
        config.crosslinks.tau_g = 0.5;
        let n_g = 50;
        let bio = Biofilm::new(&config, builder::build(&config).unwrap()).unwrap();
        let mut seen: Vec<(u64, u64)> = Vec::new();
        let mut run = RunLoop::new(RunState::new(bio)).with(CrosslinkUpdater::new(&config).unwrap()).with(
            Sampler::new(&mut seen, Trigger::periodic(3).with_phase(1), |seen: &mut Vec<(u64, u64)>, s: &RunState| {
                seen.push((s.step(), s.bio.window()))
            }),
        );
        assert!(run.run(220, &mut StepBudget::unlimited()).unwrap());
        let state = run.into_state();
        assert_eq!(state.step(), 220);
        let expected: Vec<(u64, u64)> = (1..=220).filter(|k| k % 3 == 1).map(|k| (k, k / n_g)).collect();
        assert_eq!(seen, expected);
    }
}
