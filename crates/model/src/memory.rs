//! How much memory a configuration's run needs, and whether this machine has it. Checked before
//! the build, so that a system too large for the machine is refused at once with the numbers,
//! instead of building for minutes and ending in the kernel's out-of-memory kill.

use crate::builder::BeadCounts;
use crate::config::Config;
use std::fs;
use thiserror::Error;

/// Peak resident memory of a run per bead (bytes), checkpoints included: the slope of the peak
/// RSS (`/usr/bin/time -f %M`) of `biofilm run` of the default composition at box 20 and 40
/// (24 151 and 192 151 beads, a checkpoint written) is 636 B, rounded up here. The steady part
/// (particles, neighbour list, cells, bonds) is about 290 B; a checkpoint adds its state and its
/// JSON text for a moment.
pub const BYTES_PER_BEAD: u64 = 700;

/// Memory the program needs whatever the system (bytes): code, thread stacks, buffers.
pub const BASE_BYTES: u64 = 32 << 20;

/// The size of a run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Footprint {
    /// Beads of the system.
    pub beads: usize,
    /// Estimated peak memory of one run (bytes).
    pub bytes: u64,
}

impl Footprint {
    /// The footprint of a run of `config`.
    pub fn of(config: &Config) -> Self {
        let beads = BeadCounts::of(config).total();
        Self { beads, bytes: BASE_BYTES + beads as u64 * BYTES_PER_BEAD }
    }
}

/// A run that does not fit.
#[derive(Debug, Error)]
#[error(
    "{what} would need about {need} of memory ({beads} beads at {BYTES_PER_BEAD} bytes per bead), \
     but this machine has {have} available; lower `box.length` (or `--jobs` for a sweep), or pass \
     --no-memory-check to try anyway",
    beads = self.footprint.beads,
    need = gigabytes(self.needed),
    have = gigabytes(self.available)
)]
pub struct TooLarge {
    /// What was checked (e.g. the run, or "4 runs side by side").
    pub what: String,
    /// One run's footprint.
    pub footprint: Footprint,
    /// Bytes needed by all the runs together.
    pub needed: u64,
    /// Bytes available.
    pub available: u64,
}

fn gigabytes(bytes: u64) -> String {
    format!("{:.1} GB", bytes as f64 / 1e9)
}

/// Bytes this process can still use: the smaller of the kernel's `MemAvailable` and what the
/// control group's limit leaves (cgroup v2 `memory.max`, or v1 `memory.limit_in_bytes`). None
/// where neither can be read (not Linux).
pub fn available() -> Option<u64> {
    let meminfo = fs::read_to_string("/proc/meminfo").ok().and_then(|t| {
        let line = t.lines().find(|l| l.starts_with("MemAvailable:"))?;
        line.split_whitespace().nth(1)?.parse::<u64>().ok().map(|kb| kb * 1024)
    });
    let read = |path: &str| fs::read_to_string(path).ok().and_then(|t| t.trim().parse::<u64>().ok());
    let cgroup = [
        ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory.current"),
        ("/sys/fs/cgroup/memory/memory.limit_in_bytes", "/sys/fs/cgroup/memory/memory.usage_in_bytes"),
    ]
    .into_iter()
    .find_map(|(limit, usage)| Some(read(limit)?.saturating_sub(read(usage).unwrap_or(0))));
    match (meminfo, cgroup) {
        (Some(a), Some(b)) => Some(a.min(b)),
        (a, b) => a.or(b),
    }
}

/// Checks that `copies` runs of `config` side by side fit in `available` bytes.
pub fn check_fits(config: &Config, copies: usize, available: u64) -> Result<Footprint, TooLarge> {
    let footprint = Footprint::of(config);
    let needed = footprint.bytes.saturating_mul(copies.max(1) as u64);
    if needed > available {
        let what = if copies > 1 { format!("{copies} runs side by side") } else { "the run".to_string() };
        return Err(TooLarge { what, footprint, needed, available });
    }
    Ok(footprint)
}

/// Checks that `copies` runs of `config` fit in this machine's [`available`] memory (anything
/// fits where that cannot be read).
pub fn check(config: &Config, copies: usize) -> Result<Footprint, TooLarge> {
    check_fits(config, copies, available().unwrap_or(u64::MAX))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_footprint_counts_the_beads_the_builder_places() {
        let c = Config::default();
        let built = crate::builder::build(&c).unwrap();
        assert_eq!(Footprint::of(&c).beads, built.report.n_beads);
    }

    #[test]
    fn a_box_of_400_is_refused_with_its_numbers() {
        let mut c = Config::default();
        c.bx.length = 400.0;
        let e = check_fits(&c, 1, 24 << 30).unwrap_err();
        assert!(e.footprint.beads > 190_000_000 && e.needed > 100_000_000_000, "{e}");
        let text = e.to_string();
        assert!(text.contains("beads") && text.contains("GB") && text.contains("--no-memory-check"), "{text}");
        assert!(check_fits(&Config::default(), 2, 24 << 30).is_ok());
        assert!(
            matches!(check_fits(&Config::default(), 4, 10 << 20), Err(TooLarge { ref what, .. }) if what.contains('4'))
        );
    }
}
