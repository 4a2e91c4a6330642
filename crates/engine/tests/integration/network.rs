//! A permanently crosslinked polymer network has a storage modulus at low frequency of the size
//! rubber elasticity predicts, G ≈ ν kBT with ν the number density of elastically active
//! strands; with reversible crosslinks (finite lifetime τ_x) the plateau gives way to flow at
//! frequencies below 1/τ_x.

use biofilm_analysis::rheology::{CycleModuli, cycle_moduli};
use biofilm_engine::setup::FluidSpec;
use biofilm_engine::simulation::Shear;
use biofilm_engine::{BondType, Settings, Simulation, System};

const CHAIN: u32 = 16;
const LINKS: usize = 300;

struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Whether `a` and `b` (tags) may be crosslinked: different chains, both free, closer than 0.8.
fn can_link(sys: &System, used: &[bool], a: u32, b: u32) -> bool {
    if used[a as usize] || used[b as usize] || a / CHAIN == b / CHAIN {
        return false;
    }
    let p = &sys.particles;
    let (ia, ib) = (p.index_of(a), p.index_of(b));
    let d = sys.bx.minimum_image(std::array::from_fn(|k| p.pos[ia][k] - p.pos[ib][k]));
    d.iter().map(|x| x * x).sum::<f64>() < 0.64
}

/// A melt of 96 chains of 16 beads (ρ = 3, box 8, no solvent), with `LINKS` crosslinks
/// (K = 30, l0 = 0.5, bond type 1) between beads of different chains closer than 0.8, each
/// bead holding at most one, when `crosslinked`. Returns the system, its pair force, which
/// tags are crosslinked, and ν, the density of backbone strands between consecutive
/// crosslinked beads of a chain (dangling ends carry no stress).
fn network(crosslinked: bool) -> (System, biofilm_engine::DpdForce, Vec<bool>, f64) {
    let spec = FluidSpec { polymer_fraction: 1.0, chain_length: CHAIN as usize, ..FluidSpec::solvent(8.0, 31) };
    let (mut sys, dpd) = spec.build().unwrap();
    let crosslink = sys.bonds.add_type("crosslink", BondType::harmonic(30.0, 0.5)).unwrap();
    let n = sys.particles.len() as u32;
    let mut used = vec![false; n as usize];
    let mut links = 0;
    'outer: for a in 0..n {
        for b in a + 1..n {
            if !crosslinked || links == LINKS {
                break 'outer;
            }
            if can_link(&sys, &used, a, b) {
                sys.bonds.add(a, b, crosslink).unwrap();
                used[a as usize] = true;
                used[b as usize] = true;
                links += 1;
            }
        }
    }
    let strands: usize =
        (0..n / CHAIN).map(|c| (0..CHAIN).filter(|&k| used[(c * CHAIN + k) as usize]).count().saturating_sub(1)).sum();
    (sys, dpd, used, strands as f64 / (8.0f64).powi(3))
}

/// G′, G″ at `omega` (γ0 = 0.3, `cycles` cycles, the first discarded). With `lifetime`, every
/// 0.1 τ0 each crosslink breaks with probability 0.1/τ_x and a new one forms between a random
/// free bead and a free partner within reach, so the number of crosslinks stays constant and
/// each one lives τ_x on average; new crosslinks are born in the deformed state, which is how
/// the network relaxes its stress.
/// Returns the moduli of the total stress, those of the crosslink bonds' part, and ν.
fn measure(crosslinked: bool, omega: f64, cycles: f64, lifetime: Option<f64>) -> (CycleModuli, CycleModuli, f64) {
    let (sys, dpd, mut used, nu) = network(crosslinked);
    let amplitude = 0.3;
    let shear = Shear::Oscillatory { amplitude, omega, start: 0.0 };
    let mut sim =
        Simulation::new(sys, dpd, Settings { dt: 0.01, threads: 2, seed: 31, shear, ..Settings::default() }).unwrap();
    let every = 10;
    let samples = (cycles * std::f64::consts::TAU / omega / (every as f64 * 0.01)).ceil() as usize;
    let mut rng = Rng(0x9e3779b97f4a7c15);
    let (mut s, mut s_xl) = (Vec::with_capacity(samples), Vec::with_capacity(samples));
    for _ in 0..samples {
        sim.run(every).unwrap();
        let th = sim.thermo();
        s.push(-th.pressure_tensor().0[4]);
        s_xl.push(-th.p_bonds[1].0[4]);
        if let Some(tau) = lifetime {
            let sys = &mut sim.system;
            let n = sys.particles.len() as u32;
            let old: Vec<_> = sys.bonds.list().iter().filter(|b| b.kind == 1).copied().collect();
            for b in old {
                if rng.next() < 0.1 / tau {
                    sys.bonds.remove(b.a, b.b).unwrap();
                    used[b.a as usize] = false;
                    used[b.b as usize] = false;
                    // Re-form: random free beads until one has a free partner within reach.
                    'form: loop {
                        let a = (rng.next() * n as f64) as u32;
                        for c in 0..n {
                            if c != a && can_link(sys, &used, a, c) {
                                sys.bonds.add(a, c, 1).unwrap();
                                used[a as usize] = true;
                                used[c as usize] = true;
                                break 'form;
                            }
                        }
                    }
                }
            }
        }
    }
    let dts = every as f64 * 0.01;
    let moduli = |x: &[f64]| cycle_moduli(x, dts, dts, amplitude, omega, 1).unwrap();
    (moduli(&s), moduli(&s_xl), nu)
}

/// Permanent network: at ω = 0.2 and 0.1 G′ is the same within errors (a plateau) and of the
/// size of rubber elasticity: affine G = ν kBT, phantom (ν − μ) kBT ≈ ν/2 for tetrafunctional
/// junctions; the test asks for the order of magnitude, ν/4 < G′ < 2ν. The strands between
/// junctions (≈ 2.5 beads) relax fast; the uncrosslinked melt of the same chains is itself
/// viscoelastic at these frequencies (Rouse: τ_1 ≈ ζ N² b²/(3π² kBT) ≈ 13 τ0 with ζ ≈ 3, so
/// G′(0.2) ≈ (chains/V) kBT Σ_p (ωτ_p)²/(1 + (ωτ_p)²) ≈ 0.19 · 1.3 ≈ 0.25), so the control
/// only asks that the melt's G′ stay below half the network's. Errors from the per-cycle spread
/// (5 and 3 kept cycles, about ±0.07); G′ must exceed its error five times over.
///
/// Reversible network, crosslink lifetime τ_x = 1 τ0 (ω τ_x = 0.2): the crosslinks' own stress
/// part (channel-resolved) is a Maxwell element of relaxation time ≈ τ_x, with
/// G′/G = (ωτ)²/(1 + (ωτ)²) ≈ 0.04, so the crosslink part's G′ must fall below a quarter of
/// the permanent network's, and the total must flow (G″ > G′).
#[test]
fn permanent_network_has_a_rubber_plateau_and_reversible_one_flows() {
    let (high, high_xl, nu) = measure(true, 0.2, 6.0, None);
    let (low, low_xl, _) = measure(true, 0.1, 4.0, None);
    let (melt, melt_xl, _) = measure(false, 0.2, 6.0, None);
    let (reversible, reversible_xl, _) = measure(true, 0.2, 6.0, Some(1.0));
    for (name, m, x) in [
        ("ω = 0.2", &high, &high_xl),
        ("ω = 0.1", &low, &low_xl),
        ("melt", &melt, &melt_xl),
        ("reversible", &reversible, &reversible_xl),
    ] {
        eprintln!(
            "{name}: G′ = {:.4} ± {:.4}, G″ = {:.4} ± {:.4}; crosslink part G′ = {:.4} ± {:.4}, G″ = {:.4} ± {:.4} (ν kBT = {nu:.4})",
            m.storage, m.storage_err, m.loss, m.loss_err, x.storage, x.storage_err, x.loss, x.loss_err
        );
    }
    for m in [&high, &low] {
        assert!(m.storage > 5.0 * m.storage_err, "G′ = {} ± {} is not significant", m.storage, m.storage_err);
        assert!(m.storage > 0.25 * nu && m.storage < 2.0 * nu, "G′ = {} against ν kBT = {nu}", m.storage);
    }
    let tol = 4.0 * (high.storage_err.powi(2) + low.storage_err.powi(2)).sqrt();
    assert!((high.storage - low.storage).abs() < tol, "no plateau: G′ {} vs {}", high.storage, low.storage);
    assert!(melt.storage < 0.5 * high.storage, "the uncrosslinked melt has G′ = {}", melt.storage);
    assert!(
        reversible_xl.storage < 0.25 * high_xl.storage,
        "reversible crosslinks' G′ = {} vs permanent {}",
        reversible_xl.storage,
        high_xl.storage
    );
    assert!(reversible.loss > reversible.storage, "the reversible network does not flow: {reversible:?}");
}
