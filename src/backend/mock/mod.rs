//! A register-level L3GD20 emulator implementing embedded-hal 1.0 `SpiDevice`
//! and `I2c`, so the real driver runs against it unchanged.
//!
//! The register map is written from the datasheet in [`regs`] (not shared
//! with the driver). Samples are made lazily: at the start of every
//! transfer the device reads its clock and produces every sample that has
//! fallen due since the last transfer, asking its [`SignalSource`] for the
//! rate at each sample's own time. With a [`crate::clock::VirtualClock`] a
//! test decides exactly how many samples exist; with
//! [`crate::clock::MonotonicClock`] the daemon gets a chip that fills its
//! FIFO in real time.
//!
//! Timing: entering normal mode (or changing DR) at time `t0` starts a run;
//! sample k = 1, 2, ... is taken at `t0 + k / odr_real` where `odr_real =
//! odr * (1 + odr_error_ppm e-6)`, so `n` seconds of normal mode hold exactly
//! `floor(n * odr_real)` samples (integer arithmetic, see
//! [`chip::Schedule::due`]). The source sees `t_s` in seconds since the mock
//! was created (never reset, so it stays increasing across power cycles).
//!
//! What is modelled and what is not:
//! - Power-down (PD = 0) and sleep (PD = 1, no axis) produce no samples;
//!   turn-on time is not modelled (the first sample comes one period after
//!   PD is set).
//! - A disabled axis outputs 0 and raises no DA bit (the datasheet leaves it
//!   open).
//! - FS from CTRL_REG4, BLE byte order, BDU (a pair is not updated between
//!   the reads of its two halves; bypass path only, the FIFO path never
//!   tears). Bandwidth, high-pass filter, self-test, interrupts and the
//!   INT1 generator are stored, not emulated (INT1_SRC reads 0).
//! - FIFO: 32 levels; bypass, FIFO, stream; stream-to-FIFO behaves as
//!   stream and bypass-to-stream as bypass (their trigger never fires).
//!   FIFO_EN = 0 or bypass empties the FIFO. See [`fifo::Fifo::src_reg`]
//!   for FSS/WTM/OVRN/EMPTY.
//! - Reading OUT_Z_H pops a level while the FIFO collects; with FIFO_EN
//!   set, auto-increment rolls from 0x2D to 0x28; otherwise it wraps from
//!   0x3F to 0x00. Without auto-increment a multi-byte read repeats the
//!   same address.
//! - STATUS_REG follows the newest sample: DA bits rise with each sample,
//!   OR bits when a sample arrives before the previous was read; reading
//!   the upper address of an axis pair clears that axis.

pub mod chip;
pub mod fifo;
mod handle;
pub mod regs;
mod robot;

use std::sync::{Arc, Mutex};

use embedded_hal::{i2c, spi};

pub use chip::ChipModel;
pub use handle::{Faults, MockCounters, MockHandle};
pub use robot::{Segment, SimpleRobot, YawProfile};

use crate::clock::Clock;
use crate::signal::{SignalSource, rate_to_counts, temp_to_raw};
use chip::RegisterFile;
use handle::{Refusal, Shared};

/// How the mock is built.
#[derive(Clone, Debug, PartialEq)]
pub struct MockConfig {
    pub chip: ChipModel,
    /// WHO_AM_I override (e.g. a wrong part); `None`: the chip's own value.
    pub who_am_i: Option<u8>,
    /// 7-bit I2C address the device answers: 0x6B (SA0 high) or 0x6A.
    pub i2c_address: u8,
    /// Oscillator error: the real ODR is nominal * (1 + ppm e-6).
    pub odr_error_ppm: i32,
    /// Seed of the bus-error draws.
    pub seed: u64,
    pub faults: Faults,
}

impl Default for MockConfig {
    fn default() -> Self {
        MockConfig {
            chip: ChipModel::L3gd20,
            who_am_i: None,
            i2c_address: regs::i2c::ADDR_SA0_HIGH,
            odr_error_ppm: 0,
            seed: 0,
            faults: Faults::default(),
        }
    }
}

/// The error every mock transfer can fail with.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum MockError {
    #[error("mock l3gd20: injected bus error")]
    Injected,
    #[error("mock l3gd20: device disconnected")]
    Disconnected,
    #[error("mock l3gd20: no device at i2c address {0:#04x}")]
    NoDeviceAtAddress(u8),
}

impl spi::Error for MockError {
    fn kind(&self) -> spi::ErrorKind {
        spi::ErrorKind::Other
    }
}

impl i2c::Error for MockError {
    fn kind(&self) -> i2c::ErrorKind {
        match self {
            MockError::Injected => i2c::ErrorKind::Bus,
            // An absent device does not acknowledge its address.
            MockError::Disconnected | MockError::NoDeviceAtAddress(_) => {
                i2c::ErrorKind::NoAcknowledge(i2c::NoAcknowledgeSource::Address)
            }
        }
    }
}

/// The emulated chip. Owns its clock and signal source; shares its fault
/// state with every [`MockHandle`].
pub struct MockL3gd20<C: Clock, S: SignalSource> {
    clock: C,
    source: S,
    config: MockConfig,
    regs: RegisterFile,
    shared: Arc<Mutex<Shared>>,
    created_ns: u64,
    now_ns: u64,
    /// SPI: the command byte of the transaction in progress.
    spi_cmd: Option<Pointer>,
    /// I2C: the register pointer, kept between transactions as the chip does.
    i2c_ptr: Pointer,
}

/// Faults that shape the samples the chip makes.
#[derive(Clone, Copy, Debug, Default)]
struct Output {
    stuck: Option<[i16; 3]>,
    saturated: bool,
}

#[derive(Clone, Copy, Debug, Default)]
struct Pointer {
    read: bool,
    addr: u8,
    auto_inc: bool,
}

impl<C: Clock, S: SignalSource> MockL3gd20<C, S> {
    /// A chip just powered up at the clock's current time (reset values,
    /// powered down).
    pub fn new(config: MockConfig, clock: C, source: S) -> Self {
        let who_am_i = config.who_am_i.unwrap_or(config.chip.who_am_i());
        let shared = Shared::new(&config.faults, who_am_i, config.seed);
        let now = clock.now_ns();
        MockL3gd20 {
            regs: RegisterFile::new(config.chip, who_am_i, config.odr_error_ppm),
            clock,
            source,
            shared: Arc::new(Mutex::new(shared)),
            created_ns: now,
            now_ns: now,
            spi_cmd: None,
            i2c_ptr: Pointer::default(),
            config,
        }
    }

    /// A remote control for faults and counters.
    pub fn handle(&self) -> MockHandle {
        MockHandle(self.shared.clone())
    }

    pub fn config(&self) -> &MockConfig {
        &self.config
    }

    /// Unread FIFO levels (after producing the samples due by now), for
    /// diagnostics; a test of the chip should read FIFO_SRC_REG instead.
    pub fn fifo_level(&mut self) -> usize {
        self.now_ns = self.clock.now_ns();
        let output = {
            let h = self.handle();
            let sh = h.lock();
            Output {
                stuck: sh.stuck_output,
                saturated: sh.saturated,
            }
        };
        self.catch_up(output);
        self.sync_counters();
        self.regs.fifo_level()
    }

    /// Gives back the clock and the source.
    pub fn destroy(self) -> (C, S) {
        (self.clock, self.source)
    }

    /// Start of every transfer: fault verdict, power cycle, sample catch-up.
    fn begin(&mut self) -> Result<(), MockError> {
        let handle = self.handle();
        let stall = std::mem::take(&mut handle.lock().stall_ns);
        if stall > 0 {
            self.clock
                .sleep_until_ns(self.clock.now_ns().saturating_add(stall));
        }
        self.now_ns = self.clock.now_ns();
        let mut sh = handle.lock();
        let verdict = sh.admit();
        if std::mem::take(&mut sh.power_cycle_pending) {
            let who = self.regs.who_am_i;
            self.regs = RegisterFile::new(self.config.chip, who, self.config.odr_error_ppm);
            self.i2c_ptr = Pointer::default();
        }
        self.regs.who_am_i = sh.who_am_i;
        let output = Output {
            stuck: sh.stuck_output,
            saturated: sh.saturated,
        };
        drop(sh);
        match verdict {
            Err(Refusal::Injected) => return Err(MockError::Injected),
            Err(Refusal::Disconnected) => return Err(MockError::Disconnected),
            Ok(()) => {}
        }
        self.catch_up(output);
        self.sync_counters();
        Ok(())
    }

    fn sync_counters(&mut self) {
        let handle = self.handle();
        let mut sh = handle.lock();
        sh.counters.samples += std::mem::take(&mut self.regs.produced);
        sh.counters.fifo_lost += std::mem::take(&mut self.regs.lost);
    }

    fn catch_up(&mut self, output: Output) {
        let Some(sched) = self.regs.schedule() else {
            return;
        };
        let due = sched.due(self.now_ns);
        for k in sched.produced + 1..=due {
            let t_s = sched.sample_time_s(k, self.created_ns);
            let s = self.source.sample(t_s);
            let sens = self.regs.sensitivity_dps();
            let mut counts = output
                .stuck
                .unwrap_or(s.rate_dps.map(|r| rate_to_counts(r, sens)));
            if output.saturated {
                counts[2] = i16::MAX;
            }
            self.regs.push_sample(counts, temp_to_raw(s.temp_c));
            self.regs.advance_schedule();
        }
    }

    /// One SPI byte: the first of a transaction is the command (MISO idles
    /// high); then reads return registers and writes store them. `mosi` is
    /// `None` for a `Read` operation (the host sends dummy bytes): in a
    /// write transaction those bytes are ignored.
    fn spi_byte(&mut self, mosi: Option<u8>) -> u8 {
        let Some(mut p) = self.spi_cmd else {
            let cmd = mosi.unwrap_or(0);
            self.spi_cmd = Some(Pointer {
                read: cmd & regs::spi::READ != 0,
                auto_inc: cmd & regs::spi::MS != 0,
                addr: cmd & regs::ADDR_MASK,
            });
            return 0xFF;
        };
        let miso = if p.read {
            self.regs.read(p.addr)
        } else {
            match mosi {
                Some(v) => self.regs.write(p.addr, v, self.now_ns),
                None => return 0xFF,
            }
            0xFF
        };
        if p.auto_inc {
            p.addr = self.regs.next_addr(p.addr);
        }
        self.spi_cmd = Some(p);
        miso
    }

    fn i2c_read(&mut self) -> u8 {
        let v = self.regs.read(self.i2c_ptr.addr);
        if self.i2c_ptr.auto_inc {
            self.i2c_ptr.addr = self.regs.next_addr(self.i2c_ptr.addr);
        }
        v
    }

    fn i2c_write(&mut self, v: u8) {
        self.regs.write(self.i2c_ptr.addr, v, self.now_ns);
        if self.i2c_ptr.auto_inc {
            self.i2c_ptr.addr = self.regs.next_addr(self.i2c_ptr.addr);
        }
    }
}

impl<C: Clock, S: SignalSource> spi::ErrorType for MockL3gd20<C, S> {
    type Error = MockError;
}

impl<C: Clock, S: SignalSource> spi::SpiDevice for MockL3gd20<C, S> {
    fn transaction(&mut self, operations: &mut [spi::Operation<'_, u8>]) -> Result<(), MockError> {
        self.begin()?;
        self.spi_cmd = None;
        for op in operations.iter_mut() {
            match op {
                spi::Operation::Read(buf) => {
                    for b in buf.iter_mut() {
                        *b = self.spi_byte(None);
                    }
                }
                spi::Operation::Write(bytes) => {
                    for &b in bytes.iter() {
                        self.spi_byte(Some(b));
                    }
                }
                spi::Operation::Transfer(read, write) => {
                    // embedded-hal: the transfer is max(len) long; past the
                    // end of `write` the host sends dummy (0x00) bytes.
                    for i in 0..read.len().max(write.len()) {
                        let miso = self.spi_byte(Some(write.get(i).copied().unwrap_or(0)));
                        if let Some(r) = read.get_mut(i) {
                            *r = miso;
                        }
                    }
                }
                spi::Operation::TransferInPlace(buf) => {
                    for b in buf.iter_mut() {
                        *b = self.spi_byte(Some(*b));
                    }
                }
                spi::Operation::DelayNs(_) => {}
            }
        }
        self.spi_cmd = None;
        Ok(())
    }
}

impl<C: Clock, S: SignalSource> i2c::ErrorType for MockL3gd20<C, S> {
    type Error = MockError;
}

impl<C: Clock, S: SignalSource> i2c::I2c for MockL3gd20<C, S> {
    /// The first byte of the first write is the sub-address (bit 7
    /// auto-increment); further written bytes are data. Reads start at the
    /// pointer, which persists between transactions.
    fn transaction(
        &mut self,
        address: u8,
        operations: &mut [i2c::Operation<'_>],
    ) -> Result<(), MockError> {
        if address != self.config.i2c_address {
            let handle = self.handle();
            let mut sh = handle.lock();
            sh.counters.transfers += 1;
            sh.counters.failed += 1;
            sh.counters.address_nacks += 1;
            return Err(MockError::NoDeviceAtAddress(address));
        }
        self.begin()?;
        let mut have_sub = false;
        for op in operations.iter_mut() {
            match op {
                i2c::Operation::Write(bytes) => {
                    for &b in bytes.iter() {
                        if have_sub {
                            self.i2c_write(b);
                        } else {
                            have_sub = true;
                            self.i2c_ptr = Pointer {
                                read: false,
                                auto_inc: b & regs::i2c::AUTO_INC != 0,
                                addr: b & regs::ADDR_MASK,
                            };
                        }
                    }
                }
                i2c::Operation::Read(buf) => {
                    for b in buf.iter_mut() {
                        *b = self.i2c_read();
                    }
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
    use l3gd20::{FIFO_DEPTH, L3gd20, Settings};

    fn driven() -> (
        L3gd20<l3gd20::SpiInterface<MockL3gd20<VirtualClock, SimpleRobot>>>,
        MockHandle,
        VirtualClock,
    ) {
        let clock = VirtualClock::new(0);
        let robot = SimpleRobot::new(YawProfile::still()).with_noise(0.3, 9);
        let dev = MockL3gd20::new(MockConfig::default(), clock.clone(), robot);
        let h = dev.handle();
        let mut drv = L3gd20::new_with_spi(dev);
        drv.probe().unwrap();
        drv.configure(&Settings::default()).unwrap();
        (drv, h, clock)
    }

    #[test]
    fn saturation_puts_z_at_full_scale_and_leaves_x_and_y_live() {
        let (mut drv, h, clock) = driven();
        let mut buf = [[0i16; 3]; FIFO_DEPTH];
        h.set_saturated(true);
        clock.advance_ns(200_000_000);
        let b = drv.read_fifo(&mut buf).unwrap();
        assert!(b.count >= 16);
        assert!(buf[..b.count].iter().all(|s| s[2] == i16::MAX));
        assert!(
            buf[..b.count].windows(2).any(|w| w[0][0] != w[1][0]),
            "x is frozen too"
        );
        h.set_saturated(false);
        clock.advance_ns(200_000_000);
        let b = drv.read_fifo(&mut buf).unwrap();
        assert!(buf[..b.count].iter().all(|s| s[2] != i16::MAX));
    }

    #[test]
    fn a_stall_blocks_one_transfer_on_the_device_clock() {
        let (mut drv, h, clock) = driven();
        let mut buf = [[0i16; 3]; FIFO_DEPTH];
        h.stall_next(2_000_000_000);
        let t0 = clock.now_ns();
        let b = drv.read_fifo(&mut buf).unwrap();
        assert_eq!(clock.now_ns() - t0, 2_000_000_000);
        assert!(b.overrun && b.count == FIFO_DEPTH, "{b:?}");
        let t1 = clock.now_ns();
        drv.read_fifo(&mut buf).unwrap();
        assert_eq!(clock.now_ns(), t1, "only the next transfer stalls");
    }
}
