//! A unit's calibration as the pipeline takes it: the values of the TOML
//! file that `calibrate` writes and `run`, `replay` and `evaluate` take with
//! `--calibration` (reading and writing the file is `crate::calib::file`'s).
//! Every field is optional; a missing field is "not calibrated" and changes
//! nothing.
//!
//! ```toml
//! scale = [1.0, 1.0, 1.0]        # true rate = measured rate x scale, per axis
//! scale_tempco_per_c = 0.0       # relative scale change per degC (relative temperature)
//! tilt = [0.012, -0.03]          # a_xz, a_yz (regression of w_x, w_y on w_z)
//! bias_tempco_dps_per_c = 0.03   # z zero-rate change per degC
//!
//! motion_bias_stop_deg = 0.26   # heading each motion leaves beyond the bias in
//!                                # motion times its duration (taken back at stops)
//!
//! [[motion_bias]]                # z bias in motion minus the still bias
//! vibration = 0.5                # (deg/s)^2, the pipeline's `vibration`
//! temperature_c = 0.0            # relative temperature, degC
//! offset_dps = -0.63
//! ```

use serde::{Deserialize, Serialize};

/// One point of the motion-bias table k(temperature, vibration).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MotionBiasPoint {
    /// Vibration, (deg/s)^2: the pipeline's `vibration` output (mean variance
    /// of the silent-axis residuals over about 1 s).
    pub vibration: f64,
    /// Relative temperature, degC above the start-up reading (the pipeline's
    /// `temperature_c` output).
    pub temperature_c: f64,
    /// z bias while moving minus the still bias at this vibration and
    /// temperature, deg/s; the pipeline subtracts it from the yaw rate in motion.
    pub offset_dps: f64,
}

/// A unit's calibration (the TOML that `calibrate` writes).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Calibration {
    /// Per-axis scale factor: true rate = measured rate x scale. Default [1, 1, 1].
    pub scale: [f64; 3],
    /// Relative change of the scale per degC of relative temperature:
    /// scale x (1 + scale_tempco_per_c x temperature_c). Default 0.
    pub scale_tempco_per_c: f64,
    /// Inclination (a_xz, a_yz): starting point of the online regression and
    /// used until it has evidence of its own. Default: none (learned online).
    pub tilt: Option<[f64; 2]>,
    /// z zero-rate change per degC, deg/s/degC; used to carry the bias through
    /// motion while the temperature changes, where the pipeline's own bias
    /// table has no slope yet. Default: none.
    pub bias_tempco_dps_per_c: Option<f64>,
    /// Motion bias k(temperature, vibration), interpolated (piecewise linear
    /// in vibration, then in temperature; clamped at the ends). Default: empty (0).
    pub motion_bias: Vec<MotionBiasPoint>,
    /// Standard error of the bias in motion the table gives, deg/s (what
    /// `calibrate` measured); the heading's std and the online refinement
    /// start from it. Default: none (`refine_prior_dps` applies).
    pub motion_bias_std_dps: Option<f64>,
    /// Standard error of the z scale (fraction); the heading's std uses it.
    /// Default: none (`[pipeline.uncertainty] calibrated_scale_std`).
    pub scale_std: Option<f64>,
    /// What each motion leaves in the heading beyond the bias in motion
    /// times its duration, deg: the bias in motion acts for a shorter time
    /// than the pipeline subtracts it over (the motors spin up after the
    /// motion starts and down before the robot is called still), or longer.
    /// The pipeline takes it back from the heading as it enters still.
    /// `calibrate` fits it from the starts and stops of its recordings.
    /// Default: none (0).
    pub motion_bias_stop_deg: Option<f64>,
    /// Standard error of `motion_bias_stop_deg`, deg; the heading's std
    /// counts it at every stop. Default: none (0).
    pub motion_bias_stop_std_deg: Option<f64>,
}

impl Default for Calibration {
    fn default() -> Self {
        Calibration {
            scale: [1.0; 3],
            scale_tempco_per_c: 0.0,
            tilt: None,
            bias_tempco_dps_per_c: None,
            motion_bias: Vec::new(),
            motion_bias_std_dps: None,
            scale_std: None,
            motion_bias_stop_deg: None,
            motion_bias_stop_std_deg: None,
        }
    }
}

/// The documented range of each calibration value (also checked on what
/// `calibrate` fits before it writes): a value outside it is refused with
/// its key. Wide enough for any real L3GD20 unit (scale error ~1-2 %, tilt a
/// few degrees, zero-rate change 0.03 deg/s/degC, motion bias up to ~1 deg/s).
pub mod limits {
    /// Per-axis scale factor.
    pub const SCALE: (f64, f64) = (0.5, 2.0);
    /// |scale_tempco_per_c|, 1/degC (the part: ~2e-4): at most a 51 %
    /// scale change over the 255 degC a signed OUT_TEMP byte can span, so
    /// the scale stays positive.
    pub const SCALE_TEMPCO: f64 = 0.002;
    /// |tilt| coefficient (tan of the tilt, 0.5 = 27 deg).
    pub const TILT: f64 = 0.5;
    /// |bias_tempco_dps_per_c|, deg/s/degC.
    pub const BIAS_TEMPCO: f64 = 1.0;
    /// Motion-bias point: vibration, (deg/s)^2.
    pub const VIBRATION: (f64, f64) = (0.0, 1e4);
    /// Motion-bias point: |temperature_c|, degC.
    pub const TEMPERATURE: f64 = 200.0;
    /// Motion-bias point: |offset_dps|, deg/s.
    pub const OFFSET: f64 = 10.0;
    /// Most motion-bias points.
    pub const POINTS: usize = 10_000;
    /// |motion_bias_stop_deg| and its standard error, deg (two seconds of
    /// the largest bias in motion).
    pub const STOP_DEG: f64 = 20.0;
}

/// A calibration value the pipeline cannot use: its key (`scale[2]`,
/// `motion_bias[3].offset_dps`) and what is wrong with it.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{key}: {message}")]
pub struct CalibrationValueError {
    pub key: String,
    pub message: String,
}

/// A number as an error message shows it: `1e300`, `2.25e15`, `-1`, `0.6`,
/// `NaN`, `inf` (plain `{}` writes 1e300 with 300 digits).
pub(crate) fn show(v: f64) -> String {
    let a = v.abs();
    if v.is_finite() && a != 0.0 && !(1e-4..1e9).contains(&a) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

fn check(key: impl Into<String>, v: f64, min: f64, max: f64) -> Result<(), CalibrationValueError> {
    if v.is_finite() && (min..=max).contains(&v) {
        Ok(())
    } else {
        Err(CalibrationValueError {
            key: key.into(),
            message: if v.is_finite() {
                format!("{} is outside {}..={}", show(v), show(min), show(max))
            } else {
                format!(
                    "{v} is not a finite number in {}..={}",
                    show(min),
                    show(max)
                )
            },
        })
    }
}

impl Calibration {
    /// Checks that every value is finite and within [`limits`].
    pub fn validate(&self) -> Result<(), CalibrationValueError> {
        use limits::*;
        for (i, &v) in self.scale.iter().enumerate() {
            check(format!("scale[{i}]"), v, SCALE.0, SCALE.1)?;
        }
        check(
            "scale_tempco_per_c",
            self.scale_tempco_per_c,
            -SCALE_TEMPCO,
            SCALE_TEMPCO,
        )?;
        if let Some(t) = self.tilt {
            for (i, &v) in t.iter().enumerate() {
                check(format!("tilt[{i}]"), v, -TILT, TILT)?;
            }
        }
        if let Some(b) = self.bias_tempco_dps_per_c {
            check("bias_tempco_dps_per_c", b, -BIAS_TEMPCO, BIAS_TEMPCO)?;
        }
        if let Some(v) = self.motion_bias_std_dps {
            check("motion_bias_std_dps", v, 0.0, OFFSET)?;
        }
        if let Some(v) = self.scale_std {
            check("scale_std", v, 0.0, 0.5)?;
        }
        if let Some(v) = self.motion_bias_stop_deg {
            check("motion_bias_stop_deg", v, -STOP_DEG, STOP_DEG)?;
        }
        if let Some(v) = self.motion_bias_stop_std_deg {
            check("motion_bias_stop_std_deg", v, 0.0, STOP_DEG)?;
        }
        if self.motion_bias.len() > POINTS {
            return Err(CalibrationValueError {
                key: "motion_bias".into(),
                message: format!("{} points, more than {POINTS}", self.motion_bias.len()),
            });
        }
        for (i, p) in self.motion_bias.iter().enumerate() {
            let key = |f: &str| format!("motion_bias[{i}].{f}");
            check(key("vibration"), p.vibration, VIBRATION.0, VIBRATION.1)?;
            check(
                key("temperature_c"),
                p.temperature_c,
                -TEMPERATURE,
                TEMPERATURE,
            )?;
            check(key("offset_dps"), p.offset_dps, -OFFSET, OFFSET)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_is_the_identity_calibration_and_valid() {
        let c = Calibration::default();
        assert_eq!(c.scale, [1.0; 3]);
        assert!(c.tilt.is_none() && c.motion_bias.is_empty());
        assert_eq!(c.validate(), Ok(()));
    }

    #[test]
    fn a_negative_scale_is_refused_naming_its_axis() {
        let c = Calibration {
            scale: [1.0, -1.0, 1.0],
            ..Calibration::default()
        };
        assert_eq!(
            c.validate().unwrap_err().to_string(),
            "scale[1]: -1 is outside 0.5..=2"
        );
    }

    #[test]
    fn a_tilt_beyond_half_and_a_negative_vibration_are_refused() {
        let tilted = Calibration {
            tilt: Some([0.6, 0.0]),
            ..Calibration::default()
        };
        assert_eq!(
            tilted.validate().unwrap_err().to_string(),
            "tilt[0]: 0.6 is outside -0.5..=0.5"
        );
        let table = Calibration {
            motion_bias: vec![
                MotionBiasPoint::default(),
                MotionBiasPoint {
                    vibration: -1.0,
                    ..MotionBiasPoint::default()
                },
            ],
            ..Calibration::default()
        };
        assert_eq!(
            table.validate().unwrap_err().key,
            "motion_bias[1].vibration"
        );
    }

    #[test]
    fn huge_and_non_finite_values_are_refused_naming_their_key() {
        let cases: [(Calibration, &str); 4] = [
            (
                Calibration {
                    scale: [1.0, 1.0, f64::INFINITY],
                    ..Calibration::default()
                },
                "scale[2]",
            ),
            (
                Calibration {
                    scale: [1.0, 1.0, 2.25e15],
                    ..Calibration::default()
                },
                "scale[2]",
            ),
            (
                Calibration {
                    bias_tempco_dps_per_c: Some(f64::NAN),
                    ..Calibration::default()
                },
                "bias_tempco_dps_per_c",
            ),
            (
                Calibration {
                    motion_bias: vec![MotionBiasPoint {
                        offset_dps: 1e300,
                        ..MotionBiasPoint::default()
                    }],
                    ..Calibration::default()
                },
                "motion_bias[0].offset_dps",
            ),
        ];
        for (c, key) in cases {
            assert_eq!(c.validate().unwrap_err().key, key);
        }
    }
}
