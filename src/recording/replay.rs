//! `l3gd20d replay`: a recording through exactly the daemon's pipeline.

use std::path::PathBuf;
use std::process::ExitCode;

/// `l3gd20d replay FILE [--config FILE] [--calibration FILE] [--output FILE] [--realtime] [--publish] [--service-prefix P]`
#[derive(Debug, clap::Args)]
pub struct ReplayArgs {
    /// A recording in format v1.
    pub file: PathBuf,
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    #[arg(long, value_name = "FILE")]
    pub calibration: Option<PathBuf>,
    /// Heading output CSV (default: stdout).
    #[arg(long, short, value_name = "FILE")]
    pub output: Option<PathBuf>,
    /// Pace the samples by their `t_s` instead of as fast as possible.
    #[arg(long)]
    pub realtime: bool,
    /// Also publish the heading over iceoryx2.
    #[arg(long)]
    pub publish: bool,
    #[arg(long, value_name = "P")]
    pub service_prefix: Option<String>,
}

pub fn cmd_replay(_args: ReplayArgs) -> anyhow::Result<ExitCode> {
    crate::cli::not_implemented("replay")
}
