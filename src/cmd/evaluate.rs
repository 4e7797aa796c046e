//! `l3gd20d evaluate`: replay a recording with truth, report the heading
//! error on stdout, optionally with the heading CSV and an SVG plot.

use std::io::{self, BufWriter, IsTerminal};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::Context as _;

use super::replay::{create_output, load_settings, load_state, open_recording, replay_error};
use crate::evaluate::{Decimator, PlotPoint, Truth, evaluate_records, truth_of};
use crate::recording::HeadingCsvWriter;
use crate::replay::pipeline_with_state;

/// `l3gd20d evaluate FILE [--config FILE] [--calibration FILE] [--state FILE] [--plot FILE.svg] [--output FILE]`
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
    /// A persisted bias table (`bias-table.toml` from the daemon's `[state] directory`), as `replay --state`.
    #[arg(long, value_name = "FILE")]
    pub state: Option<PathBuf>,
    /// Write an SVG plot: heading vs truth, and error over time.
    #[arg(long, value_name = "FILE.svg")]
    pub plot: Option<PathBuf>,
    /// Also write the heading output CSV (as `replay --output`).
    #[arg(long, short, value_name = "FILE")]
    pub output: Option<PathBuf>,
}

/// A progress line on stderr, at most twice a second, only when it is a terminal.
struct ProgressLine {
    total_bytes: u64,
    last: Instant,
    shown: bool,
}

impl ProgressLine {
    fn new(path: &Path) -> Option<Self> {
        if !io::stderr().is_terminal() {
            return None;
        }
        let total_bytes = std::fs::metadata(path).ok()?.len();
        Some(ProgressLine {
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

pub fn run(args: EvaluateArgs) -> anyhow::Result<ExitCode> {
    let (config, calibration) = load_settings(args.config.as_deref(), args.calibration.as_deref())?;
    let bias_table = load_state(args.state.as_deref())?;
    let mut reader = open_recording(&args.file)?;
    let truth = truth_of(&reader)?;
    let mut pipeline =
        pipeline_with_state(&reader, &config.pipeline, calibration.as_ref(), bias_table);

    let mut csv = match &args.output {
        Some(p) => Some(HeadingCsvWriter::new(BufWriter::with_capacity(
            1 << 18,
            create_output(p)?,
        ))?),
        None => None,
    };
    let mut plot = args.plot.as_ref().map(|_| Decimator::new(4000));
    let mut progress = ProgressLine::new(&args.file);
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
    let eval = result.map_err(replay_error)?;
    let file = args.file.display().to_string();
    eval.check(&file)?;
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
    let svg = draw_plot(points, title, expected_final)?;
    crate::atomic::write_file(path, |w| w.write_all(svg.as_bytes()))?;
    Ok(())
}

/// The plot of [`write_plot`] as SVG text.
fn draw_plot(
    points: &[PlotPoint],
    title: &str,
    expected_final: Option<f64>,
) -> anyhow::Result<String> {
    let mut svg = String::new();
    draw(
        plotters::prelude::SVGBackend::with_string(&mut svg, (1000, 700)),
        points,
        title,
        expected_final,
    )?;
    Ok(svg)
}

fn draw(
    backend: plotters::prelude::SVGBackend<'_>,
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

    let root = backend.into_drawing_area();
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
