//! The register file and its semantics, with no bus and no clock: time comes
//! in as `now_ns` and samples come in through [`RegisterFile::push_sample`],
//! so every rule here is unit-testable on its own.

use super::fifo::{Fifo, FifoMode, Push};
use super::regs::{self, ctrl1, ctrl4, ctrl5, fifo_ctrl, status};

/// Which part the mock pretends to be: it decides the reset WHO_AM_I and the
/// ODR table.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum ChipModel {
    #[default]
    L3gd20,
    L3gd20h,
    L3g4200d,
}

impl ChipModel {
    pub fn who_am_i(self) -> u8 {
        match self {
            ChipModel::L3gd20 => 0xD4,
            ChipModel::L3gd20h => 0xD7,
            ChipModel::L3g4200d => 0xD3,
        }
    }

    /// Nominal ODR in Hz for DR\[1:0\] = 00, 01, 10, 11. (The L3GD20H's
    /// LOW_ODR register is not emulated: its table is the LOW_ODR = 0 one.)
    /// The driver's `Chip::odr_hz` is the daemon's table; this one is the
    /// test witness's own copy, written from the datasheets, so a wrong rate
    /// cannot hide in both the driver and the device it is tested against.
    pub fn odr_table_hz(self) -> [u32; 4] {
        match self {
            ChipModel::L3gd20 => [95, 190, 380, 760],
            ChipModel::L3gd20h | ChipModel::L3g4200d => [100, 200, 400, 800],
        }
    }
}

/// Sensitivity in dps/digit for FS\[1:0\] (00 250, 01 500, 10 and 11 2000 dps).
/// The daemon's table is the driver's `FullScale::sensitivity_dps`; this is
/// the mock's independent copy from the datasheet (table 4), kept on purpose
/// as a test witness, like the register map in [`super::regs`].
pub fn sensitivity_dps(fs_bits: u8) -> f64 {
    match fs_bits & 0x03 {
        0b00 => 8.75e-3,
        0b01 => 17.5e-3,
        _ => 70e-3,
    }
}

/// When the samples of one run of normal mode fall due: sample k (1-based)
/// is taken at `epoch + k / odr_real`, with `odr_real = odr * (1 + ppm e-6)`.
/// Counting is exact integer arithmetic so a test can predict every count.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Schedule {
    pub epoch_ns: u64,
    pub odr_hz: u32,
    pub ppm: i32,
    /// Samples produced so far in this run.
    pub produced: u64,
}

impl Schedule {
    /// How many samples are due by `now_ns` since the epoch:
    /// floor(dt_ns * odr * (1e6 + ppm) / 1e15).
    pub fn due(&self, now_ns: u64) -> u64 {
        let dt = now_ns.saturating_sub(self.epoch_ns) as i128;
        let scaled = dt * self.odr_hz as i128 * (1_000_000 + self.ppm as i128);
        (scaled / 1_000_000_000_000_000).max(0) as u64
    }

    pub fn odr_real_hz(&self) -> f64 {
        self.odr_hz as f64 * (1.0 + self.ppm as f64 * 1e-6)
    }

    /// Time of sample `k` (1-based) in seconds since `origin_ns`.
    pub fn sample_time_s(&self, k: u64, origin_ns: u64) -> f64 {
        self.epoch_ns.saturating_sub(origin_ns) as f64 / 1e9 + k as f64 / self.odr_real_hz()
    }
}

#[derive(Clone, Debug)]
pub struct RegisterFile {
    model: ChipModel,
    ppm: i32,
    /// Storage for the writable registers, indexed by address.
    regs: [u8; 64],
    pub who_am_i: u8,
    /// The output registers' sample (bypass) or the last level popped (FIFO).
    out: [i16; 3],
    /// BDU: a sample waiting for the host to finish reading a pair.
    pending: Option<[i16; 3]>,
    /// BDU: per axis, which halves (bit 0 lower address, bit 1 upper) were read.
    half_read: [u8; 3],
    temp: u8,
    status: u8,
    fifo: Fifo,
    schedule: Option<Schedule>,
    /// Levels lost to a full FIFO (overwritten in stream, dropped in FIFO mode).
    pub lost: u64,
    pub produced: u64,
}

impl RegisterFile {
    /// The chip right after power-up: reset values, powered down.
    pub fn new(model: ChipModel, who_am_i: u8, ppm: i32) -> Self {
        let mut regs = [0u8; 64];
        for (a, r) in regs.iter_mut().enumerate() {
            *r = regs::reset_value(a as u8);
        }
        RegisterFile {
            model,
            ppm,
            regs,
            who_am_i,
            out: [0; 3],
            pending: None,
            half_read: [0; 3],
            temp: 0,
            status: 0,
            fifo: Fifo::default(),
            schedule: None,
            lost: 0,
            produced: 0,
        }
    }

    pub fn schedule(&self) -> Option<Schedule> {
        self.schedule
    }

    /// Marks sample `produced + 1` of the current run as taken.
    pub fn advance_schedule(&mut self) {
        if let Some(s) = &mut self.schedule {
            s.produced += 1;
        }
    }

    pub fn sensitivity_dps(&self) -> f64 {
        sensitivity_dps(self.regs[regs::CTRL_REG4 as usize] >> ctrl4::FS_SHIFT)
    }

    pub fn fifo_level(&self) -> usize {
        self.fifo.len()
    }

    fn ctrl1(&self) -> u8 {
        self.regs[regs::CTRL_REG1 as usize]
    }

    fn ctrl4(&self) -> u8 {
        self.regs[regs::CTRL_REG4 as usize]
    }

    fn axes(&self) -> u8 {
        self.ctrl1() & (ctrl1::XEN | ctrl1::YEN | ctrl1::ZEN)
    }

    fn fifo_enabled(&self) -> bool {
        self.regs[regs::CTRL_REG5 as usize] & ctrl5::FIFO_EN != 0
    }

    fn fifo_mode(&self) -> FifoMode {
        FifoMode::from_bits(self.regs[regs::FIFO_CTRL_REG as usize] >> fifo_ctrl::FM_SHIFT)
    }

    /// The FIFO collects only with FIFO_EN set and a collecting mode.
    fn collecting(&self) -> Option<FifoMode> {
        let m = self.fifo_mode().effective();
        (self.fifo_enabled() && m != FifoMode::Bypass).then_some(m)
    }

    /// Normal mode: PD set and at least one axis on. PD set with all axes off
    /// is the datasheet's sleep mode, which, like power-down, makes no data.
    fn measuring(&self) -> bool {
        self.ctrl1() & ctrl1::PD != 0 && self.axes() != 0
    }

    fn odr_hz(&self) -> u32 {
        self.model.odr_table_hz()[(self.ctrl1() >> ctrl1::DR_SHIFT) as usize & 0x03]
    }

    /// A new sample from the sensor element, already quantised. A disabled
    /// axis is not converted and outputs 0 (the datasheet does not say what
    /// a disabled axis reads; 0 makes a wrongly disabled axis obvious), and
    /// its data-available bit does not rise.
    pub fn push_sample(&mut self, raw: [i16; 3], temp_raw: i8) {
        let axes = self.axes();
        let mut s = [0i16; 3];
        for (i, v) in s.iter_mut().enumerate() {
            if axes & (1 << i) != 0 {
                *v = raw[i];
                if self.status & (status::XDA << i) != 0 {
                    self.status |= status::XOR << i;
                }
                self.status |= status::XDA << i;
            }
        }
        if self.status & status::ZYXDA != 0 {
            self.status |= status::ZYXOR;
        }
        self.status |= status::ZYXDA;
        self.temp = temp_raw as u8;
        self.produced += 1;
        match self.collecting() {
            Some(mode) => {
                if self.fifo.push(mode, s) != Push::Stored {
                    self.lost += 1;
                }
            }
            None => {
                if self.ctrl4() & ctrl4::BDU != 0 && self.half_read.iter().any(|&h| h != 0) {
                    self.pending = Some(s);
                } else {
                    self.out = s;
                }
            }
        }
    }

    /// The address after `addr` in an auto-increment burst. With FIFO_EN set
    /// the pointer rolls from OUT_Z_H back to OUT_X_L (AN4505), so one burst
    /// of 6*N bytes drains N levels; otherwise it counts up and wraps from
    /// 0x3F to 0x00 (a 6-bit register address; the datasheet does not say,
    /// this is the mock's choice).
    pub fn next_addr(&self, addr: u8) -> u8 {
        let addr = addr & regs::ADDR_MASK;
        if addr == regs::OUT_Z_H && self.fifo_enabled() {
            regs::OUT_X_L
        } else {
            (addr + 1) & regs::ADDR_MASK
        }
    }

    /// A read by the host, with the read's side effects: reading the upper
    /// address of an axis pair clears that axis' DA/OR bits (ZYXDA/ZYXOR
    /// clear once no enabled axis has DA left); reading OUT_Z_H pops one FIFO
    /// level while the FIFO collects.
    pub fn read(&mut self, addr: u8) -> u8 {
        let addr = addr & regs::ADDR_MASK;
        match addr {
            regs::WHO_AM_I => self.who_am_i,
            regs::OUT_TEMP => self.temp,
            regs::STATUS_REG => self.status,
            regs::OUT_X_L..=regs::OUT_Z_H => self.read_output(addr),
            regs::FIFO_SRC_REG => self
                .fifo
                .src_reg(self.regs[regs::FIFO_CTRL_REG as usize] & fifo_ctrl::WTM_MASK),
            a if regs::is_writable(a) => self.regs[a as usize],
            // INT1_SRC (generator not emulated) and reserved addresses.
            _ => 0,
        }
    }

    fn read_output(&mut self, addr: u8) -> u8 {
        let i = (addr - regs::OUT_X_L) as usize;
        let axis = i / 2;
        let upper_addr = i % 2 == 1;
        let collecting = self.collecting().is_some();
        let current = if collecting {
            self.fifo.front().unwrap_or(self.out)
        } else {
            self.out
        };
        let msb = upper_addr != (self.ctrl4() & ctrl4::BLE != 0);
        let v = current[axis] as u16;
        let byte = if msb { (v >> 8) as u8 } else { v as u8 };

        if upper_addr {
            self.status &= !((status::XDA | status::XOR) << axis);
            let enabled_da = (status::XDA | status::YDA | status::ZDA) & self.axes();
            if self.status & enabled_da == 0 {
                self.status &= !(status::ZYXDA | status::ZYXOR);
            }
        }
        if collecting {
            if addr == regs::OUT_Z_H
                && let Some(s) = self.fifo.pop()
            {
                self.out = s;
            }
        } else if self.ctrl4() & ctrl4::BDU != 0 {
            self.half_read[axis] |= if upper_addr { 2 } else { 1 };
            if self.half_read[axis] == 3 {
                self.half_read[axis] = 0;
            }
            if self.half_read.iter().all(|&h| h == 0)
                && let Some(s) = self.pending.take()
            {
                self.out = s;
            }
        }
        byte
    }

    /// A write by the host at time `now_ns`. Read-only and reserved
    /// addresses ignore it.
    pub fn write(&mut self, addr: u8, value: u8, now_ns: u64) {
        let addr = addr & regs::ADDR_MASK;
        if !regs::is_writable(addr) {
            return;
        }
        match addr {
            regs::CTRL_REG5 => {
                // BOOT reloads trimming values and clears itself; nothing to
                // reload in a mock.
                self.regs[addr as usize] = value & !ctrl5::BOOT;
                if !self.fifo_enabled() {
                    // A FIFO that is not in use holds nothing (bypass).
                    self.fifo.clear();
                }
            }
            regs::FIFO_CTRL_REG => {
                self.regs[addr as usize] = value;
                if self.fifo_mode().effective() == FifoMode::Bypass {
                    // Bypass is how the host resets the FIFO.
                    self.fifo.clear();
                }
            }
            regs::CTRL_REG4 => {
                self.regs[addr as usize] = value;
                if value & ctrl4::BDU == 0 {
                    self.half_read = [0; 3];
                    if let Some(s) = self.pending.take() {
                        self.out = s;
                    }
                }
            }
            regs::CTRL_REG1 => {
                self.regs[addr as usize] = value;
                self.update_schedule(now_ns);
            }
            _ => self.regs[addr as usize] = value,
        }
    }

    /// Entering normal mode or changing the ODR restarts the sample clock at
    /// `now_ns` (the chip's turn-on time is not modelled); leaving normal
    /// mode stops it.
    fn update_schedule(&mut self, now_ns: u64) {
        if !self.measuring() {
            self.schedule = None;
            return;
        }
        let odr = self.odr_hz();
        if self.schedule.is_none_or(|s| s.odr_hz != odr) {
            self.schedule = Some(Schedule {
                epoch_ns: now_ns,
                odr_hz: odr,
                ppm: self.ppm,
                produced: 0,
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::mock::regs::fifo_src;

    fn powered(fifo: Option<u8>) -> RegisterFile {
        let mut r = RegisterFile::new(ChipModel::L3gd20, 0xD4, 0);
        r.write(regs::CTRL_REG1, 0x0F, 0);
        if let Some(fifo_ctrl) = fifo {
            r.write(regs::CTRL_REG5, ctrl5::FIFO_EN, 0);
            r.write(regs::FIFO_CTRL_REG, fifo_ctrl, 0);
        }
        r
    }

    #[test]
    fn schedule_counts_exactly_floor_of_elapsed_time_times_real_rate() {
        let s = Schedule {
            epoch_ns: 1_000,
            odr_hz: 95,
            ppm: 0,
            produced: 0,
        };
        assert_eq!(s.due(1_000 + 10_000_000_000), 950);
        assert_eq!(s.due(1_000 + 10_000_000_000 - 1), 949);
        assert_eq!(s.due(0), 0);
        let fast = Schedule { ppm: 2_000, ..s };
        // 95 Hz * 1.002 * 10 s = 951.9
        assert_eq!(fast.due(1_000 + 10_000_000_000), 951);
        let slow = Schedule { ppm: -2_000, ..s };
        assert_eq!(slow.due(1_000 + 10_000_000_000), 948);
    }

    #[test]
    fn entering_normal_mode_starts_the_sample_clock_and_power_down_stops_it() {
        let mut r = RegisterFile::new(ChipModel::L3gd20, 0xD4, 0);
        assert!(r.schedule().is_none());
        r.write(regs::CTRL_REG1, 0xCF, 500);
        let s = r.schedule().unwrap();
        assert_eq!((s.epoch_ns, s.odr_hz), (500, 760));
        r.write(regs::CTRL_REG1, 0xC8, 600); // PD with no axis: sleep
        assert!(r.schedule().is_none());
    }

    #[test]
    fn disabled_axis_outputs_zero_and_raises_no_data_available() {
        let mut r = RegisterFile::new(ChipModel::L3gd20, 0xD4, 0);
        r.write(regs::CTRL_REG1, 0x0D, 0); // PD, Z, X; Y off
        r.push_sample([0x0102, 0x0304, 0x0506], 0);
        assert_eq!(
            r.read(regs::STATUS_REG),
            status::ZYXDA | status::ZDA | status::XDA
        );
        assert_eq!(r.read(0x2A), 0);
        assert_eq!(r.read(0x2B), 0);
        assert_eq!(r.read(0x28), 0x02);
    }

    #[test]
    fn ble_puts_the_msb_at_the_lower_address() {
        let mut r = powered(None);
        r.write(regs::CTRL_REG4, ctrl4::BLE, 0);
        r.push_sample([0x1234, 0, 0], 0);
        assert_eq!((r.read(0x28), r.read(0x29)), (0x12, 0x34));
    }

    #[test]
    fn bdu_holds_the_output_until_both_halves_are_read() {
        let mut r = powered(None);
        r.write(regs::CTRL_REG4, ctrl4::BDU, 0);
        r.push_sample([0x1111, 0, 0], 0);
        assert_eq!(r.read(0x28), 0x11);
        r.push_sample([0x2222, 0, 0], 0);
        assert_eq!(r.read(0x29), 0x11, "upper half of the same sample");
        assert_eq!(r.read(0x28), 0x22, "the held sample appears after the pair");
    }

    #[test]
    fn without_bdu_a_pair_can_tear() {
        let mut r = powered(None);
        r.push_sample([0x1111, 0, 0], 0);
        assert_eq!(r.read(0x28), 0x11);
        r.push_sample([0x2222, 0, 0], 0);
        assert_eq!(r.read(0x29), 0x22);
    }

    #[test]
    fn reading_out_z_h_pops_one_level_and_flags_follow() {
        let mut r = powered(Some(0x40 | 2)); // stream, WTM 2
        for i in 1..=3 {
            r.push_sample([i, -i, 100 + i], 0);
        }
        assert_eq!(r.read(regs::FIFO_SRC_REG), fifo_src::WTM | 3);
        let mut a = regs::OUT_X_L;
        let mut bytes = vec![];
        for _ in 0..6 {
            bytes.push(r.read(a));
            a = r.next_addr(a);
        }
        assert_eq!(a, regs::OUT_X_L, "rolled back after OUT_Z_H");
        assert_eq!(bytes, [1, 0, 0xFF, 0xFF, 101, 0]);
        assert_eq!(r.read(regs::FIFO_SRC_REG), fifo_src::WTM | 2);
    }

    #[test]
    fn leaving_fifo_enabled_or_entering_bypass_empties_the_fifo() {
        let mut r = powered(Some(0x40));
        r.push_sample([1, 1, 1], 0);
        r.write(regs::FIFO_CTRL_REG, 0x00, 0);
        assert_eq!(r.fifo_level(), 0);
        r.write(regs::FIFO_CTRL_REG, 0x40, 0);
        r.push_sample([1, 1, 1], 0);
        r.write(regs::CTRL_REG5, 0, 0);
        assert_eq!(r.fifo_level(), 0);
    }

    #[test]
    fn writes_to_read_only_and_reserved_addresses_are_ignored() {
        let mut r = RegisterFile::new(ChipModel::L3gd20, 0xD4, 0);
        for a in [0x00, 0x0F, 0x26, 0x27, 0x28, 0x2F, 0x31, 0x39, 0x3F] {
            r.write(a, 0x5A, 0);
        }
        assert_eq!(r.read(0x0F), 0xD4);
        assert_eq!(r.read(0x00), 0);
        assert_eq!(r.read(0x39), 0);
        assert_eq!(r.read(0x27), 0);
    }

    #[test]
    fn odr_tables_follow_the_part() {
        assert_eq!(ChipModel::L3gd20.odr_table_hz(), [95, 190, 380, 760]);
        assert_eq!(ChipModel::L3gd20h.odr_table_hz(), [100, 200, 400, 800]);
        assert_eq!(sensitivity_dps(0b11), 70e-3);
    }
}
