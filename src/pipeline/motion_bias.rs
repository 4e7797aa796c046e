//! Stage 10: motion bias (paper IV). In motion the z bias differs from the
//! still bias (vibration rectification: the paper measured -0.37 deg/s on the
//! robot against -1.0 on a turntable). The offset k(temperature, vibration)
//! comes from the unit's calibration, interpolated; 0 without one. Optionally
//! refined online from the corrections drift elimination makes: each
//! correction is the heading error accumulated since the previous one, which
//! a rate offset makes grow with the time moved and a scale error with the
//! angle turned (U-turns alternate in sign, so the two separate). They are
//! estimated by recursive least squares (a Kalman filter on a slowly moving
//! state) from a prior of what units are: the gain is large while little is
//! known (one U-turn mostly measures the scale) and shrinks as evidence
//! accumulates; a small random walk keeps slow change followed; and a
//! correction far outside what the estimate and its noise explain (a wrong
//! snap, a run not quite along a wall) is ignored. The rate offset has two
//! parts: the motion offset proper (vibration rectification, persistent)
//! and the still bias's drift since the last still period (the warm-up),
//! which a still period re-measures, so that part is dropped then.

use serde::{Deserialize, Serialize};

use super::calibration::MotionBiasPoint;
use super::startup::MotionBiasPrior;

/// `[pipeline.motion_bias]`
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MotionBiasConfig {
    /// Apply the calibrated motion bias in motion. Default true.
    pub enabled: bool,
    /// Refine an extra offset and z scale online from drift-elimination
    /// corrections (learns an uncalibrated robot's motion bias and scale
    /// error in a room). Default true.
    pub refine_online: bool,
    /// Prior standard deviation of the online motion offset with a
    /// calibration, deg/s: how far a unit's offset in motion is from the
    /// table (the fit's own error, the bias wander, a changed mounting).
    /// Default 0.1.
    pub refine_prior_dps: f64,
    /// Prior standard deviation of the online scale correction (fraction):
    /// the z scale error of an uncalibrated unit. Default 0.02.
    pub refine_prior_scale: f64,
    /// Heading error one correction carries whatever its interval, degrees:
    /// what drift elimination leaves behind (a partial pull, a run not
    /// exactly along its wall). Default 0.3.
    pub refine_floor_deg: f64,
    /// Angle random walk of the gyro in motion, deg/sqrt(s): a correction
    /// over T s of motion carries this times sqrt(T) of noise. Default 0.05.
    pub refine_arw_deg_per_sqrt_s: f64,
    /// Random walk of the motion offset per second of motion,
    /// deg/s/sqrt(s) (vibration, wear): keeps the gain from vanishing.
    /// Default 0.0002.
    pub refine_offset_walk: f64,
    /// Random walk of the still bias per second of motion, deg/s/sqrt(s):
    /// the warm-up moves the bias while no still period re-measures it; the
    /// drift learnt is dropped when one does. Default 0.004.
    pub refine_drift_walk: f64,
    /// A still period at least this long re-measures the bias, seconds.
    /// Default 2.
    pub refine_still_s: f64,
    /// Random walk of the scale error per second of motion, 1/sqrt(s).
    /// Default 0.00005.
    pub refine_scale_walk: f64,
    /// A correction whose innovation is beyond this many of its standard
    /// deviations is ignored (a wrong snap, a run off its wall); 0: no gate.
    /// Default 4.
    pub refine_gate_sigma: f64,
    /// Largest online offset (and vibration slope), deg/s (safety limit).
    /// Default 5: a robot's motion bias reaches 1 deg/s and more, a unit
    /// that rectifies strongly at 2-2.5 times the simulator's vibration 2.6-4
    /// (at 2.5 the estimate stopped there: the room at -2 deg/s of shift
    /// ended 4.46 / 4.90 deg off at the median of its cells, now 4.0).
    pub refine_max_dps: f64,
    /// Prior standard deviation of the online motion offset without a
    /// calibration, deg/s: a robot unit's bias in motion is up to about 1
    /// deg/s from its still bias (the paper's robot: 0.6), and the heading's
    /// std takes this prior as the unit's bias in motion until it is learnt:
    /// 0.8 covers a unit of 2 deg/s at 2.5 standard deviations. Default 0.8.
    pub uncalibrated_prior_dps: f64,
    /// Prior standard deviation of the online offset's slope against the
    /// relative vibration without a calibration, deg/s per unit of relative
    /// vibration (a bias in motion that is all vibration rectification has
    /// a slope equal to its value). Default 0.5.
    pub uncalibrated_vibration_prior_dps: f64,
    /// Learn the bias in motion from zero-rate periods in motion: the yaw
    /// quiet while the motors run (a pause with the fan on, an idle stop, a
    /// straight run) measures the still bias plus the motion bias. Default
    /// true.
    pub zero_rate: bool,
    /// How far the robot's true yaw rate over such a period may be from 0
    /// (steering weave, a slight curve), deg/s, 1 sigma: the allowance until
    /// the periods themselves tell (see `zero_rate_path_min_dps`), and its
    /// upper bound. Default 0.3.
    pub zero_rate_path_dps: f64,
    /// The allowance is learnt from the periods: once
    /// [`PATH_WINDOW`] of them are in, it is the rms of what their
    /// innovations spread beyond the estimate's uncertainty and their own
    /// noise (pauses between turns in place agree to the noise; a weaving
    /// straight run does not), bounded below by this, deg/s. Equal to
    /// `zero_rate_path_dps`: a fixed allowance. Default 0.05.
    pub zero_rate_path_min_dps: f64,
    /// The allowance until [`PATH_WINDOW`] periods are in when a
    /// calibration's table is in force, deg/s (at most
    /// `zero_rate_path_dps`). The table's prior is tight (its standard error
    /// and [`CALIBRATION_WANDER_DPS`]), so periods weighed with the wide
    /// allowance hardly move the estimate before the allowance is learnt,
    /// while a calibrated unit's table is typically 0.015-0.025 deg/s off
    /// and a pause measures to about 0.1. From [`PATH_EARLY`] periods on,
    /// their own excess scatter when it is larger (a room's straight runs
    /// weave by 0.3-0.45 deg/s). Without a table the wide allowance holds
    /// (the estimate's prior is wide, and following early periods sooner
    /// adds their noise). Default 0.1.
    pub zero_rate_path_calibrated_dps: f64,
    /// A zero-rate period counts once this long (after its guards), s.
    /// Default 0.15.
    pub zero_rate_min_s: f64,
    /// The first and last this much of each quiet period are left out (the
    /// ends of the turns around it, the filter's lag), s. Default 0.05: the
    /// chip's low-pass settles in a few samples, and a longer guard leaves
    /// little of a 0.35 s pause (0.1 left 0.15 s of it).
    pub zero_rate_guard_s: f64,
    /// A long zero-rate period (a straight run) is measured in pieces this
    /// long, so it teaches while it lasts, s. Default 2.
    pub zero_rate_chunk_s: f64,
    /// A period counts only if its rates spread at most this many times the
    /// still noise plus the vibration's own yaw noise (a weave or a slow
    /// curve spreads more); 0: no such test. Default 3.
    pub zero_rate_flatness: f64,
    /// A zero-rate period that implies an online bias in motion beyond this
    /// is taken for a slow curve and ignored, deg/s. Default 1.5.
    pub zero_rate_max_dps: f64,
    /// Until a zero-rate period has been used, a pause that follows a turn
    /// counts as yaw-quiet up to this corrected rate, deg/s, although the
    /// filter calls it a slow turn (above `[pipeline.kalman] turn_rate_dps`,
    /// 3): a unit whose bias in motion is beyond that (one that rectifies
    /// strongly at 2-2.5 times the simulator's vibration: 3.5-4 deg/s)
    /// reads every pause as a slow turn, nothing learnt its bias in motion,
    /// and the paper's test ended 950-1060 deg off. Such a period must
    /// begin within half a second of a turn faster than 20 deg/s (a
    /// spiral's or an arc's slow, steady yaw does not), opens once the
    /// filter has held the rate in the band for `zero_rate_guard_s` (a
    /// turn's tail passes it faster), and must pass every test of a
    /// zero-rate period (its flatness, the agreement with the two before
    /// it). 0: off. Default 6.
    pub zero_rate_slow_dps: f64,
    /// A period whose silent axes' rocking power, fitted over time, ends
    /// below this share of what it starts at is the motors spinning down
    /// (the bias in motion decays with them) and measures nothing; 0: no
    /// such test. Default 0.15. A period that rocks under a tenth of the
    /// last second's vibration, or at the still noise, is the motors
    /// stopped and measures nothing either.
    pub zero_rate_falling_ratio: f64,
    /// Largest online scale correction (fraction, safety limit). Default 0.05.
    pub refine_max_scale: f64,
}

impl Default for MotionBiasConfig {
    fn default() -> Self {
        MotionBiasConfig {
            enabled: true,
            refine_online: true,
            refine_prior_dps: 0.1,
            refine_prior_scale: 0.02,
            refine_floor_deg: 0.3,
            refine_arw_deg_per_sqrt_s: 0.05,
            refine_offset_walk: 0.0002,
            refine_drift_walk: 0.004,
            refine_still_s: 2.0,
            refine_scale_walk: 0.00005,
            refine_gate_sigma: 4.0,
            refine_max_dps: 5.0,
            uncalibrated_prior_dps: 0.8,
            uncalibrated_vibration_prior_dps: 0.5,
            zero_rate: true,
            zero_rate_path_dps: 0.3,
            zero_rate_path_min_dps: 0.05,
            zero_rate_path_calibrated_dps: 0.1,
            zero_rate_min_s: 0.15,
            zero_rate_guard_s: 0.05,
            zero_rate_chunk_s: 2.0,
            zero_rate_flatness: 3.0,
            zero_rate_max_dps: 1.5,
            zero_rate_slow_dps: 6.0,
            zero_rate_falling_ratio: 0.15,
            refine_max_scale: 0.05,
        }
    }
}

/// One temperature's curve: (vibration, offset) sorted by vibration.
#[derive(Clone, Debug)]
struct Curve {
    temp: f64,
    pts: Vec<(f64, f64)>,
}

impl Curve {
    fn at(&self, v: f64) -> f64 {
        interp(&self.pts, v)
    }
}

/// Piecewise-linear interpolation over sorted (x, y), clamped at the ends.
fn interp(pts: &[(f64, f64)], x: f64) -> f64 {
    match pts {
        [] => 0.0,
        [p] => p.1,
        _ => {
            if x <= pts[0].0 {
                return pts[0].1;
            }
            let last = pts[pts.len() - 1];
            if x >= last.0 {
                return last.1;
            }
            let i = pts.partition_point(|p| p.0 <= x);
            let (a, b) = (pts[i - 1], pts[i]);
            if b.0 == a.0 {
                return b.1;
            }
            a.1 + (b.1 - a.1) * (x - a.0) / (b.0 - a.0)
        }
    }
}

/// Online state: motion offset, still-bias drift since the last still
/// period, scale error, the motion offset's slope against the relative
/// vibration (`vibration / reference - 1`), and its slope beyond the
/// vibration span of a table of two or more levels (0 inside the span and
/// without such a table: [`Regressors::beyond`]).
const K: usize = 0;
const D: usize = 1;
const S: usize = 2;
const V: usize = 3;
const E: usize = 4;
const N: usize = 5;

/// A moving sample's regressors of the online slopes (or their integrals
/// over a span of motion, in seconds).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Regressors {
    /// The relative vibration, `vibration / reference - 1` (slope V).
    pub vibration: f64,
    /// How far beyond the table's vibration span, relative to its nearer
    /// end (slope E): `vibration / end - 1`, 0 inside.
    pub beyond: f64,
}

impl Regressors {
    /// The state's sensitivity to `t` s of motion (or 1 for a rate) at
    /// these regressors (their integrals over it): offset and drift, no
    /// scale, the slopes.
    fn row(self, t: f64) -> [f64; N] {
        [t, t, 0.0, self.vibration, self.beyond]
    }

    /// `self + r x dt`.
    pub fn add(self, r: Regressors, dt: f64) -> Regressors {
        Regressors {
            vibration: self.vibration + r.vibration * dt,
            beyond: self.beyond + r.beyond * dt,
        }
    }
}

/// How far a unit's bias in motion moves between its calibration runs and
/// later use (another floor, temperature, wear), deg/s: added to the
/// calibration's own standard error.
pub const CALIBRATION_WANDER_DPS: f64 = 0.02;

/// The relative-vibration regressor is kept in this range (a vibration far
/// beyond what was seen is not extrapolated without bound).
const X_V_RANGE: (f64, f64) = (-1.0, 3.0);

/// A zero-rate period in motion (stage 10's [`super::zero_rate`]): the mean
/// residual yaw rate over it and what it was measured at.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ZeroRateMeasurement {
    /// Mean of the corrected yaw rate over the period, deg/s: what is left of
    /// the bias in motion after the current estimate.
    pub residual_dps: f64,
    /// Variance of that mean from the rate noise, (deg/s)^2.
    pub noise_var: f64,
    /// Mean vibration over the period, (deg/s)^2.
    pub vibration: f64,
    /// Length of the period, s.
    pub duration_s: f64,
}

/// What a zero-rate period that was used changed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ZeroRateUpdate {
    /// The online offset's change at the period's vibration, deg/s.
    pub offset_change_dps: f64,
    /// The heading error the motion so far carries by the updated estimate,
    /// deg (to be taken from the heading).
    pub heading_error_deg: f64,
}

/// The motion-bias model.
#[derive(Clone, Debug)]
pub struct MotionBias {
    cfg: MotionBiasConfig,
    curves: Vec<Curve>,
    /// The vibration span of a table of two or more levels, widened by
    /// [`SPAN_MARGIN`] (low, high): beyond it the slope E applies. `None`
    /// without a table and with a table of one level (the slope V holds its
    /// ambiguity then).
    band: Option<(f64, f64)>,
    /// (motion offset deg/s, drift deg/s, scale fraction, vibration slope deg/s).
    theta: [f64; N],
    p: [[f64; N]; N],
    /// The vibration the online offset is relative to, (deg/s)^2: a table
    /// of one level's, else the first zero-rate period's.
    vibration_ref: Option<f64>,
    rejected: usize,
    zero_rate_used: usize,
    zero_rate_rejected: usize,
    /// The zero-rate innovations of the current block: their sum and the
    /// sum of their variances, and how many.
    innovation_sum: f64,
    innovation_var: f64,
    innovation_n: usize,
    /// A block of zero-rate innovations whose mean the estimate's stated
    /// uncertainty cannot explain: that mean, deg/s (taken by the caller).
    discrepancy: Option<f64>,
    /// The last [`PATH_WINDOW`] zero-rate periods' excess: squared
    /// innovation less the variance the estimate and the period's noise
    /// explain, (deg/s)^2 (a ring, `path_n` written so far).
    path_excess: [f64; PATH_WINDOW],
    path_n: usize,
    /// Covariance of the heading's error (what the online state's error
    /// put into it over the motion so far) with the online state, deg times
    /// each term's unit: a zero-rate period that moves the estimate also
    /// says how much of the past motion's heading was wrong, as far as that
    /// motion's bias is still the one measured (the random walks decorrelate
    /// it). Kept up to date lazily: `pending` is the heading's sensitivity
    /// to the state over the motion since it was last folded in (s for the
    /// offset and the drift, vibration regressor x s for the slope).
    heading_cov: [f64; N],
    pending: [f64; N],
    /// Variance of that heading error, deg^2 (what the zero-rate periods
    /// have not taken out of it).
    heading_var: f64,
    /// Seconds of motion whose bias-in-motion error the heading still
    /// carries (the pulls take their share of it out).
    carried_s: f64,
    /// [`Self::beyond_prior`] has widened the offset once.
    reopened: bool,
    /// Motion since the state last took its random walks, s.
    unwalked_s: f64,
    /// The path allowance the last zero-rate period was weighed with.
    last_path: Option<f64>,
    /// The covariance the state would have without the zero-rate periods
    /// (the priors, the random walks, the pulls): what they taught is the
    /// difference of the two informations.
    p0: [[f64; N]; N],
}

/// The motion-bias table's vibration span is widened by this factor at
/// both ends before its extrapolation counts as uncertain.
pub const SPAN_MARGIN: f64 = 1.25;

/// The path allowance of zero-rate periods is learnt over this many of them
/// (the mean of 16 squared innovations is within about 35 % of their
/// variance).
pub const PATH_WINDOW: usize = 16;

/// With a calibration's table, the first periods' allowance widens to
/// their own excess spread once this many are in (never narrows before
/// [`PATH_WINDOW`]).
pub const PATH_EARLY: usize = 4;

/// Zero-rate innovations are checked for a common offset over a growing
/// block, from this many on: a bias in motion that the estimate misses
/// shows in all of them (a calibration made on another floor, a changed
/// mounting) ...
const INNOVATION_MIN: usize = 4;
/// ... until the block holds this many (then it starts again).
const INNOVATION_BLOCK: usize = 30;
/// A block's mean innovation beyond this many of its standard deviations is
/// a discrepancy.
const INNOVATION_SIGMA: f64 = 3.0;

impl MotionBias {
    pub fn new(cfg: MotionBiasConfig, points: &[MotionBiasPoint]) -> Self {
        let mut pts: Vec<&MotionBiasPoint> = points.iter().collect();
        pts.sort_by(|a, b| {
            a.temperature_c
                .total_cmp(&b.temperature_c)
                .then(a.vibration.total_cmp(&b.vibration))
        });
        let mut curves: Vec<Curve> = Vec::new();
        for p in pts {
            match curves.last_mut() {
                Some(c) if c.temp == p.temperature_c => c.pts.push((p.vibration, p.offset_dps)),
                _ => curves.push(Curve {
                    temp: p.temperature_c,
                    pts: vec![(p.vibration, p.offset_dps)],
                }),
            }
        }
        // Without a calibration the motion bias is anything a robot unit
        // shows (the paper's: 0.6 deg/s); with one, what the table missed.
        let (prior_k, prior_v) = if curves.is_empty() {
            (
                cfg.uncalibrated_prior_dps,
                cfg.uncalibrated_vibration_prior_dps,
            )
        } else {
            (cfg.refine_prior_dps, 0.5 * cfg.refine_prior_dps)
        };
        let mut p = [[0.0; N]; N];
        p[K][K] = nonneg(prior_k).powi(2);
        p[S][S] = nonneg(cfg.refine_prior_scale).powi(2);
        p[V][V] = nonneg(prior_v).powi(2);
        let span = (!curves.is_empty()).then(|| {
            let pts = curves.iter().flat_map(|c| c.pts.iter());
            pts.fold((f64::INFINITY, 0.0f64, 0.0f64), |(lo, hi, off), p| {
                (lo.min(p.0), hi.max(p.0), off.max(p.1.abs()))
            })
        });
        // A table of one vibration level (what `calibrate` writes when its
        // recordings did not vary the vibration) cannot tell a rectification,
        // which scales with the vibration power, from a shift while the
        // motors run, which does not: at vibration v the two readings of its
        // offset differ by |offset| x |v / level - 1|. That ambiguity is the
        // online slope's prior (half of it, per unit of the relative
        // vibration), with the slope relative to the table's level from the
        // first sample: zero-rate periods at other levels learn it, and the
        // heading's covariance carries what they have not. Kept apart as an
        // extrapolation std that nothing learnt, it grew linearly with
        // every second moved away from the level, and a room run whose
        // vibration fell to 5 from the table's 12.5 ended 20 deg off with a
        // std of 270 deg, DEGRADED for 25 of its 30 minutes: drift
        // elimination does not pull a heading it calls ambiguous.
        //
        // A table of two or more levels tells the two apart within its span
        // (its slope is measured), but not beyond: there it holds its end's
        // offset, and the bias may go on with the slope or not. That is the
        // slope E's prior, acting only beyond the span (widened by
        // [`SPAN_MARGIN`]: the 1 s vibration of a steady level fluctuates
        // by that much), so the in-span slope V keeps its own. Counted as a
        // std term that nothing learnt instead, a room whose vibration went
        // beyond the span ended 9-56 deg off with a std of 400-1500 deg,
        // DEGRADED 94-99 % of the run.
        let mut vibration_ref = None;
        let mut band = None;
        if let Some((lo, hi, off)) = span
            && lo > 0.0
            && lo.is_finite()
            && hi.is_finite()
        {
            if hi == lo {
                vibration_ref = Some(lo);
                p[V][V] += (0.5 * off).powi(2);
            } else {
                band = Some((lo / SPAN_MARGIN, hi * SPAN_MARGIN));
                p[E][E] = (0.5 * off).powi(2);
            }
        }
        MotionBias {
            cfg,
            curves,
            band,
            theta: [0.0; N],
            p,
            vibration_ref,
            rejected: 0,
            zero_rate_used: 0,
            zero_rate_rejected: 0,
            innovation_sum: 0.0,
            innovation_var: 0.0,
            innovation_n: 0,
            discrepancy: None,
            path_excess: [0.0; PATH_WINDOW],
            path_n: 0,
            heading_cov: [0.0; N],
            pending: [0.0; N],
            heading_var: 0.0,
            carried_s: 0.0,
            reopened: false,
            unwalked_s: 0.0,
            last_path: None,
            p0: p,
        }
    }

    /// The allowance for the robot's own yaw over a zero-rate period, deg/s
    /// (1 sigma): `zero_rate_path_dps` until [`PATH_WINDOW`] periods are in
    /// (`zero_rate_path_calibrated_dps` with a calibration's table, or from
    /// [`PATH_EARLY`] periods on the rms of their excess spread when that is
    /// larger), then the rms of their excess spread, within
    /// [`zero_rate_path_min_dps`, `zero_rate_path_dps`].
    ///
    /// [`zero_rate_path_min_dps`]: MotionBiasConfig::zero_rate_path_min_dps
    pub fn zero_rate_path(&self) -> f64 {
        let max = nonneg(self.cfg.zero_rate_path_dps);
        if self.path_n < PATH_WINDOW {
            if self.curves.is_empty() {
                return max;
            }
            // A table's narrow allowance holds until the periods scatter
            // beyond it: a room's straight runs weave by 0.3-0.45 deg/s, and
            // weighed as 0.1 deg/s measurements their first periods taught a
            // one-level table's slope (whose prior is wide) a wrong value:
            // a run 4.9 deg off in its first minute, 1.5 with this.
            let cal = nonneg(self.cfg.zero_rate_path_calibrated_dps).min(max);
            if self.path_n < PATH_EARLY {
                return cal;
            }
            let n = self.path_n;
            let mean = self.path_excess[..n].iter().sum::<f64>() / n as f64;
            return mean.max(0.0).sqrt().clamp(cal, max);
        }
        let min = nonneg(self.cfg.zero_rate_path_min_dps).min(max);
        let mean = self.path_excess.iter().sum::<f64>() / PATH_WINDOW as f64;
        mean.max(0.0).sqrt().clamp(min, max)
    }

    /// With a calibration that states the standard error of its bias in
    /// motion (`std_dps`), the online offset starts from that instead of
    /// `refine_prior_dps`, widened by [`CALIBRATION_WANDER_DPS`].
    pub fn with_calibrated_std(mut self, std_dps: Option<f64>) -> Self {
        if let Some(s) = std_dps.filter(|s| s.is_finite() && *s >= 0.0)
            && !self.curves.is_empty()
        {
            self.p[K][K] = s.hypot(CALIBRATION_WANDER_DPS).powi(2);
            self.p0[K][K] = self.p[K][K];
        }
        self
    }

    /// An earlier run's online offset as the start of this one's, as the
    /// pipeline accepted it (`persisted_motion_bias` in the pipeline: finite,
    /// widened, within the limits); a table in force keeps the prior.
    pub fn with_persisted(mut self, persisted: Option<MotionBiasPrior>) -> Self {
        if let Some(p) = persisted
            && self.curves.is_empty()
        {
            self.theta[K] = p.offset_dps;
            self.p[K][K] = p.std_dps * p.std_dps;
            self.p0[K][K] = self.p[K][K];
        }
        self
    }

    /// What an earlier run's estimate is worth keeping for the next one: the
    /// online motion offset and its std, deg/s, without the drift learnt in
    /// motion (the still bias's, which the next start-up measures anew).
    pub fn persistable(&self) -> (f64, f64) {
        (self.theta[K], self.p[K][K].max(0.0).sqrt())
    }

    /// The table's offset at a temperature and vibration, deg/s.
    fn table(&self, temperature_c: f64, vibration: f64) -> f64 {
        let c = &self.curves;
        match c.len() {
            0 => 0.0,
            1 => c[0].at(vibration),
            _ => {
                let i = c.partition_point(|k| k.temp <= temperature_c);
                if i == 0 {
                    c[0].at(vibration)
                } else if i == c.len() {
                    c[c.len() - 1].at(vibration)
                } else {
                    let (a, b) = (&c[i - 1], &c[i]);
                    let f = (temperature_c - a.temp) / (b.temp - a.temp);
                    a.at(vibration) * (1.0 - f) + b.at(vibration) * f
                }
            }
        }
    }

    /// The offset to subtract from the yaw rate in motion, deg/s.
    pub fn offset(&self, temperature_c: f64, vibration: f64) -> f64 {
        self.offset_with(temperature_c, vibration, self.regressors(vibration))
    }

    /// [`Self::offset`] with the slopes' regressors at that vibration
    /// already at hand (a moving sample's, which the heading also
    /// integrates).
    pub fn offset_with(&self, temperature_c: f64, vibration: f64, x: Regressors) -> f64 {
        if !self.cfg.enabled {
            return 0.0;
        }
        self.table(temperature_c, vibration) + self.online_offset_with(x)
    }

    /// The relative-vibration regressor of the online slope: 0 at the
    /// reference vibration (and before there is one).
    pub fn vibration_regressor(&self, vibration: f64) -> f64 {
        match self.vibration_ref {
            Some(r) if r > 0.0 && vibration.is_finite() => {
                (vibration / r - 1.0).clamp(X_V_RANGE.0, X_V_RANGE.1)
            }
            _ => 0.0,
        }
    }

    /// How far `vibration` is beyond the table's span, relative to the
    /// span's nearer end (slope E's regressor): 0 inside it, without a
    /// table of two or more levels, and for a vibration that is not finite.
    pub fn beyond_regressor(&self, vibration: f64) -> f64 {
        let Some((lo, hi)) = self.band.filter(|_| vibration.is_finite()) else {
            return 0.0;
        };
        let x = if vibration < lo {
            vibration / lo - 1.0
        } else if vibration > hi {
            vibration / hi - 1.0
        } else {
            0.0
        };
        x.clamp(X_V_RANGE.0, X_V_RANGE.1)
    }

    /// Both slopes' regressors at a vibration.
    pub fn regressors(&self, vibration: f64) -> Regressors {
        Regressors {
            vibration: self.vibration_regressor(vibration),
            beyond: self.beyond_regressor(vibration),
        }
    }

    /// One Kalman step on the online state for a measurement
    /// `e = x . d_theta + noise(r)`: returns the heading error it says the
    /// past motion left (deg, from the heading's covariance with the state),
    /// `None` when gated out or degenerate. A zero-rate period's information
    /// is kept apart (`p0` does not take it, see [`Self::rescale`]).
    fn update(&mut self, x: [f64; N], e: f64, r: f64, zero_rate: bool) -> Option<f64> {
        self.fold();
        let (px, s) = gain(&self.p, x, r)?;
        let gate = self.cfg.refine_gate_sigma;
        if gate > 0.0 && e * e > gate * gate * s {
            return None;
        }
        for i in 0..N {
            self.theta[i] += px[i] / s * e;
        }
        let cx: f64 = (0..N).map(|i| self.heading_cov[i] * x[i]).sum();
        for i in 0..N {
            self.heading_cov[i] -= cx * px[i] / s;
        }
        self.heading_var = (self.heading_var - cx * cx / s).max(0.0);
        downdate(&mut self.p, &px, s);
        if !zero_rate && let Some((px0, s0)) = gain(&self.p0, x, r) {
            downdate(&mut self.p0, &px0, s0);
        }
        self.limit();
        Some(cx / s * e)
    }

    /// The periods used so far were weighed with a path allowance that is
    /// now known to be another: what they taught is worth `1 / f` times the
    /// information it was given (`f`: the new measurement variance over the
    /// old). The state's covariance is rebuilt from the information without
    /// them plus theirs rescaled; the heading's covariance with the state
    /// keeps its sensitivity (`P^-1 c`).
    fn rescale(&mut self, f: f64) {
        if !(f.is_finite() && f > 0.0) {
            return;
        }
        self.fold();
        // The states both covariances leave free (a drift just reset is
        // not).
        let idx: Vec<usize> = (0..N)
            .filter(|&i| self.p[i][i] > 1e-15 && self.p0[i][i] > 1e-15)
            .collect();
        let (Some(ip), Some(ip0)) = (invert(&self.p, &idx), invert(&self.p0, &idx)) else {
            return;
        };
        let mut info = [[0.0; N]; N];
        for &i in &idx {
            for &j in &idx {
                info[i][j] = ip0[i][j] + (ip[i][j] - ip0[i][j]) / f;
            }
        }
        let Some(p_new) = invert(&info, &idx) else {
            return;
        };
        // Sensitivity of the heading to the state, kept.
        let mut t = [0.0; N];
        for &i in &idx {
            t[i] = idx.iter().map(|&j| ip[i][j] * self.heading_cov[j]).sum();
        }
        for &i in &idx {
            for &j in &idx {
                self.p[i][j] = p_new[i][j];
            }
            self.p[i][i] = self.p[i][i].max(0.0);
            let c = idx.iter().map(|&j| p_new[i][j] * t[j]).sum();
            // Var(h) = t P t + what no state explains: t P t follows P.
            self.heading_var += t[i] * (c - self.heading_cov[i]);
            self.heading_cov[i] = c;
        }
        self.heading_var = self.heading_var.max(0.0);
    }

    /// Brings the heading's covariance with the state up to date with the
    /// motion since (before the state's covariance changes).
    fn fold(&mut self) {
        if self.pending == [0.0; N] {
            return;
        }
        self.heading_var = self.heading_var_now();
        for i in 0..N {
            self.heading_cov[i] += (0..N).map(|j| self.p[i][j] * self.pending[j]).sum::<f64>();
        }
        self.pending = [0.0; N];
    }

    /// Variance of the heading error the online state's error put into it
    /// over the motion so far, deg^2: `Var(h + X . d) = Var(h) + 2 c . X +
    /// X P X` with the motion not yet folded in (`X`).
    fn heading_var_now(&self) -> f64 {
        let (x, p, c) = (&self.pending, &self.p, &self.heading_cov);
        // The motion never moves the scale's entry (its heading error is
        // the turned angle's, which the budget counts): its terms are 0 and
        // left out (the others in the same order).
        let mut v = self.heading_var;
        for i in [K, D, V, E] {
            v += 2.0 * c[i] * x[i];
            for j in [K, D, V, E] {
                v += x[i] * p[i][j] * x[j];
            }
        }
        v.max(0.0)
    }

    /// Standard deviation of the heading error the bias in motion left,
    /// as the online state knows it, deg.
    pub fn heading_std(&self) -> f64 {
        if self.cfg.enabled {
            self.heading_var_now().sqrt()
        } else {
            0.0
        }
    }

    /// `dt` s of motion at the slopes' regressors `x`: the heading
    /// integrated the online state's error over it.
    pub fn moving(&mut self, dt: f64, x: Regressors) {
        if dt.is_finite() && x.vibration.is_finite() && x.beyond.is_finite() && dt > 0.0 {
            self.pending[K] += dt;
            self.pending[D] += dt;
            self.pending[V] += x.vibration * dt;
            self.pending[E] += x.beyond * dt;
            self.unwalked_s += dt;
            self.carried_s += dt;
        }
    }

    /// Zero-rate periods agree on a bias in motion `offset_dps` away from
    /// what the estimate predicts, beyond what its uncertainty allows: the
    /// prior was wrong (a unit beyond it), as `check_innovation`
    /// finds a confidently wrong estimate. The offset's variance is widened
    /// by its square, as if it had been that wide over all the motion the
    /// heading still carries: the heading's covariance with the offset and
    /// its variance grow with it, so the periods that follow are learnt
    /// and correct that motion too, and the heading's std says so until
    /// they have.
    ///
    /// Only while no zero-rate period has been used (it is the prior that
    /// was wrong), so once, and never with the offset at its safety limit:
    /// periods beyond an estimate that has learnt are not a prior's error
    /// but a bias the model cannot follow (a vibration it cannot see, the
    /// vibration stage off, a bias beyond `refine_max_dps`), and widening
    /// then would rotate the heading by the period's residual times all
    /// the motion it carries. Returns whether it widened (otherwise the
    /// caller counts the discrepancy in the heading's std).
    pub fn beyond_prior(&mut self, offset_dps: f64) -> bool {
        let at_limit = (self.theta[K] + self.theta[D]).abs() >= nonneg(self.cfg.refine_max_dps);
        if !(self.cfg.enabled && self.cfg.refine_online && offset_dps.is_finite())
            || self.reopened
            || self.zero_rate_used > 0
            || at_limit
        {
            return false;
        }
        self.reopened = true;
        self.fold();
        let w2 = offset_dps * offset_dps;
        let t = self.carried_s;
        self.p[K][K] += w2;
        self.p0[K][K] += w2;
        self.heading_cov[K] += w2 * t;
        self.heading_var += w2 * t * t;
        true
    }

    /// Drift elimination pulled the heading `fraction` of the way to its
    /// reference: that share of what the state's error had put into it is
    /// gone.
    pub fn heading_pulled(&mut self, fraction: f64) {
        self.fold();
        let keep = (1.0 - fraction).clamp(0.0, 1.0);
        for c in &mut self.heading_cov {
            *c *= keep;
        }
        self.heading_var *= keep * keep;
        self.carried_s *= keep;
    }

    /// The safety limits of the online state.
    fn limit(&mut self) {
        let m = nonneg(self.cfg.refine_max_dps);
        let total = self.theta[K] + self.theta[D];
        if total.abs() > m {
            // Keep the sum within the limit; the drift gives way first.
            self.theta[D] = total.clamp(-m, m) - self.theta[K];
            if self.theta[K].abs() > m {
                self.theta[K] = self.theta[K].clamp(-m, m);
                self.theta[D] = 0.0;
            }
        }
        self.theta[V] = self.theta[V].clamp(-m, m);
        self.theta[E] = self.theta[E].clamp(-m, m);
        let ms = nonneg(self.cfg.refine_max_scale);
        self.theta[S] = self.theta[S].clamp(-ms, ms);
    }

    /// The random walks of the online state over `t` s of motion.
    fn walk(&mut self, t: f64) {
        self.fold();
        for p in [&mut self.p, &mut self.p0] {
            p[K][K] += nonneg(self.cfg.refine_offset_walk).powi(2) * t;
            p[D][D] += nonneg(self.cfg.refine_drift_walk).powi(2) * t;
            p[S][S] += nonneg(self.cfg.refine_scale_walk).powi(2) * t;
            p[V][V] += nonneg(self.cfg.refine_offset_walk).powi(2) * t;
            if self.band.is_some() {
                p[E][E] += nonneg(self.cfg.refine_offset_walk).powi(2) * t;
            }
        }
    }

    /// Online refinement: drift elimination removed `correction_deg` of
    /// heading error accumulated over `moving_s` seconds of motion in which
    /// the robot turned `turned_deg` (signed) and the relative vibration
    /// regressor summed to `vibration_s` (its integral over the motion, s).
    ///
    /// The error e = -correction is what is left after the current estimate
    /// (it was applied over the whole interval): e = (d_offset + d_drift) x
    /// T + d_scale x A + d_slope x vibration_s, so e itself is the
    /// innovation and the update is one Kalman step, with measurement noise
    /// from the gyro's angle random walk over T and a floor for what drift
    /// elimination leaves behind.
    pub fn refine(
        &mut self,
        correction_deg: f64,
        moving_s: f64,
        turned_deg: f64,
        vibration_s: f64,
    ) {
        let usable = correction_deg.is_finite()
            && moving_s.is_finite()
            && turned_deg.is_finite()
            && vibration_s.is_finite();
        if !(self.cfg.enabled && self.cfg.refine_online && usable) {
            return;
        }
        let t = moving_s.max(0.0);
        // Whatever happens to this correction, the truth may have moved.
        self.unwalked_s = 0.0;
        self.walk(t);
        if t < 1.0 {
            return;
        }
        let mut r = nonneg(self.cfg.refine_floor_deg).powi(2)
            + nonneg(self.cfg.refine_arw_deg_per_sqrt_s).powi(2) * t;
        // The vibration slope is left to the zero-rate periods: a pull's
        // error spreads over minutes of changing floors, and a wrong snap
        // put into the slope multiplies wherever the vibration is high.
        let _ = vibration_s;
        // With zero-rate periods on, they measure the bias in motion (every
        // straight run a pull happens on is one): a pull teaches only the
        // scale, and the offset's own uncertainty over the interval is
        // noise to it, so that an offset error is not taken for a scale
        // error (nor a short pull for proof of a small offset).
        let x = if self.cfg.zero_rate {
            r += (self.online_std().0 * t).powi(2);
            [0.0, 0.0, turned_deg, 0.0, 0.0]
        } else {
            [t, t, turned_deg, 0.0, 0.0]
        };
        if self.update(x, -correction_deg, r, false).is_none() {
            self.rejected += 1;
        }
    }

    /// A zero-rate period in motion (motors running, yaw quiet: a pause with
    /// the fan on, an idle stop, a straight run) measured the bias in motion
    /// directly: its mean residual rate is what the estimate misses, at the
    /// period's vibration. Returns, when the measurement was used, the
    /// change of the online offset at that vibration and the heading error
    /// the past motion carries by what the estimate now knows.
    ///
    /// The measurement noise is the mean's own (from the rate noise) plus
    /// `zero_rate_path_dps`: how far the robot's true yaw rate over such a
    /// period is from 0 (steering weave, a slight curve).
    pub fn zero_rate(&mut self, z: &ZeroRateMeasurement) -> Option<ZeroRateUpdate> {
        let usable = z.residual_dps.is_finite()
            && z.noise_var.is_finite()
            && z.vibration.is_finite()
            && z.duration_s.is_finite();
        if !(self.cfg.enabled && self.cfg.refine_online && self.cfg.zero_rate && usable) {
            return None;
        }
        let unwalked = std::mem::take(&mut self.unwalked_s);
        self.walk(z.duration_s.max(unwalked).max(0.0));
        if self.vibration_ref.is_none() && z.vibration > 0.0 {
            self.vibration_ref = Some(z.vibration);
        }
        let before = self.online_offset_at(z.vibration);
        let x = self.regressors(z.vibration).row(1.0);
        let explained = self.variance_along(x) + nonneg(z.noise_var);
        let path = self.zero_rate_path();
        if let Some(last) = self.last_path
            && last != path
            && self.zero_rate_used > 0
        {
            let noise = nonneg(z.noise_var);
            self.rescale((noise + path * path) / (noise + last * last));
        }
        self.last_path = Some(path);
        let r = nonneg(z.noise_var) + path * path;
        let excess = z.residual_dps * z.residual_dps - explained;
        if excess.is_finite() {
            self.path_excess[self.path_n % PATH_WINDOW] = excess;
            self.path_n += 1;
        }
        self.check_innovation(x, z.residual_dps, r);
        let res = self.update(x, z.residual_dps, r, true);
        match res {
            Some(heading_error_deg) => {
                self.zero_rate_used += 1;
                Some(ZeroRateUpdate {
                    offset_change_dps: self.online_offset_at(z.vibration) - before,
                    heading_error_deg,
                })
            }
            None => {
                self.zero_rate_rejected += 1;
                None
            }
        }
    }

    /// Adds one zero-rate innovation `e` (measurement `x`, noise `r`) to
    /// the block; a full block whose mean is beyond what the estimate's
    /// uncertainty and the noise explain widens the offset's uncertainty by
    /// that mean (the estimate was confidently wrong: it must learn again,
    /// and the heading's std must say so) and is reported.
    fn check_innovation(&mut self, x: [f64; N], e: f64, r: f64) {
        let s = self.variance_along(x) + r;
        if !(s.is_finite() && e.is_finite()) {
            return;
        }
        self.innovation_sum += e;
        self.innovation_var += s;
        self.innovation_n += 1;
        if self.innovation_n < INNOVATION_MIN {
            return;
        }
        let n = self.innovation_n as f64;
        let found = self.innovation_sum.abs() > INNOVATION_SIGMA * self.innovation_var.sqrt();
        if found {
            let mean = self.innovation_sum / n;
            self.p[K][K] += mean * mean;
            self.p0[K][K] += mean * mean;
            self.discrepancy = Some(mean.abs());
        } else if self.innovation_n < INNOVATION_BLOCK {
            return;
        }
        self.innovation_sum = 0.0;
        self.innovation_var = 0.0;
        self.innovation_n = 0;
    }

    /// The mean zero-rate innovation of the last block, deg/s, when the
    /// estimate's uncertainty could not explain it (once).
    pub fn take_discrepancy(&mut self) -> Option<f64> {
        self.discrepancy.take()
    }

    /// A still period of `still_s` seconds ended: if long enough it measured
    /// the bias, drift included, so the drift learnt in motion is dropped.
    pub fn still_measured(&mut self, still_s: f64) {
        if still_s >= self.cfg.refine_still_s {
            self.fold();
            self.heading_cov[D] = 0.0;
            self.theta[D] = 0.0;
            for i in 0..N {
                self.p[D][i] = 0.0;
                self.p[i][D] = 0.0;
                self.p0[D][i] = 0.0;
                self.p0[i][D] = 0.0;
            }
        }
    }

    /// Factor the yaw rate is multiplied by in motion (online scale).
    pub fn scale_factor(&self) -> f64 {
        if self.cfg.enabled {
            1.0 - self.theta[S]
        } else {
            1.0
        }
    }

    /// The online part of the offset (motion offset and drift) at the
    /// reference vibration, deg/s.
    pub fn online_offset(&self) -> f64 {
        self.theta[K] + self.theta[D]
    }

    /// The online bias in motion proper, without the drift learnt in
    /// motion: the offset (deg/s) and the slopes (deg/s per unit of each
    /// regressor).
    pub fn online_motion_terms(&self) -> (f64, Regressors) {
        (
            self.theta[K],
            Regressors {
                vibration: self.theta[V],
                beyond: self.theta[E],
            },
        )
    }

    /// The online part of the offset at a vibration, deg/s.
    pub fn online_offset_at(&self, vibration: f64) -> f64 {
        self.online_offset_with(self.regressors(vibration))
    }

    /// The online part of the offset at the slopes' regressors `x`, deg/s.
    fn online_offset_with(&self, x: Regressors) -> f64 {
        self.online_offset() + self.theta[V] * x.vibration + self.theta[E] * x.beyond
    }

    /// Standard deviations of the online (offset deg/s, scale fraction).
    pub fn online_std(&self) -> (f64, f64) {
        let off = self.p[K][K] + self.p[D][D] + 2.0 * self.p[K][D];
        (off.max(0.0).sqrt(), self.p[S][S].max(0.0).sqrt())
    }

    /// Standard deviation of the bias in motion at a vibration, deg/s: the
    /// online state's (beyond a table's vibration span its slope E's
    /// prior holds what the table cannot say there).
    pub fn online_std_at(&self, vibration: f64) -> f64 {
        let x = self.regressors(vibration).row(1.0);
        self.variance_along(x).max(0.0).sqrt()
    }

    /// Standard deviation of the heading error the online state's error
    /// leaves over a span of motion, deg: `s` seconds moved and `x` the
    /// slopes' regressors integrated over them (offset, drift and slopes
    /// with their covariances, as [`Self::online_std_at`] for one
    /// vibration).
    pub fn std_along_motion(&self, s: f64, x: Regressors) -> f64 {
        self.variance_along(x.row(s)).max(0.0).sqrt()
    }

    /// Variance of `x . theta` under the online state's covariance.
    fn variance_along(&self, x: [f64; N]) -> f64 {
        let mut v = 0.0;
        for i in 0..N {
            for j in 0..N {
                v += x[i] * self.p[i][j] * x[j];
            }
        }
        v
    }

    /// Corrections ignored so far as beyond the innovation gate.
    pub fn rejected(&self) -> usize {
        self.rejected
    }

    /// Zero-rate periods used, and ignored as beyond the gate.
    pub fn zero_rate_counts(&self) -> (usize, usize) {
        (self.zero_rate_used, self.zero_rate_rejected)
    }
}

/// `P x` and the innovation variance `x P x + r` of a measurement along
/// `x`; `None` when that is not positive and finite.
fn gain(p: &[[f64; N]; N], x: [f64; N], r: f64) -> Option<([f64; N], f64)> {
    let mut px = [0.0; N];
    for (i, v) in px.iter_mut().enumerate() {
        *v = (0..N).map(|j| p[i][j] * x[j]).sum();
    }
    let s = (0..N).map(|i| x[i] * px[i]).sum::<f64>() + r;
    (s > 0.0 && s.is_finite()).then_some((px, s))
}

/// The Kalman covariance update `P - (P x)(P x)^T / s`: symmetric by
/// construction.
fn downdate(p: &mut [[f64; N]; N], px: &[f64; N], s: f64) {
    for i in 0..N {
        for j in 0..N {
            p[i][j] -= px[i] * px[j] / s;
        }
        // Rounding must not make a variance negative.
        p[i][i] = p[i][i].max(0.0);
    }
}

/// The inverse of `m` restricted to the rows and columns `idx` (zero
/// elsewhere); `None` when singular.
fn invert(m: &[[f64; N]; N], idx: &[usize]) -> Option<[[f64; N]; N]> {
    let n = idx.len();
    let inv = nalgebra::DMatrix::from_fn(n, n, |r, c| m[idx[r]][idx[c]]).try_inverse()?;
    if inv.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let mut out = [[0.0; N]; N];
    for (r, &i) in idx.iter().enumerate() {
        for (c, &j) in idx.iter().enumerate() {
            out[i][j] = inv[(r, c)];
        }
    }
    Some(out)
}

/// A configured deviation: negative or NaN counts as 0.
fn nonneg(v: f64) -> f64 {
    if v > 0.0 { v } else { 0.0 }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(vibration: f64, temperature_c: f64, offset_dps: f64) -> MotionBiasPoint {
        MotionBiasPoint {
            vibration,
            temperature_c,
            offset_dps,
        }
    }

    #[test]
    fn without_calibration_the_offset_is_zero() {
        let m = MotionBias::new(MotionBiasConfig::default(), &[]);
        assert_eq!(m.offset(3.0, 2.0), 0.0);
    }

    #[test]
    fn offset_is_interpolated_in_vibration_and_clamped_outside() {
        let m = MotionBias::new(
            MotionBiasConfig::default(),
            &[p(1.0, 0.0, -0.2), p(3.0, 0.0, -0.6)],
        );
        assert!((m.offset(0.0, 2.0) + 0.4).abs() < 1e-12);
        assert_eq!(m.offset(0.0, 0.0), -0.2);
        assert_eq!(m.offset(9.0, 10.0), -0.6);
    }

    #[test]
    fn offset_is_interpolated_between_temperatures() {
        let pts = [p(1.0, 0.0, -0.2), p(1.0, 10.0, -0.4), p(3.0, 10.0, -0.8)];
        let m = MotionBias::new(MotionBiasConfig::default(), &pts);
        // At 5 degC and vibration 3: halfway between -0.2 (clamped) and -0.8.
        assert!((m.offset(5.0, 3.0) + 0.5).abs() < 1e-12);
    }

    #[test]
    fn switched_off_the_offset_is_zero() {
        let cfg = MotionBiasConfig {
            enabled: false,
            ..MotionBiasConfig::default()
        };
        let m = MotionBias::new(cfg, &[p(1.0, 0.0, -0.2)]);
        assert_eq!(m.offset(0.0, 1.0), 0.0);
    }

    /// One interval between pulled runs on a unit whose true rate offset
    /// (still drift included) is `k` deg/s and z scale error `sc`: the
    /// heading error left after the current estimate, corrected.
    fn interval(m: &mut MotionBias, k: f64, sc: f64, t: f64, a: f64) {
        let e = (k - m.online_offset()) * t + (sc - (1.0 - m.scale_factor())) * a;
        m.refine(-e, t, a, 0.0);
    }

    /// A learner with a small prior (what a calibration leaves to learn)
    /// and no vibration slope: the drift-elimination refinement alone (no
    /// zero-rate periods, so the pulls teach the offset too).
    fn learning() -> MotionBias {
        let cfg = MotionBiasConfig {
            uncalibrated_prior_dps: 0.04,
            uncalibrated_vibration_prior_dps: 0.0,
            zero_rate: false,
            ..MotionBiasConfig::default()
        };
        MotionBias::new(cfg, &[])
    }

    #[test]
    fn with_zero_rate_periods_a_pull_teaches_only_the_scale() {
        let mut m = MotionBias::new(MotionBiasConfig::default(), &[]);
        let (k0, _) = m.online_std();
        // 3 deg pulled after 20 s straight and no turn: an offset, which
        // the zero-rate periods measure; the pull leaves it alone.
        m.refine(-3.0, 20.0, 0.0, 0.0);
        assert_eq!(m.online_offset(), 0.0);
        assert!(m.online_std().0 >= k0);
        // After a U-turn the pull moves the scale, weighed against what the
        // offset's uncertainty could explain over the interval.
        m.refine(-3.6, 20.0, 180.0, 0.0);
        let learnt = 1.0 - m.scale_factor();
        assert!(learnt > 0.0 && learnt < 0.02, "{learnt}");
        assert_eq!(m.online_offset(), 0.0);
    }

    #[test]
    fn a_confidently_wrong_calibration_is_found_out_and_learnt_again() {
        // The table says -0.5 with a stated error of 0.01; the robot's bias
        // in motion on this floor is 0.45 higher.
        let pts = [p(1.0, 0.0, -0.5)];
        let mut m =
            MotionBias::new(MotionBiasConfig::default(), &pts).with_calibrated_std(Some(0.01));
        let mut found = 0;
        for _ in 0..30 {
            let e = 0.45 - m.online_offset_at(1.0);
            m.zero_rate(&zr(e, 1.0));
            found += m.take_discrepancy().is_some() as usize;
        }
        assert!(found >= 1);
        assert!(
            (m.online_offset_at(1.0) - 0.45).abs() < 0.1,
            "{}",
            m.online_offset_at(1.0)
        );
        // A right calibration is left alone.
        let mut m =
            MotionBias::new(MotionBiasConfig::default(), &pts).with_calibrated_std(Some(0.01));
        for i in 0..30 {
            let e = if i % 2 == 0 { 0.2 } else { -0.2 };
            m.zero_rate(&zr(e, 1.0));
            assert!(m.take_discrepancy().is_none());
        }
    }

    #[test]
    fn a_calibration_that_states_its_error_starts_the_offset_from_it() {
        let pts = [p(1.0, 0.0, -0.5)];
        let m = MotionBias::new(MotionBiasConfig::default(), &pts).with_calibrated_std(Some(0.01));
        let want = 0.01f64.hypot(CALIBRATION_WANDER_DPS);
        assert!(
            (m.online_std().0 - want).abs() < 1e-12,
            "{:?}",
            m.online_std()
        );
        // Without a table the statement means nothing.
        let m = MotionBias::new(MotionBiasConfig::default(), &[]).with_calibrated_std(Some(0.01));
        let prior = MotionBiasConfig::default().uncalibrated_prior_dps;
        assert!((m.online_std().0 - prior).abs() < 1e-12);
    }

    fn zr(residual_dps: f64, vibration: f64) -> ZeroRateMeasurement {
        ZeroRateMeasurement {
            residual_dps,
            noise_var: 0.05f64.powi(2),
            vibration,
            duration_s: 0.3,
        }
    }

    /// Zero-rate periods of a unit whose bias in motion is `k + kv x
    /// (vibration / 2 - 1)`, each measured against the current estimate.
    fn zero_rate_periods(m: &mut MotionBias, k: f64, kv: f64, vibs: &[f64]) {
        for &v in vibs {
            let truth = k + kv * (v / vibs[0] - 1.0);
            m.zero_rate(&zr(truth - m.online_offset_at(v), v));
        }
    }

    #[test]
    fn zero_rate_periods_learn_a_motion_bias_of_a_degree_per_second_without_a_calibration() {
        for k in [-1.0, -0.3, 0.63, 1.0] {
            let mut m = MotionBias::new(MotionBiasConfig::default(), &[]);
            // The first period alone takes most of it (the prior is wide) ...
            zero_rate_periods(&mut m, k, 0.0, &[2.0]);
            assert!(
                (m.online_offset() - k).abs() < 0.25 * k.abs(),
                "{k}: {}",
                m.online_offset()
            );
            // ... and sixty pauses pin it to the noise of their means.
            zero_rate_periods(&mut m, k, 0.0, &[2.0; 60]);
            assert!(
                (m.online_offset() - k).abs() < 0.01,
                "{k}: {}",
                m.online_offset()
            );
            assert_eq!(m.zero_rate_counts(), (61, 0));
            // The stated uncertainty is what the path allowance leaves.
            // The periods agree exactly: the allowance fell to its floor.
            assert_eq!(m.zero_rate_path(), 0.05);
            let sd = m.online_std_at(2.0);
            assert!(
                sd > 0.05f64.hypot(0.05) / 61f64.sqrt() * 0.9 && sd < 0.1,
                "{sd}"
            );
        }
    }

    /// A robot whose bias in motion is `k` turns for `turn_s` between
    /// zero-rate periods whose means scatter by `noise` (a fixed pattern):
    /// the heading error the motion leaves, with the heading corrected by
    /// what each period says the past motion carries (`retro`) or only the
    /// segment since the last period by the estimate's change (the lock-in
    /// of each segment).
    fn heading_left(k: f64, noise: &[f64], turn_s: f64, retro: bool) -> f64 {
        let mut m = MotionBias::new(MotionBiasConfig::default(), &[]);
        let mut h = 0.0;
        for &n in noise {
            let used = m.online_offset_at(2.0);
            for _ in 0..(turn_s * 100.0) as usize {
                m.moving(0.01, Regressors::default());
                h += (k - used) * 0.01;
            }
            let u = m.zero_rate(&zr(k - used + n, 2.0)).expect("used");
            h -= if retro {
                u.heading_error_deg
            } else {
                u.offset_change_dps * turn_s
            };
        }
        h
    }

    #[test]
    fn periods_beyond_the_prior_widen_it_once_and_the_motion_before_is_corrected() {
        // No calibration (prior 0.8 deg/s) and a unit at 2.2 deg/s: 100 s
        // of motion carry 220 deg before the first period.
        let run = |widen: bool| {
            let mut m = MotionBias::new(MotionBiasConfig::default(), &[]);
            m.moving(100.0, Regressors::default());
            if widen {
                assert!(m.beyond_prior(2.2));
                // The heading's std says what the motion carries.
                assert!(m.heading_std() > 220.0, "{}", m.heading_std());
            }
            let u = m.zero_rate(&zr(2.2, 2.0)).expect("used");
            (220.0 - u.heading_error_deg, m)
        };
        let (left_prior, _) = run(false);
        let (left, mut m) = run(true);
        assert!(left_prior > 20.0, "{left_prior}");
        assert!(left.abs() < 5.0, "{left}");
        assert!(
            (m.online_offset() - 2.2).abs() < 0.05,
            "{}",
            m.online_offset()
        );
        // Once only, before any period is used: a finding after that is
        // the caller's to count.
        assert!(!m.beyond_prior(2.2));
        let mut capped = MotionBias::new(MotionBiasConfig::default(), &[]);
        for _ in 0..20 {
            capped.moving(5.0, Regressors::default());
            let r = 7.0 - capped.online_offset_at(2.0);
            capped.zero_rate(&zr(r, 2.0));
        }
        assert_eq!(
            capped.online_offset(),
            MotionBiasConfig::default().refine_max_dps
        );
        assert!(!capped.beyond_prior(1.5));
    }

    #[test]
    fn each_period_corrects_all_the_past_motion_by_what_the_estimate_learnt() {
        // The first period takes most of the bias but not all of it (its
        // noise and path allowance weigh against the prior): the first
        // segments carry what the early estimates missed, for good, unless
        // each later period corrects them too.
        let exact = [0.0; 40];
        for k in [-1.0, 0.6] {
            let retro = heading_left(k, &exact, 4.0, true);
            let locked = heading_left(k, &exact, 4.0, false);
            // (Not all of it: the model lets the bias walk, so the oldest
            // motion's bias is not quite today's.)
            assert!(locked.abs() > 1.5 * k.abs(), "{k}: {locked}");
            assert!(
                retro.abs() < 0.35 * locked.abs(),
                "{k}: {retro} vs {locked}"
            );
        }
        // With noisy periods the final estimate's error, over all the motion,
        // is what is left: less than what each segment locks in of its own
        // estimate's error.
        let noise: Vec<f64> = (0..60)
            .map(|i| 0.1 * ((i * 7 % 11) as f64 - 5.0) / 5.0)
            .collect();
        let retro = heading_left(0.5, &noise, 4.0, true);
        let locked = heading_left(0.5, &noise, 4.0, false);
        assert!(retro.abs() < locked.abs(), "{retro} vs {locked}");
    }

    #[test]
    fn a_pull_leaves_the_heading_less_to_correct() {
        let mut m = MotionBias::new(MotionBiasConfig::default(), &[]);
        for _ in 0..1000 {
            m.moving(0.01, Regressors::default());
        }
        let mut pulled = m.clone();
        pulled.heading_pulled(1.0);
        let a = m.zero_rate(&zr(0.5, 2.0)).unwrap();
        let b = pulled.zero_rate(&zr(0.5, 2.0)).unwrap();
        // 10 s at the first estimate's change.
        assert!(
            (a.heading_error_deg - 10.0 * a.offset_change_dps).abs() < 0.05,
            "{a:?}"
        );
        // Drift elimination took the whole heading error: nothing is left.
        assert!(b.heading_error_deg.abs() < 1e-9, "{b:?}");
        assert_eq!(a.offset_change_dps, b.offset_change_dps);
    }

    #[test]
    fn the_heading_std_is_what_the_periods_have_not_taken_out_of_the_motion() {
        let mut m = MotionBias::new(MotionBiasConfig::default(), &[]);
        assert_eq!(m.heading_std(), 0.0);
        for _ in 0..1000 {
            m.moving(0.01, Regressors::default());
        }
        // 10 s at the uncalibrated prior, 0.8 deg/s.
        assert!((m.heading_std() - 8.0).abs() < 1e-9, "{}", m.heading_std());
        // A period measures the bias in motion to about its noise and path
        // allowance (0.3 deg/s until they are learnt): the heading's share
        // of it is corrected and its std falls with it, to that times 10 s.
        m.zero_rate(&zr(0.5, 2.0)).unwrap();
        let after = m.heading_std();
        let sd = m.online_std_at(2.0);
        assert!(
            after < 0.5 * 8.0 && (after - 10.0 * sd).abs() < 0.1 * after,
            "{after} {sd}"
        );
        // More motion at the better estimate adds less than before.
        for _ in 0..1000 {
            m.moving(0.01, Regressors::default());
        }
        let later = m.heading_std();
        assert!(later < after + 10.0 * 0.7 * 0.5, "{later}");
        // A pull that takes the whole heading error takes its std too.
        m.heading_pulled(1.0);
        assert_eq!(m.heading_std(), 0.0);
        // Switched off, the stage says nothing.
        let cfg = MotionBiasConfig {
            enabled: false,
            ..MotionBiasConfig::default()
        };
        let mut off = MotionBias::new(cfg, &[]);
        off.moving(10.0, Regressors::default());
        assert_eq!(off.heading_std(), 0.0);
    }

    #[test]
    fn a_narrower_path_allowance_learnt_later_does_not_make_the_next_period_jump() {
        // Sixteen exact periods at the configured allowance (0.3 deg/s),
        // then it is learnt (the floor, 0.05): the periods so far are worth
        // that much more, so one more period moves the estimate by about its
        // share among 17, not by what a prior inflated by the wide allowance
        // would give it.
        let mut m = MotionBias::new(MotionBiasConfig::default(), &[]);
        zero_rate_periods(&mut m, 0.4, 0.0, &[2.0; 16]);
        assert_eq!(m.zero_rate_path(), 0.05);
        let before = m.online_offset();
        m.zero_rate(&zr(0.4 - before + 0.1, 2.0));
        let moved = m.online_offset() - before;
        assert!(moved > 0.0 && moved < 0.1 * 2.0 / 17.0, "{moved}");
        // Its std says as much: about the allowance and noise over 17.
        let sd = m.online_std_at(2.0);
        assert!(sd < 2.0 * 0.05f64.hypot(0.05) / 17f64.sqrt(), "{sd}");
    }

    /// Periods whose residuals scatter by `path` beyond their own noise
    /// (0.05) about a bias in motion of 0.4 deg/s.
    fn scattered(path: f64) -> MotionBias {
        use rand::{Rng, SeedableRng};
        let mut r = rand_pcg::Pcg64::seed_from_u64(7);
        let mut g = || -> f64 { (0..12).map(|_| r.random::<f64>()).sum::<f64>() - 6.0 };
        let mut m = MotionBias::new(MotionBiasConfig::default(), &[]);
        for _ in 0..200 {
            let truth = 0.4 + path * g() + 0.05 * g();
            m.zero_rate(&zr(truth - m.online_offset_at(2.0), 2.0));
        }
        m
    }

    #[test]
    fn an_earlier_runs_estimate_starts_the_online_offset_without_a_table() {
        let earlier = Some(MotionBiasPrior {
            offset_dps: -0.6,
            std_dps: 0.05,
        });
        let m = MotionBias::new(MotionBiasConfig::default(), &[]).with_persisted(earlier);
        assert_eq!(m.online_offset(), -0.6);
        assert_eq!(m.persistable(), (-0.6, 0.05));
        // A table in force, or nothing accepted, keeps the prior.
        let pt = MotionBiasPoint {
            vibration: 1.0,
            temperature_c: 0.0,
            offset_dps: -0.5,
        };
        let t = MotionBias::new(MotionBiasConfig::default(), &[pt]).with_persisted(earlier);
        assert_eq!(t.online_offset(), 0.0);
        let n = MotionBias::new(MotionBiasConfig::default(), &[]).with_persisted(None);
        assert_eq!(n.online_offset(), 0.0);
        assert_eq!(
            n.persistable().1,
            MotionBiasConfig::default().uncalibrated_prior_dps
        );
    }

    #[test]
    fn a_table_is_uncertain_beyond_its_vibration_span_only_and_learns_there() {
        let pt = |v: f64| MotionBiasPoint {
            vibration: v,
            temperature_c: 0.0,
            offset_dps: -0.8,
        };
        let mut m = MotionBias::new(MotionBiasConfig::default(), &[pt(10.0), pt(12.0)]);
        // Inside the span and its margin (8 to 15): slope E does not act.
        for v in [8.0, 10.0, 11.0, 15.0] {
            assert_eq!(m.beyond_regressor(v), 0.0, "{v}");
        }
        let inside = |m: &MotionBias, v: f64| {
            let x = [1.0, 1.0, 0.0, m.vibration_regressor(v), 0.0];
            m.variance_along(x).sqrt()
        };
        // Half way down to no vibration below the margin's end (8): half
        // the offset's 0.8 per unit of the regressor, times 0.5 = 0.2
        // deg/s, on top of the rest of the online state's.
        assert_eq!(m.beyond_regressor(4.0), -0.5);
        assert!((m.online_std_at(4.0) - inside(&m, 4.0).hypot(0.2)).abs() < 1e-12);
        // Twice the top of the margin (15): 0.4 x 1.0.
        assert!((m.online_std_at(30.0) - inside(&m, 30.0).hypot(0.4)).abs() < 1e-12);
        // Without a table the priors cover it.
        let u = MotionBias::new(MotionBiasConfig::default(), &[]);
        assert_eq!(u.beyond_regressor(4.0), 0.0);
        // The unit's bias is flat within the span and halves below it:
        // zero-rate periods at vibration 4 and inside the span learn that,
        // and its std there shrinks.
        let truth = |v: f64| if v < 8.0 { -0.4 } else { -0.8 };
        let before = m.online_std_at(4.0);
        for i in 0..40 {
            let v = if i % 2 == 0 { 11.0 } else { 4.0 };
            let residual = truth(v) - (m.table(0.0, v) + m.online_offset_at(v));
            m.zero_rate(&ZeroRateMeasurement {
                residual_dps: residual,
                noise_var: 0.03f64.powi(2),
                vibration: v,
                duration_s: 0.3,
            });
        }
        let at4 = m.table(0.0, 4.0) + m.online_offset_at(4.0);
        assert!((at4 - truth(4.0)).abs() < 0.05, "{at4}");
        let at11 = m.table(0.0, 11.0) + m.online_offset_at(11.0);
        assert!((at11 - truth(11.0)).abs() < 0.05, "{at11}");
        assert!(
            m.online_std_at(4.0) < 0.5 * before,
            "{}",
            m.online_std_at(4.0)
        );
    }

    #[test]
    fn a_table_of_one_level_leaves_its_ambiguity_to_the_online_slope_which_periods_learn() {
        let pt = MotionBiasPoint {
            vibration: 12.0,
            temperature_c: 0.0,
            offset_dps: -0.8,
        };
        let cfg = MotionBiasConfig::default();
        let mut m = MotionBias::new(cfg.clone(), std::slice::from_ref(&pt));
        // The slope V's prior holds it, half the table's offset per unit of
        // relative vibration beside the calibrated prior's own; slope E
        // does not act.
        assert_eq!(m.beyond_regressor(4.0), 0.0);
        let prior_k = cfg.refine_prior_dps;
        let prior_v = (0.5 * prior_k).hypot(0.4);
        assert!((m.online_std_at(12.0) - prior_k).abs() < 1e-12);
        let x4: f64 = 4.0 / 12.0 - 1.0;
        let at4 = prior_k.hypot(x4 * prior_v);
        assert!((m.online_std_at(4.0) - at4).abs() < 1e-12);
        // The unit rectifies: -0.8 x 4 / 12 at vibration 4. Zero-rate
        // periods at both levels read what the table and the online state
        // miss there, and the state learns it.
        let truth = |v: f64| -0.8 * v / 12.0;
        for i in 0..40 {
            let v = if i % 2 == 0 { 12.0 } else { 4.0 };
            let residual = truth(v) - (m.table(0.0, v) + m.online_offset_at(v));
            let z = ZeroRateMeasurement {
                residual_dps: residual,
                noise_var: 0.03f64.powi(2),
                vibration: v,
                duration_s: 0.3,
            };
            m.zero_rate(&z);
        }
        let learnt4 = m.table(0.0, 4.0) + m.online_offset_at(4.0);
        assert!((learnt4 - truth(4.0)).abs() < 0.05, "{learnt4}");
        let learnt12 = m.table(0.0, 12.0) + m.online_offset_at(12.0);
        assert!((learnt12 - truth(12.0)).abs() < 0.05, "{learnt12}");
        assert!(m.online_std_at(4.0) < 0.5 * at4, "{}", m.online_std_at(4.0));
        // A table of two levels leaves it to slope E, beyond its span.
        let other = MotionBiasPoint {
            vibration: 14.0,
            ..pt.clone()
        };
        let two = MotionBias::new(cfg, &[pt, other]);
        assert!(two.beyond_regressor(4.0) < 0.0);
    }

    #[test]
    fn the_path_allowance_is_learnt_from_how_the_periods_scatter() {
        // Until 16 periods are in: the configured allowance.
        let m = MotionBias::new(MotionBiasConfig::default(), &[]);
        assert_eq!(m.zero_rate_path(), 0.3);
        // Pauses between turns in place scatter by their noise alone: the floor.
        assert_eq!(scattered(0.0).zero_rate_path(), 0.05);
        // A weave of 0.15 deg/s is found (within the 35 % a window of 16
        // allows), and its estimate is as good as that scatter permits.
        let m = scattered(0.15);
        let p = m.zero_rate_path();
        assert!(p > 0.15 * 0.6 && p < 0.15 * 1.4, "{p}");
        assert!(
            (m.online_offset() - 0.4).abs() < 4.0 * 0.16 / 200f64.sqrt(),
            "{}",
            m.online_offset()
        );
        // A weave beyond the configured allowance is held at it.
        assert_eq!(scattered(1.0).zero_rate_path(), 0.3);
    }

    #[test]
    fn zero_rate_periods_at_several_vibrations_separate_the_slope() {
        let mut m = MotionBias::new(MotionBiasConfig::default(), &[]);
        let vibs: Vec<f64> = (0..80).map(|i| [2.0, 1.0, 3.5, 2.5][i % 4]).collect();
        zero_rate_periods(&mut m, 0.8, 0.6, &vibs);
        for v in [1.0, 2.0, 3.5] {
            let truth = 0.8 + 0.6 * (v / 2.0 - 1.0);
            let got = m.online_offset_at(v);
            assert!((got - truth).abs() < 0.03, "at {v}: {got} vs {truth}");
        }
    }

    #[test]
    fn the_early_allowance_is_the_calibrated_one_under_a_table() {
        let table = [p(1.0, 0.0, -0.6)];
        let cfg = MotionBiasConfig::default();
        assert_eq!(MotionBias::new(cfg.clone(), &[]).zero_rate_path(), 0.3);
        assert_eq!(MotionBias::new(cfg.clone(), &table).zero_rate_path(), 0.1);
        // Never above the configured upper bound.
        let narrow = MotionBiasConfig {
            zero_rate_path_dps: 0.05,
            ..cfg
        };
        assert_eq!(MotionBias::new(narrow, &table).zero_rate_path(), 0.05);
    }

    #[test]
    fn under_a_table_periods_that_scatter_widen_the_early_allowance_from_the_fourth() {
        // A weave of +-0.4 deg/s (a room's straight runs) against the
        // table's 0.1: from PATH_EARLY periods on their own spread, at most
        // the configured bound.
        let table = [p(1.0, 0.0, -0.6)];
        let mut m = MotionBias::new(MotionBiasConfig::default(), &table);
        for i in 0..PATH_EARLY {
            assert_eq!(m.zero_rate_path(), 0.1, "after {i}");
            let weave = if i % 2 == 0 { 0.4 } else { -0.4 };
            m.zero_rate(&zr(weave - m.online_offset_at(1.0), 1.0));
        }
        let widened = m.zero_rate_path();
        assert!(widened > 0.25 && widened <= 0.3, "{widened}");
        // Periods that agree to their noise keep the table's allowance.
        let mut q = MotionBias::new(MotionBiasConfig::default(), &table);
        for _ in 0..PATH_WINDOW - 1 {
            q.zero_rate(&zr(0.0, 1.0));
        }
        assert_eq!(q.zero_rate_path(), 0.1);
    }

    #[test]
    fn with_a_calibration_zero_rate_periods_refine_the_table_a_little() {
        let table = [p(1.0, 0.0, -0.6)];
        // The table is 0.05 deg/s off: one period moves it part of the way
        // (the table's prior, refine_prior_dps = 0.1, against the period's
        // noise and the calibrated early allowance of 0.1), many move it
        // most of the way. With the uncalibrated allowance of 0.3 one period
        // would hardly move it.
        let wide = MotionBiasConfig {
            zero_rate_path_calibrated_dps: 0.3,
            ..MotionBiasConfig::default()
        };
        let mut w = MotionBias::new(wide, &table);
        w.zero_rate(&zr(0.05, 1.0));
        assert!(
            w.online_offset() > 0.0 && w.online_offset() < 0.01,
            "{}",
            w.online_offset()
        );
        let mut m = MotionBias::new(MotionBiasConfig::default(), &table);
        m.zero_rate(&zr(0.05, 1.0));
        assert!(
            m.online_offset() > 0.015 && m.online_offset() < 0.03,
            "{}",
            m.online_offset()
        );
        for _ in 0..200 {
            let left = 0.05 - m.online_offset();
            m.zero_rate(&zr(left, 1.0));
        }
        assert!(
            (m.online_offset() - 0.05).abs() < 0.015,
            "{}",
            m.online_offset()
        );
        assert!((m.offset(0.0, 1.0) - (-0.6 + m.online_offset())).abs() < 1e-12);
    }

    #[test]
    fn zero_rate_periods_switched_off_or_not_finite_teach_nothing() {
        let cfg = MotionBiasConfig {
            zero_rate: false,
            ..MotionBiasConfig::default()
        };
        let mut m = MotionBias::new(cfg, &[]);
        assert_eq!(m.zero_rate(&zr(0.5, 1.0)), None);
        let mut m = MotionBias::new(MotionBiasConfig::default(), &[]);
        assert_eq!(m.zero_rate(&zr(f64::NAN, 1.0)), None);
        assert_eq!(m.zero_rate(&zr(0.5, f64::INFINITY)), None);
        assert_eq!(m.online_offset(), 0.0);
    }

    #[test]
    fn a_zero_rate_period_far_beyond_its_uncertainty_is_ignored() {
        let mut m = MotionBias::new(MotionBiasConfig::default(), &[]);
        zero_rate_periods(&mut m, 0.5, 0.0, &[2.0; 30]);
        let before = m.online_offset();
        // A slow turn of 5 deg/s taken for a pause.
        assert_eq!(m.zero_rate(&zr(5.0, 2.0)), None);
        assert_eq!(m.online_offset(), before);
        assert_eq!(m.zero_rate_counts().1, 1);
    }

    #[test]
    fn with_no_corrections_nothing_changes() {
        let mut m = learning();
        m.still_measured(60.0);
        assert_eq!(m.online_offset(), 0.0);
        assert_eq!(m.scale_factor(), 1.0);
        assert_eq!(m.offset(3.0, 2.0), 0.0);
        // Less than a second of motion measures nothing either.
        m.refine(-5.0, 0.5, 90.0, 0.0);
        assert_eq!((m.online_offset(), m.scale_factor()), (0.0, 1.0));
    }

    #[test]
    fn switched_off_the_refinement_learns_nothing() {
        for cfg in [
            MotionBiasConfig {
                refine_online: false,
                ..MotionBiasConfig::default()
            },
            MotionBiasConfig {
                enabled: false,
                ..MotionBiasConfig::default()
            },
        ] {
            let mut m = MotionBias::new(cfg, &[]);
            m.refine(-1.0, 20.0, 0.0, 0.0);
            m.refine(-3.6, 20.0, 180.0, 0.0);
            assert_eq!(m.online_offset(), 0.0);
            assert_eq!(m.scale_factor(), 1.0);
        }
    }

    #[test]
    fn a_drift_without_turning_is_learnt_as_a_rate_offset_with_its_sign() {
        let mut m = learning();
        // The heading drifted +1 deg in 20 s without turning: the rate reads
        // 0.05 deg/s too high, so a positive offset is subtracted.
        m.refine(-1.0, 20.0, 0.0, 0.0);
        assert!(
            m.online_offset() > 0.03 && m.online_offset() < 0.05,
            "{}",
            m.online_offset()
        );
        assert_eq!(m.scale_factor(), 1.0);
    }

    #[test]
    fn a_scale_error_is_learnt_to_within_15_percent_after_one_u_turn() {
        let mut m = learning();
        interval(&mut m, 0.0, 0.02, 20.0, 180.0);
        let learnt = 1.0 - m.scale_factor();
        assert!((learnt - 0.02).abs() < 0.003, "{learnt}");
        // The U-turn back separates it from an offset.
        interval(&mut m, 0.0, 0.02, 20.0, -180.0);
        let learnt = 1.0 - m.scale_factor();
        assert!((learnt - 0.02).abs() < 0.001, "{learnt}");
        assert!(m.online_offset().abs() < 0.003, "{}", m.online_offset());
        // And the uncertainty has shrunk from the prior's.
        assert!(m.online_std().1 < 0.2 * 0.02, "{:?}", m.online_std());
    }

    #[test]
    fn alternating_turns_separate_a_scale_error_from_an_offset() {
        let mut m = learning();
        // Scale 3 % high and 0.02 deg/s of offset; U-turns alternate.
        for i in 0..40 {
            let a = if i % 2 == 0 { 180.0 } else { -180.0 };
            interval(&mut m, 0.02, 0.03, 30.0, a);
        }
        assert!(
            (m.scale_factor() - 0.97).abs() < 0.001,
            "{}",
            m.scale_factor()
        );
        assert!(
            (m.online_offset() - 0.02).abs() < 0.002,
            "{}",
            m.online_offset()
        );
    }

    #[test]
    fn the_prior_limits_what_one_short_correction_can_do() {
        let mut m = learning();
        // 1 deg in 2 s implies 0.5 deg/s, far beyond what units are (prior
        // 0.04): a short interval is mostly noise and moves little.
        m.refine(-1.0, 2.0, 0.0, 0.0);
        assert!(
            m.online_offset() > 0.0 && m.online_offset() < 0.08,
            "{}",
            m.online_offset()
        );
    }

    #[test]
    fn a_correction_beyond_the_gate_is_ignored() {
        let mut m = learning();
        for i in 0..10 {
            let a = if i % 2 == 0 { 180.0 } else { -180.0 };
            interval(&mut m, 0.01, 0.015, 20.0, a);
        }
        let before = (m.online_offset(), m.scale_factor());
        // A wrong snap: 7 deg pulled after a straight stretch.
        m.refine(7.0, 20.0, 0.0, 0.0);
        assert_eq!((m.online_offset(), m.scale_factor()), before);
        assert_eq!(m.rejected(), 1);
        // Without the gate the same correction is taken.
        let cfg = MotionBiasConfig {
            refine_gate_sigma: 0.0,
            zero_rate: false,
            ..MotionBiasConfig::default()
        };
        let mut m = MotionBias::new(cfg, &[]);
        for i in 0..10 {
            let a = if i % 2 == 0 { 180.0 } else { -180.0 };
            interval(&mut m, 0.01, 0.015, 20.0, a);
        }
        let off = m.online_offset();
        m.refine(7.0, 20.0, 0.0, 0.0);
        assert!(m.online_offset() < off - 0.05, "{}", m.online_offset());
        assert_eq!(m.rejected(), 0);
    }

    #[test]
    fn a_still_period_drops_the_drift_but_keeps_the_motion_offset() {
        let mut m = learning();
        let k = 0.03;
        // A still period between every interval: all of it is motion offset.
        for i in 0..20 {
            let a = if i % 2 == 0 { 180.0 } else { -180.0 };
            interval(&mut m, k, 0.0, 20.0, a);
            m.still_measured(5.0);
        }
        assert!(
            (m.online_offset() - k).abs() < 0.003,
            "{}",
            m.online_offset()
        );
        // Then the bias warms away for 200 s with no still period ...
        for i in 0..10 {
            let drift = 0.0003 * 20.0 * (i as f64 + 0.5);
            let a = if i % 2 == 0 { 180.0 } else { -180.0 };
            interval(&mut m, k + drift, 0.0, 20.0, a);
        }
        assert!(m.online_offset() > k + 0.03, "{}", m.online_offset());
        // ... which one short still period does not re-measure, a long one does.
        let warm = m.online_offset();
        m.still_measured(1.0);
        assert_eq!(m.online_offset(), warm);
        m.still_measured(5.0);
        assert!(
            (m.online_offset() - k).abs() < 0.01,
            "{}",
            m.online_offset()
        );
    }

    #[test]
    fn the_safety_limits_bound_the_estimate() {
        let cfg = MotionBiasConfig {
            refine_max_scale: 0.01,
            refine_max_dps: 0.02,
            ..MotionBiasConfig::default()
        };
        let mut m = MotionBias::new(cfg, &[]);
        for i in 0..20 {
            let a = if i % 2 == 0 { 180.0 } else { -180.0 };
            interval(&mut m, 0.05, 0.03, 20.0, a);
        }
        assert!(
            (m.scale_factor() - 0.99).abs() < 1e-12,
            "{}",
            m.scale_factor()
        );
        assert!(
            m.online_offset().abs() <= 0.02 + 1e-12,
            "{}",
            m.online_offset()
        );
    }
}
