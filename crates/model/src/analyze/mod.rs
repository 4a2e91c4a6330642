//! `biofilm analyze`: a run directory ([`run_dir`]: plateau values, crosslink lifetimes, the
//! network of the last trajectory frame, plots and a report) or a sweep directory
//! ([`sweep_dir`]: groups, two-channel fits, the paper's claims, plots and a report). This reads
//! the simulator's files (through [`crate::files`]) and hands plain data to
//! [`biofilm_analysis`].

mod run;
mod sweep;

pub use run::run_dir;
pub use sweep::sweep_dir;

use anyhow::Result;
use std::path::{Path, PathBuf};

/// Analyses `dir` (a sweep when it holds `sweep.toml`, else a run) into `out` (default
/// `dir/analysis`); returns the path of the report written.
pub fn analyze(dir: &Path, out: Option<&Path>) -> Result<PathBuf> {
    let out = out.map_or_else(|| dir.join("analysis"), Path::to_path_buf);
    if dir.join("sweep.toml").exists() { sweep_dir(dir, &out) } else { run_dir(dir, &out) }
}
