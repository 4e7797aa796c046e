//! The command line (docs/architecture.md section 5 is the contract): one module per
//! subcommand, each holding its flags, its files and terminal output, and
//! the mapping of the domain's errors to exit codes: 0 success, 2 bad usage /
//! config / input file, 1 anything else. The library below never sees a flag.

pub mod calibrate;
pub mod check_config;
pub mod echo;
pub mod evaluate;
pub mod record;
pub mod replay;
pub mod run;
pub mod simulate;
mod summary;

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

/// True when the error is the user's: a [`UsageError`] anywhere in the
/// chain, or a domain error that says its input was bad.
pub fn is_usage_error(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.is::<UsageError>()
            || c.downcast_ref::<crate::config::ConfigError>()
                .is_some_and(|e| e.is_bad_input())
            || c.downcast_ref::<crate::recording::RecordingError>()
                .is_some_and(|e| e.is_bad_input())
            || c.downcast_ref::<crate::daemon::DaemonError>()
                .is_some_and(|e| e.is_bad_input())
            || c.downcast_ref::<crate::daemon::device::GyroError>()
                .is_some_and(|e| e.is_bad_input())
            || c.downcast_ref::<crate::logging::LogError>()
                .is_some_and(|e| e.is_bad_input())
            || c.downcast_ref::<crate::publish::PublishError>()
                .is_some_and(|e| e.is_bad_input())
            || c.downcast_ref::<crate::calib::CalibError>()
                .is_some_and(|e| e.is_bad_input())
            || c.downcast_ref::<crate::calib::file::CalibFileError>()
                .is_some_and(|e| e.is_bad_input())
            || c.is::<crate::evaluate::TruthError>()
    })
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
    Run(run::RunArgs),
    /// Feed a recording through the pipeline and write the heading CSV.
    Replay(replay::ReplayArgs),
    /// Record raw samples from a device (real or mock) in recording format v1.
    Record(record::RecordArgs),
    /// Write a simulated recording of an L3GD20 on a robot.
    Simulate(simulate::SimulateArgs),
    /// Fit a unit's calibration from recordings with known heading or rotation.
    Calibrate(calibrate::CalibrateArgs),
    /// Replay a recording with truth and report the heading error.
    Evaluate(evaluate::EvaluateArgs),
    /// Print the published heading, one line per sample (like gpspipe).
    Echo(echo::EchoArgs),
    /// Check a configuration file and print the settings it gives.
    CheckConfig(check_config::CheckConfigArgs),
}

/// Runs the parsed command.
pub fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    match cli.command {
        Command::Run(a) => run::run(a),
        Command::Replay(a) => replay::run(a),
        Command::Record(a) => record::run(a),
        Command::Simulate(a) => simulate::run(a),
        Command::Calibrate(a) => calibrate::run(a),
        Command::Evaluate(a) => evaluate::run(a),
        Command::Echo(a) => echo::run(a),
        Command::CheckConfig(a) => check_config::run(a),
    }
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

/// A `--duration`-style flag as nanoseconds; anything but a positive number
/// of seconds is bad usage.
pub(crate) fn duration_ns(d: Option<f64>, flag: &str) -> anyhow::Result<Option<u64>> {
    match d {
        None => Ok(None),
        Some(s) if s.is_finite() && s > 0.0 => Ok(Some((s * 1e9) as u64)),
        Some(s) => Err(usage(anyhow::anyhow!(
            "{flag}: {s} is not a positive number of seconds"
        ))),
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
    fn domain_errors_that_blame_the_input_exit_2_under_any_wrapping() {
        use crate::daemon::DaemonError;
        use crate::daemon::device::GyroError;
        let bad = |e: anyhow::Error| is_usage_error(&e.context("opening the gyro"));
        assert!(bad(GyroError::WrongDeviceId(0x33).into()));
        // Transparent wrappers hide the inner error from the chain: the
        // wrapper must say it too.
        assert!(bad(DaemonError::Gyro(GyroError::Setting(
            "device.odr_hz".into()
        ))
        .into()));
        assert!(!bad(
            DaemonError::Gyro(GyroError::Probe("bus".into())).into()
        ));
        assert!(bad(crate::config::ConfigError::Invalid(
            "t.toml:1: x".into()
        )
        .into()));
        assert!(!bad(crate::publish::PublishError::NoDaemon(
            "l3gd20d".into()
        )
        .into()));
        assert!(bad(crate::evaluate::TruthError::Missing {
            file: "f".into()
        }
        .into()));
    }

    #[test]
    fn usage_errors_are_found_under_context() {
        let e = usage(anyhow::anyhow!("bad key")).context("reading config.toml");
        assert!(is_usage_error(&e));
        assert!(!is_usage_error(&anyhow::anyhow!("io failed")));
    }
}
