//! The model run end to end on small systems: crosslink invariants under random parameters,
//! no solvent or polymer inside the bacteria (and the core pushing out beads put there), and
//! bit-identical runs on 1 and 2 threads with
//! either integrator.

use crate::common;

use biofilm_engine::Integrator;
use biofilm_engine::thermo::total_momentum;
use biofilm_model::biofilm::Biofilm;
use biofilm_model::builder::{self, types};
use biofilm_model::config::{Config, CoreKind, Run, Scheme};
use proptest::prelude::*;

proptest! {
    #![proptest_config(ProptestConfig { cases: 6, ..ProptestConfig::default() })]

    #[test]
    fn crosslink_invariants_hold_for_random_parameters(
        seed in 0u64..1000,
        r in 0.0f64..=1.0,
        e_pp in 1.0f64..6.0,
        e_pb in 1.0f64..6.0,
        paper in any::<bool>(),
    ) {
        let mut c = common::small(seed);
        c.bacteria.sticky_fraction = r;
        c.crosslinks.e_pp = e_pp;
        c.crosslinks.e_pb = e_pb;
        c.crosslinks.attempt_frequency = 20.0;
        if paper {
            c.crosslinks.scheme = Scheme::Paper;
            c.crosslinks.events_per_window = 5;
        }
        c.validate().unwrap();
        let mut bio = Biofilm::new(&c, builder::build(&c).unwrap()).unwrap();
        bio.sim.run(100).unwrap();
        let mut created = 0;
        for _ in 0..30 {
            bio.sim.run(50).unwrap();
            created += bio.update_crosslinks().len();
            if let Err(e) = common::check_invariants(&bio) {
                return Err(TestCaseError::fail(e));
            }
        }
        prop_assert!(created > 0, "the kinetics never acted");
    }
}

#[test]
fn no_solvent_or_polymer_inside_the_bacteria_after_equilibration() {
    // The default bacteria (R = 2, Lc = 5, 440 beads about 0.5 apart) in a small box.
    let mut c = common::small(4);
    c.bx.length = 14.0;
    c.bacteria = Config::default().bacteria;
    c.bacteria.count = 2;
    let mut bio = Biofilm::new(&c, builder::build(&c).unwrap()).unwrap();
    // 30 τ0. (A sparser test shell, 150 beads on R = 1.5, about 0.56 apart, did leak solvent
    // within 10 τ0: the shell's spacing matters.)
    bio.sim.run(3000).unwrap();
    let checked = common::no_bead_inside_the_bacteria(&bio).unwrap();
    assert!(checked > 5_000);
}

fn trajectory(threads: usize, integrator: Integrator) -> Vec<u64> {
    let mut c = common::small(9);
    c.run.threads = threads;
    c.run.integrator = integrator;
    c.crosslinks.attempt_frequency = 20.0;
    let mut bio = Biofilm::new(&c, builder::build(&c).unwrap()).unwrap();
    for _ in 0..12 {
        bio.sim.run(50).unwrap();
        bio.update_crosslinks();
    }
    let p = &bio.sim.system().particles;
    let mut out = vec![0u64; 6 * p.len()];
    for i in 0..p.len() {
        for k in 0..3 {
            out[6 * p.tag[i] as usize + k] = p.pos[i][k].to_bits();
            out[6 * p.tag[i] as usize + 3 + k] = p.vel[i][k].to_bits();
        }
    }
    out.extend(bio.links().iter().flat_map(|l| [l.a as u64, l.b as u64]));
    out
}

#[test]
fn model_run_is_bit_identical_on_one_and_two_threads() {
    assert_eq!(trajectory(1, Integrator::VelocityVerlet), trajectory(2, Integrator::VelocityVerlet));
}

/// The same with the Shardlow thermostat sweep (which the biofilm's four bead types allow:
/// shell beads are all rigid, solvent and polymer all free), and it is not the same run.
#[test]
fn shardlow_model_run_is_bit_identical_on_one_and_two_threads() {
    let one = trajectory(1, Integrator::Shardlow);
    assert_eq!(one, trajectory(2, Integrator::Shardlow));
    assert_ne!(one, trajectory(2, Integrator::VelocityVerlet));
}

/// The same with the sweep between two half drifts (the full model: bodies, bonds,
/// crosslinks), and it is not the sweep-first run.
#[test]
fn midpoint_model_run_is_bit_identical_on_one_and_two_threads() {
    let one = trajectory(1, Integrator::ShardlowMidpoint);
    assert_eq!(one, trajectory(2, Integrator::ShardlowMidpoint));
    assert_ne!(one, trajectory(1, Integrator::Shardlow));
}

/// Puts solvent beads where a leak or a bad start would leave them, inside bacterium 0: on its
/// axis at the centre, 0.8 rc off the axis (1.2 below the surface) and in a cap. Returns their
/// tags.
fn put_beads_inside(built: &mut builder::Built) -> Vec<u32> {
    let o = built.bacteria[0];
    let u = o.axis;
    // A unit vector perpendicular to the axis.
    let e = if u[0].abs() < 0.9 { [1.0, 0.0, 0.0] } else { [0.0, 1.0, 0.0] };
    let d = e[0] * u[0] + e[1] * u[1] + e[2] * u[2];
    let w: [f64; 3] = std::array::from_fn(|k| e[k] - d * u[k]);
    let n = w.iter().map(|x| x * x).sum::<f64>().sqrt();
    let spots: Vec<[f64; 3]> = [(0.0, 0.0), (0.0, 0.8), (2.9, 0.3)]
        .iter()
        .map(|&(along, off)| std::array::from_fn(|k| o.centre[k] + along * u[k] + off * w[k] / n))
        .collect();
    let sys = &mut built.system;
    let bx = sys.bx;
    let p = &mut sys.particles;
    let solvent: Vec<usize> = (0..p.len()).filter(|&i| p.kind[i] == types::SOLVENT).take(spots.len()).collect();
    for (&i, r) in solvent.iter().zip(spots) {
        p.pos[i] = r;
        bx.wrap(&mut p.pos[i], &mut p.image[i], &mut p.vel[i]);
    }
    solvent.iter().map(|&i| p.tag[i]).collect()
}

#[test]
fn the_core_pushes_beads_out_through_the_shell_and_the_bare_shell_keeps_them() {
    // The default bacteria at the presets' long step (the wall's stiffness is checked against
    // it), settled as every run is, then 10 τ0.
    for core in [CoreKind::Wall, CoreKind::None] {
        let mut c = common::small(11);
        c.run = Run { seed: 11, threads: 2, ..Run::default() };
        c.bx.length = 14.0;
        c.bacteria = Config::default().bacteria;
        c.bacteria.count = 2;
        c.bacteria.core = core;
        let mut built = builder::build(&c).unwrap();
        let placed = put_beads_inside(&mut built);
        let mut bio = Biofilm::new(&c, built).unwrap();
        let momentum = |bio: &Biofilm| total_momentum(&bio.sim.system());
        let m0 = momentum(&bio);
        bio.sim.run(250).unwrap();
        // The wall's reaction on the body balances its push: the total momentum keeps to
        // round-off (N forces a step, a random walk over the steps: far below one bead's ~1).
        let m = momentum(&bio);
        let drift = (0..3).map(|k| (m[k] - m0[k]).powi(2)).sum::<f64>().sqrt();
        assert!(drift < 1e-9, "total momentum moved by {drift:e} with the core {core:?}");
        let mut inside: Vec<u32> = common::beads_inside_the_bacteria(&bio).0.iter().map(|b| b.0).collect();
        inside.sort();
        match core {
            CoreKind::Wall => assert!(inside.is_empty(), "beads {inside:?} still inside with the core"),
            // Without the core nothing drives them out: the shell that keeps the fluid out
            // keeps them in.
            CoreKind::None => assert_eq!(inside, placed, "the bare shell let beads out, or others in"),
        }
    }
}
