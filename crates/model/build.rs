//! Records the commit the program is built from (`git describe --always --dirty`), so that every
//! output's `version.json` names the source that produced it; "unknown" outside a git checkout.

use std::process::Command;

fn main() {
    let commit = Command::new("git")
        .args(["describe", "--always", "--dirty", "--abbrev=12"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .and_then(|o| String::from_utf8(o.stdout).ok())
        .map(|s| s.trim().to_string())
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| "unknown".into());
    println!("cargo:rustc-env=BIOFILM_COMMIT={commit}");
    // A new commit or a change to the index changes the description (edits not yet added are
    // seen at the next `git add` or commit).
    let path = |arg: &str| {
        Command::new("git")
            .args(["rev-parse", arg])
            .output()
            .ok()
            .filter(|o| o.status.success())
            .and_then(|o| String::from_utf8(o.stdout).ok())
            .map(|s| std::path::PathBuf::from(s.trim()))
    };
    if let (Some(git), Some(common)) = (path("--absolute-git-dir"), path("--git-common-dir")) {
        let common = if common.is_absolute() { common } else { std::env::current_dir().unwrap().join(common) };
        for f in [git.join("HEAD"), git.join("index"), common.join("refs/heads"), common.join("packed-refs")] {
            if f.exists() {
                println!("cargo:rerun-if-changed={}", f.display());
            }
        }
    }
    println!("cargo:rerun-if-changed=build.rs");
}
