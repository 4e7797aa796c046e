//! The two values that cross module boundaries: a raw sample going into the
//! pipeline, and a heading coming out of it.

// The output flags and the motion state are part of the wire contract
// (`HeadingV1::flags`, `HeadingV1::motion_state`): they are defined once, in
// the client crate, and used here by the pipeline.
pub use l3gd20d_client::{DegradedReasons, Flags, MotionState};

/// The short name of each output flag, in bit order: what `echo` and
/// `--watch` print after the flags word and what the heading CSV's metadata
/// line names (`bit0:calibrating,...`). One table, so that both agree.
pub const FLAG_NAMES: [(Flags, &str); 6] = [
    (Flags::CALIBRATING, "calibrating"),
    (Flags::DEGRADED, "degraded"),
    (Flags::SATURATED, "saturated"),
    (Flags::GAP, "gap"),
    (Flags::HDE_APPLIED, "hde"),
    (Flags::SENSOR_FAULT, "sensor-fault"),
];

/// Every motion state, in the order of its number.
pub const MOTION_STATES: [MotionState; 4] = [
    MotionState::Calibrating,
    MotionState::Still,
    MotionState::Straight,
    MotionState::Turning,
];

/// One gyro sample as it enters the pipeline: raw counts, exactly what the
/// chip's output registers held, with the time it was taken.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Sample {
    /// Seconds since the first sample of the run (monotonic). In the daemon
    /// this is `(t_ns - t0_ns) as f64 / 1e9`, which is bit-identical to
    /// parsing the 9-decimal `t_s` that `record` writes.
    pub t_s: f64,
    /// OUT_X, OUT_Y, OUT_Z as signed 16-bit counts.
    pub raw: [i16; 3],
    /// OUT_TEMP as a signed byte (about -1 digit per degC, uncalibrated offset).
    pub temp_raw: i8,
    /// Flags known before the pipeline sees the sample: [`Flags::GAP`] when
    /// acquisition lost samples before this one, [`Flags::SENSOR_FAULT`].
    pub flags: Flags,
}

/// One corrected heading sample: one per input [`Sample`].
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct HeadingOutput {
    /// Same as the input sample's `t_s`.
    pub t_s: f64,
    /// Unwrapped (cumulative) heading in degrees, counter-clockwise positive,
    /// 0 at start.
    pub heading_deg: f64,
    /// Corrected yaw rate, deg/s.
    pub yaw_rate_dps: f64,
    /// Current z bias estimate, deg/s (subtracted from the raw rate).
    pub bias_dps: f64,
    /// One-sigma uncertainty of the heading, degrees.
    pub heading_std_deg: f64,
    /// Relative temperature, degC above the start-up reading.
    pub temperature_c: f64,
    /// Silent-axis vibration measure, (deg/s)^2.
    pub vibration: f64,
    pub motion_state: MotionState,
    pub flags: Flags,
}

/// Wraps an angle in degrees to [-180, 180).
pub fn wrap_deg(a: f64) -> f64 {
    let w = (a + 180.0).rem_euclid(360.0) - 180.0;
    // rem_euclid can return 360.0 for tiny negative inputs through rounding.
    if w >= 180.0 { w - 360.0 } else { w }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flag_names_cover_every_flag_bit_in_order() {
        let bits: Vec<u32> = FLAG_NAMES.iter().map(|(f, _)| f.bits()).collect();
        let all: Vec<u32> = Flags::all().iter().map(|f| f.bits()).collect();
        assert_eq!(bits, all);
        for (i, s) in MOTION_STATES.iter().enumerate() {
            assert_eq!(*s as usize, i, "{}", s.as_str());
        }
    }

    #[test]
    fn wrap_deg_maps_into_half_open_interval() {
        assert_eq!(wrap_deg(0.0), 0.0);
        assert_eq!(wrap_deg(180.0), -180.0);
        assert_eq!(wrap_deg(-180.0), -180.0);
        assert_eq!(wrap_deg(190.0), -170.0);
        assert_eq!(wrap_deg(-190.0), 170.0);
        assert_eq!(wrap_deg(720.0 + 45.0), 45.0);
        let tiny = wrap_deg(-1e-18);
        assert!((-180.0..180.0).contains(&tiny));
    }

    #[test]
    fn daemon_time_conversion_matches_recording_parse() {
        // The daemon computes t_s from nanoseconds; record writes 9 decimals.
        for ns in [0u64, 1, 10_526_315, 123_456_789_012, 86_399_999_999_999] {
            let s = format!("{}.{:09}", ns / 1_000_000_000, ns % 1_000_000_000);
            let parsed: f64 = s.parse().unwrap();
            assert_eq!(parsed.to_bits(), (ns as f64 / 1e9).to_bits(), "{s}");
        }
    }
}
