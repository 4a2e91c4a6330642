//! A user's mistake ends in one message and exit status 1: a misspelt key under
//! `RUST_BACKTRACE=1` prints no stack trace (`--debug` does), and a system too large for the
//! machine is refused at once, before anything is built, naming the memory it would need; so are
//! an output directory that already holds a run and a resumed run whose configuration no longer
//! builds the system of its checkpoint.

use crate::common::{self, TINY, temp_dir};
use std::process::Command;
use std::time::{Duration, Instant};

fn config(name: &str, text: &str) -> std::path::PathBuf {
    let path = std::env::temp_dir().join(format!("biofilm-user-errors-{name}-{}.toml", std::process::id()));
    std::fs::write(&path, text).unwrap();
    path
}

fn biofilm(args: &[&str]) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_biofilm")).args(args).env("RUST_BACKTRACE", "1").output().unwrap();
    (out.status.success(), String::from_utf8_lossy(&out.stderr).into_owned())
}

#[test]
fn a_typo_is_one_message_without_a_backtrace_unless_debugging() {
    let path = config("typo", "[box]\nlenght = 12.0\n");
    let out_dir = std::env::temp_dir().join(format!("biofilm-user-errors-out-{}", std::process::id()));
    let (ok, stderr) = biofilm(&["run", path.to_str().unwrap(), "--out", out_dir.to_str().unwrap()]);
    assert!(!ok);
    assert!(stderr.starts_with("error: ") && stderr.contains("unknown field `lenght`"), "{stderr}");
    assert!(!stderr.contains("backtrace") && !stderr.contains("Caused by"), "{stderr}");
    let (ok, debug) = biofilm(&["--debug", "run", path.to_str().unwrap(), "--out", out_dir.to_str().unwrap()]);
    assert!(!ok && debug.contains("Caused by") && debug.contains("backtrace"), "{debug}");
    assert!(!out_dir.exists(), "a refused config left an output directory");
}

#[test]
fn a_box_of_400_is_refused_within_seconds_naming_the_memory() {
    let path = config("big", "[box]\nlength = 400.0\n");
    let start = Instant::now();
    let (ok, stderr) = biofilm(&["run", path.to_str().unwrap(), "--out", "/nonexistent/never-made"]);
    assert!(start.elapsed() < Duration::from_secs(10), "took {:?}", start.elapsed());
    assert!(!ok, "a box of 400 started");
    assert!(
        stderr.contains("GB of memory") && stderr.contains("192000151 beads") && stderr.contains("available"),
        "{stderr}"
    );
}

/// `bench --ranks` cuts the box over thread ranks and reports the grid, for the biofilm too
/// (with its kinetics); a grid the box cannot hold is refused by name.
#[test]
fn bench_on_thread_ranks_reports_its_grid_and_refuses_what_it_cannot_cut() {
    let out = Command::new(env!("CARGO_BIN_EXE_biofilm"))
        .args([
            "bench",
            "polymer",
            "--box",
            "12",
            "--steps",
            "20",
            "--warmup",
            "5",
            "--ranks",
            "4",
            "--ranks-grid",
            "2x2x1",
        ])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(json["ranks"], 4);
    assert_eq!(json["rank_grid"], serde_json::json!([2, 2, 1]));
    assert!(json["ghosts_per_rank"].as_f64().unwrap() > 0.0);
    assert_eq!(json["kernels"]["choice"], "measured", "each rank times its kernels as one process does");
    let (ok, stderr) =
        biofilm(&["bench", "solvent", "--box", "8", "--steps", "5", "--ranks", "4", "--ranks-grid", "4x1x1"]);
    assert!(!ok && stderr.contains("ranks-grid") && stderr.contains("along x"), "{stderr}");
    // The biofilm, with its kinetics running on the decomposed run (a window every τ_G = 2,
    // 200 steps).
    let out = Command::new(env!("CARGO_BIN_EXE_biofilm"))
        .args(["bench", "biofilm", "--steps", "250", "--warmup", "5", "--ranks", "2"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(json["ranks"], 2);
    assert!(json["kinetics_fraction"].as_f64().unwrap() > 0.0, "{json}");
}

/// Started as one of several MPI processes, a command that would run the whole job in every
/// process (and write the same files) is refused; a build without MPI refuses even `bench`.
#[test]
fn several_mpi_processes_are_refused_where_each_would_run_the_whole_job() {
    let out_dir = std::env::temp_dir().join(format!("biofilm-user-errors-mpi-{}", std::process::id()));
    for (args, words) in [
        (vec!["run", "--out", out_dir.to_str().unwrap()], "one of 2 MPI processes"),
        (vec!["bench", "solvent", "--box", "8", "--steps", "5"], "one of 2 MPI processes"),
    ] {
        let out =
            Command::new(env!("CARGO_BIN_EXE_biofilm")).args(&args).env("OMPI_COMM_WORLD_SIZE", "2").output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && stderr.contains(words), "{args:?}: {stderr}");
    }
    assert!(!out_dir.exists(), "a refused run left an output directory");
    // One process of a launch of one is an ordinary run.
    let out = Command::new(env!("CARGO_BIN_EXE_biofilm"))
        .args(["bench", "solvent", "--box", "8", "--steps", "5", "--warmup", "1"])
        .env("OMPI_COMM_WORLD_SIZE", "1")
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
}

/// `bench biofilm --composition paper --box 16` builds the paper's composition near that box
/// (about 13 700 beads: 9 bacteria and 4 chains of 100), not the default model.
#[test]
fn bench_builds_the_paper_composition_when_asked() {
    let run = |composition: &str| {
        let out = Command::new(env!("CARGO_BIN_EXE_biofilm"))
            .args(["bench", "biofilm", "--box", "16", "--steps", "5", "--warmup", "1", "--composition", composition])
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        json["n_beads"].as_u64().unwrap()
    };
    let paper = run("paper");
    assert!((13_000..14_500).contains(&paper), "{paper} beads");
    assert_ne!(paper, run("default"));
}

/// What the build prints when it is done: a refusal without it came before the build.
const BUILT: &str = "built ";

#[test]
fn a_directory_with_a_run_and_a_changed_configuration_are_refused_before_the_build() {
    let dir = temp_dir("user-errors", "early");
    let cfg = dir.join("tiny.toml");
    std::fs::write(&cfg, TINY).unwrap();
    let run = dir.join("run");
    let (cfg, run_s) = (cfg.to_str().unwrap(), run.to_str().unwrap());
    let out = common::biofilm(&["run", cfg, "--out", run_s, "--quiet"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    // The same --out again.
    let out = common::biofilm(&["run", cfg, "--out", run_s, "--quiet"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("already holds a run"), "{err}");
    assert!(!err.contains(BUILT), "refused only after building: {err}");
    // A resume after the box was changed in the run's config.toml.
    let stored = run.join("config.toml");
    let text = std::fs::read_to_string(&stored).unwrap();
    let k = text.find("\nlength = ").expect("the box's length") + 1;
    let end = k + text[k..].find('\n').unwrap();
    let line = text[k..end].replacen("10.0", "11.0", 1);
    assert_ne!(line, &text[k..end], "the box length line: {}", &text[k..end]);
    std::fs::write(&stored, format!("{}{line}{}", &text[..k], &text[end..])).unwrap();
    let out = common::biofilm(&["run", "--resume", run_s, "--quiet"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("beads, but the configuration builds"), "{err}");
    assert!(!err.contains(BUILT), "refused only after building: {err}");
    std::fs::remove_dir_all(&dir).unwrap();
}
