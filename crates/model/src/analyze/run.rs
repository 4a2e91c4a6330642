//! The analysis of one run directory.

use crate::config::Config;
use crate::files::write_atomic;
use crate::files::{events, timeseries, trajectory};
use crate::operations::CrosslinkUpdater;
use crate::runner::steady_state;
use anyhow::{Context, Result, bail};
use biofilm_analysis::lifetimes;
use biofilm_analysis::network;
use biofilm_analysis::plot::{self, Series};
use biofilm_analysis::report::{ChannelReport, Figure, NetworkReport, PlateauRow, RunReport};
use biofilm_analysis::table::Table;
use std::fs;
use std::path::{Path, PathBuf};

/// Analyses the run in `dir` into `out`: `analysis.json`, `report.md`, a survival table per
/// channel and the figures; returns the path of `report.md`. The plateau values are the run's
/// steady state ([`steady_state`]); the lifetimes come from `events.csv`, censored at
/// [`CrosslinkUpdater::observation_end`]; the network is that of the last frame of `trajectory.gsd`, checked
/// against the time series at its step.
pub fn run_dir(dir: &Path, out: &Path) -> Result<PathBuf> {
    for f in ["timeseries.csv", "events.csv", "config.toml"] {
        if !dir.join(f).exists() {
            bail!("{} is not a run directory: it has no {f}", dir.display());
        }
    }
    fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let config_path = dir.join("config.toml");
    let config = Config::from_stored_toml(&fs::read_to_string(&config_path)?)
        .with_context(|| format!("in {}", config_path.display()))?;
    let mut notes = Vec::new();

    // Plateau values: the run's steady state, found as `summary.json` finds it.
    let rows = timeseries::read(&dir.join("timeseries.csv"))?;
    let steady = steady_state(dir, config.run.equilibration)?;
    let window = rows.iter().filter(|r| r.time >= steady.from_time - 1e-9).count();
    let plateau_window = format!(
        "{}; errors corrected for autocorrelation (statistical inefficiency g). Steady state reached: {} ({})",
        steady.window, steady.reached, steady.test
    );
    if !steady.reached {
        notes.push(format!(
            "the run's own steady-state test failed; with {:.0} and {:.0} effective samples of N_pp and N_pb in the \
             window it fails stationary series often too (about half of them once the correlation time is 1/20 of \
             production): replicas run as a sweep get a drift test that needs no correlation time (points.csv, \
             steady_point)",
            steady.n_pp.n_eff, steady.n_pb.n_eff
        ));
    }
    let plateau = [
        ("n_pp", &steady.n_pp),
        ("n_pb", &steady.n_pb),
        ("x", &steady.x),
        ("y", &steady.y),
        ("rg", &steady.rg),
        ("anchored_bacteria", &steady.anchored_bacteria),
    ]
    .into_iter()
    .map(|(name, p)| PlateauRow { name: name.into(), mean: p.mean, stderr: p.stderr, samples: window })
    .collect::<Vec<_>>();

    // Lifetimes.
    let events = events::read(&dir.join("events.csv"))?;
    let last = rows.last().map_or(0.0, |r| r.time);
    let end = CrosslinkUpdater::observation_end(&config, last)?;
    let by_channel = super::run_lifetimes(&events, &config, last)?;
    let mut channels = Vec::new();
    let mut curves = Vec::new();
    let mut references = Vec::new();
    for (channel, set) in &by_channel {
        let curve = lifetimes::kaplan_meier(&set.lifetimes);
        let summary = lifetimes::summarize(&set.lifetimes);
        let file = format!("survival_{channel}.csv");
        let mut csv = Table::new(&file, ["t", "survival", "stderr", "at_risk", "breaks"].map(String::from).to_vec());
        for p in &curve {
            csv.push(&[
                p.t.to_string(),
                p.survival.to_string(),
                p.stderr.to_string(),
                p.at_risk.to_string(),
                p.breaks.to_string(),
            ]);
        }
        write_atomic(&out.join(&file), &csv.to_csv())?;
        curves.push(Series { name: channel.clone(), points: curve.iter().map(|p| (p.t, p.survival)).collect() });
        // The exponential law of the MLE mean, down to the lowest survival measured.
        let mean = summary.mean_exponential.value;
        let lowest = curve.iter().map(|p| p.survival).filter(|&s| s > 0.0).fold(1.0, f64::min);
        let t_max = summary.restricted_to.min(-mean * lowest.ln());
        references.push(Series {
            name: format!("{channel}: exp(−t/{mean:.3})"),
            points: if mean.is_finite() && mean > 0.0 {
                (0..=50).map(|k| k as f64 * t_max / 50.0).map(|t| (t, (-t / mean).exp())).collect()
            } else {
                Vec::new()
            },
        });
        channels.push(ChannelReport {
            channel: channel.clone(),
            summary,
            forced: set.forced,
            unmatched_breaks: set.unmatched_breaks,
            flickers: set.flickers,
            survival_table: file,
        });
    }

    // Network of the last frame.
    let gsd_path = dir.join("trajectory.gsd");
    let network = if gsd_path.exists() {
        let (step, net) = trajectory::last_frame_network(&gsd_path)?;
        let summary = network::analyze(&net).with_context(|| format!("network of {}", gsd_path.display()))?;
        let check = rows.iter().find(|r| r.step == step).map(|r| {
            let ok = summary.crosslinks_pp == r.n_pp
                && summary.crosslinks_pb == r.n_pb
                && summary.anchored_bacteria == r.anchored_bacteria;
            format!(
                "timeseries.csv at step {step}: N_pp {}, N_pb {}, anchored {} ({})",
                r.n_pp,
                r.n_pb,
                r.anchored_bacteria,
                if ok { "agrees" } else { "DISAGREES" }
            )
        });
        Some(NetworkReport { step, time: step as f64 * config.run.dt, summary, check })
    } else {
        notes.push("no trajectory.gsd: no network analysis".into());
        None
    };

    // What is inside the bacteria, frame by frame, and the solvent around them.
    let mut surface_figure = false;
    if gsd_path.exists() && config.bacteria.count > 0 {
        let b = &config.bacteria;
        let contents = trajectory::bacteria_contents(&gsd_path, b.radius, b.length)?;
        let mut csv = Table::new("bacteria.csv", ["step", "time", "inside"].map(String::from).to_vec());
        for c in &contents {
            csv.push(&[c.step.to_string(), (c.step as f64 * config.run.dt).to_string(), c.inside.to_string()]);
        }
        write_atomic(&out.join("bacteria.csv"), &csv.to_csv())?;
        let profile = surface_density(&contents, &config);
        let mut csv = Table::new("surface_density.csv", ["s", "density", "stderr"].map(String::from).to_vec());
        for (s, rho, err) in &profile {
            csv.push(&[s.to_string(), rho.to_string(), err.to_string()]);
        }
        write_atomic(&out.join("surface_density.csv"), &csv.to_csv())?;
        let line = Series { name: "solvent".into(), points: profile.iter().map(|&(s, rho, _)| (s, rho)).collect() };
        plot::lines(
            &out.join("surface_density"),
            "Solvent around the bacteria",
            "distance from the shell's surface s = d − R (rc)",
            "number density (per rc³)",
            &[line],
        )?;
        surface_figure = true;
        let most = contents.iter().map(|c| c.inside).max().unwrap_or(0);
        let last = contents.last().map_or(0, |c| c.inside);
        notes.push(format!(
            "solvent and polymer beads inside the bacteria (deeper than 0.5 rc below a shell's surface; bacteria.csv): \
             {last} in the last of {} frames, at most {most} (bacteria.core = {:?}); the solvent's density against the \
             distance from a bacterium's surface is in surface_density.csv",
            contents.len(),
            b.core
        ));
    }

    // Figures.
    let mut figures = Vec::new();
    let column_series = |label: &str, value: fn(&timeseries::Row) -> f64| Series {
        name: label.into(),
        points: rows.iter().map(|r| (r.time, value(r))).collect(),
    };
    if !rows.is_empty() {
        let counts = [column_series("N_pp", |r| r.n_pp as f64), column_series("N_pb", |r| r.n_pb as f64)];
        plot::time_series(&out.join("crosslinks"), "Crosslinks", "number of crosslinks", &counts)?;
        figures.push(Figure { caption: "Crosslink numbers N_pp(t), N_pb(t)".into(), png: "crosslinks.png".into() });
        plot::time_series(&out.join("rg"), "Chain radius of gyration", "Rg (rc)", &[column_series("Rg", |r| r.rg)])?;
        figures.push(Figure { caption: "Mean chain radius of gyration Rg(t)".into(), png: "rg.png".into() });
    }
    if curves.iter().any(|c| c.points.len() > 1) {
        plot::survival_curves(&out.join("survival"), "Crosslink survival (Kaplan–Meier)", &curves, &references)?;
        figures.push(Figure {
            caption: "Kaplan–Meier survival per channel, with the exponential law of the MLE mean".into(),
            png: "survival.png".into(),
        });
    } else {
        notes.push("no crosslink broke: no survival plot".into());
    }
    if surface_figure {
        figures.push(Figure {
            caption: "Solvent density against the distance from a bacterium's surface, mean over the frames".into(),
            png: "surface_density.png".into(),
        });
    }

    let report = RunReport {
        run: dir.display().to_string(),
        plateau_window,
        plateau,
        lifetimes_end: end,
        lifetimes: channels,
        network,
        figures,
        notes,
    };
    write_atomic(&out.join("analysis.json"), &serde_json::to_string_pretty(&report)?)?;
    let md = out.join("report.md");
    write_atomic(&md, &report.markdown())?;
    Ok(md)
}

/// The solvent's number density against the signed distance s = d − R from a bacterium's
/// surface, as (bin centre s (rc), density, standard error): the mean over the frames of each
/// frame's count in the bin over the bin's volume around all the bacteria
/// (π (e₁² − e₀²) Lc + 4/3 π (e₁³ − e₀³) each, e the distance from the axis), with its error
/// over the frames.
fn surface_density(contents: &[trajectory::BacteriaContents], config: &Config) -> Vec<(f64, f64, f64)> {
    use std::f64::consts::PI;
    let b = &config.bacteria;
    let width = trajectory::SURFACE_PROFILE_BIN;
    let bins = contents.first().map_or(0, |c| c.solvent_by_distance.len());
    let mut out = Vec::with_capacity(bins);
    for k in 0..bins {
        let (e0, e1) = (k as f64 * width, (k + 1) as f64 * width);
        let volume =
            b.count as f64 * (PI * (e1 * e1 - e0 * e0) * b.length + 4.0 / 3.0 * PI * (e1.powi(3) - e0.powi(3)));
        let rho: Vec<f64> = contents.iter().map(|c| c.solvent_by_distance[k] as f64 / volume).collect();
        let n = rho.len() as f64;
        let mean = rho.iter().sum::<f64>() / n;
        let var = if n > 1.0 { rho.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0) } else { 0.0 };
        out.push((0.5 * (e0 + e1) - b.radius, mean, (var / n).sqrt()));
    }
    out
}
