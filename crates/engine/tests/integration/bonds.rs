//! Harmonic bonds: the canonical distribution of a bond in a thermostatted bath, and
//! consistent bookkeeping while bonds are added and removed during a run.

use crate::common;

use biofilm_engine::setup::FluidSpec;
use biofilm_engine::thermo::total_momentum;
use biofilm_engine::{BondType, ParticleType, Settings, Simulation};
use proptest::prelude::*;
use rand::{RngExt, SeedableRng};

/// ⟨U⟩ and ⟨l²⟩ of U = K (l − l0)² in 3D at kBT = 1: P(l) ∝ l² exp(−U), by Simpson's rule.
fn canonical_bond_averages(k: f64, l0: f64) -> (f64, f64) {
    let (n, lmax) = (20_000, l0 + 12.0 / (2.0 * k).sqrt());
    let h = lmax / n as f64;
    let (mut z, mut u, mut l2) = (0.0, 0.0, 0.0);
    for i in 0..=n {
        let l = i as f64 * h;
        let wgt = if i == 0 || i == n {
            1.0
        } else if i % 2 == 1 {
            4.0
        } else {
            2.0
        };
        let e = k * (l - l0).powi(2);
        let p = wgt * l * l * (-e).exp();
        z += p;
        u += p * e;
        l2 += p * l * l;
    }
    (u / z, l2 / z)
}

#[test]
fn bond_energy_is_canonical_in_a_dpd_bath() {
    let (k, l0) = (5.0, 0.5);
    // Dimers of ideal beads (no conservative force with anything) in the reference solvent:
    // the solvent only thermostats them, so the bond length samples l² exp(−K (l − l0)²).
    let (mut sys, mut dpd) = FluidSpec::solvent(8.0, 8).build().unwrap();
    sys.types.push(ParticleType { name: "D".into(), mass: 1.0 });
    let mut wider = biofilm_engine::DpdForce::new(3, 1.0, 1.0).unwrap();
    for a in 0..3 {
        for b in 0..3 {
            let (aa, gg) = if a < 2 && b < 2 { (dpd.a(a, b), dpd.gamma(a, b)) } else { (0.0, 4.5) };
            wider.set_pair(a, b, aa, gg).unwrap();
        }
    }
    dpd = wider;
    let bond = sys.bonds.add_type("dimer", BondType::harmonic(k, l0)).unwrap();
    let mut rng = rand::rngs::Xoshiro256PlusPlus::seed_from_u64(8);
    for _ in 0..300 {
        let r: [f64; 3] = std::array::from_fn(|_| rng.random::<f64>() * 8.0);
        let a = sys.add_particle(r, 2).unwrap();
        let b = sys.add_particle([r[0] + l0, r[1], r[2]], 2).unwrap();
        sys.bonds.add(a, b, bond).unwrap();
    }
    sys.thermalize(1.0, 8);
    let mut sim = Simulation::new(sys, dpd, Settings { dt: 0.01, threads: 2, seed: 8, ..Settings::default() }).unwrap();
    sim.run(1000).unwrap();
    let (mut u, mut l2, mut t) = (Vec::new(), Vec::new(), Vec::new());
    let nb = sim.system.bonds.len() as f64;
    for _ in 0..1000 {
        sim.run(19).unwrap();
        sim.advance(true).unwrap();
        let th = sim.thermo();
        u.push(th.energies.bonds[bond as usize] / nb);
        t.push(th.temperature);
        let p = &sim.system.particles;
        let mut s = 0.0;
        for bd in sim.system.bonds.list() {
            let (i, j) = (p.index_of(bd.a), p.index_of(bd.b));
            let d = sim.system.bx.minimum_image(std::array::from_fn(|c| p.pos[i][c] - p.pos[j][c]));
            s += d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
        }
        l2.push(s / nb);
    }
    let (um, ue) = common::block_mean_err(&u, 20);
    let (lm, le) = common::block_mean_err(&l2, 20);
    let (tm, _) = common::block_mean_err(&t, 20);
    let (u_exact, l2_exact) = canonical_bond_averages(k, l0);
    // Allowed: four standard errors plus the O(dt) heating of velocity-Verlet DPD, bounded by
    // the measured kinetic-temperature excess (⟨U⟩ and ⟨l²⟩ scale at most linearly with T).
    let bias = (tm - 1.0).abs();
    eprintln!(
        "<U> = {um:.4} ± {ue:.4} (exact {u_exact:.4}); <l²> = {lm:.4} ± {le:.4} (exact {l2_exact:.4}); T = {tm:.4}"
    );
    assert!((um - u_exact).abs() < 4.0 * ue + bias * u_exact, "<U> = {um} ± {ue}, canonical {u_exact}");
    assert!((lm - l2_exact).abs() < 4.0 * le + bias * l2_exact, "<l²> = {lm} ± {le}, canonical {l2_exact}");
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 12, ..ProptestConfig::default() })]

    /// Random sequences of crosslink additions (between near neighbours) and removals while the
    /// simulation runs: the bond table stays consistent, the pair list never holds a bonded
    /// pair (bonded pairs are excluded), and momentum stays conserved.
    #[test]
    fn bonds_added_and_removed_while_running(seed in 0u64..1000, ops in prop::collection::vec((any::<bool>(), 0u32..700), 5..25)) {
        let (sys, dpd) = FluidSpec::polymer(6.0, seed).build().unwrap();
        let mut sys = sys;
        let xl = sys.bonds.add_type("crosslink", BondType::harmonic(30.0, 0.5)).unwrap();
        let mut sim = Simulation::new(sys, dpd, Settings { dt: 0.01, seed, bonded_pairs_interact: false, ..Settings::default() }).unwrap();
        sim.run(50).unwrap();
        let p0 = total_momentum(&sim.system);
        for (add, pick) in ops {
            let n = sim.system.particles.len() as u32;
            let a = pick % n;
            if add {
                // The nearest particle to `a` that is not bonded to it.
                let sys = &sim.system;
                let p = &sys.particles;
                let ia = p.index_of(a);
                let partner = (0..p.len())
                    .filter(|&j| j != ia && !sys.bonds.contains(a, p.tag[j]))
                    .map(|j| {
                        let d = sys.bx.minimum_image(std::array::from_fn(|c| p.pos[ia][c] - p.pos[j][c]));
                        (d[0] * d[0] + d[1] * d[1] + d[2] * d[2], p.tag[j])
                    })
                    .min_by(|x, y| x.0.total_cmp(&y.0))
                    .map(|(_, t)| t)
                    .unwrap();
                sim.system.bonds.add(a, partner, xl).unwrap();
            } else if !sim.system.bonds.is_empty() {
                let b = sim.system.bonds.list()[pick as usize % sim.system.bonds.len()];
                prop_assert!(sim.system.bonds.remove(b.a, b.b).is_some());
            }
            sim.run(5).unwrap();
            prop_assert!(sim.system.bonds.check_consistency().is_ok());
            let p = &sim.system.particles;
            for (i, j) in sim.neighbour_list().pairs() {
                prop_assert!(!sim.system.bonds.contains(p.tag[i], p.tag[j]), "bonded pair ({}, {}) in the pair list", p.tag[i], p.tag[j]);
            }
        }
        let p1 = total_momentum(&sim.system);
        for c in 0..3 {
            prop_assert!((p1[c] - p0[c]).abs() < 1e-10, "momentum {p0:?} -> {p1:?}");
        }
    }
}
