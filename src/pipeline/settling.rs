//! Stage 12: settling after a turn. The yaw rate is zero while the motors
//! spin down, but the silent axes still ring, so the stillness test waits.
//! For `settle_s` after the last turn, each yaw-quiet sample (the stillness
//! window passes on the yaw axis alone) measures the bias once the lookback
//! confirms it, at the still noise plus the ringing's excess variance
//! weighed by how far it has decayed (what is left of the vibration, and of
//! its rectification, weighs little); motion resuming drops the
//! unconfirmed ones.

use super::delay::DelayLine;

/// The settling stage: a clock since the last turn and the yaw-quiet
/// samples (yaw measurement, its noise variance) waiting for confirmation.
#[derive(Clone, Debug)]
pub struct Settling {
    settle_s: f64,
    /// Seconds since the robot last turned (infinite before the first turn).
    since_turn_s: f64,
    held: DelayLine<(f64, f64)>,
}

impl Settling {
    /// `settle_s`: how long after a turn settling measures (0: off);
    /// `lookback`: samples a measurement waits for confirmation (at least one).
    pub fn new(settle_s: f64, lookback: usize) -> Self {
        Settling {
            settle_s,
            since_turn_s: f64::INFINITY,
            held: DelayLine::new(lookback.max(1)),
        }
    }

    /// Stillness began: it measures the bias itself from here.
    pub fn reset(&mut self) {
        self.held.clear();
    }

    /// One moving sample: `turning` as the Kalman filter classifies it,
    /// `yaw_quiet` the stillness window's verdict on the yaw axis alone
    /// (the silent axes' excess variance, (deg/s)^2), `y` the yaw
    /// measurement, `noise_var` its still noise variance, `vibration` the
    /// last second's. Returns a confirmed bias measurement (yaw, variance).
    pub fn step(
        &mut self,
        turning: bool,
        dt: f64,
        yaw_quiet: Option<f64>,
        y: f64,
        noise_var: f64,
        vibration: f64,
    ) -> Option<(f64, f64)> {
        if turning {
            self.since_turn_s = 0.0;
        } else {
            self.since_turn_s += dt;
        }
        let quiet = if self.since_turn_s < self.settle_s {
            yaw_quiet
        } else {
            None
        };
        let Some(excess) = quiet else {
            self.held.clear();
            return None;
        };
        // Weighed by the square of how far the ringing has decayed against
        // the last second's vibration: motors spinning down leave little
        // (the yaw measures the bias), motors still running (a slow turn)
        // count in full.
        let decayed = (excess / vibration.max(f64::MIN_POSITIVE)).min(1.0);
        self.held.push((y, noise_var + excess * decayed * decayed))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_quiet_sample_measures_the_bias_after_the_lookback() {
        let mut s = Settling::new(0.6, 2);
        assert_eq!(s.step(true, 0.01, Some(0.0), 1.0, 0.04, 1.0), None);
        assert_eq!(s.step(false, 0.01, Some(0.0), 2.0, 0.04, 1.0), None);
        assert_eq!(
            s.step(false, 0.01, Some(0.0), 3.0, 0.04, 1.0),
            Some((1.0, 0.04))
        );
    }

    #[test]
    fn even_without_lookback_a_measurement_waits_one_sample() {
        let mut s = Settling::new(0.6, 0);
        assert_eq!(s.step(true, 0.01, Some(0.0), 1.0, 0.04, 1.0), None);
        assert_eq!(
            s.step(false, 0.01, Some(0.0), 2.0, 0.04, 1.0),
            Some((1.0, 0.04))
        );
    }

    #[test]
    fn ringing_that_has_not_decayed_counts_in_full_and_decayed_ringing_little() {
        let mut s = Settling::new(0.6, 0);
        s.step(true, 0.01, Some(0.5), 1.0, 0.04, 0.5);
        let (_, v) = s.step(true, 0.01, Some(0.0), 1.0, 0.04, 1.0).unwrap();
        assert_eq!(v, 0.04 + 0.5);
        s.step(true, 0.01, Some(0.25), 1.0, 0.04, 1.0);
        let (_, v) = s.step(true, 0.01, Some(0.0), 1.0, 0.04, 1.0).unwrap();
        assert_eq!(v, 0.04 + 0.25 * 0.25 * 0.25);
    }

    #[test]
    fn long_after_the_last_turn_quiet_samples_are_not_settling() {
        let mut s = Settling::new(0.05, 0);
        s.step(true, 0.01, Some(0.0), 1.0, 0.04, 1.0);
        let late: Vec<_> = (0..10)
            .map(|_| s.step(false, 0.01, Some(0.0), 1.0, 0.04, 1.0))
            .collect();
        assert!(late[..3].iter().all(Option::is_some), "{late:?}");
        assert!(late[5..].iter().all(Option::is_none), "{late:?}");
    }

    #[test]
    fn before_the_first_turn_nothing_settles() {
        let mut s = Settling::new(0.6, 0);
        for _ in 0..5 {
            assert_eq!(s.step(false, 0.01, Some(0.0), 1.0, 0.04, 1.0), None);
        }
    }

    #[test]
    fn a_loud_sample_drops_the_held_ones() {
        let mut s = Settling::new(0.6, 1);
        s.step(true, 0.01, Some(0.0), 1.0, 0.04, 1.0);
        assert_eq!(s.step(true, 0.01, None, 2.0, 0.04, 1.0), None);
        assert_eq!(s.step(true, 0.01, Some(0.0), 3.0, 0.04, 1.0), None);
    }

    #[test]
    fn stillness_drops_the_held_samples() {
        let mut s = Settling::new(0.6, 1);
        s.step(true, 0.01, Some(0.0), 1.0, 0.04, 1.0);
        s.reset();
        assert_eq!(s.step(false, 0.01, Some(0.0), 2.0, 0.04, 1.0), None);
    }
}
