//! A sweep killed mid-way (one point finished, the other's runs stopped part-way) and rerun ends
//! with the same results tables as a sweep that ran without a break.

use crate::common;

use biofilm_model::files::sweep_tables::{Points, Results};
use biofilm_model::sweep::{self, RunOptions, Sweep, SweepEvent};
use std::fs;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use crate::common::SMALL_SWEEP as SPEC;

fn fresh(name: &str) -> PathBuf {
    common::fresh(&format!("sweep-test-{name}"))
}

/// `results.csv` without its last column (the wall time, which differs between sittings).
fn results_without_wall(dir: &Path) -> Vec<String> {
    let text = fs::read_to_string(dir.join("results.csv")).unwrap();
    text.lines().map(|l| l.rsplit_once(',').unwrap().0.to_string()).collect()
}

/// A subset of the points runs those alone and tabulates what has finished.
#[test]
fn a_subset_of_points_runs_alone_and_is_tabulated() {
    let s = Sweep::from_toml(&SPEC.replace("replicas = 2", "replicas = 1"), Path::new(".")).unwrap();
    let dir = fresh("subset");
    let opts = RunOptions { jobs: 1, subset: Some(vec![1]), ..RunOptions::default() };
    sweep::run(&s, &dir, &opts, &|_| {}).unwrap();
    assert!(!dir.join("runs/p0000-r00").exists(), "point 0 ran");
    let rows = results_without_wall(&dir);
    assert_eq!(rows.len(), 2, "{rows:?}");
    assert!(rows[1].starts_with("1,0,"), "{}", rows[1]);
    assert_eq!(fs::read_to_string(dir.join("points.csv")).unwrap().lines().count(), 2);
    fs::remove_dir_all(dir).unwrap();
}

#[test]
fn killed_sweep_reruns_to_the_same_results() {
    let s = Sweep::from_toml(SPEC, Path::new(".")).unwrap();
    let quiet = |_: SweepEvent| {};
    let whole = fresh("whole");
    sweep::run(&s, &whole, &RunOptions { jobs: 2, ..RunOptions::default() }, &quiet).unwrap();

    let broken = fresh("broken");
    // Point 1 alone, as a SLURM task would: no tables are written.
    sweep::run(&s, &broken, &RunOptions { only_point: Some(1), jobs: 2, ..RunOptions::default() }, &quiet).unwrap();
    assert!(!broken.join("results.csv").exists());
    // Then everything, killed after 700 of the 1100 steps of each remaining run.
    sweep::run(&s, &broken, &RunOptions { jobs: 2, stop_after: Some(700), ..RunOptions::default() }, &quiet).unwrap();
    assert_eq!(results_without_wall(&broken).len(), 3, "header and point 1's two replicas");
    assert!(broken.join("runs/p0000-r00/checkpoint.json").exists());
    assert!(!broken.join("runs/p0000-r00/summary.json").exists());
    // The rerun resumes point 0 from its checkpoints and skips point 1.
    let finished = Mutex::new(Vec::new());
    let events = |e: SweepEvent| {
        if let SweepEvent::Finished(p, r) = e {
            finished.lock().unwrap().push((p, r));
        }
    };
    sweep::run(&s, &broken, &RunOptions { jobs: 1, ..RunOptions::default() }, &events).unwrap();
    assert_eq!(finished.into_inner().unwrap(), [(0, 0), (0, 1)]);

    assert_eq!(results_without_wall(&broken), results_without_wall(&whole));
    assert_eq!(
        fs::read_to_string(broken.join("points.csv")).unwrap(),
        fs::read_to_string(whole.join("points.csv")).unwrap()
    );
    let rows = results_without_wall(&whole);
    assert_eq!(rows.len(), 5);
    assert!(rows[0].starts_with("point,replica,seed,bacteria.sticky_fraction,r,e_pp"), "{}", rows[0]);
    assert!(rows[3].starts_with("1,0,"), "{}", rows[3]);
    // Each point's drift is the mean of its replicas' changes; two replicas are too few for a
    // verdict.
    let results = Results::parse("results.csv", &fs::read_to_string(whole.join("results.csv")).unwrap()).unwrap();
    let points = Points::read(&whole.join("points.csv")).unwrap();
    for p in &points.rows {
        let changes: Vec<[f64; 2]> = results.rows.iter().filter(|r| r.point == p.point).map(|r| r.changes).collect();
        assert_eq!(changes.len(), 2);
        for k in 0..2 {
            assert!(changes.iter().all(|c| c[k].is_finite()), "{changes:?}");
            assert!((p.drift[k].mean - (changes[0][k] + changes[1][k]) / 2.0).abs() < 1e-12, "{:?}", p.drift);
            assert!(p.drift[k].p_value.is_nan());
        }
        assert_eq!(p.steady(), None);
    }
    assert!(
        fs::read_to_string(whole.join("points.csv"))
            .unwrap()
            .lines()
            .all(|l| l.ends_with(",untested") || l.ends_with(",steady_point"))
    );

    // A different sweep may not reuse the directory.
    let other = Sweep::from_toml(&SPEC.replace("replicas = 2", "replicas = 3"), Path::new(".")).unwrap();
    let e = sweep::run(&other, &whole, &RunOptions::default(), &quiet).unwrap_err().to_string();
    assert!(e.contains("different sweep"), "{e}");
    // The base is compared as parameters: another version's wording (here, no comments at all)
    // continues the sweep, a changed value does not.
    let base_path = whole.join("base.toml");
    let documented = fs::read_to_string(&base_path).unwrap();
    let bare: String =
        documented.lines().map(|l| l.split('#').next().unwrap().trim_end()).map(|l| format!("{l}\n")).collect();
    assert_ne!(bare, documented);
    fs::write(&base_path, &bare).unwrap();
    sweep::prepare(&s, &whole).unwrap();
    let changed: String =
        bare.lines().map(|l| if l.starts_with("dt = ") { "dt = 0.005\n".into() } else { format!("{l}\n") }).collect();
    assert_ne!(changed, bare);
    fs::write(&base_path, changed).unwrap();
    let e = sweep::prepare(&s, &whole).unwrap_err().to_string();
    assert!(e.contains("different sweep") && e.contains("run.dt: 0.01 here, 0.005 there"), "{e}");
    fs::write(&base_path, documented).unwrap();
    // The directory is self-contained: its own sweep.toml describes the same sweep.
    let again = Sweep::from_file(&whole.join("sweep.toml")).unwrap();
    sweep::prepare(&again, &whole).unwrap();
    assert_eq!(sweep::collect(&again, &whole).unwrap(), 4);
    // A base stored by a version before run.integrator and run.bond_substeps existed ran
    // velocity Verlet without substeps: a base of today's defaults (the long step) is refused,
    // naming both keys, instead of running the sweep's remaining runs otherwise.
    let long_step: String = SPEC
        .lines()
        .filter(|l| {
            ![
                "\"run.integrator\"",
                "\"run.dt\"",
                "\"run.bond_substeps\"",
                "\"run.skin\"",
                "\"run.thermo_every\"",
                "\"crosslinks.tau_g\"",
            ]
            .iter()
            .any(|k| l.starts_with(k))
        })
        .map(|l| format!("{l}\n"))
        .collect();
    let s = Sweep::from_toml(&long_step, Path::new(".")).unwrap();
    let legacy = fresh("legacy");
    sweep::prepare(&s, &legacy).unwrap();
    let base_path = legacy.join("base.toml");
    let documented = fs::read_to_string(&base_path).unwrap();
    let older: String = documented
        .lines()
        .filter(|l| !l.starts_with("integrator =") && !l.starts_with("bond_substeps ="))
        .map(|l| format!("{l}\n"))
        .collect();
    assert_eq!(older.lines().count() + 2, documented.lines().count());
    fs::write(&base_path, older).unwrap();
    let e = sweep::prepare(&s, &legacy).unwrap_err().to_string();
    assert!(e.contains("run.integrator: \"shardlow-midpoint\" here, \"velocity-verlet\" there"), "{e}");
    assert!(e.contains("run.bond_substeps: 8 here, 1 there"), "{e}");
    for d in [whole, broken, legacy] {
        fs::remove_dir_all(d).unwrap();
    }
}

#[test]
fn rheology_sweep_tabulates_moduli_per_point() {
    // Two stiffnesses, one frequency, two replicas; each run is a `biofilm rheo` measurement.
    let spec = r#"
[sweep]
replicas = 2
seed = 9
[set]
"box.length" = 10.0
"bacteria.count" = 1
"polymers.chains" = 4
"polymers.length" = 20
[grid]
"crosslinks.k" = [3.0, 300.0]
[rheo]
mode = "frequency"
omegas = [4.0]
amplitude = 0.1
cycles = 3
discard_cycles = 1
equilibration = 1.0
"#;
    let s = Sweep::from_toml(spec, Path::new(".")).unwrap();
    let dir = fresh("rheo");
    sweep::run(&s, &dir, &RunOptions { jobs: 2, ..RunOptions::default() }, &|_: SweepEvent| {}).unwrap();
    let results = fs::read_to_string(dir.join("results.csv")).unwrap();
    let lines: Vec<&str> = results.lines().collect();
    assert_eq!(lines.len(), 5, "header and one row per run:\n{results}");
    assert!(
        lines[0].starts_with("point,replica,seed,crosslinks.k,r,") && lines[0].contains(",omega,gamma0,g_storage,")
    );
    // The per-point table averages the two replicas' G″ (the column after g_storage_err).
    let points = fs::read_to_string(dir.join("points.csv")).unwrap();
    let header: Vec<&str> = points.lines().next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let loss = |line: &str| line.split(',').nth(col("g_loss")).unwrap().parse::<f64>().unwrap();
    let runs: Vec<f64> = lines[1..3]
        .iter()
        .map(|l| {
            let h: Vec<&str> = lines[0].split(',').collect();
            l.split(',').nth(h.iter().position(|c| *c == "g_loss").unwrap()).unwrap().parse().unwrap()
        })
        .collect();
    let row0 = points.lines().nth(1).unwrap();
    assert!((loss(row0) - (runs[0] + runs[1]) / 2.0).abs() < 1e-9, "{row0}");
    assert!(loss(row0) > 0.0, "a sheared fluid dissipates: G″ > 0");
    // A bad protocol is refused before anything runs.
    let bad = Sweep::from_toml(&spec.replace("omegas = [4.0]", "omegas = [-1.0]"), Path::new("."));
    assert!(format!("{:#}", bad.unwrap_err()).contains("omegas"));
    fs::remove_dir_all(dir).unwrap();
}
