//! The acquisition counters the control plane reads (status, watchdog).

use std::fmt::Debug;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use l3gd20::Error;

use super::lock;

/// Acquisition counters, shared with the control plane (status, watchdog).
#[derive(Debug, Default)]
pub struct Counters {
    /// Samples pushed.
    pub samples: AtomicU64,
    /// FIFO drains that returned at least one sample.
    pub batches: AtomicU64,
    /// FIFO overruns seen (samples lost in the chip).
    pub overruns: AtomicU64,
    /// Samples dropped from the ring because the consumer fell behind.
    pub dropped: AtomicU64,
    /// Failed bus transfers (each failed step or init counts once).
    pub bus_errors: AtomicU64,
    /// Probes that found a WHO_AM_I no supported chip has.
    pub wrong_id: AtomicU64,
    /// Re-probes after repeated bus errors.
    pub reprobes: AtomicU64,
    /// Batches flagged because the output did not change (stuck sensor).
    pub stuck: AtomicU64,
    /// The measured sample rate in millihertz (0 until known).
    pub rate_mhz: AtomicU64,
    /// True while the sensor is failing (consecutive bus errors, wrong id).
    pub sensor_fault: AtomicBool,
    /// The last error, for status.
    pub last_error: Mutex<Option<String>>,
    /// Samples the chip made that never reached the ring, estimated from the
    /// stamps either side of each hole: after a FIFO overrun ...
    pub lost_overrun: AtomicU64,
    /// ... after failed transfers, re-probes or silence (the FIFO emptied by
    /// reconfiguring, the device gone) ...
    pub lost_bus: AtomicU64,
    /// ... while one transfer blocked for longer than half the FIFO's fill
    /// time (a stall: the chip overran meanwhile).
    pub lost_stall: AtomicU64,
    /// CLOCK_MONOTONIC time the bus transfer under way started, ns; 0 when
    /// none is (the control plane abandons one that takes too long).
    pub transfer_since_ns: AtomicU64,
    /// Transfers that took longer than the transfer timeout (stalls).
    pub stalled_transfers: AtomicU64,
    /// Set by the control plane when it reported the transfer under way as
    /// stalled; the acquirer clears it (and the fault) when it returns.
    pub stall_reported: AtomicBool,
    /// CLOCK_MONOTONIC stamp of the newest sample pushed, ns (0: none yet):
    /// where the hole of a transfer still stalled begins.
    pub last_stamp_ns: AtomicU64,
}

/// A copy of [`Counters`] at one moment.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CountersSnapshot {
    pub samples: u64,
    pub batches: u64,
    pub overruns: u64,
    pub dropped: u64,
    pub bus_errors: u64,
    pub wrong_id: u64,
    pub reprobes: u64,
    pub stuck: u64,
    pub rate_hz: f64,
    pub sensor_fault: bool,
    pub last_error: Option<String>,
    pub lost_overrun: u64,
    pub lost_bus: u64,
    pub lost_stall: u64,
    pub stalled_transfers: u64,
    pub stall_reported: bool,
    pub last_stamp_ns: u64,
}

impl CountersSnapshot {
    /// The samples of the hole a transfer still stalled has made so far
    /// (0 unless one is reported stalled): from the newest stamp to `now_ns`
    /// at `rate_hz` (the measured rate, else `nominal_hz`). They are not in
    /// `lost_stall` yet: the acquirer counts the hole when the transfer
    /// returns (reading the FIFO's newest 32 of them), and never if it is
    /// abandoned.
    pub fn open_stall_loss(&self, now_ns: u64, nominal_hz: f64) -> u64 {
        if !self.stall_reported || self.last_stamp_ns == 0 {
            return 0;
        }
        let rate = if self.rate_hz > 0.0 {
            self.rate_hz
        } else {
            nominal_hz
        };
        (now_ns.saturating_sub(self.last_stamp_ns) as f64 * 1e-9 * rate).floor() as u64
    }
}

impl Counters {
    pub fn snapshot(&self) -> CountersSnapshot {
        CountersSnapshot {
            samples: self.samples.load(Ordering::Relaxed),
            batches: self.batches.load(Ordering::Relaxed),
            overruns: self.overruns.load(Ordering::Relaxed),
            dropped: self.dropped.load(Ordering::Relaxed),
            bus_errors: self.bus_errors.load(Ordering::Relaxed),
            wrong_id: self.wrong_id.load(Ordering::Relaxed),
            reprobes: self.reprobes.load(Ordering::Relaxed),
            stuck: self.stuck.load(Ordering::Relaxed),
            rate_hz: self.rate_mhz.load(Ordering::Relaxed) as f64 / 1e3,
            sensor_fault: self.sensor_fault.load(Ordering::Relaxed),
            last_error: lock(&self.last_error).clone(),
            lost_overrun: self.lost_overrun.load(Ordering::Relaxed),
            lost_bus: self.lost_bus.load(Ordering::Relaxed),
            lost_stall: self.lost_stall.load(Ordering::Relaxed),
            stalled_transfers: self.stalled_transfers.load(Ordering::Relaxed),
            stall_reported: self.stall_reported.load(Ordering::Relaxed),
            last_stamp_ns: self.last_stamp_ns.load(Ordering::Relaxed),
        }
    }

    pub(super) fn record_error<E: Debug>(&self, e: &Error<E>) {
        let c = match e {
            Error::WrongDeviceId(_) => &self.wrong_id,
            _ => &self.bus_errors,
        };
        c.fetch_add(1, Ordering::Relaxed);
        *lock(&self.last_error) = Some(e.to_string());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_wrong_chip_and_a_bus_error_are_counted_apart_and_the_last_is_kept() {
        let c = Counters::default();
        c.record_error(&Error::<&str>::Comm("nak"));
        c.record_error(&Error::<&str>::WrongDeviceId(0x33));
        c.rate_mhz.store(95_012, Ordering::Relaxed);
        let s = c.snapshot();
        assert_eq!((s.bus_errors, s.wrong_id), (1, 1));
        assert_eq!(s.rate_hz, 95.012);
        assert!(s.last_error.unwrap().contains("0x33"));
    }

    #[test]
    fn the_open_hole_of_a_stalled_transfer_counts_only_while_it_is_reported() {
        let c = Counters::default();
        c.last_stamp_ns.store(1_000_000_000, Ordering::Relaxed);
        let now = 3_000_000_000;
        assert_eq!(c.snapshot().open_stall_loss(now, 95.0), 0);
        c.stall_reported.store(true, Ordering::Relaxed);
        assert_eq!(c.snapshot().open_stall_loss(now, 95.0), 190);
        c.rate_mhz.store(760_000, Ordering::Relaxed);
        assert_eq!(c.snapshot().open_stall_loss(now, 95.0), 1520);
    }
}
