//! `biofilm rheo`: the model under Lees–Edwards shear (flow x, gradient z) with the crosslink
//! kinetics running, and its linear viscoelasticity.
//!
//! Modes: `steady` (viscosity η = ⟨σ_xz⟩/γ̇ at each rate), `amplitude` (G′, G″ at one ω for a
//! list of strain amplitudes γ0, to find the linear regime), `frequency` (G′(ω), G″(ω) at one
//! γ0), and `green_kubo` (G(t) from the equilibrium stress autocorrelation, η = ∫G dt and
//! G′, G″ from G(t)). Every point starts from a freshly built, equilibrated system (replica r
//! uses seed `run.seed + r`). The shear stress is split into its parts, σ = −P_xz of the kinetic
//! (peculiar velocities), conservative, dissipative, random, per bond type (backbone,
//! crosslink_pp, crosslink_pb) and rigid-body contributions; since the projection onto sin and
//! cos is linear, the moduli of the parts add up to the total, which gives the channel-resolved
//! moduli of the p–p and p–b crosslinks.
//!
//! Errors: oscillatory moduli from the spread of the per-cycle projections, pooled over
//! replicas (cycles longer than the stress correlation time are nearly independent); steady
//! viscosities from 10 blocks per replica; Green–Kubo from independent blocks, each with its
//! own multiple-tau correlator.

use crate::biofilm::Biofilm;
use crate::builder::{self, bond_types};
use crate::config::Config;
use crate::dynamics::Decomposition;
use crate::files::rheology;
/// The rows of the measurement's tables, owned by [`crate::files::rheology`].
pub use crate::files::rheology::{CORE_PART, Estimate, OscillatoryPoint, Series, SteadyPoint, part_names};
use crate::files::{write_atomic, write_version};
use crate::operations::{CrosslinkUpdater, Sampler, StartShear};
use crate::rng_streams;
use crate::run_loop::{Checkpoint, RunLoop, RunState, StepBudget, Trigger};
use anyhow::{Context, Result, bail};
use biofilm_analysis::rheology::{MultiTau, cycle_moduli, integral, moduli_from_relaxation};
use biofilm_analysis::stats::block_mean_err;
use biofilm_engine::simulation::Shear;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// What `biofilm rheo` measures.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// Steady shear at each of `rates`.
    Steady,
    /// Oscillatory shear at `omega` for each of `amplitudes`.
    Amplitude,
    /// Oscillatory shear at `amplitude` for each of `omegas`.
    Frequency,
    /// Equilibrium stress autocorrelation.
    GreenKubo,
}

/// The measurement protocol (times in τ0).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Protocol {
    /// Mode.
    pub mode: Mode,
    /// Shear rates γ̇ of the steady mode (1/τ0).
    pub rates: Vec<f64>,
    /// Strain amplitude γ0 of the frequency sweep.
    pub amplitude: f64,
    /// Strain amplitudes of the amplitude sweep.
    pub amplitudes: Vec<f64>,
    /// Angular frequency of the amplitude sweep (1/τ0).
    pub omega: f64,
    /// Angular frequencies of the frequency sweep, and where G′, G″ are evaluated from G(t).
    pub omegas: Vec<f64>,
    /// Cycles per oscillatory point, start-up cycles included.
    pub cycles: usize,
    /// Start-up cycles left out of the moduli.
    pub discard_cycles: usize,
    /// Stress samples per cycle (oscillatory modes).
    pub samples_per_cycle: usize,
    /// Independent replicas per point.
    pub replicas: usize,
    /// Equilibration before the shear starts (crosslink kinetics running).
    pub equilibration: f64,
    /// Sheared time per steady point, and equilibrium time per Green–Kubo replica.
    pub duration: f64,
    /// Start-up time left out of the steady averages.
    pub steady_discard: f64,
    /// Stress samples are taken every this many steps in the steady mode.
    pub steady_sample_every: u64,
    /// Upper limit of the Green–Kubo integrals.
    pub gk_t_max: f64,
    /// Independent blocks (correlators) per Green–Kubo replica.
    pub gk_blocks: usize,
}

impl Default for Protocol {
    fn default() -> Self {
        Self {
            mode: Mode::Frequency,
            rates: vec![0.05, 0.1, 0.2],
            amplitude: 0.1,
            amplitudes: vec![0.02, 0.05, 0.1, 0.2, 0.5],
            omega: 0.5,
            omegas: vec![0.05, 0.1, 0.2, 0.5, 1.0, 2.0],
            cycles: 10,
            discard_cycles: 2,
            samples_per_cycle: 64,
            replicas: 1,
            equilibration: 20.0,
            duration: 100.0,
            steady_discard: 10.0,
            steady_sample_every: 10,
            gk_t_max: 10.0,
            gk_blocks: 8,
        }
    }
}

impl Protocol {
    /// Reads a protocol from TOML (missing keys take the defaults).
    pub fn from_toml(text: &str) -> Result<Self> {
        Ok(toml::from_str(text)?)
    }

    /// The protocol as TOML.
    pub fn to_toml(&self) -> Result<String> {
        Ok(toml::to_string(self)?)
    }

    /// Checks the protocol, naming the first bad field.
    pub fn validate(&self) -> Result<()> {
        let positive = |name: &str, v: &[f64]| -> Result<()> {
            if v.is_empty() || v.iter().any(|x| !(x.is_finite() && *x > 0.0)) {
                bail!("rheo.{name} must be a non-empty list of positive numbers, got {v:?}");
            }
            Ok(())
        };
        match self.mode {
            Mode::Steady => positive("rates", &self.rates)?,
            Mode::Amplitude => {
                positive("amplitudes", &self.amplitudes)?;
                positive("omega", &[self.omega])?;
            }
            Mode::Frequency => {
                positive("omegas", &self.omegas)?;
                positive("amplitude", &[self.amplitude])?;
            }
            Mode::GreenKubo => {
                positive("omegas", &self.omegas)?;
                positive("gk_t_max", &[self.gk_t_max])?;
            }
        }
        if self.replicas == 0 || self.samples_per_cycle < 8 || self.gk_blocks < 2 || self.steady_sample_every == 0 {
            bail!("rheo: replicas ≥ 1, samples_per_cycle ≥ 8, gk_blocks ≥ 2 and steady_sample_every ≥ 1 are required");
        }
        if self.cycles < self.discard_cycles + 2 {
            bail!(
                "rheo.cycles ({}) must exceed rheo.discard_cycles ({}) by at least 2",
                self.cycles,
                self.discard_cycles
            );
        }
        if !(self.equilibration >= 0.0 && self.duration > 0.0 && self.steady_discard >= 0.0) {
            bail!("rheo: equilibration ≥ 0, duration > 0 and steady_discard ≥ 0 are required");
        }
        if self.mode == Mode::Steady && self.duration <= self.steady_discard {
            bail!("rheo.duration ({}) must exceed rheo.steady_discard ({})", self.duration, self.steady_discard);
        }
        Ok(())
    }
}

/// One replica's measurement: from a freshly built system (seed
/// [`rng_streams::rheology_replica`]), `eq` equilibration steps, then `steps` steps under
/// `shear` (switched on live at step `eq`; `Shear::None` leaves the system unsheared), sampled
/// every `every` of them. The crosslink kinetics run throughout, on the one schedule of
/// [`CrosslinkUpdater`].
struct Unit {
    replica: usize,
    eq: u64,
    steps: u64,
    every: u64,
    shear: Shear,
}

/// Runs `unit` in the [`RunLoop`] (crosslink updater, shear start, the sampler recording into
/// `record`), continuing from `ckpt` if it exists and writing it every `run.checkpoint_every`;
/// None when `budget` ran out first (the checkpoint then holds the last saved state). A
/// continued unit takes the same steps, bit for bit, as one never stopped: the shear protocol
/// comes back with the simulation's state.
fn measure<R: Serialize + DeserializeOwned>(
    config: &Config,
    unit: &Unit,
    mut record: R,
    sample: impl FnMut(&mut R, &RunState),
    ckpt: &Path,
    budget: &mut StepBudget,
) -> Result<Option<R>> {
    let mut cfg = config.clone();
    cfg.run.seed = rng_streams::rheology_replica(config.run.seed, unit.replica);
    let built = builder::build(&cfg)?;
    let fresh = !ckpt.exists();
    let state = if fresh {
        RunState::new(Biofilm::new(&cfg, built)?)
    } else {
        let ck = Checkpoint::read(ckpt)?;
        record = serde_json::from_value(ck.operation("sampler"))
            .with_context(|| format!("{}: the sampler's record", ckpt.display()))?;
        ck.restore(&cfg, built, Decomposition::Whole)?
    };
    let ckpt_every = cfg.steps("run.checkpoint_every", cfg.run.checkpoint_every)?.max(1);
    let end = unit.eq + unit.steps;
    let every = Trigger::periodic(unit.every).with_phase(unit.eq % unit.every.max(1)).from(unit.eq + 1);
    let mut run = RunLoop::new(state).with(CrosslinkUpdater::new(&cfg)?);
    if unit.shear != Shear::None {
        run = run.with(StartShear::new(unit.eq, unit.shear));
    }
    let mut run = run
        .with(Sampler::new(&mut record, every, sample))
        .checkpoint_to(ckpt.to_path_buf(), Trigger::periodic(ckpt_every).from(1).until(end.saturating_sub(1)));
    if fresh {
        run.begin()?;
    }
    let finished = run.run(end, budget)?;
    drop(run);
    Ok(finished.then_some(record))
}

/// A unit's result: read back (`decode`) from `done` if an earlier process finished the unit,
/// else measured by `run` (given the unit's checkpoint, `done` with the extension
/// `checkpoint.json`), written to `done` (`encode`) and its checkpoint removed. None when `run`
/// stopped early.
fn finished_or_run<T>(
    done: &Path,
    decode: impl FnOnce(&str) -> Result<T>,
    encode: impl FnOnce(&T) -> Result<String>,
    run: impl FnOnce(&Path) -> Result<Option<T>>,
) -> Result<Option<T>> {
    if done.exists() {
        let text = std::fs::read_to_string(done).with_context(|| format!("reading {}", done.display()))?;
        return decode(&text).with_context(|| format!("in {}", done.display())).map(Some);
    }
    let ckpt = done.with_extension("checkpoint.json");
    let Some(result) = run(&ckpt)? else { return Ok(None) };
    write_atomic(done, &encode(&result)?)?;
    let _ = std::fs::remove_file(&ckpt);
    Ok(Some(result))
}

/// One sheared replica (`shear` from the end of the equilibration on, `time` τ0 sampled every
/// `every` steps), kept in `done` (see [`finished_or_run`]). None when `budget` ran out.
#[allow(clippy::too_many_arguments)]
fn sheared_series(
    config: &Config,
    protocol: &Protocol,
    replica: usize,
    shear: impl Fn(f64) -> Shear,
    time: f64,
    every: u64,
    done: &Path,
    budget: &mut StepBudget,
) -> Result<Option<Series>> {
    let dt = config.run.dt;
    let eq = (protocol.equilibration / dt).round() as u64;
    let t0 = eq as f64 * dt;
    let unit = Unit { replica, eq, steps: (time / dt).round() as u64, every, shear: shear(t0) };
    let fresh = Series { parts: vec![Vec::new(); part_names().len()], ..Series::default() };
    let sample = |series: &mut Series, s: &RunState| {
        let b = &s.bio;
        let th = b.sim.thermo();
        series.time.push(b.sim.time() - t0);
        series.strain.push(b.sim.strain().0);
        let mut parts = vec![th.p_kinetic, th.p_conservative, th.p_dissipative, th.p_random];
        parts.extend(th.p_bonds.iter().copied());
        parts.resize(bond_types::NAMES.len() + 4, Default::default());
        parts.push(th.p_rigid);
        parts.push(th.p_core);
        for (dst, p) in series.parts.iter_mut().zip(&parts) {
            dst.push(-p.0[4]);
        }
        series.crosslinks.push(b.counts());
    };
    finished_or_run(
        done,
        |text| Ok(rheology::parse_series("stress series", text)?),
        |series| Ok(rheology::series_csv(series)),
        |ckpt| measure(config, &unit, fresh, sample, ckpt, budget),
    )
}

/// What a `biofilm rheo` run found.
#[derive(Clone, Debug, Serialize)]
pub struct Summary {
    /// The protocol.
    pub protocol: Protocol,
    /// Oscillatory points (amplitude and frequency modes).
    pub oscillatory: Vec<OscillatoryPoint>,
    /// Steady points.
    pub steady: Vec<SteadyPoint>,
    /// Green–Kubo viscosity ∫_0^{t_max} G dt.
    pub green_kubo_viscosity: Option<Estimate>,
    /// (ω, G′, G″) from G(t).
    pub green_kubo_moduli: Vec<(f64, f64, f64)>,
    /// Wall-clock time of the process that finished the measurement (s).
    pub wall_s: f64,
}

fn pooled(values: &[f64]) -> Estimate {
    let (value, err) = block_mean_err(values, values.len());
    Estimate { value, err }
}

/// The moduli at (ω, γ0); None when `budget` ran out.
fn oscillatory_point(
    config: &Config,
    protocol: &Protocol,
    (omega, amplitude): (f64, f64),
    out: &Path,
    label: &str,
    budget: &mut StepBudget,
) -> Result<Option<OscillatoryPoint>> {
    let dt = config.run.dt;
    let period = std::f64::consts::TAU / omega;
    let every = ((period / dt / protocol.samples_per_cycle as f64).round() as u64).max(1);
    let names = part_names();
    let mut per_cycle: Vec<(Vec<f64>, Vec<f64>)> = vec![(Vec::new(), Vec::new()); names.len() + 1];
    let mut links = (0.0, 0.0, 0usize);
    for r in 0..protocol.replicas {
        let shear = |t0| Shear::Oscillatory { amplitude, omega, start: t0 };
        let done = out.join(format!("stress_{label}_r{r}.csv"));
        let time = protocol.cycles as f64 * period;
        let Some(series) = sheared_series(config, protocol, r, shear, time, every, &done, budget)? else {
            return Ok(None);
        };
        // Samples are taken at the end of steps every, 2·every, …: times (k + 1)·Δ.
        let delta = every as f64 * dt;
        let mut all: Vec<Vec<f64>> = series.parts.clone();
        all.push(series.total());
        for (c, x) in all.iter().enumerate() {
            let m = cycle_moduli(x, delta, delta, amplitude, omega, protocol.discard_cycles)
                .context("too few cycles for the moduli")?;
            per_cycle[c].0.extend(m.per_cycle_storage);
            per_cycle[c].1.extend(m.per_cycle_loss);
        }
        let skip = (protocol.discard_cycles as f64 * period / delta) as usize;
        for &(pp, pb) in series.crosslinks.iter().skip(skip) {
            links.0 += pp as f64;
            links.1 += pb as f64;
            links.2 += 1;
        }
    }
    let total = per_cycle.last().expect("total");
    Ok(Some(OscillatoryPoint {
        omega,
        amplitude,
        storage: pooled(&total.0),
        loss: pooled(&total.1),
        parts: names.into_iter().zip(&per_cycle).map(|(n, (s, l))| (n, pooled(s), pooled(l))).collect(),
        crosslinks: (links.0 / links.2.max(1) as f64, links.1 / links.2.max(1) as f64),
    }))
}

/// The viscosity at `rate`; None when `budget` ran out.
fn steady_point(
    config: &Config,
    protocol: &Protocol,
    rate: f64,
    out: &Path,
    budget: &mut StepBudget,
) -> Result<Option<SteadyPoint>> {
    let names = part_names();
    let (mut means, mut errs) = (vec![Vec::new(); names.len() + 1], vec![Vec::new(); names.len() + 1]);
    for r in 0..protocol.replicas {
        let shear = |t0| Shear::Steady { rate, start: t0 };
        let done = out.join(format!("stress_rate{rate}_r{r}.csv"));
        let every = protocol.steady_sample_every;
        let Some(series) = sheared_series(config, protocol, r, shear, protocol.duration, every, &done, budget)? else {
            return Ok(None);
        };
        let keep = series.time.iter().position(|&t| t >= protocol.steady_discard).unwrap_or(0);
        let mut all: Vec<Vec<f64>> = series.parts.clone();
        all.push(series.total());
        for (c, x) in all.iter().enumerate() {
            let (m, e) = block_mean_err(&x[keep..], 10);
            means[c].push(m / rate);
            errs[c].push(e / rate);
        }
    }
    let combine = |m: &[f64], e: &[f64]| Estimate {
        value: m.iter().sum::<f64>() / m.len() as f64,
        err: e.iter().map(|x| x * x).sum::<f64>().sqrt() / e.len() as f64,
    };
    let n = names.len();
    Ok(Some(SteadyPoint {
        rate,
        viscosity: combine(&means[n], &errs[n]),
        parts: names.into_iter().enumerate().map(|(c, name)| (name, combine(&means[c], &errs[c]))).collect(),
    }))
}

/// G(t) as (t, G) pairs.
type Relaxation = Vec<(f64, f64)>;

/// What a Green–Kubo replica has recorded: the correlator of the block in progress and the
/// G(t) of the blocks finished.
#[derive(Serialize, Deserialize)]
struct GkRecord {
    correlator: MultiTau,
    in_block: u64,
    blocks: Vec<Relaxation>,
}

/// Green–Kubo: the mean G(t) over all blocks and replicas, and η per block; None when
/// `budget` ran out. Each replica's blocks are kept in `gk_rR.json` once it has finished.
fn green_kubo(
    config: &Config,
    protocol: &Protocol,
    out: &Path,
    budget: &mut StepBudget,
) -> Result<Option<(Relaxation, Vec<f64>)>> {
    let dt = config.run.dt;
    let mut etas = Vec::new();
    let mut g_mean: Vec<(f64, f64)> = Vec::new();
    let mut count = 0.0;
    let block_steps = ((protocol.duration / protocol.gk_blocks as f64 / dt).round() as u64).max(1);
    // Enough levels (p = 16, m = 2) to reach t_max.
    let levels = ((protocol.gk_t_max / dt / 16.0).max(1.0).log2().ceil() as usize + 2).max(2);
    let fresh = || GkRecord { correlator: MultiTau::new(16, 2, levels, 3), in_block: 0, blocks: Vec::new() };
    for r in 0..protocol.replicas {
        let done = out.join(format!("gk_r{r}.json"));
        let eq = (protocol.equilibration / dt).round() as u64;
        let steps = block_steps * protocol.gk_blocks as u64;
        let unit = Unit { replica: r, eq, steps, every: 1, shear: Shear::None };
        let sample = |rec: &mut GkRecord, s: &RunState| {
            let b = &s.bio;
            let (volume, kt) = (b.sim.bx().volume(), b.sim.dpd().kt());
            let p = b.sim.thermo().pressure_tensor().0;
            rec.correlator.add(&[p[3], p[4], p[5]]);
            rec.in_block += 1;
            if rec.in_block == block_steps {
                let c = std::mem::replace(&mut rec.correlator, fresh().correlator);
                rec.blocks.push(c.result().into_iter().map(|(lag, v)| (lag * dt, v * volume / kt)).collect());
                rec.in_block = 0;
            }
        };
        let blocks: Option<Vec<Relaxation>> = finished_or_run(
            &done,
            |text| Ok(serde_json::from_str(text)?),
            |blocks| Ok(serde_json::to_string(blocks)?),
            |ckpt| Ok(measure(config, &unit, fresh(), sample, ckpt, budget)?.map(|rec| rec.blocks)),
        )?;
        let Some(blocks) = blocks else { return Ok(None) };
        for g in &blocks {
            etas.push(integral(g, protocol.gk_t_max));
            if g_mean.is_empty() {
                g_mean = g.iter().map(|&(t, _)| (t, 0.0)).collect();
            }
            for (a, b) in g_mean.iter_mut().zip(g) {
                a.1 += b.1;
            }
            count += 1.0;
        }
    }
    for a in &mut g_mean {
        a.1 /= count;
    }
    Ok(Some((g_mean, etas)))
}

/// Writes `out`'s `config.toml`, `protocol.toml` and `version.json`, or checks that `out`
/// already holds this same measurement (whose finished replicas and checkpoints are then used;
/// true) and refuses a different one.
pub fn prepare(config: &Config, protocol: &Protocol, out: &Path) -> Result<bool> {
    let files = [("config.toml", config.documented_toml()), ("protocol.toml", protocol.to_toml()?)];
    if out.join("protocol.toml").exists() {
        for (name, text) in &files {
            let old = std::fs::read_to_string(out.join(name)).unwrap_or_default();
            if &old != text {
                bail!(
                    "{} holds a different measurement (its {name} differs from this one); choose another --out",
                    out.display()
                );
            }
        }
        return Ok(true);
    }
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    write_version(out, None)?;
    for (name, text) in &files {
        write_atomic(&out.join(name), text)?;
    }
    Ok(false)
}

/// Runs the protocol on the model of `config`, writes CSV tables (and the raw stress series)
/// into `out`, and returns the summary (also written as `summary.json`).
///
/// Rerunning it on the same `out` continues an interrupted measurement: finished replicas are
/// read back from their stress series, an unfinished one continues from its checkpoint
/// (written every `run.checkpoint_every`), and the result is the same, bit for bit, as that
/// of a measurement never interrupted. `stop_after` stops after that many steps as a kill
/// would (testing), returning None.
pub fn run(config: &Config, protocol: &Protocol, out: &Path, stop_after: Option<u64>) -> Result<Option<Summary>> {
    config.validate()?;
    protocol.validate()?;
    prepare(config, protocol, out)?;
    let mut budget = StepBudget(stop_after);
    let clock = std::time::Instant::now();
    let mut summary = Summary {
        protocol: protocol.clone(),
        oscillatory: Vec::new(),
        steady: Vec::new(),
        green_kubo_viscosity: None,
        green_kubo_moduli: Vec::new(),
        wall_s: 0.0,
    };
    match protocol.mode {
        Mode::Amplitude | Mode::Frequency => {
            let points: Vec<(f64, f64)> = if protocol.mode == Mode::Amplitude {
                protocol.amplitudes.iter().map(|&a| (protocol.omega, a)).collect()
            } else {
                protocol.omegas.iter().map(|&w| (w, protocol.amplitude)).collect()
            };
            for (k, &(omega, amplitude)) in points.iter().enumerate() {
                let label = format!("p{k}");
                let Some(p) = oscillatory_point(config, protocol, (omega, amplitude), out, &label, &mut budget)? else {
                    return Ok(None);
                };
                summary.oscillatory.push(p);
                write_atomic(&out.join("moduli.csv"), &rheology::moduli_csv(&summary.oscillatory))?;
            }
        }
        Mode::Steady => {
            for &rate in &protocol.rates {
                let Some(p) = steady_point(config, protocol, rate, out, &mut budget)? else { return Ok(None) };
                summary.steady.push(p);
                write_atomic(&out.join("viscosity.csv"), &rheology::viscosity_csv(&summary.steady))?;
            }
        }
        Mode::GreenKubo => {
            let Some((g, etas)) = green_kubo(config, protocol, out, &mut budget)? else { return Ok(None) };
            write_atomic(&out.join("relaxation.csv"), &rheology::relaxation_csv(&g))?;
            summary.green_kubo_viscosity = Some(pooled(&etas));
            for &w in &protocol.omegas {
                let (gs, gl) = moduli_from_relaxation(&g, w, protocol.gk_t_max);
                summary.green_kubo_moduli.push((w, gs, gl));
            }
            write_atomic(&out.join("gk_moduli.csv"), &rheology::gk_moduli_csv(&summary.green_kubo_moduli))?;
        }
    }
    summary.wall_s = clock.elapsed().as_secs_f64();
    write_atomic(&out.join("summary.json"), &serde_json::to_string_pretty(&summary)?)?;
    Ok(Some(summary))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A small biofilm (one bacterium, four chains) under oscillatory shear with the kinetics
    /// running: the moduli of the stress parts add up to those of the total (the projection is
    /// linear, so a part left out of the bookkeeping would show), crosslinks exist, and the
    /// tables are written.
    #[test]
    fn part_moduli_add_up_to_the_total() {
        let mut config = Config { run: crate::config::Run::classic(), ..Config::default() };
        config.bx.length = 10.0;
        config.bacteria.count = 1;
        config.polymers.chains = 4;
        config.polymers.length = 20;
        config.run.threads = 2;
        let protocol = Protocol {
            omegas: vec![2.0],
            amplitude: 0.1,
            cycles: 3,
            discard_cycles: 1,
            equilibration: 2.0,
            ..Protocol::default()
        };
        let out = std::env::temp_dir().join(format!("biofilm-rheo-test-{}", std::process::id()));
        let s = run(&config, &protocol, &out, None).unwrap().unwrap();
        let p = &s.oscillatory[0];
        let (sum_s, sum_l): (f64, f64) =
            p.parts.iter().fold((0.0, 0.0), |a, (_, g1, g2)| (a.0 + g1.value, a.1 + g2.value));
        assert!((sum_s - p.storage.value).abs() < 1e-9 * (1.0 + p.storage.value.abs()), "{sum_s} vs {:?}", p.storage);
        assert!((sum_l - p.loss.value).abs() < 1e-9 * (1.0 + p.loss.value.abs()), "{sum_l} vs {:?}", p.loss);
        assert!(p.crosslinks.0 + p.crosslinks.1 > 0.0, "no crosslinks formed");
        let table = std::fs::read_to_string(out.join("moduli.csv")).unwrap();
        assert_eq!(table.lines().count(), 2);
        assert!(table.starts_with("omega,gamma0,g_storage,") && table.contains("g_loss_crosslink_pb"));
        std::fs::remove_dir_all(&out).unwrap();
    }
}
