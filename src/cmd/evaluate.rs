//! `l3gd20d evaluate`: replay a recording with truth, report the heading
//! error on stdout, optionally with the heading CSV and an SVG plot.

use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context as _;

use super::replay::{create_output, load_settings, load_state, open_recording, replay_error};
use super::summary::{ProgressLine, RowSummary, settings_used};
use crate::evaluate::{Decimator, Evaluation, PlotPoint, Truth, evaluate_records, truth_of};
use crate::recording::HeadingCsvWriter;
use crate::replay::pipeline_with_state;
use crate::sample::Flags;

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

pub fn run(args: EvaluateArgs) -> anyhow::Result<ExitCode> {
    let (config, calibration) = load_settings(args.config.as_deref(), args.calibration.as_deref())?;
    let state = load_state(args.state.as_deref())?;
    let mut reader = open_recording(&args.file)?;
    let truth = truth_of(&reader)?;
    let mut pipeline = pipeline_with_state(&reader, &config.pipeline, calibration.as_ref(), &state);

    let mut csv = match &args.output {
        Some(p) => Some(HeadingCsvWriter::new(BufWriter::with_capacity(
            1 << 18,
            create_output(p)?,
        ))?),
        None => None,
    };
    let mut plot = args.plot.as_ref().map(|_| Decimator::new(4000));
    let mut progress = ProgressLine::new("evaluate", Some(&args.file));
    let mut summary = RowSummary::default();
    let started = std::time::Instant::now();
    let result = evaluate_records(&mut reader, &mut pipeline, truth, |h, point, bytes| {
        summary.push_with_progress(h, progress.as_mut(), false, Some(bytes));
        if let Some(d) = plot.as_mut() {
            // Without a truth column only the heading is plotted.
            let (truth_deg, error_deg) = point.unwrap_or((f64::NAN, f64::NAN));
            d.push(PlotPoint {
                t_s: h.t_s,
                heading_deg: h.heading_deg,
                truth_deg,
                error_deg,
                heading_std_deg: h.heading_std_deg,
                flags: h.flags,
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
    // One line on stderr: what was replayed, with what, and whether the
    // start-up calibration ever finished (a heading held at 0 then jumping).
    eprintln!(
        "evaluate: {file}: {} rows, {:.1} s of samples in {:.2} s; flags seen (rows): {}; {}; {}; {}",
        summary.rows,
        summary.duration_s(),
        started.elapsed().as_secs_f64(),
        summary.flags_seen(),
        summary.calibration_end(),
        coverage_text(&eval),
        settings_used(
            args.config.as_deref(),
            args.calibration.as_deref(),
            config.calibration.file.as_deref()
        ),
    );
    if let (Some(path), Some(d)) = (&args.plot, &plot) {
        let name = args
            .file
            .file_name()
            .map_or(file.clone(), |n| n.to_string_lossy().into_owned());
        let expected = match eval.truth {
            Truth::NetRotation(x) => Some(x),
            Truth::Column => None,
        };
        write_plot(path, d.points(), &name, expected, &figures(&eval))
            .with_context(|| format!("writing the plot {}", path.display()))?;
    }
    Ok(ExitCode::SUCCESS)
}

/// `coverage 99.2 % (|error| <= 3 std) of 21000 running samples, 0.4 % degraded`.
fn coverage_text(eval: &Evaluation) -> String {
    let c = &eval.coverage;
    match c.percent() {
        Some(pct) => format!(
            "coverage {pct:.1} % (|error| <= 3 std) of {} running samples, {:.1} % degraded",
            c.running,
            100.0 * c.degraded as f64 / c.running as f64
        ),
        None if eval.truth == Truth::Column => "coverage: no running samples".to_string(),
        None => "coverage: needs a truth column".to_string(),
    }
}

/// The figures written on the plot.
fn figures(eval: &Evaluation) -> String {
    match eval.truth {
        Truth::Column => format!(
            "final {:+.2} deg, max {:.2} deg, RMS {:.2} deg; {}",
            eval.final_error_deg,
            eval.stats.max_abs_deg(),
            eval.stats.rms_deg(),
            coverage_text(eval)
        ),
        Truth::NetRotation(x) => format!(
            "final error {:+.2} deg against the expected net rotation {x} deg",
            eval.final_error_deg
        ),
    }
}

/// Two panels: heading and truth over time; the error with its +-3 std
/// band. Calibrating and degraded spans are shaded in both; `figures` is
/// written under the error panel. Points whose truth is NaN have no truth;
/// `expected_final` draws the expected net rotation as a horizontal line.
pub fn write_plot(
    path: &Path,
    points: &[PlotPoint],
    title: &str,
    expected_final: Option<f64>,
    figures: &str,
) -> anyhow::Result<()> {
    let svg = draw_plot(points, title, expected_final, figures)?;
    crate::atomic::write_file(path, |w| w.write_all(svg.as_bytes()))?;
    Ok(())
}

/// The plot of [`write_plot`] as SVG text.
fn draw_plot(
    points: &[PlotPoint],
    title: &str,
    expected_final: Option<f64>,
    figures: &str,
) -> anyhow::Result<String> {
    let mut svg = String::new();
    draw(
        plotters::prelude::SVGBackend::with_string(&mut svg, (1000, 720)),
        points,
        title,
        expected_final,
        figures,
    )?;
    Ok(svg)
}

/// A tick label without needless zeros: `10`, `2.5`, `-0.25`.
fn tick(v: f64) -> String {
    let s = format!("{v:.3}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".to_string()
    } else {
        s.to_string()
    }
}

/// The time spans `[start, end]` of the points carrying `flag`.
fn spans(points: &[PlotPoint], flag: Flags) -> Vec<(f64, f64)> {
    let mut out: Vec<(f64, f64)> = Vec::new();
    let mut open: Option<f64> = None;
    for (i, p) in points.iter().enumerate() {
        let on = p.flags.contains(flag);
        match (on, open) {
            (true, None) => open = Some(p.t_s),
            (false, Some(t0)) => {
                out.push((t0, p.t_s));
                open = None;
            }
            _ => {}
        }
        if i + 1 == points.len()
            && let Some(t0) = open
        {
            out.push((t0, p.t_s));
        }
    }
    out
}

fn draw(
    backend: plotters::prelude::SVGBackend<'_>,
    points: &[PlotPoint],
    title: &str,
    expected_final: Option<f64>,
    figures: &str,
) -> anyhow::Result<()> {
    use plotters::prelude::*;

    let range = |vals: &mut dyn Iterator<Item = f64>| {
        let (lo, hi) = vals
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
    let (t0, t1) = range(&mut points.iter().map(|p| p.t_s));
    let has_truth = points.iter().any(|p| p.truth_deg.is_finite());
    let (h0, h1) = {
        let a = range(&mut points.iter().map(|p| p.heading_deg));
        let b = if has_truth {
            range(&mut points.iter().map(|p| p.truth_deg))
        } else {
            a
        };
        let e = expected_final.unwrap_or(a.0);
        (a.0.min(b.0).min(e - 1.0), a.1.max(b.1).max(e + 1.0))
    };
    // The band: error +- 3 std, while running (a calibrating sample's std
    // says nothing yet). Its range is what the panel shows, clipped to
    // 5 x the error's own range so that a huge std does not flatten it.
    let band = |p: &PlotPoint| {
        let w = 3.0 * p.heading_std_deg;
        let ok = p.error_deg.is_finite() && w.is_finite() && !p.flags.contains(Flags::CALIBRATING);
        ok.then_some((p.t_s, p.error_deg - w, p.error_deg + w))
    };
    let (e0, e1) = {
        let (a, b) = range(&mut points.iter().map(|p| p.error_deg).chain([0.0]));
        let (c, d) = range(
            &mut points
                .iter()
                .filter_map(band)
                .flat_map(|(_, lo, hi)| [lo, hi]),
        );
        let span = (b - a).max(1e-3);
        (c.min(a).max(a - 2.0 * span), d.max(b).min(b + 2.0 * span))
    };

    let root = backend.into_drawing_area();
    let err = |e: DrawingAreaErrorKind<_>| anyhow::anyhow!("{e}");
    root.fill(&WHITE).map_err(err)?;
    let (top, rest) = root.split_vertically(380);
    let (bottom, footer) = rest.split_vertically(300);

    let calibrating = spans(points, Flags::CALIBRATING);
    let degraded = spans(points, Flags::DEGRADED);
    let calib_colour = RGBColor(255, 200, 0).mix(0.25);
    let degraded_colour = RGBColor(230, 60, 60).mix(0.18);
    let truth_colour = RGBColor(0, 160, 80);
    let heading_colour = RGBColor(30, 60, 200);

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
        .x_label_formatter(&|v| tick(*v))
        .y_label_formatter(&|v| tick(*v))
        .draw()
        .map_err(err)?;
    let shade =
        |c: &mut ChartContext<'_, _, Cartesian2d<_, _>>, lo: f64, hi: f64| -> anyhow::Result<()> {
            for (i, (s, col)) in [(&calibrating, calib_colour), (&degraded, degraded_colour)]
                .into_iter()
                .enumerate()
            {
                if s.is_empty() {
                    continue;
                }
                let series = c
                    .draw_series(
                        s.iter()
                            .map(|&(a, b)| Rectangle::new([(a, lo), (b, hi)], col.filled())),
                    )
                    .map_err(err)?;
                let name = if i == 0 { "calibrating" } else { "degraded" };
                series.label(name).legend(move |(x, y)| {
                    Rectangle::new([(x, y - 5), (x + 20, y + 5)], col.filled())
                });
            }
            Ok(())
        };
    shade(&mut c, h0, h1)?;
    let finite = |v: &(f64, f64)| v.1.is_finite();
    if has_truth {
        // Under the heading, wide and light: visible where they agree.
        c.draw_series(LineSeries::new(
            points.iter().map(|p| (p.t_s, p.truth_deg)).filter(finite),
            truth_colour.mix(0.6).stroke_width(5),
        ))
        .map_err(err)?
        .label("truth")
        .legend(move |(x, y)| {
            PathElement::new(
                vec![(x, y), (x + 20, y)],
                truth_colour.mix(0.6).stroke_width(5),
            )
        });
    }
    if let Some(e) = expected_final {
        c.draw_series(DashedLineSeries::new(
            [(t0, e), (t1, e)],
            8,
            5,
            truth_colour.stroke_width(2),
        ))
        .map_err(err)?
        .label("expected net rotation")
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], truth_colour));
    }
    c.draw_series(LineSeries::new(
        points.iter().map(|p| (p.t_s, p.heading_deg)),
        heading_colour.stroke_width(1),
    ))
    .map_err(err)?
    .label("heading")
    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], heading_colour));
    c.configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(err)?;

    let mut c = ChartBuilder::on(&bottom)
        .caption(
            if has_truth {
                "error = heading - truth, with its +-3 std band (0 outside the band: a miss)"
                    .to_string()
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
        .x_label_formatter(&|v| tick(*v))
        .y_label_formatter(&|v| tick(*v))
        .draw()
        .map_err(err)?;
    shade(&mut c, e0, e1)?;
    // The band, one polygon per run of running samples.
    let band_colour = RGBColor(240, 80, 40).mix(0.2);
    let mut runs: Vec<Vec<(f64, f64, f64)>> = vec![Vec::new()];
    for p in points {
        match band(p) {
            Some(b) => runs.last_mut().unwrap().push(b),
            None if !runs.last().unwrap().is_empty() => runs.push(Vec::new()),
            None => {}
        }
    }
    let clip = |v: f64| v.clamp(e0, e1);
    let mut labelled = false;
    for run in runs.iter().filter(|r| r.len() > 1) {
        let outline: Vec<(f64, f64)> = run
            .iter()
            .map(|&(t, _, hi)| (t, clip(hi)))
            .chain(run.iter().rev().map(|&(t, lo, _)| (t, clip(lo))))
            .collect();
        let s = c
            .draw_series(std::iter::once(Polygon::new(outline, band_colour.filled())))
            .map_err(err)?;
        if !labelled {
            s.label("error +- 3 std").legend(move |(x, y)| {
                Rectangle::new([(x, y - 5), (x + 20, y + 5)], band_colour.filled())
            });
            labelled = true;
        }
    }
    c.draw_series(LineSeries::new([(t0, 0.0), (t1, 0.0)], BLACK.mix(0.5)))
        .map_err(err)?;
    c.draw_series(LineSeries::new(
        points.iter().map(|p| (p.t_s, p.error_deg)).filter(finite),
        RGBColor(200, 30, 30).stroke_width(1),
    ))
    .map_err(err)?
    .label("error")
    .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RGBColor(200, 30, 30)));
    if has_truth {
        c.configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(err)?;
    }
    footer
        .draw(&Text::new(
            figures.to_string(),
            (70, 10),
            ("sans-serif", 15).into_font().color(&BLACK),
        ))
        .map_err(err)?;
    root.present().map_err(err)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tick_labels_have_no_needless_zeros() {
        assert_eq!(tick(10.0), "10");
        assert_eq!(tick(2.5), "2.5");
        assert_eq!(tick(-0.25), "-0.25");
        assert_eq!(tick(-0.0001), "0");
        assert_eq!(tick(0.0), "0");
    }

    fn point(t_s: f64, flags: Flags) -> PlotPoint {
        PlotPoint {
            t_s,
            heading_deg: 0.0,
            truth_deg: 0.0,
            error_deg: 0.0,
            heading_std_deg: 1.0,
            flags,
        }
    }

    #[test]
    fn spans_cover_each_run_of_a_flag() {
        let c = Flags::CALIBRATING;
        let e = Flags::empty();
        let pts: Vec<PlotPoint> = [c, c, e, e, c, c]
            .iter()
            .enumerate()
            .map(|(i, f)| point(i as f64, *f))
            .collect();
        assert_eq!(spans(&pts, c), vec![(0.0, 2.0), (4.0, 5.0)]);
        assert!(spans(&pts, Flags::DEGRADED).is_empty());
    }
}
