//! A sweep's tables: `results.csv` (one row per finished run: point, replica, seed, the point's
//! axis values, the model settings, whether and from when it reached its steady state, the
//! changes of N_pp and N_pb over production, each plateau quantity of [`QUANTITIES`] with its
//! error, the event counts and the wall time) and `points.csv` (per point: axis values, model
//! settings, replicas and steady replicas, each quantity's replica mean and error, then the drift
//! tests of N_pp and N_pb over the replicas and the point's verdict). The axis columns (`case`,
//! then the grid keys) sit between the leading columns and `r`. Tables written before the drift
//! columns existed read with NaN changes and untested points. Reals are written with `{}`
//! (shortest round trip), the wall time with three decimals.
//!
//! A rheology sweep's tables have the columns of the runs' rheology tables instead; they are
//! written and read as plain [`Table`]s (see [`crate::sweep::collect`]).

use crate::config::{Config, CrosslinkBond, Scheme};
use crate::files::{variant_from_name, variant_name};
use biofilm_analysis::stats::{DriftTest, steady_ensemble};
use biofilm_analysis::table::{CsvError, Row, Table};
use std::path::Path;

/// The model settings every row carries after the point's axes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Model {
    /// Sticky fraction r.
    pub r: f64,
    /// E_e,pp (kBT).
    pub e_pp: f64,
    /// E_e,pb (kBT).
    pub e_pb: f64,
    /// K_CL.
    pub k_cl: f64,
    /// τ_G (τ0).
    pub tau_g: f64,
    /// E_a (kBT).
    pub e_a: f64,
    /// Kinetics scheme.
    pub scheme: Scheme,
    /// The crosslink's bond potential.
    pub bond: CrosslinkBond,
}

impl Model {
    /// The columns, in order.
    pub const COLUMNS: [&str; 8] = ["r", "e_pp", "e_pb", "k_cl", "tau_g", "e_a", "scheme", "bond"];

    /// The settings of a run's configuration.
    pub fn of(c: &Config) -> Model {
        let x = &c.crosslinks;
        Model {
            r: c.bacteria.sticky_fraction,
            e_pp: x.e_pp,
            e_pb: x.e_pb,
            k_cl: x.k,
            tau_g: x.tau_g,
            e_a: x.e_a,
            scheme: x.scheme,
            bond: x.bond,
        }
    }

    /// The cells, in [`Model::COLUMNS`] order.
    pub fn cells(&self) -> Vec<String> {
        [self.r, self.e_pp, self.e_pb, self.k_cl, self.tau_g, self.e_a]
            .iter()
            .map(f64::to_string)
            .chain([variant_name(self.scheme), variant_name(self.bond)])
            .collect()
    }

    fn read(t: &Table, row: &Row) -> Result<Model, CsvError> {
        let n = |c: &str| t.number(row, c);
        let c = t.column("scheme")?;
        let scheme = variant_from_name(t.text(row, c)).ok_or_else(|| t.bad_value(row, c, "a scheme (paper, ssa)"))?;
        // Tables written before the bond was a choice have no `bond` column: theirs was harmonic.
        let bond = match t.find("bond") {
            None => CrosslinkBond::Harmonic,
            Some(c) => variant_from_name(t.text(row, c))
                .ok_or_else(|| t.bad_value(row, c, "a crosslink bond (harmonic, confined)"))?,
        };
        Ok(Model {
            r: n("r")?,
            e_pp: n("e_pp")?,
            e_pb: n("e_pb")?,
            k_cl: n("k_cl")?,
            tau_g: n("tau_g")?,
            e_a: n("e_a")?,
            scheme,
            bond,
        })
    }
}

/// The plateau quantities that go into the tables, each with its error.
pub const QUANTITIES: [&str; 7] = ["n_pp", "n_pb", "x", "y", "rg", "anchored_bacteria", "temperature"];

/// Each quantity of [`QUANTITIES`] as (value, error), in that order.
pub type Quantities = [(f64, f64); QUANTITIES.len()];

/// The value and error of quantity `name` of [`QUANTITIES`].
pub fn quantity(q: &Quantities, name: &str) -> (f64, f64) {
    q[QUANTITIES.iter().position(|n| *n == name).unwrap_or_else(|| panic!("{name} is not one of {QUANTITIES:?}"))]
}

fn quantity_header() -> impl Iterator<Item = String> {
    QUANTITIES.iter().flat_map(|q| [q.to_string(), format!("{q}_err")])
}

fn quantity_cells(q: &Quantities) -> impl Iterator<Item = String> + '_ {
    q.iter().flat_map(|(v, e)| [v.to_string(), e.to_string()])
}

/// Column `name` of `row`, NaN where the table has no such column (written before it existed).
fn optional_number(t: &Table, row: &Row, name: &str) -> Result<f64, CsvError> {
    if t.find(name).is_some() { t.number(row, name) } else { Ok(f64::NAN) }
}

/// The drift test whose mean, error and p-value are the three `columns` of `row`: NaN throughout
/// where the table predates it.
fn read_drift(t: &Table, row: &Row, columns: &[&str]) -> Result<DriftTest, CsvError> {
    let n = |k: usize| optional_number(t, row, columns[k]);
    Ok(DriftTest { mean: n(0)?, stderr: n(1)?, p_value: n(2)? })
}

/// The drift columns of `points.csv` after the quantities: N_pp's and N_pb's mean change, its
/// error and p-value, then the point's verdict.
const DRIFT_COLUMNS: [&str; 7] =
    ["drift_n_pp", "drift_n_pp_err", "drift_n_pp_p", "drift_n_pb", "drift_n_pb_err", "drift_n_pb_p", "steady_point"];

fn read_quantities(t: &Table, row: &Row) -> Result<Quantities, CsvError> {
    let mut q = [(0.0, 0.0); QUANTITIES.len()];
    for (k, name) in QUANTITIES.iter().enumerate() {
        q[k] = (t.number(row, name)?, t.number(row, &format!("{name}_err"))?);
    }
    Ok(q)
}

/// The axis columns of a table whose leading columns are `lead`: those between them and `r`.
fn axes_of(t: &Table, lead: &[&str]) -> Result<Vec<String>, CsvError> {
    for (k, name) in lead.iter().enumerate() {
        if t.header.get(k).map(String::as_str) != Some(name) {
            return Err(CsvError::MissingColumn {
                path: t.path.clone(),
                column: format!("{name} (as column {})", k + 1),
            });
        }
    }
    let r = t.column("r")?;
    Ok(t.header[lead.len().min(r)..r].to_vec())
}

fn axis_cells(t: &Table, row: &Row, n: usize, from: usize) -> Vec<String> {
    (from..from + n).map(|c| t.text(row, c).to_string()).collect()
}

/// One finished run of `results.csv`.
#[derive(Clone, Debug, PartialEq)]
pub struct RunResult {
    /// Grid point.
    pub point: usize,
    /// Replica.
    pub replica: usize,
    /// The run's seed.
    pub seed: u64,
    /// The point's axis values as text, in [`Results::axes`] order.
    pub axes: Vec<String>,
    /// The model settings.
    pub model: Model,
    /// Whether it reached a steady state.
    pub steady_state: bool,
    /// Where its steady-state window starts (τ0).
    pub t_steady: f64,
    /// N_pp's and N_pb's change over production (second-half mean minus first-half mean).
    pub changes: [f64; 2],
    /// Plateau values with their errors.
    pub plateaus: Quantities,
    /// Crosslinks created.
    pub events_created: u64,
    /// Crosslinks broken by the kinetics.
    pub events_broken: u64,
    /// Crosslinks broken for exceeding R_max.
    pub events_forced: u64,
    /// Wall time of the run (s).
    pub wall_s: f64,
}

/// `results.csv`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Results {
    /// The axis columns (`case`, then the grid keys).
    pub axes: Vec<String>,
    /// One row per finished run.
    pub rows: Vec<RunResult>,
}

const RESULT_LEAD: [&str; 3] = ["point", "replica", "seed"];

impl Results {
    /// The column names.
    pub fn header(&self) -> Vec<String> {
        let mut h: Vec<String> = RESULT_LEAD.map(String::from).to_vec();
        h.extend(self.axes.iter().cloned());
        h.extend(Model::COLUMNS.map(String::from));
        h.extend(["steady_state", "t_steady", "change_n_pp", "change_n_pb"].map(String::from));
        h.extend(quantity_header());
        h.extend(["events_created", "events_broken", "events_forced", "wall_s"].map(String::from));
        h
    }

    /// The table as CSV text.
    pub fn to_csv(&self) -> String {
        let mut t = Table::new("results.csv", self.header());
        for r in &self.rows {
            let mut cells = vec![r.point.to_string(), r.replica.to_string(), r.seed.to_string()];
            cells.extend(r.axes.iter().cloned());
            cells.extend(r.model.cells());
            cells.extend([r.steady_state.to_string(), r.t_steady.to_string()]);
            cells.extend(r.changes.map(|c| c.to_string()));
            cells.extend(quantity_cells(&r.plateaus));
            cells.extend([r.events_created, r.events_broken, r.events_forced].map(|n| n.to_string()));
            cells.push(format!("{:.3}", r.wall_s));
            t.push(&cells);
        }
        t.to_csv()
    }

    /// Parses a `results.csv`; `path` names it in errors.
    pub fn parse(path: &str, text: &str) -> Result<Results, CsvError> {
        let t = Table::parse(path, text)?;
        let axes = axes_of(&t, &RESULT_LEAD)?;
        let mut rows = Vec::with_capacity(t.rows.len());
        for row in &t.rows {
            let whole = |c: &str| t.value::<u64>(row, t.column(c)?, "a whole number");
            rows.push(RunResult {
                point: whole("point")? as usize,
                replica: whole("replica")? as usize,
                seed: whole("seed")?,
                axes: axis_cells(&t, row, axes.len(), RESULT_LEAD.len()),
                model: Model::read(&t, row)?,
                steady_state: t.value(row, t.column("steady_state")?, "true or false")?,
                t_steady: t.number(row, "t_steady")?,
                changes: [optional_number(&t, row, "change_n_pp")?, optional_number(&t, row, "change_n_pb")?],
                plateaus: read_quantities(&t, row)?,
                events_created: whole("events_created")?,
                events_broken: whole("events_broken")?,
                events_forced: whole("events_forced")?,
                wall_s: t.number(row, "wall_s")?,
            });
        }
        Ok(Results { axes, rows })
    }
}

/// One point of `points.csv`: the means over its finished replicas.
#[derive(Clone, Debug, PartialEq)]
pub struct PointMeans {
    /// Grid point.
    pub point: usize,
    /// The point's axis values as text, in [`Points::axes`] order.
    pub axes: Vec<String>,
    /// The model settings.
    pub model: Model,
    /// Replicas finished.
    pub replicas: usize,
    /// Of which reached a steady state.
    pub steady_replicas: usize,
    /// Replica means with their errors ([`crate::sweep::replica_mean`]).
    pub means: Quantities,
    /// The drift tests of N_pp and N_pb over the replicas' changes
    /// ([`biofilm_analysis::stats::drift_test`]).
    pub drift: [DriftTest; 2],
}

impl PointMeans {
    /// Whether the point is steady by its replicas' drift tests
    /// ([`biofilm_analysis::stats::steady_ensemble`]); `None` with too few replicas.
    pub fn steady(&self) -> Option<bool> {
        steady_ensemble(&self.drift)
    }
}

/// `steady_point`'s text for a verdict.
fn verdict_text(v: Option<bool>) -> String {
    v.map_or("untested".to_string(), |b| b.to_string())
}

/// `points.csv`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Points {
    /// The axis columns (`case`, then the grid keys).
    pub axes: Vec<String>,
    /// One row per point with a finished run.
    pub rows: Vec<PointMeans>,
}

impl Points {
    /// The column names.
    pub fn header(&self) -> Vec<String> {
        let mut h = vec!["point".to_string()];
        h.extend(self.axes.iter().cloned());
        h.extend(Model::COLUMNS.map(String::from));
        h.extend(["replicas", "steady_replicas"].map(String::from));
        h.extend(quantity_header());
        h.extend(DRIFT_COLUMNS.map(String::from));
        h
    }

    /// The text of axis `name` at `row`, if the table has that axis.
    pub fn axis<'a>(&self, row: &'a PointMeans, name: &str) -> Option<&'a str> {
        self.axes.iter().position(|a| a == name).map(|k| row.axes[k].as_str())
    }

    /// The table as CSV text.
    pub fn to_csv(&self) -> String {
        let mut t = Table::new("points.csv", self.header());
        for p in &self.rows {
            let mut cells = vec![p.point.to_string()];
            cells.extend(p.axes.iter().cloned());
            cells.extend(p.model.cells());
            cells.extend([p.replicas.to_string(), p.steady_replicas.to_string()]);
            cells.extend(quantity_cells(&p.means));
            cells.extend(p.drift.iter().flat_map(|d| [d.mean, d.stderr, d.p_value].map(|v| v.to_string())));
            cells.push(verdict_text(p.steady()));
            t.push(&cells);
        }
        t.to_csv()
    }

    /// Parses a `points.csv`; `path` names it in errors.
    pub fn parse(path: &str, text: &str) -> Result<Points, CsvError> {
        let t = Table::parse(path, text)?;
        let axes = axes_of(&t, &["point"])?;
        let mut rows = Vec::with_capacity(t.rows.len());
        for row in &t.rows {
            let whole = |c: &str| t.value::<usize>(row, t.column(c)?, "a whole number");
            rows.push(PointMeans {
                point: whole("point")?,
                axes: axis_cells(&t, row, axes.len(), 1),
                model: Model::read(&t, row)?,
                replicas: whole("replicas")?,
                steady_replicas: whole("steady_replicas")?,
                means: read_quantities(&t, row)?,
                drift: [read_drift(&t, row, &DRIFT_COLUMNS[..3])?, read_drift(&t, row, &DRIFT_COLUMNS[3..6])?],
            });
        }
        Ok(Points { axes, rows })
    }

    /// Reads a `points.csv`.
    pub fn read(path: &Path) -> Result<Points, CsvError> {
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| CsvError::Io { path: name.clone(), source })?;
        Points::parse(&name, &text)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A `results.csv` and a `points.csv` as sweeps wrote them before the crosslink bond was a
    /// choice (one grid key).
    const OLD_RESULTS: &str = "\
point,replica,seed,crosslinks.k,r,e_pp,e_pb,k_cl,tau_g,e_a,scheme,steady_state,t_steady,n_pp,n_pp_err,n_pb,n_pb_err,x,x_err,y,y_err,rg,rg_err,anchored_bacteria,anchored_bacteria_err,temperature,temperature_err,events_created,events_broken,events_forced,wall_s
0,0,1234567,3.0,0.5,4,4,3,0.5,4,ssa,true,3.25,41.5,0.8,17.25,0.5,0.7063829787234043,0.01,0.2936170212765957,0.01,2.5,0.01,1,0,1.0012,0.001,120,80,3,12.346
1,1,99,300.0,0.5,4,4,300,0.5,4,paper,false,9.75,60,1.5,0.5,0.5,0.9917355371900827,0.0082,0.008264462809917356,0.0082,2.25,0.02,0.5,0.5,0.998,0.002,55,30,0,NaN
";
    const OLD_POINTS: &str = "\
point,crosslinks.k,r,e_pp,e_pb,k_cl,tau_g,e_a,scheme,replicas,steady_replicas,n_pp,n_pp_err,n_pb,n_pb_err,x,x_err,y,y_err,rg,rg_err,anchored_bacteria,anchored_bacteria_err,temperature,temperature_err
0,3.0,0.5,4,4,3,0.5,4,ssa,2,1,41.5,0.8,17.25,0.5,0.7063829787234043,0.01,0.2936170212765957,0.01,2.5,0.01,1,0,1.0012,0.001
";

    /// `text` as today's writer spells it: a `bond` column after `scheme`, harmonic in every row;
    /// NaN changes after `t_steady` in `results.csv`; untested drift columns at the end of
    /// `points.csv`.
    fn as_today(text: &str) -> String {
        let bond = text
            .replace(",scheme,", ",scheme,bond,")
            .replace(",ssa,", ",ssa,harmonic,")
            .replace(",paper,", ",paper,harmonic,");
        let mut out: Vec<Vec<String>> = bond.lines().map(|l| l.split(',').map(String::from).collect()).collect();
        match out[0].iter().position(|c| c == "t_steady") {
            Some(k) => out.iter_mut().enumerate().for_each(|(i, l)| {
                let cells = if i == 0 { ["change_n_pp", "change_n_pb"] } else { ["NaN", "NaN"] };
                l.splice(k + 1..k + 1, cells.map(String::from));
            }),
            None => out.iter_mut().enumerate().for_each(|(i, l)| match i {
                0 => l.extend(DRIFT_COLUMNS.map(String::from)),
                _ => l.extend(["NaN"; 6].into_iter().chain(["untested"]).map(String::from)),
            }),
        }
        out.iter().map(|l| l.join(",") + "\n").collect()
    }

    #[test]
    fn old_tables_are_read_by_name_and_written_back_byte_for_byte() {
        let r = Results::parse("results.csv", OLD_RESULTS).unwrap();
        assert_eq!(r.axes, ["crosslinks.k"]);
        let (a, b) = (&r.rows[0], &r.rows[1]);
        assert_eq!((a.point, a.replica, a.seed, a.axes[0].as_str()), (0, 0, 1234567, "3.0"));
        assert_eq!((a.model.k_cl, a.model.scheme, b.model.scheme), (3.0, Scheme::Ssa, Scheme::Paper));
        assert_eq!((a.steady_state, b.steady_state, a.t_steady), (true, false, 3.25));
        assert_eq!(
            (quantity(&a.plateaus, "n_pb"), quantity(&a.plateaus, "temperature")),
            ((17.25, 0.5), (1.0012, 0.001))
        );
        assert_eq!((a.events_created, a.events_forced, a.wall_s), (120, 3, 12.346));
        assert!(b.wall_s.is_nan());
        assert_eq!((a.model.bond, b.model.bond), (CrosslinkBond::Harmonic, CrosslinkBond::Harmonic));
        // Written back with the bond column, which then reads and writes byte for byte.
        assert_eq!(r.to_csv(), as_today(OLD_RESULTS));
        let confined = as_today(OLD_RESULTS).replacen(",ssa,harmonic,", ",ssa,confined,", 1);
        let c = Results::parse("results.csv", &confined).unwrap();
        assert_eq!((c.rows[0].model.bond, c.rows[1].model.bond), (CrosslinkBond::Confined, CrosslinkBond::Harmonic));
        assert_eq!(c.to_csv(), confined);
        let p = Points::parse("points.csv", OLD_POINTS).unwrap();
        assert_eq!(
            (p.rows[0].replicas, p.rows[0].steady_replicas, p.axis(&p.rows[0], "crosslinks.k")),
            (2, 1, Some("3.0"))
        );
        assert_eq!(quantity(&p.rows[0].means, "x"), (0.7063829787234043, 0.01));
        assert_eq!(p.to_csv(), as_today(OLD_POINTS));
        let again = Points::parse("points.csv", &as_today(OLD_POINTS)).unwrap();
        assert_eq!(again.to_csv(), p.to_csv());
        // A sweep without axes: the model columns follow the leading ones.
        let none = Points { axes: Vec::new(), rows: Vec::new() };
        assert_eq!(Points::parse("p.csv", &none.to_csv()).unwrap(), none);
    }

    #[test]
    fn drift_tests_and_the_verdict_round_trip() {
        let mut p = Points::parse("points.csv", OLD_POINTS).unwrap();
        let test = |mean: f64, p_value: f64| DriftTest { mean, stderr: 0.5, p_value };
        p.rows[0].drift = [test(1.25, 0.2), test(-3.0, 0.01)];
        let text = p.to_csv();
        assert!(text.lines().nth(1).unwrap().ends_with(",1.25,0.5,0.2,-3,0.5,0.01,false"), "{text}");
        let back = Points::parse("points.csv", &text).unwrap();
        assert_eq!(back, p);
        assert_eq!(back.rows[0].steady(), Some(false));
        p.rows[0].drift[1].p_value = 0.03;
        assert_eq!(p.rows[0].steady(), Some(true));
        assert!(p.to_csv().ends_with(",true\n"));
        let mut r = Results::parse("results.csv", OLD_RESULTS).unwrap();
        r.rows[0].changes = [2.5, -0.75];
        let back = Results::parse("results.csv", &r.to_csv()).unwrap();
        assert_eq!(back.rows[0].changes, [2.5, -0.75]);
    }

    #[test]
    fn malformed_tables_name_file_line_and_column() {
        let e = |text: &str| Points::parse("sweep/points.csv", text).unwrap_err().to_string();
        assert_eq!(
            e(&OLD_POINTS.replace(",ssa,2,1,", ",ssa,two,1,")),
            "sweep/points.csv, line 2, column `replicas`: `two` is not a whole number"
        );
        assert_eq!(
            e(&OLD_POINTS.replace(",ssa,", ",gillespie,")),
            "sweep/points.csv, line 2, column `scheme`: `gillespie` is not a scheme (paper, ssa)"
        );
        assert_eq!(e(&OLD_POINTS.replace(",x_err,", ",xerr,")), "sweep/points.csv: missing column `x_err`");
        let bad = Results::parse("results.csv", &OLD_RESULTS.replace(",true,", ",yes,")).unwrap_err().to_string();
        assert_eq!(bad, "results.csv, line 2, column `steady_state`: `yes` is not true or false");
        assert_eq!(
            e(&as_today(OLD_POINTS).replace(",harmonic,", ",fene,")),
            "sweep/points.csv, line 2, column `bond`: `fene` is not a crosslink bond (harmonic, confined)"
        );
    }
}
