//! `biofilm rheo`: the thin command-line layer over [`biofilm_model::rheo`].

use crate::common::SimulationFlags;
use anyhow::{Context, Result};
use biofilm_analysis::plot::{self, ErrorSeries, Series};
use biofilm_model::config::Config;
use biofilm_model::files::rheology;
use biofilm_model::rheo::{self, Mode, Protocol};
use clap::{Args, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};
use std::time::Duration;

/// Measurement mode.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum ModeArg {
    /// Viscosity at each of `--rates`.
    Steady,
    /// G′, G″ at `--omega` for each of `--amplitudes` (linear regime).
    Amplitude,
    /// G′(ω), G″(ω) at `--amplitude` for each of `--omegas`.
    Frequency,
    /// G(t) from equilibrium stress fluctuations, η and G′, G″ from it.
    GreenKubo,
}

/// Arguments of `biofilm rheo`.
#[derive(Args, Debug)]
pub struct RheoArgs {
    /// Model TOML configuration (missing keys take the defaults); without it the preset.
    config: Option<PathBuf>,
    /// Preset used when no CONFIG is given (`default` or `paper`).
    #[arg(long, default_value = "default")]
    preset: String,
    /// Protocol TOML (the fields of `biofilm_model::rheo::Protocol`); flags below override it.
    #[arg(long)]
    protocol: Option<PathBuf>,
    /// Mode.
    #[arg(long, value_enum)]
    mode: Option<ModeArg>,
    /// Shear rates of the steady mode (comma-separated, 1/τ0).
    #[arg(long, value_delimiter = ',')]
    rates: Option<Vec<f64>>,
    /// Strain amplitude of the frequency sweep.
    #[arg(long)]
    amplitude: Option<f64>,
    /// Strain amplitudes of the amplitude sweep (comma-separated).
    #[arg(long, value_delimiter = ',')]
    amplitudes: Option<Vec<f64>>,
    /// Angular frequency of the amplitude sweep (1/τ0).
    #[arg(long)]
    omega: Option<f64>,
    /// Angular frequencies of the frequency sweep (comma-separated, 1/τ0).
    #[arg(long, value_delimiter = ',')]
    omegas: Option<Vec<f64>>,
    /// Cycles per oscillatory point (start-up cycles included).
    #[arg(long)]
    cycles: Option<usize>,
    /// Start-up cycles left out.
    #[arg(long)]
    discard_cycles: Option<usize>,
    /// Independent replicas per point.
    #[arg(long)]
    replicas: Option<usize>,
    /// Equilibration before the shear starts (τ0).
    #[arg(long)]
    equilibration: Option<f64>,
    /// Time per steady point / per Green–Kubo replica (τ0).
    #[arg(long)]
    duration: Option<f64>,
    /// Output directory. Rerunning the same command on it continues an interrupted
    /// measurement from its finished replicas and checkpoints (`run.checkpoint_every`).
    #[arg(long, default_value = "biofilm-rheo")]
    out: PathBuf,
    #[command(flatten)]
    flags: SimulationFlags,
}

/// Runs the measurement and prints its summary as JSON.
pub fn run(args: &RheoArgs) -> Result<()> {
    let config = match &args.config {
        Some(path) => {
            let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
            Config::from_toml(&text).with_context(|| format!("in {}", path.display()))?
        }
        None => Config::preset(&args.preset)?,
    };
    if !args.flags.no_memory_check {
        biofilm_model::memory::check(&config, 1)?;
    }
    let mut p = match &args.protocol {
        Some(path) => {
            let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
            Protocol::from_toml(&text).with_context(|| format!("in {}", path.display()))?
        }
        None => Protocol::default(),
    };
    if let Some(m) = args.mode {
        p.mode = match m {
            ModeArg::Steady => Mode::Steady,
            ModeArg::Amplitude => Mode::Amplitude,
            ModeArg::Frequency => Mode::Frequency,
            ModeArg::GreenKubo => Mode::GreenKubo,
        };
    }
    macro_rules! set {
        ($($f:ident),*) => { $(if let Some(v) = &args.$f { p.$f = v.clone(); })* };
    }
    set!(rates, amplitude, amplitudes, omega, omegas, cycles, discard_cycles, replicas, equilibration, duration);
    if rheo::prepare(&config, &p, &args.out)? {
        eprintln!(
            "{}: continuing the measurement there (finished replicas and checkpoints are kept)",
            args.out.display()
        );
    }
    let bar = if args.flags.quiet { ProgressBar::hidden() } else { ProgressBar::new_spinner() };
    bar.set_style(ProgressStyle::with_template("{elapsed_precise} {spinner} {msg}")?);
    bar.set_message(measuring(&p, &args.out));
    bar.enable_steady_tick(Duration::from_millis(200));
    let summary = rheo::run(&config, &p, &args.out, None);
    bar.finish_and_clear();
    let summary = summary?.expect("an unlimited measurement finishes");
    plot(&summary, &args.out)?;
    println!("{}", serde_json::to_string_pretty(&summary)?);
    Ok(())
}

/// What the spinner says while `p` measures into `out`: the mode, its points and replicas.
fn measuring(p: &Protocol, out: &Path) -> String {
    let count = |n: usize, what: &str| if n == 1 { format!("1 {what}") } else { format!("{n} {what}s") };
    let (mode, points) = match p.mode {
        Mode::Steady => ("steady shear", p.rates.len()),
        Mode::Amplitude => ("amplitude sweep", p.amplitudes.len()),
        Mode::Frequency => ("frequency sweep", p.omegas.len()),
        Mode::GreenKubo => ("Green–Kubo", 1),
    };
    let replicas = count(p.replicas, "replica");
    format!("{mode}: {} of {replicas} each, into {}", count(points, "point"), out.display())
}

/// The figures of a measurement (PNG and SVG): G′, G″ against ω or γ0 (total and the p–p and
/// p–b crosslink parts), η against γ̇, or G(t).
fn plot(s: &rheo::Summary, out: &Path) -> Result<()> {
    let bars = |name: &str, pts: Vec<(f64, f64, f64)>| ErrorSeries { name: name.into(), points: pts };
    if !s.oscillatory.is_empty() {
        let (x_label, file) = if s.protocol.mode == Mode::Amplitude {
            ("strain amplitude γ0", "moduli_vs_amplitude")
        } else {
            ("angular frequency ω (1/τ0)", "moduli_vs_omega")
        };
        let x = |p: &rheo::OscillatoryPoint| if s.protocol.mode == Mode::Amplitude { p.amplitude } else { p.omega };
        let mut data = vec![
            bars("G′", s.oscillatory.iter().map(|p| (x(p), p.storage.value, p.storage.err)).collect()),
            bars("G″", s.oscillatory.iter().map(|p| (x(p), p.loss.value, p.loss.err)).collect()),
        ];
        for (part, label) in [("crosslink_pp", "p–p"), ("crosslink_pb", "p–b")] {
            let pick = |p: &rheo::OscillatoryPoint| p.parts.iter().find(|q| q.0 == part).map(|q| (q.1, q.2));
            let pts: Vec<_> = s.oscillatory.iter().filter_map(|p| pick(p).map(|(g1, g2)| (x(p), g1, g2))).collect();
            data.push(bars(&format!("G′ {label}"), pts.iter().map(|(x, g1, _)| (*x, g1.value, g1.err)).collect()));
            data.push(bars(&format!("G″ {label}"), pts.iter().map(|(x, _, g2)| (*x, g2.value, g2.err)).collect()));
        }
        plot::scatter_with_models(
            &out.join(file),
            "Storage and loss moduli",
            x_label,
            "modulus (kBT/rc³)",
            &data,
            &[],
        )?;
    }
    if !s.steady.is_empty() {
        let data = [bars("η", s.steady.iter().map(|p| (p.rate, p.viscosity.value, p.viscosity.err)).collect())];
        plot::scatter_with_models(
            &out.join("viscosity"),
            "Steady-shear viscosity",
            "shear rate γ̇ (1/τ0)",
            "η",
            &data,
            &[],
        )?;
    }
    if s.green_kubo_viscosity.is_some() {
        let points = rheology::read_relaxation(&out.join("relaxation.csv"))?;
        plot::time_series(
            &out.join("relaxation"),
            "Stress relaxation G(t)",
            "G(t) (kBT/rc³)",
            &[Series { name: "G(t)".into(), points }],
        )?;
    }
    Ok(())
}
