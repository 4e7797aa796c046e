//! `l3gd20d calibrate`: fit a unit's calibration from recordings with a known
//! heading (`truth_heading_deg`) or a known net rotation
//! (`# expected_net_rotation_deg=`).
//!
//! Each recording is decoded, its start-up window (the still start, at most
//! `startup_s`) gives the zero-rate offsets, and motion is told from
//! stillness the way the heading will be computed: by default by the
//! pipeline itself, replayed with calibration off (its motion state and
//! vibration); [`Classifier::Paper`] uses the paper's test (|w| <
//! 0.15/sqrt(Ts) on all axes) instead. Then:
//!
//! - tilt (a_xz, a_yz): least-squares slope of each silent axis on w_z over
//!   the motion samples;
//! - z scale and motion bias: the motion time is cut into chunks (about 1 s,
//!   ended at every still period); each chunk's heading error
//!   `sum(yaw dt) - (truth change)` (trapezoid sum; yaw the projection of the
//!   rates onto the vertical that the tilt gives, as the pipeline takes it) is one row of the
//!   weighted least-squares model `(scale_z - 1) * truth_change + k0 * T +
//!   k_vibration * sum(vibr dt) + k_temperature * sum(temp dt)`, weight 1/T
//!   (angle random walk grows with T). A file with only a net rotation gives
//!   one row for its whole motion.
//!
//! The still samples after start-up give the zero-rate change with
//! temperature (`bias_tempco`), which is taken out of the motion rows first.
//!
//! The motion bias is relative to the start-up mean, the way the paper's `k`
//! is: in motion the pipeline subtracts `k0 + k_vibration*vibr +
//! k_temperature*temp` on top of the start-up offset. Standard errors come
//! from the regression residuals (samples are correlated, so they are a lower
//! bound). A parameter the recordings cannot determine is refused (exit 2)
//! naming it, unless it is optional (vibration, temperature terms), which is
//! then left at 0 and said.

use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::anyhow;

use super::calibration::{Calibration, MotionBiasPoint};
use super::paper::{SlidingVariance, paper_threshold_dps};
use super::{DeviceInfo, Pipeline, PipelineConfig};
use crate::cmd::usage;
use crate::recording::Record;
use crate::sample::{MotionState, Sample};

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
    /// scale_z, tilt_xz, tilt_yz, k_vibration, k_temperature, bias_tempco.
    #[arg(long, value_name = "NAME=VALUE")]
    pub fix: Vec<String>,
    /// Longest start-up window, seconds (the still start of each file).
    #[arg(long, default_value_t = 10.0, value_name = "S")]
    pub startup_s: f64,
}

/// One recording to fit against.
#[derive(Clone, Debug)]
pub struct FitInput {
    /// Names the recording in messages (its path).
    pub name: String,
    /// deg/s per count.
    pub sensitivity_dps: f64,
    pub records: Vec<Record>,
    /// From `# expected_net_rotation_deg=`; used when there is no truth column.
    pub expected_net_rotation_deg: Option<f64>,
}

/// Parameters held fixed instead of fitted.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Fixed {
    pub scale_z: Option<f64>,
    pub tilt_xz: Option<f64>,
    pub tilt_yz: Option<f64>,
    pub k_vibration: Option<f64>,
    pub k_temperature: Option<f64>,
    pub bias_tempco: Option<f64>,
}

impl Fixed {
    /// Parses one `--fix NAME=VALUE`.
    pub fn set(&mut self, spec: &str) -> anyhow::Result<()> {
        let (name, value) = spec
            .split_once('=')
            .ok_or_else(|| usage(anyhow!("--fix {spec}: expected NAME=VALUE")))?;
        let v: f64 = value
            .trim()
            .parse()
            .ok()
            .filter(|v: &f64| v.is_finite())
            .ok_or_else(|| usage(anyhow!("--fix {spec}: {value:?} is not a number")))?;
        let slot = match name.trim() {
            "scale_z" => &mut self.scale_z,
            "tilt_xz" => &mut self.tilt_xz,
            "tilt_yz" => &mut self.tilt_yz,
            "k_vibration" => &mut self.k_vibration,
            "k_temperature" => &mut self.k_temperature,
            "bias_tempco" => &mut self.bias_tempco,
            other => {
                return Err(usage(anyhow!(
                    "--fix {spec}: unknown parameter {other:?} (scale_z, tilt_xz, tilt_yz, \
                     k_vibration, k_temperature, bias_tempco)"
                )));
            }
        };
        *slot = Some(v);
        Ok(())
    }
}

/// How the fit tells motion from stillness (and measures vibration). The
/// motion bias only means something under the classification that applies
/// it: fit with the one the heading will be computed with.
#[derive(Clone, Debug, PartialEq)]
pub enum Classifier {
    /// The paper's test, |w| < 0.15/sqrt(Ts) on all axes ([`PaperPipeline`]).
    ///
    /// [`PaperPipeline`]: super::paper::PaperPipeline
    Paper,
    /// The pipeline's own motion state and vibration, replayed with this
    /// configuration and no calibration.
    Pipeline(Box<PipelineConfig>),
}

/// Settings of the fit.
#[derive(Clone, Debug, PartialEq)]
pub struct FitOptions {
    pub classifier: Classifier,
    /// Longest start-up window, seconds.
    pub startup_s: f64,
    /// Longest chunk of motion per regression row, seconds.
    pub chunk_s: f64,
    /// Window of the silent-axis variance, seconds (as the pipeline's).
    pub vibration_window_s: f64,
    pub fixed: Fixed,
}

impl Default for FitOptions {
    fn default() -> Self {
        FitOptions {
            classifier: Classifier::Pipeline(Box::default()),
            startup_s: 10.0,
            chunk_s: 1.0,
            vibration_window_s: 1.0,
            fixed: Fixed::default(),
        }
    }
}

/// A fitted value with its standard error (`None`: held fixed, or no
/// residual degrees of freedom to estimate it).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Estimate {
    pub value: f64,
    pub std_err: Option<f64>,
    pub fixed: bool,
}

impl Estimate {
    fn fixed(value: f64) -> Self {
        Estimate {
            value,
            std_err: None,
            fixed: true,
        }
    }

    fn describe(&self, unit: &str, digits: usize) -> String {
        let unit = if unit.is_empty() {
            String::new()
        } else {
            format!(" {unit}")
        };
        match (self.fixed, self.std_err) {
            (true, _) => format!("{:.*}{unit} (fixed)", digits, self.value),
            (false, Some(se)) => format!("{:.*} +- {:.*}{unit}", digits, self.value, digits, se),
            (false, None) => format!(
                "{:.*}{unit} (no residual to estimate its error)",
                digits, self.value
            ),
        }
    }
}

/// What `calibrate` fitted.
#[derive(Clone, Debug, PartialEq)]
pub struct Fitted {
    pub scale_z: Estimate,
    pub tilt_xz: Estimate,
    pub tilt_yz: Estimate,
    /// Motion bias relative to the start-up mean, deg/s.
    pub k0_dps: Estimate,
    /// deg/s per (deg/s)^2 of vibration; `None` when not determined (0).
    pub k_vibration: Option<Estimate>,
    /// deg/s per degC of the motion bias itself; `None` when not determined (0).
    pub k_temperature: Option<Estimate>,
    /// deg/s per degC of the still (zero-rate) bias, from the still samples
    /// after start-up; `None` when the still data span too little temperature.
    pub bias_tempco: Option<Estimate>,
    /// Regression rows (motion chunks) and their weighted residual rms, deg.
    pub rows: usize,
    pub residual_rms_deg: f64,
    /// Mean vibration over the motion samples, (deg/s)^2.
    pub mean_vibration: f64,
    /// 5th and 95th percentile of the chunks' mean vibration, (deg/s)^2.
    pub vibration_range: (f64, f64),
    /// Parameters left out and why.
    pub notes: Vec<String>,
}

impl Fitted {
    /// The calibration file's contents. The file's conventions differ from
    /// the fit's: its scale is true/measured (the inverse of `scale_z`), the
    /// motion bias is in scaled (true) units and a table over vibration (two points spanning the
    /// calibration data when `k_vibration` is fitted: the pipeline clamps
    /// outside them rather than extrapolate), and the temperature term is the
    /// z bias slope `bias_tempco_dps_per_c`: the still bias slope plus any
    /// motion-bias slope (both relative to the start-up bias).
    pub fn calibration(&self) -> Calibration {
        // The pipeline subtracts the offset after applying the scale.
        let point = |v: f64| MotionBiasPoint {
            vibration: v,
            temperature_c: 0.0,
            offset_dps: (self.k0_dps.value + self.k_vibration.map_or(0.0, |e| e.value) * v)
                / self.scale_z.value,
        };
        let (lo, hi) = self.vibration_range;
        let motion_bias = if self.k_vibration.is_some() && hi > lo {
            vec![point(lo), point(hi)]
        } else {
            vec![point(self.mean_vibration)]
        };
        Calibration {
            scale: [1.0, 1.0, 1.0 / self.scale_z.value],
            tilt: Some([self.tilt_xz.value, self.tilt_yz.value]),
            bias_tempco_dps_per_c: match (self.bias_tempco, self.k_temperature) {
                (None, None) => None,
                (b, k) => Some(
                    (b.map_or(0.0, |e| e.value) + k.map_or(0.0, |e| e.value)) / self.scale_z.value,
                ),
            },
            motion_bias,
            ..Calibration::default()
        }
    }

    /// A human summary, one parameter a line.
    pub fn report(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(s, "scale_z        = {}", self.scale_z.describe("", 5));
        let _ = writeln!(s, "tilt_xz        = {}", self.tilt_xz.describe("", 5));
        let _ = writeln!(s, "tilt_yz        = {}", self.tilt_yz.describe("", 5));
        let _ = writeln!(s, "k0             = {}", self.k0_dps.describe("dps", 4));
        match &self.k_vibration {
            Some(e) => {
                let _ = writeln!(s, "k_vibration    = {}", e.describe("dps/dps^2", 4));
            }
            None => {
                let _ = writeln!(s, "k_vibration    = not fitted (0)");
            }
        }
        match &self.k_temperature {
            Some(e) => {
                let _ = writeln!(s, "k_temperature  = {}", e.describe("dps/degC", 4));
            }
            None => {
                let _ = writeln!(s, "k_temperature  = not fitted (0)");
            }
        }
        match &self.bias_tempco {
            Some(e) => {
                let _ = writeln!(s, "bias_tempco    = {}", e.describe("dps/degC", 4));
            }
            None => {
                let _ = writeln!(
                    s,
                    "bias_tempco    = not fitted (still data span under {MIN_TEMP_SPAN_C} degC or {MIN_STILL_S} s)"
                );
            }
        }
        let _ = writeln!(
            s,
            "{} motion chunks, residual rms {:.3} deg, mean vibration {:.4} dps^2",
            self.rows, self.residual_rms_deg, self.mean_vibration
        );
        for n in &self.notes {
            let _ = writeln!(s, "note: {n}");
        }
        s
    }

    /// The TOML that `Calibration::load` reads, with the uncertainties as comments.
    pub fn to_toml(&self) -> anyhow::Result<String> {
        let body = toml::to_string(&self.calibration())?;
        let mut s = String::from("# written by l3gd20d calibrate\n");
        for line in self.report().lines() {
            let _ = writeln!(s, "# {line}");
        }
        s.push_str(&body);
        Ok(s)
    }
}

/// A recording decoded and split at its start-up window.
struct Decoded<'a> {
    input: &'a FitInput,
    /// Index of the first sample after the start-up window.
    start: usize,
    mean: [f64; 3],
    threshold_dps: f64,
    temp0: f64,
    /// Standard error of the start-up mean of z, deg/s: the reference every
    /// motion bias of this file is measured against.
    startup_se_z: f64,
    /// Per sample (moving, vibration) from the pipeline, when it classifies.
    pipeline: Option<Vec<(bool, f64)>>,
}

impl Decoded<'_> {
    fn w(&self, i: usize) -> [f64; 3] {
        let r = &self.input.records[i];
        let s = self.input.sensitivity_dps;
        [
            f64::from(r.raw[0]) * s - self.mean[0],
            f64::from(r.raw[1]) * s - self.mean[1],
            f64::from(r.raw[2]) * s - self.mean[2],
        ]
    }

    fn moving(&self, i: usize, w: &[f64; 3]) -> bool {
        match &self.pipeline {
            Some(m) => m[i].0,
            None => w.iter().any(|v| v.abs() >= self.threshold_dps),
        }
    }
}

fn decode<'a>(input: &'a FitInput, opts: &FitOptions) -> anyhow::Result<Decoded<'a>> {
    let recs = &input.records;
    let name = &input.name;
    if recs.len() < 3 {
        return Err(usage(anyhow!(
            "{name}: too few samples ({}) to calibrate from",
            recs.len()
        )));
    }
    let t0 = recs[0].t_s;
    let truth0 = recs[0].truth_heading_deg.filter(|v| v.is_finite());
    let s = input.sensitivity_dps;
    // The first few samples are the reference a still start stays near
    // (noise is far below the paper's no-motion threshold).
    let n_ref = recs.len().min(5);
    let mut reference = [0.0; 3];
    for r in &recs[..n_ref] {
        for (m, c) in reference.iter_mut().zip(r.raw) {
            *m += f64::from(c) * s / n_ref as f64;
        }
    }
    let ts_guess = (recs[n_ref - 1].t_s - t0).max(1e-6) / (n_ref - 1) as f64;
    let jump = 2.0 * paper_threshold_dps(ts_guess);
    // The start-up window is the still start: at most startup_s, ended where
    // the truth (noisy if it is a laser fit: hence a whole degree) or the
    // gyro itself says the robot moved.
    let mut end = recs
        .iter()
        .position(|r| {
            r.t_s - t0 >= opts.startup_s
                || matches!((truth0, r.truth_heading_deg), (Some(a), Some(b)) if (b - a).abs() > 1.0)
                || r
                    .raw
                    .iter()
                    .zip(reference)
                    .any(|(&c, m)| (f64::from(c) * s - m).abs() > jump)
        })
        .unwrap_or(recs.len());
    if end < 5 {
        return Err(usage(anyhow!(
            "{name}: the recording does not start still (it moves within its first {} samples): \
             the zero-rate offset cannot be measured",
            end.max(1)
        )));
    }
    // Motion may begin right at the boundary (or a sample before the truth
    // shows it): leave out the window's last quarter second.
    let t_end = recs[end.min(recs.len() - 1)].t_s - 0.25;
    while end > 2 && recs[end - 1].t_s > t_end {
        end -= 1;
    }
    let span = recs[end - 1].t_s - t0;
    if span < 0.5 || end < 5 {
        return Err(usage(anyhow!(
            "{name}: the still start lasts only {span:.2} s: at least 0.5 s is needed to measure the \
             zero-rate offset"
        )));
    }
    let n = end as f64;
    let mut mean = [0.0; 3];
    for r in &recs[..end] {
        for (m, c) in mean.iter_mut().zip(r.raw) {
            *m += f64::from(c) * s / n;
        }
    }
    let mut spread = [0.0f64; 3];
    for r in &recs[..end] {
        for ((sp, c), m) in spread.iter_mut().zip(r.raw).zip(mean) {
            *sp += (f64::from(c) * s - m).powi(2) / n;
        }
    }
    let ts = span / (n - 1.0);
    let threshold_dps = paper_threshold_dps(ts);
    for (axis, sp) in ["x", "y", "z"].iter().zip(spread) {
        // Noise at rest is well below the no-motion threshold; a spread of
        // half of it means the start was not still and its mean is no offset.
        if sp.sqrt() > threshold_dps / 2.0 {
            return Err(usage(anyhow!(
                "{name}: the first {span:.1} s are not still ({axis} spread {:.2} dps against a \
                 no-motion threshold of {threshold_dps:.2} dps): the zero-rate offset cannot be \
                 measured",
                sp.sqrt()
            )));
        }
    }
    let pipeline = match &opts.classifier {
        Classifier::Paper => None,
        Classifier::Pipeline(cfg) => {
            let span = recs[recs.len() - 1].t_s - t0;
            let device = DeviceInfo {
                sensitivity_dps: s,
                odr_hz: ((recs.len() - 1) as f64 / span.max(1e-9)).max(1.0),
            };
            let lookback = if cfg.stillness.enabled {
                (cfg.stillness.lookback_s * device.odr_hz).round() as usize
            } else {
                0
            };
            let mut p = Pipeline::new((**cfg).clone(), device);
            let mut m: Vec<(bool, f64)> = recs
                .iter()
                .map(|r| {
                    let o = p.push(&Sample {
                        t_s: r.t_s,
                        raw: r.raw,
                        temp_raw: r.temp_raw,
                        flags: 0,
                    });
                    let moving =
                        matches!(o.motion_state, MotionState::Straight | MotionState::Turning);
                    (moving, o.vibration)
                })
                .collect();
            mark_lookback(&mut m, lookback);
            Some(m)
        }
    };
    Ok(Decoded {
        input,
        start: end,
        mean,
        threshold_dps,
        temp0: -f64::from(recs[0].temp_raw),
        startup_se_z: (spread[2] / n).sqrt(),
        pipeline,
    })
}

/// The pipeline reports the last `lookback` still samples before motion as
/// still but integrates them as motion once it resumes (so the onset of a
/// turn is not lost): they are motion for the fit too.
fn mark_lookback(m: &mut [(bool, f64)], lookback: usize) {
    for i in 1..m.len() {
        if m[i].0 && !m[i - 1].0 {
            for j in (i.saturating_sub(lookback)..i).rev() {
                if m[j].0 {
                    break;
                }
                m[j].0 = true;
            }
        }
    }
}

/// Least-squares slope with intercept.
#[derive(Clone, Copy, Debug, Default)]
struct SlopeFit {
    n: f64,
    sx: f64,
    sy: f64,
    sxx: f64,
    sxy: f64,
    syy: f64,
}

impl SlopeFit {
    fn push(&mut self, x: f64, y: f64) {
        self.n += 1.0;
        self.sx += x;
        self.sy += y;
        self.sxx += x * x;
        self.sxy += x * y;
        self.syy += y * y;
    }

    /// (slope, standard error).
    fn solve(&self) -> Option<(f64, Option<f64>)> {
        let vxx = self.sxx - self.sx * self.sx / self.n;
        if self.n < 3.0 || vxx <= 0.0 {
            return None;
        }
        let vxy = self.sxy - self.sx * self.sy / self.n;
        let vyy = self.syy - self.sy * self.sy / self.n;
        let b = vxy / vxx;
        let rss = (vyy - b * vxy).max(0.0);
        Some((b, Some((rss / (self.n - 2.0) / vxx).sqrt())))
    }
}

/// Parameter columns of the chunk regression.
const SCALE: usize = 0;
const K0: usize = 1;
const KV: usize = 2;
const KT: usize = 3;
const NPAR: usize = 4;

/// Weighted least-squares normal equations over the chunk rows.
#[derive(Clone, Debug, Default)]
struct Normal {
    a: [[f64; NPAR]; NPAR],
    b: [f64; NPAR],
    yy: f64,
    rows: usize,
}

impl Normal {
    fn push(&mut self, x: [f64; NPAR], y: f64, w: f64) {
        for i in 0..NPAR {
            for j in 0..NPAR {
                self.a[i][j] += w * x[i] * x[j];
            }
            self.b[i] += w * x[i] * y;
        }
        self.yy += w * y * y;
        self.rows += 1;
    }

    /// Solves the sub-system of columns `cols`: coefficients and inverse.
    fn solve(&self, cols: &[usize]) -> Option<(Vec<f64>, Vec<Vec<f64>>)> {
        let n = cols.len();
        let mut m: Vec<Vec<f64>> = cols
            .iter()
            .map(|&i| {
                let mut row: Vec<f64> = cols.iter().map(|&j| self.a[i][j]).collect();
                row.extend((0..n).map(|k| if cols[k] == i { 1.0 } else { 0.0 }));
                row
            })
            .collect();
        // Gauss-Jordan on [A | I]; the systems are at most 4x4.
        for c in 0..n {
            let p = (c..n).max_by(|&x, &y| m[x][c].abs().total_cmp(&m[y][c].abs()))?;
            if m[p][c].abs() < 1e-300 {
                return None;
            }
            m.swap(c, p);
            let d = m[c][c];
            for v in m[c].iter_mut() {
                *v /= d;
            }
            let pivot = m[c].clone();
            for (r, row) in m.iter_mut().enumerate() {
                let f = row[c];
                if r != c && f != 0.0 {
                    for (v, p) in row.iter_mut().zip(&pivot) {
                        *v -= f * p;
                    }
                }
            }
        }
        let inv: Vec<Vec<f64>> = m.iter().map(|row| row[n..].to_vec()).collect();
        let beta = (0..n)
            .map(|i| (0..n).map(|j| inv[i][j] * self.b[cols[j]]).sum())
            .collect();
        Some((beta, inv))
    }

    /// The share of column `j`'s weighted sum of squares that the columns
    /// `given` do not explain (1: independent, 0: collinear).
    fn independence(&self, given: &[usize], j: usize) -> f64 {
        let ajj = self.a[j][j];
        if ajj <= 0.0 {
            return 0.0;
        }
        if given.is_empty() {
            return 1.0;
        }
        let mut cols = given.to_vec();
        cols.push(j);
        match self.solve(&cols) {
            // The last diagonal of the inverse is 1 / Schur complement.
            Some((_, inv)) => {
                let d = inv[cols.len() - 1][cols.len() - 1];
                if d > 0.0 {
                    (1.0 / d / ajj).min(1.0)
                } else {
                    0.0
                }
            }
            None => 0.0,
        }
    }
}

/// Below this share a column is taken as determined by the others.
const MIN_INDEPENDENCE: f64 = 0.05;
/// The vibration and temperature terms need real variety, not noise.
const MIN_INDEPENDENCE_OPTIONAL: f64 = 0.1;
/// Turned angle below which scale and tilt are not determined, degrees.
const MIN_TURNED_DEG: f64 = 180.0;
/// Motion time below which the motion bias is not determined, seconds.
const MIN_MOTION_S: f64 = 5.0;
/// Change of the true rate between samples below which it is steady, deg/s.
const STEADY_DPS: f64 = 0.5;
/// Relative temperature span below which its term is not fitted, degC.
const MIN_TEMP_SPAN_C: f64 = 2.0;
/// Still time below which the still bias slope is not fitted, seconds.
const MIN_STILL_S: f64 = 60.0;

fn fx_bias_tempco(opts: &FitOptions) -> Option<f64> {
    opts.fixed.bias_tempco
}

/// Fits a calibration from the recordings.
pub fn fit(inputs: &[FitInput], opts: &FitOptions) -> anyhow::Result<Fitted> {
    if inputs.is_empty() {
        return Err(usage(anyhow!("calibrate: no recordings given")));
    }
    let mut decoded = Vec::with_capacity(inputs.len());
    for input in inputs {
        let has_truth = input
            .records
            .iter()
            .any(|r| r.truth_heading_deg.is_some_and(f64::is_finite));
        if !has_truth && input.expected_net_rotation_deg.is_none() {
            return Err(usage(anyhow!(
                "{}: no truth_heading_deg column and no expected_net_rotation_deg metadata: nothing \
                 to fit against",
                input.name
            )));
        }
        decoded.push(decode(input, opts)?);
    }

    // Pass 1: tilt from the motion samples of every file (same mounting).
    // Also the still bias against temperature from the still samples: the
    // zero-rate change the pipeline carries through motion.
    let mut tilt_fit = [SlopeFit::default(); 2];
    let mut still_fit = SlopeFit::default();
    let (mut still_t_min, mut still_t_max, mut still_s) = (f64::INFINITY, f64::NEG_INFINITY, 0.0);
    let mut turned_deg = 0.0;
    let mut motion_s = 0.0;
    for d in &decoded {
        let recs = &d.input.records;
        for i in d.start..recs.len() {
            let w = d.w(i);
            let dt = (recs[i].t_s - recs[i - 1].t_s).max(0.0);
            if d.moving(i, &w) {
                tilt_fit[0].push(w[2], w[0]);
                tilt_fit[1].push(w[2], w[1]);
                turned_deg += w[2].abs() * dt;
                motion_s += dt;
            } else {
                let temp = -f64::from(recs[i].temp_raw) - d.temp0;
                still_fit.push(temp, w[2]);
                still_t_min = still_t_min.min(temp);
                still_t_max = still_t_max.max(temp);
                still_s += dt;
            }
        }
    }
    let bias_tempco = match fx_bias_tempco(opts) {
        Some(v) => Some(Estimate::fixed(v)),
        None if still_t_max - still_t_min >= MIN_TEMP_SPAN_C && still_s >= MIN_STILL_S => {
            still_fit.solve().map(|(v, se)| Estimate {
                value: v,
                std_err: se,
                fixed: false,
            })
        }
        None => None,
    };
    if motion_s < MIN_MOTION_S {
        return Err(usage(anyhow!(
            "motion bias k0: the recordings hold only {motion_s:.1} s of motion (at least \
             {MIN_MOTION_S} s needed)"
        )));
    }
    let mut tilt = [Estimate::fixed(0.0); 2];
    for (k, (name, fixed)) in [
        ("tilt_xz", opts.fixed.tilt_xz),
        ("tilt_yz", opts.fixed.tilt_yz),
    ]
    .into_iter()
    .enumerate()
    {
        tilt[k] = match fixed {
            Some(v) => Estimate::fixed(v),
            None => {
                if turned_deg < MIN_TURNED_DEG {
                    return Err(usage(anyhow!(
                        "{name}: the recordings turn only {turned_deg:.0} deg in all (at least \
                         {MIN_TURNED_DEG} deg of turns needed); give turns or --fix {name}=VALUE"
                    )));
                }
                let (v, se) = tilt_fit[k]
                    .solve()
                    .ok_or_else(|| usage(anyhow!("{name}: the z rate does not vary in motion")))?;
                Estimate {
                    value: v,
                    std_err: se,
                    fixed: false,
                }
            }
        };
    }
    let a = [tilt[0].value, tilt[1].value];

    // Pass 2: chunk rows.
    let mut normal = Normal::default();
    let mut truth_turned = 0.0;
    let mut net_rows_turned = 0.0;
    let mut vib_sum = 0.0;
    let mut vib_t = 0.0;
    let mut temp_min = f64::INFINITY;
    let mut temp_max = f64::NEG_INFINITY;
    let fx = &opts.fixed;
    let chunk_vib = std::cell::RefCell::new(Vec::new());
    let push_row = |normal: &mut Normal, c: &Chunk| {
        if c.t <= 0.0 {
            return;
        }
        let x = [c.truth, c.t, c.vib, c.temp];
        let mut y = c.meas - c.truth;
        // Fixed parameters move to the left-hand side.
        let fixed = [
            fx.scale_z.map(|s| s - 1.0),
            None,
            fx.k_vibration,
            fx.k_temperature,
        ];
        for (xi, f) in x.iter().zip(fixed) {
            if let Some(f) = f {
                y -= f * xi;
            }
        }
        // The still bias moves with temperature in motion too: what is left
        // is the motion bias proper.
        if let Some(b) = &bias_tempco {
            y -= b.value * c.temp;
        }
        normal.push(x, y, 1.0 / c.t);
        chunk_vib.borrow_mut().push(c.vib / c.t);
    };
    let n_vib = |d: &Decoded| {
        let recs = &d.input.records;
        let span = recs[recs.len() - 1].t_s - recs[0].t_s;
        let rate = (recs.len() - 1) as f64 / span.max(1e-9);
        (opts.vibration_window_s * rate).round().max(2.0) as usize
    };
    // The yaw rate as the pipeline takes it: the projection onto the
    // vertical the tilt gives (the silent axes' motion biases leak into it).
    let norm = (1.0 + a[0] * a[0] + a[1] * a[1]).sqrt();
    let yaw = |w: &[f64; 3]| (a[0] * w[0] + a[1] * w[1] + w[2]) / norm;
    for d in &decoded {
        let recs = &d.input.records;
        let n = n_vib(d);
        let (mut vx, mut vy) = (SlidingVariance::new(n), SlidingVariance::new(n));
        let with_truth = recs
            .iter()
            .any(|r| r.truth_heading_deg.is_some_and(f64::is_finite));
        let mut chunk = Chunk::default();
        let mut whole = Chunk::default();
        let mut prev_truth_step: Option<f64> = None;
        for i in d.start..recs.len() {
            let w = d.w(i);
            vx.push(w[0] - a[0] * w[2]);
            vy.push(w[1] - a[1] * w[2]);
            let dt = (recs[i].t_s - recs[i - 1].t_s).max(0.0);
            let truth_step = match (recs[i].truth_heading_deg, recs[i - 1].truth_heading_deg) {
                (Some(b), Some(a)) if a.is_finite() && b.is_finite() => Some(b - a),
                _ => None,
            };
            let moving = d.moving(i, &w);
            if !moving || (with_truth && truth_step.is_none()) {
                push_row(&mut normal, &chunk);
                chunk = Chunk::default();
                prev_truth_step = None;
                continue;
            }
            let vibr = match &d.pipeline {
                Some(m) => m[i].1,
                None => 0.5 * (vx.variance() + vy.variance()),
            };
            let temp = -f64::from(recs[i].temp_raw) - d.temp0;
            vib_sum += vibr * dt;
            vib_t += dt;
            temp_min = temp_min.min(temp);
            temp_max = temp_max.max(temp);
            // Trapezoid: the truth is the heading at the sample times, so
            // pairing it with the rectangle sum would leave half a sample of
            // every rate change in the rows that cut a turn.
            let step = Chunk {
                meas: 0.5 * (yaw(&w) + yaw(&d.w(i - 1))) * dt,
                truth: truth_step.unwrap_or(0.0),
                t: dt,
                vib: vibr * dt,
                temp: temp * dt,
            };
            if with_truth {
                chunk.add(&step);
                truth_turned += step.truth.abs();
                // Cut inside motion only where the true rate is steady (a
                // cut across a rate step would miscount a sample's turn).
                let steady = matches!(
                    (prev_truth_step, truth_step),
                    (Some(a), Some(b)) if (b - a).abs() <= STEADY_DPS * dt
                );
                if chunk.t >= opts.chunk_s && steady {
                    push_row(&mut normal, &chunk);
                    chunk = Chunk::default();
                }
                prev_truth_step = truth_step;
            } else {
                whole.add(&step);
            }
        }
        if with_truth {
            push_row(&mut normal, &chunk);
        } else if let Some(net) = d.input.expected_net_rotation_deg {
            whole.truth = net;
            net_rows_turned += net.abs();
            push_row(&mut normal, &whole);
        }
    }

    // Which columns the rows determine, in order of need.
    let mut notes = Vec::new();
    let mut cols = vec![K0];
    if fx.scale_z.is_none() {
        if truth_turned + net_rows_turned < MIN_TURNED_DEG {
            return Err(usage(anyhow!(
                "scale_z: the recordings turn only {:.0} deg in motion (at least {MIN_TURNED_DEG} \
                 deg needed); give turns or --fix scale_z=VALUE",
                truth_turned + net_rows_turned
            )));
        }
        let ind = normal.independence(&cols, SCALE);
        if ind < MIN_INDEPENDENCE {
            return Err(usage(anyhow!(
                "scale_z: confounded with the motion bias k0 (only {:.1} % of the turn signal is \
                 independent of the motion time: net rotations only, all in one direction); give \
                 recordings with truth_heading_deg, turns both ways, or --fix scale_z=VALUE",
                ind * 100.0
            )));
        }
        cols.push(SCALE);
    }
    if fx.k_vibration.is_none() {
        let ind = normal.independence(&cols, KV);
        if ind >= MIN_INDEPENDENCE_OPTIONAL {
            cols.push(KV);
        } else {
            notes.push(format!(
                "k_vibration not fitted: the vibration hardly varies between motion chunks \
                 ({:.1} % independent of the motion time); the motion bias is k0 alone",
                ind * 100.0
            ));
        }
    }
    if fx.k_temperature.is_none() {
        let span = temp_max - temp_min;
        let ind = normal.independence(&cols, KT);
        if span >= MIN_TEMP_SPAN_C && ind >= MIN_INDEPENDENCE_OPTIONAL {
            cols.push(KT);
        } else {
            notes.push(format!(
                "k_temperature not fitted: the recordings span {:.1} degC in motion (at least \
                 {MIN_TEMP_SPAN_C} needed)",
                span.max(0.0)
            ));
        }
    }
    let (beta, inv) = normal
        .solve(&cols)
        .ok_or_else(|| usage(anyhow!("motion bias k0: the motion rows are degenerate")))?;
    let bz: f64 = cols.iter().zip(&beta).map(|(&c, b)| b * normal.b[c]).sum();
    let rss = (normal.yy - bz).max(0.0);
    let dof = normal.rows as f64 - cols.len() as f64;
    let sigma2 = (dof > 0.0).then(|| rss / dof);
    let est = |col: usize| -> Option<Estimate> {
        let k = cols.iter().position(|&c| c == col)?;
        Some(Estimate {
            value: beta[k],
            std_err: sigma2.map(|s2| (s2 * inv[k][k]).max(0.0).sqrt()),
            fixed: false,
        })
    };
    let scale_z = match fx.scale_z {
        Some(v) => Estimate::fixed(v),
        None => {
            let e = est(SCALE).expect("scale column fitted");
            Estimate {
                value: 1.0 + e.value,
                ..e
            }
        }
    };
    let mut fitted = Fitted {
        scale_z,
        tilt_xz: tilt[0],
        tilt_yz: tilt[1],
        k0_dps: est(K0).expect("k0 column fitted"),
        k_vibration: fx.k_vibration.map(Estimate::fixed).or_else(|| est(KV)),
        k_temperature: fx.k_temperature.map(Estimate::fixed).or_else(|| est(KT)),
        bias_tempco,
        rows: normal.rows,
        // Weighted residual per row, scaled back to a 1 s chunk.
        residual_rms_deg: (rss / normal.rows.max(1) as f64 * opts.chunk_s).sqrt(),
        mean_vibration: if vib_t > 0.0 { vib_sum / vib_t } else { 0.0 },
        vibration_range: percentile_range(chunk_vib.into_inner()),
        notes,
    };
    shrink_optional_terms(&mut fitted);
    if let Classifier::Pipeline(cfg) = &opts.classifier {
        refine_in_loop(&decoded, cfg, &mut fitted);
    }
    Ok(fitted)
}

/// The share of a fitted value to keep given its standard error: v^2 / (v^2 +
/// se^2), the least-squares shrinkage towards 0. A term whose error is as
/// large as its value is mostly noise, and applying noise makes the heading
/// worse than not calibrating it at all.
fn shrinkage(e: &Estimate) -> f64 {
    match (e.fixed, e.std_err) {
        (false, Some(se)) if se > 0.0 => e.value * e.value / (e.value * e.value + se * se),
        _ => 1.0,
    }
}

/// The optional motion-bias terms (vibration, temperature) are shrunk by
/// their own uncertainty; one that keeps under half its value is dropped.
fn shrink_optional_terms(f: &mut Fitted) {
    for (name, slot) in [
        ("k_vibration", &mut f.k_vibration),
        ("k_temperature", &mut f.k_temperature),
    ] {
        let Some(e) = slot.as_mut() else { continue };
        let keep = shrinkage(e);
        if keep < 0.5 {
            f.notes.push(format!(
                "{name} dropped: {:.4} +- {:.4} is not distinguishable from 0",
                e.value,
                e.std_err.unwrap_or(0.0)
            ));
            *slot = None;
        } else if keep < 1.0 {
            f.notes.push(format!(
                "{name} shrunk to {:.0} % of its fit ({:.4}) for its uncertainty",
                keep * 100.0,
                e.value
            ));
            e.value *= keep;
        }
    }
}

/// Size of the motion-bias probe of [`refine_in_loop`], deg/s.
const LOOP_PROBE_DPS: f64 = 0.01;

/// The chunk regression measures the motion bias against the start-up mean,
/// but the pipeline also re-measures the bias in every still pause (and
/// corrects the heading for it backwards), so part of what the regression
/// calls motion bias the pipeline removes already. Replaying each
/// calibration recording through the pipeline with the fitted calibration,
/// and once more with the motion bias moved by a probe, gives how the
/// pipeline's heading error depends on the offset; the least-squares offset
/// change over all files' error traces is added to k0. Its standard error
/// comes from the spread of the per-file changes (the files are independent,
/// unlike the 1 s chunks), and k0 is shrunk by it.
fn refine_in_loop(decoded: &[Decoded], cfg: &PipelineConfig, f: &mut Fitted) {
    if !cfg.motion_bias.enabled {
        return;
    }
    let base = f.calibration();
    let mut probe = base.clone();
    for p in &mut probe.motion_bias {
        p.offset_dps += LOOP_PROBE_DPS;
    }
    let mut per_file = Vec::new();
    let (mut num, mut den) = (0.0, 0.0);
    let mut floor2 = 0.0;
    for d in decoded {
        let recs = &d.input.records;
        let with_truth = recs
            .iter()
            .any(|r| r.truth_heading_deg.is_some_and(f64::is_finite));
        let net = d.input.expected_net_rotation_deg;
        if !with_truth && net.is_none() {
            continue;
        }
        let span = recs[recs.len() - 1].t_s - recs[0].t_s;
        let device = DeviceInfo {
            sensitivity_dps: d.input.sensitivity_dps,
            odr_hz: ((recs.len() - 1) as f64 / span.max(1e-9)).max(1.0),
        };
        let (e0, startup_se) = loop_errors(recs, &device, cfg, &base, net);
        let (e1, _) = loop_errors(recs, &device, cfg, &probe, net);
        let (mut n, mut m) = (0.0, 0.0);
        for (a, b) in e0.iter().zip(&e1) {
            let s = (b - a) / LOOP_PROBE_DPS;
            n += a * s;
            m += s * s;
        }
        // A file without motion does not see the offset.
        if m > 1e-6 {
            num += n;
            den += m;
            per_file.push(-n / m);
            // The pipeline's start-up standard error counts the samples'
            // correlation; the decoder's does not.
            let se = startup_se.unwrap_or(d.startup_se_z).max(d.startup_se_z);
            floor2 += se * se;
        }
    }
    if den <= 0.0 {
        return;
    }
    let delta = -num / den;
    let k = per_file.len() as f64;
    // A few files can agree by chance: no file's offset is known better
    // than the start-up mean it is relative to.
    let floor = floor2.sqrt() / k;
    // One file has no spread to show: its offset is known as well as its
    // start-up mean (the chunk regression's error, from residuals of
    // correlated samples, says far less and would shrink k0 away).
    let se = if k >= 2.0 {
        let mean = per_file.iter().sum::<f64>() / k;
        let var = per_file.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (k - 1.0);
        (var / k).sqrt().max(floor)
    } else {
        floor
    };
    // The calibration divides the offset by scale_z (true units).
    let k0 = &mut f.k0_dps;
    k0.value += delta * f.scale_z.value;
    k0.std_err = Some(se * f.scale_z.value);
    let keep = shrinkage(k0);
    f.notes.push(format!(
        "k0 refined by {:+.4} dps replaying the pipeline over {} recordings{}",
        delta * f.scale_z.value,
        per_file.len(),
        if keep < 1.0 {
            format!(", then shrunk to {:.0} % for its uncertainty", keep * 100.0)
        } else {
            String::new()
        }
    ));
    k0.value *= keep;
    // Keep the vibration term's table consistent with the shrunk k0.
    if let Some(kv) = f.k_vibration.as_mut() {
        kv.value *= keep;
    }
}

/// The pipeline's heading error per sample after start-up (relative to the
/// error when it starts running), against the truth column; or, with only a
/// net rotation, the one error at the end.
fn loop_errors(
    recs: &[Record],
    device: &DeviceInfo,
    cfg: &PipelineConfig,
    cal: &Calibration,
    net: Option<f64>,
) -> (Vec<f64>, Option<f64>) {
    let mut p = Pipeline::new(cfg.clone(), device.clone()).with_calibration(cal.clone());
    let mut out = Vec::with_capacity(recs.len());
    let mut origin: Option<(f64, f64)> = None;
    let mut last = 0.0;
    for r in recs {
        let o = p.push(&Sample {
            t_s: r.t_s,
            raw: r.raw,
            temp_raw: r.temp_raw,
            flags: 0,
        });
        if o.flags & crate::sample::flags::CALIBRATING != 0 {
            continue;
        }
        last = o.heading_deg;
        match r.truth_heading_deg.filter(|v| v.is_finite()) {
            Some(t) => {
                let (h0, t0) = *origin.get_or_insert((o.heading_deg, t));
                out.push((o.heading_deg - h0) - (t - t0));
            }
            None if net.is_some() => {
                origin.get_or_insert((o.heading_deg, 0.0));
            }
            None => {}
        }
    }
    if out.is_empty()
        && let (Some(net), Some((h0, _))) = (net, origin)
    {
        out.push(last - h0 - net);
    }
    (out, p.startup_result().map(|r| r.bias_std_z))
}

/// The 5th and 95th percentiles (0, 0 when empty).
fn percentile_range(mut v: Vec<f64>) -> (f64, f64) {
    if v.is_empty() {
        return (0.0, 0.0);
    }
    v.sort_by(f64::total_cmp);
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
    (at(0.05), at(0.95))
}

/// Integrals over one chunk of motion.
#[derive(Clone, Copy, Debug, Default)]
struct Chunk {
    /// sum(w_z dt), deg.
    meas: f64,
    /// Truth change, deg.
    truth: f64,
    /// Duration, s.
    t: f64,
    /// sum(vibr dt).
    vib: f64,
    /// sum(temp dt).
    temp: f64,
}

impl Chunk {
    fn add(&mut self, o: &Chunk) {
        self.meas += o.meas;
        self.truth += o.truth;
        self.t += o.t;
        self.vib += o.vib;
        self.temp += o.temp;
    }
}

/// Reads a recording for the fit (bad input exits 2 and names the file,
/// line and column).
pub fn read_input(path: &Path) -> anyhow::Result<FitInput> {
    use crate::recording::{RecordingError, RecordingReader};
    let wrap = |e: RecordingError| {
        if e.is_bad_input() {
            usage(e)
        } else {
            anyhow::Error::new(e)
        }
    };
    let mut reader = RecordingReader::open(path).map_err(wrap)?;
    let expected_net_rotation_deg = match reader.metadata().get("expected_net_rotation_deg") {
        None => None,
        Some(v) => Some(
            v.trim()
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| {
                    usage(anyhow!(
                        "{}: metadata expected_net_rotation_deg={v:?} is not a number",
                        path.display()
                    ))
                })?,
        ),
    };
    let sensitivity_dps = reader.sensitivity_dps();
    let mut records = Vec::new();
    while let Some(r) = reader.next_record().map_err(wrap)? {
        records.push(r);
    }
    Ok(FitInput {
        name: path.display().to_string(),
        sensitivity_dps,
        records,
        expected_net_rotation_deg,
    })
}

pub fn cmd_calibrate(args: CalibrateArgs) -> anyhow::Result<ExitCode> {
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
    for f in &args.fix {
        opts.fixed.set(f)?;
    }
    let inputs = args
        .files
        .iter()
        .map(|p| read_input(p))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let fitted = fit(&inputs, &opts)?;
    let text = fitted.to_toml()?;
    std::fs::write(&args.output, text)
        .map_err(|e| anyhow!("{}: cannot write: {e}", args.output.display()))?;
    // A closed stdout (`| head`) is no reason to fail: the file is written.
    let mut out = std::io::stdout().lock();
    let _ = writeln!(out, "{}wrote {}", fitted.report(), args.output.display());
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal as Gauss};

    const SENS: f64 = 8.75e-3;

    /// The fit's arithmetic is tested under the paper's classification (the
    /// synthetic data below are not a full simulation).
    fn paper_opts() -> FitOptions {
        FitOptions {
            classifier: Classifier::Paper,
            ..FitOptions::default()
        }
    }

    /// A small synthetic unit: the true rate goes through scale, tilt,
    /// start-up offset, a motion bias k0 + kv*vibr and white noise; the robot
    /// vibrates (silent-axis noise of `vib_sd`) while moving.
    struct Unit {
        offset: [f64; 3],
        scale: f64,
        tilt: [f64; 2],
        k0: f64,
        kv: f64,
        noise_sd: f64,
        /// Warm-up, degC per minute, and the z zero-rate change per degC.
        warm_c_per_min: f64,
        tempco: f64,
    }

    /// `segments`: (duration s, target yaw rate dps, vibration sd dps). The
    /// rate slews to its target at 900 dps/s, as a turntable or robot does;
    /// the truth is the exact integral of that piecewise-linear rate.
    fn record(unit: &Unit, segments: &[(f64, f64, f64)], seed: u64, with_truth: bool) -> FitInput {
        let hz = 95.0;
        let dt = 1.0 / hz;
        let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
        let g = Gauss::new(0.0, 1.0).unwrap();
        let mut i = 0u32;
        let mut heading = 0.0;
        let mut rate: f64 = 0.0;
        let mut records = Vec::new();
        for &(dur, target, vib) in segments {
            let n = (dur * hz).round() as usize;
            for _ in 0..n {
                let prev = rate;
                rate = target.clamp(rate - 900.0 * dt, rate + 900.0 * dt);
                if i > 0 {
                    heading += 0.5 * (prev + rate) * dt;
                }
                let moving = rate != 0.0 || vib > 0.0;
                let vibr = vib * vib;
                let temp = unit.warm_c_per_min * f64::from(i) * dt / 60.0;
                let bias = if moving {
                    unit.k0 + unit.kv * vibr
                } else {
                    0.0
                } + unit.tempco * temp;
                // A tilted sensor sees the rotation along (a_xz, a_yz, 1)/norm.
                let norm = (1.0 + unit.tilt[0].powi(2) + unit.tilt[1].powi(2)).sqrt();
                let r = rate / norm;
                let mut w = [
                    unit.offset[0] + unit.tilt[0] * r + vib * g.sample(&mut rng),
                    unit.offset[1] + unit.tilt[1] * r + vib * g.sample(&mut rng),
                    unit.offset[2] + unit.scale * r + bias,
                ];
                for v in w.iter_mut() {
                    *v += unit.noise_sd * g.sample(&mut rng);
                }
                records.push(Record {
                    t_s: f64::from(i) * dt,
                    raw: w.map(|v| (v / SENS).round() as i16),
                    temp_raw: -(temp.round() as i8),
                    truth_heading_deg: with_truth.then_some(heading),
                });
                i += 1;
            }
        }
        FitInput {
            name: format!("synthetic-{seed}"),
            sensitivity_dps: SENS,
            records,
            expected_net_rotation_deg: (!with_truth).then_some(heading),
        }
    }

    fn unit() -> Unit {
        Unit {
            offset: [0.8, -0.3, 1.1],
            scale: 1.01,
            tilt: [0.014, -0.03],
            k0: 0.37,
            kv: 0.0,
            noise_sd: 0.3,
            warm_c_per_min: 0.0,
            tempco: 0.0,
        }
    }

    /// The paper's test, `cycles` times: left 360 at 90 dps, pause, right.
    fn paper_test(cycles: usize, vib: f64) -> Vec<(f64, f64, f64)> {
        let mut s = vec![(10.0, 0.0, 0.0)];
        for _ in 0..cycles {
            s.extend([
                (4.0, 90.0, vib),
                (0.35, 0.0, vib),
                (4.0, -90.0, vib),
                (0.35, 0.0, vib),
            ]);
        }
        s
    }

    #[test]
    fn known_motion_bias_scale_and_tilt_are_recovered_within_their_uncertainty() {
        let u = unit();
        let input = record(&u, &paper_test(6, 2.0), 1, true);
        let f = fit(&[input], &paper_opts()).unwrap();
        let check = |name: &str, e: Estimate, truth: f64| {
            let se = e.std_err.unwrap();
            assert!(
                se > 0.0 && se < 0.05 * truth.abs().max(0.1),
                "{name}: se {se}"
            );
            assert!(
                (e.value - truth).abs() < 4.0 * se,
                "{name}: {} +- {se} vs {truth}",
                e.value
            );
        };
        check("k0", f.k0_dps, u.k0);
        check("scale_z", f.scale_z, u.scale);
        check("tilt_xz", f.tilt_xz, u.tilt[0]);
        check("tilt_yz", f.tilt_yz, u.tilt[1]);
        assert!(
            f.k_vibration.is_none(),
            "one vibration level cannot give k1"
        );
        assert!(f.notes.iter().any(|n| n.contains("k_vibration")));
        assert!(f.k_temperature.is_none());
    }

    #[test]
    fn one_recording_states_k0_as_well_as_its_start_up_mean_allows() {
        // A motion bias three start-up standard errors from 0: one recording
        // is all `calibrate` gets, and its k0 must survive shrinkage.
        let noise_sd = 0.3;
        let se_startup = noise_sd / (10.0f64 * 95.0).sqrt();
        let u = Unit {
            k0: 3.0 * se_startup,
            noise_sd,
            ..unit()
        };
        let input = record(&u, &paper_test(12, 0.0), 4, true);
        let f = fit(&[input], &FitOptions::default()).unwrap();
        let se = f.k0_dps.std_err.unwrap();
        assert!(
            se > 0.7 * se_startup && se < 1.5 * se_startup,
            "k0 se {se} vs start-up {se_startup}"
        );
        assert!(
            (f.k0_dps.value - u.k0).abs() < 4.0 * se,
            "{} +- {se} vs {}",
            f.k0_dps.value,
            u.k0
        );
        assert!(
            f.k0_dps.value > 0.3 * u.k0,
            "{} shrunk away",
            f.k0_dps.value
        );
    }

    #[test]
    fn still_bias_slope_with_temperature_comes_from_the_still_samples() {
        let u = Unit {
            warm_c_per_min: 1.0,
            tempco: 0.03,
            ..unit()
        };
        // A 5-minute still warm-up, then the paper's test.
        let mut segs = vec![(10.0, 0.0, 0.0), (300.0, 0.0, 0.0)];
        segs.extend(paper_test(4, 2.0).into_iter().skip(1));
        let f = fit(&[record(&u, &segs, 11, true)], &paper_opts()).unwrap();
        let b = f.bias_tempco.expect("bias_tempco fitted");
        // Temperature is read in whole degrees: allow for the quantisation.
        assert!((b.value - 0.03).abs() < 0.005, "{b:?}");
        // With the still slope taken out, the motion bias is the unit's.
        assert!((f.k0_dps.value - u.k0).abs() < 0.03, "{:?}", f.k0_dps);
        let cal = f.calibration();
        let tempco = cal.bias_tempco_dps_per_c.unwrap();
        assert!((tempco - b.value / f.scale_z.value).abs() < 1e-12);
    }

    #[test]
    fn vibration_dependence_is_fitted_when_vibration_varies() {
        let u = Unit { kv: 0.1, ..unit() };
        let mut segs = paper_test(4, 0.5);
        segs.extend(paper_test(4, 3.0).into_iter().skip(1));
        let input = record(&u, &segs, 2, true);
        let f = fit(&[input], &paper_opts()).unwrap();
        let kv = f.k_vibration.expect("k_vibration fitted");
        let se = kv.std_err.unwrap();
        assert!(
            (kv.value - 0.1).abs() < 4.0 * se + 0.01,
            "{} +- {se}",
            kv.value
        );
        let k0 = f.k0_dps;
        assert!(
            (k0.value - 0.37).abs() < 4.0 * k0.std_err.unwrap() + 0.02,
            "{k0:?}"
        );
    }

    #[test]
    fn a_recording_without_turns_is_refused_naming_the_parameter() {
        let segs = [(10.0, 0.0, 0.0), (60.0, 0.0, 2.0)];
        let input = record(&unit(), &segs, 3, true);
        let e = fit(&[input], &paper_opts()).unwrap_err();
        assert!(crate::cmd::is_usage_error(&e));
        let msg = format!("{e:#}");
        assert!(msg.contains("tilt_xz") && msg.contains("turn"), "{msg}");
    }

    #[test]
    fn no_turns_with_scale_and_tilt_fixed_fits_the_motion_bias_alone() {
        let segs = [(10.0, 0.0, 0.0), (60.0, 0.0, 2.0)];
        let input = record(&unit(), &segs, 4, true);
        let mut opts = paper_opts();
        for f in ["scale_z=1", "tilt_xz=0", "tilt_yz=0"] {
            opts.fixed.set(f).unwrap();
        }
        let f = fit(&[input], &opts).unwrap();
        let se = f.k0_dps.std_err.unwrap();
        assert!((f.k0_dps.value - 0.37).abs() < 4.0 * se, "{:?}", f.k0_dps);
        assert!(f.scale_z.fixed);
    }

    #[test]
    fn a_still_recording_is_refused_for_lack_of_motion() {
        let input = record(&unit(), &[(30.0, 0.0, 0.0)], 5, true);
        let e = fit(&[input], &paper_opts()).unwrap_err();
        assert!(crate::cmd::is_usage_error(&e));
        assert!(format!("{e:#}").contains("k0"), "{e:#}");
    }

    #[test]
    fn net_rotation_in_one_direction_confounds_scale_with_motion_bias() {
        let segs = [(10.0, 0.0, 0.0), (8.0, 90.0, 1.0), (1.0, 0.0, 0.0)];
        let input = record(&unit(), &segs, 6, false);
        assert_eq!(input.expected_net_rotation_deg.map(f64::round), Some(720.0));
        let e = fit(&[input], &paper_opts()).unwrap_err();
        let msg = format!("{e:#}");
        assert!(crate::cmd::is_usage_error(&e));
        assert!(
            msg.contains("scale_z") && msg.contains("confounded"),
            "{msg}"
        );
    }

    #[test]
    fn net_rotation_with_scale_fixed_gives_the_motion_bias() {
        let u = unit();
        let segs = [(10.0, 0.0, 0.0), (8.0, 90.0, 1.0), (1.0, 0.0, 0.0)];
        let input = record(&u, &segs, 7, false);
        let mut opts = paper_opts();
        opts.fixed.set("scale_z=1.01").unwrap();
        let f = fit(&[input], &opts).unwrap();
        // One row: no residual to estimate the error, but the value is exact
        // up to noise (0.3 dps white over 8 s: a few mdps).
        assert!(f.k0_dps.std_err.is_none());
        assert!((f.k0_dps.value - 0.37).abs() < 0.02, "{:?}", f.k0_dps);
    }

    #[test]
    fn a_recording_without_truth_or_net_rotation_is_refused_naming_the_file() {
        let mut input = record(&unit(), &paper_test(2, 1.0), 8, false);
        input.expected_net_rotation_deg = None;
        let e = fit(&[input], &paper_opts()).unwrap_err();
        assert!(crate::cmd::is_usage_error(&e));
        assert!(format!("{e:#}").contains("synthetic-8"), "{e:#}");
    }

    #[test]
    fn a_start_that_is_not_still_is_refused() {
        let segs = [(5.0, 30.0, 1.0), (20.0, -30.0, 1.0)];
        let input = record(&unit(), &segs, 9, false);
        let e = fit(&[input], &paper_opts()).unwrap_err();
        assert!(crate::cmd::is_usage_error(&e));
        let msg = format!("{e:#}");
        assert!(
            msg.contains("not start still") || msg.contains("not still"),
            "{msg}"
        );
    }

    #[test]
    fn the_pipelines_lookback_samples_before_motion_count_as_motion() {
        let mut m: Vec<(bool, f64)> = [true, false, false, false, false, true, false, true]
            .iter()
            .map(|&b| (b, 0.0))
            .collect();
        mark_lookback(&mut m, 2);
        let got: Vec<bool> = m.iter().map(|x| x.0).collect();
        assert_eq!(got, [true, false, false, true, true, true, true, true]);
    }

    #[test]
    fn a_term_as_uncertain_as_its_value_is_shrunk_or_dropped() {
        let est = |value, se| Estimate {
            value,
            std_err: Some(se),
            fixed: false,
        };
        assert!((shrinkage(&est(0.1, 0.001)) - 1.0).abs() < 1e-3);
        assert!((shrinkage(&est(0.01, 0.01)) - 0.5).abs() < 1e-12);
        assert_eq!(shrinkage(&Estimate::fixed(0.3)), 1.0);
        let mut f = fit(
            &[record(&unit(), &paper_test(6, 2.0), 1, true)],
            &paper_opts(),
        )
        .unwrap();
        f.k_vibration = Some(est(-0.3, 0.4));
        f.k_temperature = Some(est(0.02, 0.005));
        shrink_optional_terms(&mut f);
        assert!(f.k_vibration.is_none(), "noise is not applied");
        let kt = f.k_temperature.unwrap().value;
        assert!(kt < 0.02 && kt > 0.018, "{kt}");
        assert!(f.notes.iter().any(|n| n.contains("k_vibration dropped")));
    }

    #[test]
    fn fix_rejects_unknown_names_and_bad_numbers() {
        let mut f = Fixed::default();
        assert!(crate::cmd::is_usage_error(&f.set("scale=1").unwrap_err()));
        assert!(crate::cmd::is_usage_error(
            &f.set("scale_z=abc").unwrap_err()
        ));
        assert!(crate::cmd::is_usage_error(&f.set("scale_z").unwrap_err()));
        f.set("k_vibration=0.5").unwrap();
        assert_eq!(f.k_vibration, Some(0.5));
    }

    #[test]
    fn written_toml_round_trips_through_calibration_parse() {
        let input = record(&unit(), &paper_test(3, 2.0), 10, true);
        let f = fit(&[input], &paper_opts()).unwrap();
        let text = f.to_toml().unwrap();
        let back = Calibration::parse(&text, Path::new("cal.toml")).unwrap();
        assert_eq!(back, f.calibration());
        assert!(text.contains("+-"), "{text}");
    }
}
