//! The Shardlow integrator ([`Integrator::Shardlow`]): the thermostat as an exact pairwise
//! Ornstein–Uhlenbeck sweep before each velocity-Verlet step of the conservative forces.
//!
//! - With free chains and rigid shells (whose pairs keep the force form): momentum conserved to
//!   round-off, the same trajectory on one and two threads, and a type shared by free beads and
//!   shell beads refused by name.
//! - The reference DPD fluid (ρ = 3, A = 25, γ = 4.5): at dt = 0.04 ⟨T⟩ within 1 % of kBT
//!   (velocity Verlet at the same step is about 3 % off and must fail it) and P within 1 % of
//!   the dt = 0.005 value; at dt = 0.02 T, P, g(r) and the self-diffusion coefficient D within
//!   their errors of the dt = 0.005 run; and the shear viscosity from the stress tensor (the
//!   sweep's impulses carry the thermostat's stress) at dt = 0.02.

use crate::common;

use biofilm_engine::setup::FluidSpec;
use biofilm_engine::thermo::total_momentum;
use biofilm_engine::{DpdForce, EngineError, Integrator, ParticleType, Settings, Simulation, System};
use std::sync::OnceLock;

/// A polymer solution with two rigid shells of their own type `B`: every interaction at once.
fn mixed(l: f64, seed: u64) -> (System, DpdForce) {
    let (mut sys, two) = FluidSpec::polymer(l, seed).build().unwrap();
    sys.types.push(ParticleType { name: "B".into(), mass: 1.0 });
    common::add_shells(&mut sys, &[[0.25 * l, 0.25 * l, 0.3 * l], [0.7 * l, 0.6 * l, 0.75 * l]], 1.0, 1.0, 60, 2)
        .unwrap();
    sys.thermalize(1.0, seed);
    let mut dpd = DpdForce::new(3, two.cutoff(), two.kt()).unwrap();
    for ti in 0..3 {
        for tj in ti..3 {
            let (a, g) = if ti < 2 && tj < 2 { (two.a(ti, tj), two.gamma(ti, tj)) } else { (25.0, 4.5) };
            dpd.set_pair(ti, tj, a, g).unwrap();
        }
    }
    (sys, dpd)
}

fn shardlow(dt: f64, threads: usize, seed: u64) -> Settings {
    Settings {
        dt,
        threads,
        seed,
        integrator: Integrator::Shardlow,
        bonded_pairs_interact: false,
        ..Settings::default()
    }
}

#[test]
fn conserves_momentum_and_gives_the_same_trajectory_on_any_thread_count() {
    let run = |threads: usize| {
        let (sys, dpd) = mixed(8.0, 3);
        let mut sim = Simulation::new(sys, dpd, shardlow(0.02, threads, 3)).unwrap();
        let p0 = total_momentum(&sim.system);
        let n = sim.system.particles.len() as f64;
        for _ in 0..4 {
            sim.run(100).unwrap();
            let p = total_momentum(&sim.system);
            for k in 0..3 {
                // Round-off: about 1e-16 per particle and update, accumulating as a random walk.
                let bound = 1e-16 * (n * 400.0 * 20.0).sqrt() * 100.0;
                assert!((p[k] - p0[k]).abs() < bound, "momentum drifted from {p0:?} to {p:?} (bound {bound:e})");
            }
        }
        sim
    };
    let (a, b) = (run(1), run(2));
    assert!(a.neighbour_list().rebuilds() > 10, "the run must cross many rebuilds and re-sorts");
    assert_eq!(common::snapshot(&a), common::snapshot(&b), "trajectories differ between 1 and 2 threads");
    assert_eq!(a.thermo().pressure().to_bits(), b.thermo().pressure().to_bits());
    // The sweep acted: the run differs from velocity Verlet's.
    let (sys, dpd) = mixed(8.0, 3);
    let mut vv =
        Simulation::new(sys, dpd, Settings { integrator: Integrator::VelocityVerlet, ..shardlow(0.02, 2, 3) }).unwrap();
    vv.run(400).unwrap();
    assert_ne!(common::snapshot(&vv), common::snapshot(&a));
}

#[test]
fn a_type_shared_by_free_and_rigid_beads_is_refused() {
    let (mut sys, dpd) = FluidSpec::polymer(8.0, 1).build().unwrap();
    // Shell beads of type P, which the chains use too.
    common::add_shells(&mut sys, &[[4.0, 4.0, 4.0]], 1.0, 1.0, 60, 1).unwrap();
    match Simulation::new(sys, dpd, shardlow(0.01, 1, 1)).err().expect("must be refused") {
        EngineError::InvalidParameter { field, allowed, .. } => {
            assert_eq!(field, "integrator");
            assert!(allowed.contains("type P holds both"), "{allowed}");
        }
        e => panic!("unexpected error {e}"),
    }
}

/// What one run of the reference fluid (box 10, N = 3000) gives over `time` τ0 after 20 τ0 of
/// equilibration, sampled every 0.2 τ0 (a whole number of steps for every dt used here):
/// ⟨T⟩ and ⟨P⟩ with errors from 20 blocks, g(r) every τ0 in bins of 0.05 rc to 2 rc with
/// errors from 10 blocks, and D from the mean-square displacement's slope between 2 and 6 τ0
/// over 10 consecutive origins (D = Δ⟨r²⟩/(6 Δt), error from the origins' spread).
struct Fluid {
    t: (f64, f64),
    p: (f64, f64),
    g: Vec<(f64, f64)>,
    d: (f64, f64),
}

const SAMPLE: f64 = 0.2;
const BIN: f64 = 0.05;
const BINS: usize = 40;

fn fluid(integrator: Integrator, dt: f64, time: f64, seed: u64) -> Fluid {
    let mut start = common::solvent(10.0, 0.01, 2, seed);
    start.run(200).unwrap();
    let settings = Settings { dt, integrator, ..start.settings().clone() };
    let (sys, dpd, step) = start.into_parts();
    let mut sim = Simulation::new_at(sys, dpd, settings, step).unwrap();
    sim.run((18.0 / dt).round() as u64).unwrap();
    let every = (SAMPLE / dt).round() as u64;
    assert!((every as f64 * dt - SAMPLE).abs() < 1e-9, "dt = {dt} does not divide the sampling interval");
    let samples = (time / SAMPLE).round() as usize;
    let (mut t, mut p) = (Vec::new(), Vec::new());
    let mut g_blocks: Vec<Vec<f64>> = Vec::new();
    let mut g = vec![0.0; BINS];
    let mut frames = 0;
    // Unwrapped positions for the MSD: position plus image times the box.
    let l = sim.system.bx.lengths();
    let unwrapped = |sim: &Simulation| -> Vec<[f64; 3]> {
        let p = &sim.system.particles;
        let mut out = vec![[0.0; 3]; p.len()];
        for i in 0..p.len() {
            out[p.tag[i] as usize] = std::array::from_fn(|k| p.pos[i][k] + p.image[i][k] as f64 * l[k]);
        }
        out
    };
    let origins = 10;
    let window = samples / origins;
    let mut slopes = Vec::new();
    let mut origin = unwrapped(&sim);
    let mut at2 = 0.0;
    for s in 0..samples {
        sim.run(every).unwrap();
        let th = sim.thermo();
        t.push(th.temperature);
        p.push(th.pressure());
        // g(r) every τ0.
        if s % 5 == 4 {
            let pos = &sim.system.particles.pos;
            let n = pos.len();
            for i in 0..n {
                for j in 0..i {
                    let d = sim.system.bx.minimum_image([
                        pos[i][0] - pos[j][0],
                        pos[i][1] - pos[j][1],
                        pos[i][2] - pos[j][2],
                    ]);
                    let r = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
                    let b = (r / BIN) as usize;
                    if b < BINS {
                        g[b] += 2.0;
                    }
                }
            }
            frames += 1;
            if frames == 10 {
                let n = n as f64;
                let rho = n / sim.system.bx.volume();
                let norm: Vec<f64> = (0..BINS)
                    .map(|b| {
                        let (r0, r1) = (b as f64 * BIN, (b + 1) as f64 * BIN);
                        g[b] / (frames as f64 * n * rho * 4.0 / 3.0 * std::f64::consts::PI * (r1.powi(3) - r0.powi(3)))
                    })
                    .collect();
                g_blocks.push(norm);
                g = vec![0.0; BINS];
                frames = 0;
            }
        }
        // MSD slope per origin window: r² at 2 τ0 and at 6 τ0 after the origin.
        let k = s % window;
        let (at_2, at_6) = ((2.0 / SAMPLE) as usize - 1, (6.0 / SAMPLE) as usize - 1);
        let msd = |now: &[[f64; 3]], from: &[[f64; 3]]| {
            now.iter().zip(from).map(|(a, b)| (0..3).map(|q| (a[q] - b[q]).powi(2)).sum::<f64>()).sum::<f64>()
                / now.len() as f64
        };
        if k == at_2 {
            at2 = msd(&unwrapped(&sim), &origin);
        } else if k == at_6 {
            slopes.push((msd(&unwrapped(&sim), &origin) - at2) / (6.0 * 4.0));
        }
        if k == window - 1 {
            origin = unwrapped(&sim);
        }
    }
    let mean_err = |x: &[f64]| {
        let n = x.len() as f64;
        let m = x.iter().sum::<f64>() / n;
        let v = x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (n - 1.0);
        (m, (v / n).sqrt())
    };
    let g = (0..BINS).map(|b| mean_err(&g_blocks.iter().map(|blk| blk[b]).collect::<Vec<_>>())).collect();
    Fluid { t: common::block_mean_err(&t, 20), p: common::block_mean_err(&p, 20), g, d: mean_err(&slopes) }
}

/// The small-step reference both fluid checks compare with (`shardlow` at dt = 0.005, 100 τ0,
/// seed 21), run once for the test binary: it is the longest run of the two.
fn fine_fluid() -> &'static Fluid {
    static FINE: OnceLock<Fluid> = OnceLock::new();
    FINE.get_or_init(|| fluid(Integrator::Shardlow, 0.005, 100.0, 21))
}

#[test]
fn the_fluid_keeps_its_temperature_to_dt_0_04_and_its_structure_and_diffusion_to_dt_0_02() {
    let fine = fine_fluid();
    let mid = fluid(Integrator::Shardlow, 0.02, 100.0, 24);
    let coarse = fluid(Integrator::Shardlow, 0.04, 300.0, 22);
    let vv = fluid(Integrator::VelocityVerlet, 0.04, 100.0, 23);
    for (name, f) in [("dt 0.005", fine), ("dt 0.02", &mid), ("dt 0.04", &coarse), ("velocity Verlet dt 0.04", &vv)] {
        eprintln!("{name}: T {:?}, P {:?}, D {:?}", f.t, f.p, f.d);
    }
    // The bar at dt = 0.04: T within 1 % of kBT, P within 1 % of its dt → 0 value.
    // (Velocity Verlet at the same step is about 3 % hot and must miss it.) The excess left,
    // about 0.9 %, is the conservative step's, and it grows as dt².
    assert!((coarse.t.0 - 1.0).abs() < 0.01, "T at dt = 0.04: {:?}", coarse.t);
    assert!((vv.t.0 - 1.0).abs() > 0.01, "velocity Verlet at dt = 0.04 was expected to miss: {:?}", vv.t);
    assert!((coarse.p.0 / fine.p.0 - 1.0).abs() < 0.01, "P: {:?} against {:?}", coarse.p, fine.p);
    // At dt = 0.02 everything within its errors (4σ) of dt = 0.005: T, P, D, and g(r) bin by
    // bin from 0.3 rc (bin 6; below, both are nearly empty), with a χ² total within the 0.1 %
    // quantile.
    // (At dt = 0.04 the core of g(r), 0.3–0.45 rc, is about 5 % high, 5σ: the structure sees the
    // same excess temperature as the velocities.)
    let z = |a: (f64, f64), b: (f64, f64)| (a.0 - b.0) / (a.1 * a.1 + b.1 * b.1).sqrt();
    for (name, a, b) in [("T", mid.t, fine.t), ("P", mid.p, fine.p), ("D", mid.d, fine.d)] {
        assert!(z(a, b).abs() < 4.0, "{name} at dt = 0.02: {a:?} against {b:?} (z = {:.1})", z(a, b));
    }
    let mut chi2 = 0.0;
    let mut bins = 0;
    for b in 6..BINS {
        let zb = z(mid.g[b], fine.g[b]);
        assert!(zb.abs() < 4.0, "g(r) bin {b}: {:?} against {:?} (z = {zb:.1})", mid.g[b], fine.g[b]);
        chi2 += zb * zb;
        bins += 1;
    }
    eprintln!("g(r) at dt = 0.02: χ² = {chi2:.1} over {bins} bins");
    // χ² with 34 degrees of freedom: the 0.1 % quantile is 65.2.
    assert_eq!(bins, 34);
    assert!(chi2 < 65.2, "g(r): χ² = {chi2:.1} over {bins} bins");
}

/// The table behind the issue notes: ⟨T⟩, ⟨P⟩, D and the g(r) core bin (0.25–0.30 rc) of the
/// reference fluid against dt for the three integrators, 100 τ0 each. A measurement, not a check:
/// `cargo test --release -p biofilm-engine --test integration shardlow::dt_scan -- --ignored --nocapture`.
#[test]
#[ignore]
fn dt_scan() {
    println!("| integrator | dt | T | P | D | g(0.275) |");
    println!("|---|---|---|---|---|---|");
    let integrators = [
        (Integrator::VelocityVerlet, "velocity-verlet"),
        (Integrator::Shardlow, "shardlow"),
        (Integrator::ShardlowMidpoint, "shardlow-midpoint"),
    ];
    for (integrator, name) in integrators {
        for dt in [0.005, 0.01, 0.02, 0.04, 0.05] {
            let f = fluid(integrator, dt, 100.0, 31);
            println!(
                "| {name} | {dt} | {:.4} ± {:.4} | {:.3} ± {:.3} | {:.4} ± {:.4} | {:.4} ± {:.4} |",
                f.t.0, f.t.1, f.p.0, f.p.1, f.d.0, f.d.1, f.g[5].0, f.g[5].1
            );
        }
    }
}

/// The midpoint sweep with bond substeps split around it, on chains, shells (a type of their
/// own) and a chain–shell bond: momentum conserved to round-off, the same trajectory on one and
/// two threads, a checkpoint resumed bit for bit; an odd substep count is refused.
#[test]
fn midpoint_substeps_conserve_momentum_reproduce_and_resume_bit_for_bit() {
    let settings = |threads: usize| Settings {
        integrator: Integrator::ShardlowMidpoint,
        bond_substeps: 4,
        ..shardlow(0.04, threads, 6)
    };
    let linked = || {
        let (mut sys, dpd) = mixed(8.0, 6);
        let bead = sys.bodies[0].members[0];
        common::bond_to_nearest_free(&mut sys, bead, 0).unwrap();
        (sys, dpd)
    };
    let make = |threads: usize| {
        let (sys, dpd) = linked();
        Simulation::new(sys, dpd, settings(threads)).unwrap()
    };
    let common::Checked { dpd, settings: kept, .. } = common::conserves_reproduces_resumes(make, 200, 150, 20.0);
    let (sys, _) = linked();
    match Simulation::new(sys, dpd, Settings { bond_substeps: 3, ..kept }).err().expect("refused") {
        EngineError::InvalidParameter { field, allowed, .. } => {
            assert_eq!(field, "bond_substeps");
            assert!(allowed.contains("even"), "{allowed}");
        }
        e => panic!("unexpected error {e}"),
    }
}

/// With no pair left to the sweep (γ = 0), the midpoint integrator is plain velocity Verlet:
/// both half drifts happen though there is nothing to sweep between them.
#[test]
fn midpoint_without_a_thermostat_is_velocity_verlet() {
    let run = |integrator: Integrator| {
        let (sys, mut dpd) = FluidSpec::solvent(6.0, 8).build().unwrap();
        for ti in 0..dpd.n_types() {
            for tj in ti..dpd.n_types() {
                dpd.set_pair(ti, tj, dpd.a(ti, tj), 0.0).unwrap();
            }
        }
        let mut sim = Simulation::new(sys, dpd, Settings { integrator, ..shardlow(0.01, 1, 8) }).unwrap();
        sim.run(20).unwrap();
        let p = &sim.system.particles;
        let mut pos = vec![[0.0; 3]; p.len()];
        for i in 0..p.len() {
            pos[p.tag[i] as usize] = std::array::from_fn(|k| p.pos[i][k] + p.image[i][k] as f64 * 6.0);
        }
        pos
    };
    let (vv, mid) = (run(Integrator::VelocityVerlet), run(Integrator::ShardlowMidpoint));
    let worst = vv.iter().zip(&mid).flat_map(|(a, b)| (0..3).map(move |k| (a[k] - b[k]).abs())).fold(0.0, f64::max);
    assert!(worst < 1e-9, "positions differ by up to {worst:e} after 20 steps");
}

/// The sweep between two half drifts (BAOAB order) keeps the configurations where the sweep
/// before the step does not: at dt = 0.04, g(r) bin by bin, D and P within their errors of
/// dt = 0.005, and T from the half-step velocities within 1 % of kBT. (Measured: g(0.275)
/// 0.1023 ± 0.0021 against 0.1027 ± 0.0018, where `shardlow` gives 0.1087 ± 0.0020; the
/// on-step velocities' T would be 0.979, 2 % low.)
#[test]
fn the_midpoint_sweep_keeps_structure_diffusion_and_pressure_at_dt_0_04() {
    let fine = fine_fluid();
    let coarse = fluid(Integrator::ShardlowMidpoint, 0.04, 300.0, 25);
    eprintln!("dt 0.005: T {:?}, P {:?}, D {:?}", fine.t, fine.p, fine.d);
    eprintln!("midpoint dt 0.04: T {:?}, P {:?}, D {:?}", coarse.t, coarse.p, coarse.d);
    assert!((coarse.t.0 - 1.0).abs() < 0.01, "T at dt = 0.04: {:?}", coarse.t);
    assert!((coarse.p.0 / fine.p.0 - 1.0).abs() < 0.01, "P: {:?} against {:?}", coarse.p, fine.p);
    let z = |a: (f64, f64), b: (f64, f64)| (a.0 - b.0) / (a.1 * a.1 + b.1 * b.1).sqrt();
    assert!(z(coarse.d, fine.d).abs() < 4.0, "D: {:?} against {:?}", coarse.d, fine.d);
    let mut chi2 = 0.0;
    for b in 6..BINS {
        let zb = z(coarse.g[b], fine.g[b]);
        assert!(zb.abs() < 4.0, "g(r) bin {b}: {:?} against {:?} (z = {zb:.1})", coarse.g[b], fine.g[b]);
        chi2 += zb * zb;
    }
    eprintln!("g(r) at dt = 0.04, midpoint: χ² = {chi2:.1} over 34 bins");
    // χ² with 34 degrees of freedom: the 0.1 % quantile is 65.2.
    assert!(chi2 < 65.2, "g(r): χ² = {chi2:.1} over 34 bins");
}

/// The midpoint sweep under steady shear at dt = 0.04 gives the viscosity velocity Verlet
/// gives at dt = 0.005, within 4σ (the sweep's impulses at the half step carry the thermostat's
/// stress, as `shardlow`'s do). Measured: 0.874 ± 0.006 against 0.864 ± 0.015. The kinetic
/// part needs the half-step velocities taken relative to the flow where they carry the
/// particles (`thermo::kinetic_tensor_kicked`): relative to the flow at the on-step z, η came
/// out 0.808, the kinetic part short by γ̇ (dt/2) ρ kBT = 0.06.
#[test]
fn the_midpoint_sweep_gives_the_viscosity_at_dt_0_04() {
    let reference = reference_viscosity();
    let midpoint = steady_viscosity(Integrator::ShardlowMidpoint, 0.04, 43);
    eprintln!("η: velocity Verlet dt 0.005 {reference:?}, shardlow-midpoint dt 0.04 {midpoint:?}");
    let z = (midpoint.0 - reference.0) / (midpoint.1.powi(2) + reference.1.powi(2)).sqrt();
    assert!(z.abs() < 4.0, "η with the midpoint sweep {midpoint:?} against {reference:?} (z = {z:.1})");
}

/// The viscosity both sweep checks compare with (velocity Verlet at dt = 0.005, seed 41), run
/// once for the test binary.
fn reference_viscosity() -> (f64, f64) {
    static REFERENCE: OnceLock<(f64, f64)> = OnceLock::new();
    *REFERENCE.get_or_init(|| steady_viscosity(Integrator::VelocityVerlet, 0.005, 41))
}

/// η = ⟨σ_xz⟩/γ̇ of the reference fluid under steady Lees–Edwards shear (box 8, γ̇ = 1) over
/// 100 τ0 after 3 τ0, sampled every 0.1 τ0, error from 10 blocks.
fn steady_viscosity(integrator: Integrator, dt: f64, seed: u64) -> (f64, f64) {
    let rate = 1.0;
    let (mut sys, dpd) = FluidSpec::solvent(8.0, seed).build().unwrap();
    common::start_on_profile(&mut sys, rate);
    let shear = biofilm_engine::simulation::Shear::Steady { rate, start: 0.0 };
    let settings = Settings { dt, threads: 2, seed, shear, integrator, ..Settings::default() };
    let mut sim = Simulation::new(sys, dpd, settings).unwrap();
    sim.run((3.0 / dt).round() as u64).unwrap();
    let every = (0.1 / dt).round() as u64;
    let mut s = Vec::new();
    for _ in 0..1000 {
        sim.run(every).unwrap();
        s.push(-sim.thermo().pressure_tensor().0[4] / rate);
    }
    common::block_mean_err(&s, 10)
}

/// The sweep's impulses carry the thermostat's stress: the shear viscosity from the stress
/// tensor at dt = 0.02 agrees with velocity Verlet's at dt = 0.005 within 4σ. (Without the
/// impulses' virial the dissipative part, about 0.16 of η ≈ 0.86 by kinetic theory, would be
/// missing: some 10σ. Measured: 0.878 ± 0.006 against 0.864 ± 0.015.)
#[test]
fn the_sweeps_stress_gives_the_viscosity() {
    let reference = reference_viscosity();
    let swept = steady_viscosity(Integrator::Shardlow, 0.02, 42);
    eprintln!("η: velocity Verlet dt 0.005 {reference:?}, shardlow dt 0.02 {swept:?}");
    let z = (swept.0 - reference.0) / (swept.1.powi(2) + reference.1.powi(2)).sqrt();
    assert!(z.abs() < 4.0, "η with the sweep {swept:?} against {reference:?} (z = {z:.1})");
}
