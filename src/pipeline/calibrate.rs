//! `l3gd20d calibrate`: fit a unit's calibration from recordings.

use std::path::PathBuf;
use std::process::ExitCode;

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

pub fn cmd_calibrate(_args: CalibrateArgs) -> anyhow::Result<ExitCode> {
    crate::cli::not_implemented("calibrate")
}
