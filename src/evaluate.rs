//! `l3gd20d evaluate`: replay a recording with truth, report heading error.
//!
//! The truth is either the `truth_heading_deg` column (an error per row:
//! final, maximum and RMS) or, without it, an `expected_net_rotation_deg`
//! metadata line (only the final error). The error is heading minus truth,
//! both unwrapped, the truth taken relative to its first value (the heading
//! starts at 0).

use std::fs::File;
use std::io::{self, BufRead, BufWriter, IsTerminal};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::Context as _;

use crate::recording::replay::{
    ReplayError, input_error, load_settings, open_recording, pipeline_for, record_to_sample,
};
use crate::recording::{HeadingCsvWriter, RecordingReader, reader::TRUTH_COLUMN};

/// `l3gd20d evaluate FILE [--config FILE] [--calibration FILE] [--plot FILE.svg] [--output FILE]`
#[derive(Debug, clap::Args)]
pub struct EvaluateArgs {
    /// A recording (format v1) with a `truth_heading_deg` column or an
    /// `expected_net_rotation_deg` metadata line.
    pub file: PathBuf,
    /// Configuration file (TOML): its `[pipeline]` and `[calibration]` settings apply.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// The unit's calibration (from `l3gd20d calibrate`); overrides the config's `[calibration] file`.
    #[arg(long, value_name = "FILE")]
    pub calibration: Option<PathBuf>,
    /// Write an SVG plot: heading vs truth, and error over time.
    #[arg(long, value_name = "FILE.svg")]
    pub plot: Option<PathBuf>,
    /// Also write the heading output CSV (as `replay --output`).
    #[arg(long, short, value_name = "FILE")]
    pub output: Option<PathBuf>,
}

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

/// Where a recording's truth comes from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Truth {
    /// The `truth_heading_deg` column.
    Column,
    /// `# expected_net_rotation_deg=`: the heading change over the whole file.
    NetRotation(f64),
}

/// The truth a recording carries; bad input (exit 2) when it has none.
pub fn truth_of<R: BufRead>(reader: &RecordingReader<R>) -> anyhow::Result<Truth> {
    if reader.has_truth() {
        return Ok(Truth::Column);
    }
    const KEY: &str = "expected_net_rotation_deg";
    match reader.metadata().get(KEY) {
        Some(v) => match v.split_whitespace().next().map(str::parse::<f64>) {
            Some(Ok(x)) if x.is_finite() => Ok(Truth::NetRotation(x)),
            _ => Err(crate::cli::usage(anyhow::anyhow!(
                "{}: metadata {KEY}: expected a number of degrees, found {v:?}",
                reader.file()
            ))),
        },
        None => Err(crate::cli::usage(anyhow::anyhow!(
            "{}: no truth: expected a {TRUTH_COLUMN} column or an {KEY} metadata line",
            reader.file()
        ))),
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

/// One plotted point: time, heading, truth, error (degrees).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlotPoint {
    pub t_s: f64,
    pub heading_deg: f64,
    pub truth_deg: f64,
    pub error_deg: f64,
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
}

impl Evaluation {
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
    })
}

/// Progress on stderr, at most twice a second, only when it is a terminal.
struct Progress {
    total_bytes: u64,
    last: Instant,
    shown: bool,
}

impl Progress {
    fn new(path: &Path) -> Option<Self> {
        if !io::stderr().is_terminal() {
            return None;
        }
        let total_bytes = std::fs::metadata(path).ok()?.len();
        Some(Progress {
            total_bytes,
            last: Instant::now(),
            shown: false,
        })
    }

    fn update(&mut self, bytes: u64, t_s: f64) {
        if self.last.elapsed() < Duration::from_millis(500) {
            return;
        }
        self.last = Instant::now();
        self.shown = true;
        let pct = 100.0 * bytes as f64 / self.total_bytes.max(1) as f64;
        eprint!("\revaluate: {pct:5.1} % (t = {t_s:.0} s)");
    }

    fn finish(&self) {
        if self.shown {
            eprint!("\r{:40}\r", "");
        }
    }
}

pub fn cmd_evaluate(args: EvaluateArgs) -> anyhow::Result<ExitCode> {
    let (config, calibration) = load_settings(args.config.as_deref(), args.calibration.as_deref())?;
    let mut reader = open_recording(&args.file)?;
    let truth = truth_of(&reader)?;
    let mut pipeline = pipeline_for(&reader, &config, calibration.as_ref());

    let mut csv = match &args.output {
        Some(p) => {
            let f = File::create(p)
                .map_err(|e| crate::cli::usage(anyhow::anyhow!("{}: {e}", p.display())))?;
            Some(HeadingCsvWriter::new(BufWriter::with_capacity(1 << 18, f))?)
        }
        None => None,
    };
    let mut plot = args.plot.as_ref().map(|_| Decimator::new(4000));
    let mut progress = Progress::new(&args.file);
    let mut rows = 0u64;
    let result = evaluate_records(&mut reader, &mut pipeline, truth, |h, point, bytes| {
        rows += 1;
        if let Some(p) = progress.as_mut()
            && rows.is_multiple_of(4096)
        {
            p.update(bytes, h.t_s);
        }
        if let Some(d) = plot.as_mut() {
            // Without a truth column only the heading is plotted.
            let (truth_deg, error_deg) = point.unwrap_or((f64::NAN, f64::NAN));
            d.push(PlotPoint {
                t_s: h.t_s,
                heading_deg: h.heading_deg,
                truth_deg,
                error_deg,
            });
        }
        match csv.as_mut() {
            Some(w) => w.write(h),
            None => Ok(()),
        }
    });
    if let Some(p) = &progress {
        p.finish();
    }
    if let Some(w) = csv {
        w.finish().context("writing the heading CSV")?;
    }
    let eval = match result {
        Ok(e) => e,
        Err(ReplayError::Input(e)) => return Err(input_error(e)),
        Err(e @ ReplayError::Output(_)) => return Err(e.into()),
    };
    let file = args.file.display().to_string();
    if eval.samples == 0 {
        return Err(crate::cli::usage(anyhow::anyhow!("{file}: no samples")));
    }
    if eval.truth == Truth::Column && eval.stats.count() == 0 {
        return Err(crate::cli::usage(anyhow::anyhow!(
            "{file}: column {TRUTH_COLUMN}: no truth values (all empty or NaN)"
        )));
    }
    print!("{}", eval.report(&file));
    if let (Some(path), Some(d)) = (&args.plot, &plot) {
        let name = args
            .file
            .file_name()
            .map_or(file.clone(), |n| n.to_string_lossy().into_owned());
        let expected = match eval.truth {
            Truth::NetRotation(x) => Some(x),
            Truth::Column => None,
        };
        write_plot(path, d.points(), &name, expected)
            .with_context(|| format!("writing the plot {}", path.display()))?;
    }
    Ok(ExitCode::SUCCESS)
}

/// Two panels: heading and truth over time; error over time. Points whose
/// truth is NaN have no truth; `expected_final` draws the expected net
/// rotation as a horizontal line.
pub fn write_plot(
    path: &Path,
    points: &[PlotPoint],
    title: &str,
    expected_final: Option<f64>,
) -> anyhow::Result<()> {
    use plotters::prelude::*;

    let range = |f: &dyn Fn(&PlotPoint) -> f64| {
        let (lo, hi) = points
            .iter()
            .map(f)
            .filter(|v| v.is_finite())
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                (a.min(v), b.max(v))
            });
        if !lo.is_finite() || !hi.is_finite() {
            (-1.0, 1.0)
        } else if hi - lo < 1e-9 {
            (lo - 1.0, hi + 1.0)
        } else {
            let pad = 0.05 * (hi - lo);
            (lo - pad, hi + pad)
        }
    };
    let (t0, t1) = range(&|p| p.t_s);
    let has_truth = points.iter().any(|p| p.truth_deg.is_finite());
    let (h0, h1) = {
        let a = range(&|p| p.heading_deg);
        let b = if has_truth {
            range(&|p| p.truth_deg)
        } else {
            a
        };
        let e = expected_final.unwrap_or(a.0);
        (a.0.min(b.0).min(e - 1.0), a.1.max(b.1).max(e + 1.0))
    };
    let (e0, e1) = range(&|p| p.error_deg);

    let root = SVGBackend::new(path, (1000, 700)).into_drawing_area();
    let err = |e: DrawingAreaErrorKind<_>| anyhow::anyhow!("{e}");
    root.fill(&WHITE).map_err(err)?;
    let (top, bottom) = root.split_vertically(400);

    let mut c = ChartBuilder::on(&top)
        .caption(format!("heading vs truth: {title}"), ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(60)
        .build_cartesian_2d(t0..t1, h0..h1)
        .map_err(err)?;
    c.configure_mesh()
        .x_desc("t (s)")
        .y_desc("deg")
        .draw()
        .map_err(err)?;
    let finite = |v: &(f64, f64)| v.1.is_finite();
    if has_truth {
        c.draw_series(LineSeries::new(
            points.iter().map(|p| (p.t_s, p.truth_deg)).filter(finite),
            &BLACK,
        ))
        .map_err(err)?
        .label("truth")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK));
    }
    if let Some(e) = expected_final {
        c.draw_series(LineSeries::new([(t0, e), (t1, e)], &BLACK))
            .map_err(err)?
            .label("expected net rotation")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK));
    }
    c.draw_series(LineSeries::new(
        points.iter().map(|p| (p.t_s, p.heading_deg)),
        &BLUE,
    ))
    .map_err(err)?
    .label("heading")
    .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE));
    c.configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(err)?;

    let mut c = ChartBuilder::on(&bottom)
        .caption(
            if has_truth {
                "error = heading - truth".to_string()
            } else {
                "no truth over time: see final_error_deg".to_string()
            },
            ("sans-serif", 18),
        )
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(60)
        .build_cartesian_2d(t0..t1, e0..e1)
        .map_err(err)?;
    c.configure_mesh()
        .x_desc("t (s)")
        .y_desc("deg")
        .draw()
        .map_err(err)?;
    c.draw_series(LineSeries::new(
        points.iter().map(|p| (p.t_s, p.error_deg)).filter(finite),
        &RED,
    ))
    .map_err(err)?;
    root.present().map_err(err)?;
    Ok(())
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
        assert!(crate::cli::is_usage_error(&e));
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
            crate::recording::replay::device_info(&r),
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
