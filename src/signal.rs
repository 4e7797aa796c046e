//! What a gyro measures: the signal-source trait that feeds the mock device
//! (and the simulator's recording writer).

/// What the sensor element "feels" at one instant, before the chip quantises
/// it: angular rate per axis in deg/s, including every error the source
/// models (bias, noise, vibration, ...), and the die temperature.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct SourceSample {
    /// Rate about the sensor's x, y, z axes, deg/s.
    pub rate_dps: [f64; 3],
    /// Die temperature, degC.
    pub temp_c: f64,
    /// True heading of the robot at this instant, degrees, unwrapped, CCW
    /// positive, 0 at t = 0 (for truth columns and evaluation).
    pub truth_heading_deg: f64,
}

/// A source of gyro signal, sampled by the mock device at its output data
/// rate. Calls come with strictly increasing `t_s`, once per output sample.
pub trait SignalSource: Send {
    /// The signal at time `t_s` (seconds since the device was powered up).
    fn sample(&mut self, t_s: f64) -> SourceSample;
}

/// How the chip turns a temperature into OUT_TEMP: about -1 digit per degC
/// around an uncalibrated offset (we use 25 degC -> 0).
pub fn temp_to_raw(temp_c: f64) -> i8 {
    (25.0 - temp_c).round().clamp(-128.0, 127.0) as i8
}

/// Quantises a rate to output counts at a sensitivity (deg/s per count),
/// saturating at the 16-bit range as the chip does.
pub fn rate_to_counts(rate_dps: f64, sensitivity_dps: f64) -> i16 {
    (rate_dps / sensitivity_dps)
        .round()
        .clamp(-32768.0, 32767.0) as i16
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantisation_rounds_and_saturates() {
        assert_eq!(rate_to_counts(8.75e-3 * 10.0, 8.75e-3), 10);
        assert_eq!(rate_to_counts(-1.0, 8.75e-3), -114);
        assert_eq!(rate_to_counts(1000.0, 8.75e-3), 32767);
        assert_eq!(rate_to_counts(-1000.0, 8.75e-3), -32768);
        assert_eq!(rate_to_counts(f64::NAN, 8.75e-3), 0);
    }

    #[test]
    fn temperature_is_minus_one_digit_per_degree() {
        assert_eq!(temp_to_raw(25.0), 0);
        assert_eq!(temp_to_raw(30.0), -5);
        assert_eq!(temp_to_raw(-200.0), 127);
    }
}
