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

/// A run of a few seconds: a small box, two bacteria, six chains, 3 τ0.
pub const TINY: &str = r#"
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
[run]
integrator = "velocity-verlet"
dt = 0.01
bond_substeps = 1
equilibration = 0.5
production = 2.5
thermo_every = 0.1
trajectory_every = 1.0
checkpoint_every = 100.0
seed = 5
threads = 2
"#;
