//! Replay a recording with truth and measure the heading error.
//!
//! The truth is either the `truth_heading_deg` column (an error per row:
//! final, maximum and RMS) or, without it, an `expected_net_rotation_deg`
//! metadata line (only the final error). The error is heading minus truth,
//! both unwrapped, the truth taken relative to its first value (the heading
//! starts at 0).

use std::io::{self, BufRead};

use crate::recording::{RecordingReader, reader::TRUTH_COLUMN};
use crate::replay::{ReplayError, record_to_sample};

/// Heading error statistics over a run: push (heading, truth) pairs in
/// order. Pure: no I/O.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ErrorStats {
    n: u64,
    sum_sq: f64,
    max_abs: f64,
    last: f64,
    truth0: Option<f64>,
    truth_prev: f64,
    truth_turns: f64,
}

impl ErrorStats {
    /// Adds one sample: the (unwrapped) heading and the truth, degrees.
    /// The truth is unwrapped here (a step of more than 180 degrees between
    /// consecutive values is a wrap) and taken relative to its first value.
    /// Returns this sample's error.
    pub fn push(&mut self, heading_deg: f64, truth_deg: f64) -> f64 {
        let truth = match self.truth0 {
            None => {
                self.truth0 = Some(truth_deg);
                self.truth_prev = truth_deg;
                0.0
            }
            Some(t0) => {
                let step = truth_deg - self.truth_prev;
                if step > 180.0 {
                    self.truth_turns -= 360.0;
                } else if step < -180.0 {
                    self.truth_turns += 360.0;
                }
                self.truth_prev = truth_deg;
                truth_deg + self.truth_turns - t0
            }
        };
        let e = heading_deg - truth;
        self.n += 1;
        self.sum_sq += e * e;
        self.max_abs = self.max_abs.max(e.abs());
        self.last = e;
        e
    }

    /// Number of samples pushed.
    pub fn count(&self) -> u64 {
        self.n
    }

    /// The error of the last sample (0 when empty).
    pub fn final_deg(&self) -> f64 {
        self.last
    }

    /// The largest absolute error.
    pub fn max_abs_deg(&self) -> f64 {
        self.max_abs
    }

    /// Root mean square error (0 when empty).
    pub fn rms_deg(&self) -> f64 {
        if self.n == 0 {
            0.0
        } else {
            (self.sum_sq / self.n as f64).sqrt()
        }
    }
}

/// How well the stated heading std covers the error: over the running
/// samples (CALIBRATING clear) with a truth, the share whose
/// |error| <= 3 x heading_std_deg (a Gaussian 3-sigma band holds 99.7 %).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Coverage {
    /// Running samples with a truth.
    pub running: u64,
    /// Of those, within 3 std.
    pub covered: u64,
    /// Of the running ones, flagged DEGRADED.
    pub degraded: u64,
}

impl Coverage {
    /// Adds one sample's error and output.
    pub fn push(&mut self, error_deg: f64, h: &crate::sample::HeadingOutput) {
        use crate::sample::Flags;
        if h.flags.contains(Flags::CALIBRATING) {
            return;
        }
        self.running += 1;
        self.covered += u64::from(error_deg.abs() <= 3.0 * h.heading_std_deg);
        self.degraded += u64::from(h.flags.contains(Flags::DEGRADED));
    }

    /// The covered share in percent (`None` without running samples).
    pub fn percent(&self) -> Option<f64> {
        (self.running > 0).then(|| 100.0 * self.covered as f64 / self.running as f64)
    }
}

/// Where a recording's truth comes from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Truth {
    /// The `truth_heading_deg` column.
    Column,
    /// `# expected_net_rotation_deg=`: the heading change over the whole file.
    NetRotation(f64),
}

/// The metadata key of a recording's net rotation.
pub const NET_ROTATION_KEY: &str = "expected_net_rotation_deg";

/// A recording that cannot be evaluated: always the recording's fault.
#[derive(Debug, thiserror::Error)]
pub enum TruthError {
    #[error(
        "{file}: metadata {}: expected a number of degrees, found {value:?}",
        NET_ROTATION_KEY
    )]
    BadNetRotation { file: String, value: String },
    #[error(
        "{file}: no truth: expected a {} column or an {} metadata line",
        TRUTH_COLUMN,
        NET_ROTATION_KEY
    )]
    Missing { file: String },
    #[error("{file}: no samples")]
    NoSamples { file: String },
    #[error("{file}: column {}: no truth values (all empty or NaN)", TRUTH_COLUMN)]
    NoTruthValues { file: String },
}

/// The truth a recording carries.
pub fn truth_of<R: BufRead>(reader: &RecordingReader<R>) -> Result<Truth, TruthError> {
    if reader.has_truth() {
        return Ok(Truth::Column);
    }
    match reader.metadata().get(NET_ROTATION_KEY) {
        Some(v) => match v.split_whitespace().next().map(str::parse::<f64>) {
            Some(Ok(x)) if x.is_finite() => Ok(Truth::NetRotation(x)),
            _ => Err(TruthError::BadNetRotation {
                file: reader.file().to_string(),
                value: v.to_string(),
            }),
        },
        None => Err(TruthError::Missing {
            file: reader.file().to_string(),
        }),
    }
}

/// Keeps at most `cap` evenly spaced points of a stream of unknown length
/// (for the plot of a file too long to hold): when full, every other point
/// is dropped and the stride doubles.
#[derive(Clone, Debug)]
pub struct Decimator<T> {
    cap: usize,
    stride: u64,
    seen: u64,
    points: Vec<T>,
}

impl<T> Decimator<T> {
    pub fn new(cap: usize) -> Self {
        Decimator {
            cap: cap.max(2),
            stride: 1,
            seen: 0,
            points: Vec::new(),
        }
    }

    pub fn push(&mut self, p: T) {
        if self.seen.is_multiple_of(self.stride) {
            if self.points.len() == self.cap {
                let mut i = 0;
                self.points.retain(|_| {
                    i += 1;
                    i % 2 == 1
                });
                self.stride *= 2;
                if !self.seen.is_multiple_of(self.stride) {
                    self.seen += 1;
                    return;
                }
            }
            self.points.push(p);
        }
        self.seen += 1;
    }

    pub fn points(&self) -> &[T] {
        &self.points
    }
}

/// One plotted point: time, heading, truth, error, the stated heading std
/// (degrees) and the flags (for the shaded calibrating and degraded spans).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlotPoint {
    pub t_s: f64,
    pub heading_deg: f64,
    pub truth_deg: f64,
    pub error_deg: f64,
    pub heading_std_deg: f64,
    pub flags: crate::sample::Flags,
}

/// The outcome of an evaluation.
#[derive(Clone, Debug)]
pub struct Evaluation {
    pub truth: Truth,
    pub samples: u64,
    pub duration_s: f64,
    pub final_heading_deg: f64,
    /// Per-row errors (empty for [`Truth::NetRotation`]).
    pub stats: ErrorStats,
    /// Final heading minus the truth's total change.
    pub final_error_deg: f64,
    /// The 3-std coverage of the error (truth column only).
    pub coverage: Coverage,
}

impl Evaluation {
    /// Refuses an evaluation without samples or, with a truth column,
    /// without a single truth value: there is nothing to report.
    pub fn check(&self, file: &str) -> Result<(), TruthError> {
        let file = file.to_string();
        if self.samples == 0 {
            return Err(TruthError::NoSamples { file });
        }
        if self.truth == Truth::Column && self.stats.count() == 0 {
            return Err(TruthError::NoTruthValues { file });
        }
        Ok(())
    }

    /// The report that `evaluate` prints: `key: value` lines.
    pub fn report(&self, file: &str) -> String {
        let mut s = format!("file: {file}\n");
        match self.truth {
            Truth::Column => s += &format!("truth: column {TRUTH_COLUMN}\n"),
            Truth::NetRotation(x) => {
                s += &format!("truth: metadata expected_net_rotation_deg={x}\n")
            }
        }
        s += &format!("samples: {}\n", self.samples);
        s += &format!("duration_s: {:.3}\n", self.duration_s);
        s += &format!("final_heading_deg: {:.6}\n", self.final_heading_deg);
        s += &format!("final_error_deg: {:.6}\n", self.final_error_deg);
        if self.truth == Truth::Column {
            s += &format!("max_abs_error_deg: {:.6}\n", self.stats.max_abs_deg());
            s += &format!("rms_error_deg: {:.6}\n", self.stats.rms_deg());
            s += &format!("truth_samples: {}\n", self.stats.count());
        }
        s
    }
}

/// Replays `reader` and measures the heading error against its truth.
/// `each` sees every output row with its (truth, error) when the row has
/// truth, and the bytes read so far (for a CSV, a plot, progress).
pub fn evaluate_records<R, F>(
    reader: &mut RecordingReader<R>,
    pipeline: &mut crate::pipeline::Pipeline,
    truth: Truth,
    mut each: F,
) -> Result<Evaluation, ReplayError>
where
    R: BufRead,
    F: FnMut(&crate::sample::HeadingOutput, Option<(f64, f64)>, u64) -> io::Result<()>,
{
    let mut stats = ErrorStats::default();
    let mut coverage = Coverage::default();
    let mut first_t = None;
    let mut last = crate::sample::HeadingOutput::default();
    let mut samples = 0;
    // The loop of `replay_records`, with the reader's position for progress.
    while let Some(rec) = reader.next_record()? {
        let h = pipeline.push(&record_to_sample(&rec));
        first_t.get_or_insert(rec.t_s);
        last = h;
        samples += 1;
        let point = match (truth, rec.truth_heading_deg) {
            (Truth::Column, Some(t)) => {
                let e = stats.push(h.heading_deg, t);
                coverage.push(e, &h);
                Some((h.heading_deg - e, e))
            }
            _ => None,
        };
        each(&h, point, reader.bytes_read()).map_err(ReplayError::Output)?;
    }
    let final_error_deg = match truth {
        Truth::Column => stats.final_deg(),
        Truth::NetRotation(x) => last.heading_deg - x,
    };
    Ok(Evaluation {
        truth,
        samples,
        duration_s: first_t.map_or(0.0, |t0| last.t_s - t0),
        final_heading_deg: last.heading_deg,
        stats,
        final_error_deg,
        coverage,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn error_is_heading_minus_truth_relative_to_its_first_value() {
        let mut s = ErrorStats::default();
        assert_eq!(s.push(0.0, 50.0), 0.0);
        assert_eq!(s.push(10.0, 58.0), 2.0);
        assert_eq!(s.push(16.0, 70.0), -4.0);
        assert_eq!(s.count(), 3);
        assert_eq!(s.final_deg(), -4.0);
        assert_eq!(s.max_abs_deg(), 4.0);
        assert!((s.rms_deg() - (20.0f64 / 3.0).sqrt()).abs() < 1e-12);
    }

    #[test]
    fn wrapped_truth_is_unwrapped() {
        let mut s = ErrorStats::default();
        s.push(0.0, 170.0);
        // 170 -> -175 is +15 degrees, not -345.
        assert!((s.push(15.0, -175.0)).abs() < 1e-12);
        // -175 -> 140 is -45 degrees back through the wrap: 140 unwrapped.
        assert!((s.push(-30.0, 140.0)).abs() < 1e-12);
        // Four steps of +100 wrap once more: 540 unwrapped, 370 relative.
        for t in [-120.0, -20.0, 80.0] {
            s.push(0.0, t);
        }
        assert!((s.push(370.0, 180.0)).abs() < 1e-12);
    }

    #[test]
    fn coverage_counts_running_samples_within_three_std() {
        use crate::sample::{Flags, HeadingOutput};
        let h = |std: f64, flags: Flags| HeadingOutput {
            heading_std_deg: std,
            flags,
            ..HeadingOutput::default()
        };
        let mut c = Coverage::default();
        assert_eq!(c.percent(), None);
        // Calibrating samples do not count, however far off.
        c.push(50.0, &h(0.1, Flags::CALIBRATING));
        c.push(0.3, &h(0.1, Flags::empty()));
        c.push(-0.29, &h(0.1, Flags::DEGRADED));
        c.push(0.31, &h(0.1, Flags::empty()));
        c.push(0.0, &h(0.0, Flags::empty()));
        assert_eq!((c.running, c.covered, c.degraded), (4, 3, 1));
        assert_eq!(c.percent(), Some(75.0));
    }

    #[test]
    fn empty_stats_are_zero() {
        let s = ErrorStats::default();
        assert_eq!((s.count(), s.final_deg(), s.rms_deg()), (0, 0.0, 0.0));
    }

    #[test]
    fn decimator_keeps_evenly_spaced_points_within_its_cap() {
        let mut d = Decimator::new(8);
        for i in 0..100u32 {
            d.push(i);
        }
        let p = d.points();
        assert!(p.len() <= 8 && p.len() >= 4, "{p:?}");
        assert_eq!(p[0], 0);
        let step = p[1] - p[0];
        assert!(p.windows(2).all(|w| w[1] - w[0] == step), "{p:?}");
        assert_eq!(step, 16);
    }

    #[test]
    fn decimator_keeps_everything_below_its_cap() {
        let mut d = Decimator::new(10);
        for i in 0..10u32 {
            d.push(i);
        }
        assert_eq!(d.points(), (0..10).collect::<Vec<_>>().as_slice());
    }

    fn reader(text: &str) -> RecordingReader<&[u8]> {
        RecordingReader::new(text.as_bytes(), "mem.csv").unwrap()
    }

    #[test]
    fn truth_comes_from_the_column_then_the_net_rotation() {
        let head = "# l3gd20 recording v1\n# odr_hz=100 fs_dps=250\n";
        let column = format!("{head}t_s,gx_raw,gy_raw,gz_raw,temp_raw,truth_heading_deg\n");
        assert_eq!(truth_of(&reader(&column)).unwrap(), Truth::Column);
        let net =
            format!("{head}# expected_net_rotation_deg=720\nt_s,gx_raw,gy_raw,gz_raw,temp_raw\n");
        assert_eq!(truth_of(&reader(&net)).unwrap(), Truth::NetRotation(720.0));
        let none = format!("{head}t_s,gx_raw,gy_raw,gz_raw,temp_raw\n");
        let e = truth_of(&reader(&none)).unwrap_err();
        assert!(matches!(e, TruthError::Missing { .. }));
        assert!(format!("{e:#}").starts_with("mem.csv: no truth"), "{e:#}");
    }

    #[test]
    fn evaluation_measures_the_final_error_against_net_rotation() {
        // 0.2 s at 100 Hz: still 0.1 s (calibration), then +1000 counts.
        let mut text = String::from(
            "# l3gd20 recording v1\n# odr_hz=100 fs_dps=250\n# expected_net_rotation_deg=1\n\
             t_s,gx_raw,gy_raw,gz_raw,temp_raw\n",
        );
        for i in 0..20 {
            let z = if i < 10 { 0 } else { 1000 };
            text += &format!("{},0,0,{z},0\n", i as f64 * 0.01);
        }
        let mut r = reader(&text);
        let truth = truth_of(&r).unwrap();
        let mut p = crate::pipeline::Pipeline::new(
            crate::pipeline::PipelineConfig {
                startup_s: 0.095,
                ..Default::default()
            },
            crate::replay::device_info(&r),
            crate::pipeline::PipelineInit::default(),
        );
        let e = evaluate_records(&mut r, &mut p, truth, |_, _, _| Ok(())).unwrap();
        assert_eq!(e.samples, 20);
        assert!((e.duration_s - 0.19).abs() < 1e-12);
        // The error is the pipeline's final heading against the net rotation
        // (the pipeline's own accuracy is tested elsewhere).
        assert!((e.final_error_deg - (e.final_heading_deg - 1.0)).abs() < 1e-12);
        let line = format!("final_error_deg: {:.6}\n", e.final_error_deg);
        assert!(e.report("mem.csv").contains(&line));
        assert!(!e.report("mem.csv").contains("rms"));
    }
}
