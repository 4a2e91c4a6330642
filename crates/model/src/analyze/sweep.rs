//! The two-channel study of a sweep directory. Groups its points by everything the two-channel
//! model does not take as input (K_CL, scheme, τ_G, E_a, the crosslink bond and any other grid key), fits each group
//! that scans r, tests the paper's claims on the replica means ([`biofilm_analysis::claims`]),
//! tabulates the crosslink lifetimes per channel, and writes plots, `sweep-analysis.json` and
//! `report.md`.

use crate::config::Config;
use crate::files::sweep_tables::{PointMeans, Points, quantity};
use crate::files::write_atomic;
use crate::files::{events, timeseries, variant_name};
use crate::sweep::{self, Sweep};
use anyhow::{Context, Result};
use biofilm_analysis::claims::{self, Group, PointRow, SweepAnalysis, X_ERROR_FLOOR};
use biofilm_analysis::fit::{FitOptions, TwoChannelFit, fit_two_channel, plot_two_channel, two_channel_x};
use biofilm_analysis::fit_input::FitInput;
use biofilm_analysis::lifetimes;
use biofilm_analysis::plot::{self, ErrorSeries, Series};
use biofilm_analysis::table::Table;
use std::fs;
use std::path::{Path, PathBuf};

/// Grid keys that are the fit's inputs (or set the group columns), so never group by them.
const INPUT_KEYS: [&str; 8] = [
    "bacteria.sticky_fraction",
    "crosslinks.e_pp",
    "crosslinks.e_pb",
    "crosslinks.k",
    "crosslinks.scheme",
    "crosslinks.tau_g",
    "crosslinks.e_a",
    "case",
];

/// The settings that name a group: (column, value).
type Settings = Vec<(String, String)>;

/// Mean lifetimes per channel (p–p, p–b) of one run with their errors (exponential MLE: observed
/// time / breaks, error τ/√breaks): from its `events.csv`, or, where that was not kept (a sweep
/// carried between machines keeps each run's summary and time series only), from the lifetimes
/// its `summary.json` recorded by the same computation.
fn run_lifetimes(run: &Path, config: &Config) -> Result<[Option<(f64, f64)>; 2]> {
    let log = run.join("events.csv");
    let means: Vec<Option<(f64, f64)>> = if log.exists() {
        let last = timeseries::read(&run.join("timeseries.csv"))?.last().map_or(0.0, |r| r.time);
        let by = super::run_lifetimes(&events::read(&log)?, config, last)?;
        ["pp", "pb"]
            .iter()
            .map(|ch| {
                by.get(*ch).map(|s| lifetimes::summarize(&s.lifetimes).mean_exponential).map(|v| (v.value, v.stderr))
            })
            .collect()
    } else {
        let path = run.join("summary.json");
        let text = fs::read_to_string(&path).with_context(|| format!("reading {} (no events.csv)", path.display()))?;
        let summary: serde_json::Value =
            serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
        let lt = summary.get("lifetimes").with_context(|| {
            format!("{} has no lifetimes and {} is missing: the run predates them", path.display(), log.display())
        })?;
        ["pp", "pb"]
            .iter()
            .map(|ch| {
                let m = &lt[*ch]["summary"]["mean_exponential"];
                m["value"].as_f64().zip(m["stderr"].as_f64())
            })
            .collect()
    };
    let finite = |v: Option<(f64, f64)>| v.filter(|(m, _)| m.is_finite());
    Ok([finite(means[0]), finite(means[1])])
}

/// Analyses the sweep in `dir` (collecting its finished runs into its tables first), writing
/// into `out`; returns the path of `report.md`.
pub fn sweep_dir(dir: &Path, out: &Path) -> Result<PathBuf> {
    let s = Sweep::from_file(&dir.join("sweep.toml"))?;
    let finished = sweep::collect(&s, dir)?;
    fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let points = Points::read(&dir.join("points.csv"))?;
    let extra: Vec<String> =
        s.axes.iter().map(|a| a.key.clone()).filter(|k| !INPUT_KEYS.contains(&k.as_str())).collect();
    // Group the points by the settings outside the model's inputs, as `points.csv` writes them.
    let mut groups: Vec<(Settings, Vec<&PointMeans>)> = Vec::new();
    for row in &points.rows {
        let m = &row.model;
        let mut key: Settings = vec![
            ("k_cl".into(), m.k_cl.to_string()),
            ("scheme".into(), variant_name(m.scheme)),
            ("tau_g".into(), m.tau_g.to_string()),
            ("e_a".into(), m.e_a.to_string()),
            ("bond".into(), variant_name(m.bond)),
        ];
        for k in &extra {
            let v = points.axis(row, k).with_context(|| format!("points.csv has no column {k}"))?;
            key.push((k.clone(), v.to_string()));
        }
        match groups.iter_mut().find(|g| g.0 == key) {
            Some(g) => g.1.push(row),
            None => groups.push((key, vec![row])),
        }
    }
    // A group's label names only the settings that differ between groups.
    let varies = |i: usize| groups.iter().any(|g| g.0[i].1 != groups[0].0[i].1);
    let mut results = Vec::new();
    for (settings, rows) in &groups {
        let shown: Vec<String> =
            settings.iter().enumerate().filter(|(i, _)| varies(*i)).map(|(_, (k, v))| format!("{k}={v}")).collect();
        let label = if shown.is_empty() { "all points".to_string() } else { shown.join(" ") };
        let mut prows = Vec::new();
        for row in rows {
            // Lifetimes of this point's finished replicas.
            let mut lt = [Vec::new(), Vec::new()];
            for job in s.jobs(dir, Some(row.point))? {
                if job.dir.join("summary.json").exists() {
                    let [pp, pb] = run_lifetimes(&job.dir, &job.config)?;
                    lt[0].extend(pp);
                    lt[1].extend(pb);
                }
            }
            let q = |name: &str| quantity(&row.means, name);
            prows.push(PointRow {
                point: row.point,
                r: row.model.r,
                e_pp: row.model.e_pp,
                e_pb: row.model.e_pb,
                x: q("x"),
                y: q("y"),
                n_pp: q("n_pp"),
                n_pb: q("n_pb"),
                replicas: row.replicas,
                steady_replicas: row.steady_replicas,
                steady_point: row.steady(),
                lifetime_pp: (!lt[0].is_empty()).then(|| sweep::replica_mean(&lt[0])),
                lifetime_pb: (!lt[1].is_empty()).then(|| sweep::replica_mean(&lt[1])),
            });
        }
        prows.sort_by(|a, b| a.r.total_cmp(&b.r).then(a.e_pp.total_cmp(&b.e_pp)).then(a.e_pb.total_cmp(&b.e_pb)));
        let (fit, fit_error) = match fit_group(&prows, out, results.len()) {
            Ok(f) => (Some(f), None),
            Err(e) => (None, Some(format!("{e:#}"))),
        };
        let claims = claims::group_claims(&prows, fit.as_ref());
        results.push(Group { label, settings: settings.clone(), points: prows, fit, fit_error, claims });
    }
    let claims = claims::stiffness_claims(&results);
    plot_groups(&results, out)?;
    let analysis =
        SweepAnalysis { sweep: dir.display().to_string(), groups: results, claims, x_error_floor: X_ERROR_FLOOR };
    write_atomic(&out.join("sweep-analysis.json"), &serde_json::to_string_pretty(&analysis)?)?;
    let md = out.join("report.md");
    write_atomic(&md, &claims::markdown(&analysis, finished, s.n_points() * s.replicas))?;
    Ok(md)
}

/// The fit of one group's points (replica means; x_err floored at one crosslink).
fn fit_group(rows: &[PointRow], out: &Path, index: usize) -> Result<TwoChannelFit> {
    let name = format!("group {index}");
    let mut table = Table::new(&name, ["r", "x", "x_err", "e_pp", "e_pb"].map(String::from).to_vec());
    for p in rows.iter().filter(|p| p.r > 0.0) {
        let floor = 1.0 / (p.n_pp.0 + p.n_pb.0).max(1.0);
        table.push(&[p.r, p.x.0, p.x.1.max(floor), p.e_pp, p.e_pb].map(|v| v.to_string()));
    }
    let input = FitInput::parse(&name, &table.to_csv())?;
    input.require_points(3)?;
    let fit = fit_two_channel(&input.points, &FitOptions { bootstrap: 1000, seed: 1, ..FitOptions::default() })?;
    for ext in ["png", "svg"] {
        plot_two_channel(&out.join(format!("fit-group{index}.{ext}")), &input.points, &fit)?;
    }
    Ok(fit)
}

/// x(r) and y(r) of every group on one figure, with the free-r0 fits.
fn plot_groups(groups: &[Group], out: &Path) -> Result<()> {
    for (name, is_x) in [("x_of_r", true), ("y_of_r", false)] {
        let mut data = Vec::new();
        let mut models = Vec::new();
        for g in groups {
            let pairs = claims::energy_pairs(&g.points);
            for &(e_pp, e_pb) in &pairs {
                let label = if pairs.len() > 1 { format!("{} E={e_pp}/{e_pb}", g.label) } else { g.label.clone() };
                let pts: Vec<(f64, f64, f64)> = g
                    .points
                    .iter()
                    .filter(|p| p.e_pp == e_pp && p.e_pb == e_pb)
                    .map(|p| {
                        let v = if is_x { p.x } else { p.y };
                        (p.r, v.0, if v.1.is_finite() { v.1 } else { 0.0 })
                    })
                    .collect();
                data.push(ErrorSeries { name: label.clone(), points: pts });
                if let Some(v) = g.fit.as_ref().and_then(|f| f.free_r0.as_ref()) {
                    let t = v.theta();
                    let curve = (1..=100)
                        .map(|i| {
                            let r = i as f64 / 100.0;
                            let x = two_channel_x(t[0], t[1], t[2], e_pp, e_pb, r);
                            (r, if is_x { x } else { 1.0 - x })
                        })
                        .collect();
                    models.push(Series { name: format!("fit {label}"), points: curve });
                }
            }
        }
        let (title, y) = if is_x { ("p–p fraction x(r)", "x") } else { ("p–b fraction y(r)", "y") };
        plot::scatter_with_models(&out.join(name), title, "sticky fraction r", y, &data, &models)?;
    }
    Ok(())
}
