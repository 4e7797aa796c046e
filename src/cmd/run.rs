//! `l3gd20d run`: the daemon. Loads and checks the settings (bad ones exit
//! 2), starts logging, then hands over to [`crate::daemon::run`].

use std::path::PathBuf;
use std::process::ExitCode;

use crate::daemon::{Overrides, RunJob};
use crate::publish::text::format_line;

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
    /// Also print the heading to stdout, one line per second.
    #[arg(long)]
    pub watch: bool,
    /// Seed of the mock device's simulated robot.
    #[arg(long, value_name = "N", default_value_t = 1)]
    pub mock_seed: u64,
    /// Stop after this many seconds (default: until SIGTERM/SIGINT).
    #[arg(long, value_name = "S")]
    pub duration: Option<f64>,
}

pub fn run(args: RunArgs) -> anyhow::Result<ExitCode> {
    let overrides = Overrides {
        mock: args.mock.clone(),
        service_prefix: args.service_prefix.clone(),
    };
    let config = crate::daemon::settings(args.config.as_deref(), &overrides)?;
    let log = crate::logging::init(&config.log)?;
    let deadline_ns = super::duration_ns(args.duration, "--duration")?;
    let calibration = crate::daemon::load_calibration(&config)?;
    let publish = config.publish.settings(None);
    publish.validate().map_err(super::usage)?;
    let watch = args.watch.then(|| {
        let mut line = String::new();
        Box::new(move |h: &crate::publish::HeadingV1| {
            line.clear();
            format_line(h, &mut line);
            println!("{line}");
        }) as crate::daemon::correction::Watch
    });
    crate::daemon::run(RunJob {
        config,
        config_path: args.config,
        overrides,
        log,
        calibration,
        publish,
        deadline_ns,
        mock_seed: args.mock_seed,
        watch,
    })?;
    Ok(ExitCode::SUCCESS)
}
