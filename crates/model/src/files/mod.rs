//! The simulator's output files, one module per format, each with its writer and its reader:
//! [`timeseries`] (`timeseries.csv`), [`events`] (`events.csv`), [`rheology`] (the stress series
//! and the tables of `biofilm rheo`), [`sweep_tables`] (a sweep's `results.csv` and `points.csv`)
//! and [`trajectory`] (the crosslink network of a `trajectory.gsd` frame).
//!
//! Readers go through [`biofilm_analysis::table::Table`] and find columns by name; their errors
//! ([`CsvError`]) name the file, the line, the column and the text. Writers keep the byte format
//! the files have always had, so old run directories stay readable and reruns write the same bytes.
//! Every file is written with [`write_atomic`], so a kill leaves the old file or the new one.

pub mod events;
pub mod rheology;
pub mod sweep_tables;
pub mod timeseries;
pub mod trajectory;

use crate::dynamics::Dynamics;
use anyhow::{Context, Result};
pub use biofilm_analysis::table::CsvError;
use serde::Serialize;
use serde::de::{DeserializeOwned, IntoDeserializer};
use std::fs;
use std::path::Path;

/// The name of a configuration choice (a unit variant such as a kinetics scheme, `paper` or
/// `ssa`, or a crosslink bond, `harmonic` or `confined`) as `config.toml` and the tables spell
/// it: its serde name.
pub fn variant_name<T: Serialize>(choice: T) -> String {
    match serde_json::to_value(choice) {
        Ok(serde_json::Value::String(s)) => s,
        other => unreachable!("a unit variant serialises as its name, not {other:?}"),
    }
}

/// The choice spelled `name` (its serde name), if there is one.
pub fn variant_from_name<T: DeserializeOwned>(name: &str) -> Option<T> {
    T::deserialize(name.into_deserializer()).map_err(|_: serde::de::value::Error| ()).ok()
}

/// Writes `text` to `path` atomically: to a temporary file beside it, flushed to the disk, then
/// renamed over `path`. A kill at any moment leaves either the old file or the new one; a
/// failed write (a full disk) removes the temporary file and leaves the old one.
pub fn write_atomic(path: &Path, text: &str) -> Result<()> {
    let tmp = path.with_extension("tmp");
    let written = (|| {
        let mut f = fs::File::create(&tmp)?;
        if crate::fault::abort_in_this_write() {
            std::io::Write::write_all(&mut f, &text.as_bytes()[..text.len() / 2])?;
            std::process::abort();
        }
        std::io::Write::write_all(&mut f, text.as_bytes())?;
        f.sync_all()
    })();
    if let Err(e) = written {
        let _ = fs::remove_file(&tmp);
        return Err(e).with_context(|| format!("writing {}", path.display()));
    }
    fs::rename(&tmp, path).with_context(|| format!("renaming to {}", path.display()))?;
    Ok(())
}

/// Writes `dir/version.json`: the program and version that made an output directory; for a run,
/// also the SIMD paths its kernels chose (with their timings) and the CPU they were chosen on,
/// under `kernels` and `cpu`, and for a run on ranks their number and grid, under `ranks` and
/// `rank_grid`.
pub fn write_version(dir: &Path, dynamics: Option<&Dynamics>) -> Result<()> {
    let mut v = serde_json::json!({
        "program": "biofilm",
        "version": env!("CARGO_PKG_VERSION"),
        "commit": env!("BIOFILM_COMMIT"),
    });
    if let Some(d) = dynamics {
        v["kernels"] = serde_json::to_value(d.kernels())?;
        v["cpu"] = cpu_model().into();
        if let Dynamics::Ranks(d) = d {
            v["ranks"] = d.grid().ranks().into();
            v["rank_grid"] = serde_json::to_value(d.grid().dims)?;
        }
    }
    write_atomic(&dir.join("version.json"), &serde_json::to_string_pretty(&v)?)
}

/// The CPU's model name (`/proc/cpuinfo`), or "unknown".
pub fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, m)| m.trim().to_string())
        })
        .unwrap_or_else(|| "unknown".into())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{CrosslinkBond, Scheme};

    #[test]
    fn choices_are_spelled_as_the_configuration_spells_them() {
        for (s, name) in [(Scheme::Paper, "paper"), (Scheme::Ssa, "ssa")] {
            assert_eq!(variant_name(s), name);
            assert_eq!(variant_from_name(name), Some(s));
            let toml = toml::Value::try_from(s).unwrap();
            assert_eq!(toml.as_str(), Some(name));
        }
        assert_eq!(variant_from_name::<Scheme>("Paper"), None);
        for (b, name) in [(CrosslinkBond::Harmonic, "harmonic"), (CrosslinkBond::Confined, "confined")] {
            assert_eq!(variant_name(b), name);
            assert_eq!(variant_from_name(name), Some(b));
        }
    }
}
