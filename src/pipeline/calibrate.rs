//! `l3gd20d calibrate`: fit a unit's calibration from recordings, and the
//! calibration file that `run`, `replay` and `evaluate` take.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use serde::{Deserialize, Serialize};

/// `l3gd20d calibrate FILE... --output FILE`
#[derive(Debug, clap::Args)]
pub struct CalibrateArgs {
    /// Recordings with `truth_heading_deg` or `# expected_net_rotation_deg=`.
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    /// The calibration TOML to write.
    #[arg(long, short, value_name = "FILE")]
    pub output: PathBuf,
}

/// A unit's calibration (the TOML that `calibrate` writes).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Calibration {}

impl Calibration {
    /// Parses a calibration file's text; `origin` names it in errors.
    pub fn parse(text: &str, origin: &Path) -> anyhow::Result<Self> {
        toml::from_str(text)
            .map_err(|e| crate::cli::usage(anyhow::anyhow!("{}: {e}", origin.display())))
    }

    /// Reads and parses a calibration file (errors exit 2 and name the file).
    pub fn load(path: &Path) -> anyhow::Result<Self> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| crate::cli::usage(anyhow::anyhow!("{}: {e}", path.display())))?;
        Self::parse(&text, path)
    }
}

pub fn cmd_calibrate(_args: CalibrateArgs) -> anyhow::Result<ExitCode> {
    crate::cli::not_implemented("calibrate")
}
