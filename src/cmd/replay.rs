//! `l3gd20d replay`: a recording through exactly the daemon's pipeline, the
//! heading CSV to a file or stdout.

use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context as _;

use crate::clock::MonotonicClock;
use crate::config::Config;
use crate::daemon::BiasTableState;
use crate::pipeline::Calibration;
use crate::recording::{HeadingCsvWriter, RecordingError, RecordingReader};
use crate::replay::{
    Pacer, ReplayError, Threads, pipeline_with_state, replay_records, replay_threaded,
};

use super::summary::{ProgressLine, RowSummary, settings_used};

/// `l3gd20d replay FILE [--config FILE] [--calibration FILE] [--state FILE] [--output FILE] [--realtime] [--publish] [--service-prefix P] [--single-thread]`
#[derive(Debug, clap::Args)]
pub struct ReplayArgs {
    /// A recording in format v1.
    pub file: PathBuf,
    /// Configuration file (TOML): its `[pipeline]`, `[calibration]` and `[publish]` settings apply.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// The unit's calibration (from `l3gd20d calibrate`); overrides the config's `[calibration] file`.
    #[arg(long, value_name = "FILE")]
    pub calibration: Option<PathBuf>,
    /// A persisted bias table (`bias-table.toml` from the daemon's `[state] directory`):
    /// the start-up fallback and the provisional heading's bias, as the daemon would have it.
    #[arg(long, value_name = "FILE")]
    pub state: Option<PathBuf>,
    /// Heading output CSV (default: stdout).
    #[arg(long, short, value_name = "FILE")]
    pub output: Option<PathBuf>,
    /// Pace the samples by their `t_s` instead of as fast as possible.
    #[arg(long)]
    pub realtime: bool,
    /// Also publish the heading over iceoryx2.
    #[arg(long)]
    pub publish: bool,
    /// Prefix of the iceoryx2 service names, with --publish (default from the config: l3gd20d).
    #[arg(long, value_name = "P")]
    pub service_prefix: Option<String>,
    /// Everything on one thread (default: reading and writing on threads of their own beside
    /// the pipeline's, except with --realtime or --publish); the output is the same.
    #[arg(long)]
    pub single_thread: bool,
}

/// Opens a recording; a bad file exits 2.
pub(crate) fn open_recording(path: &Path) -> anyhow::Result<RecordingReader<io::BufReader<File>>> {
    Ok(RecordingReader::open(path)?)
}

/// A replay's error as the command reports it: a bad recording exits 2.
pub(crate) fn replay_error(e: ReplayError) -> anyhow::Error {
    match e {
        ReplayError::Input(e) => input_error(e),
        e @ ReplayError::Output(_) => e.into(),
    }
}

fn input_error(e: RecordingError) -> anyhow::Error {
    anyhow::Error::new(e)
}

/// Creates an output file; one that cannot be created is bad usage.
pub(crate) fn create_output(path: &Path) -> anyhow::Result<File> {
    File::create(path).map_err(|e| super::usage(anyhow::anyhow!("{}: {e}", path.display())))
}

/// Loads `--config` and the calibration: `--calibration`, else the config's
/// `[calibration] file` (errors exit 2 and name the file).
pub(crate) fn load_settings(
    config: Option<&Path>,
    calibration: Option<&Path>,
) -> anyhow::Result<(Config, Option<Calibration>)> {
    let config = Config::load_or_default(config)?;
    let calibration = calibration
        .or(config.calibration.file.as_deref())
        .map(crate::calib::file::load)
        .transpose()?;
    Ok((config, calibration))
}

/// Loads `--state FILE`: the daemon's persisted bias table and bias in
/// motion (state [`crate::daemon::BIAS_TABLE_STATE`]); a file that is not
/// one, or whose values are out of range, exits 2 naming the file and the key.
pub(crate) fn load_state(path: Option<&Path>) -> anyhow::Result<BiasTableState> {
    match path {
        None => Ok(BiasTableState::default()),
        Some(p) => crate::state::read_file(
            p,
            crate::daemon::BIAS_TABLE_STATE,
            crate::daemon::check_bias_state,
        )
        .map_err(super::usage),
    }
}

pub fn run(args: ReplayArgs) -> anyhow::Result<ExitCode> {
    let (config, calibration) = load_settings(args.config.as_deref(), args.calibration.as_deref())?;
    let state = load_state(args.state.as_deref())?;
    // Created here, in the thread that uses it (iceoryx2 ports are not Send).
    let mut publisher = if args.publish {
        let settings = config.publish.settings(args.service_prefix.as_deref());
        settings.validate().map_err(super::usage)?;
        Some(crate::publish::Publisher::new(&settings)?)
    } else {
        None
    };
    let start_ns = MonotonicClock::now();
    let mut reader = open_recording(&args.file)?;
    let mut pipeline = pipeline_with_state(&reader, &config.pipeline, calibration.as_ref(), &state);

    // Send: the output may be written on a thread of its own.
    let out: Box<dyn Write + Send> = match &args.output {
        Some(p) => Box::new(BufWriter::with_capacity(1 << 18, create_output(p)?)),
        None => Box::new(BufWriter::with_capacity(1 << 16, io::stdout())),
    };
    let out_name = args
        .output
        .as_ref()
        .map_or_else(|| "stdout".to_string(), |p| p.display().to_string());

    let mut summary = RowSummary::default();
    let mut progress = ProgressLine::new("replay", None);
    let started = std::time::Instant::now();
    let result = (|| -> Result<(), ReplayError> {
        let mut csv = HeadingCsvWriter::new(out).map_err(ReplayError::Output)?;
        let mut pacer = args.realtime.then(|| Pacer::new(MonotonicClock));
        let threads = if args.single_thread || pacer.is_some() || publisher.is_some() {
            Threads::ONE
        } else {
            Threads::DEFAULT
        };
        let replayed = if threads.is_one() {
            replay_records(&mut reader, &mut pipeline, |rec, h| {
                summary.push_with_progress(h, progress.as_mut(), pacer.is_some(), None);
                if let Some(p) = pacer.as_mut() {
                    p.wait(rec.t_s);
                }
                if let Some(publ) = publisher.as_mut() {
                    // The sample's time on this host's monotonic clock.
                    let ts = start_ns + (rec.t_s.max(0.0) * 1e9) as u64;
                    publ.publish(h, ts).map_err(io::Error::other)?;
                    publ.notify().map_err(io::Error::other)?;
                }
                if pacer.is_some() {
                    csv.write(h)?;
                    // At recorded pace a consumer wants each row as it comes.
                    csv.flush()
                } else {
                    csv.write(h)
                }
            })
        } else {
            // The same sink without the pacer and the publisher (iceoryx2
            // ports are not Send), on the output's own thread.
            replay_threaded(&mut reader, &mut pipeline, threads, |_, h| {
                summary.push_with_progress(h, progress.as_mut(), false, None);
                csv.write(h)
            })
        };
        // Whatever happened, the rows written so far reach the output.
        let flushed = csv.finish().map(drop).map_err(ReplayError::Output);
        replayed?;
        flushed
    })();
    if let Some(p) = &progress {
        p.finish();
    }
    // One line on stderr, whatever the output: what was done, with what.
    eprintln!(
        "replay: {}: {} rows, {:.1} s of samples -> {out_name} in {:.2} s; flags seen (rows): {}; \
         {}; {}",
        args.file.display(),
        summary.rows,
        summary.duration_s(),
        started.elapsed().as_secs_f64(),
        summary.flags_seen(),
        summary.calibration_end(),
        settings_used(
            args.config.as_deref(),
            args.calibration.as_deref(),
            config.calibration.file.as_deref()
        ),
    );
    match result {
        Ok(()) => Ok(ExitCode::SUCCESS),
        // A closed pipe (`replay f | head`) is the reader's choice, not a failure.
        Err(ReplayError::Output(e)) if e.kind() == io::ErrorKind::BrokenPipe => {
            Ok(ExitCode::SUCCESS)
        }
        Err(ReplayError::Input(e)) => Err(input_error(e)),
        Err(ReplayError::Output(e)) => Err(e).with_context(|| format!("writing {out_name}")),
    }
}
