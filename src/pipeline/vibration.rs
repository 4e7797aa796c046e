//! Stage 8: vibration (paper IV): the variance of the silent-axis residuals
//! r_x, r_y over a sliding window (about 1 s), O(1) per sample.

use serde::{Deserialize, Serialize};

use super::window::Window;

/// `[pipeline.vibration]`
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VibrationConfig {
    /// Measure vibration; false: vibration reads 0. Default true.
    pub enabled: bool,
    /// Sliding window, seconds. Default 1.0.
    pub window_s: f64,
}

impl Default for VibrationConfig {
    fn default() -> Self {
        VibrationConfig {
            enabled: true,
            window_s: 1.0,
        }
    }
}

/// Sliding variance of (r_x, r_y).
#[derive(Clone, Debug)]
pub struct Vibration {
    enabled: bool,
    win: Window<2>,
}

impl Vibration {
    pub fn new(cfg: &VibrationConfig, period_s: f64) -> Self {
        let n = ((cfg.window_s / period_s.max(1e-6)).round() as usize).clamp(2, 1 << 16);
        Vibration {
            enabled: cfg.enabled,
            win: Window::new(n),
        }
    }

    /// Pushes the residuals; returns vibr = (var r_x + var r_y) / 2, (deg/s)^2.
    pub fn step(&mut self, r: [f64; 2]) -> f64 {
        if !self.enabled {
            return 0.0;
        }
        self.win.push(r);
        self.value()
    }

    pub fn value(&self) -> f64 {
        if !self.enabled {
            return 0.0;
        }
        0.5 * (self.win.var(0) + self.win.var(1))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vibration_is_the_residual_variance_and_ignores_a_constant_offset() {
        let mut v = Vibration::new(&VibrationConfig::default(), 0.01);
        let mut out = 0.0;
        for k in 0..1000 {
            let s = (2.0 * std::f64::consts::PI * 20.0 * k as f64 * 0.01 + 0.3).sin();
            out = v.step([5.0 + 2.0 * s, -3.0]);
        }
        // var of 2 sin = 2, averaged with 0.
        assert!((out - 1.0).abs() < 0.05, "{out}");
    }

    #[test]
    fn vibration_falls_back_once_the_window_has_passed() {
        let mut v = Vibration::new(&VibrationConfig::default(), 0.01);
        for k in 0..300 {
            v.step([if k % 2 == 0 { 1.0 } else { -1.0 }, 0.0]);
        }
        assert!(v.value() > 0.4);
        for _ in 0..100 {
            v.step([0.0, 0.0]);
        }
        assert!(v.value() < 1e-12);
    }
}
