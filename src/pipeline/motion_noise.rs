//! The z noise in motion, measured: what the heading's random walk
//! integrates while the robot moves (stage 11's heading variance; the rate
//! filter keeps its own, larger measurement noise).
//!
//! While the motors run, the silent axes rock at `vibr` (their residuals'
//! variance), but little of it reaches the yaw output: the wheels hold the
//! yaw, and what is left is the chip's own vibration noise and its
//! cross-axis share. Counting the whole `vibr` as z noise (the filter's
//! measurement noise does, so that the rate follows the gyro loosely) states
//! a heading std several times the error on a vibrating robot. This stage
//! measures the z noise on straight samples instead, as the share `c` of
//! `vibr` that the z output carries beyond its still noise:
//!
//! - the second difference of the yaw measurement, `y[n] - 2 y[n-1] + y[n-2]`,
//!   removes the true yaw rate and any steady change of it (a straight run's
//!   slow weave), the bias and the bias in motion; what is left is noise;
//! - the still noise has variance `noise_z2` and lag-1 autocorrelation rho
//!   (the chip's low-pass, from the start-up window's `lf = (1+rho)/(1-rho)`);
//!   of an AR(1) noise the second difference has variance
//!   2 (1 - rho) (3 - rho) times its own. The noise in motion is assumed to
//!   have the same spectrum (it passes the same filter); its variance is the
//!   second difference's mean square over that factor;
//! - c = (mean excess over `noise_z2` + 2 standard errors) / mean vibr over
//!   the straight samples, with a memory of [`MEMORY_S`] (the standard error
//!   counts a third of the samples as independent: neighbouring second
//!   differences share samples). Until [`MIN_S`] of straight samples are in,
//!   c is 1: the filter's own assumption, the safe side.
//!
//! Only a sample whose two predecessors were straight too is measured (a
//! turn's end is a change of the yaw acceleration, not noise), and a sample
//! is counted at most at 16 times the variance the whole vibration would
//! give (a bump's jolt is not the noise either). The share applies to
//! turning samples too: the rocking is the same.

/// Straight samples before the measurement replaces the prior share of 1, s.
pub const MIN_S: f64 = 0.25;
/// Memory of the measurement, s (a mount's coupling does not change fast).
pub const MEMORY_S: f64 = 120.0;

/// The measured share of the vibration on z.
#[derive(Clone, Debug)]
pub struct MotionNoise {
    noise_z2: f64,
    /// 2 (1 - rho) (3 - rho): a second difference's variance over the noise's.
    d2_gain: f64,
    /// The last two moving yaw measurements, newest first.
    prev: [Option<f64>; 2],
    /// Consecutive straight samples up to this one (at most 3).
    straight_run: u8,
    /// Forgetting-weighted sums over measured samples: count, excess
    /// variance and its square, vibration.
    n: f64,
    excess: f64,
    excess2: f64,
    vibr: f64,
    min_n: f64,
    keep: f64,
    /// [`Self::share`], recomputed when a sample is measured (the output
    /// reads it every moving sample).
    share: f64,
}

/// How much more a second difference `y[n] - 2 y[n-1] + y[n-2]` of AR(1)
/// noise varies than the noise itself: 2 (1 - rho) (3 - rho), rho from the
/// low-frequency factor `lf = (1 + rho) / (1 - rho)` (not finite or under 1:
/// white noise, 6).
pub fn second_difference_gain(lf: f64) -> f64 {
    let lf = if lf.is_finite() { lf.max(1.0) } else { 1.0 };
    let rho = (lf - 1.0) / (lf + 1.0);
    2.0 * (1.0 - rho) * (3.0 - rho)
}

impl MotionNoise {
    /// `noise_z2`: the still noise variance of z, (deg/s)^2; `lf`: its
    /// low-frequency factor (1 + rho) / (1 - rho); `period`: sample period, s.
    pub fn new(noise_z2: f64, lf: f64, period: f64) -> Self {
        let period = if period.is_finite() && period > 0.0 {
            period
        } else {
            0.01
        };
        MotionNoise {
            noise_z2: if noise_z2.is_finite() {
                noise_z2.max(0.0)
            } else {
                0.0
            },
            d2_gain: second_difference_gain(lf),
            prev: [None; 2],
            straight_run: 0,
            n: 0.0,
            excess: 0.0,
            excess2: 0.0,
            vibr: 0.0,
            min_n: MIN_S / period,
            share: 1.0,
            keep: 1.0 - period / MEMORY_S,
        }
    }

    /// The z noise variance to integrate at vibration `vibr`, (deg/s)^2: the
    /// still noise plus the measured share of the vibration.
    pub fn variance(&self, vibr: f64) -> f64 {
        let v = if vibr.is_finite() { vibr.max(0.0) } else { 0.0 };
        self.noise_z2 + self.share() * v
    }

    /// The share of `vibr` on z, in [0, 1].
    pub fn share(&self) -> f64 {
        self.share
    }

    fn compute_share(&self) -> f64 {
        if self.n < self.min_n || self.vibr <= 0.0 {
            return 1.0;
        }
        let mean = self.excess / self.n;
        let spread = (self.excess2 / self.n - mean * mean).max(0.0);
        let se = (3.0 * spread / self.n).sqrt();
        ((mean + 2.0 * se) / (self.vibr / self.n)).clamp(0.0, 1.0)
    }

    /// A moving sample: the yaw measurement `y` (deg/s) at vibration
    /// `vibr`; `straight`: the motion state is straight (measured), else
    /// turning (the difference chain goes on, nothing is measured).
    pub fn moving(&mut self, y: f64, vibr: f64, straight: bool) {
        if !y.is_finite() {
            self.reset();
            return;
        }
        self.straight_run = if straight {
            (self.straight_run + 1).min(3)
        } else {
            0
        };
        if let [Some(y1), Some(y2)] = self.prev
            && self.straight_run == 3
            && vibr.is_finite()
        {
            let vibr = vibr.max(0.0);
            let d2 = y - 2.0 * y1 + y2;
            let var = (d2 * d2 / self.d2_gain).min(16.0 * (self.noise_z2 + vibr));
            let excess = var - self.noise_z2;
            self.n = self.n * self.keep + 1.0;
            self.excess = self.excess * self.keep + excess;
            self.excess2 = self.excess2 * self.keep + excess * excess;
            self.vibr = self.vibr * self.keep + vibr;
            self.share = self.compute_share();
        }
        self.prev = [Some(y), self.prev[0]];
    }

    /// Still, or a gap: the next difference starts afresh.
    pub fn reset(&mut self) {
        self.prev = [None; 2];
        self.straight_run = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, StandardNormal};
    use rand_pcg::Pcg64 as StdRng;

    fn gauss(r: &mut StdRng) -> f64 {
        StandardNormal.sample(r)
    }

    /// AR(1) noise of variance `var` and lag-1 correlation `rho`.
    struct Ar1 {
        x: f64,
        rho: f64,
        sd: f64,
    }
    impl Ar1 {
        fn new(var: f64, rho: f64) -> Self {
            Ar1 {
                x: 0.0,
                rho,
                sd: (var * (1.0 - rho * rho)).sqrt(),
            }
        }
        fn next(&mut self, r: &mut StdRng) -> f64 {
            self.x = self.rho * self.x + self.sd * gauss(r);
            self.x
        }
    }

    #[test]
    fn before_any_straight_sample_the_whole_vibration_counts() {
        let m = MotionNoise::new(0.01, 1.0, 0.01);
        assert_eq!(m.share(), 1.0);
        assert!((m.variance(4.0) - 4.01).abs() < 1e-12);
    }

    #[test]
    fn it_measures_the_vibration_share_on_z_through_a_weaving_run() {
        // Still noise 0.1 dps, rho 0.5; in motion z carries 0.3 dps more
        // (3 % of a 10 dps rocking: share 9e-4 of vibr = 100), on a yaw rate
        // that weaves 0.6 dps with an 8 s period.
        let rho = 0.5;
        let lf = (1.0 + rho) / (1.0 - rho);
        let mut m = MotionNoise::new(0.01, lf, 0.01);
        let mut r = StdRng::seed_from_u64(7);
        let mut still = Ar1::new(0.01, rho);
        let mut vib = Ar1::new(0.09, rho);
        for i in 0..20_000 {
            let t = i as f64 * 0.01;
            let rate = 0.6 * (std::f64::consts::TAU * t / 8.0).sin();
            m.moving(rate + still.next(&mut r) + vib.next(&mut r), 100.0, true);
        }
        let c = m.share();
        assert!((c - 9e-4).abs() < 2e-4, "{c}");
        assert!((m.variance(100.0) - 0.1).abs() < 0.02);
    }

    #[test]
    fn no_vibration_on_z_gives_a_share_near_zero_and_turns_are_not_measured() {
        let mut m = MotionNoise::new(0.04, 1.0, 0.01);
        let mut r = StdRng::seed_from_u64(3);
        for i in 0..10_000 {
            // A turn's acceleration ramps would read as noise: not measured.
            let turning = (i / 500) % 2 == 1;
            let rate = if turning { 0.5 * (i % 500) as f64 } else { 0.0 };
            m.moving(rate + 0.2 * gauss(&mut r), 10.0, !turning);
        }
        assert!(m.share() < 0.005, "{}", m.share());
    }

    #[test]
    fn the_share_is_bounded_and_bad_input_breaks_only_the_chain() {
        let mut m = MotionNoise::new(0.0, f64::NAN, f64::NAN);
        let mut r = StdRng::seed_from_u64(5);
        for _ in 0..5_000 {
            m.moving(30.0 * gauss(&mut r), 1.0, true);
        }
        assert_eq!(m.share(), 1.0);
        m.moving(f64::NAN, 1.0, true);
        m.moving(0.0, f64::INFINITY, true);
        assert!(m.variance(f64::NAN).is_finite());
        assert!(m.share() <= 1.0);
    }
}
