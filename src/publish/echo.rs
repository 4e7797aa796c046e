//! `l3gd20d echo`: print the published heading, like gpspipe.

use std::process::ExitCode;

/// `l3gd20d echo [--service-prefix P] [--count N] [--json]`
#[derive(Debug, clap::Args)]
pub struct EchoArgs {
    #[arg(long, value_name = "P")]
    pub service_prefix: Option<String>,
    /// Stop after N samples.
    #[arg(long, value_name = "N")]
    pub count: Option<u64>,
    /// One JSON object per line.
    #[arg(long)]
    pub json: bool,
}

pub fn cmd_echo(_args: EchoArgs) -> anyhow::Result<ExitCode> {
    crate::cli::not_implemented("echo")
}
