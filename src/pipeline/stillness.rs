//! Stage 9: no-motion detection (paper III.E.1, tightened). The paper tests
//! |w| < 0.15/sqrt(Ts) per sample on all axes (1.5 deg/s at 100 Hz: a slow
//! turn passes). Here a short sliding window on all three bias-corrected
//! axes must show a mean within what the start-up noise allows and a
//! variance close to the still noise (motors running raise the silent axes'
//! variance even when the yaw rate is small), with hysteresis: entering
//! needs a full quiet window, leaving needs a clear excursion.

use serde::{Deserialize, Serialize};

use super::window::Window;

/// `[pipeline.stillness]`
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StillnessConfig {
    /// Detect stillness (zero rate, bias tracking); false: never still. Default true.
    pub enabled: bool,
    /// Test window, seconds. Default 0.1.
    pub window_s: f64,
    /// Still samples measure the bias only once this much stillness has
    /// followed them; on leaving, the samples not yet confirmed are
    /// integrated as motion (the onset of a turn is not lost, nor taken for
    /// bias), seconds. Default 0.05.
    pub lookback_s: f64,
    /// Entry: |window mean| below this many standard errors (noise/sqrt(n)) ... Default 4.
    pub mean_k: f64,
    /// ... plus this allowance for residual bias, deg/s. Default 0.05.
    pub mean_abs_dps: f64,
    /// Entry: window variance below this multiple of the start-up noise
    /// variance on every axis (vibration test). Default 2.5.
    pub var_k: f64,
    /// Entry: every sample within this many noise standard deviations. Default 4.
    pub inst_k: f64,
    /// Exit: any sample beyond this many noise standard deviations. Default 7.
    pub exit_inst_k: f64,
    /// Exit: window mean beyond this many standard errors (+ `mean_abs_dps`). Default 7.
    pub exit_mean_k: f64,
    /// Exit: window variance beyond this multiple of the noise variance. Default 5.
    pub exit_var_k: f64,
    /// Floor of the per-axis noise used by the tests, deg/s (quantised or
    /// unusually quiet sensors). Default 0.02.
    pub noise_floor_dps: f64,
    /// Settling: for this long after a turn, a window whose yaw axis alone
    /// passes the entry tests (the silent axes may still ring while the
    /// motors spin down) measures the bias, with a noise that grows with the
    /// silent axes' excess variance times the square of its share of the
    /// last second's vibration (motors spinning down leave little; motors
    /// still running, as in a slow turn, count in full); 0: off, seconds.
    /// Default 0.6. Off while the bias in motion is `spin_down_offset_dps`
    /// or more (the spin-down's yaw carries what is left of it).
    pub settle_s: f64,
    /// Still samples within this long of the last moving sample with the
    /// motors running measure no bias while the bias in motion is
    /// `spin_down_offset_dps` or more: it decays with the motors, so the
    /// first still samples after a stop still carry part of it, s.
    /// Default 0.25.
    pub spin_down_s: f64,
    /// The bias in motion (calibrated and learnt, at the last motors-on
    /// sample) from which the spin-down is kept out of the bias, deg/s.
    /// Default 0.1.
    pub spin_down_offset_dps: f64,
}

impl Default for StillnessConfig {
    fn default() -> Self {
        StillnessConfig {
            enabled: true,
            window_s: 0.1,
            lookback_s: 0.05,
            mean_k: 4.0,
            mean_abs_dps: 0.05,
            var_k: 2.5,
            inst_k: 4.0,
            exit_inst_k: 7.0,
            exit_mean_k: 7.0,
            exit_var_k: 5.0,
            noise_floor_dps: 0.02,
            settle_s: 0.6,
            spin_down_s: 0.25,
            spin_down_offset_dps: 0.1,
        }
    }
}

/// The detector's verdict on one sample.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Still {
    Moving,
    /// Just became still: the whole window was quiet.
    Entered,
    Still,
    /// Just left stillness.
    Exited,
}

impl Still {
    pub fn is_still(self) -> bool {
        matches!(self, Still::Entered | Still::Still)
    }
}

/// The windowed, noise-adaptive, hysteretic detector.
#[derive(Clone, Debug)]
pub struct Stillness {
    cfg: StillnessConfig,
    win: Window<3>,
    noise: [f64; 3],
    quiet_run: usize,
    yaw_quiet_run: usize,
    still: bool,
    inv_sqrt_n: f64,
    full_seen: bool,
}

impl Stillness {
    /// `period_s`: the sample period; `noise`: per-axis still noise, deg/s.
    pub fn new(cfg: StillnessConfig, period_s: f64, noise: [f64; 3]) -> Self {
        let n = ((cfg.window_s / period_s.max(1e-6)).round() as usize).clamp(3, 4096);
        let floor = cfg.noise_floor_dps;
        Stillness {
            win: Window::new(n),
            noise: noise.map(|s| s.max(floor)),
            cfg,
            quiet_run: 0,
            yaw_quiet_run: 0,
            still: false,
            inv_sqrt_n: 1.0,
            full_seen: false,
        }
    }

    /// The window's mean of axis `i` (bias-corrected rates), deg/s.
    pub fn window_mean(&self, i: usize) -> f64 {
        self.win.mean(i)
    }

    pub fn window_count(&self) -> usize {
        self.win.count()
    }

    pub fn is_still(&self) -> bool {
        self.still
    }

    /// Starts in the still state (start-up calibration just saw stillness),
    /// so the first samples after it do not integrate noise.
    pub fn start_still(&mut self) {
        self.still = self.cfg.enabled;
    }

    /// Whether the last full window was quiet on the yaw axis alone (every
    /// sample within `inst_k`, mean within `mean_k` standard errors plus
    /// `mean_abs_dps`, variance below `var_k` times the noise), whatever
    /// the silent axes do; if so, the silent axes' mean variance in excess
    /// of their still noise, (deg/s)^2. Call after [`Stillness::step`].
    /// Not stillness: a slow turn with the motors running passes it too;
    /// the caller weighs such a window by its vibration.
    pub fn yaw_quiet(&self) -> Option<f64> {
        let cfg = &self.cfg;
        if !cfg.enabled || !self.win.is_full() || self.yaw_quiet_run < self.win.capacity() {
            return None;
        }
        let s = self.noise[2];
        let se = s * self.inv_sqrt_n;
        let quiet = self.win.mean(2).abs() < cfg.mean_k * se + cfg.mean_abs_dps
            && self.win.var(2) < cfg.var_k * s * s;
        quiet.then(|| {
            let excess = |i: usize| (self.win.var(i) - self.noise[i] * self.noise[i]).max(0.0);
            0.5 * (excess(0) + excess(1))
        })
    }

    /// One sample of bias-corrected rates (x, y and the yaw rate), deg/s.
    ///
    /// The window's means and variances are read only when the verdict
    /// depends on them: while still unless a sample is already loud, and
    /// while moving once the samples have been quiet for a whole window
    /// (the same tests, in the same arithmetic, as evaluating all of them).
    pub fn step(&mut self, c: &[f64; 3]) -> Still {
        if !self.cfg.enabled {
            return Still::Moving;
        }
        self.win.push(*c);
        if !self.full_seen {
            self.inv_sqrt_n = 1.0 / (self.win.count() as f64).sqrt();
            self.full_seen = self.win.is_full();
        }
        let cfg = &self.cfg;
        let mut inst_quiet = true;
        let mut inst_loud = false;
        for i in 0..3 {
            let s = self.noise[i];
            let a = c[i].abs();
            inst_quiet &= a < cfg.inst_k * s;
            inst_loud |= a > cfg.exit_inst_k * s;
        }
        if c[2].abs() < cfg.inst_k * self.noise[2] {
            self.yaw_quiet_run += 1;
        } else {
            self.yaw_quiet_run = 0;
        }
        if inst_quiet {
            self.quiet_run += 1;
        } else {
            self.quiet_run = 0;
        }
        if self.still {
            if inst_loud || self.window_loud() {
                self.still = false;
                self.quiet_run = 0;
                return Still::Exited;
            }
            Still::Still
        } else if self.quiet_run >= self.win.capacity() && self.window_quiet() {
            self.still = true;
            Still::Entered
        } else {
            Still::Moving
        }
    }

    /// Entry: the window is full and its mean and variance are within the
    /// entry bounds on every axis.
    fn window_quiet(&self) -> bool {
        let cfg = &self.cfg;
        self.win.is_full()
            && (0..3).all(|i| {
                let s = self.noise[i];
                let (m, v) = (self.win.mean(i).abs(), self.win.var(i));
                let se = s * self.inv_sqrt_n;
                m < cfg.mean_k * se + cfg.mean_abs_dps && v < cfg.var_k * s * s
            })
    }

    /// Exit: the window is full and its mean or variance is beyond the exit
    /// bounds on some axis.
    fn window_loud(&self) -> bool {
        let cfg = &self.cfg;
        self.win.is_full()
            && (0..3).any(|i| {
                let s = self.noise[i];
                let (m, v) = (self.win.mean(i).abs(), self.win.var(i));
                let se = s * self.inv_sqrt_n;
                m > cfg.exit_mean_k * se + cfg.mean_abs_dps || v > cfg.exit_var_k * s * s
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::pipeline::testing::Noise;

    fn detector() -> Stillness {
        Stillness::new(StillnessConfig::default(), 0.01, [0.2; 3])
    }

    fn count_still(
        d: &mut Stillness,
        n: &mut Noise,
        secs: f64,
        f: impl Fn(f64) -> [f64; 3],
    ) -> usize {
        let mut still = 0;
        for k in 0..(secs * 100.0) as usize {
            let t = k as f64 * 0.01;
            let r = f(t);
            let c = [
                r[0] + 0.2 * n.next(),
                r[1] + 0.2 * n.next(),
                r[2] + 0.2 * n.next(),
            ];
            if d.step(&c).is_still() {
                still += 1;
            }
        }
        still
    }

    #[test]
    fn a_still_gyro_is_still_after_one_window_and_stays_still() {
        let mut d = detector();
        let mut n = Noise(7);
        let still = count_still(&mut d, &mut n, 60.0, |_| [0.0; 3]);
        assert!(still >= 6000 - 20, "{still}");
    }

    #[test]
    fn a_turn_is_not_still() {
        let mut d = detector();
        let mut n = Noise(8);
        assert_eq!(count_still(&mut d, &mut n, 5.0, |_| [0.0, 0.0, 5.0]), 0);
    }

    #[test]
    fn a_slow_turn_with_motors_running_is_not_still() {
        // 0.1 deg/s yaw (inside the mean allowance) but the silent axes
        // vibrate at 1 deg/s amplitude.
        let mut d = detector();
        let mut n = Noise(9);
        let still = count_still(&mut d, &mut n, 10.0, |t| {
            let v = 1.0 * (2.0 * std::f64::consts::PI * 13.0 * t).sin();
            [v, -v, 0.1]
        });
        assert_eq!(still, 0);
    }

    #[test]
    fn a_very_slow_quiet_turn_at_one_deg_per_s_is_not_still() {
        let mut d = detector();
        let mut n = Noise(10);
        assert_eq!(count_still(&mut d, &mut n, 10.0, |_| [0.0, 0.0, 1.0]), 0);
    }

    #[test]
    fn motion_onset_ends_stillness_at_once() {
        let mut d = detector();
        let mut n = Noise(11);
        count_still(&mut d, &mut n, 2.0, |_| [0.0; 3]);
        assert!(d.is_still());
        assert_eq!(d.step(&[0.0, 0.0, 30.0]), Still::Exited);
    }

    #[test]
    fn a_short_pause_between_turns_is_found() {
        let mut d = detector();
        let mut n = Noise(12);
        // 4 s turning, 0.35 s pause: stillness for at least half the pause.
        let still = count_still(&mut d, &mut n, 4.35, |t| {
            [0.0, 0.0, if t < 4.0 { 90.0 } else { 0.0 }]
        });
        assert!(still >= 17, "{still}");
    }

    #[test]
    fn a_quiet_yaw_axis_is_yaw_quiet_while_the_silent_axes_ring_down() {
        // Motors just stopped: the silent axes ring at 2 deg/s decaying with
        // 0.1 s, the yaw rate is zero.
        let mut d = detector();
        let mut n = Noise(14);
        let mut quiet = 0;
        let mut still = 0;
        for k in 0..35 {
            let t = k as f64 * 0.01;
            let v = 2.0 * (-t / 0.1).exp() * (2.0 * std::f64::consts::PI * 13.0 * t).sin();
            let c = [v + 0.2 * n.next(), -v + 0.2 * n.next(), 0.2 * n.next()];
            still += usize::from(d.step(&c).is_still());
            if let Some(excess) = d.yaw_quiet() {
                quiet += 1;
                assert!(excess >= 0.0);
            }
        }
        assert!(quiet >= 20, "{quiet}");
        assert!(still < quiet, "still {still}, yaw quiet {quiet}");
    }

    #[test]
    fn ringing_silent_axes_show_as_excess_variance() {
        let mut d = detector();
        let mut n = Noise(15);
        count_still(&mut d, &mut n, 1.0, |t| {
            let v = 1.0 * (2.0 * std::f64::consts::PI * 13.0 * t).sin();
            [v, -v, 0.0]
        });
        let excess = d.yaw_quiet().expect("the yaw axis is quiet");
        // A 1 deg/s sine has variance 0.5.
        assert!((excess - 0.5).abs() < 0.2, "{excess}");
    }

    #[test]
    fn a_turn_is_not_yaw_quiet() {
        let mut d = detector();
        let mut n = Noise(16);
        for k in 0..500 {
            let t = k as f64 * 0.01;
            d.step(&[0.2 * n.next(), 0.2 * n.next(), 1.0 + 0.2 * n.next()]);
            assert_eq!(d.yaw_quiet(), None, "t {t}");
        }
    }

    #[test]
    fn switched_off_is_never_still() {
        let mut d = Stillness::new(
            StillnessConfig {
                enabled: false,
                ..StillnessConfig::default()
            },
            0.01,
            [0.2; 3],
        );
        let mut n = Noise(13);
        assert_eq!(count_still(&mut d, &mut n, 3.0, |_| [0.0; 3]), 0);
    }
}
