//! The real driver on the mock device, over SPI and over I2C: 10 virtual
//! seconds at every ODR of each part, drained at the watermark period, with
//! every sample count and value predicted.
//!
//! Counting: the mock starts a sample clock when the driver powers the chip
//! up (t = 0 here, the virtual clock never moves during `configure`); sample
//! k is taken at k / odr_real, so by t = 10 s exactly floor(10 * odr_real)
//! samples exist, odr_real = odr * (1 + ppm e-6), computed in integers below.

use std::fmt::Debug;

use l3gd20::{Chip, Error, FifoMode, FullScale, Interface, L3gd20, OdrCode, Settings, SlaveAddr};
use l3gd20d::backend::mock::{
    ChipModel, MockConfig, MockError, MockL3gd20, SimpleRobot, YawProfile,
};
use l3gd20d::clock::VirtualClock;
use l3gd20d::signal::{SignalSource, SourceSample, rate_to_counts};

const RUN_NS: u64 = 10_000_000_000;
const WATERMARK: u8 = 16;

/// Sample n (1-based): x = n, y = -n, z = 1000 + n counts at 250 dps.
struct Ramp {
    n: i32,
}

impl SignalSource for Ramp {
    fn sample(&mut self, _t_s: f64) -> SourceSample {
        self.n += 1;
        let n = self.n as f64;
        let s = FullScale::Dps250.sensitivity_dps();
        SourceSample {
            rate_dps: [n * s, -n * s, (1000.0 + n) * s],
            temp_c: 25.0,
            truth_heading_deg: 0.0,
        }
    }
}

fn ramp(n: usize) -> [i16; 3] {
    let n = n as i16;
    [n, -n, 1000 + n]
}

/// floor(10 s * odr * (1 + ppm e-6)), exactly.
fn expected_count(odr_hz: u32, ppm: i32) -> usize {
    (RUN_NS as i128 * odr_hz as i128 * (1_000_000 + ppm as i128) / 1_000_000_000_000_000) as usize
}

fn settings(odr: u8, fs: FullScale) -> Settings {
    Settings {
        odr: OdrCode::new(odr).unwrap(),
        full_scale: fs,
        fifo_mode: FifoMode::Stream,
        fifo_watermark: WATERMARK,
        ..Settings::default()
    }
}

/// Probes, configures, then drains every watermark period for 10 virtual
/// seconds; returns every sample in order. Fails on any overrun.
fn drain<I: Interface>(
    drv: &mut L3gd20<I>,
    clock: &VirtualClock,
    chip: Chip,
    s: &Settings,
) -> Vec<[i16; 3]>
where
    I::Error: Debug,
{
    assert_eq!(drv.probe().unwrap(), chip);
    drv.configure(s).unwrap();
    let odr = drv.odr_hz().unwrap();
    let period_ns = (WATERMARK as f64 * 1e9 / odr).ceil() as u64;
    let mut got = Vec::new();
    let mut buf = [[0i16; 3]; 32];
    let mut t = 0;
    while t < RUN_NS {
        t = (t + period_ns).min(RUN_NS);
        clock.set_ns(t);
        let batch = drv.read_fifo(&mut buf).unwrap();
        assert!(!batch.overrun, "overrun at t = {t} ns");
        got.extend_from_slice(&buf[..batch.count]);
    }
    got
}

#[derive(Clone, Copy)]
enum Bus {
    Spi,
    I2c,
}

fn run_ramp(
    model: ChipModel,
    chip: Chip,
    bus: Bus,
    odr_code: u8,
    ppm: i32,
) -> (Vec<[i16; 3]>, u32) {
    let clock = VirtualClock::new(0);
    let config = MockConfig {
        chip: model,
        odr_error_ppm: ppm,
        ..MockConfig::default()
    };
    let mock = MockL3gd20::new(config, clock.clone(), Ramp { n: 0 });
    let s = settings(odr_code, FullScale::Dps250);
    let got = match bus {
        Bus::Spi => drain(&mut L3gd20::new_with_spi(mock), &clock, chip, &s),
        Bus::I2c => drain(
            &mut L3gd20::new_with_i2c(mock, SlaveAddr::Default),
            &clock,
            chip,
            &s,
        ),
    };
    (got, model.odr_table_hz()[odr_code as usize])
}

fn check_every_odr(model: ChipModel, chip: Chip, table: [u32; 4]) {
    for bus in [Bus::Spi, Bus::I2c] {
        for code in 0..4u8 {
            let name = match bus {
                Bus::Spi => "spi",
                Bus::I2c => "i2c",
            };
            let (got, odr) = run_ramp(model, chip, bus, code, 0);
            assert_eq!(odr, table[code as usize]);
            let n = expected_count(odr, 0);
            assert_eq!(n, 10 * odr as usize);
            assert_eq!(got.len(), n, "{chip} at {odr} Hz over {name}");
            let want: Vec<_> = (1..=n).map(ramp).collect();
            assert!(
                got == want,
                "{chip} at {odr} Hz over {name}: samples lost, repeated or reordered"
            );
        }
    }
}

#[test]
fn l3gd20_drains_exactly_ten_seconds_of_samples_at_every_odr_over_both_buses() {
    check_every_odr(ChipModel::L3gd20, Chip::L3gd20, [95, 190, 380, 760]);
}

#[test]
fn l3gd20h_drains_exactly_ten_seconds_of_samples_at_every_odr_over_both_buses() {
    check_every_odr(ChipModel::L3gd20h, Chip::L3gd20h, [100, 200, 400, 800]);
}

#[test]
fn l3g4200d_is_recognised_and_runs_at_its_own_table() {
    let (got, odr) = run_ramp(ChipModel::L3g4200d, Chip::L3g4200d, Bus::Spi, 0, 0);
    assert_eq!(odr, 100);
    assert_eq!(got.len(), 1000);
}

#[test]
fn an_oscillator_error_gives_the_real_rate_count_not_the_nominal_one() {
    for (bus, ppm) in [(Bus::Spi, 1_500), (Bus::I2c, -2_500)] {
        let (got, odr) = run_ramp(ChipModel::L3gd20, Chip::L3gd20, bus, 0, ppm);
        let n = expected_count(odr, ppm);
        assert_ne!(n, 950, "the test must distinguish the real rate");
        assert_eq!(got.len(), n);
        assert!(got == (1..=n).map(ramp).collect::<Vec<_>>());
    }
}

#[test]
fn a_turning_robot_reads_back_its_rate_and_bias_at_2000_dps() {
    // Still for 1 s, then 90 dps; bias 0.5/-0.25/1.5 dps; no noise.
    let bias = [0.5, -0.25, 1.5];
    let make = || SimpleRobot::new(YawProfile::still_then_turn(1.0, 90.0)).with_bias(bias);
    let s = settings(0, FullScale::Dps2000);
    let sens = FullScale::Dps2000.sensitivity_dps();
    let expect = |k: usize| {
        let t = k as f64 / 95.0;
        let z = if t < 1.0 { 0.0 } else { 90.0 } + bias[2];
        [
            rate_to_counts(bias[0], sens),
            rate_to_counts(bias[1], sens),
            rate_to_counts(z, sens),
        ]
    };
    for bus in [Bus::Spi, Bus::I2c] {
        let clock = VirtualClock::new(0);
        let mock = MockL3gd20::new(MockConfig::default(), clock.clone(), make());
        let got = match bus {
            Bus::Spi => drain(&mut L3gd20::new_with_spi(mock), &clock, Chip::L3gd20, &s),
            Bus::I2c => drain(
                &mut L3gd20::new_with_i2c(mock, SlaveAddr::Default),
                &clock,
                Chip::L3gd20,
                &s,
            ),
        };
        assert_eq!(got.len(), 950);
        assert!(got == (1..=950).map(expect).collect::<Vec<_>>());
        assert_eq!(got[0], [7, -4, 21]);
        assert_eq!(got[949], [7, -4, 1307]);
    }
}

#[test]
fn probe_reports_a_wrong_who_am_i_with_the_value_read() {
    let clock = VirtualClock::new(0);
    let config = MockConfig {
        who_am_i: Some(0x42),
        ..MockConfig::default()
    };
    let mut spi = L3gd20::new_with_spi(MockL3gd20::new(
        config.clone(),
        clock.clone(),
        Ramp { n: 0 },
    ));
    assert_eq!(spi.probe(), Err(Error::WrongDeviceId(0x42)));
    let mut i2c = L3gd20::new_with_i2c(
        MockL3gd20::new(config, clock.clone(), Ramp { n: 0 }),
        SlaveAddr::Default,
    );
    assert_eq!(i2c.probe(), Err(Error::WrongDeviceId(0x42)));

    // And when the part changes under a running driver.
    let mock = MockL3gd20::new(MockConfig::default(), clock, Ramp { n: 0 });
    let h = mock.handle();
    let mut drv = L3gd20::new_with_spi(mock);
    assert_eq!(drv.probe(), Ok(Chip::L3gd20));
    h.set_who_am_i(0x00);
    assert_eq!(drv.probe(), Err(Error::WrongDeviceId(0x00)));
}

#[test]
fn driver_errors_keep_the_mock_bus_error() {
    let clock = VirtualClock::new(0);
    let mock = MockL3gd20::new(MockConfig::default(), clock.clone(), Ramp { n: 0 });
    let h = mock.handle();
    let mut drv = L3gd20::new_with_i2c(mock, SlaveAddr::Default);
    h.fail_next(1);
    assert_eq!(drv.probe(), Err(Error::Comm(MockError::Injected)));
    h.disconnect();
    assert_eq!(drv.probe(), Err(Error::Comm(MockError::Disconnected)));
}

#[test]
fn the_driver_brings_a_power_cycled_chip_back_by_configuring_again() {
    let clock = VirtualClock::new(0);
    let mock = MockL3gd20::new(MockConfig::default(), clock.clone(), Ramp { n: 0 });
    let h = mock.handle();
    let mut drv = L3gd20::new_with_spi(mock);
    let s = settings(0, FullScale::Dps250);
    drv.probe().unwrap();
    drv.configure(&s).unwrap();
    let mut buf = [[0i16; 3]; 32];
    clock.set_ns(100_000_000);
    assert_eq!(drv.read_fifo(&mut buf).unwrap().count, 9);
    h.disconnect();
    assert!(drv.read_fifo(&mut buf).is_err());
    h.reconnect();
    clock.set_ns(200_000_000);
    assert_eq!(
        drv.read_fifo(&mut buf).unwrap().count,
        0,
        "reset: powered down"
    );
    drv.probe().unwrap();
    drv.configure(&s).unwrap(); // at t = 0.2 s
    clock.set_ns(300_000_000);
    let b = drv.read_fifo(&mut buf).unwrap();
    assert_eq!(b.count, 9);
    // The source was asked for 9 samples before and now continues.
    assert_eq!(buf[0], ramp(10));
}

#[test]
fn an_overrun_is_reported_when_polling_is_too_slow() {
    let clock = VirtualClock::new(0);
    let mock = MockL3gd20::new(MockConfig::default(), clock.clone(), Ramp { n: 0 });
    let h = mock.handle();
    let mut drv = L3gd20::new_with_spi(mock);
    drv.probe().unwrap();
    drv.configure(&settings(0, FullScale::Dps250)).unwrap();
    clock.set_ns(1_000_000_000); // 95 samples into a 32-level FIFO
    let mut buf = [[0i16; 3]; 32];
    let b = drv.read_fifo(&mut buf).unwrap();
    assert!(b.overrun);
    assert_eq!(b.count, 32);
    assert_eq!(buf[0], ramp(64));
    assert_eq!(buf[31], ramp(95));
    assert_eq!(h.counters().fifo_lost, 63);
}

#[test]
fn out_temp_reads_through_the_driver() {
    let clock = VirtualClock::new(0);
    let robot = SimpleRobot::new(YawProfile::still()).with_temperature(31.0);
    let mut drv =
        L3gd20::new_with_spi(MockL3gd20::new(MockConfig::default(), clock.clone(), robot));
    drv.probe().unwrap();
    drv.configure(&settings(0, FullScale::Dps250)).unwrap();
    clock.set_ns(20_000_000);
    assert_eq!(drv.read_temperature().unwrap(), -6);
}

#[test]
fn acquirer_on_the_mock_gets_every_sample_then_flags_gap_after_an_overrun() {
    use l3gd20d::acquire::{Acquirer, AcquirerSettings, Stamped};
    use l3gd20d::sample::Flags;

    let clock = VirtualClock::new(0);
    let mock = MockL3gd20::new(MockConfig::default(), clock.clone(), Ramp { n: 0 });
    let h = mock.handle();
    let cfg = AcquirerSettings {
        chip: settings(0, FullScale::Dps250),
        // The ramp never repeats, but keep the check out of a count test.
        repeated_samples: None,
        ..AcquirerSettings::default()
    };
    let mut acq = Acquirer::new(L3gd20::new_with_spi(mock), clock.clone(), cfg);
    let mut out: Vec<Stamped> = Vec::new();
    acq.step(&mut out).unwrap(); // probes and configures at t = 0
    let period_ns = (WATERMARK as f64 * 1e9 / 95.0).ceil() as u64;
    let mut t = 0;
    while t < RUN_NS {
        t = (t + period_ns).min(RUN_NS);
        clock.set_ns(t);
        assert!(!acq.step(&mut out).unwrap().overrun);
    }
    assert_eq!(out.len(), 950);
    assert!(
        out.iter()
            .enumerate()
            .all(|(i, s)| s.raw == ramp(i + 1) && s.flags.is_empty())
    );
    assert_eq!(
        out.last().unwrap().t_ns,
        RUN_NS,
        "the newest sample carries the read time"
    );

    // A one-second stall: 95 more samples into 32 levels.
    clock.set_ns(RUN_NS + 1_000_000_000);
    let r = acq.step(&mut out).unwrap();
    assert!(r.overrun);
    assert_eq!(r.count, 32);
    let batch = &out[950..];
    assert_eq!(batch[0].flags & Flags::GAP, Flags::GAP);
    assert!(batch[1..].iter().all(|s| !s.flags.contains(Flags::GAP)));
    assert!(batch.iter().zip(1014..=1045).all(|(s, n)| s.raw == ramp(n)));
    assert_eq!(h.counters().fifo_lost, 1045 - 950 - 32);
    assert_eq!(acq.counters().snapshot().overruns, 1);

    clock.set_ns(RUN_NS + 1_000_000_000 + period_ns);
    let r = acq.step(&mut out).unwrap();
    assert!(!r.overrun);
    assert!(out[982..].iter().all(|s| !s.flags.contains(Flags::GAP)));
    assert_eq!(out[982].raw, ramp(1046));
}
