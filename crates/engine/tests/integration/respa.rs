//! Bond substeps (r-RESPA, [`Settings::bond_substeps`]): the bonds integrated on a step dt/n
//! inside the pair forces' step dt.
//!
//! - Stiff chains (K = 300, U = K (l − l0)², ω = 34.6/τ0): at dt = 0.02 plain velocity Verlet
//!   widens the bond-length distribution (its variance by 1/(1 − (ω dt/2)²), +14 %); with four
//!   substeps it is within errors of dt = 0.005.
//! - With chains, rigid shells and a bond from a chain to a shell: momentum conserved to
//!   round-off, the same trajectory on one and two threads, a checkpoint resumed bit for bit,
//!   and a checkpoint refused under another substep count.
//! - The same with `shardlow-midpoint`, whose substeps run half on each side of its sweep: the
//!   stiff chains at dt = 0.04 with 8 substeps at their dt = 0.005 width.

use crate::common;

use biofilm_engine::setup::FluidSpec;
use biofilm_engine::{EngineError, Integrator, Settings, Simulation};

/// The rms deviation of the backbone lengths from l0 = 0.7 in a solution of K = 300 chains at
/// `dt` with `substeps` (velocity Verlet), over 60 τ0 after 10 τ0, with its error from 10 blocks.
fn bond_spread(dt: f64, substeps: u32) -> (f64, f64) {
    bond_spread_with(Integrator::VelocityVerlet, dt, substeps)
}

/// [`bond_spread`] under `integrator`.
fn bond_spread_with(integrator: Integrator, dt: f64, substeps: u32) -> (f64, f64) {
    let spec = FluidSpec { bond_k: 300.0, polymer_fraction: 0.3, chain_length: 20, ..FluidSpec::polymer(8.0, 4) };
    let (sys, dpd) = spec.build().unwrap();
    let settings = Settings {
        dt,
        threads: 2,
        seed: 4,
        bond_substeps: substeps,
        bonded_pairs_interact: false,
        integrator,
        ..Settings::default()
    };
    let mut sim = Simulation::new(sys, dpd, settings).unwrap();
    sim.run((10.0 / dt).round() as u64).unwrap();
    let every = (0.2 / dt).round() as u64;
    let mut samples = Vec::new();
    for _ in 0..300 {
        sim.run(every).unwrap();
        let p = &sim.system.particles;
        let bonds = sim.system.bonds.list();
        let ms = bonds
            .iter()
            .map(|b| {
                let (i, j) = (p.index_of(b.a), p.index_of(b.b));
                let d = sim.system.bx.minimum_image(std::array::from_fn(|k| p.pos[i][k] - p.pos[j][k]));
                ((d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt() - 0.7).powi(2)
            })
            .sum::<f64>()
            / bonds.len() as f64;
        samples.push(ms);
    }
    let (m, e) = common::block_mean_err(&samples, 10);
    (m.sqrt(), 0.5 * e / m.sqrt())
}

#[test]
fn substeps_keep_stiff_bonds_at_their_small_step_width() {
    let fine = bond_spread(0.005, 1);
    let plain = bond_spread(0.02, 1);
    let sub = bond_spread(0.02, 4);
    eprintln!("rms(l − l0): dt 0.005 {fine:?}, dt 0.02 {plain:?}, dt 0.02 with 4 substeps {sub:?}");
    let z = |a: (f64, f64), b: (f64, f64)| (a.0 - b.0) / (a.1 * a.1 + b.1 * b.1).sqrt();
    assert!(z(sub, fine).abs() < 4.0, "4 substeps: {sub:?} against {fine:?} (z = {:.1})", z(sub, fine));
    assert!(z(plain, fine) > 4.0, "plain velocity Verlet at dt = 0.02 was expected to widen: {plain:?}");
}

/// The midpoint sweep with its substeps split around it (4 on each side) keeps the stiff chains
/// at their small-step width at dt = 0.04.
#[test]
fn midpoint_substeps_keep_stiff_bonds_at_their_small_step_width_at_dt_0_04() {
    let fine = bond_spread(0.005, 1);
    let sub = bond_spread_with(Integrator::ShardlowMidpoint, 0.04, 8);
    eprintln!("rms(l − l0): dt 0.005 {fine:?}, shardlow-midpoint dt 0.04 with 8 substeps {sub:?}");
    let z = (sub.0 - fine.0) / (sub.1 * sub.1 + fine.1 * fine.1).sqrt();
    assert!(z.abs() < 4.0, "8 substeps at dt = 0.04: {sub:?} against {fine:?} (z = {z:.1})");
}

/// The mixed system of the Shardlow tests with a bond from the first chain's first bead to a
/// shell bead, under bond substeps.
fn linked(threads: usize, substeps: u32) -> Simulation {
    let (mut sys, dpd) = common::mixed_system(8.0, 6);
    let bead = sys.bodies[0].members[0];
    common::bond_to_nearest_free(&mut sys, bead, 0).unwrap();
    sys.thermalize(1.0, 6);
    let settings = Settings {
        dt: 0.02,
        threads,
        seed: 6,
        bond_substeps: substeps,
        bonded_pairs_interact: false,
        ..Settings::default()
    };
    Simulation::new(sys, dpd, settings).unwrap()
}

#[test]
fn substeps_conserve_momentum_reproduce_and_resume_bit_for_bit() {
    let checked = common::conserves_reproduces_resumes(|threads| linked(threads, 4), 200, 150, 4.0);
    // The substeps change the run.
    let mut c = linked(2, 1);
    c.run(200).unwrap();
    assert_ne!(common::snapshot(&c), checked.snapshot);
    // A checkpoint continues only under the substeps it was written with.
    let common::Checked { state, dpd, settings, .. } = checked;
    match Simulation::from_state(state, dpd, Settings { bond_substeps: 1, ..settings }).err().expect("refused") {
        EngineError::InvalidParameter { field, allowed, .. } => {
            assert_eq!(field, "bond_substeps");
            assert!(allowed.contains("checkpoint's 4"), "{allowed}");
        }
        e => panic!("unexpected error {e}"),
    }
}
