//! Repeated output: the same raw X, Y, Z triple sample after sample, which
//! a live gyro's noise never gives. This one flags the samples as they are
//! acquired (`Flags::SENSOR_FAULT`, counted as `stuck`), by a count alone; the
//! pipeline's own stuck check (`pipeline::fault`) is a different judgement,
//! over a count and a duration of sample time.

/// Counts consecutive identical X, Y, Z samples. A live gyro's noise (a few
/// digits rms even at 2000 dps) makes long runs of identical triples
/// practically impossible, so a run of `threshold` marks the sensor stuck.
#[derive(Clone, Debug)]
pub struct RepeatedOutput {
    threshold: u32,
    last: Option<[i16; 3]>,
    run: u32,
}

impl RepeatedOutput {
    pub fn new(threshold: u32) -> Self {
        RepeatedOutput {
            threshold: threshold.max(2),
            last: None,
            run: 0,
        }
    }

    /// True while the output is stuck (this sample and the `threshold - 1`
    /// before it are identical).
    pub fn observe(&mut self, raw: [i16; 3]) -> bool {
        if self.last == Some(raw) {
            self.run = self.run.saturating_add(1);
        } else {
            self.last = Some(raw);
            self.run = 1;
        }
        self.run >= self.threshold
    }

    pub fn reset(&mut self) {
        self.last = None;
        self.run = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn repeated_output_needs_a_full_run_of_identical_samples() {
        let mut d = RepeatedOutput::new(4);
        assert!(!d.observe([1, 2, 3]));
        assert!(!d.observe([1, 2, 3]));
        assert!(!d.observe([1, 2, 3]));
        assert!(d.observe([1, 2, 3]));
        assert!(!d.observe([1, 2, 4]));
    }
}
