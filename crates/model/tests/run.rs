//! The model run end to end on small systems: crosslink invariants under random parameters,
//! no solvent or polymer inside the bacteria, and bit-identical runs on 1 and 2 threads.

use biofilm_engine::rigid::rotation_matrix;
use biofilm_model::biofilm::Biofilm;
use biofilm_model::builder::{self, Role, bond_types, types};
use biofilm_model::config::{Config, Scheme};
use proptest::prelude::*;

fn small(seed: u64) -> Config {
    let mut c = Config::default();
    c.bx.length = 12.0;
    c.bacteria.count = 2;
    c.bacteria.radius = 1.5;
    c.bacteria.length = 2.0;
    c.bacteria.beads = 150;
    c.polymers.chains = 8;
    c.polymers.length = 20;
    c.crosslinks.tau_g = 0.5;
    c.run.seed = seed;
    c.run.threads = 2;
    c
}

/// Checks every crosslink invariant of `MODEL.md` right after an update.
fn check_invariants(bio: &Biofilm) -> Result<(), String> {
    let sys = &bio.sim.system;
    let roles = bio.roles();
    let mut held = vec![0u32; sys.particles.len()];
    let (mut n_pp, mut n_pb) = (0, 0);
    for b in sys.bonds.list() {
        if b.kind == bond_types::BACKBONE {
            continue;
        }
        held[b.a as usize] += 1;
        held[b.b as usize] += 1;
        match (roles[b.a as usize], roles[b.b as usize]) {
            (Role::Polymer(c), Role::Polymer(d)) => {
                if c == d {
                    return Err(format!("p–p crosslink ({}, {}) inside chain {c}", b.a, b.b));
                }
                if b.kind != bond_types::CROSSLINK_PP {
                    return Err("p–p crosslink with the p–b bond type".into());
                }
                n_pp += 1;
            }
            (Role::Polymer(_), Role::Sticky(_)) | (Role::Sticky(_), Role::Polymer(_)) => {
                if b.kind != bond_types::CROSSLINK_PB {
                    return Err("p–b crosslink with the p–p bond type".into());
                }
                n_pb += 1;
            }
            other => return Err(format!("crosslink between non-linkers {other:?}")),
        }
        let p = &sys.particles;
        let (i, j) = (p.index_of(b.a), p.index_of(b.b));
        let d = sys.bx.minimum_image(std::array::from_fn(|k| p.pos[i][k] - p.pos[j][k]));
        let l = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        if l > bio.config.crosslinks.r_break {
            return Err(format!("crosslink ({}, {}) of length {l} survived the update", b.a, b.b));
        }
    }
    if let Some(t) = held.iter().position(|&h| h > 1) {
        return Err(format!("linker {t} holds {} crosslinks", held[t]));
    }
    if bio.counts() != (n_pp, n_pb) {
        return Err(format!("the model counts {:?} crosslinks, the bonds ({n_pp}, {n_pb})", bio.counts()));
    }
    let bound = bio.config.polymers.chains * bio.config.polymers.length;
    if n_pp + n_pb > bound {
        return Err(format!("{} crosslinks exceed N_p·B_p = {bound}", n_pp + n_pb));
    }
    Ok(())
}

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
        let mut c = small(seed);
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
            if let Err(e) = check_invariants(&bio) {
                return Err(TestCaseError::fail(e));
            }
        }
        prop_assert!(created > 0, "the kinetics never acted");
    }
}

/// Current axis (long, smallest-inertia principal axis) of each bacterium.
fn axes(bio: &Biofilm) -> Vec<([f64; 3], [f64; 3])> {
    bio.sim
        .system
        .bodies
        .iter()
        .map(|b| {
            let k = (0..3).min_by(|&x, &y| b.inertia[x].total_cmp(&b.inertia[y])).unwrap();
            let m = rotation_matrix(b.quat);
            (b.com, [m[0][k], m[1][k], m[2][k]])
        })
        .collect()
}

#[test]
fn no_solvent_or_polymer_inside_the_bacteria_after_equilibration() {
    // The default bacteria (R = 2, Lc = 5, 440 beads about 0.5 apart) in a small box.
    let mut c = small(4);
    c.bx.length = 14.0;
    c.bacteria = Config::default().bacteria;
    c.bacteria.count = 2;
    let mut bio = Biofilm::new(&c, builder::build(&c).unwrap()).unwrap();
    // 30 τ0. (A sparser test shell, 150 beads on R = 1.5, about 0.56 apart, did leak solvent
    // within 10 τ0: the shell's spacing matters.)
    bio.sim.run(3000).unwrap();
    let (rad, h) = (c.bacteria.radius, 0.5 * c.bacteria.length);
    let sys = &bio.sim.system;
    let p = &sys.particles;
    let mut checked = 0;
    for (com, u) in axes(&bio) {
        for i in 0..p.len() {
            if p.kind[i] != types::SOLVENT && p.kind[i] != types::POLYMER {
                continue;
            }
            let d = sys.bx.minimum_image(std::array::from_fn(|k| p.pos[i][k] - com[k]));
            let t = (d[0] * u[0] + d[1] * u[1] + d[2] * u[2]).clamp(-h, h);
            let e: f64 = (0..3).map(|k| (d[k] - t * u[k]).powi(2)).sum::<f64>().sqrt();
            // Inside means deeper than half a bead spacing below the shell surface.
            assert!(
                e > rad - 0.5,
                "{} bead {} at {e:.3} from the axis of a bacterium of radius {rad}",
                ["solvent", "polymer"][p.kind[i] as usize],
                p.tag[i]
            );
            checked += 1;
        }
    }
    assert!(checked > 5_000);
}

fn trajectory(threads: usize) -> Vec<u64> {
    let mut c = small(9);
    c.run.threads = threads;
    c.crosslinks.attempt_frequency = 20.0;
    let mut bio = Biofilm::new(&c, builder::build(&c).unwrap()).unwrap();
    for _ in 0..12 {
        bio.sim.run(50).unwrap();
        bio.update_crosslinks();
    }
    let p = &bio.sim.system.particles;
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
    assert_eq!(trajectory(1), trajectory(2));
}
