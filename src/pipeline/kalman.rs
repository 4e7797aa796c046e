//! Stage 11: the Kalman filter (paper III.E.1) over (heading, yaw rate, yaw
//! acceleration, bias).
//!
//! The bias is not observable while the robot moves (the gyro sees rate plus
//! bias), and letting a moving-robot innovation leak into it costs far more
//! than it gains: a 90 deg/s turn start times a 1e-4 gain is already a
//! 0.01 deg/s bias error. So the filter is split by what is observable:
//! - (heading, bias, bias drift): the gyro is the input, heading +=
//!   (y - bias) dt, bias += drift dt; the cross-covariance grows with
//!   motion; stillness is the zero-rate pseudo-measurement, which measures
//!   the bias and, through the cross-covariance, corrects the heading for
//!   the bias error it accumulated in the preceding motion. The drift
//!   state (optional, off by default) follows the smooth part of the bias
//!   change of a board that warms up fast, so the bias random walk can
//!   stay small and short still periods average over a long memory.
//! - (rate, acceleration): a constant-acceleration model driven by the
//!   bias-corrected gyro; its process noise (white jerk) is selected by the
//!   motion state; it classifies straight / turning / accelerating.

use serde::{Deserialize, Serialize};

/// `[pipeline.kalman]`
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct KalmanConfig {
    /// Track the bias in still periods and correct the heading through the
    /// cross-covariance; false: the bias stays the start-up value. Default true.
    pub enabled: bool,
    /// Bias random walk, deg/s per sqrt(s) (bias instability: 0.015 deg/s
    /// over a few hundred seconds). Default 0.001.
    pub bias_rw_dps_per_sqrt_s: f64,
    /// Random walk of the bias drift rate, (deg/s per s) per sqrt(s): how
    /// fast a smooth bias trend may bend. With `bias_drift_init_dps_per_s`,
    /// a drift state that follows a board warming up fast (8 degC in 200 s:
    /// `bias_rw_dps_per_sqrt_s` 0.0005, this 0.00002, the init 0.001); off
    /// by default, because on the usual units it turns the steps between
    /// still and moving bias into trends. Default 0 (a pure random-walk bias).
    pub bias_drift_rw: f64,
    /// Prior standard deviation of the bias drift rate at start-up, deg/s
    /// per s (a warming board: up to ~0.002). Default 0.
    pub bias_drift_init_dps_per_s: f64,
    /// White-jerk density driving rate/acceleration, (deg/s^3)/sqrt(Hz), per
    /// motion state: straight driving. Default 20.
    pub jerk_straight: f64,
    /// ... constant-rate turn. Default 200.
    pub jerk_turning: f64,
    /// ... accelerating turn. Default 2000.
    pub jerk_accelerating: f64,
    /// Yaw rate above which the robot is turning, deg/s. Default 3.
    pub turn_rate_dps: f64,
    /// Yaw acceleration above which the robot is accelerating, deg/s^2. Default 30.
    pub accel_dps2: f64,
}

impl Default for KalmanConfig {
    fn default() -> Self {
        KalmanConfig {
            enabled: true,
            bias_rw_dps_per_sqrt_s: 0.001,
            bias_drift_rw: 0.0,
            bias_drift_init_dps_per_s: 0.0,
            jerk_straight: 20.0,
            jerk_turning: 200.0,
            jerk_accelerating: 2000.0,
            turn_rate_dps: 3.0,
            accel_dps2: 30.0,
        }
    }
}

/// The motion model that selects the process noise.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Motion {
    Still,
    Straight,
    Turning,
    Accelerating,
}

/// Largest |bias| the filter holds, deg/s: the widest full scale. The
/// L3GD20's zero-rate level is at most 75 deg/s (at 2000 deg/s full scale);
/// a bias beyond full scale is a filter misled, e.g. a drift state learnt
/// from still periods between long gaps and then carried over another gap
/// (tests/proptest_pipeline.rs found one at -11000 deg/s). It is held at the
/// bound; its variance is not clamped, so the heading std still says it.
pub const MAX_BIAS_DPS: f64 = 2000.0;
/// Largest |bias drift| the filter holds, deg/s per s: the top of
/// `bias_drift_init_dps_per_s`'s range (a board warming fast drifts
/// 0.002).
pub const MAX_BIAS_DRIFT_DPS_PER_S: f64 = 1.0;

/// The split Kalman filter.
#[derive(Clone, Debug)]
pub struct Kalman {
    cfg: KalmanConfig,
    /// heading (deg), bias (deg/s), bias drift (deg/s per s)
    h: f64,
    b: f64,
    d: f64,
    phh: f64,
    phb: f64,
    pbb: f64,
    phd: f64,
    pbd: f64,
    pdd: f64,
    /// rate (deg/s), acceleration (deg/s^2)
    r: f64,
    a: f64,
    prr: f64,
    pra: f64,
    paa: f64,
    motion: Motion,
    /// Correlation factor of the gyro samples (see `with_lf_factor`).
    lf: f64,
}

impl Kalman {
    /// `heading`: starting heading; `bias`, `bias_std`: the start-up bias of
    /// the yaw measurement and its standard error.
    pub fn new(cfg: KalmanConfig, heading: f64, bias: f64, bias_std: f64) -> Self {
        let pdd = cfg.bias_drift_init_dps_per_s * cfg.bias_drift_init_dps_per_s;
        Kalman {
            cfg,
            h: heading,
            b: bias,
            d: 0.0,
            phh: 0.0,
            phb: 0.0,
            pbb: bias_std * bias_std,
            phd: 0.0,
            pbd: 0.0,
            pdd,
            r: 0.0,
            a: 0.0,
            prr: 1.0,
            pra: 0.0,
            paa: 1.0,
            motion: Motion::Still,
            lf: 1.0,
        }
    }

    /// Neighbouring gyro samples are correlated (the chip's low-pass): sums
    /// and means of `n` samples of variance `r` vary as `lf x r / n`, not
    /// `r / n`. The heading's angle random walk, every bias measurement and
    /// the bias random walk are scaled by that factor (at least 1): the
    /// filter's gains are unchanged and `heading_std` is what the gyro's
    /// low-frequency noise allows (about 1.2 times larger at 95 Hz / 25 Hz).
    pub fn with_lf_factor(mut self, lf: f64) -> Self {
        self.lf = if lf.is_finite() { lf.max(1.0) } else { 1.0 };
        self.pdd *= self.lf;
        self
    }

    pub fn heading(&self) -> f64 {
        self.h
    }
    pub fn heading_std(&self) -> f64 {
        self.phh.max(0.0).sqrt()
    }
    pub fn bias(&self) -> f64 {
        self.b
    }
    pub fn bias_std(&self) -> f64 {
        self.pbb.max(0.0).sqrt()
    }
    /// The bias trend, deg/s per s.
    pub fn bias_drift(&self) -> f64 {
        self.d
    }
    pub fn rate(&self) -> f64 {
        self.r
    }
    pub fn motion(&self) -> Motion {
        self.motion
    }

    /// An absolute heading pull (drift elimination) by `dh` that removes the
    /// fraction `frac` of the heading error: the heading's uncertainty, and
    /// its correlation with the bias, shrink by that fraction, so a later
    /// still period does not correct again for the bias error the pull has
    /// already taken out.
    pub fn anchor_heading(&mut self, dh: f64, frac: f64) {
        let keep = (1.0 - frac).clamp(0.0, 1.0);
        self.h += dh;
        self.phh *= keep * keep;
        self.phb *= keep;
        self.phd *= keep;
    }

    /// A known change of the bias (temperature), deg/s.
    pub fn shift_bias(&mut self, db: f64) {
        self.b += db;
        self.bound_bias();
    }

    /// Holds the bias and its drift within [`MAX_BIAS_DPS`] and
    /// [`MAX_BIAS_DRIFT_DPS_PER_S`] (a NaN stays NaN for the output guard).
    fn bound_bias(&mut self) {
        self.b = self.b.clamp(-MAX_BIAS_DPS, MAX_BIAS_DPS);
        self.d = self
            .d
            .clamp(-MAX_BIAS_DRIFT_DPS_PER_S, MAX_BIAS_DRIFT_DPS_PER_S);
    }

    /// The bias follows its trend over `dt`: b += d dt (F = [[1, dt], [0, 1]]
    /// on (b, d), the heading's covariances carried along), plus both
    /// random walks.
    fn grow_bias(&mut self, dt: f64) {
        self.b += self.d * dt;
        self.phb += dt * self.phd;
        self.pbb += dt * (2.0 * self.pbd + dt * self.pdd);
        self.pbd += dt * self.pdd;
        // Scaled with the measurements (see `with_lf_factor`): the gains
        // stay those of the tuned model, the covariances become honest.
        let q = self.cfg.bias_rw_dps_per_sqrt_s;
        self.pbb += self.lf * q * q * dt;
        let qd = self.cfg.bias_drift_rw;
        self.pdd += self.lf * qd * qd * dt;
        self.bound_bias();
    }

    /// A moving sample: `y` the yaw measurement (deg/s, bias included),
    /// `r_meas` its noise variance, `dt` seconds. Returns the corrected rate.
    pub fn moving(&mut self, y: f64, r_meas: f64, dt: f64) -> f64 {
        self.moving_with(y, r_meas, r_meas, dt)
    }

    /// [`Self::moving`] with the heading's random walk integrating
    /// `r_heading` (the z noise the gyro carries, e.g. measured by
    /// [`MotionNoise`]) instead of the rate filter's `r_meas`, which may
    /// be larger so that the rate follows the gyro loosely under vibration.
    ///
    /// [`MotionNoise`]: super::motion_noise::MotionNoise
    pub fn moving_with(&mut self, y: f64, r_meas: f64, r_heading: f64, dt: f64) -> f64 {
        let w = y - self.b;
        // (heading, bias, drift): gyro as input, h += (y - b) dt.
        self.h += w * dt;
        self.phh += dt * (-2.0 * self.phb + dt * (self.pbb + self.lf * r_heading));
        self.phb -= dt * self.pbb;
        self.phd -= dt * self.pbd;
        self.grow_bias(dt);
        // (rate, acceleration): predict with the motion state's jerk noise.
        let q = match self.motion {
            Motion::Still | Motion::Straight => self.cfg.jerk_straight,
            Motion::Turning => self.cfg.jerk_turning,
            Motion::Accelerating => self.cfg.jerk_accelerating,
        };
        let q = q * q;
        self.r += self.a * dt;
        let (prr, pra, paa) = (self.prr, self.pra, self.paa);
        self.prr = prr + 2.0 * dt * pra + dt * dt * paa + q * dt * dt * dt / 3.0;
        self.pra = pra + dt * paa + q * dt * dt / 2.0;
        self.paa = paa + q * dt;
        // Update with the bias-corrected gyro (the bias error is measurement noise).
        let s = self.prr + r_meas + self.pbb;
        let (kr, ka) = (self.prr / s, self.pra / s);
        let innov = w - self.r;
        self.r += kr * innov;
        self.a += ka * innov;
        let (prr, pra, paa) = (self.prr, self.pra, self.paa);
        self.prr = prr - kr * prr;
        self.pra = pra - kr * pra;
        self.paa = paa - ka * pra;
        self.motion = if self.a.abs() > self.cfg.accel_dps2 {
            Motion::Accelerating
        } else if self.r.abs() > self.cfg.turn_rate_dps {
            Motion::Turning
        } else {
            Motion::Straight
        };
        w
    }

    /// A still sample: the heading does not integrate; `y` (deg/s) measures
    /// the bias with variance `r_meas` (a window mean: pass its variance).
    pub fn still(&mut self, y: f64, r_meas: f64, dt: f64) {
        self.grow_bias(dt);
        self.r = 0.0;
        self.a = 0.0;
        self.motion = Motion::Still;
        if !self.cfg.enabled {
            return;
        }
        self.measure_bias(y, r_meas);
    }

    /// Zero-rate pseudo-measurement: `y` measures the bias with variance `r_meas`.
    pub fn measure_bias(&mut self, y: f64, r_meas: f64) {
        if !self.cfg.enabled {
            return;
        }
        let s = self.pbb + self.lf * r_meas;
        if s <= 0.0 {
            return;
        }
        let (kh, kb, kd) = (self.phb / s, self.pbb / s, self.pbd / s);
        let innov = y - self.b;
        self.h += kh * innov;
        self.b += kb * innov;
        self.d += kd * innov;
        self.bound_bias();
        // P -= K (H P), H = [0, 1, 0]: row b of P is (phb, pbb, pbd).
        let (phh, phb, pbb, phd, pbd, pdd) =
            (self.phh, self.phb, self.pbb, self.phd, self.pbd, self.pdd);
        self.phh = phh - kh * phb;
        self.phb = phb - kh * pbb;
        self.phd = phd - kh * pbd;
        self.pbb = pbb - kb * pbb;
        self.pbd = pbd - kb * pbd;
        self.pdd = pdd - kd * pbd;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn moving_integrates_the_bias_corrected_rate() {
        let mut k = Kalman::new(KalmanConfig::default(), 0.0, 1.0, 0.01);
        for _ in 0..100 {
            k.moving(91.0, 0.04, 0.01);
        }
        assert!((k.heading() - 90.0).abs() < 1e-9);
        assert!((k.rate() - 90.0).abs() < 1.0, "{}", k.rate());
        assert_eq!(k.bias(), 1.0);
        assert_eq!(k.motion(), Motion::Turning);
    }

    #[test]
    fn the_heading_integrates_its_own_noise_and_the_rate_filter_the_vibration() {
        // 100 s on a vibrating robot: the rate filter's noise counts the
        // vibration (10 (deg/s)^2), the heading only the z noise measured in
        // motion (0.04): angle random walk 0.04 x 0.01 x 100 = 0.04 deg^2,
        // plus the bias's 0.01 deg/s x 100 s.
        let cfg = KalmanConfig {
            bias_rw_dps_per_sqrt_s: 0.0,
            ..KalmanConfig::default()
        };
        let mut loose = Kalman::new(cfg.clone(), 0.0, 1.0, 0.01);
        let mut tight = Kalman::new(cfg, 0.0, 1.0, 0.01);
        for i in 0..10_000 {
            let y = 1.0 + if i % 2 == 0 { 3.0 } else { -3.0 };
            loose.moving(y, 10.0, 0.01);
            tight.moving_with(y, 10.0, 0.04, 0.01);
        }
        let want = (0.04f64 + 1.0).sqrt();
        assert!(
            (tight.heading_std() - want).abs() < 1e-9,
            "{}",
            tight.heading_std()
        );
        assert!(loose.heading_std() > 3.0, "{}", loose.heading_std());
        // The rate, heading and bias are the same: only the std differs.
        assert_eq!(tight.heading(), loose.heading());
        assert_eq!(tight.rate(), loose.rate());
        assert_eq!(tight.bias(), loose.bias());
    }

    #[test]
    fn stillness_measures_the_bias_and_corrects_the_heading_of_the_motion_before() {
        // Start-up bias 1.0 +- 0.01 but the true bias is 1.02: a 100 s turn
        // accumulates 2 deg; the still period after it reveals the bias and
        // takes most of the error back out of the heading.
        let cfg = KalmanConfig {
            bias_rw_dps_per_sqrt_s: 0.0005,
            ..KalmanConfig::default()
        };
        let mut k = Kalman::new(cfg, 0.0, 1.0, 0.01);
        for _ in 0..10_000 {
            k.moving(1.02 + 30.0, 0.04, 0.01);
        }
        let before = k.heading() - 3000.0;
        assert!((before - 2.0).abs() < 1e-6, "{before}");
        for _ in 0..6000 {
            k.still(1.02, 0.04, 0.01);
        }
        let after = k.heading() - 3000.0;
        assert!(after.abs() < 0.4, "heading error after {after}");
        assert!((k.bias() - 1.02).abs() < 0.005);
        assert!(k.heading_std() > 0.0);
    }

    #[test]
    fn an_anchored_heading_is_not_corrected_again_by_the_next_still_period() {
        let cfg = KalmanConfig {
            bias_rw_dps_per_sqrt_s: 0.0005,
            ..KalmanConfig::default()
        };
        let mut k = Kalman::new(cfg, 0.0, 1.0, 0.01);
        for _ in 0..10_000 {
            k.moving(1.02 + 30.0, 0.04, 0.01);
        }
        // Drift elimination takes the 2 deg out entirely.
        k.anchor_heading(-2.0, 1.0);
        for _ in 0..6000 {
            k.still(1.02, 0.04, 0.01);
        }
        assert!((k.heading() - 3000.0).abs() < 1e-9, "{}", k.heading());
        assert!((k.bias() - 1.02).abs() < 0.005);
    }

    #[test]
    fn heading_std_grows_in_motion_and_not_while_still() {
        let mut k = Kalman::new(KalmanConfig::default(), 0.0, 0.0, 0.01);
        for _ in 0..1000 {
            k.moving(10.0, 0.04, 0.01);
        }
        let s1 = k.heading_std();
        assert!(s1 > 0.05);
        for _ in 0..1000 {
            k.still(0.0, 0.04, 0.01);
        }
        assert!(k.heading_std() <= s1);
    }

    /// The bias ramps by 0.001 deg/s per s (a board warming up); still
    /// periods of 0.5 s every 5 s measure it. Returns the bias error at the
    /// end and the heading error the 200 s of turning left.
    fn follow_a_bias_ramp(cfg: KalmanConfig) -> (f64, f64) {
        let mut k = Kalman::new(cfg, 0.0, 0.0, 0.005);
        let (mut t, mut true_h) = (0.0, 0.0);
        let ramp = |t: f64| 0.001 * t;
        for cycle in 0..40 {
            let w = if cycle % 2 == 0 { 90.0 } else { -90.0 };
            for _ in 0..450 {
                t += 0.01;
                k.moving(w + ramp(t), 0.04, 0.01);
                true_h += w * 0.01;
            }
            for _ in 0..50 {
                t += 0.01;
                k.still(ramp(t), 0.04, 0.01);
            }
        }
        ((k.bias() - ramp(t)).abs(), (k.heading() - true_h).abs())
    }

    #[test]
    fn the_drift_state_follows_a_warming_board_that_a_random_walk_lags() {
        let rw = KalmanConfig {
            bias_rw_dps_per_sqrt_s: 0.0005,
            ..KalmanConfig::default()
        };
        let drift = KalmanConfig {
            bias_drift_rw: 0.00002,
            bias_drift_init_dps_per_s: 0.001,
            ..rw.clone()
        };
        let (b_rw, h_rw) = follow_a_bias_ramp(rw);
        let (b_dr, h_dr) = follow_a_bias_ramp(drift);
        assert!(b_dr < 0.2 * b_rw, "bias error {b_dr} vs {b_rw}");
        assert!(h_dr < 0.5 * h_rw, "heading error {h_dr} vs {h_rw}");
        assert!(h_dr < 0.5, "{h_dr}");
    }

    #[test]
    fn without_drift_noise_or_prior_the_filter_is_a_random_walk_bias() {
        let mut k = Kalman::new(KalmanConfig::default(), 0.0, 0.0, 0.01);
        for _ in 0..1000 {
            k.moving(10.0, 0.04, 0.01);
            k.still(0.05, 0.04, 0.01);
        }
        assert_eq!(k.bias_drift(), 0.0);
    }

    #[test]
    fn the_correlation_factor_widens_the_heading_std_and_keeps_the_estimates() {
        let run = |lf: f64| {
            let mut k =
                Kalman::new(KalmanConfig::default(), 0.0, 1.0, 0.01 * lf.sqrt()).with_lf_factor(lf);
            for i in 0..3000 {
                if (i / 500) % 2 == 0 {
                    k.moving(31.0 + 0.001 * i as f64, 0.04, 0.01);
                } else {
                    k.still(1.02, 0.04, 0.01);
                }
            }
            (k.heading(), k.bias(), k.heading_std())
        };
        let (h1, b1, s1) = run(1.0);
        let (h4, b4, s4) = run(4.0);
        assert!(
            (h1 - h4).abs() < 1e-9 && (b1 - b4).abs() < 1e-12,
            "{h1} {h4}"
        );
        assert!((s4 / s1 - 2.0).abs() < 1e-6, "{s1} {s4}");
    }

    #[test]
    fn switched_off_the_bias_stays_put() {
        let cfg = KalmanConfig {
            enabled: false,
            ..KalmanConfig::default()
        };
        let mut k = Kalman::new(cfg, 0.0, 1.0, 0.01);
        for _ in 0..1000 {
            k.still(2.0, 0.04, 0.01);
        }
        assert_eq!(k.bias(), 1.0);
        assert_eq!(k.heading(), 0.0);
    }

    #[test]
    fn a_rate_ramp_is_classified_as_accelerating() {
        let mut k = Kalman::new(KalmanConfig::default(), 0.0, 0.0, 0.01);
        let mut seen = false;
        for i in 0..100 {
            k.moving(i as f64 * 1.0, 0.04, 0.01);
            seen |= k.motion() == Motion::Accelerating;
        }
        assert!(seen);
    }

    #[test]
    fn a_trend_carried_over_a_long_gap_stops_at_the_bias_bound() {
        let cfg = KalmanConfig {
            bias_drift_rw: 0.6,
            bias_drift_init_dps_per_s: 0.9,
            ..KalmanConfig::default()
        };
        let mut k = Kalman::new(cfg, 0.0, 0.0, 0.01);
        // Still for 100 s while the bias climbs 3 deg/s per s.
        for i in 0..10_000 {
            k.still(3.0 * f64::from(i) * 0.01, 0.04, 0.01);
        }
        assert_eq!(k.bias_drift(), MAX_BIAS_DRIFT_DPS_PER_S);
        // A day's gap in motion: the trend alone would reach 86 000 deg/s.
        k.moving(0.0, 0.04, 86_400.0);
        assert_eq!(k.bias(), MAX_BIAS_DPS);
        assert_eq!(k.moving(0.0, 0.04, 0.01), -MAX_BIAS_DPS);
        k.measure_bias(-1e6, 1e-9);
        assert_eq!(k.bias(), -MAX_BIAS_DPS);
        k.shift_bias(f64::NAN);
        assert!(k.bias().is_nan(), "a NaN is left for the output guard");
    }
}
