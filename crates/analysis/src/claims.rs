//! The paper's claims tested on a sweep's numbers, on plain data: the points of each group of
//! settings (replica means of x, y, N_pp, N_pb and the crosslink lifetimes at each r and binding
//! energies), the claims about one group (x falls as r grows; a crossover r* exists inside its
//! interval) and across groups that differ only in K_CL (stiffer crosslinks shift bonds toward
//! p–p and shorten p–b lifetimes), and the Markdown report of a sweep's analysis.

use crate::fit::TwoChannelFit;
use serde::Serialize;

/// One point of a group (replica means).
/// Every pair `(mean, error)` is a replica mean with its standard error.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PointRow {
    /// The point's index in the sweep.
    pub point: usize,
    /// Sticky fraction r.
    pub r: f64,
    /// E_e,pp (kBT).
    pub e_pp: f64,
    /// E_e,pb (kBT).
    pub e_pb: f64,
    /// p–p fraction x.
    pub x: (f64, f64),
    /// p–b fraction y.
    pub y: (f64, f64),
    /// Polymer–polymer crosslinks.
    pub n_pp: (f64, f64),
    /// Polymer–bacterium crosslinks.
    pub n_pb: (f64, f64),
    /// Replicas finished.
    pub replicas: usize,
    /// Of which reached a steady state by their own test.
    pub steady_replicas: usize,
    /// Whether the replicas together show no drift of N_pp or N_pb
    /// ([`crate::stats::steady_ensemble`]); `None` with too few replicas.
    pub steady_point: Option<bool>,
    /// Replica-mean p–p crosslink lifetime (exponential MLE) and its error (the larger of the
    /// replicas' scatter and the runs' own errors, as for every replica mean).
    pub lifetime_pp: Option<(f64, f64)>,
    /// The same for p–b crosslinks.
    pub lifetime_pb: Option<(f64, f64)>,
}

/// A claim of the paper tested on our numbers.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Claim {
    /// The claim, with the settings it is tested at.
    pub claim: String,
    /// Whether it holds (None: cannot tell).
    pub holds: Option<bool>,
    /// The numbers that decide it.
    pub evidence: String,
}

/// One group of a sweep's points: the settings outside the two-channel model's inputs that name
/// it, its points in order of r, its fit and its claims.
#[derive(Clone, Debug, Serialize)]
pub struct Group {
    /// The settings that differ between groups, as `key=value` (or "all points").
    pub label: String,
    /// Every setting that names the group: (column, value as written in `points.csv`).
    pub settings: Vec<(String, String)>,
    /// Its points, by r, then E_pp, then E_pb.
    pub points: Vec<PointRow>,
    /// The two-channel fit of its points, if one could be made.
    pub fit: Option<TwoChannelFit>,
    /// Why not, otherwise.
    pub fit_error: Option<String>,
    /// The claims about this group ([`group_claims`]).
    pub claims: Vec<Claim>,
}

/// The analysis of a sweep: its groups and the claims across groups.
#[derive(Clone, Debug, Serialize)]
pub struct SweepAnalysis {
    /// The sweep directory.
    pub sweep: String,
    /// The groups.
    pub groups: Vec<Group>,
    /// Claims comparing groups ([`stiffness_claims`]).
    pub claims: Vec<Claim>,
    /// How the errors of x are floored.
    pub x_error_floor: &'static str,
}

/// What the report says of the floor on x's errors.
pub const X_ERROR_FLOOR: &str = "x_err of a point is at least 1/(N_pp + N_pb): x is a ratio of counts and cannot be \
                                 known better than one crosslink (a point where no replica ever held a p–b \
                                 crosslink has x = 1 with zero scatter)";

/// The claims about one group: does x fall as r grows (no rise by more than 2σ between
/// neighbouring r, and a fall of more than 3σ from the first r to the last, per energy pair), and
/// is there a crossover r* inside its bootstrap interval (from the free-r0 fit, else r0 = 1)?
pub fn group_claims(rows: &[PointRow], fit: Option<&TwoChannelFit>) -> Vec<Claim> {
    let mut claims = Vec::new();
    // x(r) per energy pair, ascending r.
    for (e_pp, e_pb) in energy_pairs(rows) {
        let xs: Vec<&PointRow> = rows.iter().filter(|p| p.e_pp == e_pp && p.e_pb == e_pb).collect();
        if xs.len() < 3 {
            continue;
        }
        // A rise by more than 2σ between consecutive r contradicts "x falls as r grows".
        let rises: Vec<String> = xs
            .windows(2)
            .filter(|w| w[1].x.0 - w[0].x.0 > 2.0 * w[0].x.1.hypot(w[1].x.1))
            .map(|w| format!("r {}→{}: {:.3}→{:.3}", w[0].r, w[1].r, w[0].x.0, w[1].x.0))
            .collect();
        let (first, last) = (xs[0], xs[xs.len() - 1]);
        let drop_sigma = (first.x.0 - last.x.0) / first.x.1.hypot(last.x.1).max(1e-12);
        claims.push(Claim {
            claim: format!("x(r) falls as r grows (E_pp = {e_pp}, E_pb = {e_pb})"),
            holds: Some(rises.is_empty() && drop_sigma > 3.0),
            evidence: format!(
                "x = {:.3} ± {:.3} at r = {} and {:.3} ± {:.3} at r = {} ({drop_sigma:.1} σ apart); rises > 2σ between neighbours: {}",
                first.x.0,
                first.x.1,
                first.r,
                last.x.0,
                last.x.1,
                last.r,
                if rises.is_empty() { "none".to_string() } else { rises.join(", ") }
            ),
        });
    }
    if let Some(f) = fit {
        let variant = f.free_r0.as_ref().unwrap_or(&f.r0_one);
        for c in &variant.crossovers {
            let (holds, evidence) = match (c.r_star, c.ci95_bootstrap) {
                (Some(r), Some([lo, hi])) => (
                    r > 0.0 && r < 1.0 && lo <= r && r <= hi,
                    format!("r* = {r:.3}, bootstrap 95 % interval [{lo:.3}, {hi:.3}]"),
                ),
                (Some(r), None) => (r > 0.0 && r < 1.0, format!("r* = {r:.3}, no bootstrap interval")),
                (None, _) => (false, "no crossover within r ≤ 1 for the best fit".to_string()),
            };
            claims.push(Claim {
                claim: format!("a crossover r* exists inside its interval (E_pp = {}, E_pb = {})", c.e_pp, c.e_pb),
                holds: Some(holds),
                evidence,
            });
        }
    }
    claims
}

/// Raising K_CL shifts crosslinks toward p–p (and shortens p–b lifetimes): compares groups that
/// differ only in K_CL at each shared (r, E_pp, E_pb).
pub fn stiffness_claims(groups: &[Group]) -> Vec<Claim> {
    let others = |g: &Group| g.settings.iter().filter(|(k, _)| k != "k_cl").cloned().collect::<Vec<_>>();
    let k_of = |g: &Group| g.settings.iter().find(|(k, _)| k == "k_cl").and_then(|(_, v)| v.parse::<f64>().ok());
    let mut claims = Vec::new();
    let mut done: Vec<Vec<(String, String)>> = Vec::new();
    for g in groups {
        let key = others(g);
        if done.contains(&key) {
            continue;
        }
        done.push(key.clone());
        let mut family: Vec<(f64, &Group)> =
            groups.iter().filter(|h| others(h) == key).filter_map(|h| k_of(h).map(|k| (k, h))).collect();
        if family.len() < 2 {
            continue;
        }
        family.sort_by(|a, b| a.0.total_cmp(&b.0));
        let (lo, hi) = (family[0], family[family.len() - 1]);
        let (mut up, mut down, mut z_sum, mut n) = (0, 0, 0.0, 0);
        let (mut lt_shorter, mut lt_longer) = (0, 0);
        let mut lines = Vec::new();
        for p in &lo.1.points {
            let Some(q) = hi.1.points.iter().find(|q| q.r == p.r && q.e_pp == p.e_pp && q.e_pb == p.e_pb) else {
                continue;
            };
            if p.r == 0.0 {
                continue;
            }
            let z = (q.x.0 - p.x.0) / p.x.1.hypot(q.x.1).max(1e-12);
            z_sum += z;
            n += 1;
            if z > 2.0 {
                up += 1;
            } else if z < -2.0 {
                down += 1;
            }
            if let (Some(a), Some(b)) = (p.lifetime_pb, q.lifetime_pb) {
                if b.0 < a.0 {
                    lt_shorter += 1;
                } else {
                    lt_longer += 1;
                }
            }
            lines.push(format!("r={}: {:.3}→{:.3}", p.r, p.x.0, q.x.0));
        }
        if n == 0 {
            continue;
        }
        let label = key.iter().map(|(k, v)| format!("{k}={v}")).collect::<Vec<_>>().join(" ");
        claims.push(Claim {
            claim: format!("raising K_CL from {} to {} shifts crosslinks toward p–p ({label})", lo.0, hi.0),
            holds: Some(up > 0 && down == 0 && z_sum / (n as f64).sqrt() > 3.0),
            evidence: format!(
                "x rises by > 2σ at {up} and falls by > 2σ at {down} of {n} r values; combined z = {:.1}; {}",
                z_sum / (n as f64).sqrt(),
                lines.join(", ")
            ),
        });
        if lt_shorter + lt_longer > 0 {
            claims.push(Claim {
                claim: format!("raising K_CL from {} to {} shortens p–b lifetimes ({label})", lo.0, hi.0),
                holds: Some(lt_longer == 0),
                evidence: format!("mean p–b lifetime shorter at {lt_shorter}, longer at {lt_longer} of the r values"),
            });
        }
    }
    claims
}

/// The distinct (E_e,pp, E_e,pb) pairs of `points`, sorted.
pub fn energy_pairs(points: &[PointRow]) -> Vec<(f64, f64)> {
    let mut pairs: Vec<(f64, f64)> = points.iter().map(|p| (p.e_pp, p.e_pb)).collect();
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    pairs.dedup();
    pairs
}

/// `mean ± error` (just the mean when the error is not finite).
fn pm(v: (f64, f64)) -> String {
    if v.1.is_finite() { format!("{:.3} ± {:.3}", v.0, v.1) } else { format!("{:.3}", v.0) }
}

/// The report of a sweep's analysis: `finished` of `runs` runs, the claims, then each group's
/// points and fits.
pub fn markdown(a: &SweepAnalysis, finished: usize, runs: usize) -> String {
    let mut s = format!("# Sweep analysis of `{}`\n\n{finished} of {runs} runs finished.\n\n", a.sweep);
    s += "![x(r)](x_of_r.png) ![y(r)](y_of_r.png)\n\n## Claims\n\n| claim | holds | evidence |\n|---|---|---|\n";
    let mut all: Vec<&Claim> = a.groups.iter().flat_map(|g| &g.claims).collect();
    all.extend(&a.claims);
    for c in all {
        let h = match c.holds {
            Some(true) => "yes",
            Some(false) => "**no**",
            None => "?",
        };
        s += &format!("| {} | {h} | {} |\n", c.claim, c.evidence);
    }
    for (i, g) in a.groups.iter().enumerate() {
        s += &format!("\n## Group {i}: {}\n\n", g.label);
        s += "| r | E_pp | E_pb | x | y | N_pp | N_pb | steady/replicas | no drift | τ_pp | τ_pb |\n\
              |---|---|---|---|---|---|---|---|---|---|---|\n";
        for p in &g.points {
            let lt = |v: Option<(f64, f64)>| v.map_or("–".into(), pm);
            s += &format!(
                "| {} | {} | {} | {} | {} | {} | {} | {}/{} | {} | {} | {} |\n",
                p.r,
                p.e_pp,
                p.e_pb,
                pm(p.x),
                pm(p.y),
                pm(p.n_pp),
                pm(p.n_pb),
                p.steady_replicas,
                p.replicas,
                match p.steady_point {
                    Some(true) => "yes",
                    Some(false) => "**no**",
                    None => "untested",
                },
                lt(p.lifetime_pp),
                lt(p.lifetime_pb)
            );
        }
        match (&g.fit, &g.fit_error) {
            (Some(f), _) => {
                for v in [f.free_r0.as_ref(), Some(&f.r0_one)].into_iter().flatten() {
                    s += &format!(
                        "\nFit {:?}: χ²/dof = {:.2}/{} (p = {}), AIC = {:.1}\n\n| parameter | value | 95 % profile | 95 % bootstrap |\n|---|---|---|---|\n",
                        v.variant,
                        v.chi2,
                        v.dof,
                        v.p_value.map_or("–".into(), |p| format!("{p:.3}")),
                        v.aic
                    );
                    for p in &v.parameters {
                        s += &format!(
                            "| {} | {:.3} ± {:.3} | [{:.3}, {:.3}] | {} |\n",
                            p.name,
                            p.value,
                            p.stderr_raw,
                            p.ci95_profile[0],
                            p.ci95_profile[1],
                            p.ci95_bootstrap.map_or("–".into(), |c| format!("[{:.3}, {:.3}]", c[0], c[1]))
                        );
                    }
                    for c in &v.crossovers {
                        s += &format!(
                            "\nr*(E_pp = {}, E_pb = {}) = {} (bootstrap 95 %: {})\n",
                            c.e_pp,
                            c.e_pb,
                            c.r_star.map_or("none ≤ 1".into(), |r| format!("{r:.3}")),
                            c.ci95_bootstrap.map_or("–".into(), |c| format!("[{:.3}, {:.3}]", c[0], c[1]))
                        );
                    }
                }
                if let Some(c) = &f.comparison {
                    s += &format!(
                        "\nFree r0 vs r0 = 1: Δχ² = {:.2}, F-test p = {:.3}, ΔAIC = {:.2}\n",
                        c.delta_chi2, c.f_p_value, c.delta_aic
                    );
                }
                if let Some(c) = f.below_one.as_ref().and_then(|b| b.comparison.as_ref().map(|c| (b.n_points, c))) {
                    s += &format!(
                        "\nOn the {} points with r < 1 only: Δχ² = {:.2}, F-test p = {:.3}, ΔAIC = {:.2}\n",
                        c.0, c.1.delta_chi2, c.1.f_p_value, c.1.delta_aic
                    );
                }
                s += &format!("\n![fit](fit-group{i}.png)\n");
            }
            (None, Some(e)) => s += &format!("\nNo fit: {e}\n"),
            (None, None) => {}
        }
    }
    s += &format!("\n{}\n", a.x_error_floor);
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn point(r: f64, x: f64, err: f64, lifetime_pb: f64) -> PointRow {
        PointRow {
            point: 0,
            r,
            e_pp: 4.0,
            e_pb: 4.0,
            x: (x, err),
            y: (1.0 - x, err),
            n_pp: (100.0 * x, 1.0),
            n_pb: (100.0 * (1.0 - x), 1.0),
            replicas: 2,
            steady_replicas: 2,
            steady_point: None,
            lifetime_pp: None,
            lifetime_pb: Some((lifetime_pb, 0.1)),
        }
    }

    fn group(k_cl: &str, points: Vec<PointRow>) -> Group {
        Group {
            label: format!("k_cl={k_cl}"),
            settings: vec![("k_cl".into(), k_cl.into()), ("scheme".into(), "ssa".into())],
            claims: group_claims(&points, None),
            points,
            fit: None,
            fit_error: None,
        }
    }

    #[test]
    fn x_falling_with_r_holds_and_a_rise_refutes_it() {
        let falls = [point(0.2, 0.9, 0.01, 1.0), point(0.5, 0.6, 0.01, 1.0), point(0.8, 0.3, 0.01, 1.0)];
        let c = group_claims(&falls, None);
        assert_eq!(c.len(), 1);
        assert_eq!(c[0].holds, Some(true), "{}", c[0].evidence);
        assert!(c[0].claim.starts_with("x(r) falls as r grows (E_pp = 4, E_pb = 4)"));
        assert!(c[0].evidence.contains("rises > 2σ between neighbours: none"), "{}", c[0].evidence);
        // A rise of 0.2 = 14σ between r = 0.5 and 0.8.
        let rises = [point(0.2, 0.9, 0.01, 1.0), point(0.5, 0.4, 0.01, 1.0), point(0.8, 0.6, 0.01, 1.0)];
        let c = group_claims(&rises, None);
        assert_eq!(c[0].holds, Some(false), "{}", c[0].evidence);
        assert!(c[0].evidence.contains("r 0.5→0.8: 0.400→0.600"), "{}", c[0].evidence);
        // Fewer than three r values: no claim.
        assert!(group_claims(&rises[..2], None).is_empty());
    }

    #[test]
    fn stiffer_crosslinks_are_compared_at_equal_r() {
        let soft = group("3", vec![point(0.2, 0.5, 0.01, 2.0), point(0.5, 0.4, 0.01, 2.0)]);
        let stiff = group("300", vec![point(0.2, 0.7, 0.01, 1.0), point(0.5, 0.6, 0.01, 1.0)]);
        let c = stiffness_claims(&[soft.clone(), stiff.clone()]);
        assert_eq!(c.len(), 2);
        assert!(c[0].claim.starts_with("raising K_CL from 3 to 300 shifts crosslinks toward p–p (scheme=ssa)"));
        assert_eq!((c[0].holds, c[1].holds), (Some(true), Some(true)), "{c:?}");
        // The same numbers with the stiffnesses swapped refute both claims.
        let swapped = [group("3", stiff.points), group("300", soft.points)];
        let c = stiffness_claims(&swapped);
        assert_eq!((c[0].holds, c[1].holds), (Some(false), Some(false)), "{c:?}");
        let analysis =
            SweepAnalysis { sweep: "s".into(), groups: swapped.to_vec(), claims: c, x_error_floor: X_ERROR_FLOOR };
        let md = markdown(&analysis, 4, 4);
        assert!(
            md.contains("4 of 4 runs finished") && md.contains("| **no** |") && md.contains("## Group 1: k_cl=300")
        );
        assert!(md.contains("| 0.2 | 4 | 4 | 0.500 ± 0.010 |"), "{md}");
    }
}
