//! `biofilm run` cut over ranks (issue 12), the ranks being threads here (CI runs the same
//! under `mpirun`): the small biofilm for 5 τ0 (crosslink windows every 0.5 τ0, checkpoints
//! every 2 τ0, samples every 0.1 τ0) in one process, on 3 ranks, and killed on 2 ranks after its first checkpoint
//! and resumed on 3. Rank 0 writes the files a one-process run writes: the same crosslink
//! events (tags and kinds exactly, times and lengths to 1e-9), the same N_pp and N_pb at every
//! sample, and T, P, R_g and the crosslink energy as written (six decimals) within one unit of
//! the last place (the forces are summed in other orders, and the round-off grows with the
//! chaotic dynamics, doubling about every 0.2 τ0: about 1e-9 by 5 τ0, so a last digit may
//! round the other way); a trajectory of as many bytes (the same frames and bonds). The other
//! ranks write nothing and return no summary.

use crate::common;

use biofilm_engine::domain::{Comm, ThreadComm};
use biofilm_model::config::Config;
use biofilm_model::dynamics::Decomposition;
use biofilm_model::files::{events, timeseries};
use biofilm_model::runner::{self, Summary};
use std::path::Path;

fn config() -> Config {
    let mut c = common::small(5);
    c.run.equilibration = 1.0;
    c.run.production = 4.0;
    c.run.checkpoint_every = 2.0;
    c.run.trajectory_every = 1.0;
    c.run.thermo_every = 0.1;
    c.run.threads = 1;
    c.crosslinks.attempt_frequency = 100.0;
    c
}

/// Runs `config` in `out` on `ranks` thread ranks; rank 0's result.
fn on_ranks(ranks: usize, config: &Config, out: &Path, resume: bool, stop_after: Option<u64>) -> Option<Summary> {
    let mut results = ThreadComm::run(ranks, |comm: &dyn Comm| {
        let d = Decomposition::Ranks { comm, grid: None };
        runner::run_on(d, config, out, resume, stop_after, &mut |_| {}).unwrap()
    });
    assert!(results[1..].iter().all(Option::is_none), "only rank 0 returns a summary");
    results.swap_remove(0)
}

/// The files of `b` against those of the one-process run `a`.
fn same_run(a: &Path, b: &Path) {
    let (ra, rb) =
        (timeseries::read(&a.join("timeseries.csv")).unwrap(), timeseries::read(&b.join("timeseries.csv")).unwrap());
    assert_eq!(ra.len(), rb.len(), "{}: samples", b.display());
    let mut worst = 0.0f64;
    let mut close = |x: f64, y: f64| {
        let d = (x - y).abs();
        worst = worst.max(d);
        d <= 1.01e-6
    };
    for (x, y) in ra.iter().zip(&rb) {
        assert_eq!((x.step, x.n_pp, x.n_pb, x.anchored_bacteria), (y.step, y.n_pp, y.n_pb, y.anchored_bacteria));
        for (u, v) in
            [(x.temperature, y.temperature), (x.pressure, y.pressure), (x.rg, y.rg), (x.e_crosslink, y.e_crosslink)]
        {
            assert!(close(u, v), "{}: step {}: {u} against {v}", b.display(), x.step);
        }
    }
    eprintln!("{}: {} samples, largest difference of T, P, R_g, E_CL as written {worst:.1e}", b.display(), ra.len());
    let (ea, eb) = (events::read(&a.join("events.csv")).unwrap(), events::read(&b.join("events.csv")).unwrap());
    assert_eq!(ea.len(), eb.len(), "{}: events", b.display());
    for (x, y) in ea.iter().zip(&eb) {
        assert_eq!((x.a, x.b, x.kind, x.channel), (y.a, y.b, y.kind, y.channel));
        assert!((x.time - y.time).abs() < 1e-9 && (x.length - y.length).abs() < 1e-9, "{x:?} against {y:?}");
    }
    let len = |d: &Path| std::fs::metadata(d.join("trajectory.gsd")).unwrap().len();
    assert_eq!(len(a), len(b), "{}: trajectory bytes", b.display());
}

#[test]
fn a_run_on_ranks_writes_what_one_process_writes_and_resumes_on_other_ranks() {
    let dir = common::fresh("run-on-ranks");
    let c = config();
    let (one, three, moved) = (dir.join("one"), dir.join("three"), dir.join("two-then-three"));
    let reference = runner::run(&c, &one, false, None, &mut |_| {}).unwrap().expect("finished");
    assert!(reference.events_created > 20, "the kinetics was active: {} crosslinks made", reference.events_created);

    let summary = on_ranks(3, &c, &three, false, None).expect("rank 0 finished");
    same_run(&one, &three);
    assert_eq!(summary.events_created, reference.events_created);
    let version: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(three.join("version.json")).unwrap()).unwrap();
    assert_eq!(version["ranks"], 3, "{version}");

    // Killed on 2 ranks 0.7 τ0 after the checkpoint at 2 τ0 (output written past it), resumed on 3.
    assert!(on_ranks(2, &c, &moved, false, Some(270)).is_none());
    assert!(moved.join("checkpoint.json").exists() && !moved.join("summary.json").exists());
    on_ranks(3, &c, &moved, true, None).expect("rank 0 finished");
    same_run(&one, &moved);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The accurate integration (`shardlow-midpoint`, bond substeps) on ranks: on 2 ranks, the
/// same files bit for bit with one and two threads per rank, and a run killed after its first
/// checkpoint and resumed on 2 ranks writes the uninterrupted run's files byte for byte.
#[test]
fn the_midpoint_sweep_with_substeps_on_ranks_reproduces_and_resumes() {
    let dir = common::fresh("midpoint-on-ranks");
    let mut c = config();
    c.run.integrator = biofilm_engine::Integrator::ShardlowMidpoint;
    c.run.dt = 0.025;
    c.run.bond_substeps = 4;
    c.run.skin = 0.45;
    let (two, threads, moved) = (dir.join("two"), dir.join("two-threads2"), dir.join("killed"));
    let summary = on_ranks(2, &c, &two, false, None).expect("rank 0 finished");
    assert!(summary.events_created > 20, "the kinetics was active: {} crosslinks made", summary.events_created);
    let mut c2 = c.clone();
    c2.run.threads = 2;
    on_ranks(2, &c2, &threads, false, None).expect("rank 0 finished");
    // Killed 0.7 τ0 after the checkpoint at 2 τ0.
    assert!(on_ranks(2, &c, &moved, false, Some(108)).is_none());
    assert!(moved.join("checkpoint.json").exists() && !moved.join("summary.json").exists());
    on_ranks(2, &c, &moved, true, None).expect("rank 0 finished");
    for other in [&threads, &moved] {
        for f in ["timeseries.csv", "events.csv", "trajectory.gsd"] {
            let (a, b) = (std::fs::read(two.join(f)).unwrap(), std::fs::read(other.join(f)).unwrap());
            assert!(a == b, "{}: {f} differs from the 2-rank run's", other.display());
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
