//! Acquisition: drains the FIFO at the watermark period (or on the data-ready
//! GPIO line), stamps samples with the clock (CLOCK_MONOTONIC in the daemon)
//! and hands them to a bounded SPSC ring without ever blocking on its
//! consumer.
//!
//! - [`ring()`] is the queue between the acquire thread and the correction
//!   thread. On overflow the producer drops the oldest sample; every pushed
//!   sample carries a sequence number, so the consumer marks [`Flags::GAP`](crate::sample::Flags::GAP)
//!   on exactly the first sample after a hole.
//! - [`RateEstimator`] measures the part's real sample period from sample
//!   counts against read times (the oscillator is off nominal by its
//!   tolerance), starting from the nominal ODR.
//! - [`RepeatedOutput`] marks the output stuck when the same raw triple
//!   comes again and again.
//! - [`Acquirer::step`] is one cycle: read FIFO_SRC and burst-drain the FIFO,
//!   read OUT_TEMP now and then, stamp (the newest sample gets the read time,
//!   earlier ones are spread back by the measured period), flag, push.
//! - [`Acquirer::run`] loops `step` until told to stop, waking through a
//!   [`Wakeup`] ([`PollWakeup`] sleeps on the clock, so on a
//!   [`crate::clock::VirtualClock`] the loop runs as fast as the CPU;
//!   [`GpioWakeup`] waits for the INT2 line), and survives bus errors:
//!   counted, retried with bounded exponential backoff, re-probed and
//!   reconfigured after a few in a row. It never panics.

mod acquirer;
mod counters;
mod rate;
mod repeated;
mod ring;
mod wakeup;

use std::sync::Mutex;

use crate::sample::{Flags, Sample};

pub use acquirer::{Acquirer, AcquirerSettings, StepReport};
pub use counters::{Counters, CountersSnapshot};
pub use rate::RateEstimator;
pub use repeated::RepeatedOutput;
pub use ring::{Consumer, Handover, Producer, ring};
pub use wakeup::{GpioWakeup, PollWakeup, Wakeup, WakeupSource};

/// One acquired sample with its time.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct Stamped {
    /// Clock time of the sample, nanoseconds (CLOCK_MONOTONIC in the daemon).
    pub t_ns: u64,
    /// OUT_X, OUT_Y, OUT_Z counts.
    pub raw: [i16; 3],
    /// The latest OUT_TEMP reading.
    pub temp_raw: i8,
    /// [`Flags::GAP`](crate::sample::Flags::GAP),
    /// [`Flags::SENSOR_FAULT`](crate::sample::Flags::SENSOR_FAULT).
    pub flags: Flags,
}

impl Stamped {
    /// The pipeline's sample, with time relative to `t0_ns` (the first
    /// sample of the run), computed as docs/architecture.md section 1 and [`Sample::t_s`] say.
    pub fn to_sample(&self, t0_ns: u64) -> Sample {
        Sample {
            t_s: self.t_ns.saturating_sub(t0_ns) as f64 / 1e9,
            raw: self.raw,
            temp_raw: self.temp_raw,
            flags: self.flags,
        }
    }
}

/// Where [`Acquirer::step`] puts samples: the ring, or a `Vec` (tests,
/// `record`). `push` returns true when an older sample had to be dropped.
pub trait SampleSink {
    fn push(&mut self, s: Stamped) -> bool;

    /// A batch's bus transfer is about to start ([`Acquirer::run`], after
    /// its wait): the ring wakes its consumer early when it spins
    /// ([`Handover`]). Nothing by default.
    fn batch_start(&mut self) {}

    /// The batch is pushed ([`Acquirer::step`], also when it brought no
    /// sample; [`Acquirer::run`] after a failed step too): the ring wakes
    /// its consumer, once per batch. Nothing by default.
    fn batch_end(&mut self) {}
}

impl SampleSink for Vec<Stamped> {
    fn push(&mut self, s: Stamped) -> bool {
        Vec::push(self, s);
        false
    }
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}
