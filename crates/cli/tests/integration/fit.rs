//! `biofilm fit two-channel` end to end: a synthetic sweep table in, JSON (and a plot) out.

use biofilm_analysis::fit::two_channel_x;
use std::path::PathBuf;
use std::process::Command;

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("biofilm-cli-fit-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A sweep-like table from the model (α = 2.5, β = 0.8, r0 = 1.2; E_pp = E_pb = 4 and
/// E_pp = 3, E_pb = 5) with two replicas at x ± δ per point: their mean is the model exactly and
/// their scatter gives the error δ.
fn sweep_table() -> String {
    let mut s = String::from("point,replica,seed,bacteria.sticky_fraction,r,e_pp,e_pb,k_cl,x,x_err,y,y_err\n");
    let mut point = 0;
    for (pp, pb) in [(4.0, 4.0), (3.0, 5.0)] {
        for i in 0..=10 {
            let r = i as f64 / 10.0;
            let x = two_channel_x(2.5, 0.8, 1.2, pp, pb, r);
            let d = if i == 0 { 0.0 } else { 0.004f64.min(x / 2.0) };
            for (rep, xr) in [x + d, x - d].into_iter().enumerate() {
                s += &format!("{point},{rep},{},{r},{r},{pp},{pb},30,{xr},0.01,{},0.01\n", 10 * point + rep, 1.0 - xr);
            }
            point += 1;
        }
    }
    s
}

#[test]
fn two_channel_fit_of_a_sweep_table_prints_json_and_plots() {
    let d = dir("ok");
    let table = d.join("results.csv");
    std::fs::write(&table, sweep_table()).unwrap();
    let plot = d.join("fit.svg");
    let out = Command::new(env!("CARGO_BIN_EXE_biofilm"))
        .args(["fit", "two-channel"])
        .arg(&table)
        .args(["--bootstrap", "50", "--seed", "3", "--crossover-at", "4:4.5", "--plot"])
        .arg(&plot)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let free = &v["fit"]["free_r0"];
    for (i, t) in [2.5, 0.8, 1.2].into_iter().enumerate() {
        let p = free["parameters"][i]["value"].as_f64().unwrap();
        assert!((p - t).abs() < 1e-6, "parameter {i}: {p} vs {t}");
    }
    assert!(free["chi2"].as_f64().unwrap() < 1e-10);
    assert_eq!(free["dof"], 17);
    assert_eq!(v["fit"]["excluded"].as_array().unwrap().len(), 2);
    assert_eq!(v["points"][1]["error_source"], "replica_scatter");
    assert_eq!(v["fit"]["bootstrap"]["replica_points"], 20);
    // Two energy pairs in the table and one asked for.
    let cr = free["crossovers"].as_array().unwrap();
    assert_eq!(cr.len(), 3);
    assert_eq!((cr[2]["e_pp"].as_f64(), cr[2]["e_pb"].as_f64()), (Some(4.0), Some(4.5)));
    let r = cr[0]["r_star"].as_f64().unwrap();
    assert!((two_channel_x(2.5, 0.8, 1.2, 4.0, 4.0, r) - 0.5).abs() < 1e-6);
    assert!(v["fit"]["comparison"]["delta_chi2"].as_f64().unwrap() > 0.0);
    let svg = std::fs::read_to_string(&plot).unwrap();
    assert!(svg.contains("<svg") && svg.contains("r0 = 1"));
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn bad_table_exits_nonzero_naming_the_problem() {
    let d = dir("bad");
    let table = d.join("bad.csv");
    std::fs::write(&table, "r,x,x_err,e_pp,e_pb\n0.1,0.9,0.01,4,4\n0.2,1.5,0.01,4,4\n").unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_biofilm")).args(["fit", "two-channel"]).arg(&table).output().unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bad.csv, line 3, column `x`: 1.5 is outside [0, 1]"), "{err}");
    std::fs::write(&table, "r,x,x_err,e_pp,e_pb\n0.1,0.9,0.01,4,4\n0.2,0.8,0.01,4,4\n").unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_biofilm")).args(["fit", "two-channel"]).arg(&table).output().unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("2 distinct points with r > 0; a fit of 3 parameters needs at least 4"), "{err}");
    std::fs::remove_dir_all(&d).unwrap();
}
