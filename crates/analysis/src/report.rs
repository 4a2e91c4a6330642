//! The analysis of one run as plain data (what `analysis.json` holds) and its one-page Markdown
//! report.

use crate::lifetimes::LifetimeSummary;
use crate::network::NetworkSummary;
use serde::Serialize;
use std::fmt::Write;

/// The plateau value of one observable.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PlateauRow {
    /// Observable (column name of the time series).
    pub name: String,
    /// Mean over the plateau window.
    pub mean: f64,
    /// Its standard error (NaN, written as null, when too few samples).
    pub stderr: f64,
    /// Samples averaged.
    pub samples: usize,
}

/// The lifetimes of one crosslink channel.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ChannelReport {
    /// Channel name.
    pub channel: String,
    /// Counts and estimators.
    pub summary: LifetimeSummary,
    /// Breaks that were forced (overstretched crosslinks).
    pub forced: usize,
    /// Breaks of crosslinks created before the log began (not in the lifetimes).
    pub unmatched_breaks: usize,
    /// Crosslinks made and broken before the dynamics saw them (not in the lifetimes).
    pub flickers: usize,
    /// File of the Kaplan–Meier curve, relative to the report.
    pub survival_table: String,
}

/// The network of one trajectory frame.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct NetworkReport {
    /// Step of the frame.
    pub step: u64,
    /// Time of the frame.
    pub time: f64,
    /// The analysis.
    pub summary: NetworkSummary,
    /// Cross-check against the time series row of the same step, when there is one.
    pub check: Option<String>,
}

/// A figure of the report.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Figure {
    /// Caption.
    pub caption: String,
    /// PNG file relative to the report (an SVG of the same name sits next to it).
    pub png: String,
}

/// Everything the analysis of a run found.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RunReport {
    /// The run directory.
    pub run: String,
    /// Which samples the plateau values average, and how their errors are estimated.
    pub plateau_window: String,
    /// Plateau values.
    pub plateau: Vec<PlateauRow>,
    /// End of the observation, at which living crosslinks are censored.
    pub lifetimes_end: f64,
    /// Lifetimes per channel.
    pub lifetimes: Vec<ChannelReport>,
    /// The network of the last trajectory frame, if there is a trajectory.
    pub network: Option<NetworkReport>,
    /// Figures.
    pub figures: Vec<Figure>,
    /// Anything the reader should know (e.g. a missing file).
    pub notes: Vec<String>,
}

/// `value ± error` with the error to two significant digits and the value to the same decimal;
/// the value to four significant digits with `± 0` for a constant series, and with `(no error)`
/// when the error is not a number.
pub fn value_error(value: f64, error: f64) -> String {
    if !value.is_finite() {
        return "–".into();
    }
    if error == 0.0 {
        return format!("{} ± 0", significant(value, 4));
    }
    if !(error.is_finite() && error > 0.0) {
        return format!("{} (no error)", significant(value, 4));
    }
    let decimals = (1 - error.log10().floor() as i32).max(0) as usize;
    format!("{value:.decimals$} ± {error:.decimals$}")
}

/// `x` to `digits` significant digits, without exponent for ordinary magnitudes.
fn significant(x: f64, digits: i32) -> String {
    if x == 0.0 {
        return "0".into();
    }
    let decimals = (digits - 1 - x.abs().log10().floor() as i32).max(0) as usize;
    format!("{x:.decimals$}")
}

impl RunReport {
    /// The one-page Markdown report.
    pub fn markdown(&self) -> String {
        let mut s = String::new();
        let w = &mut s;
        // Writing to a String cannot fail.
        let _ = writeln!(w, "# Analysis of `{}`\n", self.run);
        let _ = writeln!(w, "## Plateau values\n\n{}.\n", self.plateau_window);
        let _ = writeln!(w, "| quantity | mean ± standard error | samples |\n|---|---|---|");
        for r in &self.plateau {
            let _ = writeln!(w, "| {} | {} | {} |", r.name, value_error(r.mean, r.stderr), r.samples);
        }
        let _ = writeln!(w, "\n## Crosslink lifetimes\n");
        let _ = writeln!(
            w,
            "Crosslinks alive at t = {} are right-censored. Mean (exp.): total observed time / breaks, \
             ± mean/√breaks (the maximum-likelihood mean for a constant breakage rate). Restricted mean: \
             ∫₀^τ S(t) dt of the Kaplan–Meier curve up to the longest observed lifetime τ, which \
             underestimates the mean unless S(τ) is small. Both are close to the sample mean when little is \
             censored, exponential survival or not; an exponential law would have a median of ln 2 · mean. \
             Lifetimes run on the dynamics' clock (from the window where a crosslink was applied to the \
             bonds to the window where its breakage was); flickers, made and broken inside one window, never \
             reached the dynamics and are counted apart.\n",
            significant(self.lifetimes_end, 6)
        );
        let _ = writeln!(
            w,
            "| channel | created | broke | censored | forced | flickers | mean (exp.) | restricted mean | τ | S(τ) | \
             median | ln 2 · mean | table |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|"
        );
        for c in &self.lifetimes {
            let l = &c.summary;
            let _ = writeln!(
                w,
                "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | [{}]({}) |",
                c.channel,
                l.crosslinks,
                l.breaks,
                l.censored,
                c.forced,
                c.flickers,
                value_error(l.mean_exponential.value, l.mean_exponential.stderr),
                value_error(l.restricted_mean.value, l.restricted_mean.stderr),
                significant(l.restricted_to, 4),
                significant(l.survival_at_restriction, 3),
                l.median.map_or("> τ".into(), |m| significant(m, 4)),
                significant(std::f64::consts::LN_2 * l.mean_exponential.value, 4),
                c.survival_table,
                c.survival_table
            );
        }
        if let Some(n) = self.lifetimes.iter().map(|c| c.unmatched_breaks).filter(|&n| n > 0).reduce(|a, b| a + b) {
            let _ = writeln!(w, "\n{n} breaks of crosslinks created before the log began are not counted.");
        }
        let _ = writeln!(w, "\n## Network\n");
        match &self.network {
            None => {
                let _ = writeln!(w, "No trajectory frame to analyse.");
            }
            Some(n) => {
                let s = &n.summary;
                let big = &s.largest;
                let _ = writeln!(w, "Last trajectory frame: step {}, t = {}.\n", n.step, significant(n.time, 6));
                let _ = writeln!(
                    w,
                    "- {} chains, {} bacteria; {} p–p and {} p–b crosslinks\n\
                     - {} clusters; the largest holds {} chains and {} bacteria ({} crosslinks)\n\
                     - largest cluster percolates: {} (infinite in {} dimension(s); along x, y, z: {:?})\n\
                     - percolating clusters: {}\n\
                     - anchored bacteria (≥ 1 p–b crosslink): {} of {}\n\
                     - chains bridging two or more bacteria: {}",
                    s.chains,
                    s.bacteria,
                    s.crosslinks_pp,
                    s.crosslinks_pb,
                    s.clusters,
                    big.chains,
                    big.bacteria,
                    big.crosslinks,
                    if big.span_dimension > 0 { "yes" } else { "no" },
                    big.span_dimension,
                    big.spans_axis,
                    s.percolating_clusters,
                    s.anchored_bacteria,
                    s.bacteria,
                    s.bridging_chains
                );
                if let Some(c) = &n.check {
                    let _ = writeln!(w, "- check: {c}");
                }
            }
        }
        if !self.figures.is_empty() {
            let _ = writeln!(w, "\n## Figures\n");
            for f in &self.figures {
                let svg = std::path::Path::new(&f.png).with_extension("svg");
                let _ = writeln!(w, "![{}]({}) ([SVG]({}))\n", f.caption, f.png, svg.display());
            }
        }
        if !self.notes.is_empty() {
            let _ = writeln!(w, "\n## Notes\n");
            for n in &self.notes {
                let _ = writeln!(w, "- {n}");
            }
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lifetimes::{Lifetime, summarize};
    use crate::network::{Edge, Network, NodeKind, analyze};

    #[test]
    fn value_error_rounds_to_the_error() {
        assert_eq!(value_error(2.01349, 0.0342), "2.013 ± 0.034");
        assert_eq!(value_error(112.3, 4.6), "112.3 ± 4.6");
        assert_eq!(value_error(1234.4, 56.0), "1234 ± 56");
        assert_eq!(value_error(0.765517, f64::NAN), "0.7655 (no error)");
        assert_eq!(value_error(2.0, 0.0), "2.000 ± 0");
        assert_eq!(value_error(f64::NAN, 1.0), "–");
    }

    #[test]
    fn report_holds_every_section() {
        let l = [Lifetime { duration: 1.0, broke: true }, Lifetime { duration: 3.0, broke: false }];
        let net = Network {
            nodes: vec![NodeKind::Chain, NodeKind::Bacterium],
            edges: vec![Edge { a: 0, b: 1, displacement: [0.5, 0.0, 0.0] }],
            box_lengths: [10.0; 3],
        };
        let r = RunReport {
            run: "/tmp/run".into(),
            plateau_window: "second half".into(),
            plateau: vec![PlateauRow { name: "n_pp".into(), mean: 112.3, stderr: 4.6, samples: 30 }],
            lifetimes_end: 65.0,
            lifetimes: vec![ChannelReport {
                channel: "pb".into(),
                summary: summarize(&l),
                forced: 0,
                unmatched_breaks: 2,
                flickers: 3,
                survival_table: "survival_pb.csv".into(),
            }],
            network: Some(NetworkReport { step: 6500, time: 65.0, summary: analyze(&net).unwrap(), check: None }),
            figures: vec![Figure { caption: "Counts".into(), png: "crosslinks.png".into() }],
            notes: vec!["a note".into()],
        };
        let md = r.markdown();
        for needle in [
            "# Analysis of `/tmp/run`",
            "| n_pp | 112.3 ± 4.6 | 30 |",
            // Total time 4 over 1 break; restricted mean 1 + 0.5·2 with error √(1²·1/(2·1)).
            "| pb | 2 | 1 | 1 | 0 | 3 | 4.0 ± 4.0 | 2.00 ± 0.71 | 3.000 | 0.500 | 1.000 | 2.773 |",
            "[survival_pb.csv](survival_pb.csv)",
            "2 breaks of crosslinks created before",
            "anchored bacteria (≥ 1 p–b crosslink): 1 of 1",
            "![Counts](crosslinks.png) ([SVG](crosslinks.svg))",
            "- a note",
        ] {
            assert!(md.contains(needle), "missing {needle:?} in\n{md}");
        }
    }
}
