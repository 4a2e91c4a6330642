//! What several test modules need: a fresh scratch directory and the binary under test.

use std::path::PathBuf;
use std::process::{Command, Output};

/// A fresh empty directory under the system temporary directory, named after the test module
/// (`module`) and the case (`name`), unique per process and call.
pub fn temp_dir(module: &str, name: &str) -> PathBuf {
    let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_nanos();
    let dir = std::env::temp_dir().join(format!("biofilm-{module}-{name}-{}-{nanos}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// `biofilm ARGS`, run to its end.
pub fn biofilm(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_biofilm")).args(args).output().unwrap()
}
