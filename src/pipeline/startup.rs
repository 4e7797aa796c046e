//! Stage 4: start-up calibration (paper IV). The robot stands still for
//! `startup_s`; the mean per axis is the zero-rate offset, the within-block
//! spread is the noise. The window is cut into blocks; a block whose spread
//! exceeds what a still gyro allows, or whose mean jumps away from the
//! window's, restarts the window (never calibrate on motion). After
//! `startup_timeout_s` the longest still stretch seen is used if it is long
//! enough, else the persisted bias table, else zero, and the result says it
//! is a fallback (the output is flagged degraded).
//!
//! Rotation during blocks judged not still is kept (as sums, O(1)), so when
//! calibration ends the heading starts from what the robot turned meanwhile
//! (a bump, or a robot that drove off before the window was complete),
//! with the final bias removed from it.

use serde::{Deserialize, Serialize};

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
    /// Standard error of `bias[2]`, deg/s (with the samples' correlation).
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
}

impl Acc {
    fn add(&mut self, w: &[f64; 3], dt: f64, temp: f64) {
        self.n += 1.0;
        self.dur += dt;
        self.temp += temp;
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

/// What the calibrator says about a sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum StartupStep {
    /// Still collecting; `restarted` is true on the sample that restarted the window.
    Collecting {
        restarted: bool,
    },
    Done(StartupResult),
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
    block_wdt: f64,
    restarts: u32,
}

impl Startup {
    pub fn new(cfg: StartupConfig, startup_s: f64, timeout_s: f64) -> Self {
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
            block_wdt: 0.0,
            restarts: 0,
        }
    }

    pub fn restarts(&self) -> u32 {
        self.restarts
    }

    /// Seconds of still data in the current window.
    pub fn still_s(&self) -> f64 {
        self.window.all.dur
    }

    /// One sample: rates in deg/s, its dt, its absolute temperature, and the
    /// persisted table's bias at this temperature (used only on timeout).
    pub fn step(
        &mut self,
        w: &[f64; 3],
        dt: f64,
        temp_abs_c: f64,
        table_bias: Option<[f64; 3]>,
    ) -> StartupStep {
        self.elapsed += dt;
        self.block.add(w, dt, temp_abs_c);
        self.block_wdt += w[2] * dt;
        let mut restarted = false;
        // Lengths are met to the nearest sample (half a sample early).
        let tol = 0.5 * dt;
        if self.block.dur >= self.cfg.block_s.min(self.startup_s.max(1e-9)) - tol {
            let block = std::mem::take(&mut self.block);
            let wdt = std::mem::take(&mut self.block_wdt);
            if self.block_is_still(&block) {
                self.window.add_block(&block);
                if self.window.all.dur >= self.startup_s - tol {
                    let win = self.window;
                    return StartupStep::Done(self.result(&win, BiasSource::StillWindow));
                }
            } else {
                // Motion in the window's last block (the robot set off as the
                // window closed): the still part is complete enough.
                if self.window.blocks > 0.0
                    && self.window.all.dur >= self.startup_s - self.cfg.block_s - 1e-9
                {
                    self.moving_wdt += wdt;
                    self.moving_dt += block.dur;
                    let win = self.window;
                    return StartupStep::Done(self.result(&win, BiasSource::StillWindow));
                }
                if self.window.all.dur > self.best.all.dur {
                    self.best = self.window;
                }
                if self.window.blocks > 0.0 {
                    restarted = true;
                    self.restarts += 1;
                }
                self.window = WindowAcc::default();
                self.moving_wdt += wdt;
                self.moving_dt += block.dur;
            }
        }
        if self.elapsed >= self.timeout_s {
            // The unjudged partial block counts as motion.
            self.moving_wdt += std::mem::take(&mut self.block_wdt);
            self.moving_dt += std::mem::take(&mut self.block).dur;
            if self.window.all.dur > self.best.all.dur {
                self.best = self.window;
            }
            let best = self.best;
            let res = if best.blocks > 0.0 && best.all.dur >= self.cfg.min_fallback_s {
                self.result(&best, BiasSource::ShortStill)
            } else if let Some(b) = table_bias {
                let mut r = self.result(&best, BiasSource::Table);
                r.bias = b;
                r.heading_deg = self.moving_heading(b[2]);
                r
            } else if best.blocks > 0.0 {
                self.result(&best, BiasSource::ShortStill)
            } else {
                let mut r = self.result(&best, BiasSource::Zero);
                r.bias = [0.0; 3];
                r.heading_deg = self.moving_heading(0.0);
                r
            };
            return StartupStep::Done(res);
        }
        StartupStep::Collecting { restarted }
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

    fn moving_heading(&self, bias_z: f64) -> f64 {
        self.moving_wdt - bias_z * self.moving_dt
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
        let r = run_moving(Some([0.1, 0.2, 0.3]));
        assert_eq!(r.source, BiasSource::Table);
        assert_eq!(r.bias, [0.1, 0.2, 0.3]);
        let r = run_moving(None);
        assert_eq!(r.source, BiasSource::Zero);
        assert_eq!(r.bias, [0.0; 3]);
    }
}
