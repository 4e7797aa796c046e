//! The TOML configuration (`config/l3gd20d.toml` documents every key).
//! Parsing (`&str -> Config`) is separate from reading files.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use serde::{Deserialize, Serialize};

use crate::pipeline::PipelineConfig;

/// `l3gd20d check-config FILE`
#[derive(Debug, clap::Args)]
pub struct CheckConfigArgs {
    /// The configuration file to check.
    pub file: PathBuf,
}

/// The whole configuration.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    pub pipeline: PipelineConfig,
}

impl Config {
    /// Parses a config file's text; `origin` names it in errors.
    pub fn parse(text: &str, origin: &Path) -> anyhow::Result<Self> {
        toml::from_str(text)
            .map_err(|e| crate::cli::usage(anyhow::anyhow!("{}: {e}", origin.display())))
    }

    /// Reads and parses a config file (errors exit 2 and name the file).
    pub fn load(path: &Path) -> anyhow::Result<Self> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| crate::cli::usage(anyhow::anyhow!("{}: {e}", path.display())))?;
        Self::parse(&text, path)
    }

    /// `load` when a path is given, the defaults otherwise.
    pub fn load_or_default(path: Option<&Path>) -> anyhow::Result<Self> {
        path.map_or_else(|| Ok(Config::default()), Self::load)
    }
}

pub fn cmd_check_config(_args: CheckConfigArgs) -> anyhow::Result<ExitCode> {
    crate::cli::not_implemented("check-config")
}
