//! Stage 4: start-up calibration (paper IV). The robot stands still for
//! `startup_s`; the mean per axis is the zero-rate offset, the within-block
//! spread is the noise. The window is cut into blocks; a block whose spread
//! exceeds what a still gyro allows, or whose mean jumps away from the
//! window's, restarts the window (never calibrate on motion). After
//! `startup_timeout_s` the longest still stretch seen is used if it is long
//! enough, else the persisted bias table, else the longest still stretch or
//! pause (whichever is longer), else zero, and the result says it is a
//! fallback (the output is flagged degraded).
//!
//! Rotation during blocks judged not still is kept (as sums, O(1)), so when
//! calibration ends the heading starts from what the robot turned meanwhile
//! (a bump, or a robot that drove off before the window was complete),
//! with the final bias removed from it.
//!
//! **The provisional heading.** While the window is not complete and the
//! robot moves (a sample further from the still reference than its noise
//! allows, or a block judged not still), the same sums give a heading at
//! once: the rotation so far less the best bias available now
//! ([`Reference`]: the longest still stretch seen, or the longest pause
//! shorter than a block (`Pauses`), the persisted table at
//! this temperature, or 0 with the datasheet's zero-rate level as its
//! uncertainty, whichever is the most certain), with a standard deviation
//! from that bias's uncertainty (and the bias in motion's, which start-up
//! cannot measure) times the time in motion, the noise and the scale. While the robot stands still at start nothing is integrated: the
//! heading stays exactly 0. Whenever that estimate changes by more than the
//! sample's own rotation (a better bias, a block judged still after all, the
//! final bias when calibration ends), the published heading does not jump:
//! [`Blend`] carries the difference and spreads it over `blend_s`, and the
//! std counts what is left of it.

use serde::{Deserialize, Serialize};

use super::uncertainty::MIN_STD_DEG;

/// `[pipeline.startup]`
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StartupConfig {
    /// Length of one test block of the still window, seconds. Default 0.5.
    pub block_s: f64,
    /// A block whose per-axis standard deviation exceeds this is motion, deg/s.
    /// Default 1.0 (a still L3GD20 at 95-760 Hz shows 0.1-0.4).
    pub max_noise_dps: f64,
    /// A block whose mean exceeds this on any axis cannot be a zero-rate
    /// offset (the L3GD20's is of order 10 deg/s): it is motion, deg/s. Default 25.
    pub max_bias_dps: f64,
    /// A block whose variance exceeds this multiple of the window's pooled
    /// variance is not still. Default 4.
    pub var_ratio: f64,
    /// A block mean more than this many standard errors from the window's
    /// mean is a jump (motion or a bump). Default 6.
    pub jump_sigma: f64,
    /// Allowance for slow bias change inside the window, added to the jump
    /// test, deg/s. Default 0.05.
    pub jump_abs_dps: f64,
    /// On timeout, the longest still stretch is used as the bias if at least
    /// this long, seconds; shorter ones yield to the bias table. Default 1.0.
    pub min_fallback_s: f64,
    /// Noise assumed per axis when no still stretch was seen, deg/s. Default 0.2.
    pub default_noise_dps: f64,
    /// A sample further from the still reference than this many noise
    /// standard deviations (plus three of the reference's own) is motion:
    /// the provisional heading starts at that sample. Default 8.
    pub sample_sigma: f64,
    /// Standard deviation of the persisted table's bias as this power-up's
    /// zero-rate offset, deg/s: the turn-on repeatability (the paper: means
    /// change "over 15 %" between runs, of order 0.1 deg/s); 0.03 deg/s per
    /// degC outside the table's bins is added. Default 0.15.
    pub table_bias_std_dps: f64,
    /// A change of the heading estimate that is not rotation (a better
    /// bias, the final bias replacing the provisional one) is spread over
    /// this long instead of jumping, seconds. Default 5.
    pub blend_s: f64,
}

impl Default for StartupConfig {
    fn default() -> Self {
        StartupConfig {
            block_s: 0.5,
            max_noise_dps: 1.0,
            max_bias_dps: 25.0,
            var_ratio: 4.0,
            jump_sigma: 6.0,
            jump_abs_dps: 0.05,
            min_fallback_s: 1.0,
            default_noise_dps: 0.2,
            sample_sigma: 8.0,
            table_bias_std_dps: 0.15,
            blend_s: 5.0,
        }
    }
}

/// Where the start-up bias came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BiasSource {
    /// A full still window of `startup_s`.
    StillWindow,
    /// Timeout: the longest still stretch, shorter than `startup_s`.
    ShortStill,
    /// Timeout: the persisted bias table at the current temperature.
    Table,
    /// Timeout with nothing to go on: zero bias.
    Zero,
}

impl BiasSource {
    pub fn is_fallback(self) -> bool {
        self != BiasSource::StillWindow
    }

    pub fn as_str(self) -> &'static str {
        match self {
            BiasSource::StillWindow => "still window",
            BiasSource::ShortStill => "short still stretch (timeout)",
            BiasSource::Table => "persisted bias table (timeout)",
            BiasSource::Zero => "no still data, zero bias (timeout)",
        }
    }
}

/// The outcome of start-up calibration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StartupResult {
    /// Zero-rate offset per axis, deg/s.
    pub bias: [f64; 3],
    /// Per-sample noise (standard deviation) per axis, deg/s.
    pub noise: [f64; 3],
    /// Standard error of `bias[2]`, deg/s (with the samples' correlation),
    /// from which the running phase's Kalman filter starts its bias. For
    /// the [`BiasSource::Table`] and [`BiasSource::Zero`] fallbacks it is
    /// still that of the (short or empty) still stretch, not their own
    /// spread (the table's, the datasheet's level / sqrt(3)): handing the
    /// filter the Zero fallback's 5.8 deg/s improved the final error of
    /// simulated moving starts but made their largest and RMS error worse
    /// (issue 16 boot note). The provisional heading's std uses their own.
    pub bias_std_z: f64,
    /// How much more a mean of z samples varies than independent samples of
    /// the same spread would: (1 + rho) / (1 - rho) from the lag-1
    /// autocorrelation rho of the still z samples (the chip's low-pass
    /// correlates neighbours: about 1.5 at 95 Hz / 25 Hz, 2.6 at 12.5 Hz),
    /// at least 1.
    pub lf_factor_z: f64,
    /// Rotation about z during the blocks that were not still, bias removed, deg.
    pub heading_deg: f64,
    /// Length of the still stretch used, seconds.
    pub still_s: f64,
    pub source: BiasSource,
    /// How often the window was restarted.
    pub restarts: u32,
    /// The absolute temperature (`-temp_raw`) averaged over the still stretch.
    pub temp_abs_c: f64,
    /// Of the rotation in `heading_deg`, what z samples clipped at full
    /// scale read, |deg/s| x s: the true rotation there was larger by an
    /// unknown amount, which the running phase's std counts as it counts its
    /// own clipped samples (`[pipeline.uncertainty] saturation_excess_share`).
    pub saturated_deg: f64,
}

#[derive(Clone, Copy, Debug, Default)]
struct Acc {
    n: f64,
    dur: f64,
    sum: [f64; 3],
    sum2: [f64; 3],
    temp: f64,
    /// Sum of products of neighbouring z samples (the only axis whose
    /// correlation the pipeline uses), and their count.
    lag_sum_z: f64,
    pairs: f64,
    prev_z: Option<f64>,
    /// Sum of dt^2 (the provisional std).
    dt2: f64,
}

impl Acc {
    fn add(&mut self, w: &[f64; 3], dt: f64, temp: f64) {
        self.n += 1.0;
        self.dur += dt;
        self.temp += temp;
        self.dt2 += dt * dt;
        for i in 0..3 {
            self.sum[i] += w[i];
            self.sum2[i] += w[i] * w[i];
        }
        if let Some(p) = self.prev_z {
            self.lag_sum_z += w[2] * p;
            self.pairs += 1.0;
        }
        self.prev_z = Some(w[2]);
    }
    /// Lag-1 autocovariance of z about the block mean.
    fn cov1_z(&self) -> f64 {
        if self.pairs < 1.0 {
            return 0.0;
        }
        let m = self.mean(2);
        self.lag_sum_z / self.pairs - m * m
    }
    fn mean(&self, i: usize) -> f64 {
        self.sum[i] / self.n.max(1.0)
    }
    fn var(&self, i: usize) -> f64 {
        let m = self.mean(i);
        (self.sum2[i] / self.n.max(1.0) - m * m).max(0.0)
    }
}

/// A still window in progress: sums of its blocks.
#[derive(Clone, Copy, Debug, Default)]
struct WindowAcc {
    all: Acc,
    blocks: f64,
    var_sum: [f64; 3],
    cov1_sum_z: f64,
}

impl WindowAcc {
    fn add_block(&mut self, b: &Acc) {
        for i in 0..3 {
            self.all.sum[i] += b.sum[i];
            self.all.sum2[i] += b.sum2[i];
            self.var_sum[i] += b.var(i);
        }
        self.cov1_sum_z += b.cov1_z();
        self.all.n += b.n;
        self.all.dur += b.dur;
        self.all.temp += b.temp;
        self.blocks += 1.0;
    }
    fn pooled_var(&self, i: usize) -> f64 {
        self.var_sum[i] / self.blocks.max(1.0)
    }
    /// (1 + rho) / (1 - rho) of z, rho the pooled lag-1 autocorrelation,
    /// clamped to [1, 16] (rho in [0, 0.88]).
    fn lf_factor_z(&self) -> f64 {
        let v = self.var_sum[2];
        if self.blocks < 1.0 || v <= 0.0 {
            return 1.0;
        }
        let rho = (self.cov1_sum_z / v).clamp(0.0, 15.0 / 17.0);
        (1.0 + rho) / (1.0 - rho)
    }
}

/// Pauses shorter than a block (the paper's test stops 0.35 s between
/// turns; a robot that boots while moving may stop for no longer): a window
/// of the last [`PAUSE_WINDOW_S`] slides over the samples, and while it is
/// still (each axis's spread within `var_ratio` times its noise, neither a
/// trend nor a bend, a plausible offset: `AxisWindow::is_still`)
/// its samples form a stretch; the longest stretch seen is a still
/// reference for the provisional heading and, with no still block and no
/// table, the timeout's fallback. The first half of the window that opened
/// a stretch is left out (the end of the motion before it: a decelerating
/// turn's tail).
#[derive(Clone, Debug, Default)]
struct Pauses {
    /// The window's samples, oldest first.
    buf: std::collections::VecDeque<([f64; 3], f64, f64)>,
    buf_dur: f64,
    stretch: Option<Acc>,
    best: Option<Acc>,
    /// The same with the silent axes rocking (the motors run: a pause with
    /// the fan on): z alone is judged, and such a stretch measures the
    /// still bias plus the bias in motion. The last two finished ones.
    rocking: Option<Acc>,
    rocking_done: [Option<Acc>; 2],
}

/// The sliding window of start-up's pause detection (`Pauses`), seconds.
pub const PAUSE_WINDOW_S: f64 = 0.2;
/// A pause's window may trend or bend by this many standard errors of the
/// noise (plus `jump_abs_dps`).
pub const PAUSE_SIGMA: f64 = 3.0;
/// A rocking stretch (a pause with the motors on) counts from this many
/// samples.
const ROCKING_MIN_SAMPLES: f64 = 10.0;

/// One axis of the pause window (see `Pauses::axis`).
#[derive(Clone, Copy, Debug)]
struct AxisWindow {
    mean: f64,
    var: f64,
    /// Mean of the newer half less that of the older, deg/s; its standard
    /// error per unit of the noise's standard deviation.
    trend: f64,
    trend_k: f64,
    /// Mean of the outer thirds less that of the middle one, deg/s; the
    /// same.
    bend: f64,
    bend_k: f64,
}

impl AxisWindow {
    /// Still: the spread within `var_ratio` times the noise's (`noise`, a
    /// standard deviation), a mean within `plausible`, and neither a trend
    /// nor a bend beyond [`PAUSE_SIGMA`] standard errors of the noise plus
    /// `jump_abs_dps`: the bottom of a slow turn's rate is round, a stop's
    /// is flat.
    fn is_still(&self, noise: f64, plausible: f64, cfg: &StartupConfig) -> bool {
        let nz = noise.max(1e-6);
        self.var <= cfg.var_ratio * nz * nz
            && self.mean.abs() <= plausible
            && self.trend.abs() <= PAUSE_SIGMA * (nz * self.trend_k) + cfg.jump_abs_dps
            && self.bend.abs() <= PAUSE_SIGMA * (nz * self.bend_k) + cfg.jump_abs_dps
    }
}

impl Pauses {
    /// One sample `w` (deg/s) of `dt` s at temperature `temp`; `noise`:
    /// the per-sample noise the window is judged against.
    fn push(
        &mut self,
        w: &[f64; 3],
        dt: f64,
        temp: f64,
        noise: &[f64; 3],
        cfg: &StartupConfig,
        zero_level: f64,
    ) {
        if !w.iter().all(|v| v.is_finite()) || !dt.is_finite() {
            self.end_stretch();
            self.buf.clear();
            self.buf_dur = 0.0;
            return;
        }
        self.buf.push_back((*w, dt, temp));
        self.buf_dur += dt;
        while self.buf.len() > 2
            && self.buf_dur - self.buf.front().map_or(0.0, |s| s.1) >= PAUSE_WINDOW_S
        {
            let (_, d, _) = self.buf.pop_front().expect("not empty");
            self.buf_dur -= d;
        }
        if self.buf_dur < PAUSE_WINDOW_S - 0.5 * dt || self.buf.len() < 6 {
            return;
        }
        let axes: [AxisWindow; 3] = std::array::from_fn(|i| self.axis(i));
        let still: [bool; 3] = std::array::from_fn(|i| {
            let plausible = if i == 2 { zero_level } else { cfg.max_bias_dps };
            axes[i].is_still(noise[i], plausible, cfg)
        });
        // The silent axes rock beyond their noise's allowance: the motors run.
        let rocks = (0..2).any(|i| axes[i].var > cfg.var_ratio * noise[i].max(1e-6).powi(2));
        if still.iter().all(|s| *s) {
            self.end_rocking();
            Self::extend(&mut self.stretch, &self.buf, w, dt, temp);
        } else if still[2] && !(still[0] && still[1]) && rocks {
            self.end_stretch();
            Self::extend(&mut self.rocking, &self.buf, w, dt, temp);
        } else {
            self.end_stretch();
            self.end_rocking();
        }
    }

    /// Adds the sample to the open stretch, or opens one with the newer
    /// half of the window.
    fn extend(
        stretch: &mut Option<Acc>,
        buf: &std::collections::VecDeque<([f64; 3], f64, f64)>,
        w: &[f64; 3],
        dt: f64,
        temp: f64,
    ) {
        match stretch {
            Some(acc) => acc.add(w, dt, temp),
            None => {
                let mut acc = Acc::default();
                let half = buf.len() / 2;
                for (s, d, t) in buf.iter().skip(half) {
                    acc.add(s, *d, *t);
                }
                *stretch = Some(acc);
            }
        }
    }

    fn end_rocking(&mut self) {
        if let Some(s) = self.rocking.take()
            && s.n >= ROCKING_MIN_SAMPLES
        {
            self.rocking_done = [Some(s), self.rocking_done[0]];
        }
    }

    /// The last two rocking stretches merged, when they agree: their z means
    /// within [`PAUSE_SIGMA`] standard errors of their difference plus
    /// `jump_abs_dps` (a slow turn with the motors on is as quiet, but two
    /// of them seldom turn at the same rate).
    fn rocking_agreed(&self, cfg: &StartupConfig) -> Option<WindowAcc> {
        let [Some(a), Some(b)] = self.rocking_done else {
            return None;
        };
        let se2 = |x: &Acc| {
            let mut w = WindowAcc::default();
            w.add_block(x);
            x.var(2) * w.lf_factor_z() / x.n.max(1.0)
        };
        let d = (a.mean(2) - b.mean(2)).abs();
        if d > PAUSE_SIGMA * (se2(&a) + se2(&b)).sqrt() + cfg.jump_abs_dps {
            return None;
        }
        let mut win = WindowAcc::default();
        win.add_block(&a);
        win.add_block(&b);
        Some(win)
    }

    /// Axis `i` of the window in one pass: its mean, spread, the trend
    /// between its halves and the bend of its outer thirds against the
    /// middle one.
    fn axis(&self, i: usize) -> AxisWindow {
        let n = self.buf.len();
        let (half, third) = (n / 2, n / 3);
        let cut = [third, n - third];
        let (mut h, mut t, mut q) = ([0.0; 2], [0.0; 3], 0.0);
        for (k, (w, _, _)) in self.buf.iter().enumerate() {
            h[usize::from(k >= half)] += w[i];
            t[usize::from(k >= cut[0]) + usize::from(k >= cut[1])] += w[i];
            q += w[i] * w[i];
        }
        let nf = n as f64;
        let mean = (h[0] + h[1]) / nf;
        let (nh, nt) = (
            [half as f64, (n - half) as f64],
            [third as f64, (n - 2 * third) as f64],
        );
        AxisWindow {
            mean,
            var: (q / nf - mean * mean).max(0.0),
            trend: h[1] / nh[1] - h[0] / nh[0],
            trend_k: (1.0 / nh[0] + 1.0 / nh[1]).sqrt(),
            bend: 0.5 * (t[0] + t[2]) / nt[0] - t[1] / nt[1],
            bend_k: (0.5 / nt[0] + 1.0 / nt[1]).sqrt(),
        }
    }

    fn end_stretch(&mut self) {
        if let Some(s) = self.stretch.take()
            && self.best.is_none_or(|b| s.dur > b.dur)
        {
            self.best = Some(s);
        }
    }

    /// The longest stretch so far (the open one included), as a window.
    fn best(&self) -> Option<WindowAcc> {
        let s = match (self.stretch, self.best) {
            (Some(s), Some(b)) => Some(if s.dur > b.dur { s } else { b }),
            (s, b) => s.or(b),
        }?;
        let mut win = WindowAcc::default();
        win.add_block(&s);
        Some(win)
    }
}

/// What the calibrator says about a sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum StartupStep {
    /// Still collecting; `restarted` is true on the sample that restarted the
    /// window; `provisional` is the heading published meanwhile, `None`
    /// while the robot has stood still since the start (heading 0).
    Collecting {
        restarted: bool,
        provisional: Option<Provisional>,
    },
    Done(StartupResult),
}

/// The heading while start-up calibration runs and the robot moves.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Provisional {
    /// Heading since the start, deg (blend included: it does not jump).
    pub heading_deg: f64,
    /// Its standard deviation, deg.
    pub std_deg: f64,
    /// The z bias in use, deg/s.
    pub bias_z_dps: f64,
    /// This sample's rate less that bias, deg/s.
    pub rate_dps: f64,
}

/// Where a provisional bias comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ReferenceSource {
    /// A still stretch seen in this start-up (the current window or the longest one).
    Still,
    /// A pause shorter than a block (see `Pauses`).
    Pause,
    /// Two agreeing pauses with the motors on (the silent axes rocking):
    /// their z mean is the still bias plus the bias in motion.
    PauseInMotion,
    /// The persisted bias table at the current temperature.
    Table,
    /// Nothing: zero, with the datasheet's zero-rate level as its uncertainty.
    Zero,
}

/// The best still reference available during start-up: a bias per axis, its
/// standard deviation, and the per-sample noise around it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Reference {
    pub bias: [f64; 3],
    pub bias_std: [f64; 3],
    pub noise: [f64; 3],
    pub source: ReferenceSource,
}

/// The persisted table's bias at the current temperature and its standard
/// deviation (see [`StartupConfig::table_bias_std_dps`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TableBias {
    pub bias: [f64; 3],
    pub std_dps: f64,
}

/// The bias in motion relative to the still bias, as an earlier run of the
/// unit learnt it online (the motion-bias stage's estimate, persisted in the
/// state file) or as the stage's prior says units are: start-up removes it
/// from the rotation while the robot moves and counts its uncertainty.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MotionBiasPrior {
    /// Bias in motion minus the still bias, deg/s (0 when nothing is known).
    pub offset_dps: f64,
    /// Its standard deviation, deg/s.
    pub std_dps: f64,
}

/// The largest zero-rate level the datasheet allows at a sensitivity, deg/s
/// (L3GD20: +-10 at 250 dps full scale, +-15 at 500, +-75 at 2000; see
/// DESIGN.md section 2). With no still data and no table the provisional
/// bias is 0 with this / sqrt(3) as its standard deviation (a uniform
/// spread over the allowed range: three of them cover every bias the
/// datasheet allows).
pub fn datasheet_zero_rate_level_dps(sensitivity_dps: f64) -> f64 {
    if sensitivity_dps <= 8.75e-3 * 1.01 {
        10.0
    } else if sensitivity_dps <= 17.5e-3 * 1.01 {
        15.0
    } else {
        75.0
    }
}

/// Relative uncertainty of the heading's scale during start-up (no
/// calibration known to be in force yet; the datasheet's sensitivity
/// changes by about 2 % over temperature).
pub const PROVISIONAL_SCALE_STD: f64 = 0.02;

/// Spreads a correction of the published heading over time instead of
/// letting it jump: `offset` is published heading minus the estimate; it
/// shrinks to 0 linearly over `blend_s` from the last correction.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Blend {
    offset: f64,
    rate: f64,
    blend_s: f64,
}

impl Blend {
    /// Smaller changes of the estimate are rounding of its sums, deg.
    pub const MIN_JUMP_DEG: f64 = 1e-9;

    pub fn new(blend_s: f64) -> Self {
        Blend {
            offset: 0.0,
            rate: 0.0,
            blend_s: blend_s.max(0.0),
        }
    }

    /// The estimate stepped by `jump` more than the sample's rotation: the
    /// published heading keeps its value, the offset takes the difference.
    /// Steps below [`Blend::MIN_JUMP_DEG`] are rounding, let through.
    pub fn absorb(&mut self, jump: f64) {
        if jump.abs() < Self::MIN_JUMP_DEG || !jump.is_finite() {
            return;
        }
        self.offset -= jump;
        self.rate = if self.blend_s > 0.0 {
            self.offset.abs() / self.blend_s
        } else {
            f64::INFINITY
        };
    }

    /// Advances by `dt`; returns the offset to add to the estimate.
    pub fn step(&mut self, dt: f64) -> f64 {
        let d = (self.rate * dt.max(0.0)).min(self.offset.abs());
        self.offset -= d.copysign(self.offset);
        if self.offset.abs() < 1e-12 {
            self.offset = 0.0;
        }
        self.offset
    }

    pub fn offset(&self) -> f64 {
        self.offset
    }

    /// The offset still to be spread is nonzero.
    pub fn is_active(&self) -> bool {
        self.offset != 0.0
    }
}

/// What start-up hands to the running phase beyond [`StartupResult`]: the
/// correction still being spread, and the uncertainty of the rotation kept
/// from start-up that the running filter does not know about: the final
/// bias's (and the bias in motion's) error over the time in motion, the
/// noise, and the scale's on the rotation kept (the running phase's scale
/// term counts only the angle turned after the hand-over).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Carry {
    pub blend: Blend,
    /// Standard deviation of the rotation kept from start-up, deg.
    pub startup_std_deg: f64,
    /// The correction left exceeds the std without it: still provisional.
    provisional: bool,
}

impl Carry {
    /// Nothing carried (a still start).
    pub fn is_empty(&self) -> bool {
        !self.blend.is_active() && self.startup_std_deg == 0.0
    }

    /// The running filter's heading std combined with the start-up
    /// rotation's, plus a third of the correction still being spread (three
    /// std cover it whole). Also decides [`Carry::is_provisional`].
    pub fn combine_std(&mut self, filter_std_deg: f64) -> f64 {
        let std = filter_std_deg.hypot(self.startup_std_deg);
        let o = self.blend.offset().abs();
        self.provisional = o > std;
        std + o / 3.0
    }

    /// The heading still differs from the final estimate by more than its
    /// std (as of the last [`Carry::combine_std`]): DEGRADED, reason
    /// PROVISIONAL_START, until the spread correction is within the std.
    pub fn is_provisional(&self) -> bool {
        self.provisional
    }
}

/// The start-up calibrator.
#[derive(Clone, Debug)]
pub struct Startup {
    cfg: StartupConfig,
    startup_s: f64,
    timeout_s: f64,
    elapsed: f64,
    block: Acc,
    window: WindowAcc,
    best: WindowAcc,
    moving_wdt: f64,
    moving_dt: f64,
    /// Sum of dt^2 of the motion sums (the provisional std's noise term).
    moving_dt2: f64,
    block_wdt: f64,
    /// |w_z| dt of the clipped samples in the motion sums, and in the block.
    moving_sat: f64,
    block_sat: f64,
    /// The running phase's `saturation_excess_share`: the provisional std
    /// counts the clipped samples as it does.
    saturation_share: f64,
    restarts: u32,
    /// Zero-rate level allowed by the datasheet, deg/s.
    zero_level_dps: f64,
    /// How far the bias in motion may be from the still bias, deg/s (the
    /// motion-bias stage's prior; the provisional heading cannot learn it).
    motion_bias_std_dps: f64,
    /// The bias in motion less the still bias, deg/s (an earlier run's
    /// estimate; 0 without one): removed from the rotation in motion.
    motion_bias_dps: f64,
    /// Sum of dt^2 over every sample (the std of the heading held at 0
    /// while the robot stands still at start).
    elapsed_dt2: f64,
    /// The current block holds a sample that was motion by the provisional test.
    block_moving: bool,
    /// ... by a test against a measured still window (or absolute): such a
    /// block cannot be still.
    block_motion_vs_window: bool,
    /// The provisional estimate at the previous sample, deg.
    target: f64,
    blend: Blend,
    /// Standard deviation of the provisional estimate (blend aside), deg:
    /// what [`Carry`] hands on.
    estimate_std: f64,
    last: Option<Provisional>,
    /// Pauses shorter than a block.
    pauses: Pauses,
}

impl Startup {
    pub fn new(cfg: StartupConfig, startup_s: f64, timeout_s: f64) -> Self {
        let blend = Blend::new(cfg.blend_s);
        Startup {
            cfg,
            startup_s: startup_s.max(0.0),
            timeout_s: timeout_s.max(startup_s),
            elapsed: 0.0,
            block: Acc::default(),
            window: WindowAcc::default(),
            best: WindowAcc::default(),
            moving_wdt: 0.0,
            moving_dt: 0.0,
            moving_dt2: 0.0,
            block_wdt: 0.0,
            moving_sat: 0.0,
            block_sat: 0.0,
            saturation_share: 0.0,
            restarts: 0,
            zero_level_dps: datasheet_zero_rate_level_dps(8.75e-3),
            motion_bias_std_dps: 0.0,
            motion_bias_dps: 0.0,
            elapsed_dt2: 0.0,
            block_moving: false,
            block_motion_vs_window: false,
            target: 0.0,
            blend,
            estimate_std: 0.0,
            last: None,
            pauses: Pauses::default(),
        }
    }

    /// The running phase's `saturation_excess_share` (default 0: clipped
    /// samples add nothing to the provisional std).
    pub fn with_saturation_share(mut self, share: f64) -> Self {
        self.saturation_share = share;
        self
    }

    /// The next sample's z reading is clipped at full scale (before
    /// [`Self::step`] of that sample): its |reading| x dt is what the motion
    /// sums may lack beyond it.
    pub fn clipped(&mut self, w_z: f64, dt: f64) {
        if w_z.is_finite() && dt.is_finite() {
            self.block_sat += w_z.abs() * dt.max(0.0);
        }
    }

    /// The zero-rate level the device allows (see
    /// [`datasheet_zero_rate_level_dps`]); default that of 250 dps full scale.
    pub fn with_zero_rate_level(mut self, dps: f64) -> Self {
        self.zero_level_dps = dps.abs();
        self
    }

    /// The uncertainty of the bias in motion against the still bias, deg/s
    /// (a robot's: up to about 1; see the motion-bias stage's priors): it
    /// widens the provisional std by this times the time in motion.
    pub fn with_motion_bias_std(mut self, dps: f64) -> Self {
        self.motion_bias_std_dps = if dps.is_finite() { dps.abs() } else { 0.0 };
        self
    }

    /// The bias in motion (relative to the still bias) and its
    /// uncertainty: an earlier run's estimate from the state file, or the
    /// motion-bias stage's prior (offset 0). The offset is removed from the
    /// rotation in motion; the std widens the provisional std by it times
    /// the time in motion. Not finite: 0 and no widening.
    pub fn with_motion_bias(mut self, prior: MotionBiasPrior) -> Self {
        self.motion_bias_dps = if prior.offset_dps.is_finite() {
            prior.offset_dps
        } else {
            0.0
        };
        self.with_motion_bias_std(prior.std_dps)
    }

    pub fn restarts(&self) -> u32 {
        self.restarts
    }

    /// The std of the heading held at exactly 0 while the robot has stood
    /// still since the start, deg: the rotation the noise could hide (the
    /// z noise integrated over the samples so far, as the running phase
    /// would integrate it), at least [`MIN_STD_DEG`]: 0 would promise a
    /// perfect heading.
    pub fn still_std_deg(&self) -> f64 {
        let noise = self.reference(None).noise[2];
        (noise * self.elapsed_dt2.sqrt()).max(MIN_STD_DEG)
    }

    /// Seconds of still data in the current window.
    pub fn still_s(&self) -> f64 {
        self.window.all.dur
    }

    /// The last provisional heading (`None` while the robot has stood still).
    pub fn provisional(&self) -> Option<Provisional> {
        self.last
    }

    /// What the running phase carries on (see [`Carry`]); call after `Done`.
    pub fn carry(&self) -> Carry {
        Carry {
            blend: self.blend,
            startup_std_deg: self.estimate_std,
            provisional: self.blend.is_active(),
        }
    }

    /// The most certain still reference available now.
    pub fn reference(&self, table: Option<TableBias>) -> Reference {
        let win = if self.window.all.dur >= self.best.all.dur {
            &self.window
        } else {
            &self.best
        };
        let mut best = Reference {
            bias: [0.0; 3],
            bias_std: [self.zero_level_dps / 3f64.sqrt(); 3],
            noise: [self.cfg.default_noise_dps; 3],
            source: ReferenceSource::Zero,
        };
        if let Some(t) = table {
            best = Reference {
                bias: t.bias,
                bias_std: [t.std_dps; 3],
                noise: [self.cfg.default_noise_dps; 3],
                source: ReferenceSource::Table,
            };
        }
        if win.blocks > 0.0 {
            let still = Self::still_reference(win, ReferenceSource::Still);
            if still.bias_std[2] <= best.bias_std[2] {
                best = still;
            }
        }
        if let Some(p) = self.pauses.best() {
            let still = Self::still_reference(&p, ReferenceSource::Pause);
            if still.bias_std[2] < best.bias_std[2] {
                best = still;
            }
        }
        if let Some(p) = self.pauses.rocking_agreed(&self.cfg) {
            let mut moving = Self::still_reference(&p, ReferenceSource::PauseInMotion);
            // The silent axes' spread there is their rocking, not their
            // noise: it must not become the stillness allowance.
            moving.noise[0] = self.cfg.default_noise_dps;
            moving.noise[1] = self.cfg.default_noise_dps;
            if moving.bias_std[2] < best.bias_std[2] {
                best = moving;
            }
        }
        best
    }

    /// A still stretch as a reference: its means, their standard errors
    /// (with the samples' correlation) and its spread.
    fn still_reference(win: &WindowAcc, source: ReferenceSource) -> Reference {
        let n = win.all.n.max(1.0);
        let lf = win.lf_factor_z();
        let noise: [f64; 3] = std::array::from_fn(|i| win.pooled_var(i).sqrt());
        Reference {
            bias: std::array::from_fn(|i| win.all.mean(i)),
            bias_std: std::array::from_fn(|i| noise[i] * (lf / n).sqrt()),
            noise,
            source,
        }
    }

    /// One sample: rates in deg/s, its dt, its absolute temperature, and the
    /// persisted table's bias at this temperature (the provisional bias when
    /// it is the most certain, and the fallback on timeout).
    pub fn step(
        &mut self,
        w: &[f64; 3],
        dt: f64,
        temp_abs_c: f64,
        table: Option<TableBias>,
    ) -> StartupStep {
        // The provisional test of this sample, against the reference before it.
        let reference = self.reference(table);
        let (moving, vs_window) = self.sample_is_motion(w, &reference);
        self.block_moving |= moving;
        self.block_motion_vs_window |= vs_window;
        self.elapsed += dt;
        self.elapsed_dt2 += dt * dt;
        self.block.add(w, dt, temp_abs_c);
        self.block_wdt += w[2] * dt;
        // Pauses matter once the robot has moved (a still start fills
        // blocks); before that they would cost their window's sums for
        // nothing on every sample of the start-up window.
        if self.block_moving || self.moving_dt > 0.0 {
            self.pauses.push(
                w,
                dt,
                temp_abs_c,
                &reference.noise,
                &self.cfg,
                self.zero_level_dps,
            );
        }
        let mut restarted = false;
        // Whether this sample ends in the sums the provisional heading
        // counts, when its block was judged on it.
        let mut own = None;
        // Lengths are met to the nearest sample (half a sample early).
        let tol = 0.5 * dt;
        if self.block.dur >= self.cfg.block_s.min(self.startup_s.max(1e-9)) - tol {
            let block = std::mem::take(&mut self.block);
            let wdt = std::mem::take(&mut self.block_wdt);
            let sat = std::mem::take(&mut self.block_sat);
            let block_motion = std::mem::take(&mut self.block_motion_vs_window);
            self.block_moving = false;
            if !block_motion && self.block_is_still(&block) {
                own = Some(false);
                self.window.add_block(&block);
                if self.window.all.dur >= self.startup_s - tol {
                    let win = self.window;
                    return self.done(self.result(&win, BiasSource::StillWindow), w, dt, false);
                }
            } else {
                // Motion in the window's last block (the robot set off as the
                // window closed): the still part is complete enough.
                if self.window.blocks > 0.0
                    && self.window.all.dur >= self.startup_s - self.cfg.block_s - 1e-9
                {
                    self.add_moving(wdt, sat, &block);
                    let win = self.window;
                    return self.done(self.result(&win, BiasSource::StillWindow), w, dt, true);
                }
                if self.window.all.dur > self.best.all.dur {
                    self.best = self.window;
                }
                if self.window.blocks > 0.0 {
                    restarted = true;
                    self.restarts += 1;
                }
                self.window = WindowAcc::default();
                self.add_moving(wdt, sat, &block);
                own = Some(true);
            }
        }
        if self.elapsed >= self.timeout_s {
            // The unjudged partial block counts as motion.
            let wdt = std::mem::take(&mut self.block_wdt);
            let sat = std::mem::take(&mut self.block_sat);
            let block = std::mem::take(&mut self.block);
            self.add_moving(wdt, sat, &block);
            if self.window.all.dur > self.best.all.dur {
                self.best = self.window;
            }
            let best = self.best;
            // The Table and Zero fallbacks hand the running phase's filter
            // a still stretch's standard error (default_noise_dps without
            // one), not their own spread: their own (the table's at this
            // temperature, the datasheet's level / sqrt(3)) made the
            // largest error of moving starts worse (see the field's doc).
            let res = if best.blocks > 0.0 && best.all.dur >= self.cfg.min_fallback_s {
                self.result(&best, BiasSource::ShortStill)
            } else if let Some(t) = table {
                let mut r = self.result(&best, BiasSource::Table);
                r.bias = t.bias;
                r.heading_deg = self.moving_heading(t.bias[2]);
                r
            } else if let Some(p) = self.pauses.best()
                && p.all.dur > best.all.dur
            {
                self.result(&p, BiasSource::ShortStill)
            } else if best.blocks == 0.0
                && let Some(p) = self.pauses.rocking_agreed(&self.cfg)
            {
                // The still bias is the pauses' z mean less the bias in
                // motion start-up assumes; the silent axes' spread there is
                // their rocking, not their noise.
                let mut r = self.result(&p, BiasSource::ShortStill);
                r.bias[2] -= self.motion_bias_dps;
                r.noise[0] = self.cfg.default_noise_dps;
                r.noise[1] = self.cfg.default_noise_dps;
                r.heading_deg = self.moving_heading(r.bias[2]);
                r
            } else if best.blocks > 0.0 {
                self.result(&best, BiasSource::ShortStill)
            } else {
                let mut r = self.result(&best, BiasSource::Zero);
                r.bias = [0.0; 3];
                r.heading_deg = self.moving_heading(0.0);
                r
            };
            return self.done(res, w, dt, true);
        }
        let reference = self.reference(table);
        let own = own.unwrap_or(self.block_moving || (self.moving_dt > 0.0 && self.block.n > 0.0));
        let provisional = self.update_provisional(&reference, w, dt, own);
        StartupStep::Collecting {
            restarted,
            provisional,
        }
    }

    /// Whether a sample is motion by the provisional test, and whether by a
    /// test that makes its block not still (against a measured still window,
    /// or beyond any zero-rate offset).
    fn sample_is_motion(&self, w: &[f64; 3], r: &Reference) -> (bool, bool) {
        if w.iter().any(|v| v.abs() > self.cfg.max_bias_dps) {
            return (true, true);
        }
        let off = (0..3).any(|i| {
            (w[i] - r.bias[i]).abs() > self.cfg.sample_sigma * r.noise[i] + 3.0 * r.bias_std[i]
        });
        let measured = r.source == ReferenceSource::Still && self.window.blocks > 0.0;
        (off, off && measured)
    }

    fn add_moving(&mut self, wdt: f64, sat: f64, block: &Acc) {
        self.moving_wdt += wdt;
        self.moving_sat += sat;
        self.moving_dt += block.dur;
        self.moving_dt2 += block.dt2;
    }

    /// Ends start-up: the last provisional step uses the final bias, so the
    /// running phase starts from exactly `res.heading_deg` with the blend
    /// carrying what the published heading differs by.
    fn done(&mut self, res: StartupResult, w: &[f64; 3], dt: f64, moving: bool) -> StartupStep {
        if self.last.is_some() || self.moving_dt > 0.0 {
            let bias_std = match res.source {
                BiasSource::Zero => self.zero_level_dps / 3f64.sqrt(),
                BiasSource::Table => self.cfg.table_bias_std_dps,
                BiasSource::StillWindow | BiasSource::ShortStill => res.bias_std_z,
            };
            let reference = Reference {
                bias: res.bias,
                bias_std: [bias_std; 3],
                noise: res.noise,
                source: ReferenceSource::Still,
            };
            self.update_provisional(&reference, w, dt, moving);
        }
        StartupStep::Done(res)
    }

    /// The provisional heading after this sample: the rotation in the motion
    /// sums (and, once motion has been seen, the current block) less the
    /// reference bias; changes that are not this sample's rotation go to the
    /// blend.
    /// `own`: this sample is rotation (in the sums the estimate counts).
    fn update_provisional(
        &mut self,
        r: &Reference,
        w: &[f64; 3],
        dt: f64,
        own: bool,
    ) -> Option<Provisional> {
        let with_block = self.block_moving || (self.moving_dt > 0.0 && self.block.n > 0.0);
        let (wdt, t, dt2, sat) = if with_block {
            (
                self.moving_wdt + self.block_wdt,
                self.moving_dt + self.block.dur,
                self.moving_dt2 + self.block.dt2,
                self.moving_sat + self.block_sat,
            )
        } else {
            (
                self.moving_wdt,
                self.moving_dt,
                self.moving_dt2,
                self.moving_sat,
            )
        };
        if !with_block && t == 0.0 && self.last.is_none() {
            // Still since the start: heading exactly 0.
            return None;
        }
        // The bias in motion: the still one and the motion offset.
        let b = if r.source == ReferenceSource::PauseInMotion {
            r.bias[2]
        } else {
            r.bias[2] + self.motion_bias_dps
        };
        let target = wdt - b * t;
        let rate = w[2] - b;
        let own = if own { rate * dt } else { 0.0 };
        self.blend.absorb(target - self.target - own);
        self.target = target;
        let offset = self.blend.step(dt);
        // A scale error is a factor on the whole rotation: it acts on the
        // net heading, not on the turns back and forth.
        let bias_std = r.bias_std[2].hypot(self.motion_bias_std_dps);
        let clipped = super::uncertainty::clipped_excess_std_deg(self.saturation_share, sat);
        let var = (bias_std * t).powi(2) + r.noise[2].powi(2) * dt2 + clipped * clipped;
        self.estimate_std = (var + (PROVISIONAL_SCALE_STD * target).powi(2)).sqrt();
        let p = Provisional {
            heading_deg: target + offset,
            // At least the running phase's floor (the first sample, with
            // no dt yet, would state 0).
            std_deg: (self.estimate_std + offset.abs() / 3.0).max(MIN_STD_DEG),
            bias_z_dps: b,
            rate_dps: if own != 0.0 { rate } else { 0.0 },
        };
        self.last = Some(p);
        Some(p)
    }

    fn block_is_still(&self, b: &Acc) -> bool {
        let max_var = self.cfg.max_noise_dps * self.cfg.max_noise_dps;
        if (0..3).any(|i| b.var(i) > max_var || b.mean(i).abs() > self.cfg.max_bias_dps) {
            return false;
        }
        if self.window.blocks == 0.0 {
            return true;
        }
        (0..3).all(|i| {
            let pooled = self.window.pooled_var(i).max(1e-12);
            let var_ok = b.var(i) <= self.cfg.var_ratio * pooled + 1e-9;
            let se = (pooled / b.n.max(1.0) + pooled / self.window.all.n.max(1.0)).sqrt();
            let jump = (b.mean(i) - self.window.all.mean(i)).abs();
            var_ok && jump <= self.cfg.jump_sigma * se + self.cfg.jump_abs_dps
        })
    }

    /// The rotation in the motion sums less the still bias `bias_z` and
    /// the bias in motion ([`Startup::with_motion_bias`]).
    fn moving_heading(&self, bias_z: f64) -> f64 {
        self.moving_wdt - (bias_z + self.motion_bias_dps) * self.moving_dt
    }

    fn result(&self, win: &WindowAcc, source: BiasSource) -> StartupResult {
        let mut bias = [0.0; 3];
        let mut noise = [self.cfg.default_noise_dps; 3];
        if win.blocks > 0.0 {
            for i in 0..3 {
                bias[i] = win.all.mean(i);
                noise[i] = win.pooled_var(i).sqrt();
            }
        }
        let n = win.all.n.max(1.0);
        let lf_factor_z = win.lf_factor_z();
        StartupResult {
            bias,
            noise,
            bias_std_z: noise[2] * (lf_factor_z / n).sqrt(),
            lf_factor_z,
            heading_deg: self.moving_heading(bias[2]),
            saturated_deg: self.moving_sat,
            still_s: win.all.dur,
            source,
            restarts: self.restarts,
            temp_abs_c: if win.all.n > 0.0 {
                win.all.temp / win.all.n
            } else {
                0.0
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::pipeline::testing::Noise;

    fn run(
        st: &mut Startup,
        secs: f64,
        rate: impl Fn(f64) -> [f64; 3],
        t0: f64,
        n: &mut Noise,
    ) -> Option<StartupResult> {
        let dt = 0.01;
        let steps = (secs / dt).round() as usize;
        for k in 0..steps {
            let t = t0 + k as f64 * dt;
            let r = rate(t);
            let w = [
                r[0] + 0.2 * n.next(),
                r[1] + 0.2 * n.next(),
                r[2] + 0.2 * n.next(),
            ];
            if let StartupStep::Done(res) = st.step(&w, dt, 25.0, None) {
                return Some(res);
            }
        }
        None
    }

    #[test]
    fn a_still_window_gives_the_mean_as_bias_and_the_spread_as_noise() {
        let mut st = Startup::new(StartupConfig::default(), 10.0, 30.0);
        let mut n = Noise(1);
        let r = run(&mut st, 20.0, |_| [1.0, -0.5, 3.0], 0.0, &mut n).unwrap();
        assert_eq!(r.source, BiasSource::StillWindow);
        assert_eq!(r.restarts, 0);
        assert!((r.bias[2] - 3.0).abs() < 0.03, "{:?}", r.bias);
        assert!((r.noise[0] - 0.2).abs() < 0.02, "{:?}", r.noise);
        assert!(r.heading_deg.abs() < 1e-9);
        assert!((r.still_s - 10.0).abs() < 0.02);
    }

    #[test]
    fn clipped_motion_in_the_start_up_counts_in_the_provisional_std_and_the_result() {
        // 9.6 s still, then a turn read at a clipped 286.7 deg/s: the block
        // in motion closes the start-up; what the clipped samples read is in
        // the result, and the provisional std counts a third of it.
        let run = |share: f64| {
            let mut st =
                Startup::new(StartupConfig::default(), 10.0, 30.0).with_saturation_share(share);
            let mut n = Noise(7);
            let mut std = 0.0;
            for i in 0..1200 {
                let clipped = i >= 960;
                let z = if clipped { 286.7 } else { 0.5 + 0.1 * n.next() };
                if clipped {
                    st.clipped(z, 0.01);
                }
                match st.step(&[0.1 * n.next(), 0.1 * n.next(), z], 0.01, 25.0, None) {
                    StartupStep::Collecting {
                        provisional: Some(p),
                        ..
                    } => std = p.std_deg,
                    StartupStep::Done(r) => return (r, std),
                    StartupStep::Collecting { .. } => {}
                }
            }
            panic!("start-up did not end");
        };
        let (r, std) = run(1.0);
        assert_eq!(r.source, BiasSource::StillWindow);
        assert!(r.saturated_deg > 100.0, "{}", r.saturated_deg);
        assert!(
            (r.saturated_deg - r.heading_deg - 0.5 * (r.saturated_deg / 286.7)).abs() < 1.0,
            "read {} vs heading {}",
            r.saturated_deg,
            r.heading_deg
        );
        let (_, without) = run(0.0);
        assert!(std > without + 0.25 * r.saturated_deg, "{std} vs {without}");
    }

    #[test]
    fn low_pass_filtered_noise_widens_the_bias_standard_error() {
        // White noise through a one-pole low-pass with rho = 0.5: means of it
        // vary (1 + rho) / (1 - rho) = 3 times more than independent samples.
        let filtered = |rho: f64| {
            let mut st = Startup::new(StartupConfig::default(), 10.0, 30.0);
            let mut n = Noise(5);
            let mut y = [0.0; 3];
            let mut out = None;
            for _ in 0..2000 {
                for v in &mut y {
                    *v = rho * *v + (1.0 - rho) * 0.4 * n.next();
                }
                let w = [y[0], y[1], 2.0 + y[2]];
                if let StartupStep::Done(res) = st.step(&w, 0.01, 25.0, None) {
                    out = Some(res);
                    break;
                }
            }
            out.unwrap()
        };
        let white = filtered(0.0);
        let lp = filtered(0.5);
        assert!(
            (white.lf_factor_z - 1.0).abs() < 0.15,
            "{}",
            white.lf_factor_z
        );
        assert!((lp.lf_factor_z - 3.0).abs() < 0.5, "{}", lp.lf_factor_z);
        let se = |r: &StartupResult| r.noise[2] * (r.lf_factor_z / 1000.0).sqrt();
        assert!((lp.bias_std_z - se(&lp)).abs() < 1e-12);
        assert!(lp.bias_std_z > 1.5 * lp.noise[2] / 1000f64.sqrt());
    }

    #[test]
    fn setting_off_as_the_window_closes_still_completes_it() {
        let mut st = Startup::new(StartupConfig::default(), 10.0, 30.0);
        let mut n = Noise(6);
        let rate = |t: f64| [0.0, 0.0, 1.0 + if t >= 9.98 { 90.0 } else { 0.0 }];
        let r = run(&mut st, 20.0, rate, 0.0, &mut n).unwrap();
        assert_eq!(r.source, BiasSource::StillWindow);
        assert_eq!(r.restarts, 0);
        assert!((r.bias[2] - 1.0).abs() < 0.03);
        // The turn inside the failing block is kept.
        assert!(r.heading_deg > 0.5, "{}", r.heading_deg);
    }

    #[test]
    fn a_bump_restarts_the_window_and_its_rotation_is_kept() {
        let mut st = Startup::new(StartupConfig::default(), 10.0, 60.0);
        let mut n = Noise(2);
        // Still, then at 4 s a 0.5 s bump turning 10 deg, then still again.
        let rate = |t: f64| {
            let z = if (4.0..4.5).contains(&t) { 20.0 } else { 0.0 };
            [1.0, 0.0, 2.0 + z]
        };
        let r = run(&mut st, 30.0, rate, 0.0, &mut n).unwrap();
        assert_eq!(r.source, BiasSource::StillWindow);
        assert!(r.restarts >= 1);
        assert!((r.bias[2] - 2.0).abs() < 0.03);
        assert!((r.heading_deg - 10.0).abs() < 0.3, "{}", r.heading_deg);
    }

    #[test]
    fn a_slow_turn_starting_in_the_window_is_not_calibrated_on() {
        let mut st = Startup::new(StartupConfig::default(), 10.0, 60.0);
        let mut n = Noise(3);
        let rate = |t: f64| [0.0, 0.0, if t > 5.0 { 1.0 } else { 0.0 }];
        // The window restarts at the turn, then the turn itself (constant)
        // looks still: the bias is that of the turn, not an average of both.
        let r = run(&mut st, 30.0, rate, 0.0, &mut n).unwrap();
        assert!(r.restarts >= 1);
        assert!(r.bias[2] < 0.05 || r.bias[2] > 0.95, "{}", r.bias[2]);
    }

    #[test]
    fn timeout_uses_the_longest_still_stretch_and_says_so() {
        let mut st = Startup::new(StartupConfig::default(), 10.0, 20.0);
        let mut n = Noise(4);
        // 2 s still, then continuous turning back and forth.
        let rate = |t: f64| {
            let z = if t < 2.0 { 0.0 } else { 30.0 * (t * 2.0).sin() };
            [0.0, 0.0, 0.5 + z]
        };
        let r = run(&mut st, 30.0, rate, 0.0, &mut n).unwrap();
        assert_eq!(r.source, BiasSource::ShortStill);
        assert!((r.still_s - 2.0).abs() < 0.6, "{}", r.still_s);
        assert!((r.bias[2] - 0.5).abs() < 0.1, "{}", r.bias[2]);
        // The turning (sin integrates to about -15*(cos(2t))) is kept.
        let expected = 30.0 * ((4.0f64).cos() - (40.0f64).cos()) / 2.0;
        assert!(
            (r.heading_deg - expected).abs() < 2.0,
            "{} vs {expected}",
            r.heading_deg
        );
    }

    #[test]
    fn timeout_without_any_still_data_falls_back_to_the_table_then_zero() {
        let mut rate_noise = Noise(5);
        let mut run_moving = |table| {
            let mut st = Startup::new(StartupConfig::default(), 10.0, 5.0);
            let mut out = None;
            for k in 0..1200 {
                let t = k as f64 * 0.01;
                let w = [0.0, 0.0, 50.0 * (t * 3.0).sin() + rate_noise.next()];
                if let StartupStep::Done(r) = st.step(&w, 0.01, 25.0, table) {
                    out = Some(r);
                    break;
                }
            }
            out.unwrap()
        };
        let r = run_moving(Some(TableBias {
            bias: [0.1, 0.2, 0.3],
            std_dps: 0.15,
        }));
        assert_eq!(r.source, BiasSource::Table);
        assert_eq!(r.bias, [0.1, 0.2, 0.3]);
        let r = run_moving(None);
        assert_eq!(r.source, BiasSource::Zero);
        assert_eq!(r.bias, [0.0; 3]);
    }

    /// Steps `st` over `secs` at 100 Hz with the rate `rate(t)` plus noise;
    /// collects (t, truth, provisional) while collecting, and the result.
    #[allow(clippy::type_complexity)]
    fn provisional_run(
        st: &mut Startup,
        secs: f64,
        rate: impl Fn(f64) -> f64,
        bias: f64,
        table: Option<TableBias>,
        seed: u64,
    ) -> (Vec<(f64, f64, Option<Provisional>)>, Option<StartupResult>) {
        run_with_silent(st, secs, rate, bias, table, seed, |_, n| {
            [0.2 * n.next(), 0.2 * n.next()]
        })
    }

    /// [`provisional_run`] with the silent axes' rates `silent(k, noise)` at
    /// sample k (z: the rate, the bias and 0.2 deg/s of noise).
    #[allow(clippy::type_complexity)]
    fn run_with_silent(
        st: &mut Startup,
        secs: f64,
        rate: impl Fn(f64) -> f64,
        bias: f64,
        table: Option<TableBias>,
        seed: u64,
        silent: impl Fn(usize, &mut Noise) -> [f64; 2],
    ) -> (Vec<(f64, f64, Option<Provisional>)>, Option<StartupResult>) {
        let dt = 0.01;
        let mut n = Noise(seed);
        let mut truth = 0.0;
        let mut out = Vec::new();
        for k in 0..(secs / dt).round() as usize {
            let t = k as f64 * dt;
            let r = rate(t);
            // The first sample has no dt yet (as the timebase gives it).
            let d = if k == 0 { 0.0 } else { dt };
            truth += r * d;
            let [x, y] = silent(k, &mut n);
            let w = [x, y, r + bias + 0.2 * n.next()];
            match st.step(&w, d, 25.0, table) {
                StartupStep::Collecting { provisional, .. } => out.push((t, truth, provisional)),
                StartupStep::Done(res) => return (out, Some(res)),
            }
        }
        (out, None)
    }

    #[test]
    fn a_still_start_has_no_provisional_heading() {
        let mut st = Startup::new(StartupConfig::default(), 10.0, 30.0);
        let table = Some(TableBias {
            bias: [0.0, 0.0, 1.5],
            std_dps: 0.15,
        });
        let (out, res) = provisional_run(&mut st, 12.0, |_| 0.0, 1.5, table, 11);
        assert!(out.iter().all(|(_, _, p)| p.is_none()));
        assert_eq!(res.unwrap().source, BiasSource::StillWindow);
        assert!(st.carry().is_empty());
    }

    #[test]
    fn turning_from_the_first_sample_gives_a_provisional_heading_at_once() {
        // Turning at 30 deg/s from the first sample, bias 2 deg/s, no table.
        let mut st = Startup::new(StartupConfig::default(), 10.0, 20.0);
        let (out, _) = provisional_run(&mut st, 5.0, |_| 30.0, 2.0, None, 12);
        assert!(
            out.iter().all(|(_, _, p)| p.is_some()),
            "not from the first sample"
        );
        let level = datasheet_zero_rate_level_dps(8.75e-3) / 3f64.sqrt();
        for &(t, truth, p) in &out {
            let p = p.unwrap();
            let e = p.heading_deg - truth;
            assert!(p.std_deg.is_finite());
            assert!(
                e.abs() <= 3.0 * p.std_deg + 1e-9,
                "t {t}: error {e}, std {}",
                p.std_deg
            );
            // Zero bias with the datasheet's level as its uncertainty.
            assert_eq!(p.bias_z_dps, 0.0);
            assert!(p.std_deg >= level * t * 0.99, "t {t}: std {}", p.std_deg);
        }
    }

    /// The paper's test from the first sample at 100 Hz: 90 deg/s turns
    /// with 0.15 s ramps, a `pause_s` stop every 4.5 s.
    fn turns_with_pauses(pause_s: f64) -> impl Fn(f64) -> f64 {
        move |t: f64| {
            let cycle = 4.0 + 2.0 * 0.15 + pause_s;
            let c = t % cycle;
            let sign = if ((t / cycle) as u64).is_multiple_of(2) {
                1.0
            } else {
                -1.0
            };
            let r = if c < 0.15 {
                c / 0.15
            } else if c < 4.15 {
                1.0
            } else if c < 4.3 {
                (4.3 - c) / 0.15
            } else {
                0.0
            };
            sign * 90.0 * r
        }
    }

    #[test]
    fn a_pause_shorter_than_a_block_gives_the_provisional_bias() {
        // Bias 1.3 deg/s, no table: before the first pause the bias is 0
        // with the datasheet's level; after the 0.35 s pause at 4.3 s it
        // is that pause's mean, and the heading 10 s in is within a degree
        // or so (13 deg off with the zero bias).
        let mut st = Startup::new(StartupConfig::default(), 10.0, 20.0);
        let (out, _) = provisional_run(&mut st, 10.0, turns_with_pauses(0.35), 1.3, None, 21);
        let at = |t0: f64| {
            out.iter()
                .find(|(t, _, _)| *t >= t0)
                .and_then(|(_, truth, p)| p.map(|p| (*truth, p)))
                .unwrap()
        };
        assert_eq!(at(4.0).1.bias_z_dps, 0.0);
        let (_, p) = at(4.7);
        assert!((p.bias_z_dps - 1.3).abs() < 0.1, "{}", p.bias_z_dps);
        let (truth, p) = at(9.99);
        let e = p.heading_deg - truth;
        assert!(e.abs() < 1.5, "error {e} deg, std {}", p.std_deg);
        assert!(
            e.abs() <= 3.0 * p.std_deg,
            "error {e} deg, std {}",
            p.std_deg
        );
        assert_eq!(st.reference(None).source, ReferenceSource::Pause);
    }

    /// Like [`provisional_run`], the silent axes rocking at 3 deg/s rms
    /// throughout (the motors and the fan run), `rate(t)` and `bias` on z.
    #[allow(clippy::type_complexity)]
    fn rocking_run(
        st: &mut Startup,
        secs: f64,
        rate: impl Fn(f64) -> f64,
        bias: f64,
    ) -> (Vec<(f64, f64, Option<Provisional>)>, Option<StartupResult>) {
        run_with_silent(st, secs, rate, bias, None, 31, |k, _| {
            let rock = if k % 2 == 0 { 3.0 } else { -3.0 };
            [rock, -rock]
        })
    }

    #[test]
    fn two_agreeing_pauses_with_the_motors_on_give_the_bias_in_motion() {
        // Still bias 1.3, bias in motion +0.6: the fan's pauses measure 1.9.
        // After the first pause nothing yet (one could be a slow turn);
        // after the second (8.8 s) the provisional bias is theirs.
        let mut st = Startup::new(StartupConfig::default(), 10.0, 20.0);
        let (out, _) = rocking_run(&mut st, 10.0, turns_with_pauses(0.35), 1.9);
        let at = |t0: f64| out.iter().find(|(t, _, _)| *t >= t0).unwrap();
        assert_eq!(at(5.0).2.unwrap().bias_z_dps, 0.0);
        let (_, truth, p) = *at(9.99);
        let p = p.unwrap();
        assert!((p.bias_z_dps - 1.9).abs() < 0.1, "{}", p.bias_z_dps);
        assert_eq!(st.reference(None).source, ReferenceSource::PauseInMotion);
        let e = p.heading_deg - truth;
        assert!(e.abs() <= 3.0 * p.std_deg, "error {e}, std {}", p.std_deg);
        // The timeout hands on the still bias (the pauses' mean less the
        // bias in motion assumed, 0 here) and the silent axes' default noise.
        let mut st = Startup::new(StartupConfig::default(), 10.0, 20.0);
        let (_, res) = rocking_run(&mut st, 25.0, turns_with_pauses(0.35), 1.9);
        let res = res.unwrap();
        assert_eq!(res.source, BiasSource::ShortStill);
        assert!((res.bias[2] - 1.9).abs() < 0.1, "{:?}", res.bias);
        assert_eq!(res.noise[0], StartupConfig::default().default_noise_dps);
    }

    #[test]
    fn two_slow_turns_at_different_rates_with_the_motors_on_are_no_bias() {
        // Plateaus of 3 and 5 deg/s between fast turns, rocking: each is as
        // quiet as a pause, but they disagree.
        let plateaus = |t: f64| {
            let c = t % 6.0;
            if c < 2.0 {
                60.0
            } else if c < 2.5 {
                3.0
            } else if c < 4.5 {
                -60.0
            } else if c < 5.0 {
                5.0
            } else {
                60.0
            }
        };
        let mut st = Startup::new(StartupConfig::default(), 10.0, 20.0);
        let (out, _) = rocking_run(&mut st, 6.0, plateaus, 0.0);
        assert!(
            out.iter()
                .all(|(_, _, p)| p.is_none_or(|p| p.bias_z_dps == 0.0))
        );
        assert_ne!(st.reference(None).source, ReferenceSource::PauseInMotion);
    }

    #[test]
    fn a_slowing_turn_is_no_pause_and_the_timeout_falls_back_on_a_pause() {
        // A turn that slows from 3 deg/s to 0 over 0.4 s and turns again:
        // the ramp is motion, never a reference.
        let slowing = |t: f64| {
            let c = t % 2.0;
            if c < 1.6 { 30.0 } else { 3.0 * (2.0 - c) / 0.4 }
        };
        let mut st = Startup::new(StartupConfig::default(), 10.0, 20.0);
        let (out, _) = provisional_run(&mut st, 8.0, slowing, 0.0, None, 22);
        assert!(
            out.iter()
                .all(|(_, _, p)| p.is_none_or(|p| p.bias_z_dps == 0.0))
        );
        assert_eq!(st.reference(None).source, ReferenceSource::Zero);
        // With pauses, the timeout uses the longest one (no block, no table).
        let mut st = Startup::new(StartupConfig::default(), 10.0, 20.0);
        let (_, res) = provisional_run(&mut st, 25.0, turns_with_pauses(0.35), -0.8, None, 23);
        let res = res.unwrap();
        assert_eq!(res.source, BiasSource::ShortStill);
        assert!((res.bias[2] + 0.8).abs() < 0.1, "{:?}", res.bias);
        assert!(res.still_s > 0.15 && res.still_s < 0.35, "{}", res.still_s);
    }

    #[test]
    fn the_table_bias_is_used_with_its_spread() {
        let mut st = Startup::new(StartupConfig::default(), 10.0, 20.0);
        let table = Some(TableBias {
            bias: [0.0, 0.0, 2.1],
            std_dps: 0.15,
        });
        let (out, _) = provisional_run(&mut st, 10.0, |t| 45.0 * (t * 0.7).sin(), 2.0, table, 13);
        let (t, truth, p) = *out.last().unwrap();
        let p = p.unwrap();
        assert_eq!(p.bias_z_dps, 2.1);
        // 0.1 deg/s off for 10 s.
        assert!(
            (p.heading_deg - truth + 1.0).abs() < 0.3,
            "t {t}: {} vs {truth}",
            p.heading_deg
        );
        assert!(p.std_deg > 1.4 && p.std_deg < 2.5, "{}", p.std_deg);
    }

    #[test]
    fn an_earlier_runs_bias_in_motion_is_removed_and_its_std_replaces_the_prior() {
        // Turning from the first sample; the table knows the still bias
        // (2.0), the robot reads 0.8 deg/s more in motion, which an earlier
        // run learnt to 0.03 deg/s.
        let table = Some(TableBias {
            bias: [0.0, 0.0, 2.0],
            std_dps: 0.15,
        });
        let run = |prior: MotionBiasPrior| {
            let mut st = Startup::new(StartupConfig::default(), 10.0, 20.0).with_motion_bias(prior);
            let (out, _) =
                provisional_run(&mut st, 10.0, |t| 45.0 * (t * 0.7).sin(), 2.8, table, 16);
            let (_, truth, p) = *out.last().unwrap();
            let p = p.unwrap();
            (p.heading_deg - truth, p.std_deg, p.bias_z_dps)
        };
        let (e_known, std_known, b) = run(MotionBiasPrior {
            offset_dps: 0.8,
            std_dps: 0.03,
        });
        assert!((b - 2.8).abs() < 1e-12, "{b}");
        let (e_prior, std_prior, _) = run(MotionBiasPrior {
            offset_dps: 0.0,
            std_dps: 0.86,
        });
        // Not removed: 0.8 deg/s too much for 10 s.
        assert!((e_prior - 8.0).abs() < 0.6, "{e_prior}");
        assert!(e_known.abs() < 0.6, "{e_known}");
        assert!(e_prior.abs() <= 3.0 * std_prior, "{e_prior} vs {std_prior}");
        assert!(e_known.abs() <= 3.0 * std_known, "{e_known} vs {std_known}");
        assert!(std_known < 0.3 * std_prior, "{std_known} vs {std_prior}");
    }

    #[test]
    fn the_heading_held_at_zero_while_still_states_the_noise_it_could_hide() {
        let mut st = Startup::new(StartupConfig::default(), 10.0, 30.0);
        assert_eq!(st.still_std_deg(), MIN_STD_DEG);
        let (out, _) = provisional_run(&mut st, 5.0, |_| 0.0, 1.0, None, 18);
        assert!(out.iter().all(|(_, _, p)| p.is_none()));
        // 0.2 deg/s of noise over 500 samples of 0.01 s.
        let want = 0.2 * (500.0f64 * 1e-4).sqrt();
        let got = st.still_std_deg();
        assert!((got - want).abs() < 0.2 * want, "{got} vs {want}");
    }

    #[test]
    fn a_still_stretch_before_moving_off_gives_the_bias() {
        // 2 s still, then turning: the bias comes from the still stretch.
        let mut st = Startup::new(StartupConfig::default(), 10.0, 20.0);
        let rate = |t: f64| {
            if t < 2.0 {
                0.0
            } else {
                40.0 * ((t - 2.0) * 1.3).sin()
            }
        };
        let (out, _) = provisional_run(&mut st, 12.0, rate, -0.8, None, 14);
        assert!(
            out.iter().take(195).all(|(_, _, p)| p.is_none()),
            "still part"
        );
        let (_, truth, p) = *out.last().unwrap();
        let p = p.unwrap();
        assert!((p.bias_z_dps + 0.8).abs() < 0.05, "{}", p.bias_z_dps);
        assert!(
            (p.heading_deg - truth).abs() < 0.6,
            "{} vs {truth}",
            p.heading_deg
        );
        assert!((p.heading_deg - truth).abs() <= 3.0 * p.std_deg);
    }

    #[test]
    fn the_published_heading_does_not_jump_when_the_final_bias_is_known() {
        // 6 s turning with an unknown 3 deg/s bias (no table), then still:
        // the window completes with the real bias; the estimate moves by
        // 18 deg, the published heading by no more than its rotation.
        let cfg = StartupConfig::default();
        let blend_s = cfg.blend_s;
        let mut st = Startup::new(cfg, 10.0, 30.0);
        let rate = |t: f64| if t < 6.0 { 60.0 } else { 0.0 };
        let (out, res) = provisional_run(&mut st, 30.0, rate, 3.0, None, 15);
        let res = res.expect("the window completes");
        assert_eq!(res.source, BiasSource::StillWindow);
        assert!((res.heading_deg - 360.0).abs() < 1.0, "{}", res.heading_deg);
        let mut prev: Option<(f64, f64)> = None;
        for &(t, truth, p) in &out {
            let h = p.unwrap().heading_deg;
            if let Some((h0, tr0)) = prev {
                // At most the bias's 3 deg/s for one sample, beyond the rotation.
                assert!(
                    ((h - h0) - (truth - tr0)).abs() < 0.05,
                    "t {t}: {h0} -> {h}"
                );
            }
            prev = Some((h, truth));
        }
        // The published heading is the last provisional one; the carry
        // spreads what it differs from the final estimate by over blend_s.
        let mut carry = st.carry();
        let published = res.heading_deg + carry.blend.offset();
        let (_, last_truth, last) = out.last().unwrap();
        assert!((published - last.unwrap().heading_deg).abs() < 0.05);
        // The first still blocks already gave the bias: most of the 18 deg
        // were spread during the window, the rest is carried on.
        let o = carry.blend.offset();
        assert!(o != 0.0 && o.abs() < 9.0, "{o}");
        let mut worst_step = 0.0f64;
        let mut prev = published;
        for _ in 0..((blend_s / 0.01) as usize + 2) {
            let o = carry.blend.step(0.01);
            worst_step = worst_step.max((res.heading_deg + o - prev).abs());
            prev = res.heading_deg + o;
            let e = prev - last_truth;
            // The running filter's std stands in for the scale term here.
            let filter_std = PROVISIONAL_SCALE_STD * 360.0;
            assert!(e.abs() <= 3.0 * carry.combine_std(filter_std) + 1e-9);
        }
        assert_eq!(carry.blend.offset(), 0.0);
        assert!(worst_step < 0.05, "{worst_step}");
        assert!((prev - 360.0).abs() < 1.0);
    }

    #[test]
    fn a_blend_spreads_its_offset_linearly_and_ends_at_zero() {
        let mut b = Blend::new(2.0);
        b.absorb(-4.0);
        assert_eq!(b.offset(), 4.0);
        assert!((b.step(1.0) - 2.0).abs() < 1e-12);
        assert_eq!(b.step(5.0), 0.0);
        assert!(!b.is_active());
        b.absorb(1e-12);
        assert!(!b.is_active(), "rounding is not absorbed");
    }
}
