//! The two-channel model of the crosslink fractions (paper, Eqs. 12–14) and its fit.
//!
//! x(r) = w_pp (r0 − r)^α / [w_pp (r0 − r)^α + w_pb r^β], w = exp(E_e) with E_e in kBT, so the
//! log-odds of a p–p bond is z = E_e,pp − E_e,pb + α ln(r0 − r) − β ln r. The fit is weighted
//! least squares for (α, β, r0) ("free r0") and for (α, β) at r0 = 1 ("r0 = 1", Appendix D),
//! by a hand-written Levenberg–Marquardt in α, β and ln(r0 − max r) (so r0 > max r; steps to
//! α ≤ 0 or β ≤ 0 are refused), with the analytic Jacobian and the full analytic Hessian of χ²
//! (Gauss–Newton alone crawls along the flat α–r0 valley), from a grid of 48 (12) starts.
//!
//! Which points enter: r = 0 never does (x = 1 there whatever the parameters; no information and
//! no error), it is listed as excluded. At r ≥ r0 the model is x = 0 exactly: in the r0 = 1
//! variant the r = 1 points stay in χ² with that prediction (so both variants see the same data
//! and can be compared) but carry no information on α, β.
//!
//! Errors: `stderr_raw` is from (JᵀWJ)⁻¹ with W = 1/x_err², i.e. taking x_err as the true
//! standard deviations; `stderr_scaled` multiplies it by √(χ²/dof). The 95 % intervals:
//! `ci95_raw` = θ ± 1.96 stderr_raw (Wald), `ci95_profile` from the profile likelihood
//! (Δχ² = 3.84), `ci95_bootstrap` bootstrap percentiles. On 11-point tables like the paper's the
//! Wald intervals of α, β, r0 undercover badly (≈ 0.80–0.84 for 0.95, see the tests); use the
//! profile or bootstrap intervals. r* is nearly linear in the data, and its delta-method error
//! is fine.

use crate::fit_input::Point;
use crate::font::ensure_font;
use nalgebra::{DMatrix, DVector};
use plotters::coord::Shift;
use plotters::prelude::*;
use rand::RngExt;
use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;
use rand_distr::{Distribution, StandardNormal};
use serde::Serialize;
use statrs::distribution::{ChiSquared, ContinuousCDF, FisherSnedecor};
use std::path::Path;

/// The sticky fraction at which the fixed variant's p–p availability vanishes (Appendix D).
pub const R0_FIXED: f64 = 1.0;

/// The 97.5 % quantile of the standard normal.
const Z975: f64 = 1.959963984540054;

/// Which parameters are fitted.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Variant {
    /// α, β and r0 (r0 > max r).
    FreeR0,
    /// α and β with r0 = 1.
    R0One,
}

impl Variant {
    fn names(self) -> &'static [&'static str] {
        match self {
            Variant::FreeR0 => &["alpha", "beta", "r0"],
            Variant::R0One => &["alpha", "beta"],
        }
    }

    fn n_params(self) -> usize {
        self.names().len()
    }
}

/// What keeps a fit from being attempted.
#[derive(Debug, thiserror::Error)]
pub enum FitError {
    /// Too few points whose model value depends on the parameters.
    #[error("{variant:?} fit: {found} informative points (r > 0, and r < 1 when r0 = 1), need {needed}")]
    TooFewPoints {
        /// The variant.
        variant: Variant,
        /// Informative points.
        found: usize,
        /// Parameters + 1.
        needed: usize,
    },
    /// A point with r > 0 has no positive, finite error.
    #[error("point `{point}`: x_err = {x_err} must be positive and finite at r > 0")]
    BadError {
        /// The point's id.
        point: String,
        /// Its error.
        x_err: f64,
    },
}

/// The model's p–p fraction x at sticky fraction `r` (1 at r ≤ 0, 0 at r ≥ r0).
pub fn two_channel_x(alpha: f64, beta: f64, r0: f64, e_pp: f64, e_pb: f64, r: f64) -> f64 {
    if r <= 0.0 {
        1.0
    } else if r >= r0 {
        0.0
    } else {
        logistic(log_odds([alpha, beta, r0], e_pp - e_pb, r))
    }
}

/// The crossover r* where x = y = 1/2, i.e. (r0 − r*)^α / r*^β = exp(E_e,pb − E_e,pp), by
/// bisection on (0, min(r0, 1)); the log-odds decreases monotonically in r, so the root is unique.
/// `None` when it lies beyond r = 1 or the parameters are not positive.
pub fn crossover(alpha: f64, beta: f64, r0: f64, e_pp: f64, e_pb: f64) -> Option<f64> {
    if !(alpha > 0.0 && beta > 0.0 && r0 > 0.0) {
        return None;
    }
    let th = [alpha, beta, r0];
    let de = e_pp - e_pb;
    let (mut lo, mut hi) = (0.0, r0.min(1.0));
    if r0 > 1.0 && log_odds(th, de, 1.0) > 0.0 {
        return None;
    }
    while hi - lo > 1e-15 {
        let mid = 0.5 * (lo + hi);
        if mid <= lo || mid >= hi {
            break;
        }
        if log_odds(th, de, mid) > 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Some(0.5 * (lo + hi))
}

fn log_odds(th: [f64; 3], de: f64, r: f64) -> f64 {
    de + th[0] * (th[2] - r).ln() - th[1] * r.ln()
}

fn logistic(z: f64) -> f64 {
    if z >= 0.0 {
        1.0 / (1.0 + (-z).exp())
    } else {
        let e = z.exp();
        e / (1.0 + e)
    }
}

/// How the fit is run.
#[derive(Clone, Debug)]
pub struct FitOptions {
    /// Bootstrap resamples (0: none).
    pub bootstrap: usize,
    /// Seed of the bootstrap's random numbers.
    pub seed: u64,
    /// Fit only the r0 = 1 variant (no free-r0 fit, no comparison).
    pub r0_fixed_only: bool,
    /// (E_e,pp, E_e,pb) pairs at which r* is wanted besides those present in the data.
    pub crossover_energies: Vec<(f64, f64)>,
}

impl Default for FitOptions {
    fn default() -> Self {
        FitOptions { bootstrap: 1000, seed: 1, r0_fixed_only: false, crossover_energies: Vec::new() }
    }
}

/// One fitted parameter.
#[derive(Clone, Debug, Serialize)]
pub struct Parameter {
    /// `alpha`, `beta` or `r0`.
    pub name: &'static str,
    /// Best-fit value.
    pub value: f64,
    /// Standard error from (JᵀWJ)⁻¹ (x_err taken as exact).
    pub stderr_raw: f64,
    /// `stderr_raw` × √(χ²/dof).
    pub stderr_scaled: f64,
    /// value ± 1.96 stderr_raw (Wald).
    pub ci95_raw: [f64; 2],
    /// 95 % profile-likelihood interval, Δχ² = 3.84 with x_err taken as exact (an unbounded end
    /// is ±∞, null in JSON).
    pub ci95_profile: [f64; 2],
    /// 2.5 % and 97.5 % bootstrap percentiles.
    pub ci95_bootstrap: Option<[f64; 2]>,
}

/// The crossover at one pair of binding energies.
#[derive(Clone, Debug, Serialize)]
pub struct Crossover {
    /// E_e,pp (kBT).
    pub e_pp: f64,
    /// E_e,pb (kBT).
    pub e_pb: f64,
    /// r* of the best fit (`None`: beyond r = 1).
    pub r_star: Option<f64>,
    /// Delta-method standard error of r* from the raw covariance.
    pub stderr_raw: Option<f64>,
    /// 2.5 % and 97.5 % bootstrap percentiles over the resamples with r* ≤ 1.
    pub ci95_bootstrap: Option<[f64; 2]>,
    /// Resamples with r* ≤ 1.
    pub bootstrap_defined: Option<usize>,
}

/// The fit of one variant.
#[derive(Clone, Debug, Serialize)]
pub struct VariantFit {
    /// The variant.
    pub variant: Variant,
    /// Fitted parameters (α, β and, if free, r0).
    pub parameters: Vec<Parameter>,
    /// Raw covariance (JᵀWJ)⁻¹ in the order of `parameters` (NaN if singular).
    pub covariance_raw: Vec<Vec<f64>>,
    /// χ² = Σ ((x − x_model)/x_err)².
    pub chi2: f64,
    /// Points in χ² minus parameters.
    pub dof: usize,
    /// χ²/dof.
    pub chi2_per_dof: f64,
    /// P(χ²_dof ≥ χ²): goodness of fit (None at dof = 0).
    pub p_value: Option<f64>,
    /// AIC = χ² + 2k (Gaussian likelihood with known errors, up to a constant).
    pub aic: f64,
    /// AICc = AIC + 2k(k+1)/(n−k−1) (None when n ≤ k + 1).
    pub aicc: Option<f64>,
    /// Whether Levenberg–Marquardt met its stopping criterion.
    pub converged: bool,
    /// r* at each energy pair.
    pub crossovers: Vec<Crossover>,
    /// Bootstrap resamples whose fit did not converge (left out of the intervals).
    pub bootstrap_failed: Option<usize>,
}

impl VariantFit {
    /// The best-fit (α, β, r0) (r0 = 1 for the fixed variant).
    pub fn theta(&self) -> [f64; 3] {
        let p = &self.parameters;
        [p[0].value, p[1].value, p.get(2).map_or(R0_FIXED, |q| q.value)]
    }
}

/// Free r0 against r0 = 1 on the same points.
#[derive(Clone, Debug, Serialize)]
pub struct Comparison {
    /// χ²(r0 = 1) − χ²(free), clamped at 0.
    pub delta_chi2: f64,
    /// F = Δχ² / (χ²_free/dof_free) (one extra parameter).
    pub f_statistic: f64,
    /// P(F_{1,dof_free} ≥ F).
    pub f_p_value: f64,
    /// Likelihood-ratio p-value of Δχ² with known errors: P(χ²₁ ≥ Δχ²), halved when r0 = 1 is
    /// the boundary of the free model (the table has r = 1 points: r0 > max r = 1), where the
    /// statistic follows ½χ²₀ + ½χ²₁.
    pub lr_p_value: f64,
    /// Whether r0 = 1 is the free model's boundary (the F p-value is then conservative).
    pub boundary: bool,
    /// AIC(r0 = 1) − AIC(free): positive favours free r0.
    pub delta_aic: f64,
    /// AICc(r0 = 1) − AICc(free), when both exist.
    pub delta_aicc: Option<f64>,
}

/// A point left out of the fit.
#[derive(Clone, Debug, Serialize)]
pub struct Excluded {
    /// The point's id.
    pub id: String,
    /// Its sticky fraction.
    pub r: f64,
    /// Its measured x.
    pub x: f64,
    /// Why.
    pub reason: &'static str,
}

/// How the bootstrap resampled.
#[derive(Clone, Debug, Serialize)]
pub struct Bootstrap {
    /// Resamples.
    pub resamples: usize,
    /// Seed.
    pub seed: u64,
    /// Points whose replicas were resampled with replacement (two or more replicas).
    pub replica_points: usize,
    /// Single-replica points redrawn as x ~ N(x, x_err).
    pub parametric_points: usize,
    /// The weights of every refit.
    pub weights: &'static str,
}

/// Everything the two-channel fit produces.
#[derive(Clone, Debug, Serialize)]
pub struct TwoChannelFit {
    /// Points in χ² (r > 0).
    pub n_points: usize,
    /// Points left out.
    pub excluded: Vec<Excluded>,
    /// What the two standard errors of each parameter mean.
    pub errors: &'static str,
    /// The bootstrap settings, if one was run.
    pub bootstrap: Option<Bootstrap>,
    /// α, β, r0 free (absent with `r0_fixed_only`).
    pub free_r0: Option<VariantFit>,
    /// α, β at r0 = 1.
    pub r0_one: VariantFit,
    /// Free against fixed r0 (absent with `r0_fixed_only`).
    pub comparison: Option<Comparison>,
    /// The same fit on the points with r < 1 only, when the table has r = 1 points and enough
    /// others: at r = 1 the r0 = 1 model must give x = 0, so there the comparison mostly
    /// measures that one point; below 1 it compares the two laws where both can bend.
    pub below_one: Option<Box<TwoChannelFit>>,
}

#[derive(Clone, Copy)]
struct Obs {
    r: f64,
    de: f64,
    x: f64,
    sigma: f64,
}

/// A variant with its reparametrisation u ↦ θ.
#[derive(Clone, Copy)]
struct Model {
    variant: Variant,
    r_max: f64,
}

impl Model {
    fn theta(&self, u: &[f64]) -> [f64; 3] {
        let r0 = match self.variant {
            Variant::FreeR0 => self.r_max + u[2].exp(),
            Variant::R0One => R0_FIXED,
        };
        [u[0], u[1], r0]
    }

    /// Indices of all its parameters.
    fn all(&self) -> &'static [usize] {
        &[0, 1, 2][..self.variant.n_params()]
    }

    /// χ² at `u`, infinite outside α, β > 0.
    fn chi2(&self, obs: &[Obs], xs: &[f64], u: &[f64]) -> f64 {
        if u[0] > 0.0 && u[1] > 0.0 { chi2(obs, xs, self.theta(u)) } else { f64::INFINITY }
    }

    /// dθ_j/du_j (the map is diagonal).
    fn dtheta(&self, th: [f64; 3]) -> [f64; 3] {
        [1.0, 1.0, th[2] - self.r_max]
    }

    fn starts(&self) -> Vec<Vec<f64>> {
        let mut s = Vec::new();
        for a in [0.5f64, 1.5, 3.0, 6.0] {
            for b in [0.3f64, 1.0, 3.0] {
                match self.variant {
                    Variant::FreeR0 => s.extend([0.02f64, 0.2, 1.0, 5.0].map(|c| vec![a, b, c.ln()])),
                    Variant::R0One => s.push(vec![a, b]),
                }
            }
        }
        s
    }
}

fn model_x(th: [f64; 3], o: &Obs) -> f64 {
    if o.r >= th[2] { 0.0 } else { logistic(log_odds(th, o.de, o.r)) }
}

fn chi2(obs: &[Obs], xs: &[f64], th: [f64; 3]) -> f64 {
    obs.iter().zip(xs).map(|(o, x)| ((x - model_x(th, o)) / o.sigma).powi(2)).sum()
}

/// J_ij = ∂x_model,i/∂θ_j / σ_i (k columns).
fn jacobian(obs: &[Obs], th: [f64; 3], k: usize) -> DMatrix<f64> {
    DMatrix::from_fn(obs.len(), k, |i, j| {
        let o = &obs[i];
        if o.r >= th[2] {
            return 0.0;
        }
        let m = model_x(th, o);
        let dz = match j {
            0 => (th[2] - o.r).ln(),
            1 => -o.r.ln(),
            _ => th[0] / (th[2] - o.r),
        };
        m * (1.0 - m) * dz / o.sigma
    })
}

struct Lm {
    u: Vec<f64>,
    chi2: f64,
    converged: bool,
}

const MAX_ITER: usize = 500;

/// Σ_i res_i ∂²x_model,i/∂u_a∂u_b / σ_i, the second-order part of the χ²/2 Hessian, with
/// res_i = (x_i − x_model,i)/σ_i. Gauss–Newton drops it; here it is kept because the α–r0 valley
/// is flat enough that Gauss–Newton converges only linearly (factor ≈ 0.95 a step) along it.
fn curvature(obs: &[Obs], xs: &[f64], th: [f64; 3], d: [f64; 3], k: usize) -> DMatrix<f64> {
    let mut h = DMatrix::zeros(k, k);
    for (o, x) in obs.iter().zip(xs) {
        if o.r >= th[2] {
            continue;
        }
        let m = model_x(th, o);
        let (m1, m2) = (m * (1.0 - m), m * (1.0 - m) * (1.0 - 2.0 * m));
        let s = th[2] - o.r;
        let z = [s.ln(), -o.r.ln(), th[0] / s];
        let w = (x - m) / (o.sigma * o.sigma);
        for a in 0..k {
            for b in 0..k {
                let zab = match (a.min(b), a.max(b)) {
                    (0, 2) => 1.0 / s,
                    (2, 2) => -th[0] / (s * s),
                    _ => 0.0,
                };
                // θ_2 = r_max + e^{u_2}: ∂²θ_2/∂u_2² = dθ_2/du_2; α, β enter linearly.
                let chain = if a == b && a == 2 { m1 * z[2] * d[2] } else { 0.0 };
                h[(a, b)] += w * ((m2 * z[a] * z[b] + m1 * zab) * d[a] * d[b] + chain);
            }
        }
    }
    h
}

/// Levenberg–Marquardt from `u0` on the full χ²/2 Hessian (JᵀJ minus [`curvature`]), damped by
/// λ·diag(JᵀJ) (Marquardt's scaling); a step that is not a descent, leaves α, β > 0 or meets an
/// indefinite damped Hessian is refused and λ raised. Only the parameters listed in `free` move.
fn levenberg_marquardt(obs: &[Obs], xs: &[f64], model: Model, u0: &[f64], free: &[usize]) -> Lm {
    let k = model.variant.n_params();
    let f = free.len();
    let mut u = u0.to_vec();
    let mut c2 = model.chi2(obs, xs, &u);
    let mut lambda = 1e-3;
    for _ in 0..MAX_ITER {
        let th = model.theta(&u);
        let d = model.dtheta(th);
        let mut j = jacobian(obs, th, k);
        for c in 0..k {
            j.column_mut(c).scale_mut(d[c]);
        }
        let res = DVector::from_iterator(obs.len(), obs.iter().zip(xs).map(|(o, x)| (x - model_x(th, o)) / o.sigma));
        let jtj_all = j.transpose() * &j;
        let hess_all = &jtj_all - curvature(obs, xs, th, d, k);
        let g_all = j.transpose() * res;
        let jtj = DMatrix::from_fn(f, f, |a, b| jtj_all[(free[a], free[b])]);
        let hess = DMatrix::from_fn(f, f, |a, b| hess_all[(free[a], free[b])]);
        let g = DVector::from_fn(f, |a, _| g_all[free[a]]);
        let floor = 1e-12 * jtj.diagonal().amax();
        loop {
            let mut aa = hess.clone();
            for c in 0..f {
                aa[(c, c)] += lambda * jtj[(c, c)].max(floor);
            }
            let step = aa.cholesky().map(|ch| ch.solve(&g));
            let accepted = step.as_ref().and_then(|s| {
                let mut un = u.clone();
                for (a, &i) in free.iter().enumerate() {
                    un[i] += s[a];
                }
                let cn = model.chi2(obs, xs, &un);
                (cn < c2).then_some((un, cn))
            });
            match accepted {
                Some((un, cn)) => {
                    let small_step = step.is_some_and(|s| s.amax() < 1e-10);
                    let small_gain = c2 - cn <= 1e-12 * cn;
                    u = un;
                    c2 = cn;
                    lambda = (lambda / 10.0).max(1e-12);
                    if small_step || small_gain {
                        return Lm { u, chi2: c2, converged: true };
                    }
                    break;
                }
                None => {
                    lambda *= 10.0;
                    if lambda > 1e16 {
                        // No step lowers χ²: at the minimum to rounding.
                        return Lm { u, chi2: c2, converged: c2.is_finite() };
                    }
                }
            }
        }
    }
    Lm { u, chi2: c2, converged: false }
}

/// The best of LM from `start` (when given and converged) or from every grid start.
fn best_fit(obs: &[Obs], xs: &[f64], model: Model, start: Option<&[f64]>) -> Lm {
    if let Some(s) = start {
        let lm = levenberg_marquardt(obs, xs, model, s, model.all());
        if lm.converged {
            return lm;
        }
    }
    model
        .starts()
        .iter()
        .map(|s| levenberg_marquardt(obs, xs, model, s, model.all()))
        .min_by(|a, b| a.chi2.total_cmp(&b.chi2))
        .expect("the start grid is not empty")
}

/// Δχ² bounding the 95 % profile-likelihood interval (the 95 % quantile of χ²₁).
const PROFILE_DCHI2: f64 = 3.841458820694124;

/// The 95 % profile-likelihood interval of parameter `j`: the values v at which the χ² minimised
/// over the other parameters with θ_j = v exceeds the best χ² by less than 3.84. Each end is found
/// by doubling steps (from the Wald error `sigma`) out of the best fit and then bisection, every
/// inner fit starting from the last one inside. An end is the bound (0 for α, β; max r for r0)
/// when the profile stays below 3.84 up to it, and ±∞ when it never gets there.
fn profile_interval(obs: &[Obs], xs: &[f64], model: Model, best: &Lm, j: usize, sigma: f64) -> [f64; 2] {
    let others: Vec<usize> = model.all().iter().copied().filter(|&i| i != j).collect();
    let hat = model.theta(&best.u)[j];
    let bound = if j == 2 { model.r_max } else { 0.0 };
    let profile = |v: f64, start: &[f64]| {
        let mut u = start.to_vec();
        u[j] = if j == 2 { (v - model.r_max).ln() } else { v };
        let lm = levenberg_marquardt(obs, xs, model, &u, &others);
        (lm.chi2 - best.chi2, lm.u)
    };
    let step0 = if sigma.is_finite() && sigma > 0.0 { sigma } else { 0.1 * hat.abs().max(1e-3) };
    [-1.0, 1.0].map(|dir: f64| {
        let (mut v_in, mut u_in) = (hat, best.u.clone());
        let mut v_out = None;
        let mut step = step0;
        for _ in 0..60 {
            let mut v = v_in + dir * step;
            let at_bound = dir < 0.0 && v <= bound;
            if at_bound {
                v = bound + 1e-9 * (v_in - bound);
            }
            let (d, u) = profile(v, &u_in);
            // NaN (a failed inner fit) counts as outside.
            if d.is_nan() || d >= PROFILE_DCHI2 {
                v_out = Some(v);
                break;
            }
            if at_bound {
                return bound;
            }
            (v_in, u_in) = (v, u);
            step *= 2.0;
        }
        let Some(mut v_out) = v_out else { return dir * f64::INFINITY };
        while (v_out - v_in).abs() > 1e-9 * (1.0 + hat.abs()) {
            let mid = 0.5 * (v_in + v_out);
            let (d, u) = profile(mid, &u_in);
            if d < PROFILE_DCHI2 {
                (v_in, u_in) = (mid, u);
            } else {
                v_out = mid;
            }
        }
        0.5 * (v_in + v_out)
    })
}

/// Parameters and r* of one (re)fit, kept by the bootstrap.
struct Draw {
    theta: [f64; 3],
    r_star: Vec<Option<f64>>,
}

fn percentile_ci(mut v: Vec<f64>) -> Option<[f64; 2]> {
    if v.len() < 2 {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let q = |p: f64| {
        let h = p * (v.len() - 1) as f64;
        let (i, f) = (h.floor() as usize, h.fract());
        v[i] + f * (v[(i + 1).min(v.len() - 1)] - v[i])
    };
    Some([q(0.025), q(0.975)])
}

fn covariance(obs: &[Obs], th: [f64; 3], k: usize) -> DMatrix<f64> {
    let j = jacobian(obs, th, k);
    let a = j.transpose() * j;
    a.clone()
        .cholesky()
        .map(|c| c.inverse())
        .or_else(|| a.try_inverse())
        .unwrap_or_else(|| DMatrix::from_element(k, k, f64::NAN))
}

/// Delta-method standard error of r*: ∂r*/∂θ = −(∂z/∂θ)/(∂z/∂r).
fn crossover_stderr(th: [f64; 3], r: f64, cov: &DMatrix<f64>) -> f64 {
    let k = cov.nrows();
    let dzdr = -th[0] / (th[2] - r) - th[1] / r;
    let grad = DVector::from_iterator(
        k,
        [(th[2] - r).ln(), -r.ln(), th[0] / (th[2] - r)].into_iter().take(k).map(|dz| -dz / dzdr),
    );
    (grad.transpose() * cov * &grad)[(0, 0)].sqrt()
}

fn summarize(obs: &[Obs], model: Model, lm: &Lm, pairs: &[(f64, f64)], draws: Option<(&[Draw], usize)>) -> VariantFit {
    let variant = model.variant;
    let k = variant.n_params();
    let th = model.theta(&lm.u);
    let n = obs.len();
    let dof = n - k;
    let chi2_per_dof = lm.chi2 / dof as f64;
    let cov = covariance(obs, th, k);
    let scale = chi2_per_dof.sqrt();
    let xs: Vec<f64> = obs.iter().map(|o| o.x).collect();
    let xs = xs.as_slice();
    let parameters = variant
        .names()
        .iter()
        .enumerate()
        .map(|(j, &name)| {
            let se = cov[(j, j)].sqrt();
            Parameter {
                name,
                value: th[j],
                stderr_raw: se,
                stderr_scaled: se * scale,
                ci95_raw: [th[j] - Z975 * se, th[j] + Z975 * se],
                ci95_profile: profile_interval(obs, xs, model, lm, j, se),
                ci95_bootstrap: draws.and_then(|(d, _)| percentile_ci(d.iter().map(|d| d.theta[j]).collect())),
            }
        })
        .collect();
    let crossovers = pairs
        .iter()
        .enumerate()
        .map(|(i, &(e_pp, e_pb))| {
            let r_star = crossover(th[0], th[1], th[2], e_pp, e_pb);
            let boot: Option<Vec<f64>> = draws.map(|(d, _)| d.iter().filter_map(|d| d.r_star[i]).collect());
            Crossover {
                e_pp,
                e_pb,
                r_star,
                stderr_raw: r_star.map(|r| crossover_stderr(th, r, &cov)),
                bootstrap_defined: boot.as_ref().map(Vec::len),
                ci95_bootstrap: boot.and_then(percentile_ci),
            }
        })
        .collect();
    let aic = lm.chi2 + 2.0 * k as f64;
    VariantFit {
        variant,
        parameters,
        covariance_raw: (0..k).map(|i| (0..k).map(|j| cov[(i, j)]).collect()).collect(),
        chi2: lm.chi2,
        dof,
        chi2_per_dof,
        p_value: (dof > 0).then(|| ChiSquared::new(dof as f64).map(|d| d.sf(lm.chi2)).unwrap_or(f64::NAN)),
        aic,
        aicc: (n > k + 1).then(|| aic + 2.0 * (k * (k + 1)) as f64 / (n - k - 1) as f64),
        converged: lm.converged,
        crossovers,
        bootstrap_failed: draws.map(|(_, failed)| failed),
    }
}

/// Fits the two-channel model to `points` (see the module documentation).
pub fn fit_two_channel(points: &[Point], opts: &FitOptions) -> Result<TwoChannelFit, FitError> {
    let mut excluded = Vec::new();
    let mut used = Vec::new();
    for p in points {
        if p.r <= 0.0 {
            excluded.push(Excluded {
                id: p.id.clone(),
                r: p.r,
                x: p.x,
                reason: "r = 0: the model gives x = 1 whatever the parameters",
            });
        } else if !(p.x_err > 0.0 && p.x_err.is_finite()) {
            return Err(FitError::BadError { point: p.id.clone(), x_err: p.x_err });
        } else {
            used.push(p);
        }
    }
    let obs: Vec<Obs> = used.iter().map(|p| Obs { r: p.r, de: p.e_pp - p.e_pb, x: p.x, sigma: p.x_err }).collect();
    let xs: Vec<f64> = obs.iter().map(|o| o.x).collect();
    let r_max = obs.iter().map(|o| o.r).fold(0.0, f64::max);

    let mut models = vec![Model { variant: Variant::R0One, r_max }];
    if !opts.r0_fixed_only {
        models.insert(0, Model { variant: Variant::FreeR0, r_max });
    }
    for m in &models {
        let needed = m.variant.n_params() + 1;
        let found = obs.iter().filter(|o| m.variant == Variant::FreeR0 || o.r < R0_FIXED).count();
        if found < needed {
            return Err(FitError::TooFewPoints { variant: m.variant, found, needed });
        }
    }

    let mut pairs: Vec<(f64, f64)> = Vec::new();
    for pair in used.iter().map(|p| (p.e_pp, p.e_pb)).chain(opts.crossover_energies.iter().copied()) {
        if !pairs.contains(&pair) {
            pairs.push(pair);
        }
    }

    let fits: Vec<Lm> = models.iter().map(|&m| best_fit(&obs, &xs, m, None)).collect();

    let mut draws: Vec<(Vec<Draw>, usize)> = models.iter().map(|_| (Vec::new(), 0)).collect();
    let bootstrap = (opts.bootstrap > 0).then(|| {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(opts.seed);
        let mut xb = vec![0.0; obs.len()];
        for _ in 0..opts.bootstrap {
            for (x, p) in xb.iter_mut().zip(&used) {
                let n = p.replicas.len();
                *x = if n >= 2 {
                    (0..n).map(|_| p.replicas[rng.random_range(0..n)]).sum::<f64>() / n as f64
                } else {
                    let e: f64 = StandardNormal.sample(&mut rng);
                    p.x + p.x_err * e
                };
            }
            for ((m, lm), (d, failed)) in models.iter().zip(&fits).zip(draws.iter_mut()) {
                let b = best_fit(&obs, &xb, *m, Some(&lm.u));
                if b.converged {
                    let theta = m.theta(&b.u);
                    let r_star =
                        pairs.iter().map(|&(pp, pb)| crossover(theta[0], theta[1], theta[2], pp, pb)).collect();
                    d.push(Draw { theta, r_star });
                } else {
                    *failed += 1;
                }
            }
        }
        let replica_points = used.iter().filter(|p| p.replicas.len() >= 2).count();
        Bootstrap {
            resamples: opts.bootstrap,
            seed: opts.seed,
            replica_points,
            parametric_points: used.len() - replica_points,
            weights: "every refit keeps the original x_err as weights",
        }
    });

    let mut variants: Vec<VariantFit> = models
        .iter()
        .zip(&fits)
        .zip(&draws)
        .map(|((m, lm), (d, f))| summarize(&obs, *m, lm, &pairs, bootstrap.as_ref().map(|_| (d.as_slice(), *f))))
        .collect();
    let r0_one = variants.pop().expect("the r0 = 1 variant is always fitted");
    let free_r0 = variants.pop();
    let comparison = free_r0.as_ref().map(|free| {
        let n = obs.len();
        let delta_chi2 = (r0_one.chi2 - free.chi2).max(0.0);
        let f_statistic = delta_chi2 / (free.chi2 / free.dof as f64);
        let boundary = r_max >= R0_FIXED;
        let lr = ChiSquared::new(1.0).map(|d| d.sf(delta_chi2)).unwrap_or(f64::NAN);
        Comparison {
            delta_chi2,
            f_statistic,
            // An exact free fit (χ² = 0) gives F = ∞, where the distribution's tail is 0 (statrs
            // refuses it).
            f_p_value: if f_statistic.is_infinite() {
                0.0
            } else if f_statistic.is_nan() {
                f64::NAN
            } else {
                FisherSnedecor::new(1.0, (n - 3) as f64).map(|d| d.sf(f_statistic)).unwrap_or(f64::NAN)
            },
            lr_p_value: if boundary { 0.5 * lr } else { lr },
            boundary,
            delta_aic: r0_one.aic - free.aic,
            delta_aicc: r0_one.aicc.zip(free.aicc).map(|(a, b)| a - b),
        }
    });
    let below_one = if !opts.r0_fixed_only && r_max >= R0_FIXED {
        let rest: Vec<Point> = points.iter().filter(|p| p.r < R0_FIXED).cloned().collect();
        fit_two_channel(&rest, opts).ok().map(Box::new)
    } else {
        None
    };
    Ok(TwoChannelFit {
        below_one,
        n_points: obs.len(),
        excluded,
        errors: "stderr_raw from (J^T W J)^-1 with W = 1/x_err^2 (x_err taken as exact); \
                 stderr_scaled = stderr_raw * sqrt(chi2/dof); ci95_raw = value ± 1.96 stderr_raw (Wald, \
                 undercovers for alpha, beta, r0); ci95_profile: profile likelihood, delta chi2 = 3.84; \
                 ci95_bootstrap: percentiles",
        bootstrap,
        free_r0,
        r0_one,
        comparison,
    })
}

/// What went wrong drawing a plot.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// The extension is neither `.png` nor `.svg`.
    #[error("{0}: plot file must end in .png or .svg")]
    Extension(String),
    /// The backend failed.
    #[error("{path}: {message}")]
    Draw {
        /// The plot file.
        path: String,
        /// The backend's message.
        message: String,
    },
}

/// Plots x(r) and y(r) of `points` with error bars and the fitted curves of both variants
/// (thick: free r0, thin: r0 = 1), one colour per energy pair, as PNG or SVG by the extension.
pub fn plot_two_channel(path: &Path, points: &[Point], fit: &TwoChannelFit) -> Result<(), PlotError> {
    ensure_font();
    let name = path.display().to_string();
    let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
    let size = (960, 640);
    let message = match ext.as_deref() {
        Some("png") => draw(BitMapBackend::new(path, size).into_drawing_area(), points, fit),
        Some("svg") => draw(SVGBackend::new(path, size).into_drawing_area(), points, fit),
        _ => return Err(PlotError::Extension(name)),
    };
    message.map_err(|message| PlotError::Draw { path: name, message })
}

/// A vertical bar over y ± e at x with short caps.
fn error_bar(x: f64, y: f64, e: f64, color: RGBAColor) -> PathElement<(f64, f64)> {
    let c = 0.006;
    PathElement::new(
        vec![(x - c, y - e), (x + c, y - e), (x, y - e), (x, y + e), (x - c, y + e), (x + c, y + e)],
        color.stroke_width(1),
    )
}

fn draw<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, points: &[Point], fit: &TwoChannelFit) -> Result<(), String> {
    let e = |err: DrawingAreaErrorKind<DB::ErrorType>| err.to_string();
    root.fill(&WHITE).map_err(e)?;
    let mut chart = ChartBuilder::on(&root)
        .caption("Two-channel fit: x = p–p, y = p–b fraction", ("sans-serif", 24))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(55)
        .build_cartesian_2d(0f64..1f64, -0.02f64..1.05f64)
        .map_err(e)?;
    chart.configure_mesh().x_desc("sticky fraction r").y_desc("bond fraction").draw().map_err(e)?;
    let mut pairs: Vec<(f64, f64)> = Vec::new();
    for p in points {
        if !pairs.contains(&(p.e_pp, p.e_pb)) {
            pairs.push((p.e_pp, p.e_pb));
        }
    }
    let grid: Vec<f64> = (0..=400).map(|i| i as f64 / 400.0).collect();
    let mut curves: Vec<(&VariantFit, u32, &str)> = fit.free_r0.iter().map(|v| (v, 3, "free r0")).collect();
    curves.push((&fit.r0_one, 1, "r0 = 1"));
    for (i, &(e_pp, e_pb)) in pairs.iter().enumerate() {
        let color = Palette99::pick(i).to_rgba();
        let here: Vec<&Point> = points.iter().filter(|p| (p.e_pp, p.e_pb) == (e_pp, e_pb)).collect();
        chart
            .draw_series(here.iter().map(|p| error_bar(p.r, p.x, p.x_err, color)))
            .map_err(e)?
            .label(format!("x, E_pp = {e_pp}, E_pb = {e_pb}"))
            .legend(move |(x, y)| Circle::new((x, y), 4, color.filled()));
        chart.draw_series(here.iter().map(|p| Circle::new((p.r, p.x), 4, color.filled()))).map_err(e)?;
        chart
            .draw_series(here.iter().map(|p| error_bar(p.r, p.y, p.y_err, color)))
            .map_err(e)?
            .label(format!("y, E_pp = {e_pp}, E_pb = {e_pb}"))
            .legend(move |(x, y)| TriangleMarker::new((x, y), 5, color));
        chart.draw_series(here.iter().map(|p| TriangleMarker::new((p.r, p.y), 5, color))).map_err(e)?;
        for &(v, width, label) in &curves {
            let [a, b, r0] = v.theta();
            let x: Vec<(f64, f64)> = grid.iter().map(|&r| (r, two_channel_x(a, b, r0, e_pp, e_pb, r))).collect();
            chart
                .draw_series(LineSeries::new(x.iter().copied(), color.stroke_width(width)))
                .map_err(e)?
                .label(format!("{label}: α = {a:.2}, β = {b:.2}, r0 = {r0:.2}"))
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], color.stroke_width(width)));
            chart
                .draw_series(LineSeries::new(x.iter().map(|&(r, x)| (r, 1.0 - x)), color.stroke_width(width)))
                .map_err(e)?;
        }
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::MiddleRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .draw()
        .map_err(e)?;
    root.present().map_err(e)
}

#[cfg(test)]
mod tests {
    use super::*;

    const TRUE: [f64; 3] = [2.5, 0.8, 1.2];

    fn rs() -> Vec<f64> {
        (0..=10).map(|i| i as f64 / 10.0).collect()
    }

    /// Binomial-like errors of a fraction from about 400 bonds, √(x(1−x)/400), at least 0.002.
    fn synthetic(th: [f64; 3], e: (f64, f64), noise: Option<&mut Xoshiro256PlusPlus>) -> Vec<Point> {
        let mut noise = noise;
        rs().into_iter()
            .map(|r| {
                let x = two_channel_x(th[0], th[1], th[2], e.0, e.1, r);
                let s = (x * (1.0 - x) / 400.0).sqrt().max(0.002);
                let xo = match noise.as_deref_mut() {
                    Some(rng) => x + s * Distribution::<f64>::sample(&StandardNormal, rng),
                    None => x,
                };
                Point::single(r, e.0, e.1, xo, s)
            })
            .collect()
    }

    fn no_boot() -> FitOptions {
        FitOptions { bootstrap: 0, ..FitOptions::default() }
    }

    #[test]
    fn crossover_solves_the_balance_condition() {
        let [a, b, r0] = TRUE;
        for (pp, pb) in [(4.0, 4.0), (3.0, 5.0), (5.0, 3.0)] {
            let r = crossover(a, b, r0, pp, pb).unwrap();
            assert!((two_channel_x(a, b, r0, pp, pb, r) - 0.5).abs() < 1e-12);
            assert!(((r0 - r).powf(a) / r.powf(b) - f64::exp(pb - pp)).abs() < 1e-9);
        }
        // p–p strongly favoured: x(1) > 1/2, no crossover in [0, 1].
        assert_eq!(crossover(a, b, r0, 9.0, 4.0), None);
        // r0 = 1: the root is below 1 always.
        assert!(crossover(a, b, 1.0, 9.0, 4.0).unwrap() < 1.0);
        assert_eq!(two_channel_x(a, b, 1.0, 4.0, 4.0, 1.0), 0.0);
        assert_eq!(two_channel_x(a, b, 1.0, 4.0, 4.0, 0.0), 1.0);
    }

    #[test]
    fn noiseless_data_are_recovered_exactly() {
        let mut pts = synthetic(TRUE, (4.0, 4.0), None);
        pts.extend(synthetic(TRUE, (3.0, 4.5), None).into_iter().skip(1));
        let f = fit_two_channel(&pts, &no_boot()).unwrap();
        let free = f.free_r0.as_ref().unwrap();
        assert!(free.converged);
        for (p, t) in free.parameters.iter().zip(TRUE) {
            assert!((p.value - t).abs() < 1e-7, "{} = {} vs {t}", p.name, p.value);
        }
        assert!(free.chi2 < 1e-10, "χ² {}", free.chi2);
        assert_eq!((f.n_points, free.dof, f.r0_one.dof), (20, 17, 18));
        assert_eq!(f.excluded.len(), 1);
        let rs = crossover(TRUE[0], TRUE[1], TRUE[2], 3.0, 4.5).unwrap();
        assert!((free.crossovers[1].r_star.unwrap() - rs).abs() < 1e-8);
        // r0 = 1 cannot describe it: the comparison says so.
        let c = f.comparison.as_ref().unwrap();
        // Its misfit is mostly the r = 1 points (x = 0.018 and 0.032 against 0 with errors ≈ 0.007).
        assert!(c.boundary && c.delta_chi2 > 8.0 && c.lr_p_value < 0.01 && c.delta_aic > 0.0, "{c:?}");
        // The same comparison without the r = 1 points: 18 points, the free fit still exact.
        let below = f.below_one.as_ref().expect("the table has r = 1 points");
        assert_eq!(below.n_points, 18);
        assert!(below.below_one.is_none() && below.free_r0.as_ref().unwrap().chi2 < 1e-10);
        assert!(below.comparison.as_ref().unwrap().delta_chi2 > 0.0);
        // Noiseless data generated at r0 = 1 are recovered by the fixed variant.
        let g = fit_two_channel(&synthetic([3.0, 0.6, 1.0], (4.0, 4.0), None), &no_boot()).unwrap();
        assert!((g.r0_one.parameters[0].value - 3.0).abs() < 1e-7 && (g.r0_one.parameters[1].value - 0.6).abs() < 1e-7);
        assert!(g.r0_one.chi2 < 1e-10);
    }

    /// The fraction of `n` draws in which the 95 % interval covers the truth must be within three
    /// binomial standard errors of 0.95.
    fn check_coverage(what: &str, hits: usize, n: u64) {
        let frac = hits as f64 / n as f64;
        let tol = 3.0 * (0.95 * 0.05 / n as f64).sqrt();
        assert!((frac - 0.95).abs() < tol, "{what}: coverage {frac} of {n}, need 0.95 ± {tol:.3}");
    }

    #[test]
    fn profile_intervals_cover_at_the_nominal_rate() {
        // 400 tables at the true parameters; the profile-likelihood intervals of α, β, r0 and the
        // Wald interval of r* must cover at 0.95 ± 0.033. (The Wald intervals of α, β, r0 do not:
        // about 0.82, 0.84 and 0.80 here. The r = 1 point, x = 0.018 ± 0.007, alone pins r0 > 1,
        // and that makes α, r0 and β strongly and nonlinearly correlated.)
        let n: u64 = 400;
        let [a, b, r0] = TRUE;
        let rs_true = crossover(a, b, r0, 4.0, 4.0).unwrap();
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(2026);
        let mut hits = [0usize; 4];
        let mut wald = [0usize; 3];
        let mut chi2_sum = 0.0;
        for _ in 0..n {
            let f = fit_two_channel(&synthetic(TRUE, (4.0, 4.0), Some(&mut rng)), &no_boot()).unwrap();
            let free = f.free_r0.unwrap();
            assert!(free.converged);
            chi2_sum += free.chi2;
            for (j, (p, t)) in free.parameters.iter().zip(TRUE).enumerate() {
                assert!(p.ci95_profile[0] < p.value && p.value < p.ci95_profile[1], "{p:?}");
                hits[j] += usize::from(p.ci95_profile[0] <= t && t <= p.ci95_profile[1]);
                wald[j] += usize::from(p.ci95_raw[0] <= t && t <= p.ci95_raw[1]);
            }
            let c = &free.crossovers[0];
            let (r, s) = (c.r_star.unwrap(), c.stderr_raw.unwrap());
            hits[3] += usize::from((r - rs_true).abs() <= Z975 * s);
        }
        eprintln!("profile/r* coverage {hits:?}, Wald {wald:?} of {n}");
        for (name, h) in ["alpha", "beta", "r0", "r*"].iter().zip(hits) {
            check_coverage(name, h, n);
        }
        // ⟨χ²⟩ = dof = 7 with a standard error of √(2·7/400) ≈ 0.19: the fits find the minimum.
        assert!((chi2_sum / n as f64 - 7.0).abs() < 4.0 * 0.19, "mean χ² {}", chi2_sum / n as f64);
    }

    #[test]
    fn bootstrap_intervals_cover_at_the_nominal_rate() {
        let n: u64 = 100;
        let [a, b, r0] = TRUE;
        let rs_true = crossover(a, b, r0, 4.0, 4.0).unwrap();
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(7);
        let mut hits = [0usize; 4];
        for i in 0..n {
            let opts = FitOptions { bootstrap: 200, seed: i, ..FitOptions::default() };
            let f = fit_two_channel(&synthetic(TRUE, (4.0, 4.0), Some(&mut rng)), &opts).unwrap();
            let free = f.free_r0.unwrap();
            assert_eq!(free.bootstrap_failed, Some(0));
            for (h, (p, t)) in hits.iter_mut().zip(free.parameters.iter().zip(TRUE)) {
                let ci = p.ci95_bootstrap.unwrap();
                *h += usize::from(ci[0] <= t && t <= ci[1]);
            }
            let c = &free.crossovers[0];
            let ci = c.ci95_bootstrap.unwrap();
            let r = c.r_star.unwrap();
            assert!(ci[0] < r && r < ci[1], "r* {r} outside its interval {ci:?}");
            hits[3] += usize::from(ci[0] <= rs_true && rs_true <= ci[1]);
        }
        eprintln!("bootstrap coverage {hits:?} of {n}");
        for (name, h) in ["alpha", "beta", "r0", "r*"].iter().zip(hits) {
            check_coverage(name, h, n);
        }
    }

    #[test]
    fn replicas_are_resampled_within_points() {
        // Five replicas per point, x_err from their scatter (as the table makes it). Resampling
        // replicas must spread the refits like the parametric bootstrap x ~ N(x, x_err) of the
        // same points, less the (n−1)/n = 0.8 variance of a resampled mean: width ratio
        // √0.8 = 0.894. Each 1000-resample percentile width carries ≈ 3 % Monte Carlo error, the
        // ratio ≈ 4.5 %; allow 3 of those.
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(3);
        let pts: Vec<Point> = synthetic(TRUE, (4.0, 4.0), None)
            .into_iter()
            .map(|p| {
                let s = p.x_err * 5f64.sqrt();
                let reps: Vec<f64> =
                    (0..5).map(|_| p.x + s * Distribution::<f64>::sample(&StandardNormal, &mut rng)).collect();
                let m = reps.iter().sum::<f64>() / 5.0;
                let sd = (reps.iter().map(|v| (v - m).powi(2)).sum::<f64>() / 4.0).sqrt();
                Point { x: m, x_err: sd / 5f64.sqrt(), y: 1.0 - m, replicas: reps, ..p }
            })
            .collect();
        let opts = FitOptions { bootstrap: 1000, ..FitOptions::default() };
        let width = |pts: &[Point]| {
            let f = fit_two_channel(pts, &opts).unwrap();
            let b = f.bootstrap.as_ref().map(|b| (b.replica_points, b.parametric_points));
            let ci = f.free_r0.as_ref().unwrap().parameters[1].ci95_bootstrap.unwrap();
            (ci[1] - ci[0], b)
        };
        let (w_rep, kinds) = width(&pts);
        assert_eq!(kinds, Some((10, 0)));
        let single: Vec<Point> = pts.iter().map(|p| Point { replicas: vec![p.x], ..p.clone() }).collect();
        let (w_par, kinds) = width(&single);
        assert_eq!(kinds, Some((0, 10)));
        let ratio = w_rep / w_par;
        assert!((ratio - 0.894).abs() < 3.0 * 0.045, "replica/parametric bootstrap width ratio {ratio}");
    }

    #[test]
    fn fixed_r0_only_skips_the_free_fit() {
        let pts = synthetic([3.0, 0.6, 1.0], (4.0, 4.0), None);
        let f =
            fit_two_channel(&pts, &FitOptions { r0_fixed_only: true, bootstrap: 0, ..FitOptions::default() }).unwrap();
        assert!(f.free_r0.is_none() && f.comparison.is_none());
        assert_eq!(f.r0_one.parameters.len(), 2);
    }

    #[test]
    fn unusable_points_are_refused() {
        let pts = synthetic(TRUE, (4.0, 4.0), None);
        // Three points with r > 0 cannot fit three parameters with a degree of freedom left.
        let e = fit_two_channel(&pts[..4], &no_boot()).unwrap_err().to_string();
        assert_eq!(e, "FreeR0 fit: 3 informative points (r > 0, and r < 1 when r0 = 1), need 4");
        // r0 = 1 learns nothing from r = 1: 0.9 and 1.0 are one informative point.
        let two = [pts[9].clone(), pts[10].clone(), pts[10].clone()];
        let e = fit_two_channel(&two, &FitOptions { r0_fixed_only: true, ..no_boot() }).unwrap_err().to_string();
        assert!(e.starts_with("R0One fit: 1 informative points"), "{e}");
        let mut bad = pts.clone();
        bad[3].x_err = 0.0;
        let e = fit_two_channel(&bad, &no_boot()).unwrap_err().to_string();
        assert_eq!(e, "point `r=0.3`: x_err = 0 must be positive and finite at r > 0");
    }

    #[test]
    fn plots_are_written_as_png_and_svg() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(4);
        let pts = synthetic(TRUE, (4.0, 4.0), Some(&mut rng));
        let f = fit_two_channel(&pts, &no_boot()).unwrap();
        let dir = std::env::temp_dir().join(format!("biofilm-fit-plot-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        for ext in ["png", "svg"] {
            let p = dir.join(format!("fit.{ext}"));
            plot_two_channel(&p, &pts, &f).unwrap();
            let bytes = std::fs::read(&p).unwrap();
            assert!(bytes.len() > 5000, "{ext}: {} bytes", bytes.len());
            if ext == "svg" {
                assert!(String::from_utf8(bytes).unwrap().contains("free r0"));
            } else {
                assert_eq!(&bytes[1..4], b"PNG");
            }
        }
        let e = plot_two_channel(&dir.join("fit.pdf"), &pts, &f).unwrap_err().to_string();
        assert!(e.ends_with("fit.pdf: plot file must end in .png or .svg"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
