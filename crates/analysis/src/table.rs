//! The one table type: a CSV file with a header line, read by column name (the `csv` crate), and
//! written back the same way.
//!
//! Fields may be quoted; fields and names are trimmed; lines starting with `#` and blank lines are
//! skipped. Every error names the file (as given), and where it has one the line (from 1), the
//! column (by its name in the header) and the offending text, so a bad file can be found and
//! fixed. Rows can be read cell by cell ([`Table::number`], [`Table::value`], [`Table::named`])
//! or as serde records whose field names are the column names ([`Table::records`]). (Inside a quoted
//! field spanning lines, a line that is blank or starts with `#` would be taken for a comment: the
//! simulator writes no such fields.)

use serde::de::{DeserializeOwned, IntoDeserializer};
use std::path::Path;
use std::str::FromStr;

/// What a comment or blank line is read as.
const SKIP: &str = "#";

/// What went wrong reading or checking a table; every variant names the file (`path`).
#[derive(Debug, thiserror::Error)]
pub enum CsvError {
    /// The file could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The underlying error.
        source: std::io::Error,
    },
    /// The file has no header line or no data rows.
    #[error("{path}: no {what}")]
    Empty {
        /// The file.
        path: String,
        /// "header line" or "data rows".
        what: &'static str,
    },
    /// A column the reader needs is not in the header.
    #[error("{path}: missing column `{column}`")]
    MissingColumn {
        /// The file.
        path: String,
        /// The column's name.
        column: String,
    },
    /// A row has a different number of fields from the header.
    #[error("{path}, line {line}: {found} fields, the header has {expected}")]
    RowLength {
        /// The file.
        path: String,
        /// Line number (from 1).
        line: usize,
        /// Fields in the header.
        expected: usize,
        /// Fields in the row.
        found: usize,
    },
    /// A field does not hold what its column should.
    #[error("{path}, line {line}, column `{column}`: `{value}` is not {expected}")]
    BadValue {
        /// The file.
        path: String,
        /// Line number (from 1).
        line: usize,
        /// The column as named in the header.
        column: String,
        /// The field's text.
        value: String,
        /// What the column holds ("a number", or the reason serde gave).
        expected: String,
    },
    /// The text is not CSV at all (e.g. not UTF-8).
    #[error("{path}, line {line}: {message}")]
    Syntax {
        /// The file.
        path: String,
        /// Line number (from 1).
        line: usize,
        /// What the CSV reader said.
        message: String,
    },
}

/// One data row: its line in the file and its fields.
#[derive(Clone, Debug)]
pub struct Row {
    /// Line number (from 1) where the row starts.
    pub line: usize,
    cells: csv::StringRecord,
}

impl Row {
    /// The fields, in header order.
    pub fn cells(&self) -> impl Iterator<Item = &str> {
        self.cells.iter()
    }
}

/// A CSV table: the file it came from, its header and its rows (every row as long as the header).
#[derive(Clone, Debug)]
pub struct Table {
    /// The file it came from (as given), which names it in errors.
    pub path: String,
    /// Column names.
    pub header: Vec<String>,
    /// Data rows.
    pub rows: Vec<Row>,
}

impl Table {
    /// Reads `path` (see the module documentation).
    pub fn read(path: &Path) -> Result<Table, CsvError> {
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| CsvError::Io { path: name.clone(), source })?;
        Table::parse(&name, &text)
    }

    /// Parses `text`; `path` names it in errors. A table with a header and no rows is valid.
    pub fn parse(path: &str, text: &str) -> Result<Table, CsvError> {
        // Comment and blank lines become a lone `#`, a record of its own which is skipped below:
        // the reader would skip either itself, but then leave it out of its line numbers.
        let marked: String = text
            .split_inclusive('\n')
            .map(|l| {
                let content = l.trim_end_matches(['\r', '\n']);
                let t = content.trim_start();
                if t.is_empty() || t.starts_with('#') {
                    format!("{SKIP}{}", &l[content.len()..])
                } else {
                    l.to_string()
                }
            })
            .collect();
        let mut reader = csv::ReaderBuilder::new()
            .has_headers(false)
            .flexible(true)
            .trim(csv::Trim::All)
            .from_reader(marked.as_bytes());
        let mut header: Option<Vec<String>> = None;
        let mut rows = Vec::new();
        for record in reader.records() {
            let cells = record.map_err(|e| CsvError::Syntax {
                path: path.into(),
                line: e.position().map_or(0, |p| p.line() as usize),
                message: e.to_string(),
            })?;
            if cells.len() == 1 && &cells[0] == SKIP {
                continue;
            }
            let line = cells.position().map_or(0, |p| p.line() as usize);
            match &header {
                None => header = Some(cells.iter().map(String::from).collect()),
                Some(h) if cells.len() != h.len() => {
                    return Err(CsvError::RowLength { path: path.into(), line, expected: h.len(), found: cells.len() });
                }
                Some(_) => rows.push(Row { line, cells }),
            }
        }
        let header = header.ok_or(CsvError::Empty { path: path.into(), what: "header line" })?;
        Ok(Table { path: path.into(), header, rows })
    }

    /// An empty table with these columns, to be filled with [`Table::push`] and written with
    /// [`Table::to_csv`].
    pub fn new(path: &str, header: Vec<String>) -> Table {
        Table { path: path.into(), header, rows: Vec::new() }
    }

    /// Appends a row (its fields as text, as many as the header has).
    pub fn push<S: AsRef<str>>(&mut self, cells: &[S]) {
        debug_assert_eq!(cells.len(), self.header.len(), "{}: a row as long as the header", self.path);
        let line = self.rows.last().map_or(2, |r| r.line + 1);
        self.rows.push(Row { line, cells: cells.iter().map(AsRef::as_ref).collect() });
    }

    /// The table as CSV text: the header, then one line per row, each ending in a newline
    /// (fields quoted only where they hold a comma, quote or line break).
    pub fn to_csv(&self) -> String {
        let mut w = csv::WriterBuilder::new().flexible(true).from_writer(Vec::new());
        let write = |w: &mut csv::Writer<Vec<u8>>, cells: &mut dyn Iterator<Item = &str>| {
            w.write_record(cells).expect("writing CSV into memory cannot fail");
        };
        write(&mut w, &mut self.header.iter().map(String::as_str));
        for row in &self.rows {
            write(&mut w, &mut row.cells());
        }
        String::from_utf8(w.into_inner().expect("writing CSV into memory cannot fail")).expect("UTF-8 in, UTF-8 out")
    }

    /// Errors unless the table has at least one data row.
    pub fn require_rows(&self) -> Result<(), CsvError> {
        if self.rows.is_empty() {
            return Err(CsvError::Empty { path: self.path.clone(), what: "data rows" });
        }
        Ok(())
    }

    /// Index of column `name`, if the header has it.
    pub fn find(&self, name: &str) -> Option<usize> {
        self.header.iter().position(|h| h == name)
    }

    /// Index of column `name`, or an error naming the file and the column.
    pub fn column(&self, name: &str) -> Result<usize, CsvError> {
        self.find(name).ok_or_else(|| CsvError::MissingColumn { path: self.path.clone(), column: name.into() })
    }

    /// The text of `row` in column `c` (an index from [`Table::column`]).
    pub fn text<'a>(&self, row: &'a Row, c: usize) -> &'a str {
        &row.cells[c]
    }

    /// The error for the field of `row` in column `c` that is not `expected`.
    pub fn bad_value(&self, row: &Row, c: usize, expected: impl Into<String>) -> CsvError {
        CsvError::BadValue {
            path: self.path.clone(),
            line: row.line,
            column: self.header[c].clone(),
            value: row.cells[c].into(),
            expected: expected.into(),
        }
    }

    /// The field of `row` in column `c` parsed with [`FromStr`]; `what` says what it should be
    /// in the error ("a number", "a whole number").
    pub fn value<T: FromStr>(&self, row: &Row, c: usize, what: &str) -> Result<T, CsvError> {
        row.cells[c].parse().map_err(|_| self.bad_value(row, c, what))
    }

    /// The field of `row` in column `name` as a number (NaN and infinities included).
    pub fn number(&self, row: &Row, name: &str) -> Result<f64, CsvError> {
        self.value(row, self.column(name)?, "a number")
    }

    /// The field of `row` in column `c` deserialized from its text with serde: an enum of unit
    /// variants (spelled as its serde names), a string.
    pub fn named<T: DeserializeOwned>(&self, row: &Row, c: usize) -> Result<T, CsvError> {
        T::deserialize(Cell { text: &row.cells[c], column: c }).map_err(|e| self.bad_value(row, c, e.at(c).expected))
    }

    /// Every row as a serde record whose fields are named by the header (extra columns are
    /// ignored unless `T` denies unknown fields; a missing column is a missing field). Numbers
    /// and booleans are parsed from their text, enums of unit variants read by their serde names.
    pub fn records<T: DeserializeOwned>(&self) -> Result<Vec<T>, CsvError> {
        self.rows
            .iter()
            .map(|row| {
                let fields = Fields { header: &self.header, row, next: 0 };
                T::deserialize(serde::de::value::MapAccessDeserializer::new(fields)).map_err(|e: CellError| {
                    match e.column {
                        Some(c) => self.bad_value(row, c, e.expected),
                        None => CsvError::Syntax { path: self.path.clone(), line: row.line, message: e.expected },
                    }
                })
            })
            .collect()
    }
}

/// The fields of a row as a serde map from column name to field.
struct Fields<'a> {
    header: &'a [String],
    row: &'a Row,
    next: usize,
}

impl<'de> serde::de::MapAccess<'de> for Fields<'de> {
    type Error = CellError;

    fn next_key_seed<K: serde::de::DeserializeSeed<'de>>(&mut self, seed: K) -> Result<Option<K::Value>, CellError> {
        match self.header.get(self.next) {
            Some(name) => seed.deserialize(name.as_str().into_deserializer()).map(Some),
            None => Ok(None),
        }
    }

    fn next_value_seed<V: serde::de::DeserializeSeed<'de>>(&mut self, seed: V) -> Result<V::Value, CellError> {
        let cell = Cell { text: &self.row.cells[self.next], column: self.next };
        self.next += 1;
        seed.deserialize(cell).map_err(|e| e.at(self.next - 1))
    }
}

/// A field being deserialized: its text and its column.
struct Cell<'a> {
    text: &'a str,
    column: usize,
}

/// Why a field could not be deserialized, and which column it is in (none: the record as a
/// whole, e.g. a missing field).
#[derive(Debug)]
struct CellError {
    column: Option<usize>,
    expected: String,
}

impl CellError {
    /// The error placed in column `column` (serde's complaint becomes what the field is not:
    /// "valid: unknown variant …").
    fn at(self, column: usize) -> CellError {
        match self.column {
            Some(_) => self,
            None => CellError { column: Some(column), expected: format!("valid: {}", self.expected) },
        }
    }
}

impl std::fmt::Display for CellError {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str(&self.expected)
    }
}

impl std::error::Error for CellError {}

impl serde::de::Error for CellError {
    fn custom<M: std::fmt::Display>(msg: M) -> Self {
        CellError { column: None, expected: msg.to_string() }
    }
}

impl Cell<'_> {
    /// The field parsed with [`FromStr`], or the error saying it should have been `expected`.
    fn parse<T: FromStr>(&self, expected: &str) -> Result<T, CellError> {
        self.text.parse().map_err(|_| CellError { column: Some(self.column), expected: expected.into() })
    }
}

/// Deserializer methods that parse the field's text and visit the value.
macro_rules! parsed {
    ($($method:ident => $visit:ident, $expected:literal;)*) => {
        $(fn $method<V: serde::de::Visitor<'de>>(self, visitor: V) -> Result<V::Value, CellError> {
            let v = self.parse($expected)?;
            visitor.$visit(v)
        })*
    };
}

impl<'de> serde::Deserializer<'de> for Cell<'de> {
    type Error = CellError;

    fn deserialize_any<V: serde::de::Visitor<'de>>(self, visitor: V) -> Result<V::Value, CellError> {
        visitor.visit_borrowed_str(self.text)
    }

    parsed! {
        deserialize_bool => visit_bool, "true or false";
        deserialize_i8 => visit_i8, "a whole number";
        deserialize_i16 => visit_i16, "a whole number";
        deserialize_i32 => visit_i32, "a whole number";
        deserialize_i64 => visit_i64, "a whole number";
        deserialize_u8 => visit_u8, "a whole number";
        deserialize_u16 => visit_u16, "a whole number";
        deserialize_u32 => visit_u32, "a whole number";
        deserialize_u64 => visit_u64, "a whole number";
        deserialize_f32 => visit_f32, "a number";
        deserialize_f64 => visit_f64, "a number";
    }

    fn deserialize_option<V: serde::de::Visitor<'de>>(self, visitor: V) -> Result<V::Value, CellError> {
        if self.text.is_empty() { visitor.visit_none() } else { visitor.visit_some(self) }
    }

    fn deserialize_enum<V: serde::de::Visitor<'de>>(
        self,
        _name: &'static str,
        _variants: &'static [&'static str],
        visitor: V,
    ) -> Result<V::Value, CellError> {
        let text = serde::de::value::BorrowedStrDeserializer::<CellError>::new(self.text);
        visitor.visit_enum(text)
    }

    serde::forward_to_deserialize_any! {
        i128 u128 char str string bytes byte_buf unit unit_struct newtype_struct seq tuple tuple_struct map
        struct identifier ignored_any
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Debug, Deserialize, PartialEq)]
    struct Rec {
        n: u32,
        x: f64,
        kind: String,
    }

    #[test]
    fn rows_are_read_by_name_with_their_lines() {
        let text = "# a comment\nx, n ,kind,extra\n\n1.5,3,\"a,b\",z\n# another\n-2,4,c,z\n";
        let t = Table::parse("t.csv", text).unwrap();
        assert_eq!(t.header, ["x", "n", "kind", "extra"]);
        assert_eq!(t.rows.iter().map(|r| r.line).collect::<Vec<_>>(), [4, 6]);
        assert_eq!(t.number(&t.rows[1], "x").unwrap(), -2.0);
        let recs: Vec<Rec> = t.records().unwrap();
        assert_eq!(recs[0], Rec { n: 3, x: 1.5, kind: "a,b".into() });
        // Written back, the quoted comma stays one field.
        let again = Table::parse("again.csv", &t.to_csv()).unwrap();
        assert_eq!(again.records::<Rec>().unwrap(), recs);
        assert_eq!(t.to_csv(), "x,n,kind,extra\n1.5,3,\"a,b\",z\n-2,4,c,z\n");
    }

    #[test]
    fn errors_name_file_line_column_and_value() {
        let e = |text: &str| Table::parse("bad.csv", text).and_then(|t| t.records::<Rec>()).unwrap_err().to_string();
        assert_eq!(e(""), "bad.csv: no header line");
        assert_eq!(e("n,x,kind\n1,2\n"), "bad.csv, line 2: 2 fields, the header has 3");
        assert_eq!(e("n,x,kind\n1,2,a\n1,abc,a\n"), "bad.csv, line 3, column `x`: `abc` is not a number");
        assert_eq!(e("n,x,kind\n-1,2,a\n"), "bad.csv, line 2, column `n`: `-1` is not a whole number");
        assert!(e("n,kind\n1,a\n").starts_with("bad.csv, line 2: missing field `x`"), "{}", e("n,kind\n1,a\n"));
        let t = Table::parse("t.csv", "a\n1\n").unwrap();
        assert_eq!(t.column("b").unwrap_err().to_string(), "t.csv: missing column `b`");
        assert!(Table::parse("t.csv", "a\n").unwrap().require_rows().is_err());
        let missing = Table::read(Path::new("/nonexistent/t.csv")).unwrap_err().to_string();
        assert!(missing.starts_with("/nonexistent/t.csv: "), "{missing}");
    }

    #[test]
    fn enums_are_read_by_their_serde_names() {
        #[derive(Debug, Deserialize, PartialEq)]
        #[serde(rename_all = "lowercase")]
        enum Mode {
            Fast,
            Slow,
        }
        let t = Table::parse("m.csv", "mode\nfast\nslow\nFast\n").unwrap();
        assert_eq!(t.named::<Mode>(&t.rows[0], 0).unwrap(), Mode::Fast);
        assert_eq!(t.named::<Mode>(&t.rows[1], 0).unwrap(), Mode::Slow);
        let e = t.named::<Mode>(&t.rows[2], 0).unwrap_err().to_string();
        assert!(e.starts_with("m.csv, line 4, column `mode`: `Fast` is not "), "{e}");
    }
}
