//! Crosslink lifetimes from a log of creations and breakages: right-censored durations, the
//! Kaplan–Meier survival curve with Greenwood errors, and two mean-lifetime estimators.
//!
//! A crosslink lives from its creation to its breakage (by the kinetics or forced), timed on the
//! clock of the dynamics: from the moment its creation was applied to the bonds to the moment its
//! breakage was. A kinetics that draws a window's events at times inside the window but applies
//! them all at its start can make and break a crosslink in one window; the dynamics never saw
//! it. Such flickers are counted apart and are not lifetimes. One crosslink still alive when the
//! observation ends is right-censored: we know only that it lived at least that long. Dropping
//! such crosslinks, or counting them as broken at the end, biases the mean low; the estimators
//! here use them correctly.
//!
//! Two means are reported:
//! * the exponential maximum-likelihood mean, total observed time / number of breaks, with
//!   standard error mean/√breaks. It is exact for a constant breakage rate (a single harmonic
//!   crosslink at fixed length breaks at a constant rate), and uses the censored time fully;
//! * the restricted mean ∫₀^τ S(t) dt up to the longest observed time τ, with the
//!   Klein–Moeschberger (Greenwood-type) error. It assumes no law, but underestimates the mean
//!   when S(τ) is not small.
//!
//! When the survival is exponential and S(τ) ≈ 0 the two agree. The converse does not hold:
//! with little censoring both are close to the sample mean whatever the law, so whether the
//! survival is exponential shows in the curve itself, or in the median against ln 2 · mean.

use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, HashMap};
use thiserror::Error;

/// What happened to a crosslink in one logged event: the one event kind of the simulator (its
/// kinetics emit it) and of this analysis. Serde spells the variants as named (`Create`,
/// `Break`, `Forced`), as event logs have always written them.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum EventKind {
    /// A crosslink formed.
    Create,
    /// A crosslink broke by the kinetics.
    Break,
    /// A crosslink broke because it was stretched too far.
    Forced,
}

impl EventKind {
    /// The kind as event logs spell it: its serde name.
    pub fn name(self) -> &'static str {
        match self {
            EventKind::Create => "Create",
            EventKind::Break => "Break",
            EventKind::Forced => "Forced",
        }
    }
}

/// One logged creation or breakage of the crosslink between particles `a` and `b` (in either
/// order) of channel `channel`.
#[derive(Clone, Debug, PartialEq)]
pub struct LinkEvent {
    /// Time of the event on the kinetics' clock (the log's order).
    pub time: f64,
    /// Time the event reached the dynamics (at or before `time`): lifetimes are measured on it.
    pub applied: f64,
    /// Creation or breakage.
    pub kind: EventKind,
    /// Crosslink channel name (e.g. `pp`, `pb`).
    pub channel: String,
    /// First particle.
    pub a: u32,
    /// Second particle.
    pub b: u32,
}

/// The observed duration of one crosslink.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Lifetime {
    /// Time from creation to breakage, or to the end of the observation if censored.
    pub duration: f64,
    /// True if the crosslink broke (the duration is its lifetime); false if it was still alive
    /// at the end (right-censored: the lifetime is at least the duration).
    pub broke: bool,
}

/// The lifetimes of one channel's crosslinks.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct ChannelLifetimes {
    /// Every crosslink created during the observation, in order of creation.
    pub lifetimes: Vec<Lifetime>,
    /// How many of the breaks were forced (overstretched).
    pub forced: usize,
    /// Breaks of crosslinks whose creation is not in the log (created before it began); they
    /// are left out of the lifetimes.
    pub unmatched_breaks: usize,
    /// Crosslinks created and broken before the dynamics saw them (both applied at the same
    /// time): left out of the lifetimes.
    pub flickers: usize,
}

/// An inconsistent event log.
#[derive(Debug, Error, PartialEq)]
pub enum LifetimeError {
    /// A crosslink was created while the same pair was already crosslinked.
    #[error("event {index}: pair ({a}, {b}) of channel {channel} is created while already crosslinked")]
    DoubleCreate {
        /// Index of the event in the log.
        index: usize,
        /// Channel.
        channel: String,
        /// First particle.
        a: u32,
        /// Second particle.
        b: u32,
    },
    /// An event is later than the end of the observation or earlier than the one before.
    #[error("event {index} at time {time} is out of order (previous {previous}, end {end})")]
    OutOfOrder {
        /// Index of the event in the log.
        index: usize,
        /// Its time.
        time: f64,
        /// Time of the previous event.
        previous: f64,
        /// End of the observation.
        end: f64,
    },
}

/// Splits a time-ordered event log into per-channel crosslink lifetimes on the dynamics' clock
/// (flickers counted apart); crosslinks alive at `end` are censored there.
pub fn lifetimes_by_channel(
    events: &[LinkEvent],
    end: f64,
) -> Result<BTreeMap<String, ChannelLifetimes>, LifetimeError> {
    let mut out: BTreeMap<String, ChannelLifetimes> = BTreeMap::new();
    // Pair → (channel, index of its lifetime in `out[channel].lifetimes`, creation time).
    let mut alive: HashMap<(String, u32, u32), (usize, f64)> = HashMap::new();
    let mut previous = f64::NEG_INFINITY;
    for (index, e) in events.iter().enumerate() {
        if e.time < previous || e.time > end {
            return Err(LifetimeError::OutOfOrder { index, time: e.time, previous, end });
        }
        previous = e.time;
        let key = (e.channel.clone(), e.a.min(e.b), e.a.max(e.b));
        let set = out.entry(e.channel.clone()).or_default();
        match e.kind {
            EventKind::Create => {
                if alive.contains_key(&key) {
                    return Err(LifetimeError::DoubleCreate { index, channel: e.channel.clone(), a: e.a, b: e.b });
                }
                alive.insert(key, (set.lifetimes.len(), e.applied));
                set.lifetimes.push(Lifetime { duration: 0.0, broke: false });
            }
            EventKind::Break | EventKind::Forced => match alive.remove(&key) {
                Some((k, t0)) => {
                    set.lifetimes[k] = Lifetime { duration: e.applied - t0, broke: true };
                    set.forced += usize::from(e.kind == EventKind::Forced);
                    set.flickers += usize::from(e.applied == t0);
                }
                None => set.unmatched_breaks += 1,
            },
        }
    }
    for ((channel, _, _), (k, t0)) in alive {
        out.get_mut(&channel).expect("created above").lifetimes[k].duration = end - t0;
    }
    // Drop the flickers: on the dynamics' clock a broken crosslink has lived zero time exactly
    // when it was made and broken in one window (windows start apart).
    for set in out.values_mut() {
        set.lifetimes.retain(|l| !(l.broke && l.duration == 0.0));
    }
    Ok(out)
}

/// One step of a Kaplan–Meier curve.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct SurvivalPoint {
    /// Time.
    pub t: f64,
    /// Survival probability S(t) just after `t`.
    pub survival: f64,
    /// Greenwood standard error of S(t) (0 where S reached 0, where Greenwood is undefined).
    pub stderr: f64,
    /// Crosslinks at risk just before `t` (lifetime or censoring time ≥ t).
    pub at_risk: usize,
    /// Breaks at `t`.
    pub breaks: usize,
}

/// The Kaplan–Meier estimate of the survival function: a first point (0, 1) and then one point
/// per distinct break time. Censored durations leave the risk set without a step.
pub fn kaplan_meier(lifetimes: &[Lifetime]) -> Vec<SurvivalPoint> {
    let mut sorted: Vec<Lifetime> = lifetimes.to_vec();
    // At equal times, breaks come before censorings (the usual convention: censored at t means
    // at risk at t).
    sorted.sort_by(|x, y| x.duration.total_cmp(&y.duration).then(y.broke.cmp(&x.broke)));
    let mut curve = vec![SurvivalPoint { t: 0.0, survival: 1.0, stderr: 0.0, at_risk: sorted.len(), breaks: 0 }];
    let (mut s, mut greenwood) = (1.0, 0.0);
    let mut i = 0;
    while i < sorted.len() {
        let t = sorted[i].duration;
        let at_risk = sorted.len() - i;
        let mut j = i;
        let mut d = 0;
        while j < sorted.len() && sorted[j].duration == t {
            d += usize::from(sorted[j].broke);
            j += 1;
        }
        if d > 0 {
            s *= 1.0 - d as f64 / at_risk as f64;
            if d < at_risk {
                greenwood += d as f64 / (at_risk as f64 * (at_risk - d) as f64);
            }
            let stderr = if s > 0.0 { s * greenwood.sqrt() } else { 0.0 };
            curve.push(SurvivalPoint { t, survival: s, stderr, at_risk, breaks: d });
        }
        i = j;
    }
    curve
}

/// A value with its standard error.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Estimate {
    /// Value.
    pub value: f64,
    /// Standard error.
    pub stderr: f64,
}

/// Summary statistics of one channel's lifetimes.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LifetimeSummary {
    /// Crosslinks created during the observation.
    pub crosslinks: usize,
    /// Of those, how many broke.
    pub breaks: usize,
    /// Of those, how many were still alive at the end (censored).
    pub censored: usize,
    /// Sum of all observed durations, censored ones included.
    pub total_time: f64,
    /// Exponential MLE of the mean lifetime: total_time / breaks ± mean/√breaks (NaN without
    /// breaks).
    pub mean_exponential: Estimate,
    /// Restricted mean ∫₀^τ S(t) dt with its Klein–Moeschberger standard error.
    pub restricted_mean: Estimate,
    /// τ of the restricted mean: the longest observed duration.
    pub restricted_to: f64,
    /// S(τ): the survival left at τ; the restricted mean is a good estimate of the mean only
    /// when this is small.
    pub survival_at_restriction: f64,
    /// Median lifetime: the first time S(t) ≤ 1/2 (None if the curve stays above 1/2).
    pub median: Option<f64>,
}

/// The summary statistics of `lifetimes` (see the module docs for the estimators).
pub fn summarize(lifetimes: &[Lifetime]) -> LifetimeSummary {
    let curve = kaplan_meier(lifetimes);
    let breaks = lifetimes.iter().filter(|l| l.broke).count();
    let total_time: f64 = lifetimes.iter().map(|l| l.duration).sum();
    let mean = total_time / breaks as f64;
    let tau = lifetimes.iter().map(|l| l.duration).fold(0.0, f64::max);
    // Area under the step function from each step to τ, accumulated from the right.
    let mut tail = vec![0.0; curve.len()];
    for k in (0..curve.len()).rev() {
        let next = curve.get(k + 1).map_or(tau, |p| p.t);
        tail[k] = curve[k].survival * (next - curve[k].t) + tail.get(k + 1).copied().unwrap_or(0.0);
    }
    let var: f64 = curve
        .iter()
        .zip(&tail)
        .skip(1)
        .filter(|(p, _)| p.breaks < p.at_risk)
        .map(|(p, a)| a * a * p.breaks as f64 / (p.at_risk as f64 * (p.at_risk - p.breaks) as f64))
        .sum();
    LifetimeSummary {
        crosslinks: lifetimes.len(),
        breaks,
        censored: lifetimes.len() - breaks,
        total_time,
        mean_exponential: Estimate { value: mean, stderr: mean / (breaks as f64).sqrt() },
        restricted_mean: Estimate { value: tail[0], stderr: var.sqrt() },
        restricted_to: tau,
        survival_at_restriction: curve.last().map_or(1.0, |p| p.survival),
        median: curve.iter().find(|p| p.survival <= 0.5).map(|p| p.t),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn event_kinds_are_named_as_serde_spells_them() {
        for k in [EventKind::Create, EventKind::Break, EventKind::Forced] {
            assert_eq!(serde_json::to_value(k).unwrap(), k.name());
            assert_eq!(serde_json::from_value::<EventKind>(k.name().into()).unwrap(), k);
        }
    }
    use rand::{RngExt, SeedableRng};
    use rand_distr::{Distribution, Exp};

    /// Crosslinks created at uniform times in [0, end] with exponential lifetimes of `rate`,
    /// as a time-ordered event log (one pair of tags per crosslink).
    fn exponential_log(n: usize, rate: f64, end: f64, seed: u64) -> Vec<LinkEvent> {
        let mut rng = rand::rngs::Xoshiro256PlusPlus::seed_from_u64(seed);
        let exp = Exp::new(rate).unwrap();
        let mut events = Vec::new();
        for i in 0..n as u32 {
            let t0 = rng.random::<f64>() * end;
            let t1 = t0 + exp.sample(&mut rng);
            let ev = |time, kind| LinkEvent { time, applied: time, kind, channel: "pp".into(), a: 2 * i, b: 2 * i + 1 };
            events.push(ev(t0, EventKind::Create));
            if t1 <= end {
                events.push(ev(t1, EventKind::Break));
            }
        }
        events.sort_by(|x, y| x.time.total_cmp(&y.time));
        events
    }

    #[test]
    fn exponential_rate_is_recovered_with_censoring() {
        let (rate, end) = (0.5, 20.0);
        let log = exponential_log(4000, rate, end, 11);
        let sets = lifetimes_by_channel(&log, end).unwrap();
        let set = &sets["pp"];
        let s = summarize(&set.lifetimes);
        // About 1/(rate·end) = 10 % of the crosslinks are censored.
        assert!(s.censored > 250 && s.censored < 550, "censored {}", s.censored);
        assert_eq!(s.crosslinks, 4000);
        let mean = s.mean_exponential;
        // The MLE's relative error is 1/√breaks ≈ 1.7 %; allow 4σ.
        assert!((mean.value - 1.0 / rate).abs() < 4.0 * mean.stderr, "{mean:?}");
        assert!((mean.stderr / mean.value - 1.0 / (s.breaks as f64).sqrt()).abs() < 1e-12);
        // Survival at t = 2 against exp(−1), within 4 Greenwood errors.
        let curve = kaplan_meier(&set.lifetimes);
        let at2 = curve.iter().rev().find(|p| p.t <= 2.0).unwrap();
        assert!((at2.survival - (-1.0f64).exp()).abs() < 4.0 * at2.stderr, "{at2:?}");
        // τ is about ten mean lifetimes, so S(τ) is tiny and the restricted mean estimates the mean too.
        assert!(s.survival_at_restriction < 0.01);
        let rm = s.restricted_mean;
        assert!((rm.value - 1.0 / rate).abs() < 4.0 * rm.stderr, "{rm:?}");
        // Median of Exp(rate) is ln 2 / rate; its KM estimate has an error of about
        // 1/(2 f(m) √n) with f(m) = rate/2: 1/(rate √n) ≈ 0.034 here (more with censoring).
        let median = s.median.unwrap();
        assert!((median - 2f64.ln() / rate).abs() < 4.0 * 0.04, "median {median}");
    }

    #[test]
    fn ignoring_censoring_would_fail_the_same_test() {
        // The check above can fail: the naive mean of the broken crosslinks alone is biased low
        // by far more than the error when a fifth of the crosslinks are censored.
        let (rate, end) = (0.5, 10.0);
        let sets = lifetimes_by_channel(&exponential_log(4000, rate, end, 12), end).unwrap();
        let l = &sets["pp"].lifetimes;
        let broke: Vec<f64> = l.iter().filter(|x| x.broke).map(|x| x.duration).collect();
        let naive = broke.iter().sum::<f64>() / broke.len() as f64;
        let s = summarize(l);
        assert!((naive - 1.0 / rate).abs() > 6.0 * s.mean_exponential.stderr, "naive {naive}");
        assert!((s.mean_exponential.value - 1.0 / rate).abs() < 4.0 * s.mean_exponential.stderr);
    }

    #[test]
    fn survival_curve_without_censoring_is_the_empirical_one() {
        let mut rng = rand::rngs::Xoshiro256PlusPlus::seed_from_u64(3);
        let n = 200;
        let l: Vec<Lifetime> = (0..n).map(|_| Lifetime { duration: rng.random::<f64>(), broke: true }).collect();
        let curve = kaplan_meier(&l);
        assert_eq!(curve.len(), n + 1);
        for (k, p) in curve.iter().enumerate() {
            let f = 1.0 - k as f64 / n as f64;
            assert!((p.survival - f).abs() < 1e-12);
            // Without censoring Greenwood's formula is the binomial error √(S(1−S)/n).
            assert!((p.stderr - (f * (1.0 - f) / n as f64).sqrt()).abs() < 1e-12, "{k}: {p:?}");
            assert_eq!(p.at_risk, if k == 0 { n } else { n - k + 1 });
        }
        let s = summarize(&l);
        // The area under the empirical survival function is the sample mean.
        let mean = l.iter().map(|x| x.duration).sum::<f64>() / n as f64;
        assert!((s.restricted_mean.value - mean).abs() < 1e-12);
        assert!((s.mean_exponential.value - mean).abs() < 1e-12);
        assert_eq!(s.survival_at_restriction, 0.0);
        // And its error is the sample standard deviation over √n (with the 1/n variance).
        let var = l.iter().map(|x| (x.duration - mean).powi(2)).sum::<f64>() / n as f64;
        assert!((s.restricted_mean.stderr - (var / n as f64).sqrt()).abs() < 1e-9, "{:?}", s.restricted_mean);
    }

    #[test]
    fn survival_curve_is_monotone_and_bounded_with_censoring_and_ties() {
        let mut rng = rand::rngs::Xoshiro256PlusPlus::seed_from_u64(4);
        let l: Vec<Lifetime> = (0..500)
            .map(|_| Lifetime {
                duration: (rng.random::<f64>() * 20.0).round() / 4.0,
                broke: rng.random::<f64>() < 0.7,
            })
            .collect();
        let curve = kaplan_meier(&l);
        assert_eq!(curve[0], SurvivalPoint { t: 0.0, survival: 1.0, stderr: 0.0, at_risk: 500, breaks: 0 });
        // Durations of 0 occur (ties at t = 0 give a step at 0), so only the steps after the
        // first point have strictly increasing times.
        assert!(curve[1].t == 0.0 && curve[1].survival < 1.0);
        for (k, w) in curve.windows(2).enumerate() {
            assert!((w[1].t > w[0].t || k == 0) && w[1].survival <= w[0].survival && w[1].at_risk <= w[0].at_risk);
            assert!((0.0..=1.0).contains(&w[1].survival) && w[1].stderr >= 0.0 && w[1].breaks > 0);
        }
        assert_eq!(curve.iter().map(|p| p.breaks).sum::<usize>(), l.iter().filter(|x| x.broke).count());
    }

    /// A window's events happen on the kinetics' clock inside it but reach the dynamics at its
    /// start: lifetimes run from application to application, and a crosslink made and broken
    /// inside one window is a flicker, not a lifetime of zero.
    #[test]
    fn lifetimes_run_on_the_dynamics_clock_and_flickers_are_apart() {
        let ev = |time, applied, kind| LinkEvent { time, applied, kind, channel: "pp".into(), a: 1, b: 2 };
        let log = vec![
            ev(1.2, 1.0, EventKind::Create),
            ev(1.7, 1.0, EventKind::Break),
            ev(2.3, 2.0, EventKind::Create),
            ev(4.1, 4.0, EventKind::Break),
            ev(4.5, 4.0, EventKind::Create),
        ];
        let pp = &lifetimes_by_channel(&log, 10.0).unwrap()["pp"];
        assert_eq!(pp.flickers, 1);
        assert_eq!(
            pp.lifetimes,
            vec![Lifetime { duration: 2.0, broke: true }, Lifetime { duration: 6.0, broke: false }]
        );
    }

    #[test]
    fn pairs_are_matched_in_either_order_per_channel_and_reused() {
        let ev =
            |time, kind, channel: &str, a, b| LinkEvent { time, applied: time, kind, channel: channel.into(), a, b };
        let log = vec![
            ev(1.0, EventKind::Create, "pp", 3, 7),
            ev(1.5, EventKind::Create, "pb", 3, 9),
            ev(2.0, EventKind::Break, "pp", 7, 3),
            ev(2.5, EventKind::Create, "pp", 7, 3),
            ev(3.0, EventKind::Forced, "pb", 9, 3),
            ev(3.5, EventKind::Break, "pb", 1, 2),
        ];
        let sets = lifetimes_by_channel(&log, 10.0).unwrap();
        let pp = &sets["pp"];
        assert_eq!(
            pp.lifetimes,
            vec![Lifetime { duration: 1.0, broke: true }, Lifetime { duration: 7.5, broke: false }]
        );
        assert_eq!((pp.forced, pp.unmatched_breaks), (0, 0));
        let pb = &sets["pb"];
        assert_eq!(pb.lifetimes, vec![Lifetime { duration: 1.5, broke: true }]);
        assert_eq!((pb.forced, pb.unmatched_breaks), (1, 1));
        let twice = vec![ev(1.0, EventKind::Create, "pp", 3, 7), ev(2.0, EventKind::Create, "pp", 7, 3)];
        assert!(matches!(lifetimes_by_channel(&twice, 10.0), Err(LifetimeError::DoubleCreate { index: 1, .. })));
        assert!(matches!(lifetimes_by_channel(&log, 3.2), Err(LifetimeError::OutOfOrder { index: 5, .. })));
    }
}
