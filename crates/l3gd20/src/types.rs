//! The value types of the driver: the chips it knows, the settings it
//! writes, the status it decodes, and its error.

use core::fmt;

use crate::register::{
    CtrlReg1, CtrlReg3, CtrlReg4, CtrlReg5, FIFO_DEPTH, FifoCtrlReg, FifoSrcReg, StatusReg, WhoAmI,
};

/// Driver errors, generic over the bus error `E`, which they keep.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Error<E> {
    /// The bus failed.
    Comm(E),
    /// WHO_AM_I held a value no supported chip has.
    WrongDeviceId(u8),
    /// A setting out of range; the text names it.
    InvalidSetting(&'static str),
}

impl<E> From<E> for Error<E> {
    fn from(e: E) -> Self {
        Error::Comm(e)
    }
}

impl<E: fmt::Debug> fmt::Display for Error<E> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::Comm(e) => write!(f, "gyro bus error: {e:?}"),
            Error::WrongDeviceId(v) => write!(
                f,
                "unexpected WHO_AM_I 0x{v:02x}: not an L3GD20 (0xd4), L3GD20H (0xd7) or L3G4200D (0xd3)"
            ),
            Error::InvalidSetting(what) => write!(f, "invalid gyro setting: {what}"),
        }
    }
}

impl<E: fmt::Debug> core::error::Error for Error<E> {}

/// The parts this driver recognises by WHO_AM_I.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Chip {
    L3gd20,
    L3gd20h,
    L3g4200d,
}

impl Chip {
    /// Every part the driver knows.
    pub const ALL: [Chip; 3] = [Chip::L3gd20, Chip::L3gd20h, Chip::L3g4200d];

    pub fn from_who_am_i(v: u8) -> Option<Chip> {
        match v {
            WhoAmI::L3GD20 => Some(Chip::L3gd20),
            WhoAmI::L3GD20H => Some(Chip::L3gd20h),
            WhoAmI::L3G4200D => Some(Chip::L3g4200d),
            _ => None,
        }
    }

    pub fn who_am_i(self) -> u8 {
        match self {
            Chip::L3gd20 => WhoAmI::L3GD20,
            Chip::L3gd20h => WhoAmI::L3GD20H,
            Chip::L3g4200d => WhoAmI::L3G4200D,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Chip::L3gd20 => "L3GD20",
            Chip::L3gd20h => "L3GD20H",
            Chip::L3g4200d => "L3G4200D",
        }
    }

    /// Nominal output data rate of a DR code on this part (the real rate
    /// differs by the oscillator tolerance; acquisition measures it).
    pub fn odr_hz(self, code: OdrCode) -> f64 {
        self.odr_table_hz()[code.bits() as usize]
    }

    /// Nominal output data rates in Hz for DR = 0, 1, 2, 3: the DR column of
    /// each datasheet's DR/BW table (L3GD20 table 21; the L3GD20H's with
    /// LOW_ODR = 0).
    pub fn odr_table_hz(self) -> [f64; 4] {
        match self {
            Chip::L3gd20 => [95.0, 190.0, 380.0, 760.0],
            Chip::L3gd20h | Chip::L3g4200d => [100.0, 200.0, 400.0, 800.0],
        }
    }

    /// The DR code whose nominal rate is exactly `hz` on this part.
    pub fn odr_code_for_hz(self, hz: f64) -> Option<OdrCode> {
        (0..4)
            .map(OdrCode)
            .find(|&c| (self.odr_hz(c) - hz).abs() < 1e-9)
    }

    /// Low-pass cut-off in Hz for a DR/BW pair, where the datasheet gives
    /// one: L3GD20 table 21 and L3G4200D table 21. `None` for the L3GD20H
    /// (its table depends on LOW_ODR and has gaps) and for BW codes > 3.
    pub fn bandwidth_hz(self, code: OdrCode, bw: u8) -> Option<f64> {
        let table: [[f64; 4]; 4] = match self {
            Chip::L3gd20 => [
                [12.5, 25.0, 25.0, 25.0],
                [12.5, 25.0, 50.0, 70.0],
                [20.0, 25.0, 50.0, 100.0],
                [30.0, 35.0, 50.0, 100.0],
            ],
            Chip::L3g4200d => [
                [12.5, 25.0, 25.0, 25.0],
                [12.5, 25.0, 50.0, 70.0],
                [20.0, 25.0, 50.0, 110.0],
                [30.0, 35.0, 50.0, 110.0],
            ],
            Chip::L3gd20h => return None,
        };
        table[code.bits() as usize].get(bw as usize).copied()
    }
}

impl fmt::Display for Chip {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// The DR bits of CTRL_REG1 (0..=3). Its rate depends on the chip: see
/// [`Chip::odr_hz`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, PartialOrd, Ord)]
pub struct OdrCode(u8);

impl OdrCode {
    /// 95 Hz on the L3GD20, 100 Hz on the others.
    pub const DR0: OdrCode = OdrCode(0);
    /// 190 / 200 Hz.
    pub const DR1: OdrCode = OdrCode(1);
    /// 380 / 400 Hz.
    pub const DR2: OdrCode = OdrCode(2);
    /// 760 / 800 Hz.
    pub const DR3: OdrCode = OdrCode(3);

    pub fn new(code: u8) -> Option<OdrCode> {
        (code <= 3).then_some(OdrCode(code))
    }

    /// The DR field of a CTRL_REG1 value.
    pub fn from_ctrl_reg1(v: u8) -> OdrCode {
        OdrCode(CtrlReg1(v).dr())
    }

    pub fn bits(self) -> u8 {
        self.0
    }
}

/// Full scale (CTRL_REG4.FS).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum FullScale {
    #[default]
    Dps250,
    Dps500,
    Dps2000,
}

impl FullScale {
    /// Every full scale, smallest first.
    pub const ALL: [FullScale; 3] = [FullScale::Dps250, FullScale::Dps500, FullScale::Dps2000];

    /// Degrees per second per digit (datasheet table 4: 8.75 / 17.50 / 70
    /// mdps/digit).
    pub fn sensitivity_dps(self) -> f64 {
        match self {
            FullScale::Dps250 => 8.75e-3,
            FullScale::Dps500 => 17.5e-3,
            FullScale::Dps2000 => 70e-3,
        }
    }

    pub fn dps(self) -> u32 {
        match self {
            FullScale::Dps250 => 250,
            FullScale::Dps500 => 500,
            FullScale::Dps2000 => 2000,
        }
    }

    /// 250, 500 or 2000 (245 too: the L3GD20H datasheet's name for 250).
    pub fn from_dps(dps: u32) -> Option<FullScale> {
        match dps {
            245 | 250 => Some(FullScale::Dps250),
            500 => Some(FullScale::Dps500),
            2000 => Some(FullScale::Dps2000),
            _ => None,
        }
    }

    /// The FS field value (00, 01, 10).
    pub fn bits(self) -> u8 {
        match self {
            FullScale::Dps250 => 0b00,
            FullScale::Dps500 => 0b01,
            FullScale::Dps2000 => 0b10,
        }
    }

    /// Decodes the FS field; 11 is 2000 dps as well.
    pub fn from_bits(fs: u8) -> FullScale {
        match fs & 0b11 {
            0b00 => FullScale::Dps250,
            0b01 => FullScale::Dps500,
            _ => FullScale::Dps2000,
        }
    }
}

/// FIFO_CTRL_REG.FM.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum FifoMode {
    /// FIFO off; OUT_* hold the newest sample. Also resets the FIFO.
    Bypass,
    /// Fills to 32 then stops until reset through bypass.
    Fifo,
    /// Fills to 32 then overwrites the oldest (OVRN set).
    #[default]
    Stream,
    StreamToFifo,
    BypassToStream,
}

impl FifoMode {
    pub fn bits(self) -> u8 {
        match self {
            FifoMode::Bypass => 0b000,
            FifoMode::Fifo => 0b001,
            FifoMode::Stream => 0b010,
            FifoMode::StreamToFifo => 0b011,
            FifoMode::BypassToStream => 0b100,
        }
    }

    /// Decodes FM; reserved codes (101..111) give `None`.
    pub fn from_bits(fm: u8) -> Option<FifoMode> {
        match fm & 0b111 {
            0b000 => Some(FifoMode::Bypass),
            0b001 => Some(FifoMode::Fifo),
            0b010 => Some(FifoMode::Stream),
            0b011 => Some(FifoMode::StreamToFifo),
            0b100 => Some(FifoMode::BypassToStream),
            _ => None,
        }
    }
}

/// What [`L3gd20::configure`](crate::L3gd20::configure) sets.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Settings {
    /// DR code; the rate depends on the chip ([`Chip::odr_hz`]).
    pub odr: OdrCode,
    /// BW code 0..=3 ([`Chip::bandwidth_hz`]).
    pub bandwidth: u8,
    pub full_scale: FullScale,
    /// Block data update, so a sample's low and high bytes always belong together.
    pub bdu: bool,
    pub fifo_mode: FifoMode,
    /// FIFO watermark level 0..=31 (FIFO_SRC.WTM is set when level >= it).
    pub fifo_watermark: u8,
    /// Data ready on INT2 (CTRL_REG3.I2_DRDY).
    pub int2_data_ready: bool,
    /// FIFO watermark on INT2 (CTRL_REG3.I2_WTM).
    pub int2_watermark: bool,
}

impl Default for Settings {
    /// 95 Hz (L3GD20; 100 Hz on the others), the narrowest bandwidth, 250
    /// dps, BDU on, stream mode with watermark 16 signalled on INT2.
    fn default() -> Self {
        Settings {
            odr: OdrCode::DR0,
            bandwidth: 0,
            full_scale: FullScale::Dps250,
            bdu: true,
            fifo_mode: FifoMode::Stream,
            fifo_watermark: 16,
            int2_data_ready: false,
            int2_watermark: true,
        }
    }
}

impl Settings {
    pub fn validate(&self) -> Result<(), &'static str> {
        if self.bandwidth > 3 {
            return Err("bandwidth code must be 0..=3");
        }
        if self.fifo_watermark > 31 {
            return Err("fifo watermark must be 0..=31");
        }
        Ok(())
    }

    /// CTRL_REG1 for these settings: powered up, all three axes on.
    pub fn ctrl_reg1(&self) -> u8 {
        (self.odr.bits() << CtrlReg1::DR_SHIFT)
            | ((self.bandwidth & 0b11) << CtrlReg1::BW_SHIFT)
            | CtrlReg1::PD
            | CtrlReg1::ZEN
            | CtrlReg1::XEN
            | CtrlReg1::YEN
    }

    pub fn ctrl_reg3(&self) -> u8 {
        let mut v = 0;
        if self.int2_data_ready {
            v |= CtrlReg3::I2_DRDY;
        }
        if self.int2_watermark {
            v |= CtrlReg3::I2_WTM;
        }
        v
    }

    /// CTRL_REG4: BDU, FS; little endian, 4-wire SPI.
    pub fn ctrl_reg4(&self) -> u8 {
        let bdu = if self.bdu { CtrlReg4::BDU } else { 0 };
        bdu | (self.full_scale.bits() << CtrlReg4::FS_SHIFT)
    }

    /// CTRL_REG5: FIFO_EN unless bypass; high-pass off.
    pub fn ctrl_reg5(&self) -> u8 {
        if self.fifo_mode == FifoMode::Bypass {
            0
        } else {
            CtrlReg5::FIFO_EN
        }
    }

    pub fn fifo_ctrl(&self) -> u8 {
        fifo_ctrl(self.fifo_mode, self.fifo_watermark)
    }
}

pub(crate) fn fifo_ctrl(mode: FifoMode, watermark: u8) -> u8 {
    (mode.bits() << FifoCtrlReg::FM_SHIFT) | (watermark & FifoCtrlReg::WTM_MASK)
}

/// FIFO_SRC_REG, decoded.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct FifoStatus {
    /// Unread samples, 0..=32: 0 when EMPTY, 32 when OVRN (the FIFO is full;
    /// FSS has five bits and cannot say 32), FSS otherwise.
    pub level: u8,
    /// Level >= watermark.
    pub watermark: bool,
    /// The FIFO is full and (in stream mode) its oldest sample is being lost.
    pub overrun: bool,
    pub empty: bool,
}

impl FifoStatus {
    pub fn from_bits(v: u8) -> FifoStatus {
        let empty = v & FifoSrcReg::EMPTY != 0;
        let overrun = v & FifoSrcReg::OVRN != 0;
        let level = if empty {
            0
        } else if overrun {
            FIFO_DEPTH as u8
        } else {
            v & FifoSrcReg::FSS_MASK
        };
        FifoStatus {
            level,
            watermark: v & FifoSrcReg::WTM != 0,
            overrun,
            empty,
        }
    }
}

/// STATUS_REG, decoded (the flags the driver uses, and the raw byte).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct Status {
    /// ZYXOR: a new sample overwrote one that was not read.
    pub xyz_overrun: bool,
    /// ZYXDA: a new X, Y, Z sample is available.
    pub xyz_data_available: bool,
    pub raw: u8,
}

impl Status {
    pub fn from_bits(v: u8) -> Status {
        Status {
            xyz_overrun: v & StatusReg::ZYXOR != 0,
            xyz_data_available: v & StatusReg::ZYXDA != 0,
            raw: v,
        }
    }
}

/// The result of one FIFO drain.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct FifoBatch {
    /// Samples written to the front of the output array, oldest first.
    pub count: usize,
    /// The FIFO was full when its status was read: samples were (or were
    /// about to be) lost before this batch.
    pub overrun: bool,
}

/// Decodes one little-endian X, Y, Z sample (6 bytes from OUT_X_L).
pub fn decode_sample(b: &[u8; 6]) -> [i16; 3] {
    [
        i16::from_le_bytes([b[0], b[1]]),
        i16::from_le_bytes([b[2], b[3]]),
        i16::from_le_bytes([b[4], b[5]]),
    ]
}

/// Decodes up to `count` consecutive 6-byte samples from `bytes` into `out`;
/// returns how many it decoded (never more than fit in either slice).
pub fn decode_fifo(bytes: &[u8], count: usize, out: &mut [[i16; 3]]) -> usize {
    let n = count.min(bytes.len() / 6).min(out.len());
    for (o, chunk) in out[..n].iter_mut().zip(bytes.chunks_exact(6)) {
        *o = [
            i16::from_le_bytes([chunk[0], chunk[1]]),
            i16::from_le_bytes([chunk[2], chunk[3]]),
            i16::from_le_bytes([chunk[4], chunk[5]]),
        ];
    }
    n
}

#[cfg(test)]
mod tests {
    extern crate std;
    use std::string::ToString;

    use super::*;

    #[test]
    fn full_fifo_reads_as_32_samples_whatever_fss_says() {
        // OVRN with FSS = 11111 or 00000: both are a full FIFO.
        assert_eq!(FifoStatus::from_bits(0b1101_1111).level, 32);
        assert_eq!(FifoStatus::from_bits(0b1100_0000).level, 32);
        assert!(FifoStatus::from_bits(0b1100_0000).overrun);
    }

    #[test]
    fn empty_fifo_has_level_zero() {
        let s = FifoStatus::from_bits(0b0010_0000);
        assert_eq!(s.level, 0);
        assert!(s.empty && !s.overrun && !s.watermark);
    }

    #[test]
    fn fss_gives_level_below_full() {
        let s = FifoStatus::from_bits(0b1001_0001);
        assert_eq!(s.level, 17);
        assert!(s.watermark && !s.empty && !s.overrun);
    }

    #[test]
    fn decode_fifo_is_little_endian_and_bounded() {
        let bytes = [
            0x01, 0x00, 0xFF, 0xFF, 0x00, 0x80, 0x34, 0x12, 0, 0, 0xFF, 0x7F,
        ];
        let mut out = [[0i16; 3]; 4];
        assert_eq!(decode_fifo(&bytes, 5, &mut out), 2);
        assert_eq!(out[0], [1, -1, i16::MIN]);
        assert_eq!(out[1], [0x1234, 0, i16::MAX]);
        let mut small = [[0i16; 3]; 1];
        assert_eq!(decode_fifo(&bytes, 2, &mut small), 1);
        assert_eq!(decode_fifo(&bytes[..5], 1, &mut small), 0);
    }

    #[test]
    fn odr_tables_differ_per_chip() {
        assert_eq!(Chip::L3gd20.odr_hz(OdrCode::DR0), 95.0);
        assert_eq!(Chip::L3gd20.odr_hz(OdrCode::DR3), 760.0);
        assert_eq!(Chip::L3gd20h.odr_hz(OdrCode::DR0), 100.0);
        assert_eq!(Chip::L3g4200d.odr_hz(OdrCode::DR3), 800.0);
        assert_eq!(Chip::L3gd20.odr_code_for_hz(380.0), Some(OdrCode::DR2));
        assert_eq!(Chip::L3gd20.odr_code_for_hz(400.0), None);
        assert_eq!(Chip::L3gd20.bandwidth_hz(OdrCode::DR3, 3), Some(100.0));
        assert_eq!(Chip::L3gd20.bandwidth_hz(OdrCode::DR3, 4), None);
        assert_eq!(Chip::L3gd20h.bandwidth_hz(OdrCode::DR0, 0), None);
        for chip in Chip::ALL {
            assert_eq!(Chip::from_who_am_i(chip.who_am_i()), Some(chip));
        }
    }

    #[test]
    fn odr_code_rejects_values_above_three() {
        assert_eq!(OdrCode::new(3), Some(OdrCode::DR3));
        assert_eq!(OdrCode::new(4), None);
        assert_eq!(OdrCode::from_ctrl_reg1(0xCF), OdrCode::DR3);
    }

    #[test]
    fn full_scale_round_trips() {
        for fs in FullScale::ALL {
            assert_eq!(FullScale::from_dps(fs.dps()), Some(fs));
            assert_eq!(FullScale::from_bits(fs.bits()), fs);
        }
        assert_eq!(FullScale::from_bits(0b11), FullScale::Dps2000);
        assert_eq!(FullScale::from_dps(1000), None);
        assert_eq!(FullScale::Dps500.sensitivity_dps(), 17.5e-3);
        assert_eq!(FullScale::from_dps(245), Some(FullScale::Dps250));
    }

    #[test]
    fn fifo_mode_round_trips_and_rejects_reserved_codes() {
        for m in [
            FifoMode::Bypass,
            FifoMode::Fifo,
            FifoMode::Stream,
            FifoMode::StreamToFifo,
            FifoMode::BypassToStream,
        ] {
            assert_eq!(FifoMode::from_bits(m.bits()), Some(m));
        }
        assert_eq!(FifoMode::from_bits(0b101), None);
    }

    #[test]
    fn invalid_settings_are_named() {
        let s = Settings {
            fifo_watermark: 32,
            ..Settings::default()
        };
        assert_eq!(s.validate(), Err("fifo watermark must be 0..=31"));
        let s = Settings {
            bandwidth: 4,
            ..Settings::default()
        };
        assert_eq!(s.validate(), Err("bandwidth code must be 0..=3"));
    }

    #[test]
    fn wrong_device_id_message_names_the_value() {
        let e: Error<()> = Error::WrongDeviceId(0x33);
        assert!(e.to_string().contains("0x33"), "{e}");
    }
}
