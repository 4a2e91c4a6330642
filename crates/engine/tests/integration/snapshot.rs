//! Engine snapshots: a system (particles, bonds, rigid bodies, a sheared box) goes to plain
//! data, through JSON and back with the same bits, and inconsistent data is refused with the
//! offending field named; a simulation restored from its state continues bit for bit like the
//! one never stopped, unsheared, sheared and with a shear switched on live.

use crate::common;

use biofilm_engine::simulation::Shear;
use biofilm_engine::{Bond, NO_BODY, Settings, Simulation, SimulationState, System, SystemState};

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

/// Runs the mixed system (bonds excluded from the pair force, two rigid shells) 170 steps
/// under `shear`, switched to `live` at step 90 if given, with a bond added and one removed at
/// step 90; captures its state through JSON; runs both it and the simulation restored from
/// the text (given settings without shear) 130 steps more. Both must hold the same bits.
fn continue_and_restore(shear: Shear, live: Option<Shear>) {
    let (mut sys, dpd) = common::mixed_system(8.0, 21);
    sys.thermalize(1.0, 21);
    let settings =
        Settings { dt: 0.01, threads: 2, seed: 21, bonded_pairs_interact: false, shear, ..Settings::default() };
    let mut a = Simulation::new(sys, dpd.clone(), settings.clone()).unwrap();
    a.run(90).unwrap();
    if let Some(next) = live {
        a.set_shear(next).unwrap();
    }
    a.system.bonds.add(0, 100, 0).unwrap();
    a.system.bonds.remove(10, 11).unwrap();
    a.run(80).unwrap();
    let json = serde_json::to_string(&a.state()).unwrap();
    a.run(130).unwrap();
    let expect = live.unwrap_or(shear);
    let state: SimulationState = serde_json::from_str(&json).unwrap();
    assert_eq!((state.step, state.shear), (170, expect));
    assert_eq!(state.system.bx.shear_offset != 0.0, expect != Shear::None, "the capture's offset");
    let mut b = Simulation::from_state(state, dpd, Settings { shear: Shear::None, ..settings }).unwrap();
    assert_eq!(b.shear(), expect, "the restored simulation must run under the saved protocol");
    b.run(130).unwrap();
    assert_eq!(a.system.bx.is_sheared(), expect != Shear::None);
    assert_eq!(particle_bits(&a.system), particle_bits(&b.system), "the restored run diverged under {expect:?}");
    assert_eq!(serde_json::to_string(&a.system.bodies).unwrap(), serde_json::to_string(&b.system.bodies).unwrap());
    assert_eq!(a.system.bx, b.system.bx);
    assert_eq!(a.step(), b.step());
    assert_eq!(a.neighbour_list().rebuilds(), b.neighbour_list().rebuilds());
    assert_eq!(serde_json::to_string(&a.thermo()).unwrap(), serde_json::to_string(&b.thermo()).unwrap());
}

#[test]
fn restored_unsheared_run_continues_bit_identically() {
    continue_and_restore(Shear::None, None);
}

#[test]
fn restored_steady_sheared_run_continues_bit_identically() {
    continue_and_restore(Shear::Steady { rate: 0.5, start: 0.0 }, None);
}

/// The offset at the capture (t = 1.7) is 0.8 sin(1.05) Lz, not zero.
#[test]
fn restored_oscillatory_sheared_run_continues_bit_identically() {
    continue_and_restore(Shear::Oscillatory { amplitude: 0.8, omega: 0.7, start: 0.2 }, None);
}

/// The protocol switched on live at step 90 is part of the state.
#[test]
fn restored_run_keeps_a_shear_switched_on_live() {
    continue_and_restore(Shear::None, Some(Shear::Oscillatory { amplitude: 0.8, omega: 0.7, start: 0.9 }));
}
