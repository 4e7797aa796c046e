//! Stage 1: raw counts to deg/s, and the relative temperature.

use crate::sample::Sample;

/// One decoded sample.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Decoded {
    /// Angular rate per axis, deg/s (counts x sensitivity, nothing removed).
    pub w: [f64; 3],
    /// The chip's temperature on its own uncalibrated scale, degC
    /// (`-temp_raw`: OUT_TEMP falls about one digit per degC). Stable across
    /// runs of one unit, so the persisted bias table is keyed by it.
    pub temp_abs_c: f64,
    /// Temperature relative to the first sample, degC.
    pub temp_rel_c: f64,
    /// At least one axis at full scale (+32767 or -32768).
    pub saturated: bool,
    /// The z axis at full scale: the yaw rate read is a bound, not the rate.
    pub saturated_z: bool,
}

/// Counts x sensitivity; the first temperature reading is the reference.
#[derive(Clone, Debug)]
pub struct Decoder {
    sensitivity_dps: f64,
    temp0: Option<f64>,
}

impl Decoder {
    /// `sensitivity_dps`: deg/s per count (8.75e-3, 17.5e-3 or 70e-3).
    pub fn new(sensitivity_dps: f64) -> Self {
        Decoder {
            sensitivity_dps,
            temp0: None,
        }
    }

    pub fn step(&mut self, s: &Sample) -> Decoded {
        let k = self.sensitivity_dps;
        let temp_abs_c = -f64::from(s.temp_raw);
        let temp0 = *self.temp0.get_or_insert(temp_abs_c);
        let full_scale = |c: i16| c == i16::MAX || c == i16::MIN;
        Decoded {
            w: [
                f64::from(s.raw[0]) * k,
                f64::from(s.raw[1]) * k,
                f64::from(s.raw[2]) * k,
            ],
            temp_abs_c,
            temp_rel_c: temp_abs_c - temp0,
            saturated: s.raw.iter().any(|&c| full_scale(c)),
            saturated_z: full_scale(s.raw[2]),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sample::Flags;

    fn sample(raw: [i16; 3], temp_raw: i8) -> Sample {
        Sample {
            t_s: 0.0,
            raw,
            temp_raw,
            flags: Flags::empty(),
        }
    }

    #[test]
    fn counts_are_scaled_by_the_sensitivity() {
        let mut d = Decoder::new(17.5e-3);
        let o = d.step(&sample([1000, -2000, 3], 0));
        assert!((o.w[0] - 17.5).abs() < 1e-12);
        assert!((o.w[1] + 35.0).abs() < 1e-12);
        assert!((o.w[2] - 0.0525).abs() < 1e-12);
        assert!(!o.saturated);
    }

    #[test]
    fn temperature_is_relative_to_the_first_reading_and_rises_as_out_temp_falls() {
        let mut d = Decoder::new(8.75e-3);
        assert_eq!(d.step(&sample([0; 3], 20)).temp_rel_c, 0.0);
        let o = d.step(&sample([0; 3], 17));
        assert_eq!(o.temp_rel_c, 3.0);
        assert_eq!(o.temp_abs_c, -17.0);
    }

    #[test]
    fn full_scale_on_any_axis_is_saturation() {
        let mut d = Decoder::new(8.75e-3);
        assert!(d.step(&sample([0, i16::MIN, 0], 0)).saturated);
        assert!(d.step(&sample([0, 0, i16::MAX], 0)).saturated);
        assert!(!d.step(&sample([0, 0, i16::MAX - 1], 0)).saturated);
        assert!(d.step(&sample([0, 0, i16::MIN], 0)).saturated_z);
        assert!(!d.step(&sample([i16::MAX, 0, 0], 0)).saturated_z);
    }
}
