//! Stage 10b: zero-rate periods in motion. A cleaning robot's fan and
//! brushes run through the pauses between turns and through idle stops, and
//! a straight run holds its heading: the yaw is quiet while the motors run.
//! Such a period is not stillness (the vibration is on, so the bias it shows
//! is the still bias plus the motion bias at that vibration), and it is not
//! nothing: its mean corrected yaw rate is what the motion-bias estimate
//! misses ([`super::motion_bias::MotionBias::zero_rate`]).
//!
//! A period is the run of moving samples the caller calls quiet (the Kalman
//! filter classifies them straight, the motors run). Its first `guard_s` and
//! its last `guard_s` are left out: the tail of the turn before it and the
//! onset of the turn after it, which the classification sees late. A long
//! period is measured in chunks of `chunk_s`, so that a straight run
//! teaches while it lasts; what is left at its end counts if it is at least
//! `min_s` long. A period whose rates spread beyond the noise (a steering
//! weave, a slow curve: the robot turning a little) is not a zero-rate
//! period and measures nothing.

use super::delay::{DelayLine, delay_samples};

/// A period's mean and spread need this many samples (at a low output rate
/// a short period says too little to tell a pause from a curve).
const MIN_SAMPLES: f64 = 12.0;

/// The yaw noise the vibration itself causes (not a rotation), as a ratio of
/// the silent axes' rocking: a few percent.
const VIBRATION_YAW_NOISE_RATIO: f64 = 0.1;

use super::motion_bias::{MotionBiasConfig, ZeroRateMeasurement};
use super::motion_noise::second_difference_gain;

/// A period must rock at least this share of the last second's vibration:
/// below it the motors stopped (their bias in motion with them) and the
/// vibration the heading used is not the period's. A fan that runs on
/// through the pauses at under a third of the driving level (a tenth of its
/// power) is therefore not used.
const OWN_VIBRATION_SHARE: f64 = 0.1;

/// The rates' high-frequency noise widens the spread test only at output
/// rates of at least 1 / this, s (the L3GD20's, 95 Hz and up): at 95 Hz a
/// driving robot's yaw jerk (~100 deg/s^3) puts 0.01 deg/s into a second
/// difference, at 22 Hz (a decimated log) 0.2, and there the measure takes
/// the robot's own steering for noise (f1tenth DS3 / DS4 ended 64-68 deg
/// off with it).
const HIGH_FREQUENCY_MAX_PERIOD_S: f64 = 1.0 / 80.0;

/// One sample waiting out the trailing guard.
#[derive(Clone, Copy, Debug, Default)]
struct Held {
    /// Corrected yaw rate, deg/s.
    w: f64,
    /// The last second's vibration, (deg/s)^2.
    vib: f64,
    /// The silent axes' residuals, deg/s.
    r: [f64; 2],
    dt: f64,
}

/// The accumulating period (the samples past the guards).
#[derive(Clone, Debug, Default)]
struct Sums {
    n: f64,
    t: f64,
    w_dt: f64,
    w: f64,
    w2: f64,
    vib_dt: f64,
    /// The rocking power's time regression: sums of p, t p, t, t^2 (t from
    /// the period's start, at each sample's middle), p = (r_x^2 + r_y^2) / 2.
    p: f64,
    /// Sums of the silent axes' residuals r_x, r_y.
    rx: f64,
    ry: f64,
    tp: f64,
    ts: f64,
    t2: f64,
    /// The rates' second differences: the last two rates, the sum of
    /// squares and its count (the period's high-frequency noise).
    prev: [Option<f64>; 2],
    d2: f64,
    d2_n: f64,
}

impl Sums {
    fn add(&mut self, h: &Held) {
        let Held { w, vib, r, dt } = *h;
        if let [Some(w1), Some(w2)] = self.prev {
            let d = w - 2.0 * w1 + w2;
            self.d2 += d * d;
            self.d2_n += 1.0;
        }
        self.prev = [Some(w), self.prev[0]];
        let rock = 0.5 * (r[0] * r[0] + r[1] * r[1]);
        self.rx += r[0];
        self.ry += r[1];
        let tm = self.t + 0.5 * dt;
        self.p += rock;
        self.tp += tm * rock;
        self.ts += tm;
        self.t2 += tm * tm;
        self.n += 1.0;
        self.t += dt;
        self.w_dt += w * dt;
        self.w += w;
        self.w2 += w * w;
        self.vib_dt += vib * dt;
    }

    /// The silent axes' vibration over the period, (deg/s)^2 (the mean
    /// variance of r_x and r_y).
    fn rocking(&self) -> f64 {
        let n = self.n.max(1.0);
        self.p / n - 0.5 * ((self.rx / n).powi(2) + (self.ry / n).powi(2))
    }

    /// The rocking falls within the period (the motors spin down): at its
    /// end the fitted rocking power is under `ratio` of that at its start.
    fn falling(&self, ratio: f64) -> bool {
        let n = self.n;
        let den = n * self.t2 - self.ts * self.ts;
        if n < 2.0 || den <= 0.0 {
            return false;
        }
        let slope = (n * self.tp - self.ts * self.p) / den;
        let (pm, tm) = (self.p / n, self.ts / n);
        let start = pm - slope * tm;
        let end = pm + slope * (self.t - tm);
        ratio > 0.0 && start > 0.0 && end < ratio * start
    }

    /// The variance of the rates' high-frequency noise, (deg/s)^2: their
    /// second differences' mean square over [`second_difference_gain`] at
    /// the still noise's correlation (`lf`). A weave or a curve hardly shows in it; a
    /// vibration's noise on the yaw does. 0 with too few differences.
    fn high_frequency_var(&self, lf: f64) -> f64 {
        if self.d2_n < MIN_SAMPLES - 2.0 {
            return 0.0;
        }
        self.d2 / self.d2_n / second_difference_gain(lf)
    }

    /// The period as a measurement; `lf` widens the mean's variance for the
    /// samples' correlation. `None` when its rates spread more than
    /// `max_var` (the robot was turning a little, not standing or holding a
    /// heading: a steering weave, a curve) and more than `flatness` times
    /// their own high-frequency noise (a unit whose vibration puts more
    /// noise on its yaw than `max_var` allows: the spread is that noise).
    fn measurement(
        &self,
        lf: f64,
        noise_floor_var: f64,
        (max_var, flatness): (f64, f64),
        falling_ratio: f64,
        motors_vibration: f64,
    ) -> Option<ZeroRateMeasurement> {
        if self.n < MIN_SAMPLES || self.t <= 0.0 {
            return None;
        }
        // The motors stopped (the pause rocks at the still noise, or far
        // below the last second's vibration: the bias in motion is gone
        // while the vibration the heading used says it is on) or spin down.
        let floor = motors_vibration.max(OWN_VIBRATION_SHARE * self.vib_dt / self.t);
        if self.rocking() < floor || self.falling(falling_ratio) {
            return None;
        }
        let mean = self.w / self.n;
        let spread = (self.w2 - self.n * mean * mean) / (self.n - 1.0);
        // NaN spreads fail too.
        if spread.is_nan() || (spread > max_var && spread > flatness * self.high_frequency_var(lf))
        {
            return None;
        }
        let var = spread.max(noise_floor_var);
        Some(ZeroRateMeasurement {
            residual_dps: self.w_dt / self.t,
            noise_var: var * lf.max(1.0) / self.n,
            vibration: self.vib_dt / self.t,
            duration_s: self.t,
        })
    }
}

/// The zero-rate stage: the quiet period in progress.
#[derive(Clone, Debug)]
pub struct ZeroRate {
    min_s: f64,
    guard_s: f64,
    chunk_s: f64,
    flatness: f64,
    falling_ratio: f64,
    /// The silent axes' vibration above which the motors run, (deg/s)^2.
    motors_vibration: f64,
    lf: f64,
    /// The output rate is high enough for the high-frequency noise test
    /// ([`HIGH_FREQUENCY_MAX_PERIOD_S`]).
    high_frequency_ok: bool,
    quiet_s: f64,
    /// Samples past the lead-in guard, waiting out the trailing guard.
    held: DelayLine<Held>,
    sums: Sums,
}

impl ZeroRate {
    /// `period`: the sample period, s; `lf`: the still noise's correlation
    /// factor (the variance of a mean is `lf` times the white one).
    pub fn new(cfg: &MotionBiasConfig, period: f64, lf: f64, motors_vibration: f64) -> Self {
        let guard_s = cfg.zero_rate_guard_s.max(0.0);
        ZeroRate {
            min_s: cfg.zero_rate_min_s.max(0.0),
            guard_s,
            chunk_s: cfg.zero_rate_chunk_s.max(0.0),
            flatness: cfg.zero_rate_flatness,
            falling_ratio: cfg.zero_rate_falling_ratio.max(0.0),
            motors_vibration,
            lf,
            high_frequency_ok: period > 0.0 && period <= HIGH_FREQUENCY_MAX_PERIOD_S,
            quiet_s: 0.0,
            held: DelayLine::new(delay_samples(guard_s, period).max(1)),
            sums: Sums::default(),
        }
    }

    /// One moving sample: `quiet` whether it belongs to a zero-rate period,
    /// `w` the corrected yaw rate (deg/s), `vibration` the last second's,
    /// `noise_var` the still noise variance of the yaw (a floor for the
    /// period's own spread). Returns a finished period or chunk.
    pub fn step(
        &mut self,
        quiet: bool,
        w: f64,
        vibration: f64,
        r: [f64; 2],
        noise_var: f64,
        dt: f64,
    ) -> Option<ZeroRateMeasurement> {
        if !quiet {
            // The held samples were the onset of what ended the period.
            self.held.clear();
            self.quiet_s = 0.0;
            let done = std::mem::take(&mut self.sums);
            return (done.t >= self.min_s)
                .then(|| self.measure(&done, noise_var, vibration))
                .flatten();
        }
        self.quiet_s += dt;
        if self.quiet_s <= self.guard_s {
            return None;
        }
        let h = Held {
            w,
            vib: vibration,
            r,
            dt,
        };
        let h = self.held.push(h)?;
        self.sums.add(&h);
        if self.chunk_s > 0.0 && self.sums.t >= self.chunk_s {
            let done = std::mem::take(&mut self.sums);
            return self.measure(&done, noise_var, vibration);
        }
        None
    }

    /// A finished period or chunk as a measurement, under this stage's tests.
    fn measure(&self, done: &Sums, noise_var: f64, vibration: f64) -> Option<ZeroRateMeasurement> {
        let max_var = self.max_var(noise_var, vibration);
        let hf = if self.high_frequency_ok {
            self.flatness
        } else {
            0.0
        };
        done.measurement(
            self.lf,
            noise_var,
            (max_var, hf),
            self.falling_ratio,
            self.motors_vibration,
        )
    }

    /// The largest spread of the rates a zero-rate period may show: the
    /// still noise and the vibration's own noise on the yaw axis, times the
    /// flatness allowance.
    fn max_var(&self, noise_var: f64, vibration: f64) -> f64 {
        if self.flatness <= 0.0 {
            return f64::INFINITY;
        }
        self.flatness * (noise_var + VIBRATION_YAW_NOISE_RATIO.powi(2) * vibration.max(0.0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The motors run above a rocking of 0.1 (deg/s)^2.
    /// Guards of 0.1 s at each end, as the tests below count them.
    fn stage() -> ZeroRate {
        ZeroRate::new(&guarded(), 0.01, 1.0, 0.1)
    }

    fn guarded() -> MotionBiasConfig {
        MotionBiasConfig {
            zero_rate_guard_s: 0.1,
            ..MotionBiasConfig::default()
        }
    }

    /// Residuals of rocking power `p`, alternating in sign from sample to sample.
    fn rocking(p: f64, k: usize) -> [f64; 2] {
        let a = if k.is_multiple_of(2) {
            p.sqrt()
        } else {
            -p.sqrt()
        };
        [a, -a]
    }

    /// Feeds `secs` of samples at 100 Hz; returns what came out.
    fn feed(z: &mut ZeroRate, quiet: bool, w: f64, secs: f64) -> Vec<ZeroRateMeasurement> {
        (0..(secs * 100.0).round() as usize)
            .filter_map(|k| z.step(quiet, w, 2.0, rocking(2.0, k), 0.01, 0.01))
            .collect()
    }

    #[test]
    fn a_pause_between_turns_measures_its_mean_without_its_ends() {
        let mut z = stage();
        assert!(feed(&mut z, false, 90.0, 1.0).is_empty());
        // The turn's tail (first 0.1 s) and the next turn's onset (last
        // 0.1 s) are left out: only the 0.5 deg/s plateau counts.
        assert!(feed(&mut z, true, 3.0, 0.1).is_empty());
        assert!(feed(&mut z, true, 0.5, 0.3).is_empty());
        assert!(feed(&mut z, true, 2.5, 0.1).is_empty());
        let out = feed(&mut z, false, 90.0, 0.01);
        assert_eq!(out.len(), 1, "{out:?}");
        let m = out[0];
        assert!((m.residual_dps - 0.5).abs() < 1e-9, "{m:?}");
        assert!((m.duration_s - 0.3).abs() < 0.015, "{m:?}");
        assert_eq!(m.vibration, 2.0);
        // A constant rate has no spread: the noise floor's variance, over n.
        assert!((m.noise_var - 0.01 / 30.0).abs() < 0.001, "{m:?}");
    }

    /// A 1 s period at `period` s per sample, vibration 2 (deg/s)^2, still
    /// noise 0.01: `rate(k)` for sample k.
    fn one_period(period: f64, rate: impl Fn(usize) -> f64) -> Vec<ZeroRateMeasurement> {
        let mut z = ZeroRate::new(&guarded(), period, 1.0, 0.1);
        let n = (1.0 / period).round() as usize;
        let mut out: Vec<_> = (0..n)
            .filter_map(|k| z.step(true, rate(k), 2.0, rocking(2.0, k), 0.01, period))
            .collect();
        out.extend(z.step(false, 90.0, 2.0, rocking(2.0, n), 0.01, period));
        out
    }

    #[test]
    fn a_pause_whose_yaw_carries_the_vibrations_noise_counts_and_a_weave_does_not() {
        use crate::pipeline::testing::Noise;
        // Noise of 0.5 deg/s on the yaw (a quarter of the rocking's 2 deg/s
        // rms): its spread is beyond the still noise plus a tenth of the
        // rocking (0.01 + 0.02, x 3), but it is all high-frequency noise.
        let mut n = Noise(9);
        let noise: Vec<f64> = (0..100).map(|_| 0.5 * n.next()).collect();
        let out = one_period(0.01, |k| 0.3 + noise[k]);
        assert_eq!(out.len(), 1, "{out:?}");
        assert!((out[0].residual_dps - 0.3).abs() < 0.15, "{out:?}");
        assert!(out[0].noise_var > 0.2 / 100.0, "{out:?}");
        // A weave of the same spread (0.7 deg/s peak, 1 s period) is a
        // curve: not measured.
        let weave = |k: usize| 0.3 + 0.7 * (std::f64::consts::TAU * k as f64 / 100.0).sin();
        assert!(one_period(0.01, weave).is_empty());
        // At a decimated 20 Hz the second differences carry the robot's own
        // yaw changes: the noise does not widen the test there.
        let slow: Vec<f64> = (0..20).map(|_| 0.5 * n.next()).collect();
        assert!(one_period(0.05, |k| 0.3 + slow[k]).is_empty());
    }

    #[test]
    fn a_period_shorter_than_the_minimum_measures_nothing() {
        let mut z = stage();
        assert!(feed(&mut z, true, 0.5, 0.3).is_empty());
        assert!(feed(&mut z, false, 90.0, 0.1).is_empty());
    }

    #[test]
    fn a_straight_run_is_measured_in_chunks_while_it_lasts() {
        let mut z = stage();
        let out = feed(&mut z, true, -0.4, 7.0);
        // 7 s less the guard: three 2 s chunks, the rest at the end.
        assert_eq!(out.len(), 3, "{out:?}");
        assert!(out.iter().all(|m| (m.residual_dps + 0.4).abs() < 1e-9));
        let rest = feed(&mut z, false, 0.0, 0.01);
        assert_eq!(rest.len(), 1);
        assert!(
            rest[0].duration_s > 0.6 && rest[0].duration_s < 0.9,
            "{rest:?}"
        );
    }

    #[test]
    fn a_weaving_or_curving_period_is_not_a_zero_rate_period() {
        let mut z = stage();
        // A weave of +-1.5 deg/s over a quarter period: spread far beyond the
        // still noise (0.01) and the vibration's.
        for i in 0..100 {
            let w = 1.5 * (i as f64 * 0.0157).sin();
            assert_eq!(z.step(true, w, 2.0, rocking(2.0, i), 0.01, 0.01), None);
        }
        assert_eq!(z.step(false, 0.0, 2.0, rocking(2.0, 0), 0.01, 0.01), None);
    }

    /// A 0.5 s pause after a turn, its rocking power decaying with time
    /// constant `tau` (s) from 4 (deg/s)^2 (`tau` infinite: the fan runs on).
    fn pause_with_rocking(z: &mut ZeroRate, tau: f64) -> Option<ZeroRateMeasurement> {
        for k in 0..100 {
            z.step(false, 90.0, 4.0, rocking(4.0, k), 0.01, 0.01);
        }
        for i in 0..50 {
            let p = 4.0 * (-(i as f64) * 0.01 / tau).exp();
            assert_eq!(z.step(true, 0.3, 4.0, rocking(p, i), 0.01, 0.01), None);
        }
        z.step(false, 90.0, 4.0, rocking(4.0, 0), 0.01, 0.01)
    }

    #[test]
    fn a_pause_whose_rocking_dies_away_is_the_motors_spinning_down_and_measures_nothing() {
        // The motors stop: the rocking power decays (0.05 s, the power of
        // a 0.1 s spin-down), and the bias in motion with it.
        assert_eq!(pause_with_rocking(&mut stage(), 0.05), None);
        // A slower spin-down (0.2 s for the rocking's amplitude) still falls
        // below 0.15 of its start over the 0.3 s the guards leave.
        assert_eq!(pause_with_rocking(&mut stage(), 0.1), None);
        // The fan runs on: the pause measures.
        let m = pause_with_rocking(&mut stage(), f64::INFINITY).expect("a fan-on pause measures");
        assert!((m.residual_dps - 0.3).abs() < 1e-9, "{m:?}");
        // So does a slight fall (the drive motors stop, the fan runs on).
        assert!(pause_with_rocking(&mut stage(), 1.0).is_some());
        // With the test off, that spin-down measures too (it still rocks at
        // more than a tenth of the last second's vibration).
        let cfg = MotionBiasConfig {
            zero_rate_falling_ratio: 0.0,
            ..guarded()
        };
        assert!(pause_with_rocking(&mut ZeroRate::new(&cfg, 0.01, 1.0, 0.0), 0.1).is_some());
    }

    #[test]
    fn a_pause_in_which_nothing_rocks_is_not_a_zero_rate_period_with_the_motors() {
        // The last second's vibration says the motors run, but the pause
        // itself rocks at the still noise: the motors stopped, their bias
        // in motion with them.
        let mut z = stage();
        let quiet = |k| rocking(0.05, k);
        for k in 0..50 {
            assert_eq!(z.step(true, 0.8, 4.0, quiet(k), 0.01, 0.01), None);
        }
        assert_eq!(z.step(false, 90.0, 4.0, quiet(0), 0.01, 0.01), None);
        // A constant residual (a tilt, an offset) is not rocking either.
        for _ in 0..50 {
            assert_eq!(z.step(true, 0.8, 4.0, [3.0, 3.0], 0.01, 0.01), None);
        }
        assert_eq!(z.step(false, 90.0, 4.0, [3.0, 3.0], 0.01, 0.01), None);
    }

    #[test]
    fn the_spread_of_the_rates_sets_the_noise_of_the_mean() {
        let mut z = stage();
        for i in 0..100 {
            let w = if i % 2 == 0 { 1.0 } else { -1.0 };
            z.step(true, w, 2.0, rocking(2.0, i), 0.5, 0.01);
        }
        let m = z.step(false, 0.0, 2.0, rocking(2.0, 0), 0.5, 0.01).unwrap();
        // About 80 samples of variance 1.
        assert!(
            m.noise_var > 1.0 / 90.0 && m.noise_var < 1.0 / 70.0,
            "{m:?}"
        );
    }
}
