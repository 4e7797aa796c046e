//! The mock L3GD20 driven by hand-written SPI and I2C transactions (not the
//! driver). Register addresses and bits are written here again from the
//! datasheet, so neither the mock's nor the driver's constants are trusted.

use embedded_hal::i2c::{self, I2c};
use embedded_hal::spi::{self, Operation, SpiDevice};
use l3gd20d::backend::mock::{
    ChipModel, Faults, MockConfig, MockError, MockL3gd20, SimpleRobot, YawProfile,
};
use l3gd20d::clock::{MonotonicClock, VirtualClock};
use l3gd20d::signal::{SignalSource, SourceSample};

// Datasheet register map (DocID022116 table 17).
const WHO_AM_I: u8 = 0x0F;
const CTRL_REG1: u8 = 0x20;
const CTRL_REG2: u8 = 0x21;
const CTRL_REG4: u8 = 0x23;
const CTRL_REG5: u8 = 0x24;
const REFERENCE: u8 = 0x25;
const OUT_TEMP: u8 = 0x26;
const STATUS_REG: u8 = 0x27;
const OUT_X_L: u8 = 0x28;
const OUT_Z_L: u8 = 0x2C;
const FIFO_CTRL_REG: u8 = 0x2E;
const FIFO_SRC_REG: u8 = 0x2F;
const INT1_CFG: u8 = 0x30;
const INT1_DURATION: u8 = 0x38;

// CTRL_REG1: DR[7:6] BW[5:4] PD Zen Yen Xen. 0x0F = 95 Hz, powered, xyz on.
const NORMAL_95HZ: u8 = 0x0F;
const FIFO_EN: u8 = 0x40;
// FIFO_CTRL_REG FM[7:5].
const FM_BYPASS: u8 = 0b000 << 5;
const FM_FIFO: u8 = 0b001 << 5;
const FM_STREAM: u8 = 0b010 << 5;
// FIFO_SRC_REG.
const SRC_WTM: u8 = 0x80;
const SRC_OVRN: u8 = 0x40;
const SRC_EMPTY: u8 = 0x20;
// STATUS_REG.
const ZYXOR: u8 = 0x80;
const ZYXDA: u8 = 0x08;

const SENS_250: f64 = 8.75e-3;
/// One sample period at 95 Hz, rounded up to the ns, so that advancing by it
/// always makes one more sample due.
const P95_NS: u64 = 10_526_316;

/// Sample n (1-based) reads x = n, y = -n, z = 1000 + n counts at 250 dps;
/// the temperature is 30 degC. Panics if times do not strictly increase.
struct Ramp {
    n: i32,
    last_t: f64,
}

impl Ramp {
    fn new() -> Self {
        Ramp { n: 0, last_t: -1.0 }
    }
}

impl SignalSource for Ramp {
    fn sample(&mut self, t_s: f64) -> SourceSample {
        assert!(
            t_s > self.last_t,
            "source time went from {} to {t_s}",
            self.last_t
        );
        self.last_t = t_s;
        self.n += 1;
        let n = self.n as f64;
        SourceSample {
            rate_dps: [n * SENS_250, -n * SENS_250, (1000.0 + n) * SENS_250],
            temp_c: 30.0,
            truth_heading_deg: 0.0,
        }
    }
}

fn ramp(n: i16) -> [i16; 3] {
    [n, -n, 1000 + n]
}

type Mock = MockL3gd20<VirtualClock, Ramp>;

/// Hand-written register access over one bus.
trait RawBus {
    fn try_write(&mut self, reg: u8, data: &[u8], inc: bool) -> Result<(), MockError>;
    fn try_read(&mut self, reg: u8, n: usize, inc: bool) -> Result<Vec<u8>, MockError>;

    fn write(&mut self, reg: u8, v: u8) {
        self.try_write(reg, &[v], false).unwrap();
    }
    fn read(&mut self, reg: u8) -> u8 {
        self.try_read(reg, 1, false).unwrap()[0]
    }
    fn burst(&mut self, reg: u8, n: usize) -> Vec<u8> {
        self.try_read(reg, n, true).unwrap()
    }
}

struct Spi(Mock);
struct I2cBus(Mock, u8);

impl RawBus for Spi {
    fn try_write(&mut self, reg: u8, data: &[u8], inc: bool) -> Result<(), MockError> {
        let mut bytes = vec![reg | if inc { 0x40 } else { 0 }];
        bytes.extend_from_slice(data);
        SpiDevice::transaction(&mut self.0, &mut [Operation::Write(&bytes)])
    }
    fn try_read(&mut self, reg: u8, n: usize, inc: bool) -> Result<Vec<u8>, MockError> {
        let mut buf = vec![0u8; n];
        let cmd = 0x80 | reg | if inc { 0x40 } else { 0 };
        SpiDevice::transaction(
            &mut self.0,
            &mut [Operation::Write(&[cmd]), Operation::Read(&mut buf)],
        )?;
        Ok(buf)
    }
}

impl RawBus for I2cBus {
    fn try_write(&mut self, reg: u8, data: &[u8], inc: bool) -> Result<(), MockError> {
        let mut bytes = vec![reg | if inc { 0x80 } else { 0 }];
        bytes.extend_from_slice(data);
        I2c::write(&mut self.0, self.1, &bytes)
    }
    fn try_read(&mut self, reg: u8, n: usize, inc: bool) -> Result<Vec<u8>, MockError> {
        let mut buf = vec![0u8; n];
        self.0
            .write_read(self.1, &[reg | if inc { 0x80 } else { 0 }], &mut buf)?;
        Ok(buf)
    }
}

fn mock(config: MockConfig) -> (Mock, VirtualClock) {
    let clock = VirtualClock::new(0);
    (MockL3gd20::new(config, clock.clone(), Ramp::new()), clock)
}

/// Runs `case` once over SPI and once over I2C, each on a fresh mock.
fn both(config: MockConfig, case: impl Fn(&mut dyn RawBus, &VirtualClock)) {
    let (m, clock) = mock(config.clone());
    case(&mut Spi(m), &clock);
    let (m, clock) = mock(config.clone());
    case(&mut I2cBus(m, config.i2c_address), &clock);
}

fn samples(bytes: &[u8]) -> Vec<[i16; 3]> {
    bytes
        .chunks_exact(6)
        .map(|c| {
            [
                i16::from_le_bytes([c[0], c[1]]),
                i16::from_le_bytes([c[2], c[3]]),
                i16::from_le_bytes([c[4], c[5]]),
            ]
        })
        .collect()
}

/// FIFO enabled in `mode` with watermark `wtm`, then powered at 95 Hz at t = 0.
fn start_fifo(bus: &mut dyn RawBus, mode: u8, wtm: u8) {
    bus.write(CTRL_REG5, FIFO_EN);
    bus.write(FIFO_CTRL_REG, mode | wtm);
    bus.write(CTRL_REG1, NORMAL_95HZ);
}

#[test]
fn reset_values_match_the_datasheet() {
    both(MockConfig::default(), |bus, _| {
        assert_eq!(bus.read(WHO_AM_I), 0xD4);
        assert_eq!(
            bus.burst(CTRL_REG1, 6),
            [0x07, 0, 0, 0, 0, 0],
            "CTRL_REG1..5, REFERENCE"
        );
        assert_eq!(bus.read(FIFO_CTRL_REG), 0);
        assert_eq!(bus.read(FIFO_SRC_REG), SRC_EMPTY);
        assert_eq!(bus.read(STATUS_REG), 0);
        assert_eq!(bus.burst(INT1_CFG, 9), [0; 9]);
    });
}

#[test]
fn who_am_i_follows_the_part_and_the_override() {
    for (chip, id) in [
        (ChipModel::L3gd20, 0xD4),
        (ChipModel::L3gd20h, 0xD7),
        (ChipModel::L3g4200d, 0xD3),
    ] {
        both(
            MockConfig {
                chip,
                ..MockConfig::default()
            },
            |bus, _| {
                assert_eq!(bus.read(WHO_AM_I), id);
            },
        );
    }
    let wrong = MockConfig {
        who_am_i: Some(0x42),
        ..MockConfig::default()
    };
    both(wrong, |bus, _| assert_eq!(bus.read(WHO_AM_I), 0x42));
}

#[test]
fn read_only_and_reserved_registers_ignore_writes() {
    both(MockConfig::default(), |bus, _| {
        for reg in [
            WHO_AM_I,
            OUT_TEMP,
            STATUS_REG,
            OUT_X_L,
            FIFO_SRC_REG,
            0x31,
            0x00,
            0x3F,
        ] {
            bus.write(reg, 0x5A);
        }
        assert_eq!(bus.read(WHO_AM_I), 0xD4);
        assert_eq!(bus.read(FIFO_SRC_REG), SRC_EMPTY);
        for reg in [0x00, 0x10, 0x1F, 0x31, 0x39, 0x3F] {
            assert_eq!(bus.read(reg), 0, "reserved or unemulated 0x{reg:02x}");
        }
    });
}

#[test]
fn writable_registers_keep_what_is_written_including_bursts() {
    both(MockConfig::default(), |bus, _| {
        bus.try_write(CTRL_REG2, &[0x11, 0x22, 0x33, 0x04, 0x55], true)
            .unwrap();
        assert_eq!(bus.burst(CTRL_REG2, 5), [0x11, 0x22, 0x33, 0x04, 0x55]);
        bus.write(INT1_DURATION, 0x7F);
        assert_eq!(bus.read(INT1_DURATION), 0x7F);
        // BOOT (CTRL_REG5 bit 7) clears itself.
        bus.write(CTRL_REG5, 0x80 | FIFO_EN);
        assert_eq!(bus.read(CTRL_REG5), FIFO_EN);
        assert_eq!(bus.read(REFERENCE), 0x55);
    });
}

#[test]
fn power_down_and_sleep_produce_no_samples() {
    both(MockConfig::default(), |bus, clock| {
        bus.write(CTRL_REG5, FIFO_EN);
        bus.write(FIFO_CTRL_REG, FM_STREAM | 16);
        clock.advance_ns(1_000_000_000); // reset value: powered down
        assert_eq!(bus.read(FIFO_SRC_REG), SRC_EMPTY);
        assert_eq!(bus.read(STATUS_REG), 0);
        bus.write(CTRL_REG1, 0x08); // PD with no axis: sleep mode
        clock.advance_ns(1_000_000_000);
        assert_eq!(bus.read(FIFO_SRC_REG), SRC_EMPTY);
        bus.write(CTRL_REG1, NORMAL_95HZ);
        clock.advance_ns(P95_NS);
        assert_eq!(bus.read(FIFO_SRC_REG), 1);
        bus.write(CTRL_REG1, 0x07); // power down again
        clock.advance_ns(1_000_000_000);
        assert_eq!(bus.read(FIFO_SRC_REG), 1);
    });
}

#[test]
fn fifo_reaches_the_watermark_at_the_predicted_virtual_time() {
    both(MockConfig::default(), |bus, clock| {
        start_fifo(bus, FM_STREAM, 10);
        // Sample 10 at 95 Hz is due at 10/95 s = 105_263_157.9 ns.
        clock.set_ns(105_263_157);
        assert_eq!(bus.read(FIFO_SRC_REG), 9);
        clock.set_ns(105_263_158);
        assert_eq!(bus.read(FIFO_SRC_REG), SRC_WTM | 10);
        // Draining one level drops it below the watermark again.
        assert_eq!(samples(&bus.burst(OUT_X_L, 6)), [ramp(1)]);
        assert_eq!(bus.read(FIFO_SRC_REG), 9);
    });
}

#[test]
fn stream_mode_overrun_keeps_the_newest_32_and_sets_ovrn() {
    both(MockConfig::default(), |bus, clock| {
        start_fifo(bus, FM_STREAM, 16);
        clock.set_ns(40 * P95_NS);
        assert_eq!(bus.read(FIFO_SRC_REG), SRC_WTM | SRC_OVRN | 31);
        let got = samples(&bus.burst(OUT_X_L, 6 * 32));
        let want: Vec<_> = (9..=40).map(ramp).collect();
        assert_eq!(got, want, "samples 1..=8 were overwritten");
        assert_eq!(bus.read(FIFO_SRC_REG), SRC_EMPTY);
    });
}

#[test]
fn ovrn_clears_when_the_first_level_is_read() {
    both(MockConfig::default(), |bus, clock| {
        start_fifo(bus, FM_STREAM, 16);
        clock.set_ns(33 * P95_NS);
        assert_eq!(bus.read(FIFO_SRC_REG) & SRC_OVRN, SRC_OVRN);
        assert_eq!(samples(&bus.burst(OUT_X_L, 6)), [ramp(2)]);
        assert_eq!(bus.read(FIFO_SRC_REG), SRC_WTM | 31);
    });
}

#[test]
fn fifo_mode_stops_collecting_when_full_until_bypass() {
    both(MockConfig::default(), |bus, clock| {
        start_fifo(bus, FM_FIFO, 16);
        clock.set_ns(40 * P95_NS);
        assert_eq!(bus.read(FIFO_SRC_REG), SRC_WTM | SRC_OVRN | 31);
        assert_eq!(
            samples(&bus.burst(OUT_X_L, 6)),
            [ramp(1)],
            "the first 32 are kept"
        );
        clock.set_ns(50 * P95_NS);
        assert_eq!(
            bus.read(FIFO_SRC_REG),
            SRC_WTM | 31,
            "still stopped after a read"
        );
        let rest = samples(&bus.burst(OUT_X_L, 6 * 31));
        assert_eq!(rest, (2..=32).map(ramp).collect::<Vec<_>>());
        // Through bypass and back: collecting restarts with the next sample.
        bus.write(FIFO_CTRL_REG, FM_BYPASS | 16);
        bus.write(FIFO_CTRL_REG, FM_FIFO | 16);
        clock.set_ns(51 * P95_NS);
        assert_eq!(bus.read(FIFO_SRC_REG), 1);
        assert_eq!(samples(&bus.burst(OUT_X_L, 6)), [ramp(51)]);
    });
}

#[test]
fn passing_through_bypass_empties_the_fifo() {
    both(MockConfig::default(), |bus, clock| {
        start_fifo(bus, FM_STREAM, 16);
        clock.set_ns(5 * P95_NS);
        assert_eq!(bus.read(FIFO_SRC_REG), 5);
        bus.write(FIFO_CTRL_REG, FM_BYPASS);
        assert_eq!(bus.read(FIFO_SRC_REG), SRC_EMPTY);
        bus.write(FIFO_CTRL_REG, FM_STREAM);
        clock.set_ns(6 * P95_NS);
        assert_eq!(samples(&bus.burst(OUT_X_L, 6)), [ramp(6)]);
    });
}

#[test]
fn bypass_mode_shows_the_newest_sample_and_status_flags() {
    // FIFO_EN = 0, and FIFO_EN = 1 with bypass: both leave the FIFO out.
    for fifo_en in [0, FIFO_EN] {
        both(MockConfig::default(), |bus, clock| {
            bus.write(CTRL_REG5, fifo_en);
            bus.write(CTRL_REG1, NORMAL_95HZ);
            clock.set_ns(P95_NS);
            assert_eq!(bus.read(STATUS_REG), ZYXDA | 0x07);
            clock.set_ns(3 * P95_NS);
            assert_eq!(bus.read(STATUS_REG), ZYXOR | 0x70 | ZYXDA | 0x07);
            assert_eq!(samples(&bus.burst(OUT_X_L, 6)), [ramp(3)]);
            assert_eq!(bus.read(STATUS_REG), 0, "reading x, y, z clears DA and OR");
            assert_eq!(bus.read(FIFO_SRC_REG), SRC_EMPTY);
            assert_eq!(
                samples(&bus.burst(OUT_X_L, 6)),
                [ramp(3)],
                "no pop in bypass"
            );
        });
    }
}

#[test]
fn reading_one_axis_clears_only_its_flags() {
    both(MockConfig::default(), |bus, clock| {
        bus.write(CTRL_REG1, NORMAL_95HZ);
        clock.set_ns(P95_NS);
        bus.burst(OUT_X_L, 2);
        assert_eq!(
            bus.read(STATUS_REG),
            ZYXDA | 0x06,
            "XDA cleared, Y and Z left"
        );
    });
}

#[test]
fn out_temp_is_minus_one_digit_per_degree() {
    both(MockConfig::default(), |bus, clock| {
        bus.write(CTRL_REG1, NORMAL_95HZ);
        clock.set_ns(P95_NS);
        assert_eq!(bus.read(OUT_TEMP) as i8, -5, "30 degC with 25 degC at 0");
    });
}

#[test]
fn full_scale_selects_the_sensitivity() {
    both(MockConfig::default(), |bus, clock| {
        bus.write(CTRL_REG4, 0b01 << 4); // 500 dps: 17.5 mdps/digit
        bus.write(CTRL_REG1, NORMAL_95HZ);
        clock.set_ns(2 * P95_NS);
        // Sample 2 is 2, -2, 1002 counts at 8.75 mdps: half that at 17.5.
        assert_eq!(samples(&bus.burst(OUT_X_L, 6)), [[1, -1, 501]]);
    });
}

#[test]
fn ble_swaps_the_byte_order() {
    both(MockConfig::default(), |bus, clock| {
        bus.write(CTRL_REG4, 0x40);
        bus.write(CTRL_REG1, NORMAL_95HZ);
        clock.set_ns(P95_NS);
        // z = 1001 = 0x03E9: MSB first.
        assert_eq!(bus.burst(OUT_Z_L, 2), [0x03, 0xE9]);
    });
}

#[test]
fn a_disabled_axis_reads_zero() {
    both(MockConfig::default(), |bus, clock| {
        bus.write(CTRL_REG1, 0x0D); // PD, Z, X; Y off
        clock.set_ns(P95_NS);
        assert_eq!(samples(&bus.burst(OUT_X_L, 6)), [[1, 0, 1001]]);
    });
}

#[test]
fn auto_increment_rolls_over_the_outputs_only_with_the_fifo_enabled() {
    both(MockConfig::default(), |bus, clock| {
        start_fifo(bus, FM_STREAM, 16);
        clock.set_ns(3 * P95_NS);
        // 12 bytes from OUT_X_L: 0x28..0x2D twice, two levels popped.
        assert_eq!(samples(&bus.burst(OUT_X_L, 12)), [ramp(1), ramp(2)]);
        assert_eq!(bus.read(FIFO_SRC_REG), 1);
    });
    both(MockConfig::default(), |bus, clock| {
        bus.write(FIFO_CTRL_REG, 0x07);
        bus.write(CTRL_REG1, NORMAL_95HZ);
        clock.set_ns(P95_NS);
        // Without FIFO_EN: 0x2C, 0x2D, then FIFO_CTRL_REG, FIFO_SRC_REG, INT1_CFG.
        assert_eq!(bus.burst(OUT_Z_L, 5), [0xE9, 0x03, 0x07, SRC_EMPTY, 0]);
        // Past 0x3F the address wraps to 0x00: 17 bytes from 0x3F end at WHO_AM_I.
        let b = bus.burst(0x3F, 18);
        assert_eq!(b[16], 0xD4);
        assert_eq!(b[17], 0, "0x10 reserved");
    });
}

#[test]
fn without_auto_increment_a_multibyte_read_repeats_the_register() {
    both(MockConfig::default(), |bus, _| {
        assert_eq!(bus.try_read(WHO_AM_I, 3, false).unwrap(), [0xD4; 3]);
    });
}

#[test]
fn spi_transfer_forms_and_delays_work_like_write_then_read() {
    let (mut m, clock) = mock(MockConfig::default());
    let mut in_place = [0x80 | WHO_AM_I, 0];
    SpiDevice::transaction(&mut m, &mut [Operation::TransferInPlace(&mut in_place)]).unwrap();
    assert_eq!(in_place[1], 0xD4);
    SpiDevice::transaction(
        &mut m,
        &mut [
            Operation::Write(&[CTRL_REG1, NORMAL_95HZ]),
            Operation::DelayNs(10),
        ],
    )
    .unwrap();
    clock.set_ns(P95_NS);
    let mut rx = [0u8; 7];
    SpiDevice::transaction(
        &mut m,
        &mut [Operation::Transfer(&mut rx, &[0xC0 | OUT_X_L])],
    )
    .unwrap();
    assert_eq!(samples(&rx[1..]), [ramp(1)]);
}

#[test]
fn i2c_answers_only_its_own_address() {
    let config = MockConfig {
        i2c_address: 0x6A,
        ..MockConfig::default()
    };
    let (mut m, _) = mock(config);
    let mut b = [0u8];
    let e = m.write_read(0x6B, &[WHO_AM_I], &mut b).unwrap_err();
    assert_eq!(
        i2c::Error::kind(&e),
        i2c::ErrorKind::NoAcknowledge(i2c::NoAcknowledgeSource::Address)
    );
    m.write_read(0x6A, &[WHO_AM_I], &mut b).unwrap();
    assert_eq!(b[0], 0xD4);
    assert_eq!(m.handle().counters().address_nacks, 1);
}

#[test]
fn i2c_read_without_sub_address_continues_from_the_pointer() {
    let (mut m, _) = mock(MockConfig::default());
    let mut b = [0u8; 2];
    I2c::write(&mut m, 0x6B, &[0x80 | 0x0E]).unwrap();
    I2c::read(&mut m, 0x6B, &mut b).unwrap();
    assert_eq!(b, [0x00, 0xD4]);
}

#[test]
fn bus_error_rate_fails_transfers_without_side_effects() {
    let config = MockConfig {
        seed: 9,
        faults: Faults {
            bus_error_rate: 0.3,
            ..Faults::default()
        },
        ..MockConfig::default()
    };
    both(config, |bus, _| {
        let mut failed = 0;
        for _ in 0..200 {
            match bus.try_write(CTRL_REG2, &[0x29], false) {
                Ok(()) => {}
                Err(e) => {
                    assert_eq!(e, MockError::Injected);
                    failed += 1;
                }
            }
        }
        assert!(
            (30..90).contains(&failed),
            "{failed} of 200 failed at p = 0.3"
        );
    });
    // A failed write changes nothing.
    let (m, _) = mock(MockConfig::default());
    let h = m.handle();
    let mut bus = Spi(m);
    h.fail_next(1);
    assert_eq!(
        bus.try_write(CTRL_REG2, &[0x29], false),
        Err(MockError::Injected)
    );
    assert_eq!(bus.read(CTRL_REG2), 0);
    let c = h.counters();
    assert_eq!((c.transfers, c.failed, c.injected_errors), (2, 1, 1));
}

#[test]
fn a_burst_fails_exactly_the_next_n_transfers() {
    let (m, _) = mock(MockConfig::default());
    let h = m.handle();
    let mut bus = I2cBus(m, 0x6B);
    h.fail_next(3);
    let results: Vec<bool> = (0..5)
        .map(|_| bus.try_read(WHO_AM_I, 1, false).is_ok())
        .collect();
    assert_eq!(results, [false, false, false, true, true]);
    let e = MockError::Injected;
    assert_eq!(i2c::Error::kind(&e), i2c::ErrorKind::Bus);
    assert_eq!(spi::Error::kind(&e), spi::ErrorKind::Other);
}

#[test]
fn disconnect_after_n_transfers_until_reconnect_power_cycles_the_chip() {
    let (m, clock) = mock(MockConfig::default());
    let h = m.handle();
    let mut bus = Spi(m);
    start_fifo(&mut bus, FM_STREAM, 16); // 3 transfers
    h.disconnect_after(2, None);
    clock.set_ns(5 * P95_NS);
    assert_eq!(bus.read(FIFO_SRC_REG), 5);
    assert_eq!(bus.read(CTRL_REG1), NORMAL_95HZ);
    for _ in 0..4 {
        assert_eq!(
            bus.try_read(WHO_AM_I, 1, false),
            Err(MockError::Disconnected)
        );
    }
    assert!(!h.is_connected());
    h.reconnect();
    assert!(h.is_connected());
    // Back at reset values, powered down, FIFO gone.
    assert_eq!(bus.read(CTRL_REG1), 0x07);
    assert_eq!(bus.read(CTRL_REG5), 0);
    assert_eq!(bus.read(FIFO_SRC_REG), SRC_EMPTY);
    clock.set_ns(100 * P95_NS);
    assert_eq!(bus.read(STATUS_REG), 0);
    let c = h.counters();
    assert_eq!((c.disconnected, c.power_cycles), (4, 1));
}

#[test]
fn disconnect_for_m_transfers_comes_back_by_itself() {
    let config = MockConfig {
        faults: Faults {
            disconnect_after: Some(1),
            disconnect_for: Some(2),
            ..Faults::default()
        },
        ..MockConfig::default()
    };
    let (m, _) = mock(config);
    let h = m.handle();
    let mut bus = I2cBus(m, 0x6B);
    bus.write(CTRL_REG2, 0x25);
    let e = bus.try_read(CTRL_REG2, 1, false).unwrap_err();
    assert_eq!(
        i2c::Error::kind(&e),
        i2c::ErrorKind::NoAcknowledge(i2c::NoAcknowledgeSource::Address),
        "an absent i2c device does not acknowledge"
    );
    assert!(bus.try_read(CTRL_REG2, 1, false).is_err());
    assert_eq!(bus.read(CTRL_REG2), 0, "power-cycled to reset values");
    assert_eq!(h.counters().power_cycles, 1);
}

#[test]
fn who_am_i_can_go_wrong_at_run_time() {
    let (m, _) = mock(MockConfig::default());
    let h = m.handle();
    let mut bus = Spi(m);
    assert_eq!(bus.read(WHO_AM_I), 0xD4);
    h.set_who_am_i(0xFF);
    assert_eq!(bus.read(WHO_AM_I), 0xFF);
}

#[test]
fn stuck_output_freezes_the_registers_while_the_fifo_keeps_filling() {
    let (m, clock) = mock(MockConfig::default());
    let h = m.handle();
    let mut bus = Spi(m);
    start_fifo(&mut bus, FM_STREAM, 16);
    clock.set_ns(2 * P95_NS);
    assert_eq!(bus.read(FIFO_SRC_REG), 2);
    h.set_stuck_output(Some([7, 7, 7]));
    clock.set_ns(6 * P95_NS);
    assert_eq!(bus.read(FIFO_SRC_REG), 6);
    let got = samples(&bus.burst(OUT_X_L, 36));
    assert_eq!(got, [ramp(1), ramp(2), [7; 3], [7; 3], [7; 3], [7; 3]]);
    h.set_stuck_output(None);
    clock.set_ns(7 * P95_NS);
    assert_eq!(
        samples(&bus.burst(OUT_X_L, 6)),
        [ramp(7)],
        "the source kept running"
    );
    assert_eq!(h.counters().samples, 7);
}

#[test]
fn counters_count_samples_and_fifo_losses() {
    let (m, clock) = mock(MockConfig::default());
    let h = m.handle();
    let mut bus = Spi(m);
    start_fifo(&mut bus, FM_STREAM, 16);
    clock.set_ns(40 * P95_NS);
    bus.read(FIFO_SRC_REG);
    let c = h.counters();
    assert_eq!((c.samples, c.fifo_lost, c.transfers), (40, 8, 4));
}

#[test]
fn the_oscillator_error_changes_the_real_rate() {
    let config = MockConfig {
        odr_error_ppm: 20_000, // 2 %: 96.9 Hz
        ..MockConfig::default()
    };
    let (m, clock) = mock(config);
    let h = m.handle();
    let mut bus = Spi(m);
    bus.write(CTRL_REG1, NORMAL_95HZ);
    clock.set_ns(10_000_000_000);
    bus.read(STATUS_REG);
    assert_eq!(h.counters().samples, 969);
}

#[test]
fn the_mock_is_send_and_runs_on_the_monotonic_clock() {
    fn assert_send<T: Send>(_: &T) {}
    let mut m = MockL3gd20::new(
        MockConfig::default(),
        MonotonicClock,
        SimpleRobot::new(YawProfile::still()),
    );
    assert_send(&m);
    let mut b = [0u8];
    m.write_read(0x6B, &[WHO_AM_I], &mut b).unwrap();
    assert_eq!(b[0], 0xD4);
}
