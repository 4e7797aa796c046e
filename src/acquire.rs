//! Acquisition: drains the FIFO at the watermark period (or on the data-ready
//! GPIO line), stamps samples with the clock (CLOCK_MONOTONIC in the daemon)
//! and hands them to a bounded SPSC ring without ever blocking on its
//! consumer.
//!
//! - [`ring`] is the queue between the acquire thread and the correction
//!   thread. On overflow the producer drops the oldest sample; every pushed
//!   sample carries a sequence number, so the consumer marks [`flags::GAP`]
//!   on exactly the first sample after a hole.
//! - [`RateEstimator`] measures the part's real sample period from sample
//!   counts against read times (the oscillator is off nominal by its
//!   tolerance), starting from the nominal ODR.
//! - [`Acquirer::step`] is one cycle: read FIFO_SRC and burst-drain the FIFO,
//!   read OUT_TEMP now and then, stamp (the newest sample gets the read time,
//!   earlier ones are spread back by the measured period), flag, push.
//! - [`Acquirer::run`] loops `step` until told to stop, waking through a
//!   [`Wakeup`] ([`PollWakeup`] sleeps on the clock, so on a
//!   [`crate::clock::VirtualClock`] the loop runs as fast as the CPU;
//!   [`GpioWakeup`] waits for the INT2 line), and survives bus errors:
//!   counted, retried with bounded exponential backoff, re-probed and
//!   reconfigured after a few in a row. It never panics.

use std::fmt::Debug;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::Thread;
use std::time::Duration;

use crossbeam_queue::ArrayQueue;
use l3gd20::{Chip, Error, FIFO_DEPTH, FifoMode, Interface, L3gd20, Settings};

use crate::clock::Clock;
use crate::sample::{Sample, flags};

/// One acquired sample with its time.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct Stamped {
    /// Clock time of the sample, nanoseconds (CLOCK_MONOTONIC in the daemon).
    pub t_ns: u64,
    /// OUT_X, OUT_Y, OUT_Z counts.
    pub raw: [i16; 3],
    /// The latest OUT_TEMP reading.
    pub temp_raw: i8,
    /// [`flags::GAP`], [`flags::SENSOR_FAULT`].
    pub flags: u32,
}

impl Stamped {
    /// The pipeline's sample, with time relative to `t0_ns` (the first
    /// sample of the run), computed as DESIGN.md and [`Sample::t_s`] say.
    pub fn to_sample(&self, t0_ns: u64) -> Sample {
        Sample {
            t_s: self.t_ns.saturating_sub(t0_ns) as f64 / 1e9,
            raw: self.raw,
            temp_raw: self.temp_raw,
            flags: self.flags,
        }
    }
}

// ---------------------------------------------------------------- the ring

struct Slot {
    seq: u64,
    s: Stamped,
}

struct RingShared {
    q: ArrayQueue<Slot>,
    dropped: AtomicU64,
    /// The consumer's thread while it waits in [`Consumer::pop_timeout`].
    waiter: Mutex<Option<Thread>>,
}

/// The acquire side of the ring. Not `Clone`: one producer.
pub struct Producer {
    shared: Arc<RingShared>,
    next_seq: u64,
}

/// The correction side of the ring. Not `Clone`: one consumer.
pub struct Consumer {
    shared: Arc<RingShared>,
    expect_seq: u64,
}

/// A bounded single-producer single-consumer ring of `capacity` samples
/// (at least 1). The producer never blocks: when the ring is full it drops
/// the oldest sample and counts it.
pub fn ring(capacity: usize) -> (Producer, Consumer) {
    let shared = Arc::new(RingShared {
        q: ArrayQueue::new(capacity.max(1)),
        dropped: AtomicU64::new(0),
        waiter: Mutex::new(None),
    });
    (
        Producer {
            shared: shared.clone(),
            next_seq: 0,
        },
        Consumer {
            shared,
            expect_seq: 0,
        },
    )
}

impl Producer {
    /// Pushes a sample; returns true when the oldest one was dropped to make
    /// room.
    pub fn push(&mut self, s: Stamped) -> bool {
        let seq = self.next_seq;
        self.next_seq += 1;
        let dropped = self.shared.q.force_push(Slot { seq, s }).is_some();
        if dropped {
            self.shared.dropped.fetch_add(1, Ordering::Relaxed);
        }
        // try_lock: never wait on the consumer; if it is registering right
        // now it checks the queue after registering anyway.
        if let Ok(w) = self.shared.waiter.try_lock()
            && let Some(t) = w.as_ref()
        {
            t.unpark();
        }
        dropped
    }

    /// Samples dropped so far because the consumer fell behind.
    pub fn dropped(&self) -> u64 {
        self.shared.dropped.load(Ordering::Relaxed)
    }
}

impl Consumer {
    /// The oldest sample, with [`flags::GAP`] added when samples were
    /// dropped just before it.
    pub fn pop(&mut self) -> Option<Stamped> {
        let Slot { seq, mut s } = self.shared.q.pop()?;
        if seq != self.expect_seq {
            s.flags |= flags::GAP;
        }
        self.expect_seq = seq + 1;
        Some(s)
    }

    /// Like [`Consumer::pop`], but waits up to `timeout` for a sample.
    pub fn pop_timeout(&mut self, timeout: Duration) -> Option<Stamped> {
        if let Some(s) = self.pop() {
            return Some(s);
        }
        *lock(&self.shared.waiter) = Some(std::thread::current());
        let r = match self.pop() {
            Some(s) => Some(s),
            None => {
                std::thread::park_timeout(timeout);
                self.pop()
            }
        };
        *lock(&self.shared.waiter) = None;
        r
    }

    pub fn len(&self) -> usize {
        self.shared.q.len()
    }

    pub fn is_empty(&self) -> bool {
        self.shared.q.is_empty()
    }

    pub fn capacity(&self) -> usize {
        self.shared.q.capacity()
    }

    /// Samples dropped so far because this consumer fell behind.
    pub fn dropped(&self) -> u64 {
        self.shared.dropped.load(Ordering::Relaxed)
    }
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// Where [`Acquirer::step`] puts samples: the ring, or a `Vec` (tests,
/// `record`). `push` returns true when an older sample had to be dropped.
pub trait Sink {
    fn push(&mut self, s: Stamped) -> bool;
}

impl Sink for Producer {
    fn push(&mut self, s: Stamped) -> bool {
        Producer::push(self, s)
    }
}

impl Sink for Vec<Stamped> {
    fn push(&mut self, s: Stamped) -> bool {
        Vec::push(self, s);
        false
    }
}

// ------------------------------------------------------------ the counters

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
        }
    }

    fn record_error<E: Debug>(&self, e: &Error<E>) {
        let c = match e {
            Error::WrongDeviceId(_) => &self.wrong_id,
            _ => &self.bus_errors,
        };
        c.fetch_add(1, Ordering::Relaxed);
        *lock(&self.last_error) = Some(e.to_string());
    }
}

// ------------------------------------------------------ the rate estimator

/// The real sample period, from cumulative sample counts against read
/// times: period = (t_k - t_ref) / (N_k - N_ref), over a baseline that is at
/// least `window` samples long once warmed up (the reference point moves
/// forward so the estimate follows slow changes of the part's rate). Until
/// the baseline holds `min_samples`, or when the fit is more than
/// `max_deviation` away from nominal (samples lost, a clock jump), it gives
/// the nominal period. Pure: no clock, no I/O.
#[derive(Clone, Debug)]
pub struct RateEstimator {
    nominal_ns: f64,
    min_samples: u64,
    window: u64,
    max_deviation: f64,
    n: u64,
    reference: Option<(u64, u64)>,
    middle: Option<(u64, u64)>,
    last: Option<(u64, u64)>,
}

impl RateEstimator {
    pub fn new(nominal_hz: f64) -> Self {
        RateEstimator {
            nominal_ns: 1e9 / nominal_hz,
            min_samples: 64,
            window: 8192,
            max_deviation: 0.10,
            n: 0,
            reference: None,
            middle: None,
            last: None,
        }
    }

    /// Baseline length: at least `min_samples` before the fit is used, moved
    /// forward once it exceeds twice `window`.
    pub fn with_window(mut self, min_samples: u64, window: u64) -> Self {
        self.min_samples = min_samples.max(1);
        self.window = window.max(self.min_samples);
        self
    }

    pub fn nominal_period_ns(&self) -> f64 {
        self.nominal_ns
    }

    /// A read at `t_ns` returned `count` new samples (the newest taken just
    /// before `t_ns`).
    pub fn observe(&mut self, t_ns: u64, count: usize) {
        self.n += count as u64;
        let now = (t_ns, self.n);
        match self.reference {
            None => {
                self.reference = Some(now);
                self.middle = Some(now);
            }
            Some((_, n_ref)) => {
                let (_, n_mid) = self.middle.unwrap_or(now);
                if self.n - n_ref >= 2 * self.window && self.n - n_mid >= self.window {
                    self.reference = self.middle;
                    self.middle = Some(now);
                }
            }
        }
        self.last = Some(now);
    }

    /// Forgets the baseline (after an overrun or a bus error: the count of
    /// samples the chip produced is no longer known).
    pub fn reset(&mut self) {
        self.reference = None;
        self.middle = None;
        self.last = None;
    }

    /// The fitted period, if the baseline is long enough and plausible.
    pub fn measured_period_ns(&self) -> Option<f64> {
        let (t0, n0) = self.reference?;
        let (t1, n1) = self.last?;
        if n1 - n0 < self.min_samples || t1 <= t0 {
            return None;
        }
        let p = (t1 - t0) as f64 / (n1 - n0) as f64;
        ((p / self.nominal_ns - 1.0).abs() <= self.max_deviation).then_some(p)
    }

    /// The period to stamp with: measured when known, nominal otherwise.
    pub fn period_ns(&self) -> f64 {
        self.measured_period_ns().unwrap_or(self.nominal_ns)
    }
}

// ---------------------------------------------------------- stuck output

/// Counts consecutive identical X, Y, Z samples. A live gyro's noise (a few
/// digits rms even at 2000 dps) makes long runs of identical triples
/// practically impossible, so a run of `threshold` marks the sensor stuck.
#[derive(Clone, Debug)]
pub struct StuckDetector {
    threshold: u32,
    last: Option<[i16; 3]>,
    run: u32,
}

impl StuckDetector {
    pub fn new(threshold: u32) -> Self {
        StuckDetector {
            threshold: threshold.max(2),
            last: None,
            run: 0,
        }
    }

    /// True while the output is stuck (this sample and the `threshold - 1`
    /// before it are identical).
    pub fn observe(&mut self, raw: [i16; 3]) -> bool {
        if self.last == Some(raw) {
            self.run = self.run.saturating_add(1);
        } else {
            self.last = Some(raw);
            self.run = 1;
        }
        self.run >= self.threshold
    }

    pub fn reset(&mut self) {
        self.last = None;
        self.run = 0;
    }
}

// ---------------------------------------------------------------- wake-ups

/// What the acquire loop waits on between drains.
pub trait Wakeup {
    /// Returns when the next drain should happen. `due_ns` is when the FIFO
    /// is expected to hold a watermark's worth of samples; `period_ns` is
    /// the watermark period. Implementations must return by `due_ns +
    /// period_ns` at the latest, and may return early when `stop` is set.
    fn wait(&mut self, clock: &dyn Clock, due_ns: u64, period_ns: u64, stop: &AtomicBool);
}

/// Polls: sleeps on the clock until the drain is due. On a
/// [`crate::clock::VirtualClock`] the sleep is a jump of time.
#[derive(Clone, Copy, Debug, Default)]
pub struct PollWakeup;

impl Wakeup for PollWakeup {
    fn wait(&mut self, clock: &dyn Clock, due_ns: u64, _period_ns: u64, _stop: &AtomicBool) {
        clock.sleep_until_ns(due_ns);
    }
}

/// Waits for a rising edge of the INT2 (watermark / data-ready) GPIO line,
/// falling back to polling when the edge does not come by `due + period`
/// (a missed edge must not stall acquisition). Real time only: it waits on
/// the kernel, not on the clock it is given.
#[derive(Debug)]
pub struct GpioWakeup {
    line: crate::backend::linux::DrdyLine,
    /// Edge waits that timed out.
    pub timeouts: u64,
    /// Errors polling the line (then it sleeps on the clock instead).
    pub errors: u64,
}

impl GpioWakeup {
    pub fn new(line: crate::backend::linux::DrdyLine) -> Self {
        GpioWakeup {
            line,
            timeouts: 0,
            errors: 0,
        }
    }
}

impl Wakeup for GpioWakeup {
    fn wait(&mut self, clock: &dyn Clock, due_ns: u64, period_ns: u64, stop: &AtomicBool) {
        let limit = due_ns.saturating_add(period_ns);
        // Wait in slices of at most 100 ms so a stop request is seen.
        loop {
            let now = clock.now_ns();
            if now >= limit || stop.load(Ordering::Relaxed) {
                self.timeouts += 1;
                return;
            }
            let ms = ((limit - now) / 1_000_000).clamp(1, 100) as i32;
            match self.line.wait(ms) {
                Ok(true) => return,
                Ok(false) => {}
                Err(_) => {
                    self.errors += 1;
                    clock.sleep_until_ns(due_ns);
                    return;
                }
            }
        }
    }
}

/// How the daemon wakes its acquire loop (from the config).
#[derive(Clone, Debug, PartialEq, Eq, Default)]
pub enum WakeupSource {
    /// Sleep for the watermark period between drains.
    #[default]
    Poll,
    /// Wait for edges on `line` of the GPIO chip at `chip` (e.g. `/dev/gpiochip0`).
    Gpio { chip: std::path::PathBuf, line: u32 },
}

impl WakeupSource {
    /// Opens the source: a [`PollWakeup`] or a [`GpioWakeup`] on the line.
    pub fn open(&self) -> Result<Box<dyn Wakeup + Send>, crate::backend::linux::DeviceError> {
        Ok(match self {
            WakeupSource::Poll => Box::new(PollWakeup),
            WakeupSource::Gpio { chip, line } => Box::new(GpioWakeup::new(
                crate::backend::linux::open_drdy_line(chip, *line)?,
            )),
        })
    }
}

impl<W: Wakeup + ?Sized> Wakeup for Box<W> {
    fn wait(&mut self, clock: &dyn Clock, due_ns: u64, period_ns: u64, stop: &AtomicBool) {
        (**self).wait(clock, due_ns, period_ns, stop)
    }
}

// --------------------------------------------------------------- acquirer

/// Acquisition settings beyond the chip's.
#[derive(Clone, Debug, PartialEq)]
pub struct AcquireConfig {
    pub settings: Settings,
    /// OUT_TEMP is read when this long has passed since the last reading.
    pub temp_period_ns: u64,
    /// First retry delay after a bus error; doubles per consecutive error.
    pub backoff_initial_ns: u64,
    /// Upper bound of the retry delay.
    pub backoff_max_ns: u64,
    /// Consecutive failed steps before re-probing and reconfiguring.
    pub reprobe_after: u32,
    /// Identical consecutive samples that mark the output stuck; `None`
    /// disables the check (for noise-free synthetic sources).
    pub stuck_samples: Option<u32>,
}

impl Default for AcquireConfig {
    fn default() -> Self {
        AcquireConfig {
            settings: Settings::default(),
            temp_period_ns: 1_000_000_000,
            backoff_initial_ns: 1_000_000,
            backoff_max_ns: 1_000_000_000,
            reprobe_after: 3,
            stuck_samples: Some(256),
        }
    }
}

/// What one [`Acquirer::step`] did.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct StepReport {
    /// Samples pushed.
    pub count: usize,
    /// The FIFO had overrun (samples lost in the chip).
    pub overrun: bool,
    /// Older samples the sink dropped to take these.
    pub dropped: usize,
}

/// Owns the driver and a clock; see the module documentation.
pub struct Acquirer<IFACE, C> {
    driver: L3gd20<IFACE>,
    clock: C,
    cfg: AcquireConfig,
    counters: Arc<Counters>,
    chip: Option<Chip>,
    rate: RateEstimator,
    stuck: Option<StuckDetector>,
    temp: i8,
    last_temp_ns: Option<u64>,
    last_t_ns: Option<u64>,
    /// Flags for the first sample of the next batch (GAP after an error).
    pending_flags: u32,
    buf: [[i16; 3]; FIFO_DEPTH],
}

impl<IFACE, C> Acquirer<IFACE, C>
where
    IFACE: Interface,
    IFACE::Error: Debug,
    C: Clock,
{
    /// Does not touch the bus: [`Acquirer::init`] (or the first step) probes
    /// and configures.
    pub fn new(driver: L3gd20<IFACE>, clock: C, cfg: AcquireConfig) -> Self {
        // Nominal until probed: the L3GD20 table, the part this daemon is for.
        let nominal = Chip::L3gd20.odr_hz(cfg.settings.odr);
        let stuck = cfg.stuck_samples.map(StuckDetector::new);
        Acquirer {
            driver,
            clock,
            cfg,
            counters: Arc::new(Counters::default()),
            chip: None,
            rate: RateEstimator::new(nominal),
            stuck,
            temp: 0,
            last_temp_ns: None,
            last_t_ns: None,
            pending_flags: 0,
            buf: [[0; 3]; FIFO_DEPTH],
        }
    }

    /// The shared counters (clone the `Arc` for the control plane).
    pub fn counters(&self) -> &Arc<Counters> {
        &self.counters
    }

    pub fn chip(&self) -> Option<Chip> {
        self.chip
    }

    pub fn clock(&self) -> &C {
        &self.clock
    }

    pub fn driver_mut(&mut self) -> &mut L3gd20<IFACE> {
        &mut self.driver
    }

    /// Gives the driver back.
    pub fn into_driver(self) -> L3gd20<IFACE> {
        self.driver
    }

    /// Nominal sample rate of the configured ODR on the probed chip.
    pub fn nominal_odr_hz(&self) -> f64 {
        1e9 / self.rate.nominal_period_ns()
    }

    /// The period samples are currently stamped with.
    pub fn period_ns(&self) -> f64 {
        self.rate.period_ns()
    }

    /// The watermark period: how long the FIFO takes to fill to the
    /// watermark (at least one sample).
    pub fn watermark_period_ns(&self) -> u64 {
        let wtm = if self.cfg.settings.fifo_mode == FifoMode::Bypass {
            1
        } else {
            self.cfg.settings.fifo_watermark.max(1)
        };
        (self.rate.period_ns() * wtm as f64) as u64
    }

    /// How long the chip may deliver nothing before it is presumed reset:
    /// eight watermark periods, and at least 250 ms.
    pub fn silence_limit_ns(&self) -> u64 {
        self.watermark_period_ns()
            .saturating_mul(8)
            .max(250_000_000)
    }

    /// Probes WHO_AM_I and writes the configuration (which also empties the
    /// FIFO). The next batch is flagged GAP if this follows an error.
    pub fn init(&mut self) -> Result<Chip, Error<IFACE::Error>> {
        let chip = self.driver.probe()?;
        self.driver.configure(&self.cfg.settings)?;
        let nominal = chip.odr_hz(self.cfg.settings.odr);
        if (nominal - self.nominal_odr_hz()).abs() > 1e-9 {
            self.rate = RateEstimator::new(nominal);
        } else {
            self.rate.reset();
        }
        self.chip = Some(chip);
        self.last_temp_ns = None;
        if let Some(s) = self.stuck.as_mut() {
            s.reset();
        }
        Ok(chip)
    }

    /// One cycle: drain the FIFO, maybe read OUT_TEMP, stamp, push to `sink`.
    pub fn step(&mut self, sink: &mut impl Sink) -> Result<StepReport, Error<IFACE::Error>> {
        if self.chip.is_none() {
            self.init()?;
        }
        let (count, overrun) = if self.cfg.settings.fifo_mode == FifoMode::Bypass {
            let st = self.driver.read_status()?;
            if st.xyz_data_available {
                self.buf[0] = self.driver.read_sample()?;
                (1, st.xyz_overrun)
            } else {
                (0, st.xyz_overrun)
            }
        } else {
            let b = self.driver.read_fifo(&mut self.buf)?;
            (b.count, b.overrun)
        };
        // The clock is read after the drain: the newest sample was taken
        // before the read ended, however long the read blocked (a host stall
        // mid-transfer would otherwise stamp a full FIFO before the stall).
        let t = self.clock.now_ns();
        // Only with data: before the first sample, OUT_TEMP holds no reading.
        if count > 0
            && self
                .last_temp_ns
                .is_none_or(|l| t.saturating_sub(l) >= self.cfg.temp_period_ns)
        {
            self.temp = self.driver.read_temperature()?;
            self.last_temp_ns = Some(t);
        }

        if overrun {
            self.counters.overruns.fetch_add(1, Ordering::Relaxed);
            self.pending_flags |= flags::GAP;
            // The chip dropped an unknown number of samples: the count no
            // longer tracks its clock.
            self.rate.reset();
        }
        if count == 0 {
            return Ok(StepReport {
                count: 0,
                overrun,
                dropped: 0,
            });
        }
        self.rate.observe(t, count);
        let period = self.rate.period_ns();
        if let Some(p) = self.rate.measured_period_ns() {
            self.counters
                .rate_mhz
                .store((1e12 / p).round() as u64, Ordering::Relaxed);
        }

        let mut stuck_batch = false;
        let mut dropped = 0;
        for i in 0..count {
            let back = ((count - 1 - i) as f64 * period).round() as u64;
            let mut ts = t.saturating_sub(back);
            // Stamps never go back nor repeat, whatever the host's jitter.
            if let Some(last) = self.last_t_ns
                && ts <= last
            {
                ts = last + 1;
            }
            self.last_t_ns = Some(ts);
            let raw = self.buf[i];
            let mut f = if i == 0 {
                std::mem::take(&mut self.pending_flags)
            } else {
                0
            };
            if let Some(sd) = self.stuck.as_mut()
                && sd.observe(raw)
            {
                f |= flags::SENSOR_FAULT;
                stuck_batch = true;
            }
            if sink.push(Stamped {
                t_ns: ts,
                raw,
                temp_raw: self.temp,
                flags: f,
            }) {
                dropped += 1;
            }
        }
        let c = &self.counters;
        c.samples.fetch_add(count as u64, Ordering::Relaxed);
        c.batches.fetch_add(1, Ordering::Relaxed);
        c.dropped.fetch_add(dropped as u64, Ordering::Relaxed);
        if stuck_batch {
            c.stuck.fetch_add(1, Ordering::Relaxed);
        }
        Ok(StepReport {
            count,
            overrun,
            dropped,
        })
    }

    /// Runs until `stop` is set: wait, step, repeat. Bus errors are counted,
    /// retried after a delay doubling from `backoff_initial_ns` up to
    /// `backoff_max_ns`; after `reprobe_after` failures in a row the chip is
    /// probed and configured again. The first batch after an error is
    /// flagged GAP. A wrong WHO_AM_I is retried the same way (the chip may
    /// still be powering up, or be swapped). Returns `Ok` when stopped, and
    /// `Err` only for invalid settings, which no retry can fix. A chip that
    /// answers but delivers no sample for [`Acquirer::silence_limit_ns`] was
    /// reset behind our back (it powers up powered down): it is re-probed and
    /// configured again, and the gap flagged. Never panics, never blocks on
    /// the sink.
    pub fn run(
        &mut self,
        stop: &AtomicBool,
        sink: &mut impl Sink,
        wakeup: &mut impl Wakeup,
    ) -> Result<(), Error<IFACE::Error>> {
        self.cfg
            .settings
            .validate()
            .map_err(Error::InvalidSetting)?;
        let mut failures: u32 = 0;
        let mut due = self.clock.now_ns();
        let mut last_data_ns = due;
        while !stop.load(Ordering::Relaxed) {
            let initialising = self.chip.is_none();
            let result = if initialising {
                self.init().map(|_| StepReport::default())
            } else {
                let period = self.watermark_period_ns();
                wakeup.wait(&self.clock, due, period, stop);
                if stop.load(Ordering::Relaxed) {
                    break;
                }
                self.step(sink)
            };
            let now = self.clock.now_ns();
            match result {
                Ok(r)
                    if !initialising
                        && r.count == 0
                        && now.saturating_sub(last_data_ns) > self.silence_limit_ns() =>
                {
                    // Answers on the bus but no data: the chip was reset
                    // (a brown-out, a glitch on its supply) and sits powered
                    // down at its reset values. Probe and configure it again.
                    *lock(&self.counters.last_error) = Some(format!(
                        "no samples from the gyro for {} ms; re-probing",
                        now.saturating_sub(last_data_ns) / 1_000_000
                    ));
                    self.counters.reprobes.fetch_add(1, Ordering::Relaxed);
                    self.chip = None;
                    self.pending_flags |= flags::GAP;
                    self.rate.reset();
                    last_data_ns = now;
                    due = now;
                }
                Ok(r) => {
                    if r.count > 0 || initialising || failures > 0 {
                        // A fresh (re)configuration starts the silence clock too.
                        last_data_ns = now;
                    }
                    if failures > 0 {
                        self.counters.sensor_fault.store(false, Ordering::Relaxed);
                    }
                    failures = 0;
                    // Schedule from now, not from the missed deadline: after
                    // a long stall, catching up would only drain empty FIFOs.
                    due = self
                        .clock
                        .now_ns()
                        .max(due)
                        .saturating_add(self.watermark_period_ns());
                }
                Err(Error::InvalidSetting(m)) => return Err(Error::InvalidSetting(m)),
                Err(e) => {
                    failures = failures.saturating_add(1);
                    self.counters.record_error(&e);
                    self.pending_flags |= flags::GAP;
                    self.rate.reset();
                    if failures >= self.cfg.reprobe_after || matches!(e, Error::WrongDeviceId(_)) {
                        self.counters.sensor_fault.store(true, Ordering::Relaxed);
                        if self.chip.take().is_some() {
                            self.counters.reprobes.fetch_add(1, Ordering::Relaxed);
                        }
                    }
                    let shift = (failures - 1).min(30);
                    let delay = self
                        .cfg
                        .backoff_initial_ns
                        .saturating_mul(1u64 << shift)
                        .min(self.cfg.backoff_max_ns);
                    let until = self.clock.now_ns().saturating_add(delay);
                    self.clock.sleep_until_ns(until);
                    due = self.clock.now_ns();
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::clock::VirtualClock;
    use l3gd20::{FullScale, OdrCode};

    fn st(t: u64, v: i16) -> Stamped {
        Stamped {
            t_ns: t,
            raw: [v, 0, 0],
            temp_raw: 0,
            flags: 0,
        }
    }

    #[test]
    fn ring_drops_oldest_and_flags_the_next_sample_as_gap() {
        let (mut p, mut c) = ring(3);
        for i in 0..5 {
            let dropped = p.push(st(i, i as i16));
            assert_eq!(dropped, i >= 3, "push {i}");
        }
        assert_eq!(p.dropped(), 2);
        let a = c.pop().unwrap();
        assert_eq!(a.raw[0], 2);
        assert_ne!(a.flags & flags::GAP, 0);
        let b = c.pop().unwrap();
        assert_eq!((b.raw[0], b.flags), (3, 0));
        let d = c.pop().unwrap();
        assert_eq!((d.raw[0], d.flags), (4, 0));
        assert!(c.pop().is_none());
        p.push(st(9, 9));
        assert_eq!(c.pop().unwrap().flags, 0);
    }

    #[test]
    fn ring_ends_are_send() {
        fn is_send<T: Send>() {}
        is_send::<Producer>();
        is_send::<Consumer>();
    }

    #[test]
    fn ring_delivers_in_order_across_threads() {
        let (mut p, mut c) = ring(1024);
        let h = std::thread::spawn(move || {
            for i in 0..10_000u64 {
                p.push(st(i, 0));
            }
            p
        });
        let mut got = Vec::new();
        while got.len() < 10_000 {
            match c.pop_timeout(Duration::from_millis(50)) {
                Some(s) => got.push(s),
                None => {
                    if h.is_finished() && c.is_empty() {
                        break;
                    }
                }
            }
        }
        let p = h.join().unwrap();
        // Whatever was dropped shows as a gap; the rest is in order.
        let gaps = got.iter().filter(|s| s.flags & flags::GAP != 0).count() as u64;
        assert_eq!(got.len() as u64 + p.dropped(), 10_000);
        assert!(gaps <= p.dropped());
        assert_eq!(p.dropped() > 0, gaps > 0);
        assert!(got.windows(2).all(|w| w[0].t_ns < w[1].t_ns));
    }

    #[test]
    fn rate_estimator_gives_nominal_until_baseline_is_long_enough() {
        let mut r = RateEstimator::new(95.0).with_window(64, 1000);
        r.observe(0, 16);
        assert_eq!(r.measured_period_ns(), None);
        assert!((r.period_ns() - 1e9 / 95.0).abs() < 1e-6);
    }

    #[test]
    fn rate_estimator_finds_the_real_rate() {
        // The part runs 2 % fast: 96.9 Hz instead of 95.
        let real = 1e9 / 96.9;
        let mut r = RateEstimator::new(95.0).with_window(64, 1000);
        let mut n = 0u64;
        for k in 0..400u64 {
            n += 16;
            // Read jitter up to 3 ms, bounded, deterministic.
            let jitter = (k * 7919 % 3000) * 1000;
            r.observe((n as f64 * real) as u64 + jitter, 16);
        }
        let p = r.measured_period_ns().unwrap();
        assert!((p / real - 1.0).abs() < 1e-3, "{p} vs {real}");
    }

    #[test]
    fn rate_estimator_rejects_an_implausible_fit() {
        let mut r = RateEstimator::new(95.0).with_window(16, 100);
        r.observe(0, 16);
        // 32 samples in 1 ms: not a 95 Hz part.
        r.observe(1_000_000, 16);
        assert_eq!(r.measured_period_ns(), None);
    }

    #[test]
    fn stuck_detector_needs_a_full_run_of_identical_samples() {
        let mut d = StuckDetector::new(4);
        assert!(!d.observe([1, 2, 3]));
        assert!(!d.observe([1, 2, 3]));
        assert!(!d.observe([1, 2, 3]));
        assert!(d.observe([1, 2, 3]));
        assert!(!d.observe([1, 2, 4]));
    }

    /// A tiny scripted chip: answers WHO_AM_I, accepts writes, reports
    /// `fifo_level` samples per FIFO_SRC read, fails while `fail` > 0.
    struct Scripted {
        who: u8,
        level: u8,
        src_extra: u8,
        fail: u32,
        next: i16,
        writes: Vec<(u8, u8)>,
        reads: u32,
    }

    impl Interface for Scripted {
        type Error = &'static str;
        fn write_register(&mut self, reg: u8, v: u8) -> Result<(), &'static str> {
            if self.fail > 0 {
                self.fail -= 1;
                return Err("nak");
            }
            self.writes.push((reg, v));
            Ok(())
        }
        fn read_register(&mut self, reg: u8) -> Result<u8, &'static str> {
            self.reads += 1;
            if self.fail > 0 {
                self.fail -= 1;
                return Err("nak");
            }
            Ok(match reg {
                0x0F => self.who,
                0x2F => self.level | self.src_extra,
                0x26 => 0xF0,
                _ => 0,
            })
        }
        fn read_registers(&mut self, _start: u8, buf: &mut [u8]) -> Result<(), &'static str> {
            for c in buf.chunks_exact_mut(6) {
                let v = self.next;
                self.next = self.next.wrapping_add(1);
                c.copy_from_slice(&[v.to_le_bytes(), [0, 0], [0, 0]].concat());
            }
            Ok(())
        }
    }

    fn scripted(level: u8) -> Scripted {
        Scripted {
            who: 0xD4,
            level,
            src_extra: 0,
            fail: 0,
            next: 0,
            writes: vec![],
            reads: 0,
        }
    }

    fn acq(s: Scripted) -> Acquirer<Scripted, VirtualClock> {
        let cfg = AcquireConfig {
            settings: Settings {
                odr: OdrCode::DR0,
                full_scale: FullScale::Dps250,
                ..Settings::default()
            },
            ..AcquireConfig::default()
        };
        Acquirer::new(L3gd20::new(s), VirtualClock::new(1_000_000_000), cfg)
    }

    #[test]
    fn step_stamps_newest_with_read_time_and_spreads_back_by_period() {
        let mut a = acq(scripted(4));
        let mut out = Vec::new();
        let r = a.step(&mut out).unwrap();
        assert_eq!(r.count, 4);
        let p = 1e9 / 95.0;
        let t = 1_000_000_000u64;
        let want: Vec<u64> = (0..4)
            .map(|i| t - ((3 - i) as f64 * p).round() as u64)
            .collect();
        assert_eq!(out.iter().map(|s| s.t_ns).collect::<Vec<_>>(), want);
        assert_eq!(
            out.iter().map(|s| s.raw[0]).collect::<Vec<_>>(),
            [0, 1, 2, 3]
        );
        assert!(out.iter().all(|s| s.temp_raw == -16 && s.flags == 0));
    }

    #[test]
    fn overrun_flags_the_first_sample_of_the_batch_and_is_counted() {
        let mut s = scripted(0);
        s.src_extra = 0x40 | 0x1F;
        let mut a = acq(s);
        let mut out = Vec::new();
        let r = a.step(&mut out).unwrap();
        assert_eq!((r.count, r.overrun), (32, true));
        assert_ne!(out[0].flags & flags::GAP, 0);
        assert!(out[1..].iter().all(|s| s.flags == 0));
        assert_eq!(a.counters().snapshot().overruns, 1);
    }

    #[test]
    fn ring_drops_are_counted_by_the_acquirer() {
        let mut a = acq(scripted(10));
        let (mut p, mut c) = ring(4);
        let r = a.step(&mut p).unwrap();
        assert_eq!(r.dropped, 6);
        assert_eq!(a.counters().snapshot().dropped, 6);
        assert_eq!(c.pop().unwrap().raw[0], 6);
    }

    #[test]
    fn stamps_stay_increasing_across_batches() {
        let mut a = acq(scripted(16));
        let mut out = Vec::new();
        for _ in 0..5 {
            a.step(&mut out).unwrap();
            // Wake early: the next batch's spread would reach back past the last one.
            a.clock().advance_ns(1_000_000);
        }
        assert!(out.windows(2).all(|w| w[0].t_ns < w[1].t_ns));
    }

    #[test]
    fn run_survives_bus_errors_then_reprobes_and_flags_the_gap() {
        let mut s = scripted(16);
        s.fail = 0;
        let mut a = acq(s);
        a.init().unwrap();
        // Three failures in a row: re-probe.
        a.driver_mut().interface_mut().fail = 3;
        let stop = AtomicBool::new(false);
        struct StopAfter<'a>(u32, &'a AtomicBool);
        impl Sink for StopAfter<'_> {
            fn push(&mut self, s: Stamped) -> bool {
                if self.0 == 0 {
                    assert_ne!(s.flags & flags::GAP, 0, "first sample after errors");
                }
                self.0 += 1;
                if self.0 >= 48 {
                    self.1.store(true, Ordering::Relaxed);
                }
                false
            }
        }
        let mut sink = StopAfter(0, &stop);
        a.run(&stop, &mut sink, &mut PollWakeup).unwrap();
        let c = a.counters().snapshot();
        assert_eq!(c.bus_errors, 3);
        assert_eq!(c.reprobes, 1);
        assert!(!c.sensor_fault);
        assert_eq!(c.last_error.as_deref(), Some("gyro bus error: \"nak\""));
        assert_eq!(c.samples, 48);
    }

    /// A virtual clock that raises `stop` once it reaches `stop_at_ns`.
    struct StopClock {
        inner: VirtualClock,
        stop_at_ns: u64,
        stop: Arc<AtomicBool>,
    }

    impl Clock for StopClock {
        fn now_ns(&self) -> u64 {
            self.inner.now_ns()
        }
        fn sleep_until_ns(&self, t_ns: u64) {
            self.inner.sleep_until_ns(t_ns);
            if self.inner.now_ns() >= self.stop_at_ns {
                self.stop.store(true, Ordering::Relaxed);
            }
        }
    }

    #[test]
    fn wrong_chip_keeps_retrying_with_bounded_backoff() {
        let mut s = scripted(16);
        s.who = 0x33;
        let stop = Arc::new(AtomicBool::new(false));
        let clock = StopClock {
            inner: VirtualClock::new(0),
            stop_at_ns: 20_000_000_000,
            stop: stop.clone(),
        };
        let mut a = Acquirer::new(L3gd20::new(s), clock, AcquireConfig::default());
        let mut out = Vec::new();
        a.run(&stop, &mut out, &mut PollWakeup).unwrap();
        assert!(out.is_empty());
        let c = a.counters().snapshot();
        assert!(c.sensor_fault);
        assert_eq!(c.bus_errors, 0);
        assert!(c.last_error.unwrap().contains("0x33"));
        // Delays 1, 2, 4, ... 512 ms (10 attempts, 1.023 s), then capped at
        // 1 s: 19 more attempts reach 20.023 s.
        assert_eq!(c.wrong_id, 29);
    }

    #[test]
    fn invalid_settings_end_the_run() {
        let stop = AtomicBool::new(false);
        let cfg = AcquireConfig {
            settings: Settings {
                fifo_watermark: 40,
                ..Settings::default()
            },
            ..AcquireConfig::default()
        };
        let mut a = Acquirer::new(L3gd20::new(scripted(0)), VirtualClock::new(0), cfg);
        let r = a.run(&stop, &mut Vec::new(), &mut PollWakeup);
        assert_eq!(
            r,
            Err(Error::InvalidSetting("fifo watermark must be 0..=31"))
        );
    }

    mod on_the_mock {
        use super::*;
        use crate::backend::mock::{MockConfig, MockHandle, MockL3gd20, SimpleRobot, YawProfile};

        type MockAcq =
            Acquirer<l3gd20::SpiInterface<MockL3gd20<VirtualClock, SimpleRobot>>, VirtualClock>;

        fn mock_acquirer() -> (MockAcq, MockHandle, VirtualClock) {
            let clock = VirtualClock::new(0);
            let robot = SimpleRobot::new(YawProfile::still()).with_noise(0.2, 3);
            let dev = MockL3gd20::new(MockConfig::default(), clock.clone(), robot);
            let h = dev.handle();
            let mut acq = Acquirer::new(
                L3gd20::new_with_spi(dev),
                clock.clone(),
                AcquireConfig::default(),
            );
            acq.init().unwrap();
            (acq, h, clock)
        }

        #[test]
        fn a_stall_mid_read_overruns_the_fifo_and_the_batch_is_stamped_after_it() {
            let (mut acq, h, clock) = mock_acquirer();
            let period = acq.watermark_period_ns();
            let mut out = Vec::new();
            for _ in 0..20 {
                clock.advance_ns(period);
                acq.step(&mut out).unwrap();
            }
            let before = out.len();
            let last_before = out[before - 1].t_ns;
            h.stall_next(1_000_000_000);
            clock.advance_ns(period);
            let r = acq.step(&mut out).unwrap();
            assert!(
                r.overrun,
                "a 1 s stall at 95 Hz must overrun a 32-level FIFO"
            );
            assert_eq!(r.count, 32);
            assert_eq!(acq.counters().snapshot().overruns, 1);
            let first_after = out[before];
            assert_ne!(first_after.flags & flags::GAP, 0);
            // The 32 levels are the last third of a second: the stamps jump
            // across the samples the chip lost.
            assert!(
                first_after.t_ns - last_before > 500_000_000,
                "jump {} ns",
                first_after.t_ns - last_before
            );
            assert_eq!(out.last().unwrap().t_ns, clock.now_ns());
        }

        #[test]
        fn a_chip_reset_behind_our_back_is_reprobed_and_the_gap_flagged() {
            let (mut acq, h, _clock) = mock_acquirer();
            // A disconnect of one transfer: the chip comes back at reset
            // values (powered down) without three errors in a row.
            h.disconnect_after(0, Some(1));
            let stop = AtomicBool::new(false);
            let mut sink: Vec<Stamped> = Vec::new();
            // Stop after 5 s of virtual time, from the wake-up.
            struct Until(u64);
            impl Wakeup for Until {
                fn wait(&mut self, c: &dyn Clock, due: u64, _p: u64, stop: &AtomicBool) {
                    c.sleep_until_ns(due);
                    if c.now_ns() >= self.0 {
                        stop.store(true, Ordering::Relaxed);
                    }
                }
            }
            acq.run(&stop, &mut sink, &mut Until(5_000_000_000))
                .unwrap();
            let c = acq.counters().snapshot();
            assert_eq!(h.counters().power_cycles, 1);
            assert!(c.reprobes >= 1, "{c:?}");
            assert!(
                sink.len() > 300,
                "acquisition resumed: {} samples in 5 s",
                sink.len()
            );
            let gaps = sink.iter().filter(|s| s.flags & flags::GAP != 0).count();
            assert!(gaps >= 1);
        }
    }
}
