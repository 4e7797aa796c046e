//! A recording through exactly the daemon's pipeline.
//!
//! [`replay_records`] is the core that `replay`, `evaluate`, the tests and
//! the benchmark share: rows in, one [`HeadingOutput`] per row out to a sink.

use std::io::{self, BufRead};

use crate::clock::Clock;
use crate::pipeline::{
    BiasTable, Calibration, DeviceInfo, MotionBiasPrior, Pipeline, PipelineConfig, PipelineInit,
};
use crate::recording::{Record, RecordingError, RecordingReader};
use crate::sample::{Flags, HeadingOutput, Sample};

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

impl ReplayError {
    /// True when the recording was at fault, not the machine.
    pub fn is_bad_input(&self) -> bool {
        matches!(self, ReplayError::Input(e) if e.is_bad_input())
    }
}

/// A recording row as the pipeline's input sample (no flags: a recording
/// carries none).
pub fn record_to_sample(r: &Record) -> Sample {
    Sample {
        t_s: r.t_s,
        raw: r.raw,
        temp_raw: r.temp_raw,
        flags: Flags::empty(),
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
    config: &PipelineConfig,
    calibration: Option<&Calibration>,
) -> Pipeline {
    pipeline_with_state(reader, config, calibration, BiasTable::default(), None)
}

/// [`pipeline_for`] starting from a persisted bias table and bias in
/// motion (`--state FILE`), as the daemon starts from the ones in its state
/// directory.
pub fn pipeline_with_state<R: BufRead>(
    reader: &RecordingReader<R>,
    config: &PipelineConfig,
    calibration: Option<&Calibration>,
    bias_table: BiasTable,
    motion_bias: Option<MotionBiasPrior>,
) -> Pipeline {
    let init = PipelineInit {
        calibration: calibration.cloned().unwrap_or_default(),
        bias_table,
        motion_bias,
    };
    Pipeline::new(config.clone(), device_info(reader), init)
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::clock::VirtualClock;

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
