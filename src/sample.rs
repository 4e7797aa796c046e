//! The two values that cross module boundaries: a raw sample going into the
//! pipeline, and a heading coming out of it.

bitflags::bitflags! {
    /// What is known about one sample's heading (docs/architecture.md
    /// section 4: the bits of `HeadingV1::flags`).
    #[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
    pub struct Flags: u32 {
        /// Start-up calibration still running; the heading is not yet trustworthy.
        const CALIBRATING = 1 << 0;
        /// The output is usable but worse than normal (fallback bias, re-convergence).
        const DEGRADED = 1 << 1;
        /// At least one axis was at full scale.
        const SATURATED = 1 << 2;
        /// Samples were lost before this one (FIFO overrun, ring drop, time gap).
        const GAP = 1 << 3;
        /// Heading drift elimination pulled the heading on this sample.
        const HDE_APPLIED = 1 << 4;
        /// The sensor is faulty or absent (bus errors, stuck output).
        const SENSOR_FAULT = 1 << 5;
    }
}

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

/// What the robot is doing, as the pipeline judges it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
#[repr(u32)]
pub enum MotionState {
    #[default]
    Calibrating = 0,
    Still = 1,
    Straight = 2,
    Turning = 3,
}

impl MotionState {
    pub fn as_str(self) -> &'static str {
        match self {
            MotionState::Calibrating => "calibrating",
            MotionState::Still => "still",
            MotionState::Straight => "straight",
            MotionState::Turning => "turning",
        }
    }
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
