//! Crosslink kinetics: the Gillespie-inspired update of `MODEL.md`, in the paper's scheme and
//! as an exact stochastic simulation (SSA).
//!
//! Every τ_G the propensities are evaluated from the geometry at that moment and frozen over
//! the window (energies in kBT, lengths in rc, times in τ0):
//!
//! ```text
//! creation of a free eligible pair:       λc = exp(−E_a)
//! breakage of a crosslink of length l:     λb = exp(−(E_a − U_bs(l))),  U_bs = K (l − l_CL)² − E_e
//! ```
//!
//! so that a pair held at distance l is bonded with probability 1 / (1 + exp(U_bs(l))).
//! Crosslinks longer than R_max break first. Then
//! - `paper`: a fixed number of events, each chosen with probability λ_k / Σλ;
//! - `ssa`: events at rates ν·λ_k drawn one after another (Gillespie's direct method) until the
//!   window's time is used up.
//!
//! In both, a linker that becomes busy or free changes which pairs may form next: the
//! propensities are updated after every event. The window's random numbers come from a
//! generator seeded by (seed, window index), so a resumed run draws the same ones.

use crate::config::{Crosslinks, Scheme};
use crate::rng_streams;
use biofilm_engine::BondType;
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;

/// Marks a linker without a crosslink.
pub const FREE: u32 = u32::MAX;

/// The two kinds of crosslink.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Channel {
    /// Between polymer beads of different chains.
    PolymerPolymer,
    /// Between a polymer bead and a sticky bacterial bead.
    PolymerBacterium,
}

impl Channel {
    /// Short name used in tables and logs.
    pub fn name(self) -> &'static str {
        match self {
            Channel::PolymerPolymer => "pp",
            Channel::PolymerBacterium => "pb",
        }
    }
}

/// A pair of free-or-busy linkers that may form a crosslink (eligible by type and distance).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Candidate {
    /// First tag.
    pub a: u32,
    /// Second tag.
    pub b: u32,
    /// Channel the crosslink would belong to.
    pub channel: Channel,
    /// Distance at the start of the window.
    pub length: f64,
}

/// An existing crosslink with its length at the start of the window.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Link {
    /// First tag.
    pub a: u32,
    /// Second tag.
    pub b: u32,
    /// Channel.
    pub channel: Channel,
    /// Length at the start of the window.
    pub length: f64,
}

/// What happened to a crosslink (`Forced`: a crosslink longer than R_max broke): the one event
/// kind, shared with the lifetime analysis.
pub use biofilm_analysis::lifetimes::EventKind;

/// One creation or breakage, for the event log.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Event {
    /// Time since the start of the window (τ0; 0 for forced breaks and in the paper scheme).
    pub offset: f64,
    /// Creation or breakage.
    pub kind: EventKind,
    /// First tag.
    pub a: u32,
    /// Second tag.
    pub b: u32,
    /// Channel.
    pub channel: Channel,
    /// Length of the pair when the window started.
    pub length: f64,
}

/// The rate law.
#[derive(Clone, Debug, PartialEq)]
pub struct Rates {
    bond: BondType,
    e_pp: f64,
    e_pb: f64,
    e_a: f64,
}

impl Rates {
    /// The rates of a crosslink configuration.
    pub fn new(c: &Crosslinks) -> Self {
        Self { bond: c.bond_type(), e_pp: c.e_pp, e_pb: c.e_pb, e_a: c.e_a }
    }

    /// Shifted bond energy U_bs(l) = U(l) − E_e of the channel, with U the energy of the bond
    /// the dynamics feels: K (l − l_CL)², plus the wall of a confined bond.
    pub fn u_bs(&self, channel: Channel, l: f64) -> f64 {
        let e = match channel {
            Channel::PolymerPolymer => self.e_pp,
            Channel::PolymerBacterium => self.e_pb,
        };
        self.bond.energy(l) - e
    }

    /// Creation propensity exp(−E_a).
    pub fn creation(&self) -> f64 {
        (-self.e_a).exp()
    }

    /// Breakage propensity exp(−(E_a − U_bs(l))).
    pub fn breakage(&self, channel: Channel, l: f64) -> f64 {
        (-(self.e_a - self.u_bs(channel, l))).exp()
    }
}

/// The kinetic Monte Carlo of the crosslinks. It holds no crosslinks of its own: each window
/// is given the existing ones ([`Link`]s, read from the engine's bonds, the one record of who
/// is bound to whom) and returns the events to apply to them.
#[derive(Clone, Debug)]
pub struct Crosslinker {
    rates: Rates,
    scheme: Scheme,
    tau_g: f64,
    nu: f64,
    events_per_window: usize,
    r_break: f64,
    seed: u64,
    /// Scratch: the partner of each tag during a window ([`FREE`] outside windows).
    partner: Vec<u32>,
}

/// Active creation candidates with O(1) insertion, removal and uniform choice.
struct ActiveSet {
    items: Vec<usize>,
    slot: Vec<usize>,
}

impl ActiveSet {
    fn new(n: usize) -> Self {
        Self { items: Vec::new(), slot: vec![usize::MAX; n] }
    }
    fn insert(&mut self, c: usize) {
        if self.slot[c] == usize::MAX {
            self.slot[c] = self.items.len();
            self.items.push(c);
        }
    }
    fn remove(&mut self, c: usize) {
        let s = self.slot[c];
        if s != usize::MAX {
            self.items.swap_remove(s);
            if s < self.items.len() {
                self.slot[self.items[s]] = s;
            }
            self.slot[c] = usize::MAX;
        }
    }
}

impl Crosslinker {
    /// Kinetics for `n_particles` tags with the crosslink settings `c`, seeded by `seed`.
    pub fn new(c: &Crosslinks, n_particles: usize, seed: u64) -> Self {
        Self {
            rates: Rates::new(c),
            scheme: c.scheme,
            tau_g: c.tau_g,
            nu: c.attempt_frequency,
            events_per_window: c.events_per_window,
            r_break: c.r_break,
            seed,
            partner: vec![FREE; n_particles],
        }
    }

    fn is_free(&self, t: u32) -> bool {
        self.partner[t as usize] == FREE
    }

    /// Runs window number `window`: forced breakage, then the scheme's events. `candidates` are
    /// the eligible pairs by type and distance (busy or not), `links` the existing crosslinks
    /// (at most one per linker), each with its length now. Returns the events in the order they
    /// happened, for the caller to apply to the bonds.
    pub fn window(&mut self, window: u64, candidates: &[Candidate], links: &[Link]) -> Vec<Event> {
        for l in links {
            debug_assert!(self.is_free(l.a) && self.is_free(l.b), "linker of {l:?} holds two crosslinks");
            self.partner[l.a as usize] = l.b;
            self.partner[l.b as usize] = l.a;
        }
        let events = self.run_window(window, candidates, links);
        for t in links.iter().flat_map(|l| [l.a, l.b]).chain(candidates.iter().flat_map(|c| [c.a, c.b])) {
            self.partner[t as usize] = FREE;
        }
        events
    }

    fn run_window(&mut self, window: u64, candidates: &[Candidate], links: &[Link]) -> Vec<Event> {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(rng_streams::kinetics_window(self.seed, window));
        let mut events = Vec::new();
        // Existing crosslinks: forced breakage first, the rest with frozen breakage propensities.
        let mut alive: Vec<(Link, f64)> = Vec::with_capacity(links.len());
        for &l in links {
            if l.length > self.r_break {
                self.partner[l.a as usize] = FREE;
                self.partner[l.b as usize] = FREE;
                events.push(Event {
                    offset: 0.0,
                    kind: EventKind::Forced,
                    a: l.a,
                    b: l.b,
                    channel: l.channel,
                    length: l.length,
                });
            } else {
                alive.push((l, self.rates.breakage(l.channel, l.length)));
            }
        }
        // Creation candidates, indexed by linker.
        let mut by_linker: HashMap<u32, Vec<usize>> = HashMap::new();
        let mut active = ActiveSet::new(candidates.len());
        for (k, c) in candidates.iter().enumerate() {
            by_linker.entry(c.a).or_default().push(k);
            by_linker.entry(c.b).or_default().push(k);
            if self.is_free(c.a) && self.is_free(c.b) {
                active.insert(k);
            }
        }
        let lc = self.rates.creation();
        let mut t = 0.0;
        let mut done = 0usize;
        loop {
            let b_total: f64 = alive.iter().map(|(_, p)| p).sum();
            let total = lc * active.items.len() as f64 + b_total;
            if total <= 0.0 {
                break;
            }
            match self.scheme {
                Scheme::Paper => {
                    if done == self.events_per_window {
                        break;
                    }
                }
                Scheme::Ssa => {
                    let u: f64 = rng.random();
                    t += -(1.0 - u).ln() / (self.nu * total);
                    if t > self.tau_g {
                        break;
                    }
                }
            }
            done += 1;
            let pick = rng.random::<f64>() * total;
            let creation_total = lc * active.items.len() as f64;
            let offset = if self.scheme == Scheme::Ssa { t } else { 0.0 };
            if pick < creation_total {
                let k = active.items[((pick / lc) as usize).min(active.items.len() - 1)];
                let c = candidates[k];
                self.partner[c.a as usize] = c.b;
                self.partner[c.b as usize] = c.a;
                for x in [c.a, c.b] {
                    for &other in &by_linker[&x] {
                        active.remove(other);
                    }
                }
                alive.push((
                    Link { a: c.a, b: c.b, channel: c.channel, length: c.length },
                    self.rates.breakage(c.channel, c.length),
                ));
                events.push(Event {
                    offset,
                    kind: EventKind::Create,
                    a: c.a,
                    b: c.b,
                    channel: c.channel,
                    length: c.length,
                });
            } else {
                let mut rest = pick - creation_total;
                let mut chosen = alive.len() - 1;
                for (n, (_, p)) in alive.iter().enumerate() {
                    if rest < *p {
                        chosen = n;
                        break;
                    }
                    rest -= p;
                }
                let (l, _) = alive.swap_remove(chosen);
                self.partner[l.a as usize] = FREE;
                self.partner[l.b as usize] = FREE;
                for x in [l.a, l.b] {
                    if let Some(list) = by_linker.get(&x) {
                        for &k in list {
                            let c = candidates[k];
                            if self.is_free(c.a) && self.is_free(c.b) {
                                active.insert(k);
                            }
                        }
                    }
                }
                events.push(Event {
                    offset,
                    kind: EventKind::Break,
                    a: l.a,
                    b: l.b,
                    channel: l.channel,
                    length: l.length,
                });
            }
        }
        events
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Crosslinks;
    use biofilm_analysis::stats::block_mean_err;

    fn settings(scheme: Scheme) -> Crosslinks {
        Crosslinks { scheme, ..Crosslinks::default() }
    }

    /// The crosslinks held, as the engine's bonds would hold them: each window's events applied
    /// in order, checking that a creation joins two free linkers and a breakage a held pair.
    struct Held(Vec<u32>);

    impl Held {
        fn apply(&mut self, events: &[Event]) {
            for e in events {
                let (a, b) = (e.a as usize, e.b as usize);
                match e.kind {
                    EventKind::Create => {
                        assert!(self.0[a] == FREE && self.0[b] == FREE, "{e:?} joins a busy linker");
                        (self.0[a], self.0[b]) = (e.b, e.a);
                    }
                    EventKind::Break | EventKind::Forced => {
                        assert!(self.0[a] == e.b && self.0[b] == e.a, "{e:?} breaks a pair not held");
                        (self.0[a], self.0[b]) = (FREE, FREE);
                    }
                }
            }
        }

        /// The held pairs as links of `channel` and length `l`, by increasing first tag.
        fn links(&self, channel: Channel, l: f64) -> Vec<Link> {
            (0..self.0.len() as u32)
                .filter(|&t| self.0[t as usize] != FREE && self.0[t as usize] > t)
                .map(|t| Link { a: t, b: self.0[t as usize], channel, length: l })
                .collect()
        }
    }

    /// Runs `windows` windows over `m` isolated pairs (tags 2k, 2k+1) held at length `l` in
    /// `channel`, returning the bonded fraction sampled at each window's end.
    fn occupancy(c: &Crosslinks, m: usize, l: f64, channel: Channel, windows: u64, seed: u64) -> Vec<f64> {
        let mut x = Crosslinker::new(c, 2 * m, seed);
        let mut held = Held(vec![FREE; 2 * m]);
        let cands: Vec<Candidate> =
            (0..m as u32).map(|k| Candidate { a: 2 * k, b: 2 * k + 1, channel, length: l }).collect();
        let mut out = Vec::with_capacity(windows as usize);
        for w in 0..windows {
            held.apply(&x.window(w, &cands, &held.links(channel, l)));
            out.push(held.0.iter().step_by(2).filter(|&&p| p != FREE).count() as f64 / m as f64);
        }
        out
    }

    /// SSA: a pair held at distance l is bonded with probability 1/(1 + exp(U_bs(l))), for
    /// both channels, bound and unbound lengths, within four standard errors.
    #[test]
    fn ssa_obeys_detailed_balance() {
        let mut c = settings(Scheme::Ssa);
        c.e_pb = 2.5;
        for (l, channel) in [
            (0.5, Channel::PolymerPolymer),
            (0.85, Channel::PolymerPolymer),
            (0.3, Channel::PolymerBacterium),
            (0.95, Channel::PolymerBacterium),
        ] {
            let rates = Rates::new(&c);
            let expected = 1.0 / (1.0 + rates.u_bs(channel, l).exp());
            let (m, e) = block_mean_err(&occupancy(&c, 200, l, channel, 20_000, 7)[2000..], 20);
            eprintln!("ssa {channel:?} l = {l}: bonded {m:.4} ± {e:.4}, Boltzmann {expected:.4}");
            assert!((m - expected).abs() < 4.0 * e, "l = {l} {channel:?}: {m} ± {e}, expected {expected}");
        }
    }

    /// The paper scheme (one event per window) samples the jump chain of the birth–death
    /// process, not the time average: for m equal pairs the number bonded n has
    /// π(n) ∝ C(m, n) (λc/λb)ⁿ D(n), D(n) = (m − n) λc + n λb. Measured against that, and the
    /// deviation from the Boltzmann value is reported.
    #[test]
    fn paper_scheme_samples_its_jump_chain() {
        let c = settings(Scheme::Paper);
        let (m, l, channel) = (40usize, 0.75, Channel::PolymerPolymer);
        let rates = Rates::new(&c);
        let (lc, lb) = (rates.creation(), rates.breakage(channel, l));
        // log π(n) up to a constant.
        let logp: Vec<f64> = (0..=m)
            .map(|n| {
                let binom: f64 = (1..=m).map(|k| (k as f64).ln()).sum::<f64>()
                    - (1..=n).map(|k| (k as f64).ln()).sum::<f64>()
                    - (1..=m - n).map(|k| (k as f64).ln()).sum::<f64>();
                binom + n as f64 * (lc / lb).ln() + ((m - n) as f64 * lc + n as f64 * lb).ln()
            })
            .collect();
        let mx = logp.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        let z: f64 = logp.iter().map(|x| (x - mx).exp()).sum();
        let predicted = logp.iter().enumerate().map(|(n, x)| n as f64 * (x - mx).exp()).sum::<f64>() / z / m as f64;
        let boltzmann = 1.0 / (1.0 + rates.u_bs(channel, l).exp());
        let (got, err) = block_mean_err(&occupancy(&c, m, l, channel, 400_000, 3)[10_000..], 20);
        eprintln!("paper scheme: bonded {got:.4} ± {err:.4}; jump chain {predicted:.4}; Boltzmann {boltzmann:.4}");
        assert!((got - predicted).abs() < 4.0 * err, "{got} ± {err}, jump chain predicts {predicted}");
        // The scheme is measurably off the Boltzmann value here.
        assert!((predicted - boltzmann).abs() > 10.0 * err, "jump chain {predicted} vs Boltzmann {boltzmann}");
    }

    #[test]
    fn forced_breakage_and_one_crosslink_per_linker() {
        let c = settings(Scheme::Ssa);
        let mut x = Crosslinker::new(&c, 6, 1);
        let mut held = Held(vec![FREE; 6]);
        (held.0[0], held.0[1]) = (1, 0);
        // 0 and 2 compete for 1 … all pairs among six linkers, both channels.
        let mut cands = Vec::new();
        for a in 0..6u32 {
            for b in a + 1..6 {
                cands.push(Candidate { a, b, channel: Channel::PolymerPolymer, length: 0.5 });
            }
        }
        let events = x.window(0, &cands, &held.links(Channel::PolymerPolymer, 1.2));
        assert_eq!(events[0].kind, EventKind::Forced);
        held.apply(&events);
        let mut created = 0;
        for w in 1..200 {
            // `apply` checks that no linker is given a second crosslink.
            let events = x.window(w, &cands, &held.links(Channel::PolymerPolymer, 0.5));
            created += events.iter().filter(|e| e.kind == EventKind::Create).count();
            held.apply(&events);
        }
        assert!(created > 0, "no crosslink formed in 199 windows: the check above saw nothing");
    }
}
