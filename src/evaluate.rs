//! `l3gd20d evaluate`: replay a recording with truth, report heading error.

use std::path::PathBuf;
use std::process::ExitCode;

/// `l3gd20d evaluate FILE [--config FILE] [--calibration FILE] [--plot FILE.svg]`
#[derive(Debug, clap::Args)]
pub struct EvaluateArgs {
    /// A recording (format v1) with a `truth_heading_deg` column.
    pub file: PathBuf,
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    #[arg(long, value_name = "FILE")]
    pub calibration: Option<PathBuf>,
    /// Write an SVG plot: heading vs truth, and error over time.
    #[arg(long, value_name = "FILE.svg")]
    pub plot: Option<PathBuf>,
}

pub fn cmd_evaluate(_args: EvaluateArgs) -> anyhow::Result<ExitCode> {
    crate::cli::not_implemented("evaluate")
}
