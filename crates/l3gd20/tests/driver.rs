//! Driver tests over embedded-hal-mock (eh1). Every case runs over SPI and
//! over I2C: a case lists its register accesses once ([`Access`]) and
//! [`on_both_buses!`] turns them into each bus's expected transactions.
//!
//! The register constants are written again here from the L3GD20 datasheet
//! (DocID022116, table 17 and section 7), not imported from the driver, so a
//! wrong constant in the driver cannot make its own test pass.

use embedded_hal::spi::{ErrorKind as SpiErrorKind, ErrorType, Operation, SpiDevice};
use embedded_hal_mock::eh1::i2c::{Mock as I2cMock, Transaction as I2cTrans};
use embedded_hal_mock::eh1::spi::{Mock as SpiMock, Transaction as SpiTrans};
use l3gd20::{
    Chip, Error, FifoBatch, FifoMode, FifoStatus, FullScale, L3gd20, OdrCode, Settings, SlaveAddr,
};

// Datasheet table 17, register address map.
const WHO_AM_I: u8 = 0x0F;
const CTRL_REG1: u8 = 0x20;
const CTRL_REG3: u8 = 0x22;
const CTRL_REG4: u8 = 0x23;
const CTRL_REG5: u8 = 0x24;
const OUT_TEMP: u8 = 0x26;
const STATUS_REG: u8 = 0x27;
const OUT_X_L: u8 = 0x28;
const FIFO_CTRL_REG: u8 = 0x2E;
const FIFO_SRC_REG: u8 = 0x2F;

// Section 5.2: SPI address byte bit 7 = read, bit 6 = MS (auto-increment).
const SPI_READ: u8 = 0x80;
const SPI_MS: u8 = 0x40;
// Section 5.1.1: SAD 110101x, x = SDO/SA0; sub-address bit 7 = auto-increment.
const I2C_ADDR_SA0_HIGH: u8 = 0x6B;
const I2C_ADDR_SA0_LOW: u8 = 0x6A;
const I2C_AUTO_INC: u8 = 0x80;

/// One register access the driver is expected to make.
#[derive(Clone, Debug)]
enum Access {
    Write(u8, u8),
    Read(u8, u8),
    Burst(u8, Vec<u8>),
    /// A single-register read that fails on the bus.
    ReadFails(u8),
    /// A burst read that fails on the bus.
    BurstFails(u8, usize),
}

/// The mock SPI device behind a wrapper that can fail chosen transactions:
/// embedded-hal-mock's SPI mock has no error injection of its own.
struct TestSpi {
    mock: SpiMock<u8>,
    fail: Vec<usize>,
    n: usize,
}

impl ErrorType for TestSpi {
    type Error = SpiErrorKind;
}

impl SpiDevice for TestSpi {
    fn transaction(&mut self, ops: &mut [Operation<'_, u8>]) -> Result<(), SpiErrorKind> {
        let i = self.n;
        self.n += 1;
        if self.fail.contains(&i) {
            return Err(SpiErrorKind::Other);
        }
        self.mock.transaction(ops)
    }
}

impl TestSpi {
    fn done(mut self) {
        self.mock.done();
    }
}

fn spi_for(accesses: &[Access]) -> TestSpi {
    let mut t = Vec::new();
    let mut fail = Vec::new();
    for (i, a) in accesses.iter().enumerate() {
        match a {
            Access::Write(reg, v) => {
                t.push(SpiTrans::transaction_start());
                t.push(SpiTrans::write_vec(vec![*reg, *v]));
                t.push(SpiTrans::transaction_end());
            }
            Access::Read(reg, v) => {
                t.push(SpiTrans::transaction_start());
                t.push(SpiTrans::write(SPI_READ | reg));
                t.push(SpiTrans::read(*v));
                t.push(SpiTrans::transaction_end());
            }
            Access::Burst(start, bytes) => {
                t.push(SpiTrans::transaction_start());
                t.push(SpiTrans::write(SPI_READ | SPI_MS | start));
                t.push(SpiTrans::read_vec(bytes.clone()));
                t.push(SpiTrans::transaction_end());
            }
            Access::ReadFails(_) | Access::BurstFails(..) => fail.push(i),
        }
    }
    TestSpi {
        mock: SpiMock::new(&t),
        fail,
        n: 0,
    }
}

fn i2c_for(addr: u8, accesses: &[Access]) -> I2cMock {
    use embedded_hal::i2c::ErrorKind;
    let t: Vec<I2cTrans> = accesses
        .iter()
        .map(|a| match a {
            Access::Write(reg, v) => I2cTrans::write(addr, vec![*reg, *v]),
            Access::Read(reg, v) => I2cTrans::write_read(addr, vec![*reg], vec![*v]),
            Access::Burst(start, bytes) => {
                I2cTrans::write_read(addr, vec![I2C_AUTO_INC | start], bytes.clone())
            }
            Access::ReadFails(reg) => {
                I2cTrans::write_read(addr, vec![*reg], vec![0]).with_error(ErrorKind::Other)
            }
            Access::BurstFails(start, len) => {
                I2cTrans::write_read(addr, vec![I2C_AUTO_INC | start], vec![0; *len])
                    .with_error(ErrorKind::Other)
            }
        })
        .collect();
    I2cMock::new(&t)
}

/// Runs `$body` with `$drv` bound to a driver over SPI, then over I2C
/// (address 0x6B), each bus expecting exactly `$accesses`; `done()` checks
/// that every expected access happened.
macro_rules! on_both_buses {
    ($accesses:expr, |$drv:ident| $body:block) => {{
        let accesses: Vec<Access> = $accesses;
        {
            let mut $drv = L3gd20::new_with_spi(spi_for(&accesses));
            $body
            $drv.destroy().done();
        }
        {
            let mut $drv =
                L3gd20::new_with_i2c(i2c_for(I2C_ADDR_SA0_HIGH, &accesses), SlaveAddr::Default);
            $body
            $drv.destroy().done();
        }
    }};
}

/// True when the error is the bus's own `ErrorKind::Other`, kept by the driver.
fn is_kept_bus_error<E: std::fmt::Debug, T: std::fmt::Debug>(r: &Result<T, Error<E>>) -> bool {
    matches!(r, Err(Error::Comm(e)) if format!("{e:?}") == "Other")
}

fn le_samples(samples: &[[i16; 3]]) -> Vec<u8> {
    samples
        .iter()
        .flat_map(|s| s.iter().flat_map(|v| v.to_le_bytes()))
        .collect()
}

fn ramp(n: usize) -> Vec<[i16; 3]> {
    (0..n as i16)
        .map(|i| [i * 1000 - 16000, -i * 3 + 7, i16::MAX - i])
        .collect()
}

#[test]
fn probe_recognises_each_supported_chip() {
    for (id, chip) in [
        (0xD4, Chip::L3gd20),
        (0xD7, Chip::L3gd20h),
        (0xD3, Chip::L3g4200d),
    ] {
        on_both_buses!(vec![Access::Read(WHO_AM_I, id)], |drv| {
            assert_eq!(drv.probe(), Ok(chip));
            assert_eq!(drv.chip(), Some(chip));
        });
    }
}

#[test]
fn who_am_i_mismatch_is_reported() {
    on_both_buses!(vec![Access::Read(WHO_AM_I, 0x33)], |drv| {
        assert_eq!(drv.probe(), Err(Error::WrongDeviceId(0x33)));
        assert_eq!(drv.chip(), None);
    });
}

#[test]
fn default_configuration_writes_stream_mode_with_watermark_16() {
    on_both_buses!(
        vec![
            // BDU, 250 dps, little endian.
            Access::Write(CTRL_REG4, 0b1000_0000),
            // I2_WTM.
            Access::Write(CTRL_REG3, 0b0000_0100),
            // Bypass first: it empties the FIFO.
            Access::Write(FIFO_CTRL_REG, 0b000_10000),
            // FIFO_EN.
            Access::Write(CTRL_REG5, 0b0100_0000),
            // Stream mode (010), WTM 16.
            Access::Write(FIFO_CTRL_REG, 0b010_10000),
            // DR 00, BW 00, PD, Z, Y, X enabled.
            Access::Write(CTRL_REG1, 0b0000_1111),
        ],
        |drv| {
            assert_eq!(drv.configure(&Settings::default()), Ok(()));
        }
    );
}

#[test]
fn fast_configuration_sets_every_field() {
    let s = Settings {
        odr: OdrCode::DR3,
        bandwidth: 3,
        full_scale: FullScale::Dps2000,
        bdu: false,
        fifo_mode: FifoMode::Stream,
        fifo_watermark: 31,
        int2_data_ready: true,
        int2_watermark: true,
    };
    on_both_buses!(
        vec![
            Access::Write(CTRL_REG4, 0b0010_0000),
            Access::Write(CTRL_REG3, 0b0000_1100),
            Access::Write(FIFO_CTRL_REG, 0b000_11111),
            Access::Write(CTRL_REG5, 0b0100_0000),
            Access::Write(FIFO_CTRL_REG, 0b010_11111),
            Access::Write(CTRL_REG1, 0b1111_1111),
        ],
        |drv| {
            assert_eq!(drv.configure(&s), Ok(()));
            assert_eq!(drv.settings(), Some(s));
        }
    );
}

#[test]
fn bypass_configuration_leaves_the_fifo_disabled() {
    let s = Settings {
        odr: OdrCode::DR1,
        bandwidth: 1,
        full_scale: FullScale::Dps500,
        fifo_mode: FifoMode::Bypass,
        fifo_watermark: 0,
        int2_data_ready: true,
        int2_watermark: false,
        ..Settings::default()
    };
    on_both_buses!(
        vec![
            Access::Write(CTRL_REG4, 0b1001_0000),
            Access::Write(CTRL_REG3, 0b0000_1000),
            Access::Write(CTRL_REG5, 0b0000_0000),
            Access::Write(FIFO_CTRL_REG, 0b000_00000),
            Access::Write(CTRL_REG1, 0b0101_1111),
        ],
        |drv| {
            assert_eq!(drv.configure(&s), Ok(()));
        }
    );
}

#[test]
fn invalid_settings_are_rejected_without_bus_traffic() {
    on_both_buses!(vec![], |drv| {
        let wtm = Settings {
            fifo_watermark: 32,
            ..Settings::default()
        };
        assert!(matches!(
            drv.configure(&wtm),
            Err(Error::InvalidSetting(m)) if m.contains("watermark")
        ));
        let bw = Settings {
            bandwidth: 4,
            ..Settings::default()
        };
        assert!(matches!(
            drv.configure(&bw),
            Err(Error::InvalidSetting(m)) if m.contains("bandwidth")
        ));
        assert_eq!(drv.settings(), None);
    });
}

#[test]
fn power_down_clears_only_pd_of_the_shadowed_ctrl_reg1() {
    let s = Settings {
        odr: OdrCode::DR2,
        bandwidth: 2,
        ..Settings::default()
    };
    on_both_buses!(
        vec![
            Access::Write(CTRL_REG4, 0x80),
            Access::Write(CTRL_REG3, 0x04),
            Access::Write(FIFO_CTRL_REG, 0x10),
            Access::Write(CTRL_REG5, 0x40),
            Access::Write(FIFO_CTRL_REG, 0x50),
            Access::Write(CTRL_REG1, 0b1010_1111),
            Access::Write(CTRL_REG1, 0b1010_0111),
            Access::Write(CTRL_REG1, 0b1010_1111),
        ],
        |drv| {
            drv.configure(&s).unwrap();
            drv.power_down().unwrap();
            drv.power_up().unwrap();
        }
    );
}

#[test]
fn fifo_drain_reads_all_stored_samples_in_one_burst() {
    for n in [1usize, 5, 17, 31] {
        let samples = ramp(n);
        // WTM set from 16 on, FSS = n.
        let src = if n >= 16 { 0x80 } else { 0 } | n as u8;
        on_both_buses!(
            vec![
                Access::Read(FIFO_SRC_REG, src),
                Access::Burst(OUT_X_L, le_samples(&samples)),
            ],
            |drv| {
                let mut out = [[0i16; 3]; 32];
                let b = drv.read_fifo(&mut out).unwrap();
                assert_eq!(
                    b,
                    FifoBatch {
                        count: n,
                        overrun: false
                    }
                );
                assert_eq!(&out[..n], &samples[..]);
            }
        );
    }
}

#[test]
fn overrun_is_reported_and_the_full_fifo_drained() {
    let samples = ramp(32);
    // WTM | OVRN, FSS = 11111.
    on_both_buses!(
        vec![
            Access::Read(FIFO_SRC_REG, 0b1101_1111),
            Access::Burst(OUT_X_L, le_samples(&samples)),
        ],
        |drv| {
            let mut out = [[0i16; 3]; 32];
            let b = drv.read_fifo(&mut out).unwrap();
            assert_eq!(
                b,
                FifoBatch {
                    count: 32,
                    overrun: true
                }
            );
            assert_eq!(&out[..], &samples[..]);
        }
    );
}

#[test]
fn empty_fifo_is_not_read() {
    on_both_buses!(vec![Access::Read(FIFO_SRC_REG, 0b0010_0000)], |drv| {
        let mut out = [[7i16; 3]; 32];
        let b = drv.read_fifo(&mut out).unwrap();
        assert_eq!(b.count, 0);
        assert!(!b.overrun);
        assert_eq!(out[0], [7, 7, 7]);
    });
}

#[test]
fn fifo_status_decodes_flags_and_level() {
    on_both_buses!(vec![Access::Read(FIFO_SRC_REG, 0b1001_0100)], |drv| {
        assert_eq!(
            drv.fifo_status().unwrap(),
            FifoStatus {
                level: 20,
                watermark: true,
                overrun: false,
                empty: false
            }
        );
    });
}

#[test]
fn bus_error_on_probe_is_kept() {
    on_both_buses!(vec![Access::ReadFails(WHO_AM_I)], |drv| {
        let r = drv.probe();
        assert!(is_kept_bus_error(&r), "{r:?}");
    });
}

#[test]
fn bus_error_during_fifo_burst_is_kept() {
    on_both_buses!(
        vec![
            Access::Read(FIFO_SRC_REG, 4),
            Access::BurstFails(OUT_X_L, 24),
        ],
        |drv| {
            let mut out = [[0i16; 3]; 32];
            let r = drv.read_fifo(&mut out);
            assert!(is_kept_bus_error(&r), "{r:?}");
        }
    );
}

#[test]
fn temperature_is_a_signed_byte() {
    on_both_buses!(
        vec![Access::Read(OUT_TEMP, 0xE7), Access::Read(OUT_TEMP, 0x19)],
        |drv| {
            assert_eq!(drv.read_temperature(), Ok(-25));
            assert_eq!(drv.read_temperature(), Ok(25));
        }
    );
}

#[test]
fn status_reports_data_available_and_overrun() {
    on_both_buses!(
        vec![
            Access::Read(STATUS_REG, 0b1000_1111),
            Access::Read(STATUS_REG, 0b0000_0111)
        ],
        |drv| {
            let s = drv.read_status().unwrap();
            assert!(s.xyz_overrun && s.xyz_data_available);
            let s = drv.read_status().unwrap();
            assert!(!s.xyz_overrun && !s.xyz_data_available);
        }
    );
}

#[test]
fn single_sample_read_is_one_six_byte_burst() {
    on_both_buses!(
        vec![Access::Burst(
            OUT_X_L,
            vec![0x10, 0x27, 0xF0, 0xD8, 0x00, 0x80]
        )],
        |drv| {
            assert_eq!(drv.read_sample(), Ok([10000, -10000, i16::MIN]));
        }
    );
}

#[test]
fn i2c_alternative_address_is_used() {
    let mut drv = L3gd20::new_with_i2c(
        i2c_for(I2C_ADDR_SA0_LOW, &[Access::Read(WHO_AM_I, 0xD4)]),
        SlaveAddr::Alternative,
    );
    assert_eq!(drv.probe(), Ok(Chip::L3gd20));
    drv.destroy().done();
}

mod pure {
    use l3gd20::{FifoStatus, decode_fifo};
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn decode_fifo_inverts_little_endian_encoding(
            samples in proptest::collection::vec(any::<[i16; 3]>(), 0..=32)
        ) {
            let bytes = super::le_samples(&samples);
            let mut out = [[0i16; 3]; 32];
            let n = decode_fifo(&bytes, samples.len(), &mut out);
            prop_assert_eq!(n, samples.len());
            prop_assert_eq!(&out[..n], &samples[..]);
        }

        #[test]
        fn fifo_level_is_always_within_the_fifo_depth(v in any::<u8>()) {
            let s = FifoStatus::from_bits(v);
            prop_assert!(s.level <= 32);
            prop_assert_eq!(s.empty, s.level == 0 && v & 0x20 != 0);
            prop_assert_eq!(s.level == 32, v & 0x40 != 0 && v & 0x20 == 0);
        }
    }
}
