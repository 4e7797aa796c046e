//! Stage 10: motion bias (paper IV). In motion the z bias differs from the
//! still bias (vibration rectification: the paper measured -0.37 deg/s on the
//! robot against -1.0 on a turntable). The offset k(temperature, vibration)
//! comes from the unit's calibration, interpolated; 0 without one. Optionally
//! refined online from the corrections drift elimination makes: each
//! correction is the heading error accumulated since the previous one, which
//! a rate offset makes grow with the time moved and a scale error with the
//! angle turned (U-turns alternate in sign, so the two separate). They are
//! estimated by recursive least squares (a Kalman filter on a slowly moving
//! state) from a prior of what units are: the gain is large while little is
//! known (one U-turn mostly measures the scale) and shrinks as evidence
//! accumulates; a small random walk keeps slow change followed; and a
//! correction far outside what the estimate and its noise explain (a wrong
//! snap, a run not quite along a wall) is ignored. The rate offset has two
//! parts: the motion offset proper (vibration rectification, persistent)
//! and the still bias's drift since the last still period (the warm-up),
//! which a still period re-measures, so that part is dropped then.

use serde::{Deserialize, Serialize};

use super::calibration::MotionBiasPoint;

/// `[pipeline.motion_bias]`
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MotionBiasConfig {
    /// Apply the calibrated motion bias in motion. Default true.
    pub enabled: bool,
    /// Refine an extra offset and z scale online from drift-elimination
    /// corrections (learns an uncalibrated robot's motion bias and scale
    /// error in a room). Default true.
    pub refine_online: bool,
    /// Prior standard deviation of the online motion offset, deg/s: how far
    /// a unit's offset in motion is from the table (or from 0 without
    /// one). Default 0.04.
    pub refine_prior_dps: f64,
    /// Prior standard deviation of the online scale correction (fraction):
    /// the z scale error of an uncalibrated unit. Default 0.02.
    pub refine_prior_scale: f64,
    /// Heading error one correction carries whatever its interval, degrees:
    /// what drift elimination leaves behind (a partial pull, a run not
    /// exactly along its wall). Default 0.3.
    pub refine_floor_deg: f64,
    /// Angle random walk of the gyro in motion, deg/sqrt(s): a correction
    /// over T s of motion carries this times sqrt(T) of noise. Default 0.05.
    pub refine_arw_deg_per_sqrt_s: f64,
    /// Random walk of the motion offset per second of motion,
    /// deg/s/sqrt(s) (vibration, wear): keeps the gain from vanishing.
    /// Default 0.0002.
    pub refine_offset_walk: f64,
    /// Random walk of the still bias per second of motion, deg/s/sqrt(s):
    /// the warm-up moves the bias while no still period re-measures it; the
    /// drift learnt is dropped when one does. Default 0.004.
    pub refine_drift_walk: f64,
    /// A still period at least this long re-measures the bias, seconds.
    /// Default 2.
    pub refine_still_s: f64,
    /// Random walk of the scale error per second of motion, 1/sqrt(s).
    /// Default 0.00005.
    pub refine_scale_walk: f64,
    /// A correction whose innovation is beyond this many of its standard
    /// deviations is ignored (a wrong snap, a run off its wall); 0: no gate.
    /// Default 4.
    pub refine_gate_sigma: f64,
    /// Largest online offset, deg/s (safety limit). Default 0.5.
    pub refine_max_dps: f64,
    /// Largest online scale correction (fraction, safety limit). Default 0.05.
    pub refine_max_scale: f64,
}

impl Default for MotionBiasConfig {
    fn default() -> Self {
        MotionBiasConfig {
            enabled: true,
            refine_online: true,
            refine_prior_dps: 0.04,
            refine_prior_scale: 0.02,
            refine_floor_deg: 0.3,
            refine_arw_deg_per_sqrt_s: 0.05,
            refine_offset_walk: 0.0002,
            refine_drift_walk: 0.004,
            refine_still_s: 2.0,
            refine_scale_walk: 0.00005,
            refine_gate_sigma: 4.0,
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

/// Online state: motion offset, still-bias drift since the last still
/// period, scale error.
const K: usize = 0;
const D: usize = 1;
const S: usize = 2;

/// The motion-bias model.
#[derive(Clone, Debug)]
pub struct MotionBias {
    cfg: MotionBiasConfig,
    curves: Vec<Curve>,
    /// (motion offset deg/s, drift deg/s, scale fraction).
    theta: [f64; 3],
    p: [[f64; 3]; 3],
    rejected: usize,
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
        let mut p = [[0.0; 3]; 3];
        p[K][K] = nonneg(cfg.refine_prior_dps).powi(2);
        p[S][S] = nonneg(cfg.refine_prior_scale).powi(2);
        MotionBias {
            cfg,
            curves,
            theta: [0.0; 3],
            p,
            rejected: 0,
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
        table + self.online_offset()
    }

    /// Online refinement: drift elimination removed `correction_deg` of
    /// heading error accumulated over `moving_s` seconds of motion in which
    /// the robot turned `turned_deg` (signed).
    ///
    /// The error e = -correction is what is left after the current estimate
    /// (it was applied over the whole interval): e = (d_offset + d_drift) x
    /// T + d_scale x A, so e itself is the innovation and the update is one
    /// Kalman step, with measurement noise from the gyro's angle random walk
    /// over T and a floor for what drift elimination leaves behind.
    pub fn refine(&mut self, correction_deg: f64, moving_s: f64, turned_deg: f64) {
        let usable = correction_deg.is_finite() && moving_s.is_finite() && turned_deg.is_finite();
        if !(self.cfg.enabled && self.cfg.refine_online && usable) {
            return;
        }
        let t = moving_s.max(0.0);
        // Whatever happens to this correction, the truth may have moved.
        self.p[K][K] += nonneg(self.cfg.refine_offset_walk).powi(2) * t;
        self.p[D][D] += nonneg(self.cfg.refine_drift_walk).powi(2) * t;
        self.p[S][S] += nonneg(self.cfg.refine_scale_walk).powi(2) * t;
        if t < 1.0 {
            return;
        }
        let e = -correction_deg;
        let x = [t, t, turned_deg];
        let mut px = [0.0; 3];
        for (i, v) in px.iter_mut().enumerate() {
            *v = (0..3).map(|j| self.p[i][j] * x[j]).sum();
        }
        let r = nonneg(self.cfg.refine_floor_deg).powi(2)
            + nonneg(self.cfg.refine_arw_deg_per_sqrt_s).powi(2) * t;
        let s = (0..3).map(|i| x[i] * px[i]).sum::<f64>() + r;
        if s <= 0.0 {
            return;
        }
        let gate = self.cfg.refine_gate_sigma;
        if gate > 0.0 && e * e > gate * gate * s {
            self.rejected += 1;
            return;
        }
        for i in 0..3 {
            self.theta[i] += px[i] / s * e;
        }
        // P - (P x)(P x)^T / s: symmetric by construction.
        for i in 0..3 {
            for j in 0..3 {
                self.p[i][j] -= px[i] * px[j] / s;
            }
            // Rounding must not make a variance negative.
            self.p[i][i] = self.p[i][i].max(0.0);
        }
        let m = nonneg(self.cfg.refine_max_dps);
        let total = self.theta[K] + self.theta[D];
        if total.abs() > m {
            // Keep the sum within the limit; the drift gives way first.
            self.theta[D] = total.clamp(-m, m) - self.theta[K];
            if self.theta[K].abs() > m {
                self.theta[K] = self.theta[K].clamp(-m, m);
                self.theta[D] = 0.0;
            }
        }
        let ms = nonneg(self.cfg.refine_max_scale);
        self.theta[S] = self.theta[S].clamp(-ms, ms);
    }

    /// A still period of `still_s` seconds ended: if long enough it measured
    /// the bias, drift included, so the drift learnt in motion is dropped.
    pub fn still_measured(&mut self, still_s: f64) {
        if still_s >= self.cfg.refine_still_s {
            self.theta[D] = 0.0;
            for i in 0..3 {
                self.p[D][i] = 0.0;
                self.p[i][D] = 0.0;
            }
        }
    }

    /// Factor the yaw rate is multiplied by in motion (online scale).
    pub fn scale_factor(&self) -> f64 {
        if self.cfg.enabled {
            1.0 - self.theta[S]
        } else {
            1.0
        }
    }

    /// The online part of the offset (motion offset and drift), deg/s.
    pub fn online_offset(&self) -> f64 {
        self.theta[K] + self.theta[D]
    }

    /// Standard deviations of the online (offset deg/s, scale fraction).
    pub fn online_std(&self) -> (f64, f64) {
        let off = self.p[K][K] + self.p[D][D] + 2.0 * self.p[K][D];
        (off.max(0.0).sqrt(), self.p[S][S].max(0.0).sqrt())
    }

    /// Corrections ignored so far as beyond the innovation gate.
    pub fn rejected(&self) -> usize {
        self.rejected
    }
}

/// A configured deviation: negative or NaN counts as 0.
fn nonneg(v: f64) -> f64 {
    if v > 0.0 { v } else { 0.0 }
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

    /// One interval between pulled runs on a unit whose true rate offset
    /// (still drift included) is `k` deg/s and z scale error `sc`: the
    /// heading error left after the current estimate, corrected.
    fn interval(m: &mut MotionBias, k: f64, sc: f64, t: f64, a: f64) {
        let e = (k - m.online_offset()) * t + (sc - (1.0 - m.scale_factor())) * a;
        m.refine(-e, t, a);
    }

    fn learning() -> MotionBias {
        MotionBias::new(MotionBiasConfig::default(), &[])
    }

    #[test]
    fn with_no_corrections_nothing_changes() {
        let mut m = learning();
        m.still_measured(60.0);
        assert_eq!(m.online_offset(), 0.0);
        assert_eq!(m.scale_factor(), 1.0);
        assert_eq!(m.offset(3.0, 2.0), 0.0);
        // Less than a second of motion measures nothing either.
        m.refine(-5.0, 0.5, 90.0);
        assert_eq!((m.online_offset(), m.scale_factor()), (0.0, 1.0));
    }

    #[test]
    fn switched_off_the_refinement_learns_nothing() {
        for cfg in [
            MotionBiasConfig {
                refine_online: false,
                ..MotionBiasConfig::default()
            },
            MotionBiasConfig {
                enabled: false,
                ..MotionBiasConfig::default()
            },
        ] {
            let mut m = MotionBias::new(cfg, &[]);
            m.refine(-1.0, 20.0, 0.0);
            m.refine(-3.6, 20.0, 180.0);
            assert_eq!(m.online_offset(), 0.0);
            assert_eq!(m.scale_factor(), 1.0);
        }
    }

    #[test]
    fn a_drift_without_turning_is_learnt_as_a_rate_offset_with_its_sign() {
        let mut m = learning();
        // The heading drifted +1 deg in 20 s without turning: the rate reads
        // 0.05 deg/s too high, so a positive offset is subtracted.
        m.refine(-1.0, 20.0, 0.0);
        assert!(
            m.online_offset() > 0.03 && m.online_offset() < 0.05,
            "{}",
            m.online_offset()
        );
        assert_eq!(m.scale_factor(), 1.0);
    }

    #[test]
    fn a_scale_error_is_learnt_to_within_15_percent_after_one_u_turn() {
        let mut m = learning();
        interval(&mut m, 0.0, 0.02, 20.0, 180.0);
        let learnt = 1.0 - m.scale_factor();
        assert!((learnt - 0.02).abs() < 0.003, "{learnt}");
        // The U-turn back separates it from an offset.
        interval(&mut m, 0.0, 0.02, 20.0, -180.0);
        let learnt = 1.0 - m.scale_factor();
        assert!((learnt - 0.02).abs() < 0.001, "{learnt}");
        assert!(m.online_offset().abs() < 0.003, "{}", m.online_offset());
        // And the uncertainty has shrunk from the prior's.
        assert!(m.online_std().1 < 0.2 * 0.02, "{:?}", m.online_std());
    }

    #[test]
    fn alternating_turns_separate_a_scale_error_from_an_offset() {
        let mut m = learning();
        // Scale 3 % high and 0.02 deg/s of offset; U-turns alternate.
        for i in 0..40 {
            let a = if i % 2 == 0 { 180.0 } else { -180.0 };
            interval(&mut m, 0.02, 0.03, 30.0, a);
        }
        assert!(
            (m.scale_factor() - 0.97).abs() < 0.001,
            "{}",
            m.scale_factor()
        );
        assert!(
            (m.online_offset() - 0.02).abs() < 0.002,
            "{}",
            m.online_offset()
        );
    }

    #[test]
    fn the_prior_limits_what_one_short_correction_can_do() {
        let mut m = learning();
        // 1 deg in 2 s implies 0.5 deg/s, far beyond what units are (prior
        // 0.04): a short interval is mostly noise and moves little.
        m.refine(-1.0, 2.0, 0.0);
        assert!(
            m.online_offset() > 0.0 && m.online_offset() < 0.08,
            "{}",
            m.online_offset()
        );
    }

    #[test]
    fn a_correction_beyond_the_gate_is_ignored() {
        let mut m = learning();
        for i in 0..10 {
            let a = if i % 2 == 0 { 180.0 } else { -180.0 };
            interval(&mut m, 0.01, 0.015, 20.0, a);
        }
        let before = (m.online_offset(), m.scale_factor());
        // A wrong snap: 7 deg pulled after a straight stretch.
        m.refine(7.0, 20.0, 0.0);
        assert_eq!((m.online_offset(), m.scale_factor()), before);
        assert_eq!(m.rejected(), 1);
        // Without the gate the same correction is taken.
        let cfg = MotionBiasConfig {
            refine_gate_sigma: 0.0,
            ..MotionBiasConfig::default()
        };
        let mut m = MotionBias::new(cfg, &[]);
        for i in 0..10 {
            let a = if i % 2 == 0 { 180.0 } else { -180.0 };
            interval(&mut m, 0.01, 0.015, 20.0, a);
        }
        let off = m.online_offset();
        m.refine(7.0, 20.0, 0.0);
        assert!(m.online_offset() < off - 0.05, "{}", m.online_offset());
        assert_eq!(m.rejected(), 0);
    }

    #[test]
    fn a_still_period_drops_the_drift_but_keeps_the_motion_offset() {
        let mut m = learning();
        let k = 0.03;
        // A still period between every interval: all of it is motion offset.
        for i in 0..20 {
            let a = if i % 2 == 0 { 180.0 } else { -180.0 };
            interval(&mut m, k, 0.0, 20.0, a);
            m.still_measured(5.0);
        }
        assert!(
            (m.online_offset() - k).abs() < 0.003,
            "{}",
            m.online_offset()
        );
        // Then the bias warms away for 200 s with no still period ...
        for i in 0..10 {
            let drift = 0.0003 * 20.0 * (i as f64 + 0.5);
            let a = if i % 2 == 0 { 180.0 } else { -180.0 };
            interval(&mut m, k + drift, 0.0, 20.0, a);
        }
        assert!(m.online_offset() > k + 0.03, "{}", m.online_offset());
        // ... which one short still period does not re-measure, a long one does.
        let warm = m.online_offset();
        m.still_measured(1.0);
        assert_eq!(m.online_offset(), warm);
        m.still_measured(5.0);
        assert!(
            (m.online_offset() - k).abs() < 0.01,
            "{}",
            m.online_offset()
        );
    }

    #[test]
    fn the_safety_limits_bound_the_estimate() {
        let cfg = MotionBiasConfig {
            refine_max_scale: 0.01,
            refine_max_dps: 0.02,
            ..MotionBiasConfig::default()
        };
        let mut m = MotionBias::new(cfg, &[]);
        for i in 0..20 {
            let a = if i % 2 == 0 { 180.0 } else { -180.0 };
            interval(&mut m, 0.05, 0.03, 20.0, a);
        }
        assert!(
            (m.scale_factor() - 0.99).abs() < 1e-12,
            "{}",
            m.scale_factor()
        );
        assert!(
            m.online_offset().abs() <= 0.02 + 1e-12,
            "{}",
            m.online_offset()
        );
    }
}
