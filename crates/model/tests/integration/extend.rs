//! A finished run continued to a longer production (`biofilm run --resume DIR --production T`,
//! or a sweep whose `run.production` grew) writes exactly what the longer run writes from the
//! start: its old end (12 τ0) is a multiple of `run.checkpoint_every`, a step at which the longer
//! run checkpoints (and so re-sorts) too, and a finished run ends with a checkpoint of that step.

use crate::common;

use biofilm_model::config::Config;
use biofilm_model::runner;
use biofilm_model::sweep::{self, RunOptions, Sweep, SweepEvent};
use std::fs;
use std::path::Path;

fn config(production: f64) -> Config {
    let mut c = common::small(7);
    c.run.equilibration = 2.0;
    c.run.production = production;
    c.run.checkpoint_every = 2.0;
    c.run.trajectory_every = 2.0;
    c.run.thermo_every = 0.25;
    c.run.threads = 1;
    c
}

fn same_files(a: &Path, b: &Path) {
    for f in ["timeseries.csv", "events.csv", "trajectory.gsd"] {
        assert!(fs::read(a.join(f)).unwrap() == fs::read(b.join(f)).unwrap(), "{f} differs");
    }
}

#[test]
fn a_finished_run_continued_writes_what_the_longer_run_writes() {
    let dir = common::fresh("extend");
    let (short, long) = (dir.join("short"), dir.join("long"));
    let mut quiet = |_: runner::Report| {};
    let first = runner::run(&config(10.0), &short, false, None, &mut quiet).unwrap().expect("finished");
    assert_eq!(first.steps, 1200);
    // A production shorter than the run reached is refused, and nothing is touched.
    let e = runner::extend(&config(10.0), &short, 4.0).unwrap_err().to_string();
    assert!(e.contains("allowed: at least 10.0000 τ0"), "{e}");
    assert!(short.join("summary.json").exists());

    let longer = runner::extend(&config(10.0), &short, 20.0).unwrap();
    assert!(!short.join("summary.json").exists(), "the old summary would make the run look finished");
    let written = Config::from_toml(&fs::read_to_string(short.join("config.toml")).unwrap()).unwrap();
    assert_eq!(written, longer);
    let continued = runner::run(&longer, &short, true, None, &mut quiet).unwrap().expect("finished");
    let reference = runner::run(&config(20.0), &long, false, None, &mut quiet).unwrap().expect("finished");
    same_files(&short, &long);
    assert_eq!(continued.steps, 2200);
    assert_eq!(continued.events_created, reference.events_created);
    fs::remove_dir_all(&dir).unwrap();
}

/// [`common::SMALL_SWEEP`] with one replica and 6 τ0 of production.
fn spec() -> String {
    common::SMALL_SWEEP
        .replace("replicas = 2", "replicas = 1")
        .replace("\"run.production\" = 10.0", "\"run.production\" = 6.0")
        .replace("\"run.trajectory_every\" = 5.0", "\"run.trajectory_every\" = 2.0")
}

/// A sweep rerun with a longer production continues every run; any other change, or a shorter
/// production, is refused.
#[test]
fn a_sweep_lengthened_continues_its_runs() {
    let dir = common::fresh("extend-sweep");
    let opts = RunOptions { jobs: 1, ..RunOptions::default() };
    let short = Sweep::from_toml(&spec(), Path::new(".")).unwrap();
    sweep::run(&short, &dir, &opts, &|_| {}).unwrap();
    let rows = |d: &Path| timeseries_rows(&d.join("runs/p0001-r00"));
    assert_eq!(rows(&dir), 28);
    let long =
        Sweep::from_toml(&spec().replace("\"run.production\" = 6.0", "\"run.production\" = 10.0"), Path::new("."));
    let long = long.unwrap();
    let jobs = long.jobs(&dir, None).unwrap();
    assert!(jobs.iter().all(|j| !long.is_finished(j)), "runs of the shorter sweep count as finished");
    // One run kept its tables alone (as a sweep directory committed without its checkpoints):
    // it cannot continue, and starts again from step 0.
    fs::remove_file(dir.join("runs/p0000-r00/checkpoint.json")).unwrap();
    let restarted = std::sync::Mutex::new(Vec::new());
    let report = |e: SweepEvent| {
        if let SweepEvent::Restarted(p, r) = e {
            restarted.lock().unwrap().push((p, r));
        }
    };
    sweep::run(&long, &dir, &opts, &report).unwrap();
    assert_eq!(*restarted.lock().unwrap(), [(0, 0)]);
    assert!(jobs.iter().all(|j| long.is_finished(j)));
    assert_eq!(rows(&dir), 44);
    // A fresh sweep of the longer production writes the same time series (to its printed
    // digits: the old end, 7 τ0, is no multiple of checkpoint_every, so the continued runs took
    // one re-sort the fresh ones did not, and differ from them by round-off grown over 4 τ0).
    let fresh = common::fresh("extend-sweep-fresh");
    sweep::run(&long, &fresh, &opts, &|_| {}).unwrap();
    for j in &jobs {
        let name = j.dir.file_name().unwrap();
        let a = fs::read(j.dir.join("timeseries.csv")).unwrap();
        assert!(a == fs::read(fresh.join("runs").join(name).join("timeseries.csv")).unwrap(), "{name:?}");
    }
    // The one-replica path (`--point K --replica R`, what a Slurm array task runs) hears of the
    // runs that must start again too: lengthened to 12, with another run's checkpoint gone.
    let longer = spec().replace("\"run.production\" = 6.0", "\"run.production\" = 12.0");
    let longer = Sweep::from_toml(&longer, Path::new(".")).unwrap();
    fs::remove_file(dir.join("runs/p0000-r00/checkpoint.json")).unwrap();
    let mut heard = Vec::new();
    let whole = biofilm_model::dynamics::Decomposition::Whole;
    assert!(sweep::run_replica_on(&longer, &dir, 1, 0, whole, &mut |p, r| heard.push((p, r))).unwrap());
    assert_eq!(heard, [(0, 0)]);
    assert_eq!(rows(&dir), 52);
    // Against the lengthened sweep (production 10): a shorter production, or another seed.
    let lengthened = spec().replace("\"run.production\" = 6.0", "\"run.production\" = 10.0");
    for (from, to) in [("\"run.production\" = 10.0", "\"run.production\" = 8.0"), ("seed = 3", "seed = 4")] {
        assert!(lengthened.contains(from), "{from}");
        let other = Sweep::from_toml(&lengthened.replace(from, to), Path::new(".")).unwrap();
        let e = sweep::run(&other, &dir, &opts, &|_| {}).unwrap_err().to_string();
        assert!(e.contains("holds a different sweep"), "{e}");
    }
    fs::remove_dir_all(&dir).unwrap();
    fs::remove_dir_all(&fresh).unwrap();
}

fn timeseries_rows(run: &Path) -> usize {
    fs::read_to_string(run.join("timeseries.csv")).unwrap().lines().count() - 1
}
