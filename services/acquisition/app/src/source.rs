//! Which source a run reads: `sim:NAME`, `replay:FILE` (a CSV v1 file),
//! `recording:FILE` (a `.pnsrec` file of `pns record`; `replay:` of a file
//! named `*.pnsrec` means the same) or `live` (the IIO sensors and GNSS of
//! `[live]` in the configuration).

use pns_sim::Scenario;
use std::path::{Path, PathBuf};

/// A sensor source.
#[derive(Debug, Clone, PartialEq)]
pub enum SourceSpec {
    /// The walk simulator.
    Sim {
        /// Scenario.
        scenario: Scenario,
        /// Seed of every random draw.
        seed: u64,
    },
    /// A CSV v1 recording.
    Replay {
        /// The file.
        path: PathBuf,
    },
    /// A `.pnsrec` recording of a live system's topics.
    Recording {
        /// The file.
        path: PathBuf,
    },
    /// Live sensors: Linux IIO devices and gpsd or an NMEA receiver, as `[live]` configures them.
    Live,
}

/// An unusable `--source`.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("--source {given:?}: {reason}")]
pub struct SourceSpecError {
    /// What was given.
    pub given: String,
    /// Why it is unusable.
    pub reason: String,
}

impl SourceSpec {
    /// Parses `sim:NAME`, `replay:FILE` or `live`; `seed` applies to the simulator.
    pub fn parse(text: &str, seed: u64) -> Result<Self, SourceSpecError> {
        let err = |reason: String| SourceSpecError {
            given: text.to_owned(),
            reason,
        };
        if text == "live" {
            return Ok(SourceSpec::Live);
        }
        match text.split_once(':') {
            Some(("sim", name)) => {
                let scenario = name.parse::<Scenario>().map_err(|e| err(e.to_string()))?;
                Ok(SourceSpec::Sim { scenario, seed })
            }
            Some(("recording", path)) if !path.is_empty() => Ok(SourceSpec::Recording {
                path: PathBuf::from(path),
            }),
            Some(("replay", path)) if !path.is_empty() => {
                let path = PathBuf::from(path);
                let pnsrec = path
                    .extension()
                    .is_some_and(|e| e == pns_formats::pnsrec::EXTENSION);
                Ok(if pnsrec {
                    SourceSpec::Recording { path }
                } else {
                    SourceSpec::Replay { path }
                })
            }
            _ => Err(err(format!(
                "expected sim:NAME ({}), replay:FILE, recording:FILE.pnsrec or live",
                Scenario::ALL.map(Scenario::name).join(", ")
            ))),
        }
    }

    /// The text form, as in `summary.json`.
    pub fn describe(&self) -> String {
        match self {
            SourceSpec::Sim { scenario, .. } => format!("sim:{scenario}"),
            SourceSpec::Replay { path } => format!("replay:{}", path.display()),
            SourceSpec::Recording { path } => format!("recording:{}", path.display()),
            SourceSpec::Live => "live".to_owned(),
        }
    }

    /// True for live sensors (paced by the hardware, never replayed).
    pub fn is_live(&self) -> bool {
        matches!(self, SourceSpec::Live)
    }

    /// True for a recording (lossless by nature).
    pub fn is_recording(&self) -> bool {
        matches!(
            self,
            SourceSpec::Replay { .. } | SourceSpec::Recording { .. }
        )
    }
}

/// What a recording path names, once checked.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InputFile {
    /// A regular file.
    Regular,
    /// A FIFO (named pipe): a stream, read once to its end (when its
    /// writer closes it).
    Fifo,
}

/// A recording path that names no readable file of the right kind.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{path}: {reason}")]
pub struct InputFileError {
    /// The path.
    pub path: String,
    /// What it is instead, and what was expected.
    pub reason: String,
}

/// Checks what `path` is before it is opened (opening a FIFO blocks until
/// a writer comes, silently): a regular file passes; a FIFO passes only
/// where `fifo_ok` (a source read once, front to back); a directory, a
/// device, a socket or nothing at all is refused, saying which and that
/// `expected` (e.g. "a CSV v1 file") was.
pub fn check_input_file(
    path: &Path,
    expected: &str,
    fifo_ok: bool,
) -> Result<InputFile, InputFileError> {
    use std::os::unix::fs::FileTypeExt as _;
    let refuse = |reason: String| InputFileError {
        path: path.display().to_string(),
        reason,
    };
    let meta = std::fs::metadata(path).map_err(|e| match e.kind() {
        std::io::ErrorKind::NotFound => refuse(format!("no such file, expected {expected}")),
        _ => refuse(e.to_string()),
    })?;
    let kind = meta.file_type();
    if kind.is_file() {
        return Ok(InputFile::Regular);
    }
    if kind.is_fifo() && fifo_ok {
        return Ok(InputFile::Fifo);
    }
    let what = if kind.is_dir() {
        "a directory"
    } else if kind.is_fifo() {
        "a FIFO (named pipe)"
    } else if kind.is_socket() {
        "a socket"
    } else if kind.is_char_device() {
        "a character device"
    } else if kind.is_block_device() {
        "a block device"
    } else {
        "not a regular file"
    };
    let hint = if kind.is_fifo() {
        "; a stream of CSV v1 can be read with `pns run --source replay:FIFO`"
    } else {
        ""
    };
    Err(refuse(format!("is {what}, expected {expected}{hint}")))
}

impl SourceSpec {
    /// Checks the file of a recording source before anything opens it:
    /// `replay:` (CSV v1, read once front to back) takes a regular file or
    /// a FIFO, `recording:` (a `.pnsrec`, read by one cursor per input
    /// topic) a regular file only. None for the simulator and live sensors.
    pub fn check_input(&self) -> Result<Option<InputFile>, InputFileError> {
        match self {
            SourceSpec::Replay { path } => check_input_file(path, "a CSV v1 file", true).map(Some),
            SourceSpec::Recording { path } => {
                check_input_file(path, "a .pnsrec file", false).map(Some)
            }
            SourceSpec::Sim { .. } | SourceSpec::Live => Ok(None),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_the_three_forms() {
        assert_eq!(
            SourceSpec::parse("sim:stadium", 3).unwrap(),
            SourceSpec::Sim {
                scenario: Scenario::Stadium,
                seed: 3
            }
        );
        assert_eq!(
            SourceSpec::parse("replay:/tmp/a.csv", 0).unwrap(),
            SourceSpec::Replay {
                path: PathBuf::from("/tmp/a.csv")
            }
        );
        assert_eq!(
            SourceSpec::parse("recording:/tmp/a.pnsrec", 0).unwrap(),
            SourceSpec::Recording {
                path: PathBuf::from("/tmp/a.pnsrec")
            }
        );
        // replay: dispatches on the extension.
        assert_eq!(
            SourceSpec::parse("replay:b.pnsrec", 0).unwrap(),
            SourceSpec::Recording {
                path: PathBuf::from("b.pnsrec")
            }
        );
        assert!(
            SourceSpec::parse("recording:b.pnsrec", 0)
                .unwrap()
                .is_recording()
        );
        assert_eq!(SourceSpec::parse("live", 0).unwrap(), SourceSpec::Live);
        assert!(SourceSpec::Live.is_live() && !SourceSpec::Live.is_recording());
        let err = SourceSpec::parse("sim:moon", 0).unwrap_err();
        assert!(err.to_string().contains("moon"), "{err}");
        assert!(SourceSpec::parse("file.csv", 0).is_err());
    }
}
