//! `biofilm check-kinetics`: do a kinetics scheme's results depend on its update interval τ_G
//! or its barrier E_a? The review's main objection to the paper, answered with a sweep
//! (`studies/check-kinetics.toml`: both schemes, r = 0, 0.2, 0.7, τ_G ∈ {0.5, 2, 5} at E_a = 4 and
//! E_a ∈ {3, 4, 5} at τ_G = 2, equal physical time, replicas) and a χ² consistency test of the
//! replica means along each series.

use crate::config::Scheme;
use crate::files::sweep_tables::{PointMeans, quantity};
use crate::files::variant_name;
use anyhow::{Result, bail};
use biofilm_analysis::compare::{Consistency, Trend, consistency, trend};
use serde::Serialize;

/// The sweep the check runs.
pub const SPEC: &str = include_str!("../studies/check-kinetics.toml");

/// The quantities compared.
pub const QUANTITIES: [&str; 4] = ["x", "y", "n_pp", "n_pb"];

/// Significance level of one verdict; each of its per-r tests uses `ALPHA / (number of r)`
/// (Bonferroni), so that a scheme that does not depend on the setting passes with probability ≥ 95 %.
pub const ALPHA: f64 = 0.05;

/// One quantity along one series of settings (τ_G or E_a) at fixed scheme and r.
#[derive(Clone, Debug, Serialize)]
pub struct Series {
    /// The setting varied: `tau_g` or `e_a`.
    pub varied: &'static str,
    /// Its values, ascending.
    pub settings: Vec<f64>,
    /// Replica mean and standard error at each setting.
    pub values: Vec<(f64, f64)>,
    /// Replicas that reached a steady state, and replicas, at each setting.
    pub steady: Vec<(usize, usize)>,
    /// Whether they agree with one common value.
    pub consistency: Option<Consistency>,
    /// The weighted straight-line slope along the setting (three settings or more): a drift
    /// too small for the χ² test to see may still show here.
    pub trend: Option<Trend>,
    /// The largest setting s such that all values at settings ≤ s agree (χ² test at the verdict's
    /// per-r level): where the results have converged as the setting goes to zero. None when even
    /// the two smallest disagree.
    pub agree_up_to: Option<f64>,
}

/// Successive differences along the τ_G series, v(τ_G) − v(next smaller τ_G), with errors: for a
/// scheme that converges as τ_G → 0 they shrink (or are zero within errors).
#[derive(Clone, Debug, Serialize)]
pub struct Convergence {
    /// `[(τ_a, τ_b, v(τ_b) − v(τ_a), error)]` for consecutive settings τ_a < τ_b.
    pub steps: Vec<(f64, f64, f64, f64)>,
}

/// Everything measured for one scheme, r and quantity.
#[derive(Clone, Debug, Serialize)]
pub struct Finding {
    /// The kinetics scheme.
    pub scheme: Scheme,
    /// Sticky fraction.
    pub r: f64,
    /// Quantity (`x`, `y`, `n_pp`, `n_pb`).
    pub quantity: &'static str,
    /// Along τ_G at E_a = 4.
    pub tau_g: Series,
    /// Along E_a at τ_G = 2.
    pub e_a: Series,
    /// Differences along τ_G.
    pub convergence: Convergence,
}

/// The verdict for one scheme, quantity and varied setting, over all r.
#[derive(Clone, Debug, Serialize)]
pub struct Verdict {
    /// Scheme.
    pub scheme: Scheme,
    /// Quantity.
    pub quantity: &'static str,
    /// `tau_g` or `e_a`.
    pub varied: &'static str,
    /// True when every r's test has p ≥ ALPHA / (number of r).
    pub independent: bool,
    /// The smallest p-value over r.
    pub min_p: f64,
    /// The largest pairwise difference in standard errors over r.
    pub max_pair_sigma: f64,
    /// The smallest p-value of the straight-line trend over r (1 where no trend was fitted);
    /// informational, not part of `independent`.
    pub min_trend_p: f64,
    /// Over r, the smallest [`Series::agree_up_to`]: results agree for every setting up to this
    /// one at every r (None: at some r even the two smallest settings disagree).
    pub agree_up_to: Option<f64>,
    /// Whether every replica of every point compared reached a steady state; when not, the
    /// errors of the drifting runs understate their uncertainty and a "depends" may be spurious.
    pub all_steady: bool,
}

/// The whole check.
#[derive(Clone, Debug, Serialize)]
pub struct Report {
    /// Per scheme, r and quantity.
    pub findings: Vec<Finding>,
    /// Per scheme, quantity and varied setting.
    pub verdicts: Vec<Verdict>,
    /// The significance level of a verdict.
    pub alpha: f64,
}

/// One quantity at one point: τ_G, E_a, (mean, error), (steady replicas, replicas).
type Picked = (f64, f64, (f64, f64), (usize, usize));
/// One quantity at one value of the varied setting: that value, (mean, error), steadiness.
type Setting = (f64, (f64, f64), (usize, usize));

fn series(points: &[Picked], varied: &'static str, fixed: f64, level: f64) -> Series {
    // Keep the points with the other setting at `fixed`.
    let mut picked: Vec<Setting> = points
        .iter()
        .filter(|p| if varied == "tau_g" { p.1 == fixed } else { p.0 == fixed })
        .map(|p| (if varied == "tau_g" { p.0 } else { p.1 }, p.2, p.3))
        .collect();
    picked.sort_by(|a, b| a.0.total_cmp(&b.0));
    let values: Vec<(f64, f64)> = picked.iter().map(|p| p.1).collect();
    let agree_up_to = (2..=values.len())
        .take_while(|&k| consistency(&values[..k]).is_some_and(|c| c.agrees(level)))
        .last()
        .map(|k| picked[k - 1].0);
    Series {
        varied,
        settings: picked.iter().map(|p| p.0).collect(),
        consistency: consistency(&values),
        trend: trend(&picked.iter().map(|p| p.0).collect::<Vec<_>>(), &values),
        values,
        steady: picked.iter().map(|p| p.2).collect(),
        agree_up_to,
    }
}

/// One point: τ_G, E_a and each quantity's (mean, error).
type Entry = (f64, f64, Vec<(f64, f64)>, (usize, usize));
/// The points of one (scheme, r).
type Group = ((Scheme, f64), Vec<Entry>);

/// Analyses the points (`points.csv`) of the check's sweep.
pub fn analyse(points: &[PointMeans]) -> Result<Report> {
    let mut groups: Vec<Group> = Vec::new();
    for p in points {
        let key = (p.model.scheme, p.model.r);
        let values = QUANTITIES.iter().map(|q| quantity(&p.means, q)).collect();
        let steady = (p.steady_replicas, p.replicas);
        let entry = (p.model.tau_g, p.model.e_a, values, steady);
        match groups.iter_mut().find(|g| g.0 == key) {
            Some(g) => g.1.push(entry),
            None => groups.push((key, vec![entry])),
        }
    }
    if groups.is_empty() {
        bail!("points.csv has no finished points yet");
    }
    groups.sort_by(|a, b| variant_name(a.0.0).cmp(&variant_name(b.0.0)).then(a.0.1.total_cmp(&b.0.1)));
    let mut findings = Vec::new();
    for ((scheme, r), entries) in &groups {
        let level = ALPHA / groups.iter().filter(|g| &g.0.0 == scheme).count() as f64;
        for (k, quantity) in QUANTITIES.iter().enumerate() {
            let pts: Vec<Picked> = entries.iter().map(|e| (e.0, e.1, e.2[k], e.3)).collect();
            let tau_g = series(&pts, "tau_g", 4.0, level);
            let e_a = series(&pts, "e_a", 2.0, level);
            let steps = tau_g
                .settings
                .windows(2)
                .zip(tau_g.values.windows(2))
                .map(|(s, v)| (s[0], s[1], v[1].0 - v[0].0, v[0].1.hypot(v[1].1)))
                .collect();
            findings.push(Finding { scheme: *scheme, r: *r, quantity, tau_g, e_a, convergence: Convergence { steps } });
        }
    }
    let mut verdicts = Vec::new();
    let schemes: Vec<Scheme> = {
        let mut s: Vec<Scheme> = findings.iter().map(|f| f.scheme).collect();
        s.dedup();
        s
    };
    for scheme in &schemes {
        for quantity in QUANTITIES {
            for varied in ["tau_g", "e_a"] {
                let series: Vec<&Series> = findings
                    .iter()
                    .filter(|f| f.scheme == *scheme && f.quantity == quantity)
                    .map(|f| if varied == "tau_g" { &f.tau_g } else { &f.e_a })
                    .collect();
                let tests: Vec<&Consistency> = series.iter().filter_map(|s| s.consistency.as_ref()).collect();
                let all_steady = series.iter().flat_map(|s| &s.steady).all(|(a, b)| a == b);
                if tests.is_empty() {
                    continue;
                }
                let level = ALPHA / tests.len() as f64;
                verdicts.push(Verdict {
                    scheme: *scheme,
                    quantity,
                    varied,
                    independent: tests.iter().all(|c| c.agrees(level)),
                    min_p: tests.iter().map(|c| c.p_value).fold(1.0, f64::min),
                    max_pair_sigma: tests.iter().map(|c| c.max_pair_sigma).fold(0.0, f64::max),
                    min_trend_p: series.iter().filter_map(|s| s.trend.as_ref()).map(|t| t.p_value).fold(1.0, f64::min),
                    all_steady,
                    agree_up_to: series
                        .iter()
                        .map(|s| s.agree_up_to)
                        .try_fold(f64::INFINITY, |m, a| a.map(|a| m.min(a)))
                        .filter(|m| m.is_finite()),
                });
            }
        }
    }
    Ok(Report { findings, verdicts, alpha: ALPHA })
}

fn cell((m, e): (f64, f64)) -> String {
    format!("{m:.3} ± {e:.3}")
}

/// The report as Markdown: the verdicts, then one table per scheme and quantity.
pub fn markdown(report: &Report) -> String {
    let mut s = String::from("# Kinetics check: dependence on τ_G and E_a at equal physical time\n\n");
    s += &format!(
        "A verdict is *independent* when, at every r, the replica means along the series agree with one \
         common value (χ² test, p ≥ {} / number of r). *All steady* says whether every run compared reached \
         its steady state; where not, a run's own error understates its uncertainty (replica means take the \
         larger of that and the replicas' scatter). *Min trend p* is the smallest p-value over r of a weighted \
         straight-line slope along the setting, which sees a steady drift sooner than the χ² test \
         (informational; not part of the verdict).\n\n\
         | scheme | quantity | varied | independent | min p | max pair |Δ|/σ | min trend p | all steady | agree up to |\n|---|---|---|---|---|---|---|---|---|\n",
        report.alpha
    );
    for v in &report.verdicts {
        s += &format!(
            "| {} | {} | {} | {} | {:.3} | {:.1} | {:.3} | {} | {} |\n",
            variant_name(v.scheme),
            v.quantity,
            v.varied,
            v.independent,
            v.min_p,
            v.max_pair_sigma,
            v.min_trend_p,
            v.all_steady,
            v.agree_up_to.map_or("–".into(), |a| a.to_string())
        );
    }
    for f in &report.findings {
        s += &format!(
            "\n### {} — {} at r = {}\n\n| setting | value | steady replicas |\n|---|---|---|\n",
            variant_name(f.scheme),
            f.quantity,
            f.r
        );
        for (series, unit) in [(&f.tau_g, "τ_G"), (&f.e_a, "E_a")] {
            for ((k, v), st) in series.settings.iter().zip(&series.values).zip(&series.steady) {
                s += &format!("| {unit} = {k} | {} | {}/{} |\n", cell(*v), st.0, st.1);
            }
            if let Some(c) = &series.consistency {
                s += &format!("| {unit} χ²/dof | {:.2}/{} (p = {:.3}) |\n", c.chi2, c.dof, c.p_value);
            }
            if let Some(t) = &series.trend {
                s += &format!("| {unit} slope | {:.4} ± {:.4} per unit (p = {:.3}) |\n", t.slope, t.stderr, t.p_value);
            }
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::config::CrosslinkBond;
    use crate::files::sweep_tables::{Model, Points};
    use biofilm_analysis::stats::DriftTest;

    /// The points of `rows` (scheme, r, τ_G, E_a, [x, _, N_pp, N_pb]) as `points.csv` holds
    /// them, written and read back.
    fn table(rows: &[(Scheme, f64, f64, f64, [f64; 4])]) -> Vec<PointMeans> {
        let rows = rows
            .iter()
            .enumerate()
            .map(|(i, &(scheme, r, tau_g, e_a, v))| {
                let mut means = [(0.0, 0.0); crate::files::sweep_tables::QUANTITIES.len()];
                means[..4].copy_from_slice(&[(v[2], 2.0), (v[3], 2.0), (v[0], 0.01), (1.0 - v[0], 0.01)]);
                PointMeans {
                    point: i,
                    axes: Vec::new(),
                    model: Model {
                        r,
                        e_pp: 4.0,
                        e_pb: 4.0,
                        k_cl: 30.0,
                        tau_g,
                        e_a,
                        scheme,
                        bond: CrosslinkBond::Harmonic,
                    },
                    replicas: 2,
                    steady_replicas: 2,
                    means,
                    drift: [DriftTest::UNTESTED; 2],
                }
            })
            .collect();
        let text = Points { axes: Vec::new(), rows }.to_csv();
        Points::parse("points.csv", &text).unwrap().rows
    }

    #[test]
    fn flags_a_setting_that_moves_the_result() {
        let mut rows = Vec::new();
        for (tau, ea) in [(0.5, 4.0), (2.0, 4.0), (5.0, 4.0), (2.0, 3.0), (2.0, 5.0)] {
            // ssa: the same within errors; paper: x grows with τ_G by 10 σ per step.
            rows.push((Scheme::Ssa, 0.2, tau, ea, [0.8 + 0.005 * (ea - 4.0), 0.0, 100.0, 20.0]));
            rows.push((Scheme::Paper, 0.2, tau, ea, [0.6 + 0.1 * tau, 0.0, 100.0 + 30.0 * tau, 20.0]));
        }
        let r = analyse(&table(&rows)).unwrap();
        let agree = |scheme: Scheme, q: &str| {
            r.verdicts
                .iter()
                .find(|v| v.scheme == scheme && v.quantity == q && v.varied == "tau_g")
                .unwrap()
                .agree_up_to
        };
        assert_eq!(agree(Scheme::Ssa, "x"), Some(5.0), "ssa agrees everywhere");
        assert_eq!(agree(Scheme::Paper, "x"), None, "paper: x moves by 0.15 = 10σ between τ_G = 0.5 and 2");
        let verdict = |scheme: Scheme, q: &str, varied: &str| {
            r.verdicts.iter().find(|v| v.scheme == scheme && v.quantity == q && v.varied == varied).unwrap().independent
        };
        assert!(
            verdict(Scheme::Ssa, "x", "tau_g")
                && verdict(Scheme::Ssa, "x", "e_a")
                && verdict(Scheme::Ssa, "n_pp", "tau_g")
        );
        assert!(!verdict(Scheme::Paper, "x", "tau_g") && !verdict(Scheme::Paper, "n_pp", "tau_g"));
        assert!(verdict(Scheme::Paper, "x", "e_a"), "E_a is not varied in the paper rows' values");
        let f = r.findings.iter().find(|f| f.scheme == Scheme::Paper && f.quantity == "x").unwrap();
        assert_eq!(f.tau_g.settings, [0.5, 2.0, 5.0]);
        assert_eq!(f.e_a.settings, [3.0, 4.0, 5.0]);
        assert!((f.convergence.steps[0].2 - 0.15).abs() < 1e-9);
        assert!(markdown(&r).contains("| paper | x | tau_g | false |"));
        // x = 0.6 + 0.1 τ_G exactly: the trend finds the slope; ssa's x is flat along τ_G.
        assert!((f.tau_g.trend.as_ref().unwrap().slope - 0.1).abs() < 1e-9);
        let ssa = r.findings.iter().find(|f| f.scheme == Scheme::Ssa && f.quantity == "x").unwrap();
        assert!(ssa.tau_g.trend.as_ref().unwrap().slope.abs() < 1e-9);
        assert!(r.verdicts.iter().all(|v| v.all_steady));
    }

    #[test]
    fn the_sweep_parses() {
        let s = crate::sweep::Sweep::from_toml(SPEC, std::path::Path::new(".")).unwrap();
        assert_eq!(s.n_points(), 42);
        let c = s.point_config(29).unwrap();
        assert_eq!((c.crosslinks.e_a, c.crosslinks.tau_g, c.bacteria.sticky_fraction), (5.0, 2.0, 0.7));
        let c = s.point_config(41).unwrap();
        assert_eq!((c.crosslinks.e_a, c.crosslinks.tau_g, c.bacteria.sticky_fraction), (4.0, 0.25, 0.7));
        assert!(analyse(&table(&[])).unwrap_err().to_string().contains("no finished points"));
    }
}
