//! Fault injection and counters, shared between the device (owned by the
//! acquisition thread) and any number of [`MockHandle`] clones.

use std::sync::{Arc, Mutex, MutexGuard};

use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

/// Faults present from construction. All can be changed later through
/// [`MockHandle`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Faults {
    /// Probability that any one transfer fails (seeded by `MockConfig::seed`).
    pub bus_error_rate: f64,
    /// The first N transfers fail (a burst at start-up).
    pub fail_first: u64,
    /// After this many transfers the device disconnects: every transfer fails.
    pub disconnect_after: Option<u64>,
    /// A disconnect lasts this many failed transfers, then the device comes
    /// back power-cycled (reset values). `None`: until [`MockHandle::reconnect`].
    pub disconnect_for: Option<u64>,
    /// Output frozen at these counts: every new sample (and so every FIFO
    /// level) carries them, while the FIFO keeps filling at the ODR.
    pub stuck_output: Option<[i16; 3]>,
    /// The Z axis reads full scale (+32767 counts) while X and Y stay live.
    pub saturated: bool,
}

/// Transfer and sample counters. A transfer is one `SpiDevice::transaction`
/// or one `I2c` call (`read`, `write`, `write_read`, `transaction`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct MockCounters {
    pub transfers: u64,
    /// Transfers that returned an error, for any reason.
    pub failed: u64,
    /// Failed by the error rate or a burst.
    pub injected_errors: u64,
    /// Failed because the device was disconnected.
    pub disconnected: u64,
    /// I2C transfers to an address the device does not answer.
    pub address_nacks: u64,
    /// Reconnections (each one a power cycle to reset values).
    pub power_cycles: u64,
    /// Samples the chip produced (in normal mode), over all power cycles.
    pub samples: u64,
    /// FIFO levels lost because the FIFO was full (overwritten in stream
    /// mode, not collected in FIFO mode): the truth behind OVRN.
    pub fifo_lost: u64,
}

/// Why a transfer fails.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Refusal {
    Injected,
    Disconnected,
}

#[derive(Debug)]
pub(crate) struct Shared {
    pub bus_error_rate: f64,
    rng: Pcg64,
    pub fail_next: u64,
    pub disconnect_countdown: Option<u64>,
    pub disconnect_for: Option<u64>,
    /// `Some(remaining)` while disconnected; `remaining == None` means until
    /// `reconnect()`.
    disconnected: Option<Option<u64>>,
    pub power_cycle_pending: bool,
    pub who_am_i: u8,
    pub stuck_output: Option<[i16; 3]>,
    pub saturated: bool,
    /// The next transfer blocks this long on the device's clock first.
    pub stall_ns: u64,
    pub counters: MockCounters,
}

impl Shared {
    pub fn new(faults: &Faults, who_am_i: u8, seed: u64) -> Self {
        Shared {
            bus_error_rate: faults.bus_error_rate,
            rng: Pcg64::seed_from_u64(seed),
            fail_next: faults.fail_first,
            disconnect_countdown: faults.disconnect_after,
            disconnect_for: faults.disconnect_for,
            disconnected: None,
            power_cycle_pending: false,
            who_am_i,
            stuck_output: faults.stuck_output,
            saturated: faults.saturated,
            stall_ns: 0,
            counters: MockCounters::default(),
        }
    }

    /// Decides the fate of one transfer and counts it.
    pub fn admit(&mut self) -> Result<(), Refusal> {
        self.counters.transfers += 1;
        if let Some(n) = self.disconnect_countdown {
            if n == 0 {
                self.disconnect_countdown = None;
                self.disconnected = Some(self.disconnect_for);
            } else {
                self.disconnect_countdown = Some(n - 1);
            }
        }
        match self.disconnected {
            Some(Some(0)) => self.reconnect(),
            Some(Some(m)) => {
                self.disconnected = Some(Some(m - 1));
                return self.refuse(Refusal::Disconnected);
            }
            Some(None) => return self.refuse(Refusal::Disconnected),
            None => {}
        }
        if self.fail_next > 0 {
            self.fail_next -= 1;
            return self.refuse(Refusal::Injected);
        }
        if self.bus_error_rate > 0.0 && self.rng.random_bool(self.bus_error_rate.clamp(0.0, 1.0)) {
            return self.refuse(Refusal::Injected);
        }
        Ok(())
    }

    fn refuse(&mut self, r: Refusal) -> Result<(), Refusal> {
        self.counters.failed += 1;
        match r {
            Refusal::Injected => self.counters.injected_errors += 1,
            Refusal::Disconnected => self.counters.disconnected += 1,
        }
        Err(r)
    }

    fn reconnect(&mut self) {
        if self.disconnected.take().is_some() {
            self.power_cycle_pending = true;
            self.counters.power_cycles += 1;
        }
    }
}

/// A cloneable remote control for a [`super::MockL3gd20`], usable from any
/// thread while the device itself is owned by another.
#[derive(Clone, Debug)]
pub struct MockHandle(pub(crate) Arc<Mutex<Shared>>);

impl MockHandle {
    pub(crate) fn lock(&self) -> MutexGuard<'_, Shared> {
        // A panic elsewhere while holding the lock leaves plain data behind;
        // keep injecting rather than poison every later test step.
        self.0.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The next `n` transfers fail (a burst).
    pub fn fail_next(&self, n: u64) {
        self.lock().fail_next = n;
    }

    /// After `n` more transfers succeed, the device disconnects; it stays
    /// away for `for_transfers` failed transfers (then comes back at reset
    /// values) or, with `None`, until [`MockHandle::reconnect`].
    pub fn disconnect_after(&self, n: u64, for_transfers: Option<u64>) {
        let mut s = self.lock();
        s.disconnect_countdown = Some(n);
        s.disconnect_for = for_transfers;
    }

    /// Disconnects now, until [`MockHandle::reconnect`].
    pub fn disconnect(&self) {
        self.disconnect_after(0, None);
    }

    /// Ends a disconnect: the next transfer finds the chip power-cycled
    /// (reset values, powered down, FIFO empty). No effect when connected.
    pub fn reconnect(&self) {
        self.lock().reconnect();
    }

    pub fn is_connected(&self) -> bool {
        self.lock().disconnected.is_none()
    }

    /// The value WHO_AM_I reads from now on.
    pub fn set_who_am_i(&self, v: u8) {
        self.lock().who_am_i = v;
    }

    /// Freezes the output at `counts` (or releases it with `None`).
    pub fn set_stuck_output(&self, counts: Option<[i16; 3]>) {
        self.lock().stuck_output = counts;
    }

    /// Puts the Z axis at full scale (+32767) or releases it.
    pub fn set_saturated(&self, on: bool) {
        self.lock().saturated = on;
    }

    /// The next transfer blocks for `ns` on the device's clock before it
    /// starts, as a host thread descheduled mid-read would: the chip keeps
    /// sampling meanwhile, so a stall longer than 32 samples overruns the
    /// FIFO.
    pub fn stall_next(&self, ns: u64) {
        self.lock().stall_ns = ns;
    }

    pub fn counters(&self) -> MockCounters {
        self.lock().counters
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn outcomes(s: &mut Shared, n: usize) -> Vec<bool> {
        (0..n).map(|_| s.admit().is_ok()).collect()
    }

    #[test]
    fn disconnect_after_n_fails_for_m_then_power_cycles() {
        let f = Faults {
            disconnect_after: Some(2),
            disconnect_for: Some(3),
            ..Faults::default()
        };
        let mut s = Shared::new(&f, 0xD4, 1);
        assert_eq!(
            outcomes(&mut s, 7),
            [true, true, false, false, false, true, true]
        );
        assert!(s.power_cycle_pending);
        assert_eq!(s.counters.disconnected, 3);
        assert_eq!(s.counters.power_cycles, 1);
    }

    #[test]
    fn burst_fails_exactly_the_next_n() {
        let mut s = Shared::new(&Faults::default(), 0xD4, 1);
        s.fail_next = 2;
        assert_eq!(outcomes(&mut s, 3), [false, false, true]);
        assert_eq!(s.counters.injected_errors, 2);
    }

    #[test]
    fn error_rate_is_seeded_and_roughly_right() {
        let f = Faults {
            bus_error_rate: 0.25,
            ..Faults::default()
        };
        let a = outcomes(&mut Shared::new(&f, 0xD4, 7), 4000);
        let b = outcomes(&mut Shared::new(&f, 0xD4, 7), 4000);
        assert_eq!(a, b);
        let fails = a.iter().filter(|ok| !**ok).count();
        assert!((800..1200).contains(&fails), "{fails} failures of 4000");
    }
}
