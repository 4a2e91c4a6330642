//! The simulator's output files, one module per format, each with its writer and its reader:
//! [`timeseries`] (`timeseries.csv`), [`events`] (`events.csv`), [`rheology`] (the stress series
//! and the tables of `biofilm rheo`), [`sweep_tables`] (a sweep's `results.csv` and `points.csv`)
//! and [`trajectory`] (the crosslink network of a `trajectory.gsd` frame).
//!
//! Readers go through [`biofilm_analysis::table::Table`] and find columns by name; their errors
//! ([`CsvError`]) name the file, the line, the column and the text. Writers keep the byte format
//! the files have always had, so old run directories stay readable and reruns write the same bytes.

pub mod events;
pub mod rheology;
pub mod sweep_tables;
pub mod timeseries;
pub mod trajectory;

use crate::config::Scheme;
pub use biofilm_analysis::table::CsvError;
use serde::Deserialize;
use serde::de::IntoDeserializer;

/// The name of a kinetics scheme as `config.toml` and the tables spell it (`paper`, `ssa`): its
/// serde name.
pub fn scheme_name(scheme: Scheme) -> String {
    match serde_json::to_value(scheme) {
        Ok(serde_json::Value::String(s)) => s,
        other => unreachable!("a unit variant serialises as its name, not {other:?}"),
    }
}

/// The scheme spelled `name` (its serde name), if there is one.
pub fn scheme_from_name(name: &str) -> Option<Scheme> {
    Scheme::deserialize(name.into_deserializer()).map_err(|_: serde::de::value::Error| ()).ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schemes_are_spelled_as_the_configuration_spells_them() {
        for (s, name) in [(Scheme::Paper, "paper"), (Scheme::Ssa, "ssa")] {
            assert_eq!(scheme_name(s), name);
            assert_eq!(scheme_from_name(name), Some(s));
            let toml = toml::Value::try_from(s).unwrap();
            assert_eq!(toml.as_str(), Some(name));
        }
        assert_eq!(scheme_from_name("Paper"), None);
    }
}
