//! A clone of the repository stands on its own: no file in it names a path outside it. Every
//! text file of the working tree (version control, build and run outputs left out, files over
//! [`MAX_BYTES`] skipped) is searched for the names of the directory that stood beside the
//! repository where it was written (the model's notes, the LAMMPS inputs, the paper's review:
//! they now live in `docs/model.md` and `bench/lammps/`) and for absolute paths of that machine;
//! the test fails listing `file:line` for each. The patterns are assembled at run time, so this
//! file does not name them itself.

use std::fs;
use std::path::{Path, PathBuf};

/// Larger files are data (checkpoints, trajectories, event logs), not text that refers to files.
const MAX_BYTES: u64 = 4 << 20;

/// Directories not walked, relative to the root: what `.gitignore` keeps out of a clone as build
/// or run output (and `out*` at the top), the user guide's built book among them.
const SKIP_PATHS: [&str; 5] = ["fuzz/target", "fuzz/artifacts", "fuzz/coverage", "biofilm-run", "docs/guide/book"];

/// Names not walked wherever they are: version control (a `.git` file too, as in a worktree),
/// build outputs.
const SKIP_NAMES: [&str; 3] = [".git", "target", "__pycache__"];

/// Lines that name an outside path but are records of a run, not references to a file, as
/// (file, the line trimmed). `biofilm analyze` writes the sweep directory it was given into
/// `sweep-analysis.json`, and this study was analysed under an absolute path of the machine
/// that ran it. Rewriting it would alter a committed result; it stays, and only this line.
const KNOWN: [(&str, &str); 1] =
    [("docs/studies/energies/sweep-analysis.json", concat!("\"sweep\": \"/", "work", "/studies/energies\","))];

/// The repository's root.
fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..").canonicalize().expect("the repository root")
}

/// What a line may not contain: the sibling directory by relative path or by its
/// subdirectories' names, and an absolute path under the machine's work directory.
fn outside_patterns() -> Vec<String> {
    let sibling = ["sha", "red"].concat();
    let mut patterns = vec![format!("../{sibling}"), format!("/{}/", "work")];
    for sub in ["bench", "MODEL", "reference", "notes"] {
        patterns.push(format!("{sibling}/{sub}"));
    }
    patterns
}

/// The first pattern `line` contains, if any.
fn outside<'p>(line: &str, patterns: &'p [String]) -> Option<&'p str> {
    patterns.iter().find(|p| line.contains(p.as_str())).map(String::as_str)
}

/// Every file under `dir` to search, by path relative to `root`, sorted.
fn files(root: &Path, dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = fs::read_dir(dir) else { return };
    for entry in entries.flatten() {
        let path = entry.path();
        let rel = path.strip_prefix(root).expect("under the root").to_path_buf();
        let Ok(kind) = entry.file_type() else { continue };
        if kind.is_symlink() {
            continue;
        }
        let name = entry.file_name().to_string_lossy().into_owned();
        if name == ".git" {
            continue;
        }
        if kind.is_dir() {
            let top_output = rel.components().count() == 1 && name.starts_with("out");
            let skipped =
                SKIP_NAMES.contains(&name.as_str()) || SKIP_PATHS.iter().any(|s| rel == Path::new(s)) || top_output;
            if !skipped {
                files(root, &path, out);
            }
        } else if kind.is_file() && entry.metadata().is_ok_and(|m| m.len() <= MAX_BYTES) {
            out.push(rel);
        }
    }
}

/// The lines of the repository's text files that name an outside path, as
/// (file, line number from 1, the line trimmed, the pattern).
fn offending_lines(root: &Path) -> (usize, Vec<(String, usize, String, String)>) {
    let patterns = outside_patterns();
    let mut paths = Vec::new();
    files(root, root, &mut paths);
    paths.sort();
    let mut searched = 0;
    let mut found = Vec::new();
    for rel in &paths {
        let bytes = match fs::read(root.join(rel)) {
            Ok(b) => b,
            // Removed since it was listed (another process's scratch file).
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => continue,
            Err(e) => panic!("{}: {e}", rel.display()),
        };
        // Binary files (images, GSD trajectories) hold NUL bytes; text files do not.
        if bytes.contains(&0) {
            continue;
        }
        searched += 1;
        let text = String::from_utf8_lossy(&bytes);
        for (n, line) in text.lines().enumerate() {
            if let Some(p) = outside(line, &patterns) {
                found.push((rel.display().to_string(), n + 1, line.trim().to_string(), p.to_string()));
            }
        }
    }
    (searched, found)
}

#[test]
fn no_file_names_a_path_outside_the_repository() {
    let root = root();
    let (searched, found) = offending_lines(&root);
    assert!(searched > 100, "searched only {searched} files under {}: is that the repository?", root.display());
    let known = |f: &(String, usize, String, String)| KNOWN.iter().any(|&(file, line)| f.0 == file && f.2 == line);
    let stale: Vec<_> =
        KNOWN.iter().filter(|&&(file, line)| !found.iter().any(|f| f.0 == file && f.2 == line)).collect();
    let bad: Vec<String> = found
        .iter()
        .filter(|f| !known(f))
        .map(|(file, n, line, p)| {
            let shown: String = line.chars().take(160).collect();
            format!("  {file}:{n}: `{p}` in: {shown}")
        })
        .collect();
    assert!(
        bad.is_empty(),
        "{} lines of the repository name a path outside it (the model is docs/model.md, the LAMMPS \
         workloads bench/lammps/; everything a clone needs must be in it):\n{}",
        bad.len(),
        bad.join("\n")
    );
    assert!(stale.is_empty(), "known exceptions no longer found, remove them from KNOWN: {stale:?}");
}

#[test]
fn the_patterns_catch_the_outside_paths_and_nothing_of_ours() {
    let patterns = outside_patterns();
    let sibling = ["sha", "red"].concat();
    for line in [
        format!("see `../{sibling}/MODEL.md`"),
        format!("IN = \"../../../{sibling}/bench/lammps\""),
        format!("derived from {sibling}/bench/lammps/in.solvent"),
        format!("{sibling}/reference/paper-review.txt"),
        format!("{sibling}/notes/x.md"),
        format!("SHARED = \"/{}/main/x\"", "work"),
    ] {
        assert!(outside(&line, &patterns).is_some(), "not caught: {line}");
    }
    for line in [
        "bash bench/lammps/run_all.sh",
        "docs/model.md",
        "bench/lammps-ref/in.thermo",
        "the network/ workers",
        "~/.cache/biofilm-bench/lammps",
        "a shared/ folder of our own",
    ] {
        assert_eq!(outside(line, &patterns), None, "caught: {line}");
    }
}
