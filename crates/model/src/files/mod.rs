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

pub use biofilm_analysis::table::CsvError;
use serde::Serialize;
use serde::de::{DeserializeOwned, IntoDeserializer};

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
