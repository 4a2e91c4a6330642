//! `biofilm analyze`: a run directory ([`run_dir`]: plateau values, crosslink lifetimes, the
//! network of the last trajectory frame, plots and a report) or a sweep directory
//! ([`sweep_dir`]: groups, two-channel fits, the paper's claims, plots and a report). This reads
//! the simulator's files (through [`crate::files`]) and hands plain data to
//! [`biofilm_analysis`].

mod run;
mod sweep;

pub use run::run_dir;
pub use sweep::sweep_dir;

use crate::config::{Config, Scheme};
use anyhow::Result;
use std::path::{Path, PathBuf};

/// Analyses `dir` (a sweep when it holds `sweep.toml`, else a run) into `out` (default
/// `dir/analysis`); returns the path of the report written.
pub fn analyze(dir: &Path, out: Option<&Path>) -> Result<PathBuf> {
    let out = out.map_or_else(|| dir.join("analysis"), Path::to_path_buf);
    if dir.join("sweep.toml").exists() { sweep_dir(dir, &out) } else { run_dir(dir, &out) }
}

/// The end of the kinetics' observation for a run whose last time-series row is at `last_row`:
/// the end of the last crosslink window done by then. A window updates the crosslinks at its
/// start time t0 (equilibration + m·τ_G, m ≥ 1); the `ssa` scheme logs its events at
/// t0 + offset with offsets up to τ_G, so its observation runs to t0 + τ_G.
pub fn observation_end(config: &Config, last_row: f64) -> f64 {
    let (eq, tau) = (config.run.equilibration, config.crosslinks.tau_g);
    let windows = ((last_row - eq) / tau + 1e-6).floor();
    if windows < 1.0 {
        return last_row;
    }
    eq + windows * tau + if config.crosslinks.scheme == Scheme::Ssa { tau } else { 0.0 }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn observation_ends_with_the_last_window() {
        let mut c = Config::default();
        (c.run.equilibration, c.crosslinks.tau_g) = (5.0, 2.0);
        // Windows at t0 = 7, 9, …, 65; ssa events of the last one run to 67.
        c.crosslinks.scheme = Scheme::Ssa;
        assert_eq!(observation_end(&c, 65.0), 67.0);
        assert_eq!(observation_end(&c, 66.0), 67.0);
        c.crosslinks.scheme = Scheme::Paper;
        assert_eq!(observation_end(&c, 66.0), 65.0);
        // No window yet: the last sample.
        assert_eq!(observation_end(&c, 6.5), 6.5);
    }
}
