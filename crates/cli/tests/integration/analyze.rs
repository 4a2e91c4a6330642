//! `biofilm analyze` end to end: a tiny run, analysed, and the analysis checked against the
//! run's own files.

use crate::common::{biofilm, temp_dir};
use serde_json::Value;
use std::path::Path;

const TINY: &str = r#"
[box]
length = 10.0
[bacteria]
count = 2
radius = 1.5
length = 2.0
beads = 150
sticky_fraction = 0.5
[polymers]
chains = 6
length = 20
[crosslinks]
tau_g = 0.5
[run]
integrator = "velocity-verlet"
dt = 0.01
bond_substeps = 1
skin = 0.3
equilibration = 1.0
production = 8.0
thermo_every = 0.1
trajectory_every = 1.0
checkpoint_every = 100.0
seed = 3
threads = 2
"#;

/// The rows of a CSV file as fields, without the header.
fn csv(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap().split(',').map(String::from).collect();
    (header, lines.map(|l| l.split(',').map(String::from).collect()).collect())
}

#[test]
fn analysis_of_a_tiny_run_agrees_with_its_files() {
    let dir = temp_dir("analyze", "run");
    let config = dir.join("tiny.toml");
    std::fs::write(&config, TINY).unwrap();
    let run = dir.join("run");
    let out = biofilm(&["run", config.to_str().unwrap(), "--out", run.to_str().unwrap(), "--quiet"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let out = biofilm(&["analyze", run.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));

    let analysis = run.join("analysis");
    let a: Value = serde_json::from_str(&std::fs::read_to_string(analysis.join("analysis.json")).unwrap()).unwrap();
    let (header, rows) = csv(&run.join("timeseries.csv"));
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    let last = rows.last().unwrap();
    let num = |v: &Value| v.as_f64().unwrap();

    // The network of the last frame (the last step, since trajectory_every divides the run) has
    // the crosslinks and anchored bacteria of the last time-series row.
    let net = &a["network"];
    assert_eq!(net["step"].as_u64().unwrap().to_string(), last[col("step")]);
    let s = &net["summary"];
    assert_eq!(s["crosslinks_pp"].as_u64().unwrap().to_string(), last[col("n_pp")]);
    assert_eq!(s["crosslinks_pb"].as_u64().unwrap().to_string(), last[col("n_pb")]);
    assert_eq!(s["anchored_bacteria"].as_u64().unwrap().to_string(), last[col("anchored_bacteria")]);
    assert_eq!((s["chains"].as_u64(), s["bacteria"].as_u64()), (Some(6), Some(2)));
    assert!(net["check"].as_str().unwrap().ends_with("(agrees)"));
    let largest = &s["largest"];
    assert!(largest["chains"].as_u64().unwrap() <= 6 && largest["bacteria"].as_u64().unwrap() <= 2);
    assert!(s["bridging_chains"].as_u64().unwrap() <= 6);

    // Lifetimes: every creation in events.csv is one crosslink of its channel or a flicker; the
    // living ones at the end are censored, and they are the crosslinks of the last frame.
    let (_, events) = csv(&run.join("events.csv"));
    let mut censored = 0;
    let channels = a["lifetimes"].as_array().unwrap();
    assert_eq!(channels.iter().map(|c| c["channel"].as_str().unwrap()).collect::<Vec<_>>(), ["pb", "pp"]);
    for c in channels {
        let channel = c["channel"].as_str().unwrap();
        let created = events.iter().filter(|e| e[1] == "Create" && e[2] == channel).count() as u64;
        let summary = &c["summary"];
        // Flickers (made and broken inside one window, never seen by the dynamics) are apart.
        let lived = summary["crosslinks"].as_u64().unwrap();
        assert_eq!(lived + c["flickers"].as_u64().unwrap(), created, "{channel}");
        assert_eq!(summary["breaks"].as_u64().unwrap() + summary["censored"].as_u64().unwrap(), lived);
        censored += summary["censored"].as_u64().unwrap();
        let table = analysis.join(c["survival_table"].as_str().unwrap());
        let (h, curve) = csv(&table);
        assert_eq!(h, ["t", "survival", "stderr", "at_risk", "breaks"]);
        assert_eq!(curve[0][1], "1");
    }
    let n_links: u64 = last[col("n_pp")].parse::<u64>().unwrap() + last[col("n_pb")].parse::<u64>().unwrap();
    assert_eq!(censored, n_links);

    // Plateau values: x + y = 1, and N_pp within the range of its series.
    let plateau = |name: &str| a["plateau"].as_array().unwrap().iter().find(|r| r["name"] == name).unwrap().clone();
    assert!((num(&plateau("x")["mean"]) + num(&plateau("y")["mean"]) - 1.0).abs() < 1e-5);
    let n_pp: Vec<f64> = rows.iter().map(|r| r[col("n_pp")].parse().unwrap()).collect();
    let m = num(&plateau("n_pp")["mean"]);
    assert!(n_pp.iter().any(|&v| v <= m) && n_pp.iter().any(|&v| v >= m));
    assert!(num(&plateau("n_pp")["stderr"]) >= 0.0);

    for f in ["report.md", "crosslinks.png", "crosslinks.svg", "rg.png", "rg.svg", "survival.png", "survival.svg"] {
        assert!(std::fs::metadata(analysis.join(f)).unwrap().len() > 0, "{f}");
    }
    let report = std::fs::read_to_string(analysis.join("report.md")).unwrap();
    assert!(report.contains("![Crosslink numbers") && report.contains("## Network"));
    assert!(std::fs::read_dir(&analysis).unwrap().all(|e| !e.unwrap().file_name().to_string_lossy().contains("tmp")));
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn non_run_directories_and_bad_sweeps_are_refused() {
    let dir = temp_dir("analyze", "refuse");
    let out = biofilm(&["analyze", dir.to_str().unwrap()]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("not a run directory"));
    // A sweep directory is analysed as a sweep: its sweep.toml must be valid.
    std::fs::write(dir.join("sweep.toml"), "[sweep]\nreplicas = 0\n").unwrap();
    let out = biofilm(&["analyze", dir.to_str().unwrap()]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("sweep.replicas"));
    std::fs::remove_dir_all(dir).unwrap();
}
