//! `biofilm rheo` killed part-way (during an equilibration, under shear, between replicas) and
//! rerun on the same directory finishes with exactly the tables of a measurement never
//! interrupted; a different measurement in that directory is refused.

use crate::common;

use biofilm_model::config::Config;
use biofilm_model::rheo::{self, Mode, Protocol};
use std::path::{Path, PathBuf};

fn config() -> Config {
    let mut c = Config { run: biofilm_model::config::Run::classic(), ..Config::default() };
    c.bx.length = 10.0;
    c.bacteria.count = 1;
    c.polymers.chains = 4;
    c.polymers.length = 12;
    c.crosslinks.tau_g = 0.5;
    c.run.checkpoint_every = 1.5;
    c.run.threads = 2;
    c
}

fn fresh(name: &str) -> PathBuf {
    common::fresh(&format!("rheo-resume-{name}"))
}

/// Every table and series of `dir` (the summary without its wall time), by name.
fn outputs(dir: &Path) -> Vec<(String, String)> {
    let mut files: Vec<(String, String)> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "csv" || x == "json") && !p.ends_with("version.json"))
        .map(|p| {
            let mut text = std::fs::read_to_string(&p).unwrap();
            if p.ends_with("summary.json") {
                let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
                v["wall_s"] = serde_json::Value::Null;
                text = v.to_string();
            }
            (p.file_name().unwrap().to_string_lossy().into_owned(), text)
        })
        .collect();
    files.sort();
    files
}

/// Runs `protocol` straight through and, in another directory, stopped after each of `stops`
/// steps (counted per process) and rerun; both must write the same files.
fn killed_and_rerun_matches(name: &str, protocol: &Protocol, stops: &[u64]) {
    let config = config();
    let (straight, broken) = (fresh(&format!("{name}-straight")), fresh(&format!("{name}-broken")));
    rheo::run(&config, protocol, &straight, None).unwrap().expect("finishes");
    for &stop in stops {
        assert!(rheo::run(&config, protocol, &broken, Some(stop)).unwrap().is_none(), "finished within {stop} steps");
    }
    let left = std::fs::read_dir(&broken)
        .unwrap()
        .filter(|e| e.as_ref().unwrap().path().to_string_lossy().contains("checkpoint"))
        .count();
    assert!(left > 0, "no checkpoint was left by the interrupted process");
    rheo::run(&config, protocol, &broken, None).unwrap().expect("finishes");
    let (a, b) = (outputs(&straight), outputs(&broken));
    assert_eq!(a.iter().map(|f| &f.0).collect::<Vec<_>>(), b.iter().map(|f| &f.0).collect::<Vec<_>>());
    for ((file, x), (_, y)) in a.iter().zip(&b) {
        assert!(x == y, "{file} differs after the interrupted measurement was continued");
    }
    assert!(
        !b.iter().any(|f| f.0.contains("checkpoint")),
        "checkpoints left behind: {:?}",
        b.iter().map(|f| &f.0).collect::<Vec<_>>()
    );
    std::fs::remove_dir_all(&straight).unwrap();
    std::fs::remove_dir_all(&broken).unwrap();
}

/// Frequency sweep, two ω × two replicas. Each unit: 200 equilibration steps, then 3 cycles
/// (ω = 4: 471 steps; ω = 8: 236 steps); checkpoints every 150 steps. The first process stops
/// before any checkpoint (120 steps), the second at step 520 of the first unit (under shear),
/// the third continues it from 450 under shear, finishes it and stops inside the second unit,
/// the fourth stops inside the third unit's equilibration, which the last one continues.
#[test]
fn oscillatory_measurement_continues_bit_for_bit() {
    let protocol = Protocol {
        mode: Mode::Frequency,
        omegas: vec![4.0, 8.0],
        amplitude: 0.1,
        cycles: 3,
        discard_cycles: 1,
        replicas: 2,
        equilibration: 2.0,
        ..Protocol::default()
    };
    killed_and_rerun_matches("osc", &protocol, &[120, 520, 700, 400]);
}

/// Green–Kubo, two replicas of 4 blocks over 6 τ0 (100 + 600 steps each): stopped inside a
/// block of the first replica (430, continued from step 300), then inside the second (600).
#[test]
fn green_kubo_measurement_continues_bit_for_bit() {
    let protocol = Protocol {
        mode: Mode::GreenKubo,
        omegas: vec![1.0],
        replicas: 2,
        equilibration: 1.0,
        duration: 6.0,
        gk_blocks: 4,
        gk_t_max: 1.0,
        ..Protocol::default()
    };
    killed_and_rerun_matches("gk", &protocol, &[430, 600]);
}

#[test]
fn a_different_measurement_in_the_directory_is_refused() {
    let config = config();
    let dir = fresh("refuse");
    let protocol =
        Protocol { omegas: vec![8.0], cycles: 3, discard_cycles: 1, equilibration: 0.5, ..Protocol::default() };
    assert!(rheo::run(&config, &protocol, &dir, Some(10)).unwrap().is_none());
    let other = Protocol { amplitude: 0.2, ..protocol };
    let err = rheo::run(&config, &other, &dir, None).unwrap_err().to_string();
    assert!(err.contains("different measurement") && err.contains("protocol.toml"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}
