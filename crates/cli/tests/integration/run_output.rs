//! What `biofilm run` prints at its end for a script (its summary as JSON, with `--json` or
//! wherever standard output is no terminal, as here), and the flags the subcommands that run
//! simulations share.

use crate::common::{TINY, biofilm, temp_dir};
use serde_json::Value;

/// The JSON a run printed, which is its summary.json.
fn printed_summary(out: &std::process::Output, run: &std::path::Path) -> Value {
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let printed: Value = serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("stdout is no JSON ({e}):\n{}", String::from_utf8_lossy(&out.stdout)));
    let file: Value = serde_json::from_str(&std::fs::read_to_string(run.join("summary.json")).unwrap()).unwrap();
    assert_eq!(printed, file, "the printed JSON is the run's summary.json");
    assert!(printed["steady"]["n_pp"]["mean"].is_number() && printed["steady"]["reached"].is_boolean());
    printed
}

/// With `--json`, and piped without it (the harness's standard output is no terminal), a run
/// prints its summary as JSON, not the lines for a person.
#[test]
fn a_run_prints_json_with_json_and_when_piped() {
    let dir = temp_dir("run-output", "json");
    let config = dir.join("tiny.toml");
    std::fs::write(&config, TINY).unwrap();
    let config = config.to_str().unwrap();
    let (a, b) = (dir.join("a"), dir.join("b"));
    let json = biofilm(&["run", config, "--out", a.to_str().unwrap(), "--quiet", "--json"]);
    let piped = biofilm(&["run", config, "--out", b.to_str().unwrap(), "--quiet"]);
    let (json, piped) = (printed_summary(&json, &a), printed_summary(&piped, &b));
    assert_eq!(json["steps"], piped["steps"]);
    let _ = std::fs::remove_dir_all(&dir);
}

/// The shared flags: each subcommand that runs simulations lists `--quiet` and
/// `--no-memory-check` in its `--help`, with one text; `run --help` says when the JSON is
/// printed.
#[test]
fn the_subcommands_that_simulate_share_their_flags() {
    // The help with its whitespace (wrapping, columns) collapsed.
    let help = |command: &str| {
        let out = biofilm(&[command, "--help"]);
        assert!(out.status.success(), "{command}: {}", String::from_utf8_lossy(&out.stderr));
        String::from_utf8(out.stdout).unwrap().split_whitespace().collect::<Vec<_>>().join(" ")
    };
    let run = help("run");
    assert!(run.contains("--json Print the summary as JSON"), "{run}");
    assert!(run.contains("only where standard output is a terminal"), "{run}");
    for command in ["run", "rheo", "sweep", "check-kinetics"] {
        let text = help(command);
        for flag in ["--quiet Hide the progress bar", "--no-memory-check Build and run even if the estimated memory"] {
            assert!(text.contains(flag), "no {flag:?} in `biofilm {command} --help`: {text}");
        }
    }
}
