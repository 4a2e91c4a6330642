//! Detailed balance of the crosslink kinetics under the dynamics (issue 14): the stationary
//! length distribution of a crosslink, not only the bonded probability at fixed distances.
//!
//! In the extended ensemble the weight of a configuration is exp(−H_DPD − Σ U_bs(l)) over its
//! crosslinks, U_bs = U(l) − E_e with U the bond energy the dynamics feels (kBT, lengths in rc).
//! For one eligible pair (i, j) whose beads are bonded to each other or both free, everything
//! else held, the odds of the two states at separation l are therefore exp(−U_bs(l)) whatever the
//! surroundings: P(bonded | l) = 1 / (1 + exp(U_bs(l))). The test runs a small system of short
//! chains and one small sticky bacterium with soft crosslinks (K_CL = 3, where 84 % of the
//! paper's breaks are forced), samples every such pair at every window start, and compares the
//! bonded count in each length bin with the sum of those probabilities, by channel. Errors come
//! from the scatter over blocks of the run, so the correlation between windows is accounted for.
//!
//! The `confined` bond must pass; the paper's `harmonic` bond, whose forced breaks past R_max
//! have no reverse, must fail the same check: the negative control that shows it can.

use biofilm_model::biofilm::Biofilm;
use biofilm_model::builder::build;
use biofilm_model::config::{Config, CrosslinkBond, Scheme};
use biofilm_model::kinetics::{Channel, EventKind};
use std::collections::HashSet;

const BINS: usize = 10;
/// Blocks of the run whose scatter gives the errors (15 τ0 each, against bond lifetimes of
/// about 0.5 τ0 and a chain's time to move its own size of a few τ0).
const BLOCKS: usize = 20;
/// Kinetics windows of τ_G = 0.02 sampled: 300 τ0.
const WINDOWS: usize = 15_000;
/// A bin enters χ² when it expects at least this many bonded and this many free samples, so that
/// its z is near normal (the last bins before R_max expect a handful of bonded pairs).
const MIN_EXPECTED: f64 = 100.0;

/// What the check measured for one bond.
struct Outcome {
    /// Σ over bins and channels of z² = (observed − expected bonded count)² / variance.
    chi2: f64,
    /// Bins that entered χ².
    dof: usize,
    /// Forced breaks seen.
    forced: usize,
    /// Samples (pairs × windows) taken.
    samples: usize,
    /// Per channel and bin: (observed bonded fraction, expected, z).
    table: Vec<(Channel, usize, f64, f64, f64)>,
}

fn config(bond: CrosslinkBond, dt: f64, bond_substeps: u32) -> Config {
    let mut c = Config { run: biofilm_model::config::Run::classic(), ..Config::default() };
    c.bx.length = 6.0;
    c.bacteria.count = 1;
    c.bacteria.radius = 1.0;
    c.bacteria.length = 1.0;
    c.bacteria.beads = 80;
    c.bacteria.sticky_fraction = 1.0;
    c.polymers.chains = 24;
    c.polymers.length = 4;
    let x = &mut c.crosslinks;
    x.k = 3.0;
    x.e_pp = 1.0;
    x.e_pb = 1.0;
    x.e_a = 0.0;
    x.scheme = Scheme::Ssa;
    x.attempt_frequency = 5.0;
    x.tau_g = 0.02;
    c.run.dt = dt;
    c.run.bond_substeps = bond_substeps;
    x.bond = bond;
    c.run.threads = 2;
    c.run.seed = 7;
    c.validate().unwrap();
    c
}

fn measure(bond: CrosslinkBond, dt: f64, bond_substeps: u32, windows: usize) -> Outcome {
    let c = config(bond, dt, bond_substeps);
    let mut bio = Biofilm::new(&c, build(&c).unwrap()).unwrap();
    let steps = (c.crosslinks.tau_g / c.run.dt).round() as u64;
    let r_max = c.crosslinks.r_max;
    let channels = [Channel::PolymerPolymer, Channel::PolymerBacterium];
    // [block][channel][bin]: (bonded observed, Σ p, samples)
    let mut acc = vec![[[(0.0f64, 0.0f64, 0usize); BINS]; 2]; BLOCKS];
    let rates = biofilm_model::kinetics::Rates::new(&c.crosslinks);
    let burn_in = windows / 10;
    let mut forced = 0;
    let mut samples = 0;
    for w in 0..windows + burn_in {
        bio.sim.run(steps).unwrap();
        if w >= burn_in {
            let block = (w - burn_in) * BLOCKS / windows;
            let links = bio.links();
            let bonded: HashSet<(u32, u32)> = links.iter().map(|l| (l.a, l.b)).collect();
            let busy: HashSet<u32> = links.iter().flat_map(|l| [l.a, l.b]).collect();
            for cand in bio.candidates() {
                let together = bonded.contains(&(cand.a, cand.b));
                if !together && (busy.contains(&cand.a) || busy.contains(&cand.b)) {
                    continue;
                }
                let p = 1.0 / (1.0 + rates.u_bs(cand.channel, cand.length).exp());
                let bin = ((cand.length / r_max * BINS as f64) as usize).min(BINS - 1);
                let ch = channels.iter().position(|&x| x == cand.channel).unwrap();
                let cell = &mut acc[block][ch][bin];
                cell.0 += if together { 1.0 } else { 0.0 };
                cell.1 += p;
                cell.2 += 1;
                samples += 1;
            }
        }
        forced += bio.update_crosslinks().iter().filter(|e| e.kind == EventKind::Forced).count();
    }
    let (mut chi2, mut dof, mut table) = (0.0, 0, Vec::new());
    for (ch, &channel) in channels.iter().enumerate() {
        for bin in 0..BINS {
            // Per block, the observed minus expected fraction; their mean over blocks and its
            // standard error from the blocks' scatter.
            let d: Vec<f64> = acc
                .iter()
                .filter(|b| b[ch][bin].2 > 0)
                .map(|b| (b[ch][bin].0 - b[ch][bin].1) / b[ch][bin].2 as f64)
                .collect();
            let n: usize = acc.iter().map(|b| b[ch][bin].2).sum();
            let expected: f64 = acc.iter().map(|b| b[ch][bin].1).sum();
            if d.len() < BLOCKS || expected < MIN_EXPECTED || n as f64 - expected < MIN_EXPECTED {
                continue;
            }
            let mean = d.iter().sum::<f64>() / d.len() as f64;
            let var = d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (d.len() - 1) as f64;
            let se = (var / d.len() as f64).sqrt();
            let z = mean / se;
            let obs: f64 = acc.iter().map(|b| b[ch][bin].0).sum::<f64>() / n as f64;
            let exp: f64 = acc.iter().map(|b| b[ch][bin].1).sum::<f64>() / n as f64;
            table.push((channel, bin, obs, exp, z));
            chi2 += z * z;
            dof += 1;
        }
    }
    Outcome { chi2, dof, forced, samples, table }
}

fn show(name: &str, o: &Outcome) {
    eprintln!("{name}: χ² = {:.1} over {} bins, {} forced breaks, {} samples", o.chi2, o.dof, o.forced, o.samples);
    for (ch, bin, obs, exp, z) in &o.table {
        eprintln!(
            "  {:>3} l in [{:.1}, {:.1}): bonded {obs:.4}, Boltzmann {exp:.4}, z = {z:+.2}",
            ch.name(),
            *bin as f64 / 10.0,
            (*bin + 1) as f64 / 10.0
        );
    }
}

/// The 0.1 % point of χ² with `dof` degrees of freedom (Wilson–Hilferty), for a check that a
/// correct kinetics fails once in a thousand seeds. With B blocks each z is a t variable of
/// B − 1 degrees of freedom, of variance (B − 1)/(B − 3), by which the limit is scaled.
fn chi2_limit(dof: usize) -> f64 {
    let k = dof as f64;
    let z = 3.09; // one-sided 0.1 %
    let t = 1.0 - 2.0 / (9.0 * k) + z * (2.0 / (9.0 * k)).sqrt();
    let b = BLOCKS as f64;
    k * t * t * (b - 1.0) / (b - 3.0)
}

fn assert_balanced(name: &str, o: &Outcome) {
    show(name, o);
    assert_eq!(o.forced, 0, "{name}: a confined crosslink passed R_max");
    assert!(o.dof >= 10, "{name}: too few bins were sampled: {}", o.dof);
    let limit = chi2_limit(o.dof);
    assert!(o.chi2 < limit, "{name}: χ² = {:.1} over {} bins, above the 0.1 % limit {limit:.1}", o.chi2, o.dof);
}

/// At dt = 0.005. (At dt = 0.01 in one step the bonded fraction at l = 0.5–0.8 comes out 2–3 %
/// below Boltzmann, z down to −6.6, χ² = 118 over 11 bins: the wall, 640 kBT/rc², is
/// integrated too coarsely. That is a time-step error of the bond dynamics, not of the
/// kinetics; the next test removes it with bond substeps.)
#[test]
fn a_confined_crosslink_keeps_detailed_balance_under_the_dynamics() {
    assert_balanced("confined, dt 0.005", &measure(CrosslinkBond::Confined, 0.005, 1, WINDOWS));
}

/// At dt = 0.01 with the bonds on four substeps (r-RESPA) the balance holds again (measured:
/// χ² = 20.2 over 11 bins).
#[test]
fn bond_substeps_keep_detailed_balance_at_dt_0_01() {
    assert_balanced("confined, dt 0.01, 4 bond substeps", &measure(CrosslinkBond::Confined, 0.01, 4, WINDOWS));
}

#[test]
fn the_papers_forced_breaks_leave_detailed_balance() {
    let o = measure(CrosslinkBond::Harmonic, 0.005, 1, WINDOWS);
    show("harmonic", &o);
    assert!(o.forced > 0, "no forced breaks: the control does not test what it should");
    let limit = chi2_limit(o.dof);
    assert!(
        o.chi2 > limit,
        "χ² = {:.1} over {} bins: the check cannot see the paper's forced breaks (limit {limit:.1})",
        o.chi2,
        o.dof
    );
}
