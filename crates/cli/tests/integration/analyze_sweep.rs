//! `biofilm analyze` on a sweep directory: a tiny r scan with two stiffnesses, fitted and
//! reported, and the report checked against the sweep's own tables.

use serde_json::Value;
use std::path::PathBuf;
use std::process::Command;

const SWEEP: &str = r#"
[sweep]
replicas = 1
seed = 5
[set]
"run.integrator" = "velocity-verlet"
"run.dt" = 0.01
"run.bond_substeps" = 1
"run.skin" = 0.3
"box.length" = 10.0
"bacteria.count" = 1
"polymers.chains" = 6
"polymers.length" = 20
"crosslinks.attempt_frequency" = 100.0
"crosslinks.tau_g" = 0.5
"run.equilibration" = 1.0
"run.production" = 10.0
"run.thermo_every" = 0.25
"run.trajectory_every" = 5.0
"run.checkpoint_every" = 5.0
[grid]
"crosslinks.k" = [3.0, 30.0]
"bacteria.sticky_fraction" = [0.0, 0.2, 0.5, 0.8, 1.0]
"#;

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("biofilm-analyze-sweep-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn biofilm(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_biofilm")).args(args).output().expect("biofilm runs")
}

#[test]
fn sweep_analysis_groups_fits_and_reports() {
    let dir = temp_dir("run");
    let spec = dir.join("sweep.in.toml");
    std::fs::write(&spec, SWEEP).unwrap();
    let out = dir.join("sweep");
    let o = biofilm(&["sweep", spec.to_str().unwrap(), "--out", out.to_str().unwrap(), "--quiet"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = biofilm(&["analyze", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let a = out.join("analysis");
    for f in ["report.md", "sweep-analysis.json", "x_of_r.png", "x_of_r.svg", "y_of_r.png"] {
        assert!(a.join(f).exists(), "{f} missing");
    }
    let json: Value = serde_json::from_str(&std::fs::read_to_string(a.join("sweep-analysis.json")).unwrap()).unwrap();
    let groups = json["groups"].as_array().unwrap();
    assert_eq!(groups.len(), 2, "one group per K_CL");
    assert_eq!(groups[0]["label"], "k_cl=3");
    // The group's points are the sweep's points.csv rows, in r order.
    let points = std::fs::read_to_string(out.join("points.csv")).unwrap();
    let header: Vec<&str> = points.lines().next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    for line in points.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let (k, r, x): (f64, f64, f64) =
            (f[col("k_cl")].parse().unwrap(), f[col("r")].parse().unwrap(), f[col("x")].parse().unwrap());
        let g = &groups[if k == 3.0 { 0 } else { 1 }];
        let p = g["points"].as_array().unwrap().iter().find(|p| p["r"].as_f64() == Some(r)).unwrap();
        assert_eq!(p["x"][0].as_f64(), Some(x));
        if r == 0.0 {
            assert_eq!(x, 1.0, "no sticky beads: every crosslink is p–p");
        }
    }
    // Each group has a fit (or says why not) and its claims; the report lists them.
    for g in groups {
        assert!(g["fit"].is_object() || g["fit_error"].is_string());
        assert!(!g["claims"].as_array().unwrap().is_empty());
    }
    let report = std::fs::read_to_string(a.join("report.md")).unwrap();
    assert!(report.contains("## Group 1: k_cl=30") && report.contains("x(r) falls as r grows"));
    // A sweep carried without its runs' events.csv (kept only on the machine that ran them)
    // analyses the same: the lifetimes come from each run's summary.json.
    for run in std::fs::read_dir(out.join("runs")).unwrap() {
        std::fs::remove_file(run.unwrap().path().join("events.csv")).unwrap();
    }
    let o = biofilm(&["analyze", out.to_str().unwrap(), "--out", dir.join("again").to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let again: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("again/sweep-analysis.json")).unwrap()).unwrap();
    assert_eq!(again["groups"], json["groups"]);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Cases that differ only in the crosslink's bond are separate groups: the `case` axis never
/// splits groups, so the bond must, or a harmonic and a confined scan at one K_CL would be fitted
/// as one.
#[test]
fn bonds_are_grouped_apart() {
    let dir = temp_dir("bonds");
    let spec = dir.join("sweep.in.toml");
    let text = SWEEP.replace("\"crosslinks.k\" = [3.0, 30.0]\n", "").replace("[0.0, 0.2, 0.5, 0.8, 1.0]", "[0.2, 0.8]")
        + "[[cases]]\n\"crosslinks.bond\" = \"harmonic\"\n[[cases]]\n\"crosslinks.bond\" = \"confined\"\n";
    std::fs::write(&spec, text).unwrap();
    let out = dir.join("sweep");
    // Not a terminal: no bar, but a line per finished run, the last counting all of them.
    let o = biofilm(&["sweep", spec.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let runs = std::fs::read_to_string(out.join("results.csv")).unwrap().lines().count() - 1;
    let stdout = String::from_utf8_lossy(&o.stdout);
    let lines: Vec<&str> = stdout.lines().filter(|l| l.contains(" finished: ")).collect();
    assert_eq!(lines.len(), runs, "{stdout}");
    assert!(lines[runs - 1].contains(&format!(" finished: {runs} of {runs} runs done, ")), "{stdout}");
    let points = std::fs::read_to_string(out.join("points.csv")).unwrap();
    let bonds: Vec<&str> = points.lines().skip(1).map(|l| l.split(',').nth(10).unwrap()).collect();
    assert_eq!(points.lines().next().unwrap().split(',').nth(10), Some("bond"));
    assert_eq!(bonds, ["harmonic", "harmonic", "confined", "confined"]);
    let o = biofilm(&["analyze", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let json: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("analysis/sweep-analysis.json")).unwrap()).unwrap();
    let labels: Vec<&str> = json["groups"].as_array().unwrap().iter().map(|g| g["label"].as_str().unwrap()).collect();
    assert_eq!(labels, ["bond=harmonic", "bond=confined"]);
    std::fs::remove_dir_all(&dir).unwrap();
}
