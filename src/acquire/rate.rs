//! The part's real sample rate, measured against the clock.

/// The real sample period, from cumulative sample counts against read
/// times: period = (t_k - t_ref) / (N_k - N_ref), over a baseline that is at
/// least `window` samples long once warmed up (the reference point moves
/// forward so the estimate follows slow changes of the part's rate). Until
/// the baseline holds `min_samples`, or when the fit is more than
/// `max_deviation` away from nominal (samples lost, a clock jump), it gives
/// the nominal period. Pure: no clock, no I/O.
#[derive(Clone, Debug)]
pub struct RateEstimator {
    nominal_ns: f64,
    min_samples: u64,
    window: u64,
    max_deviation: f64,
    n: u64,
    reference: Option<(u64, u64)>,
    middle: Option<(u64, u64)>,
    last: Option<(u64, u64)>,
}

impl RateEstimator {
    pub fn new(nominal_hz: f64) -> Self {
        RateEstimator {
            nominal_ns: 1e9 / nominal_hz,
            min_samples: 64,
            window: 8192,
            max_deviation: 0.10,
            n: 0,
            reference: None,
            middle: None,
            last: None,
        }
    }

    /// Baseline length: at least `min_samples` before the fit is used, moved
    /// forward once it exceeds twice `window`.
    pub fn with_window(mut self, min_samples: u64, window: u64) -> Self {
        self.min_samples = min_samples.max(1);
        self.window = window.max(self.min_samples);
        self
    }

    pub fn nominal_period_ns(&self) -> f64 {
        self.nominal_ns
    }

    /// A read at `t_ns` returned `count` new samples (the newest taken just
    /// before `t_ns`).
    pub fn observe(&mut self, t_ns: u64, count: usize) {
        self.n += count as u64;
        let now = (t_ns, self.n);
        match self.reference {
            None => {
                self.reference = Some(now);
                self.middle = Some(now);
            }
            Some((_, n_ref)) => {
                let (_, n_mid) = self.middle.unwrap_or(now);
                if self.n - n_ref >= 2 * self.window && self.n - n_mid >= self.window {
                    self.reference = self.middle;
                    self.middle = Some(now);
                }
            }
        }
        self.last = Some(now);
    }

    /// Forgets the baseline (after an overrun or a bus error: the count of
    /// samples the chip produced is no longer known).
    pub fn reset(&mut self) {
        self.reference = None;
        self.middle = None;
        self.last = None;
    }

    /// The fitted period, if the baseline is long enough and plausible.
    pub fn measured_period_ns(&self) -> Option<f64> {
        let (t0, n0) = self.reference?;
        let (t1, n1) = self.last?;
        if n1 - n0 < self.min_samples || t1 <= t0 {
            return None;
        }
        let p = (t1 - t0) as f64 / (n1 - n0) as f64;
        ((p / self.nominal_ns - 1.0).abs() <= self.max_deviation).then_some(p)
    }

    /// The period to stamp with: measured when known, nominal otherwise.
    pub fn period_ns(&self) -> f64 {
        self.measured_period_ns().unwrap_or(self.nominal_ns)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rate_estimator_gives_nominal_until_baseline_is_long_enough() {
        let mut r = RateEstimator::new(95.0).with_window(64, 1000);
        r.observe(0, 16);
        assert_eq!(r.measured_period_ns(), None);
        assert!((r.period_ns() - 1e9 / 95.0).abs() < 1e-6);
    }

    #[test]
    fn rate_estimator_finds_the_real_rate() {
        // The part runs 2 % fast: 96.9 Hz instead of 95.
        let real = 1e9 / 96.9;
        let mut r = RateEstimator::new(95.0).with_window(64, 1000);
        let mut n = 0u64;
        for k in 0..400u64 {
            n += 16;
            // Read jitter up to 3 ms, bounded, deterministic.
            let jitter = (k * 7919 % 3000) * 1000;
            r.observe((n as f64 * real) as u64 + jitter, 16);
        }
        let p = r.measured_period_ns().unwrap();
        assert!((p / real - 1.0).abs() < 1e-3, "{p} vs {real}");
    }

    #[test]
    fn rate_estimator_rejects_an_implausible_fit() {
        let mut r = RateEstimator::new(95.0).with_window(16, 100);
        r.observe(0, 16);
        // 32 samples in 1 ms: not a 95 Hz part.
        r.observe(1_000_000, 16);
        assert_eq!(r.measured_period_ns(), None);
    }
}
