//! The fuzz corpus on stable Rust: every file of `fuzz/corpus/<target>/` and of
//! `fuzz/regressions/<target>/` (the inputs that once crashed a target) goes through that
//! target's entry point, as `cargo fuzz run` would feed it, so CI checks the corpus without
//! nightly or libFuzzer. The entry points are the fuzz crate's own (`fuzz/src/lib.rs`),
//! included here as a module.

#[path = "../../../../fuzz/src/lib.rs"]
mod fuzz;

use std::fs;
use std::panic::catch_unwind;
use std::path::{Path, PathBuf};

/// The files of `fuzz/<kind>/<target>/`, sorted (none when the folder does not exist).
fn inputs(kind: &str, target: &str) -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fuzz").join(kind).join(target);
    let Ok(entries) = fs::read_dir(&dir) else { return Vec::new() };
    let mut files: Vec<PathBuf> = entries.map(|e| e.unwrap().path()).filter(|p| p.is_file()).collect();
    files.sort();
    files
}

/// Whether a corpus file is one of the hand-made seeds (a real input named with an extension,
/// e.g. `tiny.json`), not one libFuzzer added (named by its SHA-1, no extension).
fn is_seed(path: &Path) -> bool {
    path.extension().is_some()
}

#[test]
fn corpus_and_regressions_replay_without_a_panic_and_the_seeds_are_accepted() {
    let mut problems = Vec::new();
    for (target, entry) in fuzz::TARGETS {
        let corpus = inputs("corpus", target);
        assert!(corpus.iter().any(|p| is_seed(p)), "fuzz/corpus/{target}/ holds no seed");
        for (kind, files) in [("corpus", corpus), ("regressions", inputs("regressions", target))] {
            for path in files {
                let data = fs::read(&path).unwrap();
                match catch_unwind(|| entry(&data)) {
                    Err(_) => problems.push(format!("{}: the `{target}` target panics", path.display())),
                    Ok(Err(e)) if kind == "corpus" && is_seed(&path) => problems.push(format!(
                        "{}: the seed is rejected ({e}); regenerate it as fuzz/README.md says",
                        path.display()
                    )),
                    Ok(_) => {}
                }
            }
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}
