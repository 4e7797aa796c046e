//! The TOML configuration (`config/l3gd20d.toml` documents every key).

use std::path::PathBuf;
use std::process::ExitCode;

/// `l3gd20d check-config FILE`
#[derive(Debug, clap::Args)]
pub struct CheckConfigArgs {
    /// The configuration file to check.
    pub file: PathBuf,
}

pub fn cmd_check_config(_args: CheckConfigArgs) -> anyhow::Result<ExitCode> {
    crate::cli::not_implemented("check-config")
}
