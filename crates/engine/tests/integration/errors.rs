//! Bad input is refused with a message that names the field and what is allowed; a blow-up
//! stops the run with the step and the particle.

use biofilm_engine::setup::FluidSpec;
use biofilm_engine::{BondType, DpdForce, EngineError, ParticleType, PeriodicBox, Settings, Simulation, System};

fn message(e: EngineError) -> String {
    e.to_string()
}

fn solvent_with(settings: Settings) -> Result<Simulation, EngineError> {
    let (sys, dpd) = FluidSpec::solvent(5.0, 1).build()?;
    Simulation::new(sys, dpd, settings)
}

#[test]
fn non_positive_time_step_is_refused() {
    for dt in [0.0, -0.01, f64::NAN] {
        let m = message(solvent_with(Settings { dt, ..Settings::default() }).err().expect("dt must be refused"));
        assert!(m.contains("`dt`") && m.contains("positive"), "{m}");
    }
}

#[test]
fn negative_friction_is_refused() {
    let mut dpd = DpdForce::new(1, 1.0, 1.0).unwrap();
    let m = message(dpd.set_pair(0, 0, 25.0, -1.0).unwrap_err());
    assert!(m.contains("gamma[0][0]") && m.contains("γ ≥ 0"), "{m}");
}

#[test]
fn box_shorter_than_two_cutoffs_is_refused() {
    let m = message(PeriodicBox::new([5.0, 1.5, 5.0], 2.0).unwrap_err());
    assert!(m.contains("box.ly") && m.contains("at least 2"), "{m}");
    // A box that fits the cutoff but not cutoff + skin names the skin.
    let bx = PeriodicBox::cubic(2.4, 2.0).unwrap();
    let sys = System::new(bx, vec![ParticleType { name: "S".into(), mass: 1.0 }]).unwrap();
    let m = message(Simulation::new(sys, DpdForce::new(1, 1.0, 1.0).unwrap(), Settings::default()).err().unwrap());
    assert!(m.contains("`skin`"), "{m}");
}

#[test]
fn a_box_too_large_for_the_cell_list_is_refused() {
    // Found with the `checkpoint` fuzz target (fuzz/regressions/checkpoint/): a checkpoint (or
    // a configuration) with a box of edge 10^15 made the neighbour list allocate ~10^45 cells,
    // which aborted the process; at 10^300 the allocation's size overflowed, a panic.
    let fluid = |l: f64| {
        let sys = System::new(PeriodicBox::cubic(l, 2.0).unwrap(), vec![ParticleType { name: "S".into(), mass: 1.0 }]);
        Simulation::new(sys.unwrap(), DpdForce::new(1, 1.0, 1.0).unwrap(), Settings::default())
    };
    for l in [1e3, 1e15, 1e300] {
        let m = message(fluid(l).err().expect("a huge box must be refused"));
        assert!(m.contains("`box`") && m.contains("at most 16777216 cells"), "{m}");
    }
    assert!(fluid(45.0).is_ok(), "the paper's box");
}

#[test]
fn unknown_particle_type_is_refused() {
    let (mut sys, _) = FluidSpec::solvent(5.0, 1).build().unwrap();
    let m = message(sys.type_index("Q").unwrap_err());
    assert!(m.contains("Q") && m.contains("\"S\"") && m.contains("\"P\""), "{m}");
    let m = message(sys.add_particle([1.0, 1.0, 1.0], 7).unwrap_err());
    assert!(m.contains("particle type") && m.contains("below 2"), "{m}");
}

#[test]
fn bad_mass_threads_lambda_and_bond_constants_are_refused() {
    let bx = PeriodicBox::cubic(5.0, 2.0).unwrap();
    let m = message(System::new(bx, vec![ParticleType { name: "S".into(), mass: 0.0 }]).unwrap_err());
    assert!(m.contains("types.S.mass"), "{m}");
    let m = message(solvent_with(Settings { threads: 0, ..Settings::default() }).err().unwrap());
    assert!(m.contains("`threads`"), "{m}");
    let m = message(solvent_with(Settings { lambda: 1.5, ..Settings::default() }).err().unwrap());
    assert!(m.contains("`lambda`") && m.contains("[0, 1]"), "{m}");
    let (mut sys, _) = FluidSpec::solvent(5.0, 1).build().unwrap();
    let m = message(sys.bonds.add_type("crosslink", BondType::harmonic(-3.0, 0.5)).unwrap_err());
    assert!(m.contains("crosslink.k"), "{m}");
    let m = message(sys.bonds.add(3, 3, 0).unwrap_err());
    assert!(m.contains("two different tags"), "{m}");
}

#[test]
fn a_particle_leaving_the_list_range_in_one_step_stops_the_run() {
    let mut sim = solvent_with(Settings::default()).unwrap();
    sim.run(10).unwrap();
    let i = sim.system.particles.index_of(42);
    // 1.5 rc in one step of 0.01, beyond cutoff + skin = 1.3 (0.8 rc would still be safe: the
    // list is rebuilt).
    sim.system.particles.vel[i] = [150.0, 0.0, 0.0];
    match sim.advance(false).unwrap_err() {
        EngineError::BlowUp { step, tag, what } => {
            assert_eq!((step, tag), (10, 42));
            assert!(what.contains("more than cutoff + skin"), "{what}");
        }
        e => panic!("unexpected error {e}"),
    }
}

#[test]
fn a_non_finite_velocity_stops_the_run() {
    let mut sim = solvent_with(Settings::default()).unwrap();
    let i = sim.system.particles.index_of(7);
    sim.system.particles.vel[i][1] = f64::NAN;
    let m = message(sim.run(3).unwrap_err());
    assert!(m.contains("step 0") && m.contains("tag 7") && m.contains("non-finite"), "{m}");
}
