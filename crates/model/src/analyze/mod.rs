//! `biofilm analyze`: a run directory ([`run_dir`]: plateau values, crosslink lifetimes, the
//! network of the last trajectory frame, plots and a report) or a sweep directory
//! ([`sweep_dir`]: groups, two-channel fits, the paper's claims, plots and a report). This reads
//! the simulator's files (through [`crate::files`]) and hands plain data to
//! [`biofilm_analysis`].

mod run;
mod sweep;

pub use run::run_dir;
pub use sweep::sweep_dir;

use crate::config::Config;
use crate::files::events;
use crate::operations::CrosslinkUpdater;
use anyhow::{Context, Result};
use biofilm_analysis::lifetimes::{self, ChannelLifetimes, LinkEvent};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Analyses `dir` (a sweep when it holds `sweep.toml`, else a run) into `out` (default
/// `dir/analysis`); returns the path of the report written.
pub fn analyze(dir: &Path, out: Option<&Path>) -> Result<PathBuf> {
    let out = out.map_or_else(|| dir.join("analysis"), Path::to_path_buf);
    if dir.join("sweep.toml").exists() { sweep_dir(dir, &out) } else { run_dir(dir, &out) }
}

/// The crosslink lifetimes per channel of the run of `config` whose events are `events` and
/// whose last time-series row is at `last_row` (τ0): on the dynamics' clock, censored at the end
/// of the last window observed ([`CrosslinkUpdater::observation_end`]). The one computation that
/// `summary.json`, the run analysis and the sweep analysis share.
pub fn run_lifetimes(
    events: &[events::Row],
    config: &Config,
    last_row: f64,
) -> Result<BTreeMap<String, ChannelLifetimes>> {
    let log: Vec<LinkEvent> = events.iter().map(events::Row::link_event).collect();
    let end = CrosslinkUpdater::observation_end(config, last_row)?;
    lifetimes::lifetimes_by_channel(&log, end).context("events.csv")
}
