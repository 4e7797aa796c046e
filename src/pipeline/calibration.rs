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
}

impl Default for Calibration {
    fn default() -> Self {
        Calibration {
            scale: [1.0; 3],
            scale_tempco_per_c: 0.0,
            tilt: None,
            bias_tempco_dps_per_c: None,
            motion_bias: Vec::new(),
        }
    }
}

/// A calibration value the pipeline cannot use.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum CalibrationValueError {
    #[error("scale[{index}] = {value}: must be a positive number")]
    Scale { index: usize, value: f64 },
    #[error("scale_tempco_per_c must be finite")]
    ScaleTempco,
    #[error("tilt = {0:?}: each must be finite and within 0.5")]
    Tilt([f64; 2]),
    #[error("bias_tempco_dps_per_c must be finite")]
    BiasTempco,
    #[error("motion_bias[{0}]: vibration must be >= 0 and all values finite")]
    MotionBias(usize),
}

impl Calibration {
    /// Checks that every value is usable (finite, scale positive).
    pub fn validate(&self) -> Result<(), CalibrationValueError> {
        for (index, &value) in self.scale.iter().enumerate() {
            if !value.is_finite() || value <= 0.0 {
                return Err(CalibrationValueError::Scale { index, value });
            }
        }
        if !self.scale_tempco_per_c.is_finite() {
            return Err(CalibrationValueError::ScaleTempco);
        }
        if let Some(t) = self.tilt
            && t.iter().any(|v| !v.is_finite() || v.abs() > 0.5)
        {
            return Err(CalibrationValueError::Tilt(t));
        }
        if let Some(b) = self.bias_tempco_dps_per_c
            && !b.is_finite()
        {
            return Err(CalibrationValueError::BiasTempco);
        }
        for (i, p) in self.motion_bias.iter().enumerate() {
            if !(p.vibration.is_finite() && p.temperature_c.is_finite() && p.offset_dps.is_finite())
                || p.vibration < 0.0
            {
                return Err(CalibrationValueError::MotionBias(i));
            }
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
            "scale[1] = -1: must be a positive number"
        );
    }

    #[test]
    fn a_tilt_beyond_half_and_a_negative_vibration_are_refused() {
        let tilted = Calibration {
            tilt: Some([0.6, 0.0]),
            ..Calibration::default()
        };
        assert_eq!(
            tilted.validate(),
            Err(CalibrationValueError::Tilt([0.6, 0.0]))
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
        assert_eq!(table.validate(), Err(CalibrationValueError::MotionBias(1)));
    }
}
