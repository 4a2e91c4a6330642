//! `biofilm run` and `biofilm config`: run the model from a TOML file (or a preset) and write
//! everything a study needs into one directory.

use anyhow::{Context, Result, bail};
use biofilm_model::biofilm::{Biofilm, Observables};
use biofilm_model::builder;
use biofilm_model::config::Config;
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use serde::Serialize;
use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Arguments of `biofilm config`.
#[derive(Args, Debug)]
pub struct ConfigArgs {
    /// Preset to print (`default` or `paper`).
    #[arg(long, default_value = "default")]
    preset: String,
}

/// Arguments of `biofilm run`.
#[derive(Args, Debug)]
pub struct RunArgs {
    /// TOML configuration (missing keys take the defaults); without it the preset runs.
    config: Option<PathBuf>,
    /// Preset used when no CONFIG is given (`default` or `paper`).
    #[arg(long, default_value = "default")]
    preset: String,
    /// Output directory.
    #[arg(long, default_value = "biofilm-run")]
    out: PathBuf,
    /// Hide the progress bar.
    #[arg(long)]
    quiet: bool,
}

/// Prints the documented configuration.
pub fn config(args: &ConfigArgs) -> Result<()> {
    print!("{}", Config::preset(&args.preset)?.documented_toml());
    Ok(())
}

/// Writes `text` to `path` atomically (temporary file, then rename).
fn write_atomic(path: &Path, text: &str) -> Result<()> {
    let tmp = path.with_extension("tmp");
    fs::write(&tmp, text).with_context(|| format!("writing {}", tmp.display()))?;
    fs::rename(&tmp, path).with_context(|| format!("renaming to {}", path.display()))?;
    Ok(())
}

/// Mean and standard error from `blocks` block averages.
fn block_stats(x: &[f64], blocks: usize) -> (f64, f64) {
    let len = x.len() / blocks;
    if len == 0 {
        let m = x.iter().sum::<f64>() / x.len().max(1) as f64;
        return (m, f64::NAN);
    }
    let b: Vec<f64> = (0..blocks).map(|k| x[k * len..(k + 1) * len].iter().sum::<f64>() / len as f64).collect();
    let m = b.iter().sum::<f64>() / blocks as f64;
    let v = b.iter().map(|y| (y - m).powi(2)).sum::<f64>() / (blocks - 1) as f64;
    (m, (v / blocks as f64).sqrt())
}

#[derive(Serialize)]
struct Plateau {
    mean: f64,
    stderr: f64,
}

#[derive(Serialize)]
struct Summary {
    version: &'static str,
    build: builder::BuildReport,
    steps: u64,
    wall_s: f64,
    kinetics_fraction_of_wall: f64,
    atom_steps_per_s: f64,
    plateau_window: String,
    steady_state: bool,
    steady_state_test: String,
    n_pp: Plateau,
    n_pb: Plateau,
    x: Plateau,
    y: Plateau,
    rg: Plateau,
    anchored_bacteria: Plateau,
    temperature: Plateau,
    events_created: usize,
    events_broken: usize,
    events_forced: usize,
}

const CSV_HEADER: &str =
    "step,time,temperature,pressure,e_pair,e_backbone,e_crosslink,n_pp,n_pb,x,y,rg,anchored_bacteria";

fn csv_row(o: &Observables) -> String {
    format!(
        "{},{:.4},{:.6},{:.6},{:.6},{:.6},{:.6},{},{},{:.6},{:.6},{:.6},{}",
        o.step,
        o.time,
        o.temperature,
        o.pressure,
        o.e_pair,
        o.e_backbone,
        o.e_crosslink,
        o.n_pp,
        o.n_pb,
        o.x,
        o.y,
        o.rg,
        o.anchored_bacteria
    )
}

/// Runs the model and writes the output directory.
pub fn run(args: &RunArgs) -> Result<()> {
    let config = match &args.config {
        Some(path) => {
            let text = fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
            Config::from_toml(&text).with_context(|| format!("in {}", path.display()))?
        }
        None => Config::preset(&args.preset)?,
    };
    let out = &args.out;
    if out.join("summary.json").exists() {
        bail!("{} already holds a finished run (summary.json); choose another --out", out.display());
    }
    fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    write_atomic(&out.join("config.toml"), &config.documented_toml())?;
    write_atomic(
        &out.join("version.json"),
        &serde_json::to_string_pretty(
            &serde_json::json!({ "program": "biofilm", "version": env!("CARGO_PKG_VERSION") }),
        )?,
    )?;
    let built = builder::build(&config)?;
    let report = built.report.clone();
    eprintln!(
        "built {} beads: {} solvent, {} polymer, {} shell ({} sticky); bacteria fill {:.1} % of the box",
        report.n_beads,
        report.n_solvent,
        report.n_polymer,
        report.n_shell,
        report.n_sticky,
        100.0 * report.bacteria_volume_fraction
    );
    let mut bio = Biofilm::new(&config, built)?;
    let n_eq = config.steps("run.equilibration", config.run.equilibration)?;
    let n_prod = config.steps("run.production", config.run.production)?;
    let every = config.steps("run.thermo_every", config.run.thermo_every)?.max(1);
    let n_g = config.steps("crosslinks.tau_g", config.crosslinks.tau_g)?.max(1);
    let mut series = fs::File::create(out.join("timeseries.csv"))?;
    writeln!(series, "{CSV_HEADER}")?;
    let mut events_log = fs::File::create(out.join("events.csv"))?;
    writeln!(events_log, "time,kind,channel,a,b,length")?;
    let mut trajectory = biofilm_engine::gsd::GsdWriter::create(
        out.join("trajectory.gsd"),
        concat!("biofilm ", env!("CARGO_PKG_VERSION")),
    )?;
    let frame_every = config.steps("run.trajectory_every", config.run.trajectory_every)?.max(1);
    trajectory.write_frame(0, &bio.sim.system, &builder::bond_types::NAMES)?;
    let bar = if args.quiet { ProgressBar::hidden() } else { ProgressBar::new(n_eq + n_prod) };
    bar.set_style(ProgressStyle::with_template("{elapsed_precise} [{bar:40}] {pos}/{len} steps (eta {eta}) {msg}")?);
    let start = Instant::now();
    let mut production: Vec<Observables> = Vec::new();
    let (mut created, mut broken, mut forced) = (0, 0, 0);
    let mut kinetics_wall = 0.0;
    for k in 1..=n_eq + n_prod {
        let sample = k % every == 0;
        bio.sim.advance(sample)?;
        if k > n_eq && (k - n_eq) % n_g == 0 {
            let t0 = bio.sim.time();
            let clock = Instant::now();
            let events = bio.update_crosslinks();
            kinetics_wall += clock.elapsed().as_secs_f64();
            for e in events {
                match e.kind {
                    biofilm_model::kinetics::EventKind::Create => created += 1,
                    biofilm_model::kinetics::EventKind::Break => broken += 1,
                    biofilm_model::kinetics::EventKind::Forced => forced += 1,
                }
                writeln!(
                    events_log,
                    "{:.4},{:?},{},{},{},{:.4}",
                    t0 + e.offset,
                    e.kind,
                    e.channel.name(),
                    e.a,
                    e.b,
                    e.length
                )?;
            }
        }
        if k % frame_every == 0 {
            trajectory.write_frame(bio.sim.step(), &bio.sim.system, &builder::bond_types::NAMES)?;
        }
        if sample {
            let o = bio.observables();
            writeln!(series, "{}", csv_row(&o))?;
            series.flush()?;
            bar.set_message(format!("N_pp {} N_pb {} T {:.3}", o.n_pp, o.n_pb, o.temperature));
            if k > n_eq {
                production.push(o);
            }
        }
        bar.inc(1);
    }
    bar.finish();
    events_log.flush()?;
    let wall = start.elapsed().as_secs_f64();
    // Plateau: the second half of production. Steady state: the means of its two quarters
    // agree within three combined standard errors for N_pp and N_pb.
    let half = &production[production.len() / 2..];
    let pick = |f: fn(&Observables) -> f64| half.iter().map(f).collect::<Vec<f64>>();
    let plateau = |f: fn(&Observables) -> f64| {
        let (mean, stderr) = block_stats(&pick(f), 10);
        Plateau { mean, stderr }
    };
    let quarters_agree = |f: fn(&Observables) -> f64| {
        let v = pick(f);
        let (a, b) = v.split_at(v.len() / 2);
        let ((ma, ea), (mb, eb)) = (block_stats(a, 5), block_stats(b, 5));
        ((ma - mb).abs() <= 3.0 * (ea * ea + eb * eb).sqrt(), format!("{ma:.1} ± {ea:.1} vs {mb:.1} ± {eb:.1}"))
    };
    let (pp_ok, pp_txt) = quarters_agree(|o| o.n_pp as f64);
    let (pb_ok, pb_txt) = quarters_agree(|o| o.n_pb as f64);
    let summary = Summary {
        version: env!("CARGO_PKG_VERSION"),
        build: report.clone(),
        steps: n_eq + n_prod,
        wall_s: wall,
        kinetics_fraction_of_wall: kinetics_wall / wall,
        atom_steps_per_s: report.n_beads as f64 * (n_eq + n_prod) as f64 / wall,
        plateau_window: format!("second half of production, t > {:.1} τ0", half.first().map(|o| o.time).unwrap_or(0.0)),
        steady_state: pp_ok && pb_ok,
        steady_state_test: format!(
            "third vs fourth quarter of production: N_pp {pp_txt}, N_pb {pb_txt} (agree within 3σ: {})",
            pp_ok && pb_ok
        ),
        n_pp: plateau(|o| o.n_pp as f64),
        n_pb: plateau(|o| o.n_pb as f64),
        x: plateau(|o| o.x),
        y: plateau(|o| o.y),
        rg: plateau(|o| o.rg),
        anchored_bacteria: plateau(|o| o.anchored_bacteria as f64),
        temperature: plateau(|o| o.temperature),
        events_created: created,
        events_broken: broken,
        events_forced: forced,
    };
    let text = serde_json::to_string_pretty(&summary)?;
    write_atomic(&out.join("summary.json"), &text)?;
    println!("{text}");
    Ok(())
}
