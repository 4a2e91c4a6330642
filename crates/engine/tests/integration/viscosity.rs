//! Shear viscosity of the reference DPD fluid (ρ = 3, A = 25, γ = 4.5, kBT = 1, dt = 0.01) three
//! ways, which must agree within their errors: steady Lees–Edwards shear (η = ⟨σ_xz⟩/γ̇),
//! oscillatory shear (η = G″/ω, with G′ ≈ 0), and Green–Kubo in equilibrium
//! (η = V/kBT ∫ ⟨σ_ab(0) σ_ab(t)⟩ dt over the three off-diagonal components).

use crate::common;

use biofilm_analysis::rheology::{MultiTau, cycle_moduli, integral, moduli_from_relaxation};
use biofilm_engine::simulation::Shear;
use biofilm_engine::{Settings, Simulation};

const L: f64 = 8.0;

/// Shear stress σ_xz = −P_xz (flow x, gradient z) of the last measured step.
fn shear_stress(sim: &Simulation) -> f64 {
    -sim.thermo().pressure_tensor().0[4]
}

/// η from steady shear at `rate`: mean σ_xz/γ̇ and its standard error from 10 blocks.
fn steady(rate: f64, steps: usize, seed: u64) -> (f64, f64) {
    let mut sim = common::sheared_solvent(L, rate, 2, seed);
    sim.run(300).unwrap();
    let mut s = Vec::new();
    for _ in 0..steps / 5 {
        sim.run(5).unwrap();
        s.push(shear_stress(&sim) / rate);
    }
    common::block_mean_err(&s, 10)
}

fn oscillatory(amplitude: f64, omega: f64, cycles: usize, seed: u64) -> biofilm_analysis::rheology::CycleModuli {
    let (sys, dpd) = biofilm_engine::setup::FluidSpec::solvent(L, seed).build().unwrap();
    let shear = Shear::Oscillatory { amplitude, omega, start: 0.0 };
    let mut sim =
        Simulation::new(sys, dpd, Settings { dt: 0.01, threads: 2, seed, shear, ..Settings::default() }).unwrap();
    let n = (cycles as f64 * std::f64::consts::TAU / omega / 0.01).ceil() as usize;
    let mut s = Vec::with_capacity(n);
    s.push(shear_stress(&sim));
    for _ in 1..n {
        sim.run(1).unwrap();
        s.push(shear_stress(&sim));
    }
    cycle_moduli(&s, 0.0, 0.01, amplitude, omega, 1).unwrap()
}

/// Green–Kubo: η per block of `steps` (each with its own correlator), every step sampled.
fn green_kubo(blocks: usize, steps: usize, seed: u64, t_max: f64) -> (Vec<f64>, Vec<(f64, f64)>) {
    let mut sim = common::solvent(L, 0.01, 2, seed);
    sim.run(300).unwrap();
    let volume = sim.system.bx.volume();
    let mut etas = Vec::new();
    let mut g_sum: Vec<(f64, f64)> = Vec::new();
    for _ in 0..blocks {
        let mut c = MultiTau::new(16, 2, 10, 3);
        for _ in 0..steps {
            sim.run(1).unwrap();
            let p = sim.thermo().pressure_tensor().0;
            c.add(&[p[3], p[4], p[5]]);
        }
        let g: Vec<(f64, f64)> = c.result().into_iter().map(|(lag, v)| (lag * 0.01, v * volume)).collect();
        etas.push(integral(&g, t_max));
        if g_sum.is_empty() {
            g_sum = g.iter().map(|&(t, _)| (t, 0.0)).collect();
        }
        for (a, b) in g_sum.iter_mut().zip(&g) {
            a.1 += b.1 / blocks as f64;
        }
    }
    (etas, g_sum)
}

/// The three viscosities agree within four combined standard errors, and with published
/// values for this fluid.
///
/// Errors. Steady: 10 blocks of 10 000 steps (100 τ0 ≫ the stress correlation time ≈ 0.15 τ0);
/// the expected error of ⟨σ⟩ is √(2 kBT η /(V T)) = 0.006 per 100 τ0 at V = 512, i.e. 1.5 % of η
/// at γ̇ = 0.5. Oscillatory: per-cycle projections (period 12.6 τ0 ≫ 0.15 τ0, so cycles are
/// independent), 12 cycles after 1 discarded. Green–Kubo: 12 independent blocks of 80 τ0, each
/// with its own correlator, G(t) integrated to 1 τ0 (G has decayed to ≲ 1 % of its t = 0⁺ value
/// by 0.8 τ0; the noise of the integral grows as √t_max, so the cut is kept short). The δ-spike
/// of the random stress at t = 0 (its samples are uncorrelated from step to step) enters with
/// the trapezoidal weight dt/2 and yields the dissipative viscosity; every part of the stress
/// (kinetic with peculiar velocities, conservative, dissipative, random) is in σ.
///
/// Published values. MODEL.md quotes 0.85–0.95 for this fluid: the Groot–Warren kinetic theory
/// (J. Chem. Phys. 107, 4423 (1997)) gives, without the conservative force, the kinetic part
/// η_K = ρ m D/2 with D = 45 kBT/(2π γ ρ rc³), i.e. 45 kBT/(4π γ rc³) = 0.796, plus the
/// dissipative part η_D = 2π γ ρ² rc⁵/1575 = 0.162, together 0.957; simulations of the full
/// fluid sit somewhat lower (periodic Poiseuille flow: Backer, Lowe, Hoefsloot and Iedema,
/// J. Chem. Phys. 122, 154503 (2005)). We could not retrieve the papers' tables in this
/// session, so the test checks the quoted band 0.85–0.95, widened by four standard errors of
/// our own measurement, and that we lie below the kinetic-theory value. Measured here (seeded):
/// steady 0.842 ± 0.017 (γ̇ = 0.5) and 0.860 ± 0.006 (γ̇ = 1), G″/ω = 0.839 ± 0.013 (ω = 0.5,
/// γ0 = 1), Green–Kubo 0.859 ± 0.037; G′(0.5) = 0.046 ± 0.008 oscillatory, 0.024 from G(t).
#[test]
fn viscosity_from_steady_oscillatory_and_green_kubo_agree() {
    let started = std::time::Instant::now();
    let mut results: Vec<(String, f64, f64)> = Vec::new();
    for (rate, seed) in [(0.5, 4), (1.0, 5)] {
        let (e, err) = steady(rate, 10_000, seed);
        results.push((format!("steady γ̇ = {rate}"), e, err));
    }
    let omega = 0.5;
    let osc = oscillatory(1.0, omega, 13, 7);
    results.push((format!("G″/ω at ω = {omega}"), osc.loss / omega, osc.loss_err / omega));
    let (etas, g) = green_kubo(12, 8000, 8, 1.0);
    let (e, err) = common::block_mean_err(&etas, etas.len());
    results.push(("Green–Kubo".into(), e, err));
    for (name, e, err) in &results {
        eprintln!("η {name}: {e:.4} ± {err:.4}");
    }
    eprintln!("G′(ω = {omega}) oscillatory: {:.4} ± {:.4}", osc.storage, osc.storage_err);
    let (g_storage, g_loss) = moduli_from_relaxation(&g, omega, 1.0);
    eprintln!("G′, G″/ω (ω = {omega}) from G(t): {g_storage:.4}, {:.4}", g_loss / omega);
    eprintln!("took {:?}", started.elapsed());
    for (a, b) in [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)] {
        let ((na, ea, sa), (nb, eb, sb)) = (&results[a], &results[b]);
        let tol = 4.0 * (sa * sa + sb * sb).sqrt();
        assert!((ea - eb).abs() < tol, "{na}: {ea} ± {sa} vs {nb}: {eb} ± {sb}");
    }
    // G′ is small: a fluid whose stress relaxes in ≈ 0.15 τ0 has G′/G″ ≈ ωτ ≈ 0.07 here.
    assert!(osc.storage.abs() < 0.2 * osc.loss, "G′ = {} is not small against G″ = {}", osc.storage, osc.loss);
    // Published band and kinetic theory (see above).
    let (gamma, rho) = (4.5, 3.0);
    let kinetic_theory =
        45.0 / (4.0 * std::f64::consts::PI * gamma) + 2.0 * std::f64::consts::PI * gamma * rho * rho / 1575.0;
    assert!((kinetic_theory - 0.957).abs() < 1e-3);
    let (_, e, err) = &results[0];
    assert!(*e > 0.85 - 4.0 * err && *e < 0.95 + 4.0 * err, "η = {e} ± {err} outside the published band");
    assert!(*e < kinetic_theory, "η = {e} above the kinetic-theory value {kinetic_theory}");
}
