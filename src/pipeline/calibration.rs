//! A unit's calibration: the TOML file that `calibrate` writes and `run`,
//! `replay` and `evaluate` take with `--calibration`.

use std::path::Path;

use serde::{Deserialize, Serialize};

/// A unit's calibration (the TOML that `calibrate` writes). Every field has
/// a default that means "no correction".
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Calibration {
    /// z-axis scale: measured rate = `scale_z` x true rate (1 = nominal).
    pub scale_z: f64,
    /// Inclination: slope of w_x on w_z during turns (a_xz).
    pub tilt_xz: f64,
    /// Inclination: slope of w_y on w_z during turns (a_yz).
    pub tilt_yz: f64,
    /// The z bias in motion, on top of the start-up (still) offset.
    pub motion_bias: MotionBias,
}

impl Default for Calibration {
    fn default() -> Self {
        Calibration {
            scale_z: 1.0,
            tilt_xz: 0.0,
            tilt_yz: 0.0,
            motion_bias: MotionBias::default(),
        }
    }
}

/// Motion bias k(temperature, vibration) = `k0_dps + k_vibration * vibr +
/// k_temperature * temp`, deg/s, subtracted from the z rate in motion; relative
/// to the start-up mean (the paper's `k` is its negative). `vibr` is the mean
/// of the variances of the tilt-corrected silent axes over about 1 s,
/// (deg/s)^2; `temp` is degC above the start-up reading.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MotionBias {
    pub k0_dps: f64,
    /// deg/s per (deg/s)^2 of vibration.
    pub k_vibration: f64,
    /// deg/s per degC.
    pub k_temperature: f64,
}

impl MotionBias {
    /// The motion bias at this vibration and relative temperature, deg/s.
    pub fn at(&self, vibration: f64, temperature_c: f64) -> f64 {
        self.k0_dps + self.k_vibration * vibration + self.k_temperature * temperature_c
    }
}

impl Calibration {
    /// Parses a calibration file's text; `origin` names it in errors.
    pub fn parse(text: &str, origin: &Path) -> anyhow::Result<Self> {
        toml::from_str(text)
            .map_err(|e| crate::cli::usage(anyhow::anyhow!("{}: {e}", origin.display())))
    }

    /// Reads and parses a calibration file (errors exit 2 and name the file).
    pub fn load(path: &Path) -> anyhow::Result<Self> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| crate::cli::usage(anyhow::anyhow!("{}: {e}", path.display())))?;
        Self::parse(&text, path)
    }
}
