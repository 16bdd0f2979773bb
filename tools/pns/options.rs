//! The options every process of a system and every tool attached to one
//! share; their own module so that the tools and the command line both
//! use them without importing each other.

use clap::Args;
use std::path::PathBuf;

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
