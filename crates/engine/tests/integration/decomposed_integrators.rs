//! The Shardlow sweeps and bond substeps on ranks ([`Decomposed`] with `shardlow`,
//! `shardlow-midpoint` and `bond_substeps`), the ranks as threads ([`ThreadComm`]). The sweep
//! runs in stages over the colours of the rank grid, so the pairs are taken in another order
//! than in one process: those runs agree statistically, not to round-off.
//!
//! - Velocity Verlet with 4 bond substeps (chains, rods, a chain bonded to a rod) at dt = 0.02
//!   on 2x1x1, 1x1x3 and 2x2x2: every position and velocity within 1e-9 of one process after
//!   100 steps (only the force sums' order differs), T and P to 1e-9.
//! - The same under Lees–Edwards shear with z cut (1x1x2, 1x2x2).
//! - Stiff chains (K = 300) under `shardlow-midpoint` at dt = 0.04 with 8 substeps on 2 ranks:
//!   the bond-length spread within errors of one process.
//!
//! - Polymer with two rigid rods (a chain bonded to one) at dt = 0.02 on grids 2x1x2, 3x1x1
//!   (with 4 substeps) and 2x2x2 (edges, corners, a neighbour on both sides, an odd count's
//!   third colour): the total momentum moves by round-off only across migrations and
//!   rebuilds, a fixed grid gives the same bits on one and two threads per rank, and a state
//!   taken on 2 ranks (with 2 substeps) continues bit for bit there.
//! - The reference fluid (ρ = 3, A = 25, γ = 4.5) at dt = 0.04 under `shardlow-midpoint`: T
//!   within 1 % of kBT and P within errors of the one-process run on 3 and 4 ranks; under
//!   `shardlow` on 2 ranks, P and T within errors of one process.
//! - Under Lees–Edwards shear with z cut (the ghosts across the sheared boundary carry the
//!   flow), the midpoint sweep's T and shear stress within errors of one process over 200 τ0.

use crate::common;

use biofilm_engine::domain::{Comm, Decomposed, RankGrid, ThreadComm};
use biofilm_engine::setup::FluidSpec;
use biofilm_engine::simulation::Shear;
use biofilm_engine::{DpdForce, Integrator, ParticleType, Particles, Settings, Simulation, SimulationState, System};

/// The polymer solution of edge 12 with two rigid rods of length 6 (80 beads each, of their own
/// type `B`, whose pairs keep the pair force's thermostat), one cut by the grids, one across
/// the periodic corner, a chain bead bonded to a rod bead; settled for 1 τ0 under velocity
/// Verlet.
fn with_rods() -> (System, DpdForce, u64) {
    let (mut sys, two) = FluidSpec::polymer(12.0, 5).build().unwrap();
    sys.types.push(ParticleType { name: "B".into(), mass: 1.0 });
    let mut dpd = DpdForce::new(3, two.cutoff(), two.kt()).unwrap();
    for ti in 0..3 {
        for tj in ti..3 {
            let (a, g) = if tj < 2 { (two.a(ti, tj), two.gamma(ti, tj)) } else { (25.0, 4.5) };
            dpd.set_pair(ti, tj, a, g).unwrap();
        }
    }
    common::add_shells(&mut sys, &[[6.0, 6.0, 6.0], [0.3, 11.6, 0.4]], 1.0, 4.0, 80, 2).unwrap();
    let bead = sys.bodies[0].members[0];
    common::bond_to_nearest_free(&mut sys, bead, 0).unwrap();
    sys.thermalize(1.0, 5);
    let mut sim = Simulation::new(sys, dpd, Settings { seed: 11, ..Settings::default() }).unwrap();
    sim.run(100).unwrap();
    let step = sim.step();
    let (sys, dpd, _) = sim.into_parts();
    (sys, dpd, step)
}

fn settings(integrator: Integrator, dt: f64, threads: usize) -> Settings {
    Settings { integrator, dt, threads, seed: 17, ..Settings::default() }
}

/// Positions and velocities of gathered particles as bits.
fn bits(p: &Particles) -> Vec<u64> {
    p.pos.iter().chain(&p.vel).flat_map(|r| r.map(f64::to_bits)).collect()
}

#[test]
fn sweeps_on_ranks_conserve_momentum_and_reproduce() {
    let (sys, dpd, step) = with_rods();
    for (integrator, substeps, grid) in [
        (Integrator::ShardlowMidpoint, 1, "2x1x2"),
        (Integrator::ShardlowMidpoint, 4, "3x1x1"),
        (Integrator::Shardlow, 1, "2x2x2"),
    ] {
        let g = RankGrid::parse(grid).unwrap();
        let run = |threads: usize| {
            let mut out = ThreadComm::run(g.ranks(), |comm: &dyn Comm| {
                let s = Settings { bond_substeps: substeps, ..settings(integrator, 0.02, threads) };
                let mut d = Decomposed::new(comm, &sys, dpd.clone(), s, Some(g), step).unwrap();
                let before = d.momentum();
                d.run(150).unwrap();
                (before, d.momentum(), d.rebuilds(), d.gather())
            });
            out.swap_remove(0)
        };
        let (before, after, rebuilds, one_thread) = run(1);
        let (.., two_threads) = run(2);
        let drift = (0..3).map(|k| (after[k] - before[k]).abs()).fold(0.0, f64::max);
        eprintln!("{integrator:?}, {substeps} substeps, on {grid}: {rebuilds} rebuilds, momentum moved {drift:.1e}");
        assert!(rebuilds > 5, "{grid}: the run crossed rebuilds and migrations: {rebuilds}");
        // Round-off: 1e-16 per update of ~10⁴ momenta of order 1 over 150 steps, times 100.
        assert!(drift < 1e-10, "{grid}: momentum {before:?} → {after:?}");
        assert!(bits(&one_thread) == bits(&two_threads), "{grid}: 1 and 2 threads per rank differ");
    }
    // A state taken on 2 ranks continues bit for bit on 2 ranks.
    let s = || Settings { bond_substeps: 2, ..settings(Integrator::ShardlowMidpoint, 0.02, 1) };
    let states = ThreadComm::run(2, |comm: &dyn Comm| {
        let mut d = Decomposed::new(comm, &sys, dpd.clone(), s(), None, step).unwrap();
        d.run(40).unwrap();
        let state = serde_json::to_string(&d.state().unwrap()).unwrap();
        d.run(40).unwrap();
        (state, d.gather())
    });
    let (state, whole) = states.into_iter().next().unwrap();
    let mut out = ThreadComm::run(2, |comm: &dyn Comm| {
        let state: SimulationState = serde_json::from_str(&state).unwrap();
        let mut d = Decomposed::from_state(comm, state, dpd.clone(), s(), None).unwrap();
        d.run(40).unwrap();
        d.gather()
    });
    assert!(bits(&out.swap_remove(0)) == bits(&whole), "the run resumed on 2 ranks differs");
}

#[test]
fn bond_substeps_on_ranks_match_one_process() {
    let (sys, dpd, step) = with_rods();
    let s = Settings { bond_substeps: 4, ..settings(Integrator::VelocityVerlet, 0.02, 1) };
    let mut one = Simulation::new_at(sys.clone(), dpd.clone(), s.clone(), step).unwrap();
    one.run(100).unwrap();
    let th = one.thermo();
    for grid in ["2x1x1", "1x1x3", "2x2x2"] {
        let g = RankGrid::parse(grid).unwrap();
        let mut out = ThreadComm::run(g.ranks(), |comm: &dyn Comm| {
            let mut d = Decomposed::new(comm, &sys, dpd.clone(), s.clone(), Some(g), step).unwrap();
            d.run(100).unwrap();
            let t = d.thermo();
            (d.gather(), t.temperature, t.pressure(), d.rebuilds())
        });
        let (p, t, pr, rebuilds) = out.swap_remove(0);
        let (dr, dv) = common::largest_difference(&sys, &p, &one.system.particles);
        eprintln!("4 substeps on {grid}: |Δr| ≤ {dr:.1e}, |Δv| ≤ {dv:.1e}, {rebuilds} rebuilds");
        assert!(rebuilds > 3, "{grid}: {rebuilds} rebuilds");
        assert!(dr < 1e-9 && dv < 1e-9, "{grid}: |Δr| = {dr:e}, |Δv| = {dv:e}");
        assert!((t / th.temperature - 1.0).abs() < 1e-9, "{grid}: T {t} against {}", th.temperature);
        assert!((pr / th.pressure() - 1.0).abs() < 1e-9, "{grid}: P {pr} against {}", th.pressure());
    }
}

/// Under Lees–Edwards shear (γ̇ = 0.5, started on the streaming profile, with the rods and the
/// chain bonded to one), velocity Verlet with 4 bond substeps, whose substeps move the strain:
/// with z cut (1x1x2, 1x2x2: the ghosts across the sheared boundary carry the flow) every
/// position and velocity within 1e-9 of one process after 100 steps.
#[test]
fn sheared_bond_substeps_on_ranks_match_one_process() {
    let (mut sys, dpd, step) = with_rods();
    common::start_on_profile(&mut sys, 0.5);
    let shear = Shear::Steady { rate: 0.5, start: step as f64 * 0.02 };
    let s = Settings { bond_substeps: 4, shear, ..settings(Integrator::VelocityVerlet, 0.02, 1) };
    let mut one = Simulation::new_at(sys.clone(), dpd.clone(), s.clone(), step).unwrap();
    one.run(100).unwrap();
    let bx = one.system.bx;
    for grid in ["1x1x2", "1x2x2"] {
        let g = RankGrid::parse(grid).unwrap();
        let mut out = ThreadComm::run(g.ranks(), |comm: &dyn Comm| {
            let mut d = Decomposed::new(comm, &sys, dpd.clone(), s.clone(), Some(g), step).unwrap();
            d.run(100).unwrap();
            d.gather()
        });
        let p = out.swap_remove(0);
        let (dr, dv) = common::sheared_difference(&bx, &p, &one.system.particles);
        eprintln!("sheared, 4 substeps, {grid}: |Δr| ≤ {dr:.1e}, |Δv| ≤ {dv:.1e}");
        assert!(dr < 1e-9 && dv < 1e-9, "{grid}: |Δr| = {dr:e}, |Δv| = {dv:e}");
    }
}

/// The rms deviation of the backbone lengths from l0 = 0.7 of K = 300 chains (30 % of the beads
/// in chains of 20, box 8) under `shardlow-midpoint` at dt = 0.04 with 8 substeps, over 60 τ0
/// after 10 τ0, in one process or on `ranks` (a thread each), with its error from 10 blocks.
fn stiff_bond_spread(ranks: usize) -> (f64, f64) {
    let spec = FluidSpec { bond_k: 300.0, polymer_fraction: 0.3, chain_length: 20, ..FluidSpec::polymer(8.0, 4) };
    let (sys, dpd) = spec.build().unwrap();
    let s = Settings {
        bond_substeps: 8,
        bonded_pairs_interact: false,
        ..settings(Integrator::ShardlowMidpoint, 0.04, if ranks == 1 { 2 } else { 1 })
    };
    let spread = |sys: &System, p: &Particles| {
        let bonds = sys.bonds.list();
        let ms = bonds
            .iter()
            .map(|b| {
                let (i, j) = (p.index_of(b.a), p.index_of(b.b));
                let d = sys.bx.minimum_image(std::array::from_fn(|k| p.pos[i][k] - p.pos[j][k]));
                ((d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt() - 0.7).powi(2)
            })
            .sum::<f64>();
        ms / bonds.len() as f64
    };
    let samples: Vec<f64> = if ranks == 1 {
        let mut sim = Simulation::new(sys.clone(), dpd, s).unwrap();
        sim.run(250).unwrap();
        (0..300)
            .map(|_| {
                sim.run(5).unwrap();
                spread(&sys, &sim.system.particles)
            })
            .collect()
    } else {
        let mut out = ThreadComm::run(ranks, |comm: &dyn Comm| {
            let mut d = Decomposed::new(comm, &sys, dpd.clone(), s.clone(), None, 0).unwrap();
            d.run(250).unwrap();
            (0..300)
                .map(|_| {
                    d.run(5).unwrap();
                    spread(&sys, &d.gather())
                })
                .collect::<Vec<f64>>()
        });
        out.swap_remove(0)
    };
    let (m, e) = common::block_mean_err(&samples, 10);
    (m.sqrt(), 0.5 * e / m.sqrt())
}

#[test]
fn midpoint_substeps_on_ranks_keep_the_one_process_bond_width() {
    let one = stiff_bond_spread(1);
    let two = stiff_bond_spread(2);
    let z = (two.0 - one.0) / (one.1 * one.1 + two.1 * two.1).sqrt();
    eprintln!(
        "K = 300 chains, midpoint dt 0.04, 8 substeps: rms(l − l0) {one:?} in one process, {two:?} on 2 ranks (z {z:+.2})"
    );
    assert!(z.abs() < 4.0, "{two:?} on 2 ranks against {one:?} (z = {z:.1})");
}

/// Mean and standard error of T, P and P_xz sampled every 10 steps over `samples` samples
/// after `settle` steps, from 20 blocks, or from blocks of 250 steps (10 τ0 at dt = 0.04)
/// when `long_blocks` (under shear: there the slow modes of the flow make 5 τ0 blocks
/// underestimate the error of T by up to a factor of 2, by block scans over 800 τ0).
type Means = [(f64, f64); 3];

fn sample(samples: usize, long_blocks: bool, run: &mut dyn FnMut() -> [f64; 3]) -> Means {
    let mut series = [Vec::new(), Vec::new(), Vec::new()];
    for _ in 0..samples {
        for (s, v) in series.iter_mut().zip(run()) {
            s.push(v);
        }
    }
    let blocks = if long_blocks { samples / 25 } else { 20 };
    series.map(|s| common::block_mean_err(&s, blocks))
}

fn one_process(sys: &System, dpd: &DpdForce, s: Settings, settle: u64, samples: usize) -> Means {
    let long_blocks = s.shear != Shear::None;
    let mut sim = Simulation::new(sys.clone(), dpd.clone(), s).unwrap();
    sim.run(settle).unwrap();
    sample(samples, long_blocks, &mut || {
        sim.run(10).unwrap();
        let th = sim.thermo();
        [th.temperature, th.pressure(), th.pressure_tensor().0[4]]
    })
}

fn on_ranks(sys: &System, dpd: &DpdForce, s: Settings, grid: &str, settle: u64, samples: usize) -> Means {
    let g = RankGrid::parse(grid).unwrap();
    let mut out = ThreadComm::run(g.ranks(), |comm: &dyn Comm| {
        let mut d = Decomposed::new(comm, sys, dpd.clone(), s.clone(), Some(g), 0).unwrap();
        d.run(settle).unwrap();
        sample(samples, s.shear != Shear::None, &mut || {
            d.run(10).unwrap();
            let th = d.thermo();
            [th.temperature, th.pressure(), th.pressure_tensor().0[4]]
        })
    });
    out.swap_remove(0)
}

/// |a − b| in units of their combined standard error.
fn z((a, ea): (f64, f64), (b, eb): (f64, f64)) -> f64 {
    (a - b) / (ea * ea + eb * eb).sqrt()
}

#[test]
fn the_fluid_on_ranks_has_the_one_process_temperature_and_pressure() {
    let (sys, dpd) = FluidSpec::solvent(10.0, 3).build().unwrap();
    // 50 τ0 at dt = 0.04 after 4 τ0.
    let midpoint = settings(Integrator::ShardlowMidpoint, 0.04, 1);
    let reference = one_process(&sys, &dpd, midpoint.clone(), 100, 125);
    eprintln!(
        "midpoint, one process: T {:.4} ± {:.4}, P {:.4} ± {:.4}",
        reference[0].0, reference[0].1, reference[1].0, reference[1].1
    );
    for grid in ["1x1x3", "2x2x1"] {
        let m = on_ranks(&sys, &dpd, midpoint.clone(), grid, 100, 125);
        let (zt, zp) = (z(m[0], reference[0]), z(m[1], reference[1]));
        eprintln!(
            "midpoint, {grid}: T {:.4} ± {:.4} (z {zt:+.2}), P {:.4} ± {:.4} (z {zp:+.2})",
            m[0].0, m[0].1, m[1].0, m[1].1
        );
        assert!((m[0].0 - 1.0).abs() < 0.01, "{grid}: T = {} not within 1 % of kBT", m[0].0);
        assert!(zt.abs() < 4.0 && zp.abs() < 4.0, "{grid}: T z = {zt}, P z = {zp}");
    }
    let shardlow = settings(Integrator::Shardlow, 0.04, 1);
    let reference = one_process(&sys, &dpd, shardlow.clone(), 100, 125);
    let m = on_ranks(&sys, &dpd, shardlow, "1x2x1", 100, 125);
    let (zt, zp) = (z(m[0], reference[0]), z(m[1], reference[1]));
    eprintln!(
        "shardlow, 1x2x1: T {:.4} against {:.4} (z {zt:+.2}), P {:.4} against {:.4} (z {zp:+.2})",
        m[0].0, reference[0].0, m[1].0, reference[1].0
    );
    assert!(zt.abs() < 4.0 && zp.abs() < 4.0, "shardlow: T z = {zt}, P z = {zp}");
}

#[test]
fn sheared_midpoint_on_ranks_has_the_one_process_shear_stress() {
    let (mut sys, dpd) = FluidSpec::solvent(10.0, 7).build().unwrap();
    let rate = 0.5;
    common::start_on_profile(&mut sys, rate);
    let s = Settings { shear: Shear::Steady { rate, start: 0.0 }, ..settings(Integrator::ShardlowMidpoint, 0.04, 1) };
    // 200 τ0 after 4 τ0, in 20 blocks of 10 τ0.
    let reference = one_process(&sys, &dpd, s.clone(), 100, 500);
    for grid in ["1x1x2", "1x2x2"] {
        let m = on_ranks(&sys, &dpd, s.clone(), grid, 100, 500);
        let (zt, zs) = (z(m[0], reference[0]), z(m[2], reference[2]));
        eprintln!(
            "sheared midpoint, {grid}: T {:.4} (z {zt:+.2}), P_xz {:.4} ± {:.4} against {:.4} ± {:.4} (z {zs:+.2})",
            m[0].0, m[2].0, m[2].1, reference[2].0, reference[2].1
        );
        assert!(m[2].0 < -5.0 * m[2].1, "{grid}: a shear stress was measured: {:?}", m[2]);
        assert!(zt.abs() < 4.0 && zs.abs() < 4.0, "{grid}: T z = {zt}, P_xz z = {zs}");
    }
}
