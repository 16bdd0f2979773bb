//! Which source a run reads: `sim:NAME`, `replay:FILE` (a CSV v1 file),
//! `recording:FILE` (a `.pnsrec` file of `pns record`; `replay:` of a file
//! named `*.pnsrec` means the same) or `live` (the IIO sensors and GNSS of
//! `[live]` in the configuration).

use pns_sim::Scenario;
use std::path::PathBuf;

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
