//! Stage 7: inclination (paper III.D.2, extended). The z axis is not exactly
//! vertical, so a turn shows on x and y in proportion to the yaw rate. During
//! turns w_x and w_y are regressed on w_z by recursive least squares with
//! forgetting (one coefficient each, biases already removed): a_xz, a_yz.
//! The vertical in sensor coordinates is u = (a_xz, a_yz, 1)/|.| and the yaw
//! rate is w . u (the paper corrects only the silent axes).

use serde::{Deserialize, Serialize};

/// `[pipeline.inclination]`
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct InclinationConfig {
    /// Estimate the tilt and project onto the vertical; false: yaw rate = w_z. Default true.
    pub enabled: bool,
    /// Only samples turning faster than this feed the regression, deg/s. Default 10.
    pub min_rate_dps: f64,
    /// Forgetting time constant of the regression, seconds. Default 300.
    pub memory_s: f64,
    /// Evidence needed before the estimate is used: sum of w_z^2 dt, (deg/s)^2 s.
    /// Default 2000 (about 2.5 s at 30 deg/s).
    pub min_evidence: f64,
    /// Largest |a| accepted (tan of the tilt). Default 0.2 (11 deg).
    pub max_coeff: f64,
}

impl Default for InclinationConfig {
    fn default() -> Self {
        InclinationConfig {
            enabled: true,
            min_rate_dps: 10.0,
            memory_s: 300.0,
            min_evidence: 2000.0,
            max_coeff: 0.2,
        }
    }
}

/// The tilt estimator.
#[derive(Clone, Debug)]
pub struct Inclination {
    cfg: InclinationConfig,
    szz: f64,
    sxz: f64,
    syz: f64,
    prior: Option<[f64; 2]>,
    a: [f64; 2],
    u: [f64; 3],
}

impl Inclination {
    /// `prior`: coefficients from a calibration, used until the regression
    /// has enough evidence of its own (and as its starting point).
    pub fn new(cfg: InclinationConfig, prior: Option<[f64; 2]>) -> Self {
        let mut inc = Inclination {
            cfg,
            szz: 0.0,
            sxz: 0.0,
            syz: 0.0,
            prior,
            a: [0.0; 2],
            u: [0.0, 0.0, 1.0],
        };
        if let Some(p) = prior {
            inc.set_coeffs(p);
        }
        inc
    }

    fn set_coeffs(&mut self, a: [f64; 2]) {
        let m = self.cfg.max_coeff;
        self.a = a.map(|v| v.clamp(-m, m));
        let norm = (1.0 + self.a[0] * self.a[0] + self.a[1] * self.a[1]).sqrt();
        self.u = [self.a[0] / norm, self.a[1] / norm, 1.0 / norm];
    }

    /// (a_xz, a_yz).
    pub fn coeffs(&self) -> [f64; 2] {
        self.a
    }

    /// The estimated vertical in sensor coordinates (unit vector).
    pub fn vertical(&self) -> [f64; 3] {
        self.u
    }

    /// One sample of bias-corrected rates; `dt` seconds; `turning` allows the update.
    pub fn step(&mut self, c: &[f64; 3], dt: f64, usable: bool) {
        if !self.cfg.enabled || !usable || c[2].abs() < self.cfg.min_rate_dps {
            return;
        }
        // First-order forgetting factor (dt << memory): no exp on the hot path.
        let lambda = (1.0 - dt / self.cfg.memory_s.max(1e-3)).max(0.0);
        self.szz = lambda * self.szz + c[2] * c[2] * dt;
        self.sxz = lambda * self.sxz + c[0] * c[2] * dt;
        self.syz = lambda * self.syz + c[1] * c[2] * dt;
        if self.szz >= self.cfg.min_evidence {
            // The prior acts as one min_evidence worth of pseudo-data.
            let (pa, pw) = match self.prior {
                Some(p) => (p, self.cfg.min_evidence),
                None => ([0.0; 2], 0.0),
            };
            let d = self.szz + pw;
            self.set_coeffs([(self.sxz + pw * pa[0]) / d, (self.syz + pw * pa[1]) / d]);
        }
    }

    /// The yaw rate: the projection of `c` onto the vertical.
    pub fn yaw_rate(&self, c: &[f64; 3]) -> f64 {
        if !self.cfg.enabled {
            return c[2];
        }
        c[0] * self.u[0] + c[1] * self.u[1] + c[2] * self.u[2]
    }

    /// Silent-axis residuals r_x = c_x - a_xz c_z, r_y = c_y - a_yz c_z.
    pub fn residuals(&self, c: &[f64; 3]) -> [f64; 2] {
        [c[0] - self.a[0] * c[2], c[1] - self.a[1] * c[2]]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tilted(rate: f64, tilt_deg: f64, azimuth_deg: f64) -> [f64; 3] {
        let (t, p) = (tilt_deg.to_radians(), azimuth_deg.to_radians());
        [
            rate * t.sin() * p.cos(),
            rate * t.sin() * p.sin(),
            rate * t.cos(),
        ]
    }

    #[test]
    fn tilt_is_learned_in_turns_and_the_projection_restores_the_yaw_rate() {
        let mut inc = Inclination::new(InclinationConfig::default(), None);
        for k in 0..4000 {
            let r = if (k / 400) % 2 == 0 { 90.0 } else { -90.0 };
            inc.step(&tilted(r, 2.0, 30.0), 0.01, true);
        }
        let a = inc.coeffs();
        let t = 2.0f64.to_radians().tan();
        assert!((a[0] - t * 30f64.to_radians().cos()).abs() < 1e-6);
        assert!((a[1] - t * 30f64.to_radians().sin()).abs() < 1e-6);
        let c = tilted(90.0, 2.0, 30.0);
        assert!((inc.yaw_rate(&c) - 90.0).abs() < 1e-6);
        let r = inc.residuals(&c);
        assert!(r[0].abs() < 1e-6 && r[1].abs() < 1e-6);
    }

    #[test]
    fn slow_samples_do_not_feed_the_regression() {
        let mut inc = Inclination::new(InclinationConfig::default(), None);
        for _ in 0..100_000 {
            inc.step(&[0.5, 0.5, 5.0], 0.01, true);
        }
        assert_eq!(inc.coeffs(), [0.0, 0.0]);
    }

    #[test]
    fn a_calibrated_tilt_is_used_before_the_regression_has_evidence() {
        let inc = Inclination::new(InclinationConfig::default(), Some([0.02, -0.01]));
        assert_eq!(inc.coeffs(), [0.02, -0.01]);
        let c = [0.02 * 50.0, -0.01 * 50.0, 50.0];
        let norm = (1.0f64 + 0.0004 + 0.0001).sqrt();
        assert!((inc.yaw_rate(&c) - 50.0 * norm).abs() < 1e-9);
    }

    #[test]
    fn switched_off_the_yaw_rate_is_w_z() {
        let cfg = InclinationConfig {
            enabled: false,
            ..InclinationConfig::default()
        };
        let mut inc = Inclination::new(cfg, None);
        for _ in 0..1000 {
            inc.step(&tilted(90.0, 3.0, 0.0), 0.01, true);
        }
        assert_eq!(inc.yaw_rate(&[1.0, 2.0, 3.0]), 3.0);
    }
}
