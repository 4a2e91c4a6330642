//! The one run loop: the biofilm's state and an ordered list of operations, each with a
//! [`Trigger`], in the manner of HOOMD-blue's `Simulation` (state, integrator, updaters,
//! writers). `biofilm run`, every sweep run, `biofilm rheo` and `biofilm bench biofilm` are
//! configurations of this loop; the operations themselves live in [`crate::operations`].
//!
//! One step `k` of the loop:
//! 1. the engine advances from step k − 1 to k (recording virials and energies when an
//!    operation that [`Operation::measures`] fires at k);
//! 2. every operation whose trigger fires at k acts, in the order they were added;
//! 3. a checkpoint is written when its trigger fires at k.
//!
//! A checkpoint holds the simulation's exact state ([`Snapshot`]), the loop's counters and what
//! each operation saved ([`Operation::save`], e.g. the length of its output file), keyed by the
//! operation's name; a resumed loop is assembled from it and continues bit for bit. The file
//! carries a CRC-32 of the checkpoint's bytes, and a file that does not match it is refused.

use crate::biofilm::{Biofilm, Observables};
use crate::builder::Built;
use crate::config::Config;
use crate::dynamics::Decomposition;
use crate::kinetics::Event;
use crate::snapshot::Snapshot;
use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};
use serde_json::value::RawValue;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// When an operation acts: at the steps k with `from ≤ k ≤ until` and `k ≡ phase (mod period)`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Trigger {
    period: u64,
    phase: u64,
    from: u64,
    until: u64,
}

impl Trigger {
    /// Every `period` steps (at multiples of it, step 0 included); a period of 0 counts as 1.
    pub fn periodic(period: u64) -> Self {
        Self { period: period.max(1), phase: 0, from: 0, until: u64::MAX }
    }

    /// Every step.
    pub fn always() -> Self {
        Self::periodic(1)
    }

    /// Once, at step `k`.
    pub fn at(k: u64) -> Self {
        Self { period: 1, phase: 0, from: k, until: k }
    }

    /// The same, shifted to fire at the steps k ≡ `phase` (mod period).
    pub fn with_phase(self, phase: u64) -> Self {
        Self { phase: phase % self.period, ..self }
    }

    /// The same, firing only at steps ≥ `k`.
    pub fn from(self, k: u64) -> Self {
        Self { from: k, ..self }
    }

    /// The same, firing only at steps ≤ `k`.
    pub fn until(self, k: u64) -> Self {
        Self { until: k, ..self }
    }

    /// Whether it fires at step `k`.
    pub fn fires(&self, k: u64) -> bool {
        (self.from..=self.until).contains(&k) && k % self.period == self.phase
    }

    /// The last step ≤ `k` at which it fires, if any.
    pub fn last_at_or_before(&self, k: u64) -> Option<u64> {
        let k = k.min(self.until);
        if k < self.from || k < self.phase {
            return None;
        }
        let last = k - (k - self.phase) % self.period;
        (last >= self.from).then_some(last)
    }
}

/// What the operations share: the biofilm, and what happened at this step.
pub struct RunState<'c> {
    /// The simulation and its crosslinks.
    pub bio: Biofilm<'c>,
    /// Crosslink events of the current step, each with the start time of its window (τ0; an
    /// event happened at that time plus its offset), cleared before each step.
    pub events: Vec<(f64, Event)>,
    /// The observables sampled at the current step, if a writer sampled them (cleared before
    /// each step), for later operations of the same step.
    pub sample: Option<Observables>,
    /// Wall time spent in the crosslink kinetics over all sessions of the run (s).
    pub kinetics_wall_s: f64,
    wall_before_s: f64,
    started: Instant,
}

impl<'c> RunState<'c> {
    /// A fresh state around `bio`.
    pub fn new(bio: Biofilm<'c>) -> Self {
        Self {
            bio,
            events: Vec::new(),
            sample: None,
            kinetics_wall_s: 0.0,
            wall_before_s: 0.0,
            started: Instant::now(),
        }
    }

    /// Wall time over all sessions of the run so far (s).
    pub fn wall_s(&self) -> f64 {
        self.wall_before_s + self.started.elapsed().as_secs_f64()
    }

    /// The current step.
    pub fn step(&self) -> u64 {
        self.bio.sim.step()
    }
}

/// One stage of the loop: an updater, a writer, a sampler, a reporter.
pub trait Operation {
    /// Its key in a checkpoint (unique within a loop).
    fn name(&self) -> &'static str;
    /// When it acts.
    fn trigger(&self) -> Trigger;
    /// Whether the steps at which it fires must record the engine's virials and energies.
    fn measures(&self) -> bool {
        false
    }
    /// Acts on the state at the current step.
    fn act(&mut self, state: &mut RunState) -> Result<()>;
    /// What it needs to continue after a checkpoint (its files made durable first); restored by
    /// the code that assembles a resumed loop.
    fn save(&mut self) -> Result<serde_json::Value> {
        Ok(serde_json::Value::Null)
    }
}

/// Steps a process may still take before it stops as a kill would (for testing resume).
#[derive(Clone, Copy, Debug)]
pub struct StepBudget(pub Option<u64>);

impl StepBudget {
    /// No limit.
    pub fn unlimited() -> Self {
        Self(None)
    }

    /// Spends one step; false when none is left.
    fn take(&mut self) -> bool {
        match &mut self.0 {
            None => true,
            Some(0) => false,
            Some(n) => {
                *n -= 1;
                true
            }
        }
    }
}

/// A checkpoint file: the simulation, the loop's counters and each operation's saved state.
#[derive(Serialize, Deserialize)]
pub struct Checkpoint {
    /// The simulation and its crosslinks.
    pub state: Snapshot,
    /// Kinetics wall time so far (s).
    pub kinetics_wall_s: f64,
    /// Wall time so far (s).
    pub wall_s: f64,
    /// [`Operation::save`] of each operation, by [`Operation::name`].
    pub operations: BTreeMap<String, serde_json::Value>,
}

/// The name and version of the checkpoint file's layout.
const CHECKPOINT_FORMAT: &str = "biofilm-checkpoint-1";

/// The checkpoint file as read: the checkpoint's JSON, verbatim, and the CRC-32 (IEEE, as zlib
/// and gzip compute it) of exactly those bytes, in hex ([`Checkpoint::write`] writes it).
#[derive(Deserialize)]
struct Sealed<'a> {
    format: String,
    crc32: String,
    #[serde(borrow)]
    checkpoint: &'a RawValue,
}

impl Checkpoint {
    /// Reads a checkpoint file, refusing one whose checksum does not match its contents (cut
    /// short by a full disk, altered by hand, damaged in a copy).
    pub fn read(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        let sealed: Sealed = serde_json::from_str(&text).with_context(|| {
            format!("{} is not a complete biofilm checkpoint (truncated, or not one)", path.display())
        })?;
        if sealed.format != CHECKPOINT_FORMAT {
            bail!(
                "{}: checkpoint format {:?}, this version reads {CHECKPOINT_FORMAT:?}",
                path.display(),
                sealed.format
            );
        }
        let computed = format!("{:08x}", crc32fast::hash(sealed.checkpoint.get().as_bytes()));
        if computed != sealed.crc32 {
            bail!(
                "{} is corrupt: its checksum is {} but its contents give {computed}; \
                 resume from a copy or start the run again",
                path.display(),
                sealed.crc32
            );
        }
        serde_json::from_str(sealed.checkpoint.get()).with_context(|| format!("parsing {}", path.display()))
    }

    /// Writes the checkpoint to `path` atomically, with its checksum. The JSON is made once, in
    /// place after the header, and the checksum patched into the header: a checkpoint of a large
    /// system costs one copy of its text, not three.
    pub fn write(&self, path: &Path) -> Result<()> {
        const PLACEHOLDER: &str = "00000000";
        let head = format!("{{\"format\":\"{CHECKPOINT_FORMAT}\",\"crc32\":\"{PLACEHOLDER}\",\"checkpoint\":");
        let crc_at = head.len() - PLACEHOLDER.len() - "\",\"checkpoint\":".len();
        let mut bytes = head.into_bytes();
        let payload = bytes.len();
        serde_json::to_writer(&mut bytes, self)?;
        let crc32 = format!("{:08x}", crc32fast::hash(&bytes[payload..]));
        bytes[crc_at..crc_at + PLACEHOLDER.len()].copy_from_slice(crc32.as_bytes());
        bytes.push(b'}');
        crate::files::write_atomic(path, &String::from_utf8(bytes)?)
    }

    /// The saved state of operation `name` (null when it saved none).
    pub fn operation(&self, name: &str) -> serde_json::Value {
        self.operations.get(name).cloned().unwrap_or(serde_json::Value::Null)
    }

    /// The run state it holds, continued for `config` on `decomposition`; `built` is the freshly
    /// built model of `config` (see [`Snapshot::restore_on`]).
    pub fn restore<'c>(&self, config: &Config, built: Built, decomposition: Decomposition<'c>) -> Result<RunState<'c>> {
        let mut state = RunState::new(self.state.restore_on(config, built, decomposition)?);
        state.kinetics_wall_s = self.kinetics_wall_s;
        state.wall_before_s = self.wall_s;
        Ok(state)
    }
}

/// The state and its operations.
pub struct RunLoop<'a, 'c> {
    /// The state the operations act on.
    pub state: RunState<'c>,
    operations: Vec<Box<dyn Operation + 'a>>,
    checkpoint: Option<(Trigger, PathBuf)>,
}

impl<'a, 'c> RunLoop<'a, 'c> {
    /// A loop over `state` with no operations yet.
    pub fn new(state: RunState<'c>) -> Self {
        Self { state, operations: Vec::new(), checkpoint: None }
    }

    /// Appends an operation (operations act in the order they were added).
    pub fn with(mut self, op: impl Operation + 'a) -> Self {
        debug_assert!(self.operations.iter().all(|o| o.name() != op.name()), "two operations named {}", op.name());
        self.operations.push(Box::new(op));
        self
    }

    /// Writes a checkpoint to `path` at the steps `trigger` fires, after the operations.
    pub fn checkpoint_to(mut self, path: PathBuf, trigger: Trigger) -> Self {
        self.checkpoint = Some((trigger, path));
        self
    }

    /// Lets the operations that fire at the current step act without advancing (the start of
    /// a fresh run: e.g. the trajectory's first frame).
    pub fn begin(&mut self) -> Result<()> {
        let k = self.state.step();
        for op in &mut self.operations {
            if op.trigger().fires(k) {
                op.act(&mut self.state)?;
            }
        }
        Ok(())
    }

    /// Advances to step `end`, or until `budget` runs out; true when `end` was reached.
    pub fn run(&mut self, end: u64, budget: &mut StepBudget) -> Result<bool> {
        while self.state.step() < end {
            if !budget.take() {
                return Ok(false);
            }
            self.step()?;
        }
        Ok(true)
    }

    /// One step of the loop (see the module's documentation).
    pub fn step(&mut self) -> Result<()> {
        let k = self.state.step() + 1;
        let measure = self.operations.iter().any(|o| o.measures() && o.trigger().fires(k));
        self.state.events.clear();
        self.state.sample = None;
        self.state.bio.sim.advance(measure)?;
        for op in &mut self.operations {
            if op.trigger().fires(k) {
                op.act(&mut self.state)?;
            }
        }
        if let Some((trigger, path)) = &self.checkpoint
            && trigger.fires(k)
        {
            let path = path.clone();
            self.write_checkpoint(&path)?;
        }
        Ok(())
    }

    /// Writes a checkpoint now, to the path of [`Self::checkpoint_to`] (none without one;
    /// collective on ranks): the end of a run, from which a longer one can continue.
    pub fn checkpoint(&mut self) -> Result<()> {
        match self.checkpoint.as_ref().map(|(_, path)| path.clone()) {
            Some(path) => self.write_checkpoint(&path),
            None => Ok(()),
        }
    }

    /// Writes a checkpoint (collective on ranks: the state is gathered onto every rank, and
    /// rank 0 writes it).
    fn write_checkpoint(&mut self, path: &Path) -> Result<()> {
        let state = Snapshot::capture(&mut self.state.bio)?;
        if !self.state.bio.sim.is_root() {
            return Ok(());
        }
        let mut operations = BTreeMap::new();
        for op in &mut self.operations {
            operations.insert(op.name().to_string(), op.save()?);
        }
        let ck =
            Checkpoint { state, kinetics_wall_s: self.state.kinetics_wall_s, wall_s: self.state.wall_s(), operations };
        ck.write(path)
    }

    /// Gives back the state (e.g. to summarise a finished run).
    pub fn into_state(self) -> RunState<'c> {
        self.state
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn triggers_fire_on_their_schedule() {
        let fired = |t: Trigger| (0..=20).filter(|&k| t.fires(k)).collect::<Vec<_>>();
        assert_eq!(fired(Trigger::periodic(5)), [0, 5, 10, 15, 20]);
        assert_eq!(fired(Trigger::periodic(5).from(1)), [5, 10, 15, 20]);
        assert_eq!(fired(Trigger::periodic(5).with_phase(3).until(13)), [3, 8, 13]);
        assert_eq!(fired(Trigger::at(7)), [7]);
        assert_eq!(fired(Trigger::periodic(0).from(18)), [18, 19, 20]);
        for t in [Trigger::periodic(5).from(1), Trigger::periodic(4).with_phase(3).from(6).until(17), Trigger::at(7)] {
            for k in 0..=25 {
                let last = (0..=k).rev().find(|&j| t.fires(j));
                assert_eq!(t.last_at_or_before(k), last, "{t:?} at {k}");
            }
        }
    }
}
