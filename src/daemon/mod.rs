//! `l3gd20d run` and `l3gd20d record`: the acquisition thread, the correction
//! thread and the control plane, wired together.

pub mod rt;

use std::path::PathBuf;
use std::process::ExitCode;

/// `l3gd20d run [--config FILE] [--mock[=PROFILE]] [--service-prefix P]`
#[derive(Debug, clap::Args)]
pub struct RunArgs {
    /// Configuration file (TOML); defaults apply where it is silent.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Use the register-level mock device with a simulated robot instead of
    /// the configured bus; PROFILE is a `simulate` profile (default: room).
    #[arg(long, value_name = "PROFILE", num_args = 0..=1, default_missing_value = "room", require_equals = true)]
    pub mock: Option<String>,
    /// Prefix of the iceoryx2 service names (default from the config: l3gd20d).
    #[arg(long, value_name = "P")]
    pub service_prefix: Option<String>,
    /// Print the decoded samples / headings to stdout as well.
    #[arg(long)]
    pub print: bool,
}

/// `l3gd20d record --output FILE [--config FILE] [--mock[=PROFILE]] [--duration S]`
#[derive(Debug, clap::Args)]
pub struct RecordArgs {
    /// The recording to write (format v1).
    #[arg(long, short, value_name = "FILE")]
    pub output: PathBuf,
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Record from the mock device with a simulated robot (default profile: room).
    #[arg(long, value_name = "PROFILE", num_args = 0..=1, default_missing_value = "room", require_equals = true)]
    pub mock: Option<String>,
    /// Stop after this many seconds (default: until SIGINT/SIGTERM).
    #[arg(long, value_name = "S")]
    pub duration: Option<f64>,
}

pub fn cmd_run(_args: RunArgs) -> anyhow::Result<ExitCode> {
    crate::cli::not_implemented("run")
}

pub fn cmd_record(_args: RecordArgs) -> anyhow::Result<ExitCode> {
    crate::cli::not_implemented("record")
}
