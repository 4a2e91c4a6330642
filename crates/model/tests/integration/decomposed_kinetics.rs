//! The crosslink kinetics as one global process over a decomposed run (issue 12): a small
//! biofilm (two bacteria, eight chains, box 12) cut over 3 thread ranks, with the SSA window
//! every τ_G = 0.25 (ν = 100 per τ0, for many events) drawn from candidates and links gathered
//! from every rank, makes and breaks the same crosslinks (tags and kinds exactly) window by
//! window as the one-process run. Their lengths and SSA times agree within 1e-9 (the forces are
//! summed in another order; measured at most 3e-12). After 10 windows (250 steps) positions and
//! velocities agree within 1e-8 (measured 7.6e-10: round-off grown by the chaotic dynamics,
//! which doubles it about every 0.2 τ0 here); one event applied differently would show as a
//! difference of order 0.01–1.

use crate::common;

use biofilm_engine::domain::{Comm, ThreadComm};
use biofilm_model::biofilm::Biofilm;
use biofilm_model::builder;
use biofilm_model::config::Config;
use biofilm_model::dynamics::{Decomposition, Dynamics};
use biofilm_model::kinetics::Event;

/// [`common::small`] with many events: ν = 100 per τ0 every τ_G = 0.25, on one thread per rank.
fn small() -> Config {
    let mut c = common::small(9);
    c.crosslinks.tau_g = 0.25;
    c.crosslinks.attempt_frequency = 100.0;
    c.run.threads = 1;
    c
}

#[test]
fn the_kinetics_draws_the_one_process_events_on_a_decomposed_run() {
    let c = small();
    let mut one = Biofilm::new(&c, builder::build(&c).unwrap()).unwrap();
    let mut reference: Vec<Vec<Event>> = Vec::new();
    for _ in 0..10 {
        one.sim.run(25).unwrap();
        reference.push(one.update_crosslinks());
    }
    let mut out = ThreadComm::run(3, |comm: &dyn Comm| {
        // Every rank builds the same biofilm (the builder is deterministic) and takes its domain.
        let decomposition = Decomposition::Ranks { comm, grid: None };
        let mut bio = Biofilm::new_on(&c, builder::build(&c).unwrap(), decomposition).unwrap();
        let mut windows = Vec::new();
        for _ in 0..10 {
            bio.sim.run(25).unwrap();
            windows.push(bio.update_crosslinks());
        }
        let Dynamics::Ranks(d) = &bio.sim else { panic!("not on ranks") };
        (windows, bio.sim.system().into_owned().particles, d.grid().dims)
    });
    let (windows, p, dims) = out.swap_remove(0);
    assert_eq!(dims, [1, 1, 3]);
    let made: usize = reference.iter().map(Vec::len).sum();
    assert!(made > 10, "the kinetics was active: {made} events");
    for (w, (a, b)) in windows.iter().zip(&reference).enumerate() {
        let key = |e: &Event| (e.a, e.b, format!("{:?}", e.kind));
        assert_eq!(a.iter().map(key).collect::<Vec<_>>(), b.iter().map(key).collect::<Vec<_>>(), "window {w}");
        for (x, y) in a.iter().zip(b) {
            // Lengths, and the SSA times drawn from rates that depend on them, to round-off.
            assert!((x.length - y.length).abs() < 1e-9, "window {w}: {x:?} against {y:?}");
            assert!((x.offset - y.offset).abs() < 1e-9, "window {w}: {x:?} against {y:?}");
        }
    }
    let q = &one.sim.system().particles;
    let bx = &one.sim.system().bx;
    let mut worst = 0.0f64;
    for t in 0..q.len() as u32 {
        let (i, j) = (p.index_of(t), q.index_of(t));
        let d = bx.minimum_image(std::array::from_fn(|k| p.pos[i][k] - q.pos[j][k]));
        for k in 0..3 {
            worst = worst.max(d[k].abs()).max((p.vel[i][k] - q.vel[j][k]).abs());
        }
    }
    eprintln!("{made} events over 10 windows on 3 ranks; largest |Δr|, |Δv| = {worst:.1e}");
    assert!(worst < 1e-8, "{worst:e}");
}
