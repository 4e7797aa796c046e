//! The command line (DESIGN.md section 5 is the contract). Each subcommand's
//! arguments live beside the code that runs it; this module only dispatches
//! and maps errors to exit codes: 0 success, 2 bad usage / config / input
//! file, 1 anything else.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// An error caused by what the user gave us (a bad flag, config key or input
/// file). It exits with status 2; the message must name the file, line,
/// column or key at fault.
#[derive(Debug, thiserror::Error)]
#[error(transparent)]
pub struct UsageError(pub anyhow::Error);

/// Wraps any error as a [`UsageError`] (exit status 2).
pub fn usage(e: impl Into<anyhow::Error>) -> anyhow::Error {
    anyhow::Error::new(UsageError(e.into()))
}

/// True when any error in the chain is a [`UsageError`].
pub fn is_usage_error(e: &anyhow::Error) -> bool {
    e.chain().any(|c| c.is::<UsageError>())
}

#[derive(Debug, Parser)]
#[command(
    name = "l3gd20d",
    version,
    about = "L3GD20 gyroscope heading daemon for indoor wheeled robots",
    after_help = "Configuration: /etc/l3gd20d/l3gd20d.toml (check it with `l3gd20d check-config FILE`).\n\
                  More: `l3gd20d COMMAND --help`, `man l3gd20d`, /usr/share/doc/l3gd20d/README.md."
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

// Parsed once per process: the size of the largest variant does not matter.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run the daemon: read the gyro, correct it, publish the heading over iceoryx2.
    Run(crate::daemon::RunArgs),
    /// Feed a recording through the pipeline and write the heading CSV.
    Replay(crate::recording::replay::ReplayArgs),
    /// Record raw samples from a device (real or mock) in recording format v1.
    Record(crate::daemon::RecordArgs),
    /// Write a simulated recording of an L3GD20 on a robot.
    Simulate(crate::sim::SimulateArgs),
    /// Fit a unit's calibration from recordings with known heading or rotation.
    Calibrate(crate::cmd::calibrate::CalibrateArgs),
    /// Replay a recording with truth and report the heading error.
    Evaluate(crate::evaluate::EvaluateArgs),
    /// Print the published heading, one line per sample (like gpspipe).
    Echo(crate::publish::echo::EchoArgs),
    /// Check a configuration file and print the settings it gives.
    CheckConfig(crate::config::CheckConfigArgs),
}

/// Runs the parsed command.
pub fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    match cli.command {
        Command::Run(a) => crate::daemon::cmd_run(a),
        Command::Replay(a) => crate::recording::replay::cmd_replay(a),
        Command::Record(a) => crate::daemon::cmd_record(a),
        Command::Simulate(a) => crate::sim::cmd_simulate(a),
        Command::Calibrate(a) => crate::cmd::calibrate::run(a),
        Command::Evaluate(a) => crate::evaluate::cmd_evaluate(a),
        Command::Echo(a) => crate::publish::echo::cmd_echo(a),
        Command::CheckConfig(a) => crate::config::cmd_check_config(a),
    }
}

/// Says that a subcommand is not built yet and fails (exit 1): no stub pretends.
pub fn not_implemented(what: &str) -> anyhow::Result<ExitCode> {
    anyhow::bail!("{what}: not implemented yet")
}

/// The binary's entry point: parse, run, print the error chain, exit.
pub fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            // clap prints help/version with exit 0 and usage errors with 2.
            let _ = e.print();
            return ExitCode::from(if e.use_stderr() { 2 } else { 0 });
        }
    };
    match run(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("l3gd20d: error: {e:#}");
            ExitCode::from(if is_usage_error(&e) { 2 } else { 1 })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    #[test]
    fn cli_definition_is_consistent() {
        Cli::command().debug_assert();
    }

    #[test]
    fn usage_errors_are_found_under_context() {
        let e = usage(anyhow::anyhow!("bad key")).context("reading config.toml");
        assert!(is_usage_error(&e));
        assert!(!is_usage_error(&anyhow::anyhow!("io failed")));
    }
}
