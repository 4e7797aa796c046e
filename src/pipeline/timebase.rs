//! Stage 2: dt from the measured timestamps, never from the nominal ODR.
//!
//! A second-order tracking loop (PLL-like) follows the sample clock: it
//! predicts the next stamp one period on, and corrects phase and period by
//! the prediction error. This removes host jitter and bursty stamps
//! (mpu6050 files: ten samples 2 ms apart, then 130-250 ms), tracks the
//! part's real rate, and adapts within a few dozen samples when the rate
//! itself changes (f1tenth files: 22 Hz, irregular), where one count-vs-time
//! fit over the whole run is off by up to 19 %. The smoothed time is held
//! within a bound of the raw stamp, so the integrated time never drifts from
//! the measured time: the sum of dt is the elapsed time to within that bound.
//!
//! A gap (the stamp later than predicted by more than `gap_periods` periods
//! and by more than the jitter the loop has seen) is integrated over its real
//! length and flagged.

use serde::{Deserialize, Serialize};

/// `[pipeline.timebase]`
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TimebaseConfig {
    /// Smooth the stamps with the tracking loop; false: dt is the raw
    /// difference of consecutive stamps (negative steps count as 0). Default true.
    pub enabled: bool,
    /// Loop time constant in samples: larger smooths more jitter, smaller
    /// follows rate changes faster. Default 24.
    pub smoothing_samples: f64,
    /// A stamp later than predicted by more than this many periods (and more
    /// than `gap_jitter_k` x the RMS prediction error) is a gap. Default 4.
    pub gap_periods: f64,
    /// Multiple of the RMS prediction error (the stamps' own jitter) a late
    /// stamp must exceed to be a gap, so bursty host stamps are not gaps. Default 6.
    pub gap_jitter_k: f64,
}

impl Default for TimebaseConfig {
    fn default() -> Self {
        TimebaseConfig {
            enabled: true,
            smoothing_samples: 24.0,
            gap_periods: 4.0,
            gap_jitter_k: 6.0,
        }
    }
}

/// The time step of one sample.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Step {
    /// Seconds to integrate this sample over (0 for the first sample).
    pub dt: f64,
    /// Samples were lost before this one.
    pub gap: bool,
}

/// The sample-clock tracker.
#[derive(Clone, Debug)]
pub struct Timebase {
    cfg: TimebaseConfig,
    nominal_period: f64,
    period: f64,
    t_est: Option<f64>,
    t_raw_prev: f64,
    err2: f64,
    alpha: f64,
    beta: f64,
}

impl Timebase {
    pub fn new(cfg: TimebaseConfig, nominal_odr_hz: f64) -> Self {
        let nominal_period = if nominal_odr_hz > 0.0 && nominal_odr_hz.is_finite() {
            1.0 / nominal_odr_hz
        } else {
            0.01
        };
        // Critically damped second-order loop with natural frequency 2/N.
        let n = cfg.smoothing_samples.max(2.0);
        let omega = 2.0 / n;
        Timebase {
            cfg,
            nominal_period,
            period: nominal_period,
            t_est: None,
            t_raw_prev: 0.0,
            err2: 0.0,
            alpha: (2.0 * omega).min(1.0),
            beta: omega * omega,
        }
    }

    /// The current estimate of the sample period, seconds.
    pub fn period(&self) -> f64 {
        self.period
    }

    pub fn step(&mut self, t_s: f64) -> Step {
        let Some(prev) = self.t_est else {
            self.t_est = Some(t_s);
            self.t_raw_prev = t_s;
            return Step::default();
        };
        if !self.cfg.enabled {
            let dt = (t_s - self.t_raw_prev).max(0.0);
            self.t_raw_prev = self.t_raw_prev.max(t_s);
            self.t_est = Some(self.t_raw_prev);
            let gap = dt > self.cfg.gap_periods * self.nominal_period;
            return Step { dt, gap };
        }
        let pred = prev + self.period;
        let e = t_s - pred;
        // e > max(gap_periods x period, k x jitter), without a square root.
        let k = self.cfg.gap_jitter_k;
        let is_gap = e > self.cfg.gap_periods * self.period && e * e > k * k * self.err2;
        // Late stamps teach the loop its jitter too (bursty hosts), so only
        // the first few bursts of such a host look like gaps.
        self.err2 += (e * e - self.err2) / 256.0;
        if is_gap {
            // Integrate the gap over its real length and restart the phase.
            self.t_est = Some(t_s);
            self.t_raw_prev = t_s;
            return Step {
                dt: t_s - prev,
                gap: true,
            };
        }
        let mut t_new = pred + self.alpha * e;
        self.period += self.beta * e;
        self.period = self
            .period
            .clamp(self.nominal_period * 0.25, self.nominal_period * 4.0);
        // Never let the smoothed clock wander from the stamps by more than
        // the jitter allows: the integrated time stays the measured time.
        let dev = t_new - t_s;
        let two_t = 2.0 * self.period;
        if dev.abs() > two_t {
            let bound = two_t.max(3.0 * self.err2.sqrt());
            t_new = t_new.clamp(t_s - bound, t_s + bound);
        }
        t_new = t_new.max(prev);
        self.t_est = Some(t_new);
        self.t_raw_prev = t_s;
        Step {
            dt: t_new - prev,
            gap: false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(stamps: &[f64], odr: f64) -> (Vec<Step>, Timebase) {
        let mut tb = Timebase::new(TimebaseConfig::default(), odr);
        let steps = stamps.iter().map(|&t| tb.step(t)).collect();
        (steps, tb)
    }

    #[test]
    fn tracks_a_real_rate_that_differs_from_nominal() {
        // 95 Hz nominal, the part runs at 97 Hz.
        let stamps: Vec<f64> = (0..2000).map(|i| i as f64 / 97.0).collect();
        let (steps, tb) = run(&stamps, 95.0);
        assert!((tb.period() - 1.0 / 97.0).abs() < 1e-7, "{}", tb.period());
        let total: f64 = steps.iter().map(|s| s.dt).sum();
        assert!((total - stamps[1999]).abs() < 1e-6);
        assert!(steps.iter().all(|s| !s.gap));
    }

    #[test]
    fn host_jitter_is_smoothed_and_time_is_conserved() {
        // 100 Hz with +-3 ms pseudo-random jitter on the stamps.
        let mut x = 12345u64;
        let stamps: Vec<f64> = (0..5000)
            .map(|i| {
                x = x
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                let j = ((x >> 33) as f64 / (1u64 << 31) as f64 - 0.5) * 0.006;
                i as f64 * 0.01 + j
            })
            .collect();
        let (steps, _) = run(&stamps, 100.0);
        let tail = &steps[1000..];
        let max_dev = tail.iter().map(|s| (s.dt - 0.01).abs()).fold(0.0, f64::max);
        assert!(max_dev < 0.002, "smoothed dt deviates by {max_dev}");
        let total: f64 = steps.iter().map(|s| s.dt).sum();
        assert!((total - stamps[4999]).abs() < 0.02);
    }

    #[test]
    fn bursty_stamps_are_not_gaps_and_keep_the_mean_rate() {
        // Ten samples 2 ms apart, then a wait: 100 Hz on average.
        let mut stamps = Vec::new();
        for burst in 0..200 {
            let t0 = burst as f64 * 0.1 + 0.08;
            for k in 0..10 {
                stamps.push(t0 + k as f64 * 0.002);
            }
        }
        let (steps, tb) = run(&stamps, 100.0);
        let gaps = steps[100..].iter().filter(|s| s.gap).count();
        assert_eq!(gaps, 0);
        assert!((tb.period() - 0.01).abs() < 0.001, "{}", tb.period());
    }

    #[test]
    fn a_gap_is_integrated_over_its_real_length_and_flagged() {
        let mut stamps: Vec<f64> = (0..500).map(|i| i as f64 * 0.01).collect();
        stamps.extend((0..100).map(|i| 5.5 + i as f64 * 0.01));
        let (steps, _) = run(&stamps, 100.0);
        assert!(steps[500].gap);
        assert!((steps[500].dt - 0.51).abs() < 1e-3, "{}", steps[500].dt);
        assert_eq!(steps.iter().filter(|s| s.gap).count(), 1);
    }

    #[test]
    fn a_changing_rate_is_followed_without_drift_of_total_time() {
        // 22 Hz for 20 s, then 18 Hz for 20 s (the f1tenth case).
        let mut stamps: Vec<f64> = (0..440).map(|i| i as f64 / 22.0).collect();
        let t1 = 440.0 / 22.0;
        stamps.extend((0..360).map(|i| t1 + i as f64 / 18.0));
        let (steps, tb) = run(&stamps, 22.0);
        assert!((tb.period() - 1.0 / 18.0).abs() < 1e-4);
        let total: f64 = steps.iter().map(|s| s.dt).sum();
        assert!((total - stamps[799]).abs() < 0.12);
    }

    #[test]
    fn stamps_going_backwards_give_no_negative_dt() {
        let stamps = [0.0, 0.01, 0.02, 0.015, 0.03, 0.04];
        let (steps, _) = run(&stamps, 100.0);
        assert!(steps.iter().all(|s| s.dt >= 0.0));
    }
}
