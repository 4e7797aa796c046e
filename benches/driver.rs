//! Driver FIFO burst decode: a full FIFO (32 samples, 192 bytes) decoded by
//! `decode_fifo`, and the whole `L3gd20::read_fifo` (FIFO_SRC read, burst,
//! decode) over an in-memory bus; then one acquisition step (`Acquirer::step`:
//! drain, stamp, push) against the register-level mock device on a virtual
//! clock, which is what the daemon's acquisition thread does under `--mock`
//! (it includes the mock's robot simulation, which real hardware does not
//! cost).
//!
//! `cargo bench --bench driver`

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use l3gd20::register::{FIFO_DEPTH, FifoSrcReg};
use l3gd20::{Interface, L3gd20, OdrCode, Settings, decode_fifo};
use l3gd20d::acquire::{Acquirer, AcquirerSettings, Stamped};
use l3gd20d::backend::mock::{MockConfig, MockL3gd20};
use l3gd20d::clock::VirtualClock;
use l3gd20d::sim::{ProfileKind, SimSource, SimSpec};

/// A bus whose FIFO always holds `level` samples of fixed bytes.
struct MemoryBus {
    fifo_src: u8,
    bytes: [u8; 6 * FIFO_DEPTH],
}

impl Interface for MemoryBus {
    type Error = std::convert::Infallible;
    fn write_register(&mut self, _: u8, _: u8) -> Result<(), Self::Error> {
        Ok(())
    }
    fn read_register(&mut self, reg: u8) -> Result<u8, Self::Error> {
        Ok(if reg == FifoSrcReg::ADDR {
            self.fifo_src
        } else {
            0
        })
    }
    fn read_registers(&mut self, _: u8, buf: &mut [u8]) -> Result<(), Self::Error> {
        buf.copy_from_slice(&self.bytes[..buf.len()]);
        Ok(())
    }
}

fn bytes() -> [u8; 6 * FIFO_DEPTH] {
    let mut b = [0u8; 6 * FIFO_DEPTH];
    for (i, x) in b.iter_mut().enumerate() {
        *x = (i as u8).wrapping_mul(37).wrapping_add(11);
    }
    b
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("driver_fifo_burst");
    g.throughput(Throughput::Elements(FIFO_DEPTH as u64));
    g.measurement_time(Duration::from_secs(3));

    let raw = bytes();
    g.bench_function("decode_fifo_32", |b| {
        let mut out = [[0i16; 3]; FIFO_DEPTH];
        b.iter(|| decode_fifo(black_box(&raw), black_box(FIFO_DEPTH), &mut out))
    });

    // OVRN set: the level reads as the full 32.
    let mut drv = L3gd20::new(MemoryBus {
        fifo_src: FifoSrcReg::OVRN | FifoSrcReg::WTM,
        bytes: raw,
    });
    g.bench_function("read_fifo_32_memory_bus", |b| {
        let mut out = [[0i16; 3]; FIFO_DEPTH];
        b.iter(|| drv.read_fifo(black_box(&mut out)).unwrap())
    });
    g.finish();

    // One acquisition step of 8 samples (the default watermark) at 760 Hz
    // against the mock: the virtual clock moves 8 periods per step.
    let mut g = c.benchmark_group("acquire_step_mock_760hz");
    let batch = 8u64;
    g.throughput(Throughput::Elements(batch));
    g.measurement_time(Duration::from_secs(3));
    let mut spec = SimSpec::new(ProfileKind::Room, 1);
    spec.odr_hz = 760.0;
    let clock = VirtualClock::new(0);
    let dev = MockL3gd20::new(MockConfig::default(), clock.clone(), SimSource::new(&spec));
    let settings = Settings {
        odr: OdrCode::DR3,
        fifo_watermark: batch as u8,
        ..Settings::default()
    };
    let cfg = AcquirerSettings {
        chip: settings,
        ..AcquirerSettings::default()
    };
    let mut acq = Acquirer::new(L3gd20::new_with_spi(dev), clock.clone(), cfg);
    acq.init().unwrap();
    let period_ns = 1e9 / 760.0;
    let mut sink: Vec<Stamped> = Vec::with_capacity(64);
    g.bench_function("step_8_samples", |b| {
        b.iter(|| {
            clock.advance_ns((batch as f64 * period_ns) as u64);
            sink.clear();
            acq.step(&mut sink).unwrap()
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
