//! The degraded latch: set while the z bias is not trusted (a fallback
//! start-up bias, or the rate over a long gap integrated blind), cleared by
//! `degraded_clear_still_s` of stillness, which measures the bias again.

/// A gap longer than this many sample periods (lost FIFO levels, a device
/// gone and back) marks the output degraded until `degraded_clear_still_s`
/// of stillness have re-measured the bias.
pub const DEGRADING_GAP_PERIODS: f64 = 16.0;

/// Whether a gap of `dt` at sample period `period_s` degrades the output.
pub fn is_long_gap(gap: bool, dt: f64, period_s: f64) -> bool {
    gap && dt > DEGRADING_GAP_PERIODS * period_s
}

use crate::sample::DegradedReasons;

/// Set by a fallback start or a long gap, cleared by enough stillness; it
/// keeps the reasons ([`DegradedReasons::FALLBACK_START`],
/// [`DegradedReasons::LONG_GAP`]) for the daemon's status.
#[derive(Clone, Debug)]
pub struct DegradedLatch {
    reasons: DegradedReasons,
    still_s: f64,
    clear_still_s: f64,
}

impl DegradedLatch {
    /// `degraded`: the start is a fallback; `clear_still_s`: the stillness
    /// that clears it.
    pub fn new(degraded: bool, clear_still_s: f64) -> Self {
        DegradedLatch {
            reasons: if degraded {
                DegradedReasons::FALLBACK_START
            } else {
                DegradedReasons::empty()
            },
            still_s: 0.0,
            clear_still_s,
        }
    }

    pub fn is_degraded(&self) -> bool {
        !self.reasons.is_empty()
    }

    /// Why it is set (empty when it is not).
    pub fn reasons(&self) -> DegradedReasons {
        self.reasons
    }

    /// One sample: `still_dt` its dt if still, `long_gap` see [`is_long_gap`].
    /// Returns whether the output is degraded.
    pub fn step(&mut self, still_dt: Option<f64>, long_gap: bool) -> bool {
        if let Some(dt) = still_dt {
            self.still_s += dt;
            if self.still_s >= self.clear_still_s {
                self.reasons = DegradedReasons::empty();
            }
        }
        if long_gap {
            // The rate over the gap is unknown (it was integrated as the
            // sample after it): degraded until the bias is measured again
            // in a still period. The gap itself is no still time.
            self.reasons |= DegradedReasons::LONG_GAP;
            self.still_s = 0.0;
        }
        self.is_degraded()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_fallback_start_clears_after_enough_stillness_in_total() {
        let mut d = DegradedLatch::new(true, 0.05);
        assert_eq!(d.reasons(), DegradedReasons::FALLBACK_START);
        assert!(d.step(Some(0.02), false));
        assert!(d.step(None, false), "motion neither clears nor resets");
        assert!(d.step(Some(0.02), false));
        assert!(!d.step(Some(0.02), false));
    }

    #[test]
    fn a_long_gap_sets_it_and_restarts_the_still_count() {
        let mut d = DegradedLatch::new(false, 0.05);
        d.step(Some(0.04), false);
        assert!(d.step(Some(0.02), true));
        assert_eq!(d.reasons(), DegradedReasons::LONG_GAP);
        assert!(d.step(Some(0.04), false));
        assert!(!d.step(Some(0.02), false));
    }

    #[test]
    fn only_a_gap_of_many_periods_is_long() {
        assert!(!is_long_gap(false, 1.0, 0.01));
        assert!(!is_long_gap(true, 0.16, 0.01));
        assert!(is_long_gap(true, 0.17, 0.01));
    }
}
