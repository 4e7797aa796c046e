//! The simulator: an L3GD20 on a robot (noise model, motion profiles), as a
//! signal source for the mock device and as a recording writer.

use std::path::PathBuf;
use std::process::ExitCode;

/// `l3gd20d simulate PROFILE --output FILE [--seed N] [--minutes M] [--odr HZ] ...`
#[derive(Debug, clap::Args)]
pub struct SimulateArgs {
    /// seed-test | room | static | spin
    pub profile: String,
    #[arg(long, short, value_name = "FILE")]
    pub output: PathBuf,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

pub fn cmd_simulate(_args: SimulateArgs) -> anyhow::Result<ExitCode> {
    crate::cli::not_implemented("simulate")
}
