//! The paper's method exactly as published (Shin, Kupervasser et al., section
//! IV), as a reference to measure the full pipeline against.
//!
//! 1. The first `startup_s` (10 s) are still: the mean of each axis is its
//!    zero-rate offset, `w = w_out - w_mean`.
//! 2. No motion when |w_x|, |w_y| and |w_z| are all below `0.15/sqrt(Ts)`
//!    (Ts the sample period; 1.5 dps at the paper's 100 Hz): then the yaw
//!    rate is exactly 0.
//! 3. In motion `w_z_corr = w_z + k` with a constant `k` (the paper's unit:
//!    `k = -0.37 + w_mean_z` on the robot, `-1 + w_mean_z` on a turntable,
//!    that is a constant motion bias; here `k` is relative to the start-up
//!    mean, default 0, and `calibrate` can fit it).
//! 4. Silent axes corrected for inclination, `w_x_corr = w_x - a_xz w_z`
//!    with `a_xz` the regression coefficient of `w_x` on `w_z` (fitted online
//!    over the motion samples unless given), and `vibr` the variance of the
//!    corrected silent axes (reported, not used: the paper finds the bias
//!    independent of the vibration amplitude).
//! 5. `heading = sum(w_z_corr * dt)`, with dt from the timestamps.

use serde::{Deserialize, Serialize};

use super::DeviceInfo;
use super::window::Window;
use crate::sample::{Flags, HeadingOutput, MotionState, Sample};

/// The paper's constant in the no-motion threshold `0.15 / sqrt(Ts)`.
pub const PAPER_THRESHOLD_CONSTANT: f64 = 0.15;

/// Settings of [`PaperPipeline`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PaperConfig {
    /// Length of the start-up still window, seconds (the paper: 10 s).
    pub startup_s: f64,
    /// The paper's `k`: added to the bias-removed z rate in motion, deg/s.
    pub k_dps: f64,
    /// No-motion threshold per axis, deg/s; `None` is the paper's
    /// `0.15/sqrt(Ts)` with Ts the sample period measured at start-up.
    pub threshold_dps: Option<f64>,
    /// Fixed inclination coefficients (a_xz, a_yz); `None` fits them online
    /// by regression over the motion samples, as the paper does.
    pub tilt: Option<[f64; 2]>,
    /// Window of the silent-axis variance, seconds.
    pub vibration_window_s: f64,
}

impl Default for PaperConfig {
    fn default() -> Self {
        PaperConfig {
            startup_s: 10.0,
            k_dps: 0.0,
            threshold_dps: None,
            tilt: None,
            vibration_window_s: 1.0,
        }
    }
}

/// The paper's no-motion threshold for a sample period `ts_s`.
pub fn paper_threshold_dps(ts_s: f64) -> f64 {
    PAPER_THRESHOLD_CONSTANT / ts_s.sqrt()
}

/// Regression through the origin of one silent axis on w_z (the means are
/// already removed by the start-up calibration).
#[derive(Clone, Copy, Debug, Default)]
struct OriginRegression {
    sxz: f64,
    szz: f64,
}

impl OriginRegression {
    fn push(&mut self, x: f64, z: f64) {
        self.sxz += x * z;
        self.szz += z * z;
    }

    fn slope(&self) -> f64 {
        if self.szz > 0.0 {
            self.sxz / self.szz
        } else {
            0.0
        }
    }
}

/// The paper's method (section IV), with the same interface as the full
/// pipeline: one [`HeadingOutput`] per [`Sample`].
#[derive(Clone, Debug)]
pub struct PaperPipeline {
    config: PaperConfig,
    device: DeviceInfo,
    t_first: Option<f64>,
    t_prev: Option<f64>,
    temp0: Option<f64>,
    n_cal: u64,
    sum_cal: [f64; 3],
    mean: Option<[f64; 3]>,
    threshold_dps: f64,
    reg_x: OriginRegression,
    reg_y: OriginRegression,
    /// The silent-axis residuals over the vibration window.
    vib: Window<2>,
    heading_deg: f64,
}

impl PaperPipeline {
    pub fn new(config: PaperConfig, device: DeviceInfo) -> Self {
        let n_vib = (config.vibration_window_s * device.odr_hz).round().max(2.0) as usize;
        PaperPipeline {
            threshold_dps: config
                .threshold_dps
                .unwrap_or_else(|| paper_threshold_dps(1.0 / device.odr_hz)),
            config,
            device,
            t_first: None,
            t_prev: None,
            temp0: None,
            n_cal: 0,
            sum_cal: [0.0; 3],
            mean: None,
            reg_x: OriginRegression::default(),
            reg_y: OriginRegression::default(),
            vib: Window::new(n_vib.max(2)),
            heading_deg: 0.0,
        }
    }

    /// The no-motion threshold in use, deg/s (final once start-up is over).
    pub fn threshold_dps(&self) -> f64 {
        self.threshold_dps
    }

    /// The start-up means (w_mean_x, w_mean_y, w_mean_z), once known.
    pub fn startup_mean_dps(&self) -> Option<[f64; 3]> {
        self.mean
    }

    /// The inclination coefficients in use (a_xz, a_yz).
    pub fn tilt(&self) -> [f64; 2] {
        self.config
            .tilt
            .unwrap_or([self.reg_x.slope(), self.reg_y.slope()])
    }

    /// Processes one sample.
    pub fn push(&mut self, s: &Sample) -> HeadingOutput {
        let sens = self.device.sensitivity_dps;
        let w_out = s.raw.map(|c| f64::from(c) * sens);
        let temp = -f64::from(s.temp_raw);
        let temp0 = *self.temp0.get_or_insert(temp);
        let t_first = *self.t_first.get_or_insert(s.t_s);
        let dt = self.t_prev.map_or(0.0, |tp| (s.t_s - tp).max(0.0));
        self.t_prev = Some(s.t_s);
        let mut out_flags = s.flags;
        if s.raw.iter().any(|&c| c == i16::MAX || c == i16::MIN) {
            out_flags |= Flags::SATURATED;
        }
        let mut out = HeadingOutput {
            t_s: s.t_s,
            heading_deg: self.heading_deg,
            temperature_c: temp - temp0,
            ..HeadingOutput::default()
        };

        let mean = match self.mean {
            Some(m) => m,
            None if s.t_s - t_first < self.config.startup_s => {
                for (acc, v) in self.sum_cal.iter_mut().zip(w_out) {
                    *acc += v;
                }
                self.n_cal += 1;
                out.flags = out_flags | Flags::CALIBRATING;
                out.motion_state = MotionState::Calibrating;
                return out;
            }
            None => self.finish_startup(s.t_s - t_first),
        };

        let w = [w_out[0] - mean[0], w_out[1] - mean[1], w_out[2] - mean[2]];
        let still = w.iter().all(|v| v.abs() < self.threshold_dps);
        if !still && self.config.tilt.is_none() {
            self.reg_x.push(w[0], w[2]);
            self.reg_y.push(w[1], w[2]);
        }
        let [a_xz, a_yz] = self.tilt();
        self.vib.push([w[0] - a_xz * w[2], w[1] - a_yz * w[2]]);
        let vibr = 0.5 * (self.vib.var(0) + self.vib.var(1));

        let rate = if still { 0.0 } else { w[2] + self.config.k_dps };
        self.heading_deg += rate * dt;
        out.heading_deg = self.heading_deg;
        out.yaw_rate_dps = rate;
        out.bias_dps = mean[2] - self.config.k_dps;
        out.vibration = vibr;
        out.motion_state = if still {
            MotionState::Still
        } else {
            MotionState::Turning
        };
        out.flags = out_flags;
        out
    }

    fn finish_startup(&mut self, span_s: f64) -> [f64; 3] {
        let n = self.n_cal.max(1) as f64;
        let mean = self.sum_cal.map(|acc| acc / n);
        if self.config.threshold_dps.is_none() && self.n_cal >= 2 && span_s > 0.0 {
            // Ts measured over the window: the samples so far span n_cal
            // periods up to this first sample after the window.
            self.threshold_dps = paper_threshold_dps(span_s / self.n_cal as f64);
        }
        self.mean = Some(mean);
        mean
    }

    /// Sets the current heading (control request "set heading").
    pub fn set_heading_deg(&mut self, deg: f64) {
        self.heading_deg = deg;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SENS: f64 = 8.75e-3;

    fn dev(odr: f64) -> DeviceInfo {
        DeviceInfo {
            sensitivity_dps: SENS,
            odr_hz: odr,
        }
    }

    fn counts(dps: f64) -> i16 {
        (dps / SENS).round() as i16
    }

    /// Feeds `rate(t)` (x, y, z in dps) at `hz` for `secs` from `t0`.
    fn feed(
        p: &mut PaperPipeline,
        t0: f64,
        secs: f64,
        hz: f64,
        rate: impl Fn(f64) -> [f64; 3],
    ) -> Vec<HeadingOutput> {
        let n = (secs * hz).round() as usize;
        (0..n)
            .map(|i| {
                let t = t0 + i as f64 / hz;
                let r = rate(t);
                p.push(&Sample {
                    t_s: t,
                    raw: r.map(counts),
                    temp_raw: 0,
                    flags: Flags::empty(),
                })
            })
            .collect()
    }

    #[test]
    fn threshold_is_the_papers_at_100_hz() {
        assert!((paper_threshold_dps(0.01) - 1.5).abs() < 1e-12);
    }

    #[test]
    fn threshold_follows_the_measured_sample_period() {
        let mut p = PaperPipeline::new(PaperConfig::default(), dev(100.0));
        // The part really runs at 95 Hz although the nominal rate says 100.
        feed(&mut p, 0.0, 10.5, 95.0, |_| [0.0; 3]);
        let expect = paper_threshold_dps(1.0 / 95.0);
        assert!(
            (p.threshold_dps() - expect).abs() < 1e-3,
            "{}",
            p.threshold_dps()
        );
    }

    #[test]
    fn startup_window_is_calibrating_and_its_mean_is_removed() {
        let mut p = PaperPipeline::new(PaperConfig::default(), dev(100.0));
        let outs = feed(&mut p, 0.0, 10.0, 100.0, |_| [1.0, -0.5, 1.2]);
        assert!(
            outs.iter()
                .all(|o| o.motion_state == MotionState::Calibrating
                    && o.flags.contains(Flags::CALIBRATING)
                    && o.heading_deg == 0.0)
        );
        let m = p.startup_mean_dps();
        assert!(m.is_none());
        // 10 dps above the offset for 2 s: 20 deg.
        let outs = feed(&mut p, 10.0, 2.0, 100.0, |_| [1.0, -0.5, 11.2]);
        let m = p.startup_mean_dps().unwrap();
        assert!((m[2] - counts(1.2) as f64 * SENS).abs() < 1e-12);
        let last = outs.last().unwrap();
        assert_eq!(last.motion_state, MotionState::Turning);
        // 200 intervals of 0.01 s, the first one from the last start-up sample.
        let rate = (counts(11.2) - counts(1.2)) as f64 * SENS;
        assert!(
            (last.heading_deg - rate * 2.0).abs() < 1e-9,
            "{}",
            last.heading_deg
        );
    }

    #[test]
    fn rates_below_threshold_on_all_axes_give_exactly_zero_yaw_rate() {
        let mut p = PaperPipeline::new(PaperConfig::default(), dev(100.0));
        feed(&mut p, 0.0, 10.0, 100.0, |_| [0.0; 3]);
        // 1.4 dps on z and x: below 1.5, no motion, heading must not move.
        let outs = feed(&mut p, 10.0, 5.0, 100.0, |_| [1.4, 0.0, 1.4]);
        assert!(
            outs.iter()
                .all(|o| o.yaw_rate_dps == 0.0 && o.heading_deg == 0.0)
        );
        assert!(outs.iter().all(|o| o.motion_state == MotionState::Still));
    }

    #[test]
    fn one_silent_axis_above_threshold_is_motion() {
        let mut p = PaperPipeline::new(PaperConfig::default(), dev(100.0));
        feed(&mut p, 0.0, 10.0, 100.0, |_| [0.0; 3]);
        let outs = feed(&mut p, 10.0, 1.0, 100.0, |_| [0.0, 2.0, 1.0]);
        assert!(outs.iter().all(|o| o.motion_state == MotionState::Turning));
        assert!(outs.last().unwrap().heading_deg > 0.9);
    }

    #[test]
    fn constant_k_is_added_in_motion_only() {
        let cfg = PaperConfig {
            k_dps: -0.37,
            ..PaperConfig::default()
        };
        let mut p = PaperPipeline::new(cfg, dev(100.0));
        feed(&mut p, 0.0, 10.0, 100.0, |_| [0.0; 3]);
        let still = feed(&mut p, 10.0, 3.0, 100.0, |_| [0.0; 3]);
        assert_eq!(still.last().unwrap().heading_deg, 0.0);
        let moving = feed(&mut p, 13.0, 1.0, 100.0, |_| [0.0, 0.0, 90.0]);
        let rate = counts(90.0) as f64 * SENS - 0.37;
        assert!((moving[50].yaw_rate_dps - rate).abs() < 1e-12);
        // The first moving sample has dt from the last still one.
        let expect = rate;
        assert!((moving.last().unwrap().heading_deg - expect).abs() < 1e-9);
    }

    #[test]
    fn inclination_is_fitted_by_regression_over_motion() {
        let mut p = PaperPipeline::new(PaperConfig::default(), dev(100.0));
        feed(&mut p, 0.0, 10.0, 100.0, |_| [0.0; 3]);
        // Turning at +-90 dps with x seeing 2 % and y -1 % of it.
        feed(&mut p, 10.0, 8.0, 100.0, |t| {
            let z = if (t as i64) % 2 == 0 { 90.0 } else { -90.0 };
            [0.02 * z, -0.01 * z, z]
        });
        let [a_xz, a_yz] = p.tilt();
        assert!((a_xz - 0.02).abs() < 2e-4, "{a_xz}");
        assert!((a_yz + 0.01).abs() < 2e-4, "{a_yz}");
    }

    #[test]
    fn vibration_is_the_variance_of_the_tilt_corrected_silent_axes() {
        let cfg = PaperConfig {
            tilt: Some([0.05, 0.0]),
            ..PaperConfig::default()
        };
        let mut p = PaperPipeline::new(cfg, dev(100.0));
        feed(&mut p, 0.0, 10.0, 100.0, |_| [0.0; 3]);
        // x carries exactly the tilt projection: corrected it is constant,
        // so the only variance is y's +-3 dps square wave (variance 9).
        let outs = feed(&mut p, 10.0, 3.0, 100.0, |t| {
            let y = if ((t * 100.0).round() as i64) % 2 == 0 {
                3.0
            } else {
                -3.0
            };
            [0.05 * 60.0, y, 60.0]
        });
        let v = outs.last().unwrap().vibration;
        // Quantisation to 8.75 mdps counts moves it a little.
        assert!((v - 0.5 * 9.0).abs() < 0.05, "{v}");
    }
}
