//! Command-line pieces shared by the command line (`cli`) and the
//! benchmark (`bench`), so that neither imports the other's.

use clap::{Args, ValueEnum};
use std::path::PathBuf;

/// Longest duration a flag takes, s (about 115 days).
pub const MAX_SECONDS: f64 = 1e7;

/// A duration flag in seconds: a finite number within 0..[`MAX_SECONDS`]
/// (`Duration::from_secs_f64` panics on anything else).
pub fn seconds(text: &str) -> Result<f64, String> {
    let value: f64 = text
        .parse()
        .map_err(|_| format!("{text:?} is not a number of seconds"))?;
    if (0.0..=MAX_SECONDS).contains(&value) {
        Ok(value)
    } else {
        Err(format!("{text} s is out of range (0..{MAX_SECONDS:e} s)"))
    }
}

/// Options every process of a system shares.
#[derive(Debug, Clone, Args)]
pub struct SystemArgs {
    /// Configuration file (default: the built-in config/pns.toml).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// User profile laid over the configuration (calibrations; `pns calibrate` writes it).
    #[arg(long, value_name = "FILE")]
    pub profile: Option<PathBuf>,
    /// Service-name prefix (overrides [ipc] service_prefix), e.g. `walk2/`.
    #[arg(long, value_name = "PREFIX")]
    pub prefix: Option<String>,
    /// iceoryx2 domain (file prefix; overrides [ipc] domain): a separate system.
    #[arg(long, value_name = "NAME")]
    pub domain: Option<String>,
}

/// The pipeline processes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ServiceName {
    /// Sensor acquisition.
    Acquisition,
    /// Heading fusion.
    Heading,
    /// Navigation.
    Navigation,
}

impl ServiceName {
    /// The process name.
    pub fn as_str(self) -> &'static str {
        match self {
            ServiceName::Acquisition => "acquisition",
            ServiceName::Heading => "heading",
            ServiceName::Navigation => "navigation",
        }
    }

    /// The fault-injection point at its start (`FAILPOINTS=heading-start=panic`).
    pub fn start_failpoint(self) -> &'static str {
        match self {
            ServiceName::Acquisition => "acquisition-start",
            ServiceName::Heading => "heading-start",
            ServiceName::Navigation => "navigation-start",
        }
    }
}
