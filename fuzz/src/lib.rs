//! The entry points of the fuzz targets: one function per target, taking the fuzzer's bytes
//! and feeding them to what `biofilm` does with that kind of input. Each returns `Ok` when
//! `biofilm` accepted the input and `Err` with its message when it rejected it; a panic (or an
//! abort, or a hang) is a bug.
//!
//! `fuzz_targets/<name>.rs` call these under libFuzzer (nightly, `cargo fuzz`), and the stable
//! test `crates/model/tests/integration/fuzz_corpus.rs` includes this file and replays `corpus/<name>/` and
//! `regressions/<name>/` through them, so CI checks the corpus without nightly.
//!
//! Work that would only be slow (building systems of many beads, fitting large tables) is
//! skipped, the input counting as accepted: the fuzzer looks for panics, not for long runs.

use biofilm_analysis::fit::{FitOptions, fit_two_channel};
use biofilm_analysis::fit_input::FitInput;
use biofilm_analysis::network;
use biofilm_engine::gsd::{GsdReader, chunk_type};
use biofilm_model::biofilm::Biofilm;
use biofilm_model::builder;
use biofilm_model::config::Config;
use biofilm_model::files::trajectory::last_frame_network;
use biofilm_model::operations::CrosslinkUpdater;
use biofilm_model::run_loop::{Checkpoint, RunLoop, StepBudget};
use biofilm_model::sweep::Sweep;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

/// An entry point: the fuzzer's bytes in, `Err` with `biofilm`'s message when it rejects them.
pub type Entry = fn(&[u8]) -> Result<(), String>;

/// Every target: its name (the folder under `corpus/` and `regressions/`) and entry point.
pub const TARGETS: [(&str, Entry); 5] =
    [("config", config), ("sweep", sweep), ("fit_table", fit_table), ("checkpoint", checkpoint), ("gsd", gsd)];

/// The small run of the seed corpus (`corpus/config/tiny.toml`): its checkpoint and trajectory
/// are `corpus/checkpoint/tiny.json` and `corpus/gsd/tiny.gsd`, and [`checkpoint`] restores
/// every checkpoint it reads against this configuration.
pub const TINY_CONFIG: &str = include_str!("../corpus/config/tiny.toml");

/// Systems above this many beads (estimated from the configuration) are not built.
const MAX_BEADS: f64 = 3000.0;
/// Configurations with more bacteria than this are not built (placing them is a rejection loop).
const MAX_BACTERIA: usize = 4;
/// Fit tables with more points than this are parsed and checked but not fitted.
const MAX_FIT_POINTS: usize = 40;
/// At most this many frames of a trajectory are read chunk by chunk.
const MAX_FRAMES: u64 = 64;

/// A file (or folder) for the fuzzer's bytes, in `/dev/shm` where there is one (else the
/// temporary folder), under a name unique to this process and call; removed when dropped.
struct Temp(PathBuf);

impl Temp {
    fn path(name: &str) -> PathBuf {
        static COUNT: AtomicUsize = AtomicUsize::new(0);
        let shm = Path::new("/dev/shm");
        let dir = if shm.is_dir() { shm.to_path_buf() } else { std::env::temp_dir() };
        dir.join(format!("biofilm-fuzz-{}-{}-{name}", std::process::id(), COUNT.fetch_add(1, Ordering::Relaxed)))
    }

    /// A file holding `data`.
    fn file(name: &str, data: &[u8]) -> Result<Self, String> {
        let path = Self::path(name);
        std::fs::write(&path, data).map_err(|e| format!("writing {}: {e}", path.display()))?;
        Ok(Self(path))
    }

    /// An empty folder.
    fn dir(name: &str) -> Result<Self, String> {
        let path = Self::path(name);
        std::fs::create_dir(&path).map_err(|e| format!("creating {}: {e}", path.display()))?;
        Ok(Self(path))
    }
}

impl Drop for Temp {
    fn drop(&mut self) {
        let _ = if self.0.is_dir() { std::fs::remove_dir_all(&self.0) } else { std::fs::remove_file(&self.0) };
    }
}

fn utf8(data: &[u8]) -> Result<&str, String> {
    std::str::from_utf8(data).map_err(|e| format!("not UTF-8: {e}"))
}

/// `biofilm run`'s start: the text as a configuration ([`Config::from_toml`]); a valid one must
/// survive its documented rendering unchanged (the `config.toml` of a run directory is read
/// back), and a small one is built ([`builder::build`]) and made a simulation
/// ([`Biofilm::new`]: the first neighbour list and forces).
pub fn config(data: &[u8]) -> Result<(), String> {
    let config = Config::from_toml(utf8(data)?).map_err(|e| e.to_string())?;
    let again = Config::from_toml(&config.documented_toml())
        .unwrap_or_else(|e| panic!("the documented rendering of a valid configuration is rejected: {e}"));
    assert_eq!(again, config, "the documented rendering changes the configuration");
    let (b, p) = (&config.bacteria, &config.polymers);
    let beads = config.bx.density * config.bx.length.powi(3)
        + b.count as f64 * b.beads as f64
        + p.chains as f64 * p.length as f64;
    if !(beads <= MAX_BEADS && b.count <= MAX_BACTERIA) {
        return Ok(());
    }
    let built = builder::build(&config).map_err(|e| e.to_string())?;
    assert_eq!(built.roles.len(), built.system.particles.len(), "one role per bead");
    Biofilm::new(&config, built).map_err(|e| e.to_string())?;
    Ok(())
}

/// `biofilm sweep`'s start: the text as a sweep file ([`Sweep::from_toml`], which checks every
/// point), its point count and the configurations of its first, middle and last points, and
/// its resolved rendering (what a sweep directory holds), read back with its `base.toml`.
pub fn sweep(data: &[u8]) -> Result<(), String> {
    let text = utf8(data)?;
    // A `sweep.base` naming a device or a kernel file would read forever, which is no bug.
    if ["/dev/", "/proc/", "/sys/"].iter().any(|d| text.contains(d)) {
        return Ok(());
    }
    let s = Sweep::from_toml(text, Path::new(".")).map_err(|e| format!("{e:#}"))?;
    let n = s.n_points();
    assert!(n >= 1, "a sweep has at least one point");
    for p in [0, n / 2, n - 1] {
        s.point_config(p).unwrap_or_else(|e| panic!("point {p}, checked by from_toml, is rejected: {e:#}"));
    }
    let dir = Temp::dir("sweep")?;
    let base = dir.0.join("base.toml");
    std::fs::write(&base, s.base.documented_toml()).map_err(|e| format!("writing {}: {e}", base.display()))?;
    let again = Sweep::from_toml(&s.resolved_toml(), &dir.0)
        .unwrap_or_else(|e| panic!("the resolved rendering of a valid sweep is rejected: {e:#}"));
    assert_eq!(again.n_points(), n, "the resolved rendering changes the point count");
    Ok(())
}

/// `biofilm fit two-channel`: the text as a fit table ([`FitInput::parse`]), the point count
/// check of both variants ([`FitInput::require_points`]) and, for a small table, the fit
/// itself (with a short bootstrap and one extra crossover) and its JSON.
pub fn fit_table(data: &[u8]) -> Result<(), String> {
    let input = FitInput::parse("fuzz.csv", utf8(data)?).map_err(|e| e.to_string())?;
    for r0_fixed in [true, false] {
        input.require_points(if r0_fixed { 2 } else { 3 }).map_err(|e| e.to_string())?;
        if input.points.len() > MAX_FIT_POINTS {
            return Ok(());
        }
        let opts = FitOptions { bootstrap: 2, seed: 1, r0_fixed_only: r0_fixed, crossover_energies: vec![(4.0, 4.5)] };
        let fit = fit_two_channel(&input.points, &opts).map_err(|e| e.to_string())?;
        serde_json::to_string(&(&input.points, &fit)).map_err(|e| e.to_string())?;
    }
    Ok(())
}

/// `biofilm run --resume`: the bytes as a `checkpoint.json` ([`Checkpoint::read`]), the
/// operations' saved states, the restore against [`TINY_CONFIG`], and the run continued with
/// its crosslink kinetics through the next kinetics window. Bytes that do not begin as a
/// checkpoint file does (`{"format"`) are taken as the checkpoint's JSON and sealed with their
/// CRC-32 first, so that mutations reach the parser and the restore instead of stopping at the
/// checksum; sealed inputs test the checksum itself.
pub fn checkpoint(data: &[u8]) -> Result<(), String> {
    let sealed;
    let data = if data.starts_with(b"{\"format\"") {
        data
    } else {
        let crc = crc32fast::hash(data);
        sealed = [
            format!("{{\"format\":\"biofilm-checkpoint-1\",\"crc32\":\"{crc:08x}\",\"checkpoint\":").as_bytes(),
            data,
            b"}",
        ]
        .concat();
        &sealed
    };
    let file = Temp::file("checkpoint.json", data)?;
    let ck = Checkpoint::read(&file.0).map_err(|e| format!("{e:#}"))?;
    for name in ["events", "trajectory", "timeseries"] {
        ck.operation(name);
    }
    let config = Config::from_toml(TINY_CONFIG).expect("the tiny configuration is valid");
    let built = builder::build(&config).map_err(|e| e.to_string())?;
    let state =
        ck.restore(&config, built, biofilm_model::dynamics::Decomposition::Whole).map_err(|e| format!("{e:#}"))?;
    let window = config.steps("crosslinks.tau_g", config.crosslinks.tau_g).expect("the tiny configuration is valid");
    let end = state.bio.sim.step().saturating_add(window);
    let kinetics = CrosslinkUpdater::new(&config).map_err(|e| format!("{e:#}"))?;
    RunLoop::new(state).with(kinetics).run(end, &mut StepBudget::unlimited()).map_err(|e| format!("{e:#}"))?;
    Ok(())
}

/// `biofilm analyze`'s trajectory: the bytes as a GSD file ([`GsdReader::open`]), every chunk
/// of its first frames read raw and as its type, and the network of its last frame
/// ([`last_frame_network`], [`network::analyze`]).
pub fn gsd(data: &[u8]) -> Result<(), String> {
    let file = Temp::file("trajectory.gsd", data)?;
    let gsd = GsdReader::open(&file.0).map_err(|e| e.to_string())?;
    let _ = (gsd.application(), gsd.schema(), gsd.schema_version(), gsd.gsd_version());
    let text = |e: std::io::Error| e.to_string();
    for frame in 0..gsd.frames().min(MAX_FRAMES) {
        gsd.step(frame).map_err(text)?;
        for name in gsd.chunk_names(frame) {
            let Some((ty, ..)) = gsd.read_chunk(frame, name).map_err(text)? else { continue };
            match ty {
                chunk_type::UINT8 => gsd.read_u8(frame, name).map(drop),
                chunk_type::UINT32 => gsd.read_u32(frame, name).map(drop),
                chunk_type::UINT64 => gsd.read_u64(frame, name).map(drop),
                chunk_type::INT32 => gsd.read_i32(frame, name).map(drop),
                chunk_type::FLOAT => gsd.read_f32(frame, name).map(drop),
                _ => Ok(()),
            }
            .map_err(text)?;
            if matches!(ty, chunk_type::UINT8 | chunk_type::INT8 | chunk_type::CHARACTER) {
                gsd.read_strings(frame, name).map_err(text)?;
            }
        }
    }
    let (_, net) = last_frame_network(&file.0).map_err(|e| format!("{e:#}"))?;
    network::analyze(&net).map_err(|e| e.to_string())?;
    Ok(())
}
