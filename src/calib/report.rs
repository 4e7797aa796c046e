//! What the fit found: the estimates with their errors, the calibration file
//! they give, and the summary `calibrate` prints (as a value with `Display`,
//! so that the command decides where it goes).

use std::fmt;

use super::fit::{MIN_STILL_S, MIN_TEMP_SPAN_C};
use crate::pipeline::calibration::{Calibration, MotionBiasPoint};

/// A fitted value with its standard error (`None`: held fixed, or no
/// residual degrees of freedom to estimate it).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Estimate {
    pub value: f64,
    pub std_err: Option<f64>,
    pub fixed: bool,
}

impl Estimate {
    pub(super) fn fixed(value: f64) -> Self {
        Estimate {
            value,
            std_err: None,
            fixed: true,
        }
    }

    pub(super) fn fitted(value: f64, std_err: Option<f64>) -> Self {
        Estimate {
            value,
            std_err,
            fixed: false,
        }
    }

    pub(super) fn describe(&self, unit: &str, digits: usize) -> String {
        let unit = if unit.is_empty() {
            String::new()
        } else {
            format!(" {unit}")
        };
        match (self.fixed, self.std_err) {
            (true, _) => format!("{:.*}{unit} (fixed)", digits, self.value),
            (false, Some(se)) => format!("{:.*} +- {:.*}{unit}", digits, self.value, digits, se),
            (false, None) => format!(
                "{:.*}{unit} (no residual to estimate its error)",
                digits, self.value
            ),
        }
    }
}

/// What `calibrate` fitted.
#[derive(Clone, Debug, PartialEq)]
pub struct Fitted {
    pub scale_z: Estimate,
    pub tilt_xz: Estimate,
    pub tilt_yz: Estimate,
    /// Motion bias relative to the start-up mean, deg/s.
    pub k0_dps: Estimate,
    /// deg/s per (deg/s)^2 of vibration; `None` when not determined (0).
    pub k_vibration: Option<Estimate>,
    /// Correlation of the k0 and k_vibration estimates in the regression
    /// (`None` unless both are fitted): the bias in motion at a vibration
    /// near the data is known better than the two terms apart.
    pub k0_kv_correlation: Option<f64>,
    /// deg/s per degC of the motion bias itself; `None` when not determined (0).
    pub k_temperature: Option<Estimate>,
    /// What each motion leaves in the heading beyond k x its duration, deg
    /// (measured units); `None` when not determined (0).
    pub stop_deg: Option<Estimate>,
    /// How far the gyro runs behind the truth column, s (the chip's
    /// low-pass, the stamps); fitted so that it does not bias the rest, not
    /// in the file. `None`: not determined (no rate changes in the rows).
    pub delay_s: Option<Estimate>,
    /// deg/s per degC of the still (zero-rate) bias, from the still samples
    /// after start-up; `None` when the still data span too little temperature.
    pub bias_tempco: Option<Estimate>,
    /// Regression rows (motion chunks) and their weighted residual rms, deg.
    pub rows: usize,
    pub residual_rms_deg: f64,
    /// Mean vibration over the motion samples, (deg/s)^2.
    pub mean_vibration: f64,
    /// 5th and 95th percentile of the chunks' mean vibration, (deg/s)^2.
    pub vibration_range: (f64, f64),
    /// Parameters left out and why.
    pub notes: Vec<String>,
}

impl Fitted {
    /// The calibration file's contents. The file's conventions differ from
    /// the fit's: its scale is true/measured (the inverse of `scale_z`), the
    /// motion bias is in scaled (true) units and a table over vibration (two points spanning the
    /// calibration data when `k_vibration` is fitted: the pipeline clamps
    /// outside them rather than extrapolate), and the temperature term is the
    /// z bias slope `bias_tempco_dps_per_c`: the still bias slope plus any
    /// motion-bias slope (both relative to the start-up bias).
    pub fn calibration(&self) -> Calibration {
        // The pipeline subtracts the offset after applying the scale.
        let point = |v: f64| MotionBiasPoint {
            vibration: v,
            temperature_c: 0.0,
            offset_dps: self.motion_bias_at(v) / self.scale_z.value,
        };
        let (lo, hi) = self.vibration_range;
        // The fit is a line in the vibration: the table holds it from the
        // low end of what the runs saw (below it the 1 s vibration window
        // lags the motors starting, flat is safer) to twice the high end (a
        // rougher floor than the calibration runs'), and is flat beyond.
        let motion_bias = if self.k_vibration.is_some() && hi > lo {
            vec![point(lo), point(2.0 * hi)]
        } else {
            vec![point(self.mean_vibration)]
        };
        Calibration {
            scale: [1.0, 1.0, 1.0 / self.scale_z.value],
            tilt: Some([self.tilt_xz.value, self.tilt_yz.value]),
            bias_tempco_dps_per_c: match (self.bias_tempco, self.k_temperature) {
                (None, None) => None,
                (b, k) => Some(
                    (b.map_or(0.0, |e| e.value) + k.map_or(0.0, |e| e.value)) / self.scale_z.value,
                ),
            },
            motion_bias,
            motion_bias_std_dps: self.motion_bias_std_dps(),
            scale_std: self.scale_z.std_err.map(|e| e / self.scale_z.value),
            motion_bias_stop_deg: self.stop_deg.map(|e| e.value / self.scale_z.value),
            motion_bias_stop_std_deg: self
                .stop_deg
                .and_then(|e| e.std_err)
                .map(|se| se / self.scale_z.value),
            ..Calibration::default()
        }
    }

    /// Standard error of the bias in motion the table gives, deg/s: k0's
    /// and k_vibration's at the high end of the vibration the runs saw,
    /// added as if independent (true units). That is conservative: with
    /// their correlation counted ([`Self::motion_bias_se_at`]) it is about
    /// half, and the online estimate, starting from it, then leans on the
    /// table more than the runs after a calibration bear out (the
    /// motion-bias sweep's robot after `calibrate` with the fan: 0.1-0.3 deg
    /// worse at the median).
    fn motion_bias_std_dps(&self) -> Option<f64> {
        let k0 = self.k0_dps.std_err?;
        let kv = self
            .k_vibration
            .map_or(Some(0.0), |e| e.std_err.map(|s| s * self.vibration_range.1))?;
        Some(k0.hypot(kv) / self.scale_z.value)
    }

    /// The bias in motion `k0 + k_vibration x vibration`, deg/s (measured
    /// units; the table divides it by `scale_z`).
    pub fn motion_bias_at(&self, vibration: f64) -> f64 {
        self.k0_dps.value + self.k_vibration.map_or(0.0, |e| e.value) * vibration
    }

    /// Standard error of `k0 + k_vibration x vibration`, deg/s (measured
    /// units), their correlation counted (k0's standard error may have been
    /// widened by the refinement; the correlation is the regression's).
    pub fn motion_bias_se_at(&self, vibration: f64) -> Option<f64> {
        let k0 = self.k0_dps.std_err?;
        let kv = self
            .k_vibration
            .map_or(Some(0.0), |e| e.std_err.map(|s| s * vibration))?;
        let rho = self.k0_kv_correlation.unwrap_or(0.0);
        Some((k0 * k0 + kv * kv + 2.0 * rho * k0 * kv).max(0.0).sqrt())
    }

    /// A human summary, one parameter a line (each line ends in a newline).
    pub fn report(&self) -> Report<'_> {
        Report(self)
    }
}

/// The summary of a fit, one parameter a line.
#[derive(Clone, Copy, Debug)]
pub struct Report<'a>(&'a Fitted);

impl fmt::Display for Report<'_> {
    fn fmt(&self, s: &mut fmt::Formatter<'_>) -> fmt::Result {
        let f = self.0;
        // The fit's scale_z is measured/true; the file holds its inverse
        // (the factor the pipeline multiplies by): say both, so that the
        // file's number is recognised.
        writeln!(
            s,
            "scale_z        = {}  (measured/true; the file's scale[2] = 1/scale_z = {:.5})",
            f.scale_z.describe("", 5),
            1.0 / f.scale_z.value
        )?;
        writeln!(s, "tilt_xz        = {}", f.tilt_xz.describe("", 5))?;
        writeln!(s, "tilt_yz        = {}", f.tilt_yz.describe("", 5))?;
        writeln!(
            s,
            "k0             = {}  (bias in motion; the file's motion_bias offset_dps = \
             (k0 + k_vibration x vibration) / scale_z)",
            f.k0_dps.describe("dps", 4)
        )?;
        match &f.k_vibration {
            Some(e) => writeln!(s, "k_vibration    = {}", e.describe("dps/dps^2", 4))?,
            None => writeln!(s, "k_vibration    = not fitted (0)")?,
        }
        match &f.k_temperature {
            Some(e) => writeln!(s, "k_temperature  = {}", e.describe("dps/degC", 4))?,
            None => writeln!(s, "k_temperature  = not fitted (0)")?,
        }
        match &f.stop_deg {
            Some(e) => writeln!(
                s,
                "stop           = {}  (what each motion leaves beyond k x its duration: the \
                 motors' lag; the file's motion_bias_stop_deg = stop / scale_z)",
                e.describe("deg", 4)
            )?,
            None => writeln!(s, "stop           = not fitted (0)")?,
        }
        if let Some(e) = &f.delay_s {
            let ms = Estimate {
                value: e.value * 1e3,
                std_err: e.std_err.map(|v| v * 1e3),
                ..*e
            };
            writeln!(
                s,
                "delay          = {}  (the gyro behind the truth: the chip's low-pass, the \
                 stamps; not in the file)",
                ms.describe("ms", 2)
            )?;
        }
        match &f.bias_tempco {
            Some(e) => writeln!(s, "bias_tempco    = {}", e.describe("dps/degC", 4))?,
            None => writeln!(
                s,
                "bias_tempco    = not fitted (still data span under {MIN_TEMP_SPAN_C} degC or {MIN_STILL_S} s)"
            )?,
        }
        writeln!(
            s,
            "{} motion chunks, residual rms {:.3} deg, mean vibration {:.4} dps^2",
            f.rows, f.residual_rms_deg, f.mean_vibration
        )?;
        for n in &f.notes {
            writeln!(s, "note: {n}")?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fitted() -> Fitted {
        Fitted {
            scale_z: Estimate::fitted(1.01, Some(0.0002)),
            tilt_xz: Estimate::fitted(0.014, Some(0.0001)),
            tilt_yz: Estimate::fixed(0.0),
            k0_dps: Estimate::fitted(0.3, None),
            k_vibration: Some(Estimate::fitted(0.1, Some(0.01))),
            k0_kv_correlation: None,
            k_temperature: None,
            stop_deg: Some(Estimate::fitted(0.26, Some(0.01))),
            delay_s: None,
            bias_tempco: None,
            rows: 42,
            residual_rms_deg: 0.1234,
            mean_vibration: 1.5,
            vibration_range: (0.5, 2.5),
            notes: vec!["something".into()],
        }
    }

    #[test]
    fn the_report_says_each_parameter_and_how_well_it_is_known() {
        let text = fitted().report().to_string();
        let want = "\
scale_z        = 1.01000 +- 0.00020  (measured/true; the file's scale[2] = 1/scale_z = 0.99010)
tilt_xz        = 0.01400 +- 0.00010
tilt_yz        = 0.00000 (fixed)
k0             = 0.3000 dps (no residual to estimate its error)  (bias in motion; the file's motion_bias offset_dps = (k0 + k_vibration x vibration) / scale_z)
k_vibration    = 0.1000 +- 0.0100 dps/dps^2
k_temperature  = not fitted (0)
stop           = 0.2600 +- 0.0100 deg  (what each motion leaves beyond k x its duration: the motors' lag; the file's motion_bias_stop_deg = stop / scale_z)
bias_tempco    = not fitted (still data span under 2 degC or 60 s)
42 motion chunks, residual rms 0.123 deg, mean vibration 1.5000 dps^2
note: something
";
        assert_eq!(text, want);
    }

    #[test]
    fn the_bias_in_motion_at_a_vibration_counts_the_terms_correlation() {
        let f = Fitted {
            k0_dps: Estimate::fitted(0.3, Some(0.03)),
            k_vibration: Some(Estimate::fitted(0.1, Some(0.01))),
            ..fitted()
        };
        // Independent: added in quadrature (0.03 and 0.01 x 4).
        assert!((f.motion_bias_se_at(4.0).unwrap() - 0.05).abs() < 1e-12);
        // Anticorrelated, as k0 and the slope are when the runs' vibration
        // is far from 0: known better near the data than either term.
        let g = Fitted {
            k0_kv_correlation: Some(-0.9),
            ..f.clone()
        };
        let se = g.motion_bias_se_at(4.0).unwrap();
        assert!((se - (0.0025f64 - 2.0 * 0.9 * 0.03 * 0.04).sqrt()).abs() < 1e-12);
        assert!(se < 0.03);
        // The file's statement stays the conservative one.
        assert_eq!(
            g.calibration().motion_bias_std_dps,
            f.calibration().motion_bias_std_dps
        );
    }

    #[test]
    fn a_fitted_vibration_term_gives_a_line_from_the_low_end_to_twice_the_high_end() {
        let f = fitted();
        let c = f.calibration();
        assert_eq!(c.scale, [1.0, 1.0, 1.0 / 1.01]);
        assert_eq!(c.tilt, Some([0.014, 0.0]));
        assert_eq!(c.bias_tempco_dps_per_c, None);
        assert_eq!(c.motion_bias.len(), 2);
        assert_eq!(c.motion_bias[0].vibration, 0.5);
        assert_eq!(c.motion_bias[1].vibration, 5.0);
        assert!((c.motion_bias[1].offset_dps - (0.3 + 0.1 * 5.0) / 1.01).abs() < 1e-15);
    }

    #[test]
    fn without_a_vibration_term_the_table_is_one_point_at_the_mean() {
        let f = Fitted {
            k_vibration: None,
            k0_kv_correlation: None,
            bias_tempco: Some(Estimate::fitted(0.02, Some(0.001))),
            k_temperature: Some(Estimate::fixed(0.01)),
            ..fitted()
        };
        let c = f.calibration();
        assert_eq!(c.motion_bias.len(), 1);
        assert_eq!(c.motion_bias[0].vibration, 1.5);
        assert!((c.bias_tempco_dps_per_c.unwrap() - 0.03 / 1.01).abs() < 1e-15);
    }
}
