//! `l3gd20d check-config FILE`: prints the effective settings and exits 0,
//! or exits 2 with the errors (each naming the file, line and key).

use std::path::PathBuf;
use std::process::ExitCode;

use crate::config::Config;

/// `l3gd20d check-config FILE`
#[derive(Debug, clap::Args)]
pub struct CheckConfigArgs {
    /// The configuration file to check.
    pub file: PathBuf,
}

/// The calibration file the config names must load too; a device node
/// missing on this machine is only a note (configs are often checked off
/// the robot).
pub fn run(args: CheckConfigArgs) -> anyhow::Result<ExitCode> {
    let config = Config::load(&args.file)?;
    if let Some(file) = &config.calibration.file {
        crate::calib::file::load(file).map_err(|e| {
            super::usage(anyhow::anyhow!(
                "{}: calibration.file: {e:#}",
                args.file.display()
            ))
        })?;
    }
    if let Some(dev) = config.device.effective_path()
        && !dev.exists()
    {
        eprintln!(
            "l3gd20d: note: device.path {} does not exist on this machine",
            dev.display()
        );
    }
    print!(
        "# {}: ok; effective settings (defaults filled in)\n{}",
        args.file.display(),
        config.to_toml()?
    );
    Ok(ExitCode::SUCCESS)
}
