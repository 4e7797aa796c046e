//! `l3gd20d calibrate`: reads the recordings, fits them ([`crate::calib`]),
//! writes the calibration file and prints the fit's report.

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context as _, anyhow};

use super::usage;
use crate::calib::{self, CalibError, FitInput, FitOptions};
use crate::recording::RecordingReader;

/// `l3gd20d calibrate FILE... --output FILE`
#[derive(Debug, clap::Args)]
pub struct CalibrateArgs {
    /// Recordings with `truth_heading_deg` or `# expected_net_rotation_deg=`.
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    /// The calibration TOML to write.
    #[arg(long, short, value_name = "FILE")]
    pub output: PathBuf,
    /// Hold a parameter at a value instead of fitting it (repeatable):
    /// scale_z, tilt_xz, tilt_yz, k_vibration, k_temperature, bias_tempco,
    /// motion_bias_stop_deg (0: no correction at the stops).
    #[arg(long, value_name = "NAME=VALUE")]
    pub fix: Vec<String>,
    /// Longest start-up window, seconds (the still start of each file).
    #[arg(long, default_value_t = 10.0, value_name = "S")]
    pub startup_s: f64,
}

/// A refusal of the fit is the user's to act on: exit 2 when it says so.
fn fit_error(e: CalibError) -> anyhow::Error {
    if e.is_bad_input() {
        usage(e)
    } else {
        anyhow::Error::new(e)
    }
}

/// Reads a recording for the fit (bad input exits 2 and names the file,
/// line and column).
pub fn read_input(path: &Path) -> anyhow::Result<FitInput> {
    let mut reader = RecordingReader::open(path)?;
    let expected_net_rotation_deg = match reader.metadata().get("expected_net_rotation_deg") {
        None => None,
        Some(v) => Some(
            v.trim()
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| {
                    let line = reader
                        .metadata_line("expected_net_rotation_deg")
                        .map_or(String::new(), |l| format!(":{l}"));
                    usage(anyhow!(
                        "{}{line}: metadata expected_net_rotation_deg={v:?} is not a number",
                        path.display()
                    ))
                })?,
        ),
    };
    let sensitivity_dps = reader.sensitivity_dps();
    let mut records = Vec::new();
    while let Some(r) = reader.next_record()? {
        records.push(r);
    }
    Ok(FitInput {
        name: path.display().to_string(),
        sensitivity_dps,
        records,
        expected_net_rotation_deg,
    })
}

/// An output path that cannot be a file (a directory, or in a directory
/// that does not exist) is bad usage (exit 2, as for replay and record),
/// found before the fit runs.
fn check_output(path: &Path) -> anyhow::Result<()> {
    if path.is_dir() {
        return Err(usage(anyhow!("{}: is a directory", path.display())));
    }
    let parent = path.parent().filter(|p| !p.as_os_str().is_empty());
    if let Some(dir) = parent
        && !dir.is_dir()
    {
        return Err(usage(anyhow!(
            "{}: the directory {} does not exist",
            path.display(),
            dir.display()
        )));
    }
    Ok(())
}

/// Runs `l3gd20d calibrate`: nothing is written when the fit is refused.
pub fn run(args: CalibrateArgs) -> anyhow::Result<ExitCode> {
    let mut opts = FitOptions {
        startup_s: args.startup_s,
        ..FitOptions::default()
    };
    if !(args.startup_s.is_finite() && args.startup_s > 0.0) {
        return Err(usage(anyhow!(
            "--startup-s {}: must be a positive number",
            args.startup_s
        )));
    }
    check_output(&args.output)?;
    for f in &args.fix {
        opts.fixed.set(f).map_err(fit_error)?;
    }
    let inputs = args
        .files
        .iter()
        .map(|p| read_input(p))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let fitted = calib::fit(&inputs, &opts).map_err(fit_error)?;
    // Never write what `run` would refuse (or, inside the ranges, accept as
    // nonsense): the fit's result meets the calibration file's limits.
    fitted
        .calibration()
        .validate()
        .map_err(|e| fit_error(CalibError::Degenerate(e)))?;
    let text = calib::file::to_toml(&fitted)?;
    crate::atomic::write_file(&args.output, |w| w.write_all(text.as_bytes()))
        .context("calibrate")?;
    // A closed stdout (`| head`) is no reason to fail: the file is written.
    let mut out = std::io::stdout().lock();
    let _ = writeln!(out, "{}wrote {}", fitted.report(), args.output.display());
    Ok(ExitCode::SUCCESS)
}
