//! Statistics of correlated time series: block averages, the statistical inefficiency
//! (integrated autocorrelation time), autocorrelation-corrected standard errors, automatic
//! detection of where the steady state begins, aggregation over independent replicas, and a
//! drift test over them.

use serde::Serialize;
use statrs::distribution::{ContinuousCDF, StudentsT};

/// Mean of `x` and its standard error from `blocks` equal block averages (the tail that does not
/// fill a block is dropped). The error is NaN when a block would be empty or `blocks < 2`.
pub fn block_mean_err(x: &[f64], blocks: usize) -> (f64, f64) {
    let len = x.len().checked_div(blocks).unwrap_or(0);
    if len == 0 || blocks < 2 {
        return (x.iter().sum::<f64>() / x.len().max(1) as f64, f64::NAN);
    }
    let b: Vec<f64> = (0..blocks).map(|k| x[k * len..(k + 1) * len].iter().sum::<f64>() / len as f64).collect();
    let m = b.iter().sum::<f64>() / blocks as f64;
    let v = b.iter().map(|y| (y - m).powi(2)).sum::<f64>() / (blocks - 1) as f64;
    (m, (v / blocks as f64).sqrt())
}

/// Sokal's window constant: the autocorrelation sum stops at the first lag M with M ≥ C·g(M).
const WINDOW_C: f64 = 5.0;

/// Statistical inefficiency of a series and how it was obtained.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Inefficiency {
    /// g = 1 + 2 Σ_{t=1}^{M} ρ(t) = 2 τ_int (in samples), clamped to g ≥ 1; N/g independent samples.
    pub g: f64,
    /// The summation window M (lags).
    pub window: usize,
    /// False when no window M ≤ N/2 met M ≥ 5 g: the series is too short for its correlation time
    /// and g (hence every error derived from it) is an underestimate.
    pub converged: bool,
}

/// Statistical inefficiency g = 1 + 2 Σ ρ(t) of `x` with Sokal's self-consistent window: the sum
/// runs to the first lag M with M ≥ 5 g(M) (the truncation bias is then of order e^{−5}·g for an
/// exponential decay, and the relative standard error of g about √(2(2M+1)/N)). The
/// autocovariance uses the 1/N (biased) normalisation. Cost O(N·M). A constant series or one
/// shorter than 2 samples has g = 1.
pub fn statistical_inefficiency(x: &[f64]) -> Inefficiency {
    let n = x.len();
    let mean = x.iter().sum::<f64>() / n.max(1) as f64;
    let d: Vec<f64> = x.iter().map(|v| v - mean).collect();
    let c0 = d.iter().map(|v| v * v).sum::<f64>() / n.max(1) as f64;
    if n < 2 || c0 <= 0.0 {
        return Inefficiency { g: 1.0, window: 0, converged: true };
    }
    let mut g = 1.0;
    for t in 1..=n / 2 {
        let ct = d[..n - t].iter().zip(&d[t..]).map(|(a, b)| a * b).sum::<f64>() / n as f64;
        g += 2.0 * ct / c0;
        if t as f64 >= WINDOW_C * g {
            return Inefficiency { g: g.max(1.0), window: t, converged: true };
        }
    }
    Inefficiency { g: g.max(1.0), window: n / 2, converged: false }
}

/// Mean, autocorrelation-corrected standard error and statistical inefficiency of a stationary
/// series: stderr = √(σ² g / N) with σ² the 1/N variance.
pub fn mean_stderr(x: &[f64]) -> (f64, f64, Inefficiency) {
    let n = x.len().max(1) as f64;
    let mean = x.iter().sum::<f64>() / n;
    let var = x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
    let ineff = statistical_inefficiency(x);
    (mean, (var * ineff.g / n).sqrt(), ineff)
}

/// Default number of candidate start indices for [`detect_equilibration`].
pub const EQUILIBRATION_CANDIDATES: usize = 50;

/// Fewest samples a candidate production region may hold.
const MIN_PRODUCTION: usize = 8;

/// Where the steady state of a series begins (Chodera 2016, "A simple method for automated
/// equilibration detection in molecular simulations", J. Chem. Theory Comput. 12, 1799).
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Equilibration {
    /// First index of the production region.
    pub t0: usize,
    /// Statistical inefficiency of `x[t0..]`.
    pub g: f64,
    /// Effective number of independent samples (N − t0)/g, the maximised quantity.
    pub n_eff: f64,
}

/// Chodera's detector: the t0 that maximises the effective sample count (N − t0)/g(t0), with g of
/// `x[t0..]` from [`statistical_inefficiency`]. Candidates are `candidates + 1` equally spaced t0
/// from 0 (a grid rather than every index keeps the cost at O(candidates·N·M)), keeping at least
/// 8 samples after t0; the resolution of t0 is therefore N/candidates.
pub fn detect_equilibration(x: &[f64], candidates: usize) -> Equilibration {
    let n = x.len();
    let last = n.saturating_sub(MIN_PRODUCTION);
    let mut best = Equilibration { t0: 0, g: 1.0, n_eff: f64::NEG_INFINITY };
    let k = candidates.max(1);
    for i in 0..=k {
        let t0 = i * n / k;
        if t0 > last && i > 0 {
            break;
        }
        let g = statistical_inefficiency(&x[t0..]).g;
        let n_eff = (n - t0) as f64 / g;
        if n_eff > best.n_eff {
            best = Equilibration { t0, g, n_eff };
        }
    }
    best
}

/// A steady-state average from one run: the mean over `x[t0_index..]` with its
/// autocorrelation-corrected error.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Estimate {
    /// Mean of the production region.
    pub mean: f64,
    /// Standard error of the mean, √(σ² g / n) over the production region.
    pub stderr: f64,
    /// Statistical inefficiency of the production region.
    pub g: f64,
    /// Effective number of independent samples, n/g.
    pub n_eff: f64,
    /// First index of the production region (from [`detect_equilibration`] or given).
    pub t0_index: usize,
    /// Length of the whole series.
    pub n_total: usize,
    /// Whether the autocorrelation window converged (see [`Inefficiency::converged`]).
    pub window_converged: bool,
}

/// [`Estimate`] with the production region found by [`detect_equilibration`] on
/// [`EQUILIBRATION_CANDIDATES`] candidates.
pub fn estimate(x: &[f64]) -> Estimate {
    estimate_from(x, detect_equilibration(x, EQUILIBRATION_CANDIDATES).t0)
}

/// [`Estimate`] over `x[t0..]` (t0 clamped to the series length).
pub fn estimate_from(x: &[f64], t0: usize) -> Estimate {
    let t0 = t0.min(x.len());
    let prod = &x[t0..];
    let (mean, stderr, ineff) = mean_stderr(prod);
    Estimate {
        mean,
        stderr,
        g: ineff.g,
        n_eff: prod.len() as f64 / ineff.g,
        t0_index: t0,
        n_total: x.len(),
        window_converged: ineff.converged,
    }
}

/// Where the standard error of a replica average comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ErrorSource {
    /// The scatter of the replica means, s/√n (two or more replicas).
    ReplicaScatter,
    /// The within-run errors, √(Σ σ_i²)/n (a single replica).
    WithinRun,
}

/// The average of independent replicas of one measurement.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct ReplicaEstimate {
    /// Mean of the replica means.
    pub mean: f64,
    /// Standard error of `mean`, from the source named in `error_source`.
    pub stderr: f64,
    /// Number of replicas.
    pub n_replicas: usize,
    /// Which error `stderr` is.
    pub error_source: ErrorSource,
    /// √(Σ σ_i²)/n from the within-run errors, for comparison with the scatter.
    pub within_run_stderr: f64,
}

/// Combines replica `means` with their within-run `stderrs` (same length, at least one): the
/// error is s/√n from the sample standard deviation s of the means when n ≥ 2 (it needs no trust
/// in the within-run errors but is itself uncertain by about 1/√(2(n−1)) relative), else the
/// within-run error.
pub fn combine_replicas(means: &[f64], stderrs: &[f64]) -> ReplicaEstimate {
    assert_eq!(means.len(), stderrs.len(), "one within-run error per replica mean");
    assert!(!means.is_empty(), "at least one replica");
    let n = means.len();
    let mean = means.iter().sum::<f64>() / n as f64;
    let within = stderrs.iter().map(|e| e * e).sum::<f64>().sqrt() / n as f64;
    if n < 2 {
        return ReplicaEstimate {
            mean,
            stderr: within,
            n_replicas: n,
            error_source: ErrorSource::WithinRun,
            within_run_stderr: within,
        };
    }
    let s2 = means.iter().map(|m| (m - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
    ReplicaEstimate {
        mean,
        stderr: (s2 / n as f64).sqrt(),
        n_replicas: n,
        error_source: ErrorSource::ReplicaScatter,
        within_run_stderr: within,
    }
}

/// Fewest replicas for a [`drift_test`] verdict: with two, Student's t has one degree of freedom
/// and its 2.5 % tail starts at |t| = 25, so the test would pass almost any drift.
pub const MIN_DRIFT_REPLICAS: usize = 3;

/// Family-wise false-alarm rate of [`steady_ensemble`]: an ensemble that is steady in every
/// quantity tested is called drifting with at most this probability.
pub const DRIFT_ALPHA: f64 = 0.05;

/// Whether independent replicas of one measurement still drift, from each replica's change of a
/// quantity over its production (the mean of the second half minus that of the first).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct DriftTest {
    /// Mean change over the replicas.
    pub mean: f64,
    /// Its standard error from the replicas' scatter, s/√n (NaN with one replica).
    pub stderr: f64,
    /// Two-sided p-value of a zero mean change, Student's t with n − 1 degrees of freedom; NaN
    /// with fewer than [`MIN_DRIFT_REPLICAS`] replicas.
    pub p_value: f64,
}

impl DriftTest {
    /// No test: every field NaN (a table written before the test existed).
    pub const UNTESTED: DriftTest = DriftTest { mean: f64::NAN, stderr: f64::NAN, p_value: f64::NAN };
}

/// A run's change of a quantity over its production, the input of [`drift_test`]: the mean of
/// the second half of `v` minus that of the first (the middle sample, for odd lengths, in the
/// second).
pub fn half_change(v: &[f64]) -> f64 {
    let mean = |w: &[f64]| w.iter().sum::<f64>() / w.len() as f64;
    let (a, b) = v.split_at(v.len() / 2);
    mean(b) - mean(a)
}

/// Student's t test of a zero mean over the replicas' `changes`. In a steady state each
/// replica's change has mean zero whatever the series' correlation time, and the replicas are
/// independent, so the test needs no autocorrelation estimate: it calls a steady ensemble
/// drifting with probability α exactly (for normal changes, which half-means of long series
/// are). A single run cannot make that distinction when its correlation time is a sizeable
/// share of its length: slow fluctuations and a slow drift look alike. Zero scatter gives p = 1
/// for a zero mean and p = 0 otherwise.
pub fn drift_test(changes: &[f64]) -> DriftTest {
    let n = changes.len();
    let mean = changes.iter().sum::<f64>() / n.max(1) as f64;
    if n < 2 {
        return DriftTest { mean, stderr: f64::NAN, p_value: f64::NAN };
    }
    let s2 = changes.iter().map(|c| (c - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
    let stderr = (s2 / n as f64).sqrt();
    let p_value = if n < MIN_DRIFT_REPLICAS {
        f64::NAN
    } else if stderr == 0.0 {
        if mean == 0.0 { 1.0 } else { 0.0 }
    } else {
        let t = StudentsT::new(0.0, 1.0, (n - 1) as f64).expect("n − 1 ≥ 2 degrees of freedom");
        2.0 * t.sf((mean / stderr).abs())
    };
    DriftTest { mean, stderr, p_value }
}

/// Whether an ensemble is steady in every one of `tests` (one per quantity): each p-value at
/// least [`DRIFT_ALPHA`] divided by the number of tests (Bonferroni), so a steady ensemble fails
/// with probability at most [`DRIFT_ALPHA`]. `None` when a test has no p-value (too few
/// replicas). With no tests there is nothing to fail: `Some(true)`.
pub fn steady_ensemble(tests: &[DriftTest]) -> Option<bool> {
    let level = DRIFT_ALPHA / tests.len() as f64;
    tests.iter().map(|t| (!t.p_value.is_nan()).then_some(t.p_value >= level)).try_fold(true, |all, ok| Some(all && ok?))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand::rngs::Xoshiro256PlusPlus;
    use rand_distr::{Distribution, StandardNormal};

    fn white(n: usize, seed: u64) -> Vec<f64> {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        (0..n).map(|_| StandardNormal.sample(&mut rng)).collect()
    }

    /// Stationary AR(1) with unit variance: x_t = φ x_{t−1} + √(1−φ²) ε_t, g = (1+φ)/(1−φ).
    fn ar1(n: usize, phi: f64, seed: u64) -> Vec<f64> {
        let e = white(n, seed);
        let s = (1.0 - phi * phi).sqrt();
        let mut x = Vec::with_capacity(n);
        let mut v = e[0];
        x.push(v);
        for &eps in &e[1..] {
            v = phi * v + s * eps;
            x.push(v);
        }
        x
    }

    #[test]
    fn block_error_of_white_noise_is_sigma_over_sqrt_n() {
        let x = white(100_000, 5);
        let (m, e) = block_mean_err(&x, 20);
        // Expected error 1/sqrt(1e5) = 0.00316; its own relative scatter with 20 blocks is 1/sqrt(38) ≈ 16 %.
        assert!((e / 0.003162 - 1.0).abs() < 0.5, "stderr {e}");
        assert!(m.abs() < 4.0 * 0.003162, "mean {m}");
    }

    #[test]
    fn ar1_inefficiency_is_recovered() {
        for (phi, seed) in [(0.5, 1), (0.8, 2), (0.95, 3)] {
            let n = 200_000;
            let x = ar1(n, phi, seed);
            let ineff = statistical_inefficiency(&x);
            let g_true = (1.0 + phi) / (1.0 - phi);
            // Sokal: relative standard error of g ≈ √(2(2M+1)/N); allow 4 of them.
            let rel = (2.0 * (2.0 * ineff.window as f64 + 1.0) / n as f64).sqrt();
            assert!(ineff.converged);
            assert!((ineff.g / g_true - 1.0).abs() < 4.0 * rel, "φ={phi}: g {} vs {g_true} (rel err {rel})", ineff.g);
        }
    }

    #[test]
    fn white_noise_has_unit_inefficiency_and_sigma_over_sqrt_n_error() {
        let n = 100_000;
        let x = white(n, 7);
        let (m, e, ineff) = mean_stderr(&x);
        let rel = (2.0 * (2.0 * ineff.window as f64 + 1.0) / n as f64).sqrt();
        assert!((ineff.g - 1.0).abs() < 4.0 * rel, "g {}", ineff.g);
        let e_true = 1.0 / (n as f64).sqrt();
        // stderr ∝ √g: half the relative error of g.
        assert!((e / e_true - 1.0).abs() < 2.0 * rel, "stderr {e}");
        assert!(m.abs() < 4.0 * e_true, "mean {m}");
    }

    #[test]
    fn corrected_errors_are_calibrated_on_ar1_replicas() {
        // 400 independent AR(1) runs (φ = 0.9, g = 19, N = 5000): z = mean/stderr should have unit
        // variance. The sample variance of 400 unit normals has a standard error √(2/399) ≈ 0.071;
        // the finite-N bias of g (≈ 2·M·g/N ≈ −4 % on the variance) is within that.
        let z: Vec<f64> = (0..400)
            .map(|s| {
                let (m, e, _) = mean_stderr(&ar1(5000, 0.9, 100 + s));
                m / e
            })
            .collect();
        let var = z.iter().map(|v| v * v).sum::<f64>() / z.len() as f64;
        assert!((var - 1.0).abs() < 3.0 * 0.071, "var(z) = {var}");
        // Without the correction the variance would be ≈ g = 19.
        let naive: f64 = (0..50)
            .map(|s| {
                let x = ar1(5000, 0.9, 100 + s);
                let m = x.iter().sum::<f64>() / 5000.0;
                let sd = (x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / 5000.0).sqrt();
                (m / (sd / 5000f64.sqrt())).powi(2)
            })
            .sum::<f64>()
            / 50.0;
        assert!(naive > 8.0, "uncorrected var(z) = {naive}");
    }

    #[test]
    fn step_transient_end_is_found() {
        // 20 000 samples of AR(1) noise (φ = 0.5, g = 3), the first 3000 shifted by +3σ.
        let n = 20_000;
        let mut x = ar1(n, 0.5, 11);
        x[..3000].iter_mut().for_each(|v| *v += 3.0);
        let eq = detect_equilibration(&x, 100);
        // Grid spacing 200: the first candidate past the step is 3000; keeping any of the shifted
        // samples inflates g enormously, so t0 must be 3000 (or one candidate later by chance).
        assert!((3000..=3200).contains(&eq.t0), "t0 {}", eq.t0);
        let est = estimate_from(&x, eq.t0);
        assert!(est.mean.abs() < 4.0 * est.stderr, "mean {} ± {}", est.mean, est.stderr);
    }

    #[test]
    fn exponential_transient_is_cut_and_the_mean_is_unbiased() {
        // x_t = 10 e^{−t/400} + AR(1) noise (φ = 0.7, g ≈ 5.7), N = 20 000. The bias of the mean
        // over x[t0..] is ≈ 10·400·e^{−t0/400}/(N−t0); it falls below the stderr (≈ 0.017) for
        // t0 ≳ 1000. The detector should cut at least that and not throw away half the run.
        let n = 20_000;
        let mut x = ar1(n, 0.7, 13);
        x.iter_mut().enumerate().for_each(|(t, v)| *v += 10.0 * (-(t as f64) / 400.0).exp());
        let est = estimate(&x);
        assert!(est.t0_index >= 800 && est.t0_index <= 10_000, "t0 {}", est.t0_index);
        assert!(est.mean.abs() < 4.0 * est.stderr, "mean {} ± {}", est.mean, est.stderr);
        // The whole series is biased by ≈ 10·400/N = 0.2 ≫ the production stderr (and the
        // transient inflates its own g: the detector's n_eff is larger than the whole run's).
        let all = estimate_from(&x, 0);
        assert!(all.mean > 5.0 * est.stderr, "whole-run mean {} vs stderr {}", all.mean, est.stderr);
        assert!(est.n_eff > all.n_eff, "n_eff {} vs whole run {}", est.n_eff, all.n_eff);
        // A stationary series keeps (almost) everything.
        let flat = estimate(&ar1(n, 0.7, 14));
        assert!(flat.t0_index <= n / 4, "stationary t0 {}", flat.t0_index);
    }

    #[test]
    fn drift_test_matches_students_t_by_hand() {
        // Changes 1, 2, 3: mean 2, s = 1, t = 2√3 with 2 degrees of freedom, whose CDF is
        // 1/2 + t/(2√(2 + t²)): p = 1 − 2√3/√14 = 0.0741799…
        let d = drift_test(&[1.0, 2.0, 3.0]);
        assert_eq!(d.mean, 2.0);
        assert!((d.stderr - 1.0 / 3f64.sqrt()).abs() < 1e-15);
        assert!((d.p_value - (1.0 - 2.0 * 3f64.sqrt() / 14f64.sqrt())).abs() < 1e-9, "p {}", d.p_value);
        // Too few replicas for a verdict; zero scatter.
        assert!(drift_test(&[1.0, 2.0]).p_value.is_nan());
        assert!(drift_test(&[4.0]).stderr.is_nan());
        assert_eq!(drift_test(&[0.0; 4]).p_value, 1.0);
        assert_eq!(drift_test(&[0.5; 4]).p_value, 0.0);
    }

    #[test]
    fn steady_ensemble_splits_alpha_over_its_tests() {
        let with = |p: f64| DriftTest { mean: 0.0, stderr: 1.0, p_value: p };
        assert_eq!(steady_ensemble(&[with(0.03), with(0.9)]), Some(true));
        assert_eq!(steady_ensemble(&[with(0.02), with(0.9)]), Some(false));
        assert_eq!(steady_ensemble(&[with(0.04)]), Some(false));
        assert_eq!(steady_ensemble(&[with(f64::NAN), with(0.9)]), None);
    }

    #[test]
    fn drift_test_has_its_size_on_steady_replicas_and_power_on_a_common_drift() {
        // 2000 ensembles of four stationary AR(1) replicas as slow as the sweeps' crosslink counts
        // (φ = 0.95, g = 39 samples, N = 500: about 13 effective samples a run). The rate of
        // p < 0.05 must be 0.05 within 4 binomial errors (√(0.05·0.95/2000) = 0.0049).
        let (n, phi) = (500, 0.95);
        let ensemble = |k: u64, drift: f64| -> DriftTest {
            let changes: Vec<f64> = (0..4)
                .map(|r| {
                    let mut x = ar1(n, phi, 10_000 + 4 * k + r);
                    x.iter_mut().enumerate().for_each(|(t, v)| *v += drift * t as f64 / n as f64);
                    half_change(&x)
                })
                .collect();
            drift_test(&changes)
        };
        let rejected = |trials: u64, drift: f64| {
            (0..trials).filter(|&k| ensemble(k, drift).p_value < 0.05).count() as f64 / trials as f64
        };
        let size = rejected(2000, 0.0);
        assert!((size - 0.05).abs() < 4.0 * 0.0049, "size {size}");
        // A common linear drift of 4σ over the run shifts the half-means by 2σ; a change's own
        // scatter is at most about √(2·g/(N/2)) = 0.56σ (less: the two halves' means are
        // positively correlated), so t ≳ 2/(0.56/2) ≈ 7 on 3 degrees of freedom, rejected in at
        // least about 97 % of ensembles (non-central t); 500 of them have a binomial error under
        // 0.01.
        let power = rejected(500, 4.0);
        assert!(power > 0.9, "power {power}");
    }

    #[test]
    fn replicas_use_their_scatter_and_one_replica_its_own_error() {
        let one = combine_replicas(&[2.0], &[0.3]);
        assert_eq!(one.error_source, ErrorSource::WithinRun);
        assert_eq!(one.stderr, 0.3);
        let many = combine_replicas(&[1.0, 2.0, 3.0], &[0.1, 0.1, 0.1]);
        assert_eq!(many.error_source, ErrorSource::ReplicaScatter);
        assert!((many.mean - 2.0).abs() < 1e-15);
        // s = 1, s/√3.
        assert!((many.stderr - 1.0 / 3f64.sqrt()).abs() < 1e-15);
        assert!((many.within_run_stderr - 0.1 / 3f64.sqrt()).abs() < 1e-15);
    }
}
