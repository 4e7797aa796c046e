//! Stage 7: motion bias (paper IV). In motion the z bias differs from the
//! still bias (vibration rectification: the paper measured -0.37 deg/s on the
//! robot against -1.0 on a turntable). The offset k(temperature, vibration)
//! comes from the unit's calibration, interpolated; 0 without one. Optionally
//! refined online from the corrections drift elimination makes: each
//! correction is the heading error accumulated since the previous one, which
//! a rate offset makes grow with the time moved and a scale error with the
//! angle turned (U-turns alternate in sign, so the two separate); a
//! normalised LMS step on both keeps them small where no calibration is.

use serde::{Deserialize, Serialize};

use super::calibration::MotionBiasPoint;

/// `[pipeline.motion_bias]`
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MotionBiasConfig {
    /// Apply the calibrated motion bias in motion. Default true.
    pub enabled: bool,
    /// Refine an extra offset online from drift-elimination corrections
    /// (learns an uncalibrated robot's motion bias in a room). Default true.
    pub refine_online: bool,
    /// Fraction of the bias implied by one correction taken over. Default 0.2.
    pub refine_gain: f64,
    /// Largest online offset, deg/s. Default 0.5.
    pub refine_max_dps: f64,
    /// Largest online scale correction (fraction). Default 0.05.
    pub refine_max_scale: f64,
}

impl Default for MotionBiasConfig {
    fn default() -> Self {
        MotionBiasConfig {
            enabled: true,
            refine_online: true,
            refine_gain: 0.2,
            refine_max_dps: 0.5,
            refine_max_scale: 0.05,
        }
    }
}

/// One temperature's curve: (vibration, offset) sorted by vibration.
#[derive(Clone, Debug)]
struct Curve {
    temp: f64,
    pts: Vec<(f64, f64)>,
}

impl Curve {
    fn at(&self, v: f64) -> f64 {
        interp(&self.pts, v)
    }
}

/// Piecewise-linear interpolation over sorted (x, y), clamped at the ends.
fn interp(pts: &[(f64, f64)], x: f64) -> f64 {
    match pts {
        [] => 0.0,
        [p] => p.1,
        _ => {
            if x <= pts[0].0 {
                return pts[0].1;
            }
            let last = pts[pts.len() - 1];
            if x >= last.0 {
                return last.1;
            }
            let i = pts.partition_point(|p| p.0 <= x);
            let (a, b) = (pts[i - 1], pts[i]);
            if b.0 == a.0 {
                return b.1;
            }
            a.1 + (b.1 - a.1) * (x - a.0) / (b.0 - a.0)
        }
    }
}

/// The motion-bias model.
#[derive(Clone, Debug)]
pub struct MotionBias {
    cfg: MotionBiasConfig,
    curves: Vec<Curve>,
    online: f64,
    online_scale: f64,
}

impl MotionBias {
    pub fn new(cfg: MotionBiasConfig, points: &[MotionBiasPoint]) -> Self {
        let mut pts: Vec<&MotionBiasPoint> = points.iter().collect();
        pts.sort_by(|a, b| {
            a.temperature_c
                .total_cmp(&b.temperature_c)
                .then(a.vibration.total_cmp(&b.vibration))
        });
        let mut curves: Vec<Curve> = Vec::new();
        for p in pts {
            match curves.last_mut() {
                Some(c) if c.temp == p.temperature_c => c.pts.push((p.vibration, p.offset_dps)),
                _ => curves.push(Curve {
                    temp: p.temperature_c,
                    pts: vec![(p.vibration, p.offset_dps)],
                }),
            }
        }
        MotionBias {
            cfg,
            curves,
            online: 0.0,
            online_scale: 0.0,
        }
    }

    /// The offset to subtract from the yaw rate in motion, deg/s.
    pub fn offset(&self, temperature_c: f64, vibration: f64) -> f64 {
        if !self.cfg.enabled {
            return 0.0;
        }
        let c = &self.curves;
        let table = match c.len() {
            0 => 0.0,
            1 => c[0].at(vibration),
            _ => {
                let i = c.partition_point(|k| k.temp <= temperature_c);
                if i == 0 {
                    c[0].at(vibration)
                } else if i == c.len() {
                    c[c.len() - 1].at(vibration)
                } else {
                    let (a, b) = (&c[i - 1], &c[i]);
                    let f = (temperature_c - a.temp) / (b.temp - a.temp);
                    a.at(vibration) * (1.0 - f) + b.at(vibration) * f
                }
            }
        };
        table + self.online
    }

    /// Online refinement: drift elimination removed `correction_deg` of
    /// heading error accumulated over `moving_s` seconds of motion in which
    /// the robot turned `turned_deg` (signed).
    pub fn refine(&mut self, correction_deg: f64, moving_s: f64, turned_deg: f64) {
        if !(self.cfg.enabled && self.cfg.refine_online) || moving_s < 1.0 {
            return;
        }
        // Error e = -correction = offset x T + scale x A; regressors scaled
        // to a minute and a half turn so both count alike.
        const T_REF: f64 = 60.0;
        const A_REF: f64 = 180.0;
        let e = -correction_deg;
        let x = [moving_s / T_REF, turned_deg / A_REF];
        let norm = x[0] * x[0] + x[1] * x[1];
        let g = self.cfg.refine_gain * e / norm;
        let m = self.cfg.refine_max_dps;
        self.online = (self.online + g * x[0] / T_REF).clamp(-m, m);
        let ms = self.cfg.refine_max_scale;
        self.online_scale = (self.online_scale + g * x[1] / A_REF).clamp(-ms, ms);
    }

    /// Factor the yaw rate is multiplied by in motion (online scale).
    pub fn scale_factor(&self) -> f64 {
        if self.cfg.enabled {
            1.0 - self.online_scale
        } else {
            1.0
        }
    }

    pub fn online_offset(&self) -> f64 {
        self.online
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(vibration: f64, temperature_c: f64, offset_dps: f64) -> MotionBiasPoint {
        MotionBiasPoint {
            vibration,
            temperature_c,
            offset_dps,
        }
    }

    #[test]
    fn without_calibration_the_offset_is_zero() {
        let m = MotionBias::new(MotionBiasConfig::default(), &[]);
        assert_eq!(m.offset(3.0, 2.0), 0.0);
    }

    #[test]
    fn offset_is_interpolated_in_vibration_and_clamped_outside() {
        let m = MotionBias::new(
            MotionBiasConfig::default(),
            &[p(1.0, 0.0, -0.2), p(3.0, 0.0, -0.6)],
        );
        assert!((m.offset(0.0, 2.0) + 0.4).abs() < 1e-12);
        assert_eq!(m.offset(0.0, 0.0), -0.2);
        assert_eq!(m.offset(9.0, 10.0), -0.6);
    }

    #[test]
    fn offset_is_interpolated_between_temperatures() {
        let pts = [p(1.0, 0.0, -0.2), p(1.0, 10.0, -0.4), p(3.0, 10.0, -0.8)];
        let m = MotionBias::new(MotionBiasConfig::default(), &pts);
        // At 5 degC and vibration 3: halfway between -0.2 (clamped) and -0.8.
        assert!((m.offset(5.0, 3.0) + 0.5).abs() < 1e-12);
    }

    #[test]
    fn switched_off_the_offset_is_zero() {
        let cfg = MotionBiasConfig {
            enabled: false,
            ..MotionBiasConfig::default()
        };
        let m = MotionBias::new(cfg, &[p(1.0, 0.0, -0.2)]);
        assert_eq!(m.offset(0.0, 1.0), 0.0);
    }

    #[test]
    fn online_refinement_moves_towards_the_implied_bias_only_when_enabled() {
        let off = MotionBiasConfig {
            refine_online: false,
            ..MotionBiasConfig::default()
        };
        let mut m = MotionBias::new(off, &[]);
        m.refine(-10.0, 100.0, 0.0);
        assert_eq!(m.online_offset(), 0.0);
        let cfg = MotionBiasConfig {
            refine_online: true,
            ..MotionBiasConfig::default()
        };
        let mut m = MotionBias::new(cfg, &[]);
        // The heading had drifted +10 deg in 100 s without turning: rate
        // 0.1 deg/s too high.
        m.refine(-10.0, 100.0, 0.0);
        assert!((m.online_offset() - 0.02).abs() < 1e-12);
        assert_eq!(m.scale_factor(), 1.0);
    }

    #[test]
    fn alternating_turns_separate_a_scale_error_from_an_offset() {
        let cfg = MotionBiasConfig {
            refine_online: true,
            refine_gain: 0.5,
            ..MotionBiasConfig::default()
        };
        let mut m = MotionBias::new(cfg, &[]);
        // True: scale 3 % high, no offset; U-turns alternate +-180 deg, 30 s apart.
        for i in 0..60 {
            let a = if i % 2 == 0 { 180.0 } else { -180.0 };
            let err =
                0.03 * a * (1.0 - (1.0 - m.scale_factor()) / 0.03) + 30.0 * (-m.online_offset());
            m.refine(-err, 30.0, a);
        }
        assert!(
            (m.scale_factor() - 0.97).abs() < 0.003,
            "{}",
            m.scale_factor()
        );
        assert!(m.online_offset().abs() < 0.005, "{}", m.online_offset());
    }
}
