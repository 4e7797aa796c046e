//! A unit's calibration: the TOML file that `calibrate` writes and `run`,
//! `replay` and `evaluate` take with `--calibration`. Every field is
//! optional; a missing field is "not calibrated" and changes nothing.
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

use std::path::Path;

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

impl Calibration {
    /// Parses a calibration file's text; `origin` names it in errors.
    pub fn parse(text: &str, origin: &Path) -> anyhow::Result<Self> {
        let cal: Calibration = toml::from_str(text)
            .map_err(|e| crate::cmd::usage(anyhow::anyhow!("{}: {e}", origin.display())))?;
        cal.validate()
            .map_err(|e| crate::cmd::usage(anyhow::anyhow!("{}: {e}", origin.display())))?;
        Ok(cal)
    }

    /// Reads and parses a calibration file (errors exit 2 and name the file).
    pub fn load(path: &Path) -> anyhow::Result<Self> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| crate::cmd::usage(anyhow::anyhow!("{}: {e}", path.display())))?;
        Self::parse(&text, path)
    }

    /// Checks that every value is usable (finite, scale positive).
    pub fn validate(&self) -> Result<(), String> {
        for (i, s) in self.scale.iter().enumerate() {
            if !s.is_finite() || *s <= 0.0 {
                return Err(format!("scale[{i}] = {s}: must be a positive number"));
            }
        }
        if !self.scale_tempco_per_c.is_finite() {
            return Err("scale_tempco_per_c must be finite".into());
        }
        if let Some(t) = self.tilt
            && t.iter().any(|v| !v.is_finite() || v.abs() > 0.5)
        {
            return Err(format!("tilt = {t:?}: each must be finite and within 0.5"));
        }
        if let Some(b) = self.bias_tempco_dps_per_c
            && !b.is_finite()
        {
            return Err("bias_tempco_dps_per_c must be finite".into());
        }
        for (i, p) in self.motion_bias.iter().enumerate() {
            if !(p.vibration.is_finite() && p.temperature_c.is_finite() && p.offset_dps.is_finite())
                || p.vibration < 0.0
            {
                return Err(format!(
                    "motion_bias[{i}]: vibration must be >= 0 and all values finite"
                ));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_empty_file_is_the_identity_calibration() {
        let c = Calibration::parse("", Path::new("cal.toml")).unwrap();
        assert_eq!(c, Calibration::default());
        assert_eq!(c.scale, [1.0; 3]);
    }

    #[test]
    fn a_full_file_round_trips() {
        let c = Calibration {
            scale: [1.0, 0.99, 1.01],
            scale_tempco_per_c: 1e-4,
            tilt: Some([0.01, -0.02]),
            bias_tempco_dps_per_c: Some(0.03),
            motion_bias: vec![MotionBiasPoint {
                vibration: 0.5,
                temperature_c: 1.0,
                offset_dps: -0.6,
            }],
        };
        let text = toml::to_string(&c).unwrap();
        assert_eq!(Calibration::parse(&text, Path::new("x")).unwrap(), c);
    }

    #[test]
    fn an_unknown_key_is_an_error_naming_the_file_and_key() {
        let e = Calibration::parse("scael = [1.0, 1.0, 1.0]", Path::new("unit7.toml")).unwrap_err();
        let msg = format!("{e:#}");
        assert!(msg.contains("unit7.toml") && msg.contains("scael"), "{msg}");
    }

    #[test]
    fn a_negative_scale_is_refused() {
        let e = Calibration::parse("scale = [1.0, -1.0, 1.0]", Path::new("c.toml")).unwrap_err();
        assert!(format!("{e:#}").contains("scale[1]"));
    }
}
