//! `events.csv`: every crosslink creation and breakage of a run, one line each: the time on the
//! kinetics' clock, the kind (`Create`, `Break`, `Forced`: [`EventKind`]'s serde names), the
//! channel (`pp`, `pb`: [`Channel::name`]), the two beads' tags, the pair's length when its
//! window started, and the time the dynamics saw the event (`applied`: its window's start, where
//! all of a window's events are applied to the bonds). Times and lengths have four decimals.

use crate::kinetics::{Channel, Event, EventKind};
use biofilm_analysis::lifetimes::LinkEvent;
use biofilm_analysis::table::{CsvError, Table};
use serde::{Deserialize, Deserializer};
use std::io::{self, Write};
use std::path::Path;

/// The header line of `events.csv` (without its newline).
pub const HEADER: &str = "time,kind,channel,a,b,length,applied";

/// One logged event, its fields named as the columns.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
pub struct Row {
    /// Time of the event (τ0).
    pub time: f64,
    /// Creation or breakage.
    pub kind: EventKind,
    /// The crosslink's channel.
    #[serde(deserialize_with = "channel")]
    pub channel: Channel,
    /// First tag.
    pub a: u32,
    /// Second tag.
    pub b: u32,
    /// Length of the pair when its window started.
    pub length: f64,
    /// When the event reached the dynamics: the start of its window (τ0).
    pub applied: f64,
}

impl Row {
    /// The row of event `e` of the window that started at `window_start`.
    pub fn new(window_start: f64, e: &Event) -> Row {
        Row {
            time: window_start + e.offset,
            kind: e.kind,
            channel: e.channel,
            a: e.a,
            b: e.b,
            length: e.length,
            applied: window_start,
        }
    }

    /// The event as the lifetime analysis takes it.
    pub fn link_event(&self) -> LinkEvent {
        LinkEvent {
            time: self.time,
            applied: self.applied,
            kind: self.kind,
            channel: self.channel.name().into(),
            a: self.a,
            b: self.b,
        }
    }
}

/// Every channel, to read one back by its name.
const CHANNELS: [Channel; 2] = [Channel::PolymerPolymer, Channel::PolymerBacterium];

/// What a channel field may hold, for the error.
struct AnyChannel;

impl serde::de::Expected for AnyChannel {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        write!(f, "a channel ({})", CHANNELS.map(Channel::name).join(", "))
    }
}

fn channel<'de, D: Deserializer<'de>>(d: D) -> Result<Channel, D::Error> {
    let name = <&str>::deserialize(d)?;
    CHANNELS
        .into_iter()
        .find(|c| c.name() == name)
        .ok_or_else(|| serde::de::Error::invalid_value(serde::de::Unexpected::Str(name), &AnyChannel))
}

/// One row as its line of the file (without the newline).
pub fn line(r: &Row) -> String {
    format!("{:.4},{},{},{},{},{:.4},{:.4}", r.time, r.kind.name(), r.channel.name(), r.a, r.b, r.length, r.applied)
}

/// Writes event `e` of the window that started at `window_start` as one line into `w` (the
/// runner's own file: nothing is buffered here).
pub fn write_event(w: &mut impl Write, window_start: f64, e: &Event) -> io::Result<()> {
    writeln!(w, "{}", line(&Row::new(window_start, e)))
}

/// Parses the text of an `events.csv`; `path` names it in errors.
pub fn parse(path: &str, text: &str) -> Result<Vec<Row>, CsvError> {
    records(path, Table::parse(path, text)?)
}

/// Reads an `events.csv`.
pub fn read(path: &Path) -> Result<Vec<Row>, CsvError> {
    records(&path.display().to_string(), Table::read(path)?)
}

/// The typed rows, or an error that says why a log from before the `applied` column cannot do.
fn records(path: &str, table: Table) -> Result<Vec<Row>, CsvError> {
    if !table.header.iter().any(|h| h == "applied") && table.header.iter().any(|h| h == "time") {
        return Err(CsvError::Syntax {
            path: path.into(),
            line: 1,
            message: "no column `applied`: the log predates 2026-12-16, when events began to record the \
                      window that applied them, which lifetimes on the dynamics' clock need (run it again)"
                .into(),
        });
    }
    table.records()
}

#[cfg(test)]
mod tests {
    use super::*;
    use biofilm_analysis::lifetimes::lifetimes_by_channel;

    /// Lines as runs write them.
    const LOG: &str = "\
time,kind,channel,a,b,length,applied
1.5000,Create,pp,12,345,0.8123,1.5000
1.5000,Create,pb,7,9001,0.6000,1.5000
2.0000,Break,pp,345,12,0.9000,2.0000
2.5000,Forced,pb,7,9001,1.2500,2.5000
";

    #[test]
    fn logs_are_read_as_typed_events_and_written_back_byte_for_byte() {
        let rows = parse("events.csv", LOG).unwrap();
        assert_eq!(rows.len(), 4);
        assert_eq!(
            rows[1],
            Row {
                time: 1.5,
                kind: EventKind::Create,
                channel: Channel::PolymerBacterium,
                a: 7,
                b: 9001,
                length: 0.6,
                applied: 1.5
            }
        );
        assert_eq!((rows[2].kind, rows[3].kind), (EventKind::Break, EventKind::Forced));
        let again: String =
            std::iter::once(HEADER.to_string()).chain(rows.iter().map(line)).map(|l| l + "\n").collect();
        assert_eq!(again, LOG);
        // The analysis reads them as link events.
        let events: Vec<LinkEvent> = rows.iter().map(Row::link_event).collect();
        let by = lifetimes_by_channel(&events, 3.0).unwrap();
        assert_eq!((by["pp"].lifetimes[0].duration, by["pb"].forced), (0.5, 1));
    }

    #[test]
    fn a_log_without_the_applied_column_says_why_it_cannot_do() {
        let old = "time,kind,channel,a,b,length\n1.5000,Create,pp,12,345,0.8123\n";
        let e = parse("run/events.csv", old).unwrap_err().to_string();
        assert!(e.starts_with("run/events.csv, line 1: no column `applied`: the log predates"), "{e}");
    }

    #[test]
    fn the_runner_line_is_the_event_at_its_window_time() {
        let e =
            Event { offset: 0.25, kind: EventKind::Break, a: 3, b: 4, channel: Channel::PolymerPolymer, length: 0.5 };
        let mut out = Vec::new();
        write_event(&mut out, 10.0, &e).unwrap();
        assert_eq!(String::from_utf8(out).unwrap(), "10.2500,Break,pp,3,4,0.5000,10.0000\n");
    }

    #[test]
    fn a_malformed_log_names_file_line_and_column() {
        let e = |text: &str| parse("run/events.csv", text).unwrap_err().to_string();
        let bad = e(&LOG.replace("2.0000,Break", "2.0000,break"));
        assert!(bad.starts_with("run/events.csv, line 4, column `kind`: `break` is not "), "{bad}");
        let bad = e(&LOG.replace(",pb,7,9001,0.6", ",bp,7,9001,0.6"));
        assert!(
            bad.starts_with("run/events.csv, line 3, column `channel`: `bp` is not ") && bad.contains("(pp, pb)"),
            "{bad}"
        );
        assert_eq!(
            e(&LOG.replace(",345,12,", ",x,12,")),
            "run/events.csv, line 4, column `a`: `x` is not a whole number"
        );
    }
}
