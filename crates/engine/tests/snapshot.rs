//! Engine snapshots: a system (particles, bonds, rigid bodies, a sheared box) goes to plain
//! data, through JSON and back with the same bits, and inconsistent data is refused with the
//! offending field named.

mod common;

use biofilm_engine::simulation::Shear;
use biofilm_engine::{Bond, NO_BODY, Settings, Simulation, System, SystemState};

/// A sheared polymer solution with two rigid shells, run 120 steps, with one bond added and
/// one removed on the way (so the bond list is not in creation order).
fn sheared_mixed() -> Simulation {
    let (mut sys, dpd) = common::mixed_system(8.0, 3);
    sys.thermalize(1.0, 3);
    let shear = Shear::Steady { rate: 0.3, start: 0.0 };
    let settings =
        Settings { dt: 0.01, threads: 2, seed: 3, bonded_pairs_interact: false, shear, ..Settings::default() };
    let mut sim = Simulation::new(sys, dpd, settings).unwrap();
    sim.run(60).unwrap();
    sim.system.bonds.add(0, 100, 0).unwrap();
    sim.system.bonds.remove(10, 11).unwrap();
    sim.run(60).unwrap();
    sim
}

/// Position, velocity, force and image of every particle by tag, as bits.
fn particle_bits(sys: &System) -> Vec<[u64; 12]> {
    let p = &sys.particles;
    (0..p.len() as u32)
        .map(|t| {
            let i = p.index_of(t);
            let (r, v, f, n) = (p.pos[i], p.vel[i], p.force[i], p.image[i]);
            let mut out = [0; 12];
            for k in 0..3 {
                out[k] = r[k].to_bits();
                out[3 + k] = v[k].to_bits();
                out[6 + k] = f[k].to_bits();
                out[9 + k] = n[k] as u64;
            }
            out
        })
        .collect()
}

/// The state of a system mid-run (unwrapped particles, forces, images, a sliding offset,
/// spinning bodies, a reordered bond list) goes through JSON and back into a system with the
/// same bits: the same particles by tag, bonds in the same order, the same bodies and box.
#[test]
fn system_state_round_trips_through_json_with_the_same_bits() {
    let sim = sheared_mixed();
    let sys = &sim.system;
    assert!(sys.bx.shear_offset() != 0.0 && sys.particles.image.iter().any(|n| *n != [0; 3]));
    assert!(sys.bodies.iter().all(|b| b.angular_momentum() != [0.0; 3]));
    let json = serde_json::to_string(&sys.state()).unwrap();
    let back = System::from_state(serde_json::from_str::<SystemState>(&json).unwrap()).unwrap();
    assert_eq!(particle_bits(&back), particle_bits(sys));
    assert_eq!(back.bonds.list(), sys.bonds.list());
    assert_eq!(back.bonds.type_names(), sys.bonds.type_names());
    assert_eq!(back.bonds.types(), sys.bonds.types());
    assert!(back.bonds.check_consistency().is_ok() && back.bonds.contains(100, 0) && !back.bonds.contains(10, 11));
    assert_eq!(back.bodies, sys.bodies);
    assert_eq!(back.types, sys.types);
    assert_eq!(
        [back.bx.shear_offset(), back.bx.shear_velocity()].map(f64::to_bits),
        [sys.bx.shear_offset(), sys.bx.shear_velocity()].map(f64::to_bits)
    );
    assert_eq!(back.bx, sys.bx);
    // Written again, the state is the same text (shortest round-trip floats: same bits).
    assert_eq!(serde_json::to_string(&back.state()).unwrap(), json);
}

/// Each kind of inconsistency is refused, and the message names the offending field and value.
#[test]
fn system_from_state_names_what_is_inconsistent() {
    let (sys, _) = common::mixed_system(8.0, 4);
    let good = sys.state();
    let n = good.particles.len() as u32;
    let free = (0..n as usize).find(|&t| good.particles[t].body == NO_BODY).unwrap();
    assert!(System::from_state(good.clone()).is_ok());
    type Edit = Box<dyn Fn(&mut SystemState)>;
    let cases: Vec<(Edit, String)> = vec![
        (
            Box::new(move |s| s.bonds.push(Bond { a: 0, b: n + 5, kind: 0 })),
            format!("bonds[{}].b`: {}", good.bonds.len(), n + 5),
        ),
        (Box::new(|s| s.particles[3].kind = 2), "particles[3].kind`: 2".into()),
        (Box::new(|s| s.particles[5].body = 7), "particles[5].body`: 7".into()),
        (Box::new(move |s| s.particles[free].body = 0), format!("particles[{free}].body`: 0")),
        (Box::new(|s| s.bonds[0].kind = 3), "bonds[0].kind`: 3".into()),
        (Box::new(|s| s.bonds.push(s.bonds[1])), format!("bonds[{}]`", good.bonds.len())),
        (Box::new(|s| s.bodies[1].members[2] = s.bodies[0].members[0]), "bodies[1].members`".into()),
        (Box::new(move |s| s.bodies[0].members[0] = n + 1), format!("bodies[0].members`: {}", n + 1)),
        (Box::new(|s| s.particles[2].vel[1] = f64::NAN), "particles[2].vel`".into()),
        (Box::new(|s| s.bx.lengths[1] = 0.0), "box.ly`: 0".into()),
        (Box::new(|s| s.bx.shear_offset = s.bx.lengths[0]), "box.shear_offset`: 8".into()),
        (Box::new(|s| s.bond_types[0].k = -1.0), "backbone.k`: -1".into()),
    ];
    for (edit, expect) in cases {
        let mut state = good.clone();
        edit(&mut state);
        let e = System::from_state(state).unwrap_err().to_string();
        assert!(e.contains(&expect), "expected {expect:?} in: {e}");
    }
}
