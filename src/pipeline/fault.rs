//! Stage 3: stuck-sensor detection: the same raw value on all three axes for far
//! longer than the noise allows means the sensor (or its bus) is frozen.

use serde::{Deserialize, Serialize};

/// `[pipeline.fault]`
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FaultConfig {
    /// Detect a stuck sensor. Default true.
    pub enabled: bool,
    /// Identical raw samples on all axes for this long is a fault, seconds. Default 2.
    pub stuck_s: f64,
    /// ... and at least this many samples. Default 50.
    pub stuck_samples: u32,
}

impl Default for FaultConfig {
    fn default() -> Self {
        FaultConfig {
            enabled: true,
            stuck_s: 2.0,
            stuck_samples: 50,
        }
    }
}

/// Flags a sensor whose raw output has not changed for `stuck_s` seconds
/// and `stuck_samples` samples (both: a gap alone does not make one repeat
/// a fault, nor a short burst of repeats at a fast rate).
#[derive(Clone, Debug)]
pub struct StuckSensor {
    cfg: FaultConfig,
    last: Option<[i16; 3]>,
    same_n: u32,
    same_s: f64,
}

impl StuckSensor {
    pub fn new(cfg: FaultConfig) -> Self {
        StuckSensor {
            cfg,
            last: None,
            same_n: 0,
            same_s: 0.0,
        }
    }

    /// True while the sensor looks stuck.
    pub fn step(&mut self, raw: [i16; 3], dt: f64) -> bool {
        if !self.cfg.enabled {
            return false;
        }
        if self.last == Some(raw) {
            self.same_n = self.same_n.saturating_add(1);
            self.same_s += dt;
        } else {
            self.same_n = 0;
            self.same_s = 0.0;
            self.last = Some(raw);
        }
        self.same_n >= self.cfg.stuck_samples && self.same_s >= self.cfg.stuck_s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_frozen_output_is_a_fault_and_a_change_clears_it() {
        let mut d = StuckSensor::new(FaultConfig::default());
        let mut stuck = false;
        for _ in 0..300 {
            stuck = d.step([5, -3, 100], 0.01);
        }
        assert!(stuck);
        assert!(!d.step([5, -3, 101], 0.01));
    }

    #[test]
    fn a_short_repeat_is_not_a_fault() {
        let mut d = StuckSensor::new(FaultConfig::default());
        let stuck = (0..100).any(|_| d.step([1, 1, 1], 0.01));
        assert!(!stuck);
    }
}
