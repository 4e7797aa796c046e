//! What the acquire loop waits on between drains: the clock, or the INT2
//! line.

use std::sync::atomic::{AtomicBool, Ordering};

use crate::clock::Clock;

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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::clock::VirtualClock;

    #[test]
    fn polling_sleeps_until_the_drain_is_due() {
        let clock = VirtualClock::new(1_000);
        let stop = AtomicBool::new(false);
        let mut w = WakeupSource::Poll.open().unwrap();
        w.wait(&clock, 5_000_000, 1_000_000, &stop);
        assert_eq!(clock.now_ns(), 5_000_000);
    }
}
