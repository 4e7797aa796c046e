//! Acquisition over embedded-hal-mock: the exact bus traffic of start-up and
//! of a few cycles, and what the samples carry. Register addresses are
//! written again from the datasheet (table 17).

use embedded_hal_mock::eh1::i2c::{Mock, Transaction as T};
use l3gd20::{L3gd20, SlaveAddr};
use l3gd20d::acquire::{Acquirer, AcquirerSettings, Stamped, ring};
use l3gd20d::clock::{Clock, VirtualClock};
use l3gd20d::sample::Flags;

const ADDR: u8 = 0x6B;
const AUTO_INC: u8 = 0x80;
const WHO_AM_I: u8 = 0x0F;
const CTRL_REG1: u8 = 0x20;
const CTRL_REG3: u8 = 0x22;
const CTRL_REG4: u8 = 0x23;
const CTRL_REG5: u8 = 0x24;
const OUT_TEMP: u8 = 0x26;
const OUT_X_L: u8 = 0x28;
const FIFO_CTRL_REG: u8 = 0x2E;
const FIFO_SRC_REG: u8 = 0x2F;

fn startup(who: u8) -> Vec<T> {
    vec![
        T::write_read(ADDR, vec![WHO_AM_I], vec![who]),
        T::write(ADDR, vec![CTRL_REG4, 0x80]),
        T::write(ADDR, vec![CTRL_REG3, 0x04]),
        T::write(ADDR, vec![FIFO_CTRL_REG, 0x10]),
        T::write(ADDR, vec![CTRL_REG5, 0x40]),
        T::write(ADDR, vec![FIFO_CTRL_REG, 0x50]),
        T::write(ADDR, vec![CTRL_REG1, 0x0F]),
    ]
}

fn samples(first: i16, n: usize) -> Vec<u8> {
    (0..n as i16)
        .flat_map(|i| {
            let v = first + i;
            [v.to_le_bytes(), (-v).to_le_bytes(), (2 * v).to_le_bytes()].concat()
        })
        .collect()
}

#[test]
fn a_cycle_is_fifo_src_one_burst_and_a_temperature_read_per_second() {
    let mut e = startup(0xD4);
    // t = 1 s: 16 samples, temperature read (first cycle).
    e.push(T::write_read(ADDR, vec![FIFO_SRC_REG], vec![0x90]));
    e.push(T::write_read(
        ADDR,
        vec![AUTO_INC | OUT_X_L],
        samples(100, 16),
    ));
    e.push(T::write_read(ADDR, vec![OUT_TEMP], vec![0x14]));
    // t = 1.168 s: 16 more, no temperature read (less than 1 s later).
    e.push(T::write_read(ADDR, vec![FIFO_SRC_REG], vec![0x90]));
    e.push(T::write_read(
        ADDR,
        vec![AUTO_INC | OUT_X_L],
        samples(116, 16),
    ));
    let clock = VirtualClock::new(1_000_000_000);
    let drv = L3gd20::new_with_i2c(Mock::new(&e), SlaveAddr::Default);
    let mut a = Acquirer::new(drv, clock.clone(), AcquirerSettings::default());
    let (mut p, mut c) = ring(64);
    a.step(&mut p).unwrap();
    clock.advance_ns(168_000_000);
    a.step(&mut p).unwrap();

    let got: Vec<Stamped> = std::iter::from_fn(|| c.pop()).collect();
    assert_eq!(got.len(), 32);
    for (i, s) in got.iter().enumerate() {
        let v = 100 + i as i16;
        assert_eq!(s.raw, [v, -v, 2 * v]);
        assert_eq!(s.temp_raw, 20);
        assert!(s.flags.is_empty());
    }
    assert_eq!(got[15].t_ns, 1_000_000_000);
    assert_eq!(got[31].t_ns, clock.now_ns());
    assert!(got.windows(2).all(|w| w[0].t_ns < w[1].t_ns));
    let snap = a.counters().snapshot();
    assert_eq!((snap.samples, snap.batches, snap.overruns), (32, 2, 0));
    a.into_driver().destroy().done();
}

#[test]
fn overrun_over_the_bus_flags_gap_and_counts() {
    let mut e = startup(0xD7);
    // WTM | OVRN | FSS = 31: a full FIFO.
    e.push(T::write_read(ADDR, vec![FIFO_SRC_REG], vec![0xDF]));
    e.push(T::write_read(
        ADDR,
        vec![AUTO_INC | OUT_X_L],
        samples(0, 32),
    ));
    e.push(T::write_read(ADDR, vec![OUT_TEMP], vec![0xFE]));
    let drv = L3gd20::new_with_i2c(Mock::new(&e), SlaveAddr::Default);
    let mut a = Acquirer::new(
        drv,
        VirtualClock::new(1_000_000_000),
        AcquirerSettings::default(),
    );
    let mut out = Vec::new();
    let r = a.step(&mut out).unwrap();
    assert_eq!((r.count, r.overrun), (32, true));
    assert_eq!(out[0].flags, Flags::GAP);
    assert!(
        out[1..]
            .iter()
            .all(|s| s.flags.is_empty() && s.temp_raw == -2)
    );
    // An L3GD20H: 100 Hz nominal, so the batch spans 31 periods of 10 ms.
    assert_eq!(a.nominal_odr_hz(), 100.0);
    assert_eq!(out[31].t_ns, 1_000_000_000);
    assert_eq!(out[0].t_ns, 1_000_000_000 - 310_000_000);
    assert_eq!(a.counters().snapshot().overruns, 1);
    a.into_driver().destroy().done();
}
