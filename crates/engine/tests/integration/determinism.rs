//! Exact reproducibility and momentum conservation with every interaction present: DPD pairs,
//! bonds (with bonded pairs excluded from the pair force, bonds added and removed mid-run) and
//! rigid bodies.

use crate::common;

use biofilm_engine::Simulation;
use biofilm_engine::thermo::total_momentum;

fn run_with_topology_changes(threads: usize) -> Simulation {
    let mut sim = common::everything(8.0, threads, 11);
    sim.run(150).unwrap();
    // A bond between the first beads of the two chains, and one backbone bond removed.
    sim.system.bonds.add(0, 100, 0).unwrap();
    sim.system.bonds.remove(10, 11).unwrap();
    sim.run(150).unwrap();
    sim
}

#[test]
fn same_trajectory_on_one_and_two_threads() {
    let a = run_with_topology_changes(1);
    let b = run_with_topology_changes(2);
    assert!(a.neighbour_list().rebuilds() > 10, "the run must cross many rebuilds and re-sorts");
    assert_eq!(common::snapshot(&a), common::snapshot(&b), "trajectories differ between 1 and 2 threads");
    let (ta, tb) = (a.thermo(), b.thermo());
    assert_eq!(ta.pressure().to_bits(), tb.pressure().to_bits());
}

#[test]
fn total_momentum_is_conserved_to_round_off() {
    let mut sim = common::everything(8.0, 2, 5);
    let p0 = total_momentum(&sim.system);
    let n = sim.system.particles.len() as f64;
    for _ in 0..10 {
        sim.run(100).unwrap();
        let p = total_momentum(&sim.system);
        for k in 0..3 {
            // Round-off: about 1e-16 per particle and step, accumulating as a random walk.
            let bound = 1e-16 * (n * 1000.0).sqrt() * 100.0;
            assert!((p[k] - p0[k]).abs() < bound, "momentum drifted from {p0:?} to {p:?} (bound {bound:e})");
        }
    }
}

/// The start-up timing of the SIMD paths picks the fastest it timed, on every path the CPU has,
/// and leaves no trace in the state: one neighbour-list build, as before it existed.
#[test]
fn kernels_are_chosen_by_timing_and_change_nothing() {
    use biofilm_engine::cpu::{self, Choice, Simd};
    let sim = common::everything(8.0, 2, 5);
    let k = sim.kernels();
    if cpu::forced().is_some() {
        assert_eq!(k.choice, Choice::Environment);
        return;
    }
    assert_eq!(k.choice, Choice::Measured);
    let timed = |t: &[(Simd, f64)]| t.iter().map(|x| x.0).collect::<Vec<_>>();
    assert_eq!(timed(&k.pair_s), cpu::available());
    assert_eq!(timed(&k.neighbour_s), cpu::available());
    let fastest = |t: &[(Simd, f64)]| t.iter().min_by(|a, b| a.1.total_cmp(&b.1)).unwrap().0;
    assert_eq!((k.pair, k.neighbour), (fastest(&k.pair_s), fastest(&k.neighbour_s)));
    assert_eq!(sim.neighbour_list().rebuilds(), 1);
}
