//! The acquirer: owns the driver and a clock, drains the FIFO, stamps and
//! flags samples, and survives bus errors (see the module documentation of
//! [`crate::acquire`]).

use std::fmt::Debug;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use l3gd20::{Chip, Error, FIFO_DEPTH, FifoMode, Interface, L3gd20, Settings};

use super::{Counters, RateEstimator, RepeatedOutput, SampleSink, Stamped, Wakeup, lock};
use crate::clock::Clock;
use crate::sample::Flags;

/// What the acquirer is set up with: the chip's settings and its own.
#[derive(Clone, Debug, PartialEq)]
pub struct AcquirerSettings {
    /// What [`L3gd20::configure`] writes at every (re)probe.
    pub chip: Settings,
    /// OUT_TEMP is read when this long has passed since the last reading.
    pub temp_period_ns: u64,
    /// First retry delay after a bus error; doubles per consecutive error.
    pub backoff_initial_ns: u64,
    /// Upper bound of the retry delay.
    pub backoff_max_ns: u64,
    /// Consecutive failed steps before re-probing and reconfiguring.
    pub reprobe_after: u32,
    /// Identical consecutive samples that mark the output stuck
    /// ([`RepeatedOutput`]); `None` disables the check (for noise-free
    /// synthetic sources).
    pub repeated_samples: Option<u32>,
}

impl Default for AcquirerSettings {
    fn default() -> Self {
        AcquirerSettings {
            chip: Settings::default(),
            temp_period_ns: 1_000_000_000,
            backoff_initial_ns: 1_000_000,
            backoff_max_ns: 1_000_000_000,
            reprobe_after: 3,
            repeated_samples: Some(256),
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
    settings: AcquirerSettings,
    counters: Arc<Counters>,
    chip: Option<Chip>,
    rate: RateEstimator,
    repeated: Option<RepeatedOutput>,
    temp: i8,
    last_temp_ns: Option<u64>,
    last_t_ns: Option<u64>,
    /// Flags for the first sample of the next batch (GAP after an error).
    pending_flags: Flags,
    /// The hole before the next batch follows an overrun (else a bus
    /// error, a re-probe or silence): where its lost samples are counted.
    pending_overrun: bool,
    /// ... follows a stall (a transfer that blocked for longer than
    /// [`Acquirer::stall_threshold_ns`]); this cause wins over the others.
    pending_stall: bool,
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
    pub fn new(driver: L3gd20<IFACE>, clock: C, settings: AcquirerSettings) -> Self {
        // Nominal until probed: the L3GD20 table, the part this daemon is for.
        let nominal = Chip::L3gd20.odr_hz(settings.chip.odr);
        let repeated = settings.repeated_samples.map(RepeatedOutput::new);
        Acquirer {
            driver,
            clock,
            settings,
            counters: Arc::new(Counters::default()),
            chip: None,
            rate: RateEstimator::new(nominal),
            repeated,
            temp: 0,
            last_temp_ns: None,
            last_t_ns: None,
            pending_flags: Flags::empty(),
            pending_overrun: false,
            pending_stall: false,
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
        let wtm = if self.settings.chip.fifo_mode == FifoMode::Bypass {
            1
        } else {
            self.settings.chip.fifo_watermark.max(1)
        };
        (self.rate.period_ns() * wtm as f64) as u64
    }

    /// How long the chip's FIFO takes to fill (32 samples): a retry within
    /// it finds every sample the chip made since the bus failed.
    pub fn fifo_fill_ns(&self) -> u64 {
        (self.rate.nominal_period_ns() * FIFO_DEPTH as f64) as u64
    }

    /// The delay before retry number `failures` (1 for the first): doubling
    /// from `backoff_initial_ns`, capped by `backoff_max_ns` and, for bus
    /// errors, by half the FIFO's fill time (21 ms at 760 Hz, 168 ms at 95
    /// Hz) so that a bus which recovers is read again before its FIFO
    /// overruns. A wrong WHO_AM_I is not a transient: it backs off to
    /// `backoff_max_ns`.
    pub fn retry_delay_ns(&self, failures: u32, wrong_id: bool) -> u64 {
        let shift = failures.saturating_sub(1).min(30);
        let cap = if wrong_id {
            self.settings.backoff_max_ns
        } else {
            self.settings.backoff_max_ns.min(self.fifo_fill_ns() / 2)
        };
        self.settings
            .backoff_initial_ns
            .saturating_mul(1u64 << shift)
            .min(cap)
    }

    /// A step whose transfers took longer than this stalled (the device or
    /// the host blocked): half the FIFO's fill time, 21 ms at 760 Hz, 168 ms
    /// at 95 Hz. The samples of the hole after it are counted as
    /// [`Counters::lost_stall`].
    pub fn stall_threshold_ns(&self) -> u64 {
        self.fifo_fill_ns() / 2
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
        self.driver.configure(&self.settings.chip)?;
        let nominal = chip.odr_hz(self.settings.chip.odr);
        if (nominal - self.nominal_odr_hz()).abs() > 1e-9 {
            self.rate = RateEstimator::new(nominal);
        } else {
            self.rate.reset();
        }
        self.chip = Some(chip);
        self.last_temp_ns = None;
        if let Some(s) = self.repeated.as_mut() {
            s.reset();
        }
        Ok(chip)
    }

    /// One cycle: drain the FIFO, maybe read OUT_TEMP, stamp, push to `sink`,
    /// then [`SampleSink::batch_end`] (once, also for an empty FIFO).
    pub fn step(&mut self, sink: &mut impl SampleSink) -> Result<StepReport, Error<IFACE::Error>> {
        let started = self.clock.now_ns();
        if self.chip.is_none() {
            self.init()?;
        }
        let (count, overrun) = if self.settings.chip.fifo_mode == FifoMode::Bypass {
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
        let stall = self.stall_threshold_ns();
        if t.saturating_sub(started) > stall {
            // The hole before this batch (the chip overran meanwhile).
            self.pending_stall = true;
        }
        // Only with data: before the first sample, OUT_TEMP holds no reading.
        if count > 0
            && self
                .last_temp_ns
                .is_none_or(|l| t.saturating_sub(l) >= self.settings.temp_period_ns)
        {
            self.temp = self.driver.read_temperature()?;
            self.last_temp_ns = Some(t);
        }
        // A stall after the stamp makes the hole before the next batch.
        let stalled_after = self.clock.now_ns().saturating_sub(t) > stall;

        if overrun {
            self.counters.overruns.fetch_add(1, Ordering::Relaxed);
            self.pending_flags |= Flags::GAP;
            self.pending_overrun = true;
            // The chip dropped an unknown number of samples: the count no
            // longer tracks its clock.
            self.rate.reset();
        }
        if count == 0 {
            sink.batch_end();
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
            if i == 0 && self.pending_flags.contains(Flags::GAP) {
                self.count_lost(ts, period);
            }
            self.last_t_ns = Some(ts);
            let raw = self.buf[i];
            let mut f = if i == 0 {
                std::mem::take(&mut self.pending_flags)
            } else {
                Flags::empty()
            };
            if let Some(sd) = self.repeated.as_mut()
                && sd.observe(raw)
            {
                f |= Flags::SENSOR_FAULT;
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
        // The whole batch at once: one wake-up of the consumer.
        sink.batch_end();
        // A stall that made no hole here is forgotten.
        self.pending_stall = stalled_after;
        let c = &self.counters;
        if let Some(last) = self.last_t_ns {
            c.last_stamp_ns.store(last, Ordering::Relaxed);
        }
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

    /// Counts the samples missing between the last stamp and `first` (the
    /// first sample after a hole), by the hole's cause.
    fn count_lost(&mut self, first: u64, period: f64) {
        let overrun = std::mem::take(&mut self.pending_overrun);
        let stall = std::mem::take(&mut self.pending_stall);
        let Some(last) = self.last_t_ns else { return };
        if period <= 0.0 {
            return;
        }
        let missing = ((first.saturating_sub(last)) as f64 / period).round() - 1.0;
        if missing >= 1.0 {
            let c = if stall {
                &self.counters.lost_stall
            } else if overrun {
                &self.counters.lost_overrun
            } else {
                &self.counters.lost_bus
            };
            c.fetch_add(missing as u64, Ordering::Relaxed);
        }
    }

    /// One transfer (a step or a (re)probe) with its start published in
    /// [`Counters::transfer_since_ns`] for the control plane's stall check.
    fn timed<T>(&mut self, f: impl FnOnce(&mut Self) -> T) -> T {
        let c = self.counters.clone();
        c.transfer_since_ns.store(
            crate::clock::MonotonicClock::now().max(1),
            Ordering::Relaxed,
        );
        let r = f(self);
        c.transfer_since_ns.store(0, Ordering::Relaxed);
        r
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
        sink: &mut impl SampleSink,
        wakeup: &mut impl Wakeup,
    ) -> Result<(), Error<IFACE::Error>> {
        self.settings
            .chip
            .validate()
            .map_err(Error::InvalidSetting)?;
        let mut failures: u32 = 0;
        let mut failing_since: Option<u64> = None;
        let mut due = self.clock.now_ns();
        let mut last_data_ns = due;
        while !stop.load(Ordering::Relaxed) {
            let initialising = self.chip.is_none();
            let result = if initialising {
                let started = self.clock.now_ns();
                let r = self.timed(|a| a.init().map(|_| StepReport::default()));
                if self.clock.now_ns().saturating_sub(started) > self.stall_threshold_ns() {
                    self.pending_stall = true;
                }
                r
            } else {
                let period = self.watermark_period_ns();
                wakeup.wait(&self.clock, due, period, stop);
                if stop.load(Ordering::Relaxed) {
                    break;
                }
                sink.batch_start();
                let r = self.timed(|a| a.step(sink));
                if r.is_err() {
                    // No batch comes: a consumer woken early must not wait
                    // for it.
                    sink.batch_end();
                }
                r
            };
            // A transfer the control plane reported stalled has returned.
            let stalled = self.counters.stall_reported.swap(false, Ordering::Relaxed);
            if stalled {
                self.pending_flags |= Flags::GAP;
            }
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
                    self.pending_flags |= Flags::GAP;
                    self.rate.reset();
                    last_data_ns = now;
                    due = now;
                }
                Ok(r) => {
                    if r.count > 0 || initialising || failures > 0 {
                        // A fresh (re)configuration starts the silence clock too.
                        last_data_ns = now;
                    }
                    if failures > 0 || stalled {
                        self.counters.sensor_fault.store(false, Ordering::Relaxed);
                    }
                    failures = 0;
                    failing_since = None;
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
                    let since = *failing_since.get_or_insert(now);
                    self.counters.record_error(&e);
                    self.pending_flags |= Flags::GAP;
                    self.rate.reset();
                    let wrong_id = matches!(e, Error::WrongDeviceId(_));
                    // Re-probing reconfigures the chip, which empties its
                    // FIFO: only once the failures have lasted a FIFO's fill
                    // time (it has overrun by then, nothing more is lost).
                    let long = now.saturating_sub(since) >= self.fifo_fill_ns();
                    if (failures >= self.settings.reprobe_after && long) || wrong_id {
                        self.counters.sensor_fault.store(true, Ordering::Relaxed);
                        if self.chip.take().is_some() {
                            self.counters.reprobes.fetch_add(1, Ordering::Relaxed);
                        }
                    }
                    let delay = self.retry_delay_ns(failures, wrong_id);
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
    use crate::acquire::{PollWakeup, ring};
    use crate::clock::VirtualClock;
    use l3gd20::{FullScale, OdrCode};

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
        let cfg = AcquirerSettings {
            chip: Settings {
                odr: OdrCode::DR0,
                full_scale: FullScale::Dps250,
                ..Settings::default()
            },
            ..AcquirerSettings::default()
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
        assert!(out.iter().all(|s| s.temp_raw == -16 && s.flags.is_empty()));
    }

    #[test]
    fn overrun_flags_the_first_sample_of_the_batch_and_is_counted() {
        let mut s = scripted(0);
        s.src_extra = 0x40 | 0x1F;
        let mut a = acq(s);
        let mut out = Vec::new();
        let r = a.step(&mut out).unwrap();
        assert_eq!((r.count, r.overrun), (32, true));
        assert!(out[0].flags.contains(Flags::GAP));
        assert!(out[1..].iter().all(|s| s.flags.is_empty()));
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

    /// Runs `a` with its bus failing for the next `fail` transfers until
    /// 48 samples came; returns the counters.
    fn run_through_failures(fail: u32) -> crate::acquire::CountersSnapshot {
        let mut s = scripted(16);
        s.fail = 0;
        let mut a = acq(s);
        a.init().unwrap();
        a.driver_mut().interface_mut().fail = fail;
        let stop = AtomicBool::new(false);
        struct StopAfter<'a>(u32, &'a AtomicBool);
        impl SampleSink for StopAfter<'_> {
            fn push(&mut self, s: Stamped) -> bool {
                if self.0 == 0 {
                    assert!(s.flags.contains(Flags::GAP), "first sample after errors");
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
        a.counters().snapshot()
    }

    #[test]
    fn quick_bus_errors_are_retried_without_a_reprobe_and_flag_the_gap() {
        // Three failures in 3 ms: the FIFO (337 ms at 95 Hz) has lost
        // nothing, so the chip is not reconfigured (which would empty it).
        let c = run_through_failures(3);
        assert_eq!(c.bus_errors, 3);
        assert_eq!(c.reprobes, 0);
        assert!(!c.sensor_fault);
        assert_eq!(c.last_error.as_deref(), Some("gyro bus error: \"nak\""));
        assert_eq!(c.samples, 48);
    }

    #[test]
    fn bus_errors_lasting_a_fifo_fill_time_reprobe() {
        // 1+2+4+...+128 ms, then 168 ms (half the FIFO's 337 ms): the
        // ninth failure comes after more than a fill time.
        let c = run_through_failures(12);
        assert_eq!(c.bus_errors, 12);
        assert!(c.reprobes >= 1, "{c:?}");
        assert!(!c.sensor_fault);
        assert_eq!(c.samples, 48);
    }

    #[test]
    fn retry_delays_stay_within_half_the_fifo_fill_time_for_bus_errors() {
        let mut a = acq(scripted(0));
        a.init().unwrap();
        // 95 Hz: 32 samples are 336.8 ms.
        assert_eq!(a.fifo_fill_ns(), 336_842_105);
        let delays: Vec<u64> = (1..=12)
            .map(|n| a.retry_delay_ns(n, false) / 1_000_000)
            .collect();
        assert_eq!(delays, [1, 2, 4, 8, 16, 32, 64, 128, 168, 168, 168, 168]);
        // A wrong chip is no transient: it backs off to the 1 s maximum.
        assert_eq!(a.retry_delay_ns(12, true), 1_000_000_000);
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
        let mut a = Acquirer::new(L3gd20::new(s), clock, AcquirerSettings::default());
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
        let cfg = AcquirerSettings {
            chip: Settings {
                fifo_watermark: 40,
                ..Settings::default()
            },
            ..AcquirerSettings::default()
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
                AcquirerSettings::default(),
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
            assert!(first_after.flags.contains(Flags::GAP));
            // The 32 levels are the last third of a second: the stamps jump
            // across the samples the chip lost.
            assert!(
                first_after.t_ns - last_before > 500_000_000,
                "jump {} ns",
                first_after.t_ns - last_before
            );
            assert_eq!(out.last().unwrap().t_ns, clock.now_ns());
            // The hole is the stall's: 1 s at 95 Hz less the 32 kept, give
            // or take the one sample the stamps' rounding may cost.
            let c = acq.counters().snapshot();
            assert_eq!((c.lost_overrun, c.lost_bus), (0, 0));
            let expect = 95.0 * (1.0 + period as f64 / 1e9) - 32.0;
            assert!(
                (c.lost_stall as f64 - expect).abs() <= 2.0,
                "lost_stall {} against {expect:.1}",
                c.lost_stall
            );
        }

        #[test]
        fn an_overrun_without_a_stall_is_counted_as_overrun() {
            let (mut acq, _h, clock) = mock_acquirer();
            let period = acq.watermark_period_ns();
            let mut out = Vec::new();
            for _ in 0..20 {
                clock.advance_ns(period);
                acq.step(&mut out).unwrap();
            }
            // The reader is late (not the bus): 1 s between two steps.
            clock.advance_ns(1_000_000_000);
            let r = acq.step(&mut out).unwrap();
            assert!(r.overrun);
            let c = acq.counters().snapshot();
            assert_eq!((c.lost_stall, c.lost_bus), (0, 0));
            assert!(c.lost_overrun > 50, "{c:?}");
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
            let gaps = sink.iter().filter(|s| s.flags.contains(Flags::GAP)).count();
            assert!(gaps >= 1);
        }
    }
}
