//! The files of `biofilm rheo`: the stress series of each sheared replica
//! (`stress_*.csv`: time, strain, total σ_xz, each part of [`part_names`], N_pp, N_pb; every f64
//! written as its shortest round-tripping decimal, so a finished replica read back is the
//! measurement bit for bit) and the tables of the measurement: `moduli.csv` (amplitude and
//! frequency modes), `viscosity.csv` (steady), `relaxation.csv` and `gk_moduli.csv`
//! (Green–Kubo). Values are written with `{}` (shortest round trip).

use crate::builder::bond_types;
use biofilm_analysis::table::{CsvError, Table};
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use std::path::Path;

/// The tables a measurement writes, one per mode family (a rheology sweep gathers whichever a
/// run has).
pub const TABLES: [&str; 3] = ["moduli.csv", "viscosity.csv", "gk_moduli.csv"];

/// Names of the stress parts, in the order of [`Series::parts`].
pub fn part_names() -> Vec<String> {
    let mut names: Vec<String> = ["kinetic", "conservative", "dissipative", "random"].map(String::from).to_vec();
    names.extend(bond_types::NAMES.iter().map(|s| s.to_string()));
    names.push("rigid".into());
    names.push(CORE_PART.into());
    names
}

/// The name of the bacteria's excluded-volume cores among the stress parts.
pub const CORE_PART: &str = "core";

/// A stress time series of one sheared run.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct Series {
    /// Time since the shear started (τ0).
    pub time: Vec<f64>,
    /// Strain γ(t).
    pub strain: Vec<f64>,
    /// σ_xz of each part ([`part_names`]), part-major.
    pub parts: Vec<Vec<f64>>,
    /// Crosslink counts (N_pp, N_pb) at each sample.
    pub crosslinks: Vec<(usize, usize)>,
}

impl Series {
    /// The total σ_xz at each sample.
    pub fn total(&self) -> Vec<f64> {
        (0..self.time.len()).map(|k| self.parts.iter().map(|p| p[k]).sum()).collect()
    }
}

/// A value with its standard error.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Estimate {
    /// Mean.
    pub value: f64,
    /// Standard error.
    pub err: f64,
}

/// Moduli of one oscillatory point, total and per part.
#[derive(Clone, Debug, Serialize)]
pub struct OscillatoryPoint {
    /// Angular frequency (1/τ0).
    pub omega: f64,
    /// Strain amplitude.
    pub amplitude: f64,
    /// G′ of the total stress.
    pub storage: Estimate,
    /// G″ of the total stress.
    pub loss: Estimate,
    /// (part name, G′, G″) of each stress part.
    pub parts: Vec<(String, Estimate, Estimate)>,
    /// Mean number of p–p and p–b crosslinks over the kept cycles.
    pub crosslinks: (f64, f64),
}

/// Viscosity of one steady point, total and per part.
#[derive(Clone, Debug, Serialize)]
pub struct SteadyPoint {
    /// Shear rate (1/τ0).
    pub rate: f64,
    /// η = ⟨σ_xz⟩/γ̇.
    pub viscosity: Estimate,
    /// (part name, η of the part).
    pub parts: Vec<(String, Estimate)>,
}

/// The stress series as CSV (time, strain, total, each part, N_pp, N_pb).
pub fn series_csv(s: &Series) -> String {
    let mut out = format!("time,strain,sigma_xz,{},n_pp,n_pb\n", part_names().join(","));
    let total = s.total();
    for k in 0..s.time.len() {
        let _ = write!(out, "{},{},{}", s.time[k], s.strain[k], total[k]);
        for p in &s.parts {
            let _ = write!(out, ",{}", p[k]);
        }
        let _ = writeln!(out, ",{},{}", s.crosslinks[k].0, s.crosslinks[k].1);
    }
    out
}

/// Reads back what [`series_csv`] wrote, by column name (the total is recomputed from the parts);
/// `path` names the text in errors.
pub fn parse_series(path: &str, text: &str) -> Result<Series, CsvError> {
    let t = Table::parse(path, text)?;
    let (c_time, c_strain, c_pp, c_pb) = (t.column("time")?, t.column("strain")?, t.column("n_pp")?, t.column("n_pb")?);
    // A series written before the bodies had cores has no `core` column: that part was zero.
    let column = |n: &String| match t.column(n) {
        Err(_) if n == CORE_PART => Ok(None),
        c => c.map(Some),
    };
    let c_parts = part_names().iter().map(column).collect::<Result<Vec<_>, _>>()?;
    let mut s = Series { parts: vec![Vec::new(); c_parts.len()], ..Series::default() };
    for row in &t.rows {
        s.time.push(t.value(row, c_time, "a number")?);
        s.strain.push(t.value(row, c_strain, "a number")?);
        for (part, &c) in s.parts.iter_mut().zip(&c_parts) {
            part.push(match c {
                Some(c) => t.value(row, c, "a number")?,
                None => 0.0,
            });
        }
        s.crosslinks.push((t.value(row, c_pp, "a whole number")?, t.value(row, c_pb, "a whole number")?));
    }
    Ok(s)
}

fn estimates(row: &mut String, e: &[Estimate]) {
    // A part that is zero prints as 0, not -0 (adding +0.0 maps −0.0 to +0.0 and nothing else).
    for x in e {
        let _ = write!(row, ",{},{}", x.value + 0.0, x.err + 0.0);
    }
}

/// `moduli.csv`: ω, γ0, G′ and G″ of the total stress and of each part, with errors, and the
/// mean crosslink counts, one row per point.
pub fn moduli_csv(points: &[OscillatoryPoint]) -> String {
    let mut csv = String::from("omega,gamma0,g_storage,g_storage_err,g_loss,g_loss_err");
    for n in &part_names() {
        let _ = write!(csv, ",g_storage_{n},g_storage_{n}_err,g_loss_{n},g_loss_{n}_err");
    }
    csv.push_str(",n_pp,n_pb\n");
    for p in points {
        let _ = write!(csv, "{},{}", p.omega, p.amplitude);
        estimates(&mut csv, &[p.storage, p.loss]);
        for (_, s, l) in &p.parts {
            estimates(&mut csv, &[*s, *l]);
        }
        let _ = writeln!(csv, ",{},{}", p.crosslinks.0, p.crosslinks.1);
    }
    csv
}

/// `viscosity.csv`: γ̇, η of the total stress and of each part, with errors, one row per rate.
pub fn viscosity_csv(points: &[SteadyPoint]) -> String {
    let mut csv = String::from("rate,viscosity,viscosity_err");
    for n in &part_names() {
        let _ = write!(csv, ",viscosity_{n},viscosity_{n}_err");
    }
    csv.push('\n');
    for p in points {
        let _ = write!(csv, "{}", p.rate);
        estimates(&mut csv, &[p.viscosity]);
        for (_, e) in &p.parts {
            estimates(&mut csv, &[*e]);
        }
        csv.push('\n');
    }
    csv
}

/// `relaxation.csv`: the stress relaxation modulus G(t) as (t, G) rows.
pub fn relaxation_csv(g: &[(f64, f64)]) -> String {
    let mut csv = String::from("time,g\n");
    for (t, v) in g {
        let _ = writeln!(csv, "{t},{v}");
    }
    csv
}

/// Reads a `relaxation.csv` back as (t, G) pairs.
pub fn read_relaxation(path: &Path) -> Result<Vec<(f64, f64)>, CsvError> {
    let t = Table::read(path)?;
    t.rows.iter().map(|row| Ok((t.number(row, "time")?, t.number(row, "g")?))).collect()
}

/// `gk_moduli.csv`: (ω, G′, G″) from G(t), one row per ω.
pub fn gk_moduli_csv(moduli: &[(f64, f64, f64)]) -> String {
    let mut csv = String::from("omega,g_storage,g_loss\n");
    for (w, gs, gl) in moduli {
        let _ = writeln!(csv, "{w},{gs},{gl}");
    }
    csv
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A series whose values are awkward for decimal text: thirds, subnormals, huge and tiny
    /// magnitudes, negative zero.
    fn awkward() -> Series {
        let n = part_names().len();
        let v = |k: usize, j: usize| match (k + j) % 6 {
            0 => 1.0 / 3.0 + k as f64,
            1 => -f64::MIN_POSITIVE / 7.0,
            2 => 1.0e300 / (j + 1) as f64,
            3 => -0.0,
            4 => std::f64::consts::PI * 1e-12,
            _ => f64::from_bits(0x3FF0_0000_0000_0001 + k as u64),
        };
        Series {
            time: (0..5).map(|k| 0.1 * k as f64).collect(),
            strain: (0..5).map(|k| (0.7 * k as f64).sin()).collect(),
            parts: (0..n).map(|j| (0..5).map(|k| v(k, j)).collect()).collect(),
            crosslinks: (0..5).map(|k| (k, 2 * k + 1)).collect(),
        }
    }

    #[test]
    fn derived_tables_print_no_negative_zero() {
        let zero = Estimate { value: -0.0, err: -0.0 };
        let parts = part_names().iter().map(|n| (n.to_string(), zero)).collect();
        let csv = viscosity_csv(&[SteadyPoint { rate: 0.1, viscosity: Estimate { value: 2.5, err: 0.1 }, parts }]);
        assert!(!csv.contains("-0") && csv.lines().nth(1).unwrap().ends_with(",0,0"), "{csv}");
    }

    #[test]
    fn stress_series_round_trip_bit_for_bit() {
        let s = awkward();
        let back = parse_series("stress.csv", &series_csv(&s)).unwrap();
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&back.time), bits(&s.time));
        assert_eq!(bits(&back.strain), bits(&s.strain));
        for (a, b) in back.parts.iter().zip(&s.parts) {
            assert_eq!(bits(a), bits(b));
        }
        assert_eq!(back.crosslinks, s.crosslinks);
        assert_eq!(series_csv(&back), series_csv(&s));
    }

    #[test]
    fn old_stress_series_are_read_and_bad_ones_named() {
        // The layout every finished replica has been written in.
        let names = part_names();
        let mut old = format!("time,strain,sigma_xz,{},n_pp,n_pb\n", names.join(","));
        old += &format!("0.5,0.01,{},{},3,1\n", names.len(), vec!["1"; names.len()].join(","));
        let s = parse_series("old.csv", &old).unwrap();
        assert_eq!((s.time[0], s.strain[0], s.parts[names.len() - 1][0], s.crosslinks[0]), (0.5, 0.01, 1.0, (3, 1)));
        let e = parse_series("stress_p0_r0.csv", &old.replace("0.5,0.01,", "0.5,x,")).unwrap_err().to_string();
        assert_eq!(e, "stress_p0_r0.csv, line 2, column `strain`: `x` is not a number");
        let e = parse_series("s.csv", "time,strain\n0,0\n").unwrap_err().to_string();
        assert_eq!(e, "s.csv: missing column `n_pp`");
        // Written before the cores: no `core` column, read as a zero part.
        let before: Vec<&String> = names.iter().filter(|n| *n != CORE_PART).collect();
        let mut older = format!(
            "time,strain,sigma_xz,{},n_pp,n_pb\n",
            before.iter().map(|n| n.as_str()).collect::<Vec<_>>().join(",")
        );
        older += &format!("0.5,0.01,{},{},3,1\n", before.len(), vec!["1"; before.len()].join(","));
        let s = parse_series("older.csv", &older).unwrap();
        let core = names.iter().position(|n| n == CORE_PART).unwrap();
        assert_eq!((s.parts[core][0], s.parts[0][0]), (0.0, 1.0));
    }

    #[test]
    fn the_green_kubo_relaxation_reads_back() {
        let g = [(0.0, 12.5), (0.01, 1.0 / 3.0), (0.02, -1e-9)];
        let path = std::env::temp_dir().join(format!("biofilm-relaxation-{}.csv", std::process::id()));
        std::fs::write(&path, relaxation_csv(&g)).unwrap();
        assert_eq!(read_relaxation(&path).unwrap(), g);
        std::fs::remove_file(&path).unwrap();
        assert_eq!(gk_moduli_csv(&[(0.5, 1.25, 2.0)]), "omega,g_storage,g_loss\n0.5,1.25,2\n");
    }
}
