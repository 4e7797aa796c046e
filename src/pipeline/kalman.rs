//! Stage 9: the Kalman filter (paper III.E.1) over (heading, yaw rate, yaw
//! acceleration, bias).
//!
//! The bias is not observable while the robot moves (the gyro sees rate plus
//! bias), and letting a moving-robot innovation leak into it costs far more
//! than it gains: a 90 deg/s turn start times a 1e-4 gain is already a
//! 0.01 deg/s bias error. So the filter is split by what is observable:
//! - (heading, bias): the gyro is the input, heading += (y - bias) dt; the
//!   cross-covariance grows with motion; stillness is the zero-rate
//!   pseudo-measurement, which measures the bias and, through the
//!   cross-covariance, corrects the heading for the bias error it
//!   accumulated in the preceding motion.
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

/// The split Kalman filter.
#[derive(Clone, Debug)]
pub struct Kalman {
    cfg: KalmanConfig,
    /// heading (deg), bias (deg/s)
    h: f64,
    b: f64,
    phh: f64,
    phb: f64,
    pbb: f64,
    /// rate (deg/s), acceleration (deg/s^2)
    r: f64,
    a: f64,
    prr: f64,
    pra: f64,
    paa: f64,
    motion: Motion,
}

impl Kalman {
    /// `heading`: starting heading; `bias`, `bias_std`: the start-up bias of
    /// the yaw measurement and its standard error.
    pub fn new(cfg: KalmanConfig, heading: f64, bias: f64, bias_std: f64) -> Self {
        Kalman {
            cfg,
            h: heading,
            b: bias,
            phh: 0.0,
            phb: 0.0,
            pbb: bias_std * bias_std,
            r: 0.0,
            a: 0.0,
            prr: 1.0,
            pra: 0.0,
            paa: 1.0,
            motion: Motion::Still,
        }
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
    pub fn rate(&self) -> f64 {
        self.r
    }
    pub fn accel(&self) -> f64 {
        self.a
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
    }

    /// A known change of the bias (temperature), deg/s.
    pub fn shift_bias(&mut self, db: f64) {
        self.b += db;
    }

    fn grow_bias(&mut self, dt: f64) {
        let q = self.cfg.bias_rw_dps_per_sqrt_s;
        self.pbb += q * q * dt;
    }

    /// A moving sample: `y` the yaw measurement (deg/s, bias included),
    /// `r_meas` its noise variance, `dt` seconds. Returns the corrected rate.
    pub fn moving(&mut self, y: f64, r_meas: f64, dt: f64) -> f64 {
        let w = y - self.b;
        // (heading, bias): gyro as input.
        self.h += w * dt;
        self.phh += dt * (-2.0 * self.phb + dt * (self.pbb + r_meas));
        self.phb -= dt * self.pbb;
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
        let s = self.pbb + r_meas;
        if s <= 0.0 {
            return;
        }
        let (kh, kb) = (self.phb / s, self.pbb / s);
        let innov = y - self.b;
        self.h += kh * innov;
        self.b += kb * innov;
        let (phh, phb, pbb) = (self.phh, self.phb, self.pbb);
        self.phh = phh - kh * phb;
        self.phb = phb - kh * pbb;
        self.pbb = pbb - kb * pbb;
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
}
