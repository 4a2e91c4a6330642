//! The input table of the two-channel fit: one row per measurement of the p–p fraction x at a
//! sticky fraction r and binding energies E_e,pp, E_e,pb (kBT), as written by `biofilm sweep`
//! (`results.csv`, one row per point and replica) or by hand.
//!
//! Required columns: `r`, `x`, `x_err`, `e_pp`, `e_pb`; the sweep's grid keys
//! `bacteria.sticky_fraction`, `crosslinks.e_pp`, `crosslinks.e_pb` are accepted in place of `r`,
//! `e_pp`, `e_pb` when those are absent. Optional: `point` (rows sharing it are replicas of one
//! point), `y`, `y_err` (for plots; otherwise y = 1 − x). Other columns are ignored. The text is
//! read as a [`crate::table::Table`]: quoted fields, blank lines and lines starting with `#`
//! are allowed.

use crate::stats::{ErrorSource, combine_replicas};
use crate::table::{CsvError, Table};
use serde::Serialize;
use std::path::Path;

/// What went wrong reading a table; every variant names the file (`path`).
#[derive(Debug, thiserror::Error)]
pub enum TableError {
    /// A column the two-channel model does not take (K_CL, scheme, τ_G, E_a, crosslink bond) takes several values.
    #[error(
        "{path}: column `{column}` takes {n} values ({values}); the two-channel model has no such input, so fit one \
         value at a time (`biofilm analyze SWEEP_DIR` fits each group of a sweep)"
    )]
    Mixed {
        /// The file.
        path: String,
        /// The column.
        column: String,
        /// How many distinct values.
        n: usize,
        /// The values.
        values: String,
    },
    /// A required column is absent under every accepted name.
    #[error("{path}: missing column `{column}`{}", alias.map(|a| format!(" (or `{a}`)")).unwrap_or_default())]
    MissingColumn {
        /// The table file.
        path: String,
        /// The column's name.
        column: &'static str,
        /// The alias also accepted, if any.
        alias: Option<&'static str>,
    },
    /// A field is not a finite number.
    #[error("{path}, line {line}, column `{column}`: `{value}` is not a finite number")]
    NotNumber {
        /// The table file.
        path: String,
        /// Line number (from 1).
        line: usize,
        /// The column as named in the header.
        column: String,
        /// The field's text.
        value: String,
    },
    /// A fraction lies outside [0, 1].
    #[error("{path}, line {line}, column `{column}`: {value} is outside [0, 1]")]
    OutOfRange {
        /// The table file.
        path: String,
        /// Line number (from 1).
        line: usize,
        /// The column as named in the header.
        column: String,
        /// The value.
        value: f64,
    },
    /// A point that enters the fit (r > 0) has no positive error.
    #[error("{path}, line {line}, column `{column}`: {value} ≤ 0, but the point at r = {r} needs an error")]
    NonPositiveError {
        /// The table file.
        path: String,
        /// Line number (from 1).
        line: usize,
        /// The column as named in the header.
        column: String,
        /// The value.
        value: f64,
        /// The row's sticky fraction.
        r: f64,
    },
    /// The replicas of a point that enters the fit all have the same x.
    #[error("{path}, point `{point}`: its {n} replicas all have x = {x}, so their scatter gives no error")]
    ZeroScatter {
        /// The table file.
        path: String,
        /// The point's id.
        point: String,
        /// Number of replicas.
        n: usize,
        /// The common value.
        x: f64,
    },
    /// Replicas of one point disagree on r or an energy.
    #[error("{path}, line {line}: point `{point}` has {column} = {value} here but {first} in its first row")]
    InconsistentPoint {
        /// The table file.
        path: String,
        /// Line number (from 1).
        line: usize,
        /// The point's id.
        point: String,
        /// The column as named in the header.
        column: String,
        /// This row's value.
        value: f64,
        /// The first row's value.
        first: f64,
    },
    /// The file cannot be read or is not a table (see [`CsvError`]).
    #[error(transparent)]
    Csv(#[from] CsvError),
    /// Too few distinct points with r > 0 for the fit.
    #[error("{path}: {found} distinct points with r > 0; a fit of {params} parameters needs at least {needed}")]
    TooFewPoints {
        /// The table file.
        path: String,
        /// Points with r > 0.
        found: usize,
        /// Fit parameters.
        params: usize,
        /// params + 1 (one degree of freedom).
        needed: usize,
    },
}

/// One point of the fit: the replica average of x at (r, E_e,pp, E_e,pb).
#[derive(Clone, Debug, Serialize)]
pub struct Point {
    /// The `point` column, or the data line number when there is none.
    pub id: String,
    /// Sticky fraction r.
    pub r: f64,
    /// E_e,pp (kBT).
    pub e_pp: f64,
    /// E_e,pb (kBT).
    pub e_pb: f64,
    /// Mean x over the replicas.
    pub x: f64,
    /// Standard error of `x` (replica scatter when n ≥ 2, else the row's `x_err`).
    pub x_err: f64,
    /// Which error `x_err` is.
    pub error_source: ErrorSource,
    /// Mean y (the `y` column, else 1 − x).
    pub y: f64,
    /// Standard error of `y` (like `x_err`, from `y`/`y_err` when present).
    pub y_err: f64,
    /// The replicas' x values (for the bootstrap).
    pub replicas: Vec<f64>,
}

impl Point {
    /// A single-replica point with y = 1 − x (for tables built in code).
    pub fn single(r: f64, e_pp: f64, e_pb: f64, x: f64, x_err: f64) -> Self {
        Point {
            id: format!("r={r}"),
            r,
            e_pp,
            e_pb,
            x,
            x_err,
            error_source: ErrorSource::WithinRun,
            y: 1.0 - x,
            y_err: x_err,
            replicas: vec![x],
        }
    }
}

/// The input of a fit, read from a table.
#[derive(Clone, Debug, Serialize)]
pub struct FitInput {
    /// The file it came from (as given).
    pub path: String,
    /// Its points in order of first appearance.
    pub points: Vec<Point>,
}

struct Row {
    line: usize,
    r: f64,
    e_pp: f64,
    e_pb: f64,
    x: f64,
    x_err: f64,
    y: Option<(f64, f64)>,
}

/// Columns a sweep writes for settings the two-channel model does not take as inputs.
const FIXED_COLUMNS: [&str; 5] = ["k_cl", "scheme", "tau_g", "e_a", "bond"];

impl FitInput {
    /// Reads and checks `path` (see the module documentation).
    pub fn read(path: &Path) -> Result<FitInput, TableError> {
        Self::from_table(Table::read(path)?)
    }

    /// Parses table `text`; `path` names it in errors.
    pub fn parse(path: &str, text: &str) -> Result<FitInput, TableError> {
        Self::from_table(Table::parse(path, text)?)
    }

    /// Checks a table read by [`Table`] and groups its rows into points.
    fn from_table(table: Table) -> Result<FitInput, TableError> {
        let path = table.path.as_str();
        let header = &table.header;
        let find = |column: &'static str, alias: Option<&'static str>| {
            table.find(column).or_else(|| alias.and_then(|a| table.find(a))).ok_or(TableError::MissingColumn {
                path: path.into(),
                column,
                alias,
            })
        };
        let c_r = find("r", Some("bacteria.sticky_fraction"))?;
        let c_x = find("x", None)?;
        let c_xe = find("x_err", None)?;
        let c_pp = find("e_pp", Some("crosslinks.e_pp"))?;
        let c_pb = find("e_pb", Some("crosslinks.e_pb"))?;
        let c_point = table.find("point");
        let c_y = table.find("y").zip(table.find("y_err"));

        // Columns outside the model must be constant.
        let fixed: Vec<usize> =
            header.iter().enumerate().filter(|(_, h)| FIXED_COLUMNS.contains(&h.as_str())).map(|(i, _)| i).collect();
        let mut seen: Vec<Vec<String>> = vec![Vec::new(); fixed.len()];

        // Rows grouped by point id, in order of first appearance.
        let mut groups: Vec<(String, Vec<Row>)> = Vec::new();
        for data in &table.rows {
            let line = data.line;
            let text = |c: usize| table.text(data, c);
            for (k, &c) in fixed.iter().enumerate() {
                if !seen[k].iter().any(|v| v == text(c)) {
                    seen[k].push(text(c).to_string());
                }
            }
            let num = |c: usize| -> Result<f64, TableError> {
                text(c).parse::<f64>().ok().filter(|v| v.is_finite()).ok_or_else(|| TableError::NotNumber {
                    path: path.into(),
                    line,
                    column: header[c].clone(),
                    value: text(c).into(),
                })
            };
            let fraction = |c: usize| -> Result<f64, TableError> {
                let v = num(c)?;
                if (0.0..=1.0).contains(&v) {
                    Ok(v)
                } else {
                    Err(TableError::OutOfRange { path: path.into(), line, column: header[c].clone(), value: v })
                }
            };
            let row = Row {
                line,
                r: fraction(c_r)?,
                x: fraction(c_x)?,
                x_err: num(c_xe)?,
                e_pp: num(c_pp)?,
                e_pb: num(c_pb)?,
                y: match c_y {
                    Some((a, b)) => Some((fraction(a)?, num(b)?)),
                    None => None,
                },
            };
            let id = c_point.map_or_else(|| format!("line {line}"), |c| text(c).to_string());
            match groups.iter_mut().find(|(g, _)| *g == id) {
                Some((_, rows)) => {
                    let first = &rows[0];
                    for (c, value, first) in
                        [(c_r, row.r, first.r), (c_pp, row.e_pp, first.e_pp), (c_pb, row.e_pb, first.e_pb)]
                    {
                        if value != first {
                            return Err(TableError::InconsistentPoint {
                                path: path.into(),
                                line,
                                point: id,
                                column: header[c].clone(),
                                value,
                                first,
                            });
                        }
                    }
                    rows.push(row);
                }
                None => groups.push((id, vec![row])),
            }
        }
        if groups.is_empty() {
            return Err(CsvError::Empty { path: path.into(), what: "data rows" }.into());
        }

        for (k, &c) in fixed.iter().enumerate() {
            if seen[k].len() > 1 {
                return Err(TableError::Mixed {
                    path: path.into(),
                    column: header[c].clone(),
                    n: seen[k].len(),
                    values: seen[k].join(", "),
                });
            }
        }
        let mut points = Vec::with_capacity(groups.len());
        for (id, rows) in groups {
            let first = &rows[0];
            let xs: Vec<f64> = rows.iter().map(|r| r.x).collect();
            if first.r > 0.0 && rows.len() == 1 && first.x_err <= 0.0 {
                return Err(TableError::NonPositiveError {
                    path: path.into(),
                    line: first.line,
                    column: header[c_xe].clone(),
                    value: first.x_err,
                    r: first.r,
                });
            }
            let xe = combine_replicas(&xs, &rows.iter().map(|r| r.x_err).collect::<Vec<_>>());
            if first.r > 0.0 && xe.stderr <= 0.0 {
                return Err(TableError::ZeroScatter { path: path.into(), point: id, n: rows.len(), x: xe.mean });
            }
            let (y, y_err) = match first.y {
                Some(_) => {
                    let ys: Vec<(f64, f64)> = rows.iter().filter_map(|r| r.y).collect();
                    let ye = combine_replicas(
                        &ys.iter().map(|v| v.0).collect::<Vec<_>>(),
                        &ys.iter().map(|v| v.1).collect::<Vec<_>>(),
                    );
                    (ye.mean, ye.stderr)
                }
                None => (1.0 - xe.mean, xe.stderr),
            };
            points.push(Point {
                id,
                r: first.r,
                e_pp: first.e_pp,
                e_pb: first.e_pb,
                x: xe.mean,
                x_err: xe.stderr,
                error_source: xe.error_source,
                y,
                y_err,
                replicas: xs,
            });
        }
        Ok(FitInput { path: path.into(), points })
    }

    /// Checks that at least `params + 1` distinct points have r > 0 (r = 0 carries no
    /// information: the model gives x = 1 there whatever the parameters).
    pub fn require_points(&self, params: usize) -> Result<(), TableError> {
        let found = self.points.iter().filter(|p| p.r > 0.0).count();
        if found < params + 1 {
            return Err(TableError::TooFewPoints { path: self.path.clone(), found, params, needed: params + 1 });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SWEEP: &str = "\
point,replica,seed,bacteria.sticky_fraction,r,e_pp,e_pb,k_cl,x,x_err,y,y_err,n_pp
0,0,1,0.0,0.0,4,4,30,1.0,0.0,0.0,0.0,10
0,1,2,0.0,0.0,4,4,30,1.0,0.0,0.0,0.0,11
1,0,3,0.5,0.5,4,4,30,0.6,0.02,0.4,0.02,12
1,1,4,0.5,0.5,4,4,30,0.7,0.02,0.3,0.02,13
2,0,5,1.0,1.0,4,4,30,0.1,0.03,0.9,0.03,14
";

    #[test]
    fn sweep_rows_are_grouped_into_points_with_replica_errors() {
        let t = FitInput::parse("sweep.csv", SWEEP).unwrap();
        assert_eq!(t.points.len(), 3);
        let p = &t.points[1];
        assert_eq!((p.id.as_str(), p.r, p.replicas.len()), ("1", 0.5, 2));
        assert!((p.x - 0.65).abs() < 1e-12);
        // s = 0.0707, s/√2 = 0.05.
        assert!((p.x_err - 0.05).abs() < 1e-12, "{}", p.x_err);
        assert_eq!(p.error_source, ErrorSource::ReplicaScatter);
        assert!((p.y - 0.35).abs() < 1e-12);
        // One replica: its own error.
        assert_eq!((t.points[2].x_err, t.points[2].error_source), (0.03, ErrorSource::WithinRun));
        // r = 0 needs no error.
        assert_eq!(t.points[0].x_err, 0.0);
        assert!(t.require_points(1).is_ok());
        let e = t.require_points(2).unwrap_err().to_string();
        assert!(e.contains("sweep.csv") && e.contains("2 distinct points") && e.contains("at least 3"), "{e}");
    }

    #[test]
    fn dotted_aliases_stand_in_and_rows_without_point_are_points() {
        let t = FitInput::parse(
            "a.csv",
            "crosslinks.e_pp,crosslinks.e_pb,bacteria.sticky_fraction,x,x_err\n4,5,0.2,0.5,0.1\n4,5,0.2,0.6,0.1\n",
        )
        .unwrap();
        assert_eq!(t.points.len(), 2);
        assert_eq!((t.points[0].e_pp, t.points[0].e_pb, t.points[0].r), (4.0, 5.0, 0.2));
        assert!((t.points[1].y - 0.4).abs() < 1e-12);
    }

    fn err(text: &str) -> String {
        FitInput::parse("bad.csv", text).unwrap_err().to_string()
    }

    #[test]
    fn bad_tables_are_reported_with_file_line_column_and_value() {
        let h = "r,x,x_err,e_pp,e_pb\n";
        assert_eq!(err(""), "bad.csv: no header line");
        assert_eq!(err(h), "bad.csv: no data rows");
        assert_eq!(err("r,x,e_pp,e_pb\n0.1,0.5,4,4\n"), "bad.csv: missing column `x_err`");
        assert_eq!(
            err("x,x_err,e_pp,e_pb\n0.5,0.1,4,4\n"),
            "bad.csv: missing column `r` (or `bacteria.sticky_fraction`)"
        );
        assert_eq!(err(&format!("{h}0.1,0.5,0.1,4\n")), "bad.csv, line 2: 4 fields, the header has 5");
        assert_eq!(err(&format!("{h}0.1,abc,0.1,4,4\n")), "bad.csv, line 2, column `x`: `abc` is not a finite number");
        assert_eq!(
            err(&format!("{h}0.1,0.5,0.1,nan,4\n")),
            "bad.csv, line 2, column `e_pp`: `nan` is not a finite number"
        );
        assert_eq!(err(&format!("{h}0.1,1.5,0.1,4,4\n")), "bad.csv, line 2, column `x`: 1.5 is outside [0, 1]");
        assert_eq!(err(&format!("{h}-0.1,0.5,0.1,4,4\n")), "bad.csv, line 2, column `r`: -0.1 is outside [0, 1]");
        assert_eq!(
            err(&format!("{h}0.0,1,0,4,4\n# comment\n0.3,0.5,0,4,4\n")),
            "bad.csv, line 4, column `x_err`: 0 ≤ 0, but the point at r = 0.3 needs an error"
        );
        assert_eq!(
            err("point,r,x,x_err,e_pp,e_pb\na,0.3,0.5,0.1,4,4\na,0.3,0.5,0.1,4,4\n"),
            "bad.csv, point `a`: its 2 replicas all have x = 0.5, so their scatter gives no error"
        );
        assert_eq!(
            err("point,r,x,x_err,e_pp,e_pb\na,0.3,0.5,0.1,4,4\na,0.4,0.6,0.1,4,4\n"),
            "bad.csv, line 3: point `a` has r = 0.4 here but 0.3 in its first row"
        );
        assert!(
            err("r,x,x_err,e_pp,e_pb,k_cl\n0.1,0.9,0.1,4,4,3\n0.2,0.8,0.1,4,4,300\n")
                .starts_with("bad.csv: column `k_cl` takes 2 values (3, 300)")
        );
        let missing = FitInput::read(Path::new("/nonexistent/t.csv")).unwrap_err().to_string();
        assert!(missing.starts_with("/nonexistent/t.csv: "), "{missing}");
    }
}
