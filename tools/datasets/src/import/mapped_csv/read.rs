//! One pass over one CSV file: every stream laid out in it gets its
//! samples, and every unusable row is counted in the report.

use super::{Column, Files, Kind, Plan};
use crate::import::{BadLine, BadRows, ImportError, ImportReport};
use std::collections::BTreeMap;
use std::io::Read;

/// One stream's samples as read: time (s, before the shift) and values.
#[derive(Debug, Default)]
pub(super) struct Read1 {
    pub(super) samples: Vec<(f64, Vec<f64>)>,
}

type Records<'a> = csv::StringRecordsIntoIter<Box<dyn Read + 'a>>;

/// Reads the streams of one file (all plans share its layout: the first one's).
pub(super) fn read_file(
    files: &dyn Files,
    plans: &[&Plan],
    policy: BadRows,
    report: &mut ImportReport,
    out: &mut BTreeMap<u8, Read1>,
) -> Result<(), ImportError> {
    let Some(first) = plans.first() else {
        return Ok(());
    };
    let (name, mut records) = open(files, first)?;
    let header = read_header(first, &name, &mut records)?;
    let mut resolved = plans
        .iter()
        .map(|p| Columns::resolve(p, header.as_ref(), &name))
        .collect::<Result<Vec<_>, _>>()?;
    let fields_needed = resolved
        .iter()
        .flat_map(|c| c.values.iter().flatten().copied().chain([c.time]))
        .max()
        .map_or(0, |m| m + 1);
    let bad = |report: &mut ImportReport, line: u64, reason: String| {
        report.bad.push(
            BadLine {
                file: name.clone(),
                line,
                reason,
            },
            policy,
        )
    };
    for record in records {
        let record = match record {
            Ok(r) => r,
            Err(e) => {
                let (line, reason) = unreadable_row(e, &name)?;
                bad(report, line, reason)?;
                continue;
            }
        };
        let line = record.position().map_or(0, |p| p.line());
        if record.iter().all(str::is_empty) {
            continue;
        }
        if record.len() < fields_needed {
            bad(
                report,
                line,
                format!(
                    "row has {} fields, the mapping reads {fields_needed} (truncated line?)",
                    record.len()
                ),
            )?;
            continue;
        }
        for c in resolved.iter_mut() {
            match c.sample(&record) {
                None => {}
                Some(Err(reason)) => bad(report, line, reason)?,
                Some(Ok(sample)) => out.entry(c.key).or_default().samples.push(sample),
            }
        }
    }
    Ok(())
}

/// Opens the file of a layout as CSV records.
fn open<'a>(files: &'a dyn Files, first: &Plan) -> Result<(String, Records<'a>), ImportError> {
    let (name, reader) = files
        .open(first.file.as_deref())
        .map_err(|source| ImportError::Io {
            file: files.name(first.file.as_deref()),
            source,
        })?;
    // Quotes are not interpreted (a stray one would swallow the rest of the
    // file): a field in one pair of them is read by [`unquoted`].
    let records = csv::ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .quoting(false)
        .trim(csv::Trim::All)
        .delimiter(first.delimiter)
        .comment(first.comment)
        .from_reader(reader)
        .into_records();
    Ok((name, records))
}

/// A field without one pair of enclosing double quotes.
fn unquoted(field: &str) -> &str {
    field
        .strip_prefix('"')
        .and_then(|f| f.strip_suffix('"'))
        .map_or(field, str::trim)
}

/// The header row, when the layout has one.
fn read_header(
    first: &Plan,
    name: &str,
    records: &mut Records<'_>,
) -> Result<Option<csv::StringRecord>, ImportError> {
    if !first.header {
        return Ok(None);
    }
    match records.next() {
        Some(Ok(h)) => Ok(Some(h)),
        Some(Err(e)) => Err(ImportError::Mapping {
            origin: name.to_owned(),
            reason: format!("unreadable header: {e}"),
        }),
        None => Err(ImportError::MissingStream {
            file: name.to_owned(),
            stream: "any",
        }),
    }
}

/// A row the CSV reader could not split: its line and why, or the I/O
/// error that ends the file.
fn unreadable_row(e: csv::Error, name: &str) -> Result<(u64, String), ImportError> {
    if let csv::ErrorKind::Io(io) = e.kind() {
        return Err(ImportError::Io {
            file: name.to_owned(),
            source: std::io::Error::new(io.kind(), io.to_string()),
        });
    }
    let line = e.position().map_or(0, |p| p.line());
    Ok((line, format!("unreadable row: {e}")))
}

fn resolve(
    column: &Column,
    header: Option<&csv::StringRecord>,
    file: &str,
    kind: Kind,
) -> Result<usize, ImportError> {
    match column {
        Column::Index(i) => Ok(*i),
        Column::Name(name) => header
            .and_then(|h| h.iter().position(|c| unquoted(c) == name))
            .ok_or_else(|| ImportError::Mapping {
                origin: file.to_owned(),
                reason: format!(
                    "{}: no column named {name:?} in the header{}",
                    kind.name(),
                    if header.is_none() {
                        " (the mapping says there is no header: use indices)"
                    } else {
                        ""
                    }
                ),
            }),
    }
}

/// A stream's columns in this file, and the time of its last sample.
struct Columns {
    key: u8,
    kind: Kind,
    time: usize,
    time_scale: f64,
    values: Vec<Option<usize>>,
    scale: f64,
    last_t: Option<f64>,
}

impl Columns {
    fn resolve(
        p: &Plan,
        header: Option<&csv::StringRecord>,
        name: &str,
    ) -> Result<Self, ImportError> {
        let mut values = Vec::with_capacity(p.columns.len());
        for c in &p.columns {
            values.push(match c {
                Some(c) => Some(resolve(c, header, name, p.kind)?),
                None => None,
            });
        }
        Ok(Columns {
            key: p.kind as u8,
            kind: p.kind,
            time: resolve(&p.time, header, name, p.kind)?,
            time_scale: p.time_scale,
            values,
            scale: p.scale,
            last_t: None,
        })
    }

    /// The stream's sample on this row: none when its first value cell is
    /// empty, else the sample (time, scaled values) or why the row is bad.
    fn sample(&mut self, record: &csv::StringRecord) -> Option<Result<(f64, Vec<f64>), String>> {
        let required = if self.kind == Kind::Gnss {
            3
        } else {
            self.values.len()
        };
        let cells: Vec<Option<&str>> = self
            .values
            .iter()
            .map(|i| i.and_then(|i| record.get(i)).map(unquoted))
            .collect();
        let filled = cells
            .iter()
            .take(required)
            .filter(|s| s.is_some_and(|s| !s.is_empty()))
            .count();
        if filled == 0 {
            return None;
        }
        if filled < required {
            return Some(Err(format!(
                "{}: {} of {required} values present (truncated line?)",
                self.kind.name(),
                filled
            )));
        }
        Some(self.parse(record.get(self.time).map(unquoted), &cells, required))
    }

    fn parse(
        &mut self,
        time: Option<&str>,
        cells: &[Option<&str>],
        required: usize,
    ) -> Result<(f64, Vec<f64>), String> {
        let t = number(self.kind, time, "time")? * self.time_scale;
        let mut values = Vec::with_capacity(cells.len());
        for (k, cell) in cells.iter().enumerate() {
            match cell {
                Some(s) if !s.is_empty() => values.push(number(self.kind, Some(s), "value")?),
                // Optional GNSS columns left empty.
                _ if k >= required => values.push(f64::NAN),
                _ => return Err(format!("{} value missing", self.kind.name())),
            }
        }
        if let Some(previous) = self.last_t
            && t <= previous
        {
            let what = if t == previous {
                "repeats"
            } else {
                "goes back from"
            };
            return Err(format!(
                "{} time {t} s {what} the previous sample's ({previous} s)",
                self.kind.name()
            ));
        }
        self.last_t = Some(t);
        if self.kind != Kind::Gnss {
            for v in values.iter_mut() {
                *v *= self.scale;
            }
        }
        Ok((t, values))
    }
}

fn number(kind: Kind, text: Option<&str>, what: &str) -> Result<f64, String> {
    let text = text.unwrap_or_default();
    match text.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        Ok(_) => Err(format!("{} {what} is not finite ({text})", kind.name())),
        Err(_) => Err(format!("{} {what} is not a number: {text:?}", kind.name())),
    }
}
