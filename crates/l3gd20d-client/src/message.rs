//! The payloads that cross process boundaries. Each is `#[repr(C)]` plain data
//! with an explicit iceoryx2 type name, so clients in other languages can
//! declare the same struct (clients/python/README.md lists every offset, the
//! C header `l3gd20d.h` is generated from these definitions).
//! iceoryx2 checks only the type name, size and alignment when a client opens
//! a service: a change of layout is a new type name (`HeadingV2`), never a
//! silent change.

use std::f64::consts::{PI, TAU};

use iceoryx2::prelude::ZeroCopySend;

bitflags::bitflags! {
    /// What is known about one sample's heading: the bits of
    /// [`HeadingV1::flags`] (docs/architecture.md section 4). The daemon's
    /// pipeline carries the same type on its samples.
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

bitflags::bitflags! {
    /// Why the output is DEGRADED: the daemon's status carries these bits
    /// beside the flag, so a client can tell a fallback start from a heading
    /// whose uncertainty grew past the configured bound. [`DegradedReasons::describe`]
    /// gives the text of each bit.
    #[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
    pub struct DegradedReasons: u32 {
        /// The start-up window never completed: the bias came from the
        /// persisted table (or 0), not yet confirmed by stillness.
        const FALLBACK_START = 1 << 0;
        /// A long gap in the input: the rate over it was integrated blind.
        const LONG_GAP = 1 << 1;
        /// The heading's standard deviation exceeds the configured bound.
        const STD_ABOVE_BOUND = 1 << 2;
        /// The robot moved from the first sample: the heading is provisional
        /// until a still period measures the bias.
        const PROVISIONAL_START = 1 << 3;
        /// The pipeline produced a non-finite or absurd value; the last good
        /// heading is held.
        const REJECTED_OUTPUT = 1 << 4;
        /// The sensor is faulty or absent (bus errors, a stalled transfer,
        /// stuck output).
        const SENSOR_FAULT = 1 << 5;
    }
}

impl DegradedReasons {
    /// One line per set bit, joined by "; " (empty when none is set).
    pub fn describe(self) -> String {
        let mut parts = Vec::new();
        for (bit, text) in [
            (
                Self::FALLBACK_START,
                "start-up window never completed, bias from the table",
            ),
            (Self::LONG_GAP, "a long input gap was integrated blind"),
            (
                Self::STD_ABOVE_BOUND,
                "heading std above the configured bound",
            ),
            (
                Self::PROVISIONAL_START,
                "moving since start-up, heading provisional",
            ),
            (
                Self::REJECTED_OUTPUT,
                "a non-finite output was rejected, last good heading held",
            ),
            (Self::SENSOR_FAULT, "sensor fault"),
        ] {
            if self.contains(bit) {
                parts.push(text);
            }
        }
        parts.join("; ")
    }
}

/// What the robot is doing, as the daemon's pipeline judges it
/// ([`HeadingV1::motion_state`]).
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

/// `l3gd20d::HeadingV1`: one corrected heading sample (docs/architecture.md section 4).
///
/// | offset | field | type |
/// |---|---|---|
/// | 0 | timestamp_ns | u64 |
/// | 8 | sequence | u64 |
/// | 16 | heading_rad | f64 |
/// | 24 | heading_unwrapped_rad | f64 |
/// | 32 | yaw_rate_rad_s | f64 |
/// | 40 | heading_std_rad | f64 |
/// | 48 | bias_rad_s | f32 |
/// | 52 | temperature_c | f32 |
/// | 56 | motion_state | u32 |
/// | 60 | flags | u32 |
///
/// Size 64, alignment 8.
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
#[type_name("l3gd20d::HeadingV1")]
#[repr(C)]
pub struct HeadingV1 {
    /// CLOCK_MONOTONIC time of the sample, ns.
    pub timestamp_ns: u64,
    /// +1 per published sample, from 0 when the publisher starts.
    pub sequence: u64,
    /// Heading wrapped to [-pi, pi), counter-clockwise positive.
    pub heading_rad: f64,
    /// Cumulative heading, 0 at start.
    pub heading_unwrapped_rad: f64,
    /// Corrected yaw rate, rad/s.
    pub yaw_rate_rad_s: f64,
    /// One-sigma uncertainty of the heading, rad.
    pub heading_std_rad: f64,
    /// Current z bias estimate, rad/s.
    pub bias_rad_s: f32,
    /// Relative temperature, degC above the start-up reading.
    pub temperature_c: f32,
    /// 0 calibrating, 1 still, 2 straight, 3 turning ([`MotionState`]).
    pub motion_state: u32,
    /// Bits of [`Flags`].
    pub flags: u32,
}

impl HeadingV1 {
    /// The iceoryx2 type name, as clients must declare it.
    pub const TYPE_NAME: &'static str = "l3gd20d::HeadingV1";

    /// The flags as their type (bits this build does not know are kept).
    pub fn flags(&self) -> Flags {
        Flags::from_bits_retain(self.flags)
    }

    /// The motion state, or `None` for a value this build does not know.
    pub fn motion(&self) -> Option<MotionState> {
        match self.motion_state {
            0 => Some(MotionState::Calibrating),
            1 => Some(MotionState::Still),
            2 => Some(MotionState::Straight),
            3 => Some(MotionState::Turning),
            _ => None,
        }
    }
}

/// Wraps an angle in radians to [-pi, pi).
pub fn wrap_rad(a: f64) -> f64 {
    // rem_euclid is >= 0, so the result is >= -pi; rounding can give +pi.
    let w = (a + PI).rem_euclid(TAU) - PI;
    if w >= PI { w - TAU } else { w }
}

/// What the daemon is doing, `StatusV2::state`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
#[repr(u32)]
pub enum DaemonState {
    #[default]
    Starting = 0,
    Calibrating = 1,
    Running = 2,
    /// Running, but the output is worse than normal (fallback bias, ...).
    Degraded = 3,
    SensorFault = 4,
    Stopping = 5,
}

impl DaemonState {
    pub fn from_u32(v: u32) -> Option<Self> {
        Some(match v {
            0 => DaemonState::Starting,
            1 => DaemonState::Calibrating,
            2 => DaemonState::Running,
            3 => DaemonState::Degraded,
            4 => DaemonState::SensorFault,
            5 => DaemonState::Stopping,
            _ => return None,
        })
    }

    pub fn as_str(self) -> &'static str {
        match self {
            DaemonState::Starting => "starting",
            DaemonState::Calibrating => "calibrating",
            DaemonState::Running => "running",
            DaemonState::Degraded => "degraded",
            DaemonState::SensorFault => "sensor-fault",
            DaemonState::Stopping => "stopping",
        }
    }
}

/// Where the start-up calibration is, `StatusV2::calibration`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
#[repr(u32)]
pub enum CalibrationState {
    /// Not started yet (no samples).
    #[default]
    Pending = 0,
    /// The still window is being collected.
    Running = 1,
    /// Calibrated from a still window.
    Done = 2,
    /// Timed out without a still window; the persisted bias table is used.
    Fallback = 3,
}

impl CalibrationState {
    pub fn from_u32(v: u32) -> Option<Self> {
        Some(match v {
            0 => CalibrationState::Pending,
            1 => CalibrationState::Running,
            2 => CalibrationState::Done,
            3 => CalibrationState::Fallback,
            _ => return None,
        })
    }

    pub fn as_str(self) -> &'static str {
        match self {
            CalibrationState::Pending => "pending",
            CalibrationState::Running => "running",
            CalibrationState::Done => "done",
            CalibrationState::Fallback => "fallback",
        }
    }
}

/// Bytes of `StatusV2::last_error`, NUL-padded (at most 127 bytes of text).
pub const LAST_ERROR_LEN: usize = 128;

/// Bytes of `StatusV2::degraded_text`, NUL-padded (at most 255 bytes of
/// text): long enough for [`DegradedReasons::describe`] of every bit.
pub const DEGRADED_TEXT_LEN: usize = 256;

/// `l3gd20d::StatusV2`: the daemon's health, published at 1 Hz on
/// `{prefix}/status` and returned by every control response.
///
/// Every sample the chip produced is accounted for: it was published, or it
/// is counted as lost by cause. Over a run,
/// `produced = published + lost_overrun + lost_bus + lost_stall + dropped + publish_failed`
/// (plus the few samples in flight between the threads at the moment the
/// status is taken). The `lost_*` counts are estimated from the stamps
/// either side of each hole (the chip's clock is not visible), so they are
/// exact to one sample per hole. `rejected_outputs` are published (the last
/// good heading is held), so they are not part of the sum.
///
/// | offset | field | type |
/// |---|---|---|
/// | 0 | state | u32 ([`DaemonState`]) |
/// | 4 | calibration | u32 ([`CalibrationState`]) |
/// | 8 | timestamp_ns | u64 |
/// | 16 | uptime_ns | u64 |
/// | 24 | sample_rate_hz | f64 |
/// | 32 | nominal_rate_hz | f64 |
/// | 40 | samples | u64 |
/// | 48 | heading_sequence | u64 |
/// | 56 | overruns | u64 |
/// | 64 | bus_errors | u64 |
/// | 72 | dropped | u64 |
/// | 80 | sequence_gaps | u64 |
/// | 88 | calibration_restarts | u32 |
/// | 92 | flags | u32 |
/// | 96 | published | u64 |
/// | 104 | lost_overrun | u64 |
/// | 112 | lost_bus | u64 |
/// | 120 | lost_stall | u64 |
/// | 128 | publish_failed | u64 |
/// | 136 | rejected_outputs | u64 |
/// | 144 | stalled_transfers | u64 |
/// | 152 | degraded_reasons | u32 ([`DegradedReasons`]) |
/// | 156 | reserved | u32 (0) |
/// | 160 | last_error | [u8; 128] |
/// | 288 | degraded_text | [u8; 256] |
///
/// Size 544, alignment 8.
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend)]
#[type_name("l3gd20d::StatusV2")]
#[repr(C)]
pub struct StatusV2 {
    /// [`DaemonState`] as u32.
    pub state: u32,
    /// [`CalibrationState`] as u32.
    pub calibration: u32,
    /// CLOCK_MONOTONIC time this status was taken, ns.
    pub timestamp_ns: u64,
    /// Time since the daemon started, ns.
    pub uptime_ns: u64,
    /// Output data rate measured from the sample timestamps, Hz (0 until known).
    pub sample_rate_hz: f64,
    /// The configured ODR's nominal rate, Hz.
    pub nominal_rate_hz: f64,
    /// Samples acquired since start (read from the FIFO).
    pub samples: u64,
    /// Sequence number of the last published heading.
    pub heading_sequence: u64,
    /// FIFO overruns seen by acquisition (events, not samples).
    pub overruns: u64,
    /// Failed bus transfers.
    pub bus_errors: u64,
    /// Samples dropped between acquisition and correction (ring full).
    pub dropped: u64,
    /// Gaps in the input (time steps of several sample periods, overruns).
    pub sequence_gaps: u64,
    /// How often the start-up window restarted because the robot moved.
    pub calibration_restarts: u32,
    /// The flags of the last published heading.
    pub flags: u32,
    /// Headings published since start.
    pub published: u64,
    /// Samples the chip made that were lost in a FIFO overrun (the daemon
    /// read too late).
    pub lost_overrun: u64,
    /// Samples lost to failed bus transfers, re-probes (which empty the
    /// FIFO), a disconnected device or a chip that went silent.
    pub lost_bus: u64,
    /// Samples lost while one bus transfer blocked for longer than half the
    /// FIFO's fill time (a stall).
    pub lost_stall: u64,
    /// Headings the daemon computed but could not publish (iceoryx2 failed).
    pub publish_failed: u64,
    /// Pipeline outputs the output guard replaced by the last good heading
    /// (non-finite or absurd); these are published.
    pub rejected_outputs: u64,
    /// Bus transfers that blocked for longer than the transfer timeout and
    /// were abandoned.
    pub stalled_transfers: u64,
    /// Why the output is degraded: bits of [`DegradedReasons`] (0 when it
    /// is not). The pipeline's reasons (fallback start, long gap, ...) OR-ed
    /// with the daemon's: sensor fault while the bus fails or a transfer
    /// stalls, a rejected output in the last 10 s
    /// ([`REJECTED_OUTPUT_HOLD_S`]).
    pub degraded_reasons: u32,
    /// 0.
    pub reserved: u32,
    /// The last error, UTF-8, NUL-padded; all zero when there was none.
    pub last_error: [u8; LAST_ERROR_LEN],
    /// [`DegradedReasons::describe`] of `degraded_reasons`, UTF-8,
    /// NUL-padded; all zero when no reason is set. For display: a client
    /// decides on the bits.
    pub degraded_text: [u8; DEGRADED_TEXT_LEN],
}

/// How long after the output guard last rejected a value the status keeps
/// [`DegradedReasons::REJECTED_OUTPUT`] set, seconds.
pub const REJECTED_OUTPUT_HOLD_S: u64 = 10;

impl Default for StatusV2 {
    fn default() -> Self {
        StatusV2 {
            state: DaemonState::Starting as u32,
            calibration: CalibrationState::Pending as u32,
            timestamp_ns: 0,
            uptime_ns: 0,
            sample_rate_hz: 0.0,
            nominal_rate_hz: 0.0,
            samples: 0,
            heading_sequence: 0,
            overruns: 0,
            bus_errors: 0,
            dropped: 0,
            sequence_gaps: 0,
            calibration_restarts: 0,
            flags: 0,
            published: 0,
            lost_overrun: 0,
            lost_bus: 0,
            lost_stall: 0,
            publish_failed: 0,
            rejected_outputs: 0,
            stalled_transfers: 0,
            degraded_reasons: 0,
            reserved: 0,
            last_error: [0; LAST_ERROR_LEN],
            degraded_text: [0; DEGRADED_TEXT_LEN],
        }
    }
}

/// Copies `text` into a NUL-padded buffer, cut at a character boundary so a
/// NUL always follows it.
fn set_text<const N: usize>(buf: &mut [u8; N], text: &str) {
    let mut end = text.len().min(N - 1);
    while !text.is_char_boundary(end) {
        end -= 1;
    }
    *buf = [0; N];
    buf[..end].copy_from_slice(&text.as_bytes()[..end]);
}

/// The text of a NUL-padded buffer up to the first NUL. Bytes that are not
/// UTF-8 (from a foreign writer) end the text there.
fn get_text(buf: &[u8]) -> &str {
    let len = buf.iter().position(|&b| b == 0).unwrap_or(buf.len());
    let bytes = &buf[..len];
    match std::str::from_utf8(bytes) {
        Ok(s) => s,
        Err(e) => std::str::from_utf8(&bytes[..e.valid_up_to()]).unwrap_or(""),
    }
}

impl StatusV2 {
    /// The iceoryx2 type name, as clients must declare it.
    pub const TYPE_NAME: &'static str = "l3gd20d::StatusV2";

    pub fn daemon_state(&self) -> Option<DaemonState> {
        DaemonState::from_u32(self.state)
    }

    pub fn calibration_state(&self) -> Option<CalibrationState> {
        CalibrationState::from_u32(self.calibration)
    }

    /// The degraded reasons as their type (bits this build does not know
    /// are kept).
    pub fn degraded(&self) -> DegradedReasons {
        DegradedReasons::from_bits_retain(self.degraded_reasons)
    }

    /// Sets `degraded_reasons` and `degraded_text` together.
    pub fn set_degraded(&mut self, reasons: DegradedReasons) {
        self.degraded_reasons = reasons.bits();
        set_text(&mut self.degraded_text, &reasons.describe());
    }

    /// The samples lost by cause, summed: `lost_overrun + lost_bus +
    /// lost_stall + dropped + publish_failed`.
    pub fn lost(&self) -> u64 {
        self.lost_overrun
            .saturating_add(self.lost_bus)
            .saturating_add(self.lost_stall)
            .saturating_add(self.dropped)
            .saturating_add(self.publish_failed)
    }

    /// Stores `text`, cut at a character boundary to fit with a NUL after it.
    pub fn set_last_error(&mut self, text: &str) {
        set_text(&mut self.last_error, text);
    }

    /// The last error text up to the first NUL ("" when none). Bytes that are
    /// not UTF-8 (from a foreign writer) end the text there.
    pub fn last_error(&self) -> &str {
        get_text(&self.last_error)
    }

    /// The degraded reasons' text up to the first NUL ("" when none).
    pub fn degraded_text(&self) -> &str {
        get_text(&self.degraded_text)
    }
}

/// `ControlRequestV1::kind` values.
pub mod request_kind {
    /// Set the heading to `arg` radians (the unwrapped heading jumps with it).
    pub const SET_HEADING: u32 = 1;
    /// Restart the start-up calibration (the robot must stand still).
    pub const RECALIBRATE: u32 = 2;
    /// Return the current status.
    pub const GET_STATUS: u32 = 3;
}

/// `l3gd20d::ControlRequestV1`: a request on `{prefix}/control`.
///
/// | offset | field | type |
/// |---|---|---|
/// | 0 | kind | u32 ([`request_kind`]) |
/// | 4 | reserved | u32 (0) |
/// | 8 | arg | f64 (SET_HEADING: heading in rad; otherwise 0) |
///
/// Size 16, alignment 8.
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
#[type_name("l3gd20d::ControlRequestV1")]
#[repr(C)]
pub struct ControlRequestV1 {
    pub kind: u32,
    pub reserved: u32,
    pub arg: f64,
}

impl ControlRequestV1 {
    pub const TYPE_NAME: &'static str = "l3gd20d::ControlRequestV1";
}

/// `ControlResponseV2::code` values.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u32)]
pub enum ControlCode {
    Ok = 0,
    /// `kind` is not one this daemon knows.
    UnknownRequest = 1,
    /// `arg` is out of range (e.g. not finite).
    InvalidArgument = 2,
    /// The daemon cannot do it now (e.g. stopping).
    Rejected = 3,
    /// The daemon failed while doing it.
    Internal = 4,
}

impl ControlCode {
    pub fn from_u32(v: u32) -> Option<Self> {
        Some(match v {
            0 => ControlCode::Ok,
            1 => ControlCode::UnknownRequest,
            2 => ControlCode::InvalidArgument,
            3 => ControlCode::Rejected,
            4 => ControlCode::Internal,
            _ => return None,
        })
    }

    pub fn as_str(self) -> &'static str {
        match self {
            ControlCode::Ok => "ok",
            ControlCode::UnknownRequest => "unknown request",
            ControlCode::InvalidArgument => "invalid argument",
            ControlCode::Rejected => "rejected",
            ControlCode::Internal => "internal error",
        }
    }
}

/// `l3gd20d::ControlResponseV2`: the answer to one request (V2 since it
/// carries a [`StatusV2`]).
///
/// | offset | field | type |
/// |---|---|---|
/// | 0 | code | u32 ([`ControlCode`]) |
/// | 4 | reserved | u32 (0) |
/// | 8 | status | StatusV2 (544 bytes) |
///
/// Size 552, alignment 8.
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
#[type_name("l3gd20d::ControlResponseV2")]
#[repr(C)]
pub struct ControlResponseV2 {
    pub code: u32,
    pub reserved: u32,
    pub status: StatusV2,
}

impl ControlResponseV2 {
    pub const TYPE_NAME: &'static str = "l3gd20d::ControlResponseV2";
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::mem::{align_of, offset_of, size_of};

    #[test]
    fn heading_v1_layout_matches_design() {
        assert_eq!(size_of::<HeadingV1>(), 64);
        assert_eq!(align_of::<HeadingV1>(), 8);
        assert_eq!(offset_of!(HeadingV1, timestamp_ns), 0);
        assert_eq!(offset_of!(HeadingV1, sequence), 8);
        assert_eq!(offset_of!(HeadingV1, heading_rad), 16);
        assert_eq!(offset_of!(HeadingV1, heading_unwrapped_rad), 24);
        assert_eq!(offset_of!(HeadingV1, yaw_rate_rad_s), 32);
        assert_eq!(offset_of!(HeadingV1, heading_std_rad), 40);
        assert_eq!(offset_of!(HeadingV1, bias_rad_s), 48);
        assert_eq!(offset_of!(HeadingV1, temperature_c), 52);
        assert_eq!(offset_of!(HeadingV1, motion_state), 56);
        assert_eq!(offset_of!(HeadingV1, flags), 60);
    }

    #[test]
    fn status_v2_layout_is_as_documented() {
        assert_eq!(size_of::<StatusV2>(), 544);
        assert_eq!(align_of::<StatusV2>(), 8);
        assert_eq!(offset_of!(StatusV2, state), 0);
        assert_eq!(offset_of!(StatusV2, calibration), 4);
        assert_eq!(offset_of!(StatusV2, timestamp_ns), 8);
        assert_eq!(offset_of!(StatusV2, uptime_ns), 16);
        assert_eq!(offset_of!(StatusV2, sample_rate_hz), 24);
        assert_eq!(offset_of!(StatusV2, nominal_rate_hz), 32);
        assert_eq!(offset_of!(StatusV2, samples), 40);
        assert_eq!(offset_of!(StatusV2, heading_sequence), 48);
        assert_eq!(offset_of!(StatusV2, overruns), 56);
        assert_eq!(offset_of!(StatusV2, bus_errors), 64);
        assert_eq!(offset_of!(StatusV2, dropped), 72);
        assert_eq!(offset_of!(StatusV2, sequence_gaps), 80);
        assert_eq!(offset_of!(StatusV2, calibration_restarts), 88);
        assert_eq!(offset_of!(StatusV2, flags), 92);
        assert_eq!(offset_of!(StatusV2, published), 96);
        assert_eq!(offset_of!(StatusV2, lost_overrun), 104);
        assert_eq!(offset_of!(StatusV2, lost_bus), 112);
        assert_eq!(offset_of!(StatusV2, lost_stall), 120);
        assert_eq!(offset_of!(StatusV2, publish_failed), 128);
        assert_eq!(offset_of!(StatusV2, rejected_outputs), 136);
        assert_eq!(offset_of!(StatusV2, stalled_transfers), 144);
        assert_eq!(offset_of!(StatusV2, degraded_reasons), 152);
        assert_eq!(offset_of!(StatusV2, reserved), 156);
        assert_eq!(offset_of!(StatusV2, last_error), 160);
        assert_eq!(offset_of!(StatusV2, degraded_text), 288);
    }

    #[test]
    fn every_degraded_reason_fits_in_degraded_text() {
        let mut s = StatusV2::default();
        s.set_degraded(DegradedReasons::all());
        assert_eq!(s.degraded_text(), DegradedReasons::all().describe());
        assert_eq!(s.degraded(), DegradedReasons::all());
        s.set_degraded(DegradedReasons::empty());
        assert_eq!((s.degraded_text(), s.degraded_reasons), ("", 0));
        assert!(s.degraded_text.iter().all(|&b| b == 0));
    }

    #[test]
    fn control_layouts_are_as_documented() {
        assert_eq!(size_of::<ControlRequestV1>(), 16);
        assert_eq!(offset_of!(ControlRequestV1, kind), 0);
        assert_eq!(offset_of!(ControlRequestV1, reserved), 4);
        assert_eq!(offset_of!(ControlRequestV1, arg), 8);
        assert_eq!(size_of::<ControlResponseV2>(), 552);
        assert_eq!(offset_of!(ControlResponseV2, code), 0);
        assert_eq!(offset_of!(ControlResponseV2, reserved), 4);
        assert_eq!(offset_of!(ControlResponseV2, status), 8);
    }

    #[test]
    fn type_names_are_the_documented_ones() {
        use iceoryx2::prelude::ZeroCopySend as _;
        // SAFETY: type_name is unsafe only because implementers must keep it stable.
        unsafe {
            assert_eq!(HeadingV1::type_name(), "l3gd20d::HeadingV1");
            assert_eq!(StatusV2::type_name(), "l3gd20d::StatusV2");
            assert_eq!(ControlRequestV1::type_name(), "l3gd20d::ControlRequestV1");
            assert_eq!(ControlResponseV2::type_name(), "l3gd20d::ControlResponseV2");
        }
        assert_eq!(HeadingV1::TYPE_NAME, "l3gd20d::HeadingV1");
        assert_eq!(StatusV2::TYPE_NAME, "l3gd20d::StatusV2");
    }

    #[test]
    fn wrap_rad_maps_into_the_half_open_interval() {
        for a in [-PI, PI, 3.0 * PI, -5.0 * PI, 1e9 + 0.5, -1e-300, PI - 1e-15] {
            let w = wrap_rad(a);
            assert!((-PI..PI).contains(&w), "{a} -> {w}");
        }
        assert_eq!(wrap_rad(PI), -PI);
        assert_eq!(wrap_rad(-PI), -PI);
        assert!((wrap_rad(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
    }

    #[test]
    fn flags_are_the_documented_bits() {
        assert_eq!(Flags::CALIBRATING.bits(), 1);
        assert_eq!(Flags::DEGRADED.bits(), 2);
        assert_eq!(Flags::SATURATED.bits(), 4);
        assert_eq!(Flags::GAP.bits(), 8);
        assert_eq!(Flags::HDE_APPLIED.bits(), 16);
        assert_eq!(Flags::SENSOR_FAULT.bits(), 32);
        assert_eq!(Flags::all().bits(), 0x3f);
    }

    #[test]
    fn last_error_round_trips_and_is_cut_at_a_char_boundary() {
        let mut s = StatusV2::default();
        assert_eq!(s.last_error(), "");
        s.set_last_error("spi: bus error reading FIFO_SRC");
        assert_eq!(s.last_error(), "spi: bus error reading FIFO_SRC");
        // 126 ASCII bytes then a 2-byte char: it does not fit with the NUL.
        let long = format!("{}é", "x".repeat(126));
        s.set_last_error(&long);
        assert_eq!(s.last_error(), "x".repeat(126));
        assert_eq!(s.last_error[127], 0);
        s.set_last_error("short");
        assert_eq!(s.last_error(), "short");
        assert!(s.last_error[5..].iter().all(|&b| b == 0));
    }

    #[test]
    fn enums_decode_their_wire_values() {
        for st in [
            DaemonState::Starting,
            DaemonState::Calibrating,
            DaemonState::Running,
            DaemonState::Degraded,
            DaemonState::SensorFault,
            DaemonState::Stopping,
        ] {
            assert_eq!(DaemonState::from_u32(st as u32), Some(st));
        }
        assert_eq!(DaemonState::from_u32(6), None);
        assert_eq!(
            CalibrationState::from_u32(3),
            Some(CalibrationState::Fallback)
        );
        assert_eq!(CalibrationState::from_u32(4), None);
        assert_eq!(ControlCode::from_u32(2), Some(ControlCode::InvalidArgument));
        assert_eq!(ControlCode::from_u32(99), None);
    }
}
