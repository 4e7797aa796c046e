//! `l3gd20d replay`: a recording through exactly the daemon's pipeline.
//!
//! [`replay_records`] is the core that the CLI, `evaluate`, the tests and the
//! benchmark share: rows in, one [`HeadingOutput`] per row out to a sink.

use std::fs::File;
use std::io::{self, BufRead, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context as _;

use super::{HeadingCsvWriter, Record, RecordingError, RecordingReader};
use crate::clock::{Clock, MonotonicClock};
use crate::config::Config;
use crate::pipeline::{Calibration, DeviceInfo, Pipeline, PipelineInit};
use crate::sample::{HeadingOutput, Sample};

/// `l3gd20d replay FILE [--config FILE] [--calibration FILE] [--output FILE] [--realtime] [--publish] [--service-prefix P]`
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
}

/// Why a replay stopped early.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The recording is malformed (or could not be read) at some row.
    #[error(transparent)]
    Input(#[from] RecordingError),
    /// The sink failed.
    #[error("writing the output: {0}")]
    Output(#[source] io::Error),
}

/// A recording row as the pipeline's input sample (no flags: a recording
/// carries none).
pub fn record_to_sample(r: &Record) -> Sample {
    Sample {
        t_s: r.t_s,
        raw: r.raw,
        temp_raw: r.temp_raw,
        flags: 0,
    }
}

/// The device a recording describes, from its `odr_hz` and `fs_dps`.
pub fn device_info<R: BufRead>(reader: &RecordingReader<R>) -> DeviceInfo {
    DeviceInfo {
        sensitivity_dps: reader.sensitivity_dps(),
        odr_hz: reader.odr_hz(),
    }
}

/// The daemon's pipeline, set up for a recording.
pub fn pipeline_for<R: BufRead>(
    reader: &RecordingReader<R>,
    config: &Config,
    calibration: Option<&Calibration>,
) -> Pipeline {
    let init = PipelineInit {
        calibration: calibration.cloned().unwrap_or_default(),
        ..PipelineInit::default()
    };
    Pipeline::new(config.pipeline.clone(), device_info(reader), init)
}

/// Feeds every row of `reader` through `pipeline` and hands each row with
/// its output to `sink`, in order. Returns the number of rows. On a
/// malformed row, the rows before it have all been given to the sink.
pub fn replay_records<R, F>(
    reader: &mut RecordingReader<R>,
    pipeline: &mut Pipeline,
    mut sink: F,
) -> Result<u64, ReplayError>
where
    R: BufRead,
    F: FnMut(&Record, &HeadingOutput) -> io::Result<()>,
{
    let mut n = 0;
    while let Some(rec) = reader.next_record()? {
        let out = pipeline.push(&record_to_sample(&rec));
        sink(&rec, &out).map_err(ReplayError::Output)?;
        n += 1;
    }
    Ok(n)
}

/// Paces a replay by the recording's `t_s`: sample `t_s` is released at
/// `start + (t_s - t_first)` on the clock.
pub struct Pacer<C: Clock> {
    clock: C,
    start: Option<(u64, f64)>,
}

impl<C: Clock> Pacer<C> {
    pub fn new(clock: C) -> Self {
        Pacer { clock, start: None }
    }

    /// Waits until sample `t_s` is due.
    pub fn wait(&mut self, t_s: f64) {
        let (start_ns, t0) = *self.start.get_or_insert((self.clock.now_ns(), t_s));
        let offset_ns = ((t_s - t0).max(0.0) * 1e9) as u64;
        self.clock.sleep_until_ns(start_ns + offset_ns);
    }
}

/// Opens a recording; a bad file is a usage error (exit 2).
pub fn open_recording(path: &Path) -> anyhow::Result<RecordingReader<io::BufReader<File>>> {
    RecordingReader::open(path).map_err(input_error)
}

/// Maps a recording error to the CLI's exit status: bad input exits 2.
pub fn input_error(e: RecordingError) -> anyhow::Error {
    if e.is_bad_input() {
        crate::cli::usage(e)
    } else {
        anyhow::Error::new(e)
    }
}

/// Loads `--config` and the calibration: `--calibration`, else the config's
/// `[calibration] file` (errors exit 2 and name the file).
pub fn load_settings(
    config: Option<&Path>,
    calibration: Option<&Path>,
) -> anyhow::Result<(Config, Option<Calibration>)> {
    let config = Config::load_or_default(config)?;
    let calibration = calibration
        .or(config.calibration.file.as_deref())
        .map(|p| crate::calib::file::load(p).map_err(crate::cli::usage))
        .transpose()?;
    Ok((config, calibration))
}

pub fn cmd_replay(args: ReplayArgs) -> anyhow::Result<ExitCode> {
    let (config, calibration) = load_settings(args.config.as_deref(), args.calibration.as_deref())?;
    // Created here, in the thread that uses it (iceoryx2 ports are not Send).
    let mut publisher = if args.publish {
        let settings = crate::publish::PublishSettings::from_config(
            &config.publish,
            args.service_prefix.as_deref(),
        );
        settings.validate().map_err(crate::cli::usage)?;
        Some(crate::publish::Publisher::new(&settings)?)
    } else {
        None
    };
    let start_ns = MonotonicClock::now();
    let mut reader = open_recording(&args.file)?;
    let mut pipeline = pipeline_for(&reader, &config, calibration.as_ref());

    let out: Box<dyn Write> = match &args.output {
        Some(p) => {
            let f = File::create(p)
                .map_err(|e| crate::cli::usage(anyhow::anyhow!("{}: {e}", p.display())))?;
            Box::new(BufWriter::with_capacity(1 << 18, f))
        }
        None => Box::new(BufWriter::with_capacity(1 << 16, io::stdout().lock())),
    };
    let out_name = args
        .output
        .as_ref()
        .map_or_else(|| "stdout".to_string(), |p| p.display().to_string());

    let result = (|| -> Result<(), ReplayError> {
        let mut csv = HeadingCsvWriter::new(out).map_err(ReplayError::Output)?;
        let mut pacer = args.realtime.then(|| Pacer::new(MonotonicClock));
        let replayed = replay_records(&mut reader, &mut pipeline, |rec, h| {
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
        });
        // Whatever happened, the rows written so far reach the output.
        let flushed = csv.finish().map(drop).map_err(ReplayError::Output);
        replayed?;
        flushed
    })();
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::clock::VirtualClock;
    use crate::pipeline::PipelineConfig;

    const FILE: &str = "# l3gd20 recording v1\n# odr_hz=100 fs_dps=250\n\
        t_s,gx_raw,gy_raw,gz_raw,temp_raw\n\
        0,0,0,100,5\n0.01,0,0,100,5\n0.02,0,0,1100,5\n0.03,0,0,1100,4\n";

    fn reader(text: &str) -> RecordingReader<&[u8]> {
        RecordingReader::new(text.as_bytes(), "mem.csv").unwrap()
    }

    #[test]
    fn replay_gives_one_output_per_row_through_the_pipeline() {
        let mut r = reader(FILE);
        let mut p = Pipeline::new(
            PipelineConfig {
                startup_s: 0.015,
                ..Default::default()
            },
            device_info(&r),
            PipelineInit::default(),
        );
        let mut outs = Vec::new();
        let n = replay_records(&mut r, &mut p, |rec, h| {
            outs.push((rec.t_s, *h));
            Ok(())
        })
        .unwrap();
        assert_eq!(n, 4);
        assert_eq!(outs.len(), 4);
        assert!(outs.iter().all(|(t, h)| *t == h.t_s));
        assert_eq!(outs[3].1.temperature_c, 1.0);
    }

    #[test]
    fn rows_before_a_malformed_row_reach_the_sink() {
        let text = FILE.replace("0.02,0,0,1100,5", "0.02,0,0,x,5");
        let mut r = reader(&text);
        let mut p = Pipeline::new(
            PipelineConfig::default(),
            device_info(&r),
            PipelineInit::default(),
        );
        let mut n = 0;
        let e = replay_records(&mut r, &mut p, |_, _| {
            n += 1;
            Ok(())
        })
        .unwrap_err();
        assert_eq!(n, 2);
        assert_eq!(
            e.to_string(),
            "mem.csv:6: column gz_raw: expected an integer in -32768..=32767, found \"x\""
        );
    }

    #[test]
    fn sink_errors_stop_the_replay() {
        let mut r = reader(FILE);
        let mut p = Pipeline::new(
            PipelineConfig::default(),
            device_info(&r),
            PipelineInit::default(),
        );
        let e = replay_records(&mut r, &mut p, |_, _| {
            Err(io::Error::from(io::ErrorKind::BrokenPipe))
        })
        .unwrap_err();
        assert!(matches!(e, ReplayError::Output(_)));
    }

    #[test]
    fn pacer_releases_samples_at_their_recorded_offsets() {
        let clock = VirtualClock::new(1_000);
        let mut pacer = Pacer::new(clock.clone());
        pacer.wait(5.0);
        assert_eq!(clock.now_ns(), 1_000);
        pacer.wait(5.25);
        assert_eq!(clock.now_ns(), 1_000 + 250_000_000);
        pacer.wait(7.0);
        assert_eq!(clock.now_ns(), 1_000 + 2_000_000_000);
    }
}
