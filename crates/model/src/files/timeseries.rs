//! `timeseries.csv`: one row per sample of a run (every `run.thermo_every`); a [`Row`] is what
//! the model calls its observables ([`crate::biofilm::Observables`]).
//!
//! The writer formats one row to a line ([`line()`]) so that the runner writes it into the file it
//! owns (and measures at checkpoints) with no buffer in between; [`HEADER`] is the first line.
//! Times have four decimals, other reals six, counts none.

use biofilm_analysis::table::{CsvError, Table};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The header line of `timeseries.csv` (without its newline).
pub const HEADER: &str =
    "step,time,temperature,pressure,e_pair,e_backbone,e_crosslink,n_pp,n_pb,x,y,rg,anchored_bacteria";

/// One sample, its fields named as the columns.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Row {
    /// Step.
    pub step: u64,
    /// Time (τ0).
    pub time: f64,
    /// Kinetic temperature (kBT).
    pub temperature: f64,
    /// Pressure.
    pub pressure: f64,
    /// DPD conservative energy per bead.
    pub e_pair: f64,
    /// Backbone bond energy per bead.
    pub e_backbone: f64,
    /// Crosslink bond energy per bead.
    pub e_crosslink: f64,
    /// Polymer–polymer crosslinks.
    pub n_pp: usize,
    /// Polymer–bacterium crosslinks.
    pub n_pb: usize,
    /// x = N_pp / (N_pp + N_pb).
    pub x: f64,
    /// y = N_pb / (N_pp + N_pb).
    pub y: f64,
    /// Mean chain radius of gyration.
    pub rg: f64,
    /// Bacteria with at least one crosslink.
    pub anchored_bacteria: usize,
}

/// One row as its line of the file (without the newline).
pub fn line(r: &Row) -> String {
    format!(
        "{},{:.4},{:.6},{:.6},{:.6},{:.6},{:.6},{},{},{:.6},{:.6},{:.6},{}",
        r.step,
        r.time,
        r.temperature,
        r.pressure,
        r.e_pair,
        r.e_backbone,
        r.e_crosslink,
        r.n_pp,
        r.n_pb,
        r.x,
        r.y,
        r.rg,
        r.anchored_bacteria
    )
}

/// Parses the text of a `timeseries.csv`; `path` names it in errors.
pub fn parse(path: &str, text: &str) -> Result<Vec<Row>, CsvError> {
    Table::parse(path, text)?.records()
}

/// Reads a `timeseries.csv`.
pub fn read(path: &Path) -> Result<Vec<Row>, CsvError> {
    Table::read(path)?.records()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two lines as runs have always written them.
    const OLD: &str = "\
step,time,temperature,pressure,e_pair,e_backbone,e_crosslink,n_pp,n_pb,x,y,rg,anchored_bacteria
100,1.0000,1.012345,23.456789,-3.210000,0.512300,0.000000,0,0,0.000000,0.000000,2.345678,0
12350,123.5000,0.998877,23.111111,-3.200001,0.498765,0.123456,41,17,0.706897,0.293103,2.567890,2
";

    #[test]
    fn old_files_are_read_by_name_and_written_back_byte_for_byte() {
        let rows = parse("timeseries.csv", OLD).unwrap();
        assert_eq!(rows.len(), 2);
        assert_eq!((rows[1].step, rows[1].time, rows[1].n_pp, rows[1].n_pb), (12350, 123.5, 41, 17));
        assert_eq!((rows[1].x, rows[1].anchored_bacteria), (0.706897, 2));
        let mut again = format!("{HEADER}\n");
        for r in &rows {
            again += &(line(r) + "\n");
        }
        assert_eq!(again, OLD);
    }

    #[test]
    fn a_row_is_written_in_the_file_format() {
        let o = Row {
            step: 7,
            time: 0.07,
            temperature: 1.0 / 3.0,
            pressure: 2.0,
            e_pair: -1.5,
            e_backbone: 0.25,
            e_crosslink: 0.0,
            n_pp: 3,
            n_pb: 1,
            x: 0.75,
            y: 0.25,
            rg: 1.0,
            anchored_bacteria: 1,
        };
        assert_eq!(line(&o), "7,0.0700,0.333333,2.000000,-1.500000,0.250000,0.000000,3,1,0.750000,0.250000,1.000000,1");
    }

    #[test]
    fn a_malformed_file_names_file_line_and_column() {
        let bad = OLD.replace("12350,123.5000,0.998877", "12350,123.5000,warm");
        let e = parse("run/timeseries.csv", &bad).unwrap_err().to_string();
        assert_eq!(e, "run/timeseries.csv, line 3, column `temperature`: `warm` is not a number");
        let e = parse("t.csv", &OLD.replace(",41,", ",41.5,")).unwrap_err().to_string();
        assert_eq!(e, "t.csv, line 3, column `n_pp`: `41.5` is not a whole number");
        let e = read(Path::new("/nonexistent/timeseries.csv")).unwrap_err().to_string();
        assert!(e.starts_with("/nonexistent/timeseries.csv: "), "{e}");
    }
}
