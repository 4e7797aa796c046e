//! Clocks: CLOCK_MONOTONIC for the daemon, a virtual clock for tests. The mock
//! device produces samples on a clock and acquisition stamps them with one, so
//! with a [`VirtualClock`] a whole run is deterministic and as fast as the CPU.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

/// A monotonic clock in nanoseconds.
pub trait Clock: Send + Sync {
    /// Now, in nanoseconds since the clock's epoch.
    fn now_ns(&self) -> u64;
    /// Blocks (or, for a virtual clock, jumps) until `now_ns() >= t_ns`.
    fn sleep_until_ns(&self, t_ns: u64);
}

/// CLOCK_MONOTONIC, the clock the daemon stamps samples with.
#[derive(Clone, Copy, Debug, Default)]
pub struct MonotonicClock;

impl MonotonicClock {
    pub fn now() -> u64 {
        let mut ts = libc::timespec {
            tv_sec: 0,
            tv_nsec: 0,
        };
        // SAFETY: clock_gettime writes into the timespec we own; CLOCK_MONOTONIC
        // is always available on Linux.
        let rc = unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
        debug_assert_eq!(rc, 0);
        ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
    }
}

impl Clock for MonotonicClock {
    fn now_ns(&self) -> u64 {
        Self::now()
    }

    fn sleep_until_ns(&self, t_ns: u64) {
        let now = Self::now();
        if t_ns > now {
            std::thread::sleep(std::time::Duration::from_nanos(t_ns - now));
        }
    }
}

/// A clock that moves only when told to. Clones share the same time, so a test
/// can hand one clone to the mock device and keep another.
#[derive(Clone, Debug, Default)]
pub struct VirtualClock(Arc<AtomicU64>);

impl VirtualClock {
    pub fn new(start_ns: u64) -> Self {
        VirtualClock(Arc::new(AtomicU64::new(start_ns)))
    }

    /// Moves the clock forward by `dt_ns`.
    pub fn advance_ns(&self, dt_ns: u64) {
        self.0.fetch_add(dt_ns, Ordering::SeqCst);
    }

    /// Sets the time; never moves backwards.
    pub fn set_ns(&self, t_ns: u64) {
        self.0.fetch_max(t_ns, Ordering::SeqCst);
    }
}

impl Clock for VirtualClock {
    fn now_ns(&self) -> u64 {
        self.0.load(Ordering::SeqCst)
    }

    fn sleep_until_ns(&self, t_ns: u64) {
        self.set_ns(t_ns);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn virtual_clock_clones_share_time_and_never_go_back() {
        let a = VirtualClock::new(5);
        let b = a.clone();
        a.advance_ns(10);
        assert_eq!(b.now_ns(), 15);
        b.sleep_until_ns(100);
        assert_eq!(a.now_ns(), 100);
        a.set_ns(50);
        assert_eq!(a.now_ns(), 100);
    }

    #[test]
    fn monotonic_clock_does_not_go_back() {
        let c = MonotonicClock;
        let t0 = c.now_ns();
        let t1 = c.now_ns();
        assert!(t1 >= t0);
    }
}
