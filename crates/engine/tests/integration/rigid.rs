//! Rigid bodies: the free asymmetric top conserves angular momentum exactly and energy to
//! O(dt²); a body in a conservative fluid conserves the total energy to O(dt²); in a DPD bath
//! the bodies' translational and rotational temperatures equal the bath's.

use crate::common;

use biofilm_engine::setup::{FluidSpec, spherocylinder_shell};
use biofilm_engine::{DpdForce, ParticleType, PeriodicBox, Settings, Simulation, System};

/// A lone asymmetric top (a flattened sphero-cylinder shell) spinning about a non-principal
/// axis, with no forces at all. Returns (max relative |ΔL|, max relative |ΔE|) over `steps`.
fn free_top(dt: f64, steps: u64) -> (f64, f64) {
    let bx = PeriodicBox::cubic(20.0, 2.0).unwrap();
    let mut sys = System::new(bx, vec![ParticleType { name: "B".into(), mass: 1.0 }]).unwrap();
    let tags: Vec<u32> = spherocylinder_shell(1.0, 2.0, 120)
        .into_iter()
        .map(|p| sys.add_particle([10.0 + p[0], 10.0 + 0.6 * p[1], 10.0 + p[2]], 0).unwrap())
        .collect();
    sys.add_body(tags).unwrap();
    let inertia = sys.bodies[0].inertia;
    assert!((inertia[0] - inertia[1]).abs() > 0.1 * inertia[0], "the top must be asymmetric: {inertia:?}");
    sys.bodies[0].set_omega([0.4, 0.9, 0.7]);
    let dpd = DpdForce::new(1, 1.0, 1.0).unwrap();
    let mut sim = Simulation::new(sys, dpd, Settings { dt, ..Settings::default() }).unwrap();
    let l0 = sim.system.bodies[0].angular_momentum();
    let e0 = sim.system.bodies[0].rotational_energy();
    let norm = (l0[0] * l0[0] + l0[1] * l0[1] + l0[2] * l0[2]).sqrt();
    let (mut dl, mut de) = (0.0f64, 0.0f64);
    for _ in 0..steps {
        sim.advance(false).unwrap();
        let b = &sim.system.bodies[0];
        let l = b.angular_momentum();
        let d = ((l[0] - l0[0]).powi(2) + (l[1] - l0[1]).powi(2) + (l[2] - l0[2]).powi(2)).sqrt();
        dl = dl.max(d / norm);
        de = de.max((b.rotational_energy() - e0).abs() / e0);
    }
    (dl, de)
}

#[test]
fn free_asymmetric_top_conserves_angular_momentum_and_energy() {
    let (dl, de) = free_top(0.01, 10_000);
    // Every NO_SQUISH sub-step is an exact rotation that conserves the space-frame angular
    // momentum, so only round-off remains.
    assert!(dl < 1e-11, "angular momentum drifted by {dl:e}");
    // Energy: bounded O(dt²) error of the splitting; halving dt must divide it by about 4.
    let (_, de_half) = free_top(0.005, 20_000);
    assert!(de < 1e-5, "energy error {de:e}");
    let ratio = de / de_half;
    eprintln!("free top: |ΔL|/L = {dl:e}; |ΔE|/E = {de:e} (dt 0.01), {de_half:e} (dt 0.005)");
    assert!(
        (3.0..5.5).contains(&ratio),
        "energy error {de:e} at dt = 0.01, {de_half:e} at 0.005: ratio {ratio}, expected ≈ 4"
    );
}

/// A sphero-cylinder in a conservative DPD fluid (γ = 0), run for `steps`. Returns, relative to
/// the kinetic energy, (the RMS deviation of the total energy from its mean over blocks of 1 τ0,
/// the change of a straight-line fit over the run). The first measures the bounded O(dt²) error
/// of velocity Verlet; the second the slow drift, which for DPD's soft force (whose derivative
/// jumps at rc) wanders like a random walk whose size depends on the trajectory.
fn nve_with_body(dt: f64, steps: u64) -> (f64, f64) {
    let mut spec = FluidSpec::solvent(7.0, 3);
    spec.gamma = 0.0;
    let (mut sys, dpd) = spec.build().unwrap();
    common::add_shells(&mut sys, &[[3.5, 3.5, 3.5]], 1.0, 1.5, 80, 1).unwrap();
    sys.thermalize(1.0, 3);
    let mut sim = Simulation::new(sys, dpd, Settings { dt, ..Settings::default() }).unwrap();
    let energy = |sim: &Simulation| {
        let t = sim.thermo();
        t.kinetic_energy + t.rotational_energy + t.potential_energy()
    };
    // Let the random initial overlaps relax before measuring conservation.
    sim.run((2.0 / dt) as u64).unwrap();
    let ke = sim.thermo().kinetic_energy;
    let (mut t, mut e) = (Vec::new(), Vec::new());
    for _ in 0..steps / 10 {
        sim.run(10).unwrap();
        t.push(sim.time());
        e.push(energy(&sim));
    }
    let n = t.len() as f64;
    let (tm, em) = (t.iter().sum::<f64>() / n, e.iter().sum::<f64>() / n);
    let slope = t.iter().zip(&e).map(|(a, b)| (a - tm) * (b - em)).sum::<f64>()
        / t.iter().map(|a| (a - tm).powi(2)).sum::<f64>();
    let block = (1.0 / (10.0 * dt)).round() as usize;
    let mut sq = 0.0;
    for chunk in e.chunks_exact(block) {
        let m = chunk.iter().sum::<f64>() / block as f64;
        sq += chunk.iter().map(|x| (x - m).powi(2)).sum::<f64>();
    }
    let rms = (sq / (e.len() / block * block) as f64).sqrt();
    (rms / ke, slope * (t[t.len() - 1] - t[0]) / ke)
}

#[test]
fn body_in_conservative_fluid_conserves_energy() {
    let (rms, drift) = nve_with_body(0.01, 10_000);
    let (rms_half, drift_half) = nve_with_body(0.005, 20_000);
    eprintln!(
        "body in conservative fluid: energy RMS/KE {rms:e} (dt 0.01), {rms_half:e} (dt 0.005); drift/KE {drift:e}, {drift_half:e}"
    );
    // The bounded error must be small and shrink as dt².
    assert!(rms < 1e-3, "energy fluctuation {rms:e} of the kinetic energy");
    let ratio = rms / rms_half;
    assert!(
        (2.5..6.0).contains(&ratio),
        "energy fluctuation {rms:e} at dt = 0.01, {rms_half:e} at 0.005: ratio {ratio}, expected ≈ 4"
    );
    // No systematic drift: a missing torque or an inconsistent force shows up as per cents.
    assert!(drift.abs() < 5e-3 && drift_half.abs() < 5e-3, "drift {drift:e}, {drift_half:e} of the kinetic energy");
}

#[test]
fn bodies_thermalise_in_a_dpd_bath() {
    let l = 9.0;
    let (mut sys, dpd) = FluidSpec::solvent(l, 21).build().unwrap();
    let mut centres = Vec::new();
    for a in 0..3 {
        for b in 0..3 {
            for c in 0..3 {
                centres.push([(a as f64 + 0.5) * l / 3.0, (b as f64 + 0.5) * l / 3.0, (c as f64 + 0.5) * l / 3.0]);
            }
        }
    }
    common::add_shells(&mut sys, &centres, 0.7, 0.6, 30, 1).unwrap();
    // Start the bodies cold so that reaching kBT is the thermostat's doing.
    for b in &mut sys.bodies {
        b.vel = [0.0; 3];
        b.set_omega([0.0; 3]);
    }
    let mut sim =
        Simulation::new(sys, dpd, Settings { dt: 0.01, threads: 2, seed: 21, ..Settings::default() }).unwrap();
    sim.run(1000).unwrap();
    let (mut t_trans, mut t_rot, mut t_solvent) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..1000 {
        sim.run(20).unwrap();
        let sys = &sim.system;
        let nb = sys.bodies.len() as f64;
        t_trans.push(sys.bodies.iter().map(|b| 2.0 * b.translational_energy() / 3.0).sum::<f64>() / nb);
        t_rot.push(sys.bodies.iter().map(|b| 2.0 * b.rotational_energy() / 3.0).sum::<f64>() / nb);
        let p = &sys.particles;
        let free: Vec<usize> = (0..p.len()).filter(|&i| p.body[i] == biofilm_engine::NO_BODY).collect();
        t_solvent.push(
            free.iter().map(|&i| p.vel[i].iter().map(|v| v * v).sum::<f64>()).sum::<f64>() / (3.0 * free.len() as f64),
        );
    }
    let (tt, et) = common::block_mean_err(&t_trans, 20);
    let (tr, er) = common::block_mean_err(&t_rot, 20);
    let (ts, _) = common::block_mean_err(&t_solvent, 20);
    // The total momentum is conserved (zero), which takes 3 of the system's degrees of freedom:
    // at fixed total momentum a body of mass M out of a total M_tot has ⟨M V²⟩ = 3 kBT (1 − M/M_tot)
    // (here 1 − 30/2997 ≈ 0.990). Rotation is not constrained (periodic boxes do not conserve
    // angular momentum). Velocity-Verlet DPD heats the light, fast solvent by O(dt); the heavy
    // bodies relax far more slowly, so their discretisation bias is smaller than the solvent's.
    // Allowed: four standard errors plus the solvent's own bias.
    let sys = &sim.system;
    let m_tot: f64 = (0..sys.particles.len()).map(|i| sys.mass_of(i)).sum();
    let expected_trans = 1.0 - sys.bodies[0].mass / m_tot;
    let bias = (ts - 1.0).abs();
    eprintln!(
        "T_trans = {tt:.4} ± {et:.4} (expected {expected_trans:.4}), T_rot = {tr:.4} ± {er:.4}, solvent T = {ts:.4}"
    );
    assert!(
        (tt - expected_trans).abs() < 4.0 * et + bias,
        "translational T {tt} ± {et}, expected {expected_trans} (solvent {ts})"
    );
    assert!((tr - 1.0).abs() < 4.0 * er + bias, "rotational T {tr} ± {er} (solvent {ts})");
}
