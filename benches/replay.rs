//! Replay throughput, CSV in and CSV out (docs/architecture.md section 6), on
//! a realistic recording: the simulator's noisy seed test (`l3gd20d simulate
//! seed-test --odr 760`, 66 cycles: 10 minutes, about 451 000 rows with the
//! truth column), written by `l3gd20d::sim::write_recording` before any
//! timing. Prints rows/s and MB/s, and the parts on their own: the reader,
//! the pipeline (samples already in memory), the heading CSV writer.
//! `cargo bench --bench replay`.

mod common;
use common::best_of;
use std::fs::File;
use std::hint::black_box;
use std::io::{self, BufWriter, Write};
use std::path::Path;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use l3gd20d::config::Config;
use l3gd20d::pipeline::{DeviceInfo, Pipeline, PipelineInit};
use l3gd20d::recording::{HeadingCsvWriter, RecordingReader};
use l3gd20d::replay::{device_info, pipeline_for, record_to_sample, replay_records};
use l3gd20d::sample::{HeadingOutput, Sample};
use l3gd20d::sim::{ProfileKind, SimSpec, default_bandwidth, write_recording};

/// Runs of each headline figure; the best is printed (the machine is shared).
const RUNS: u32 = 7;

/// The seed test at 760 Hz: still 10 s, then 66 left/right cycles of 360
/// degrees at 90 dps (about 9.1 s each), the default unit (seed 1) with its
/// noise, bias instability, warm-up, tilt and the robot's vibration.
fn spec() -> SimSpec {
    let mut s = SimSpec::new(ProfileKind::SeedTest, 1);
    s.odr_hz = 760.0;
    s.bandwidth_hz = default_bandwidth(760);
    s.options.cycles = 66;
    s
}

fn replay<W: Write>(path: &Path, out: W) -> u64 {
    let config = Config::default();
    let mut reader = RecordingReader::open(path).unwrap();
    let mut pipeline = pipeline_for(&reader, &config.pipeline, None);
    let mut csv = HeadingCsvWriter::new(out).unwrap();
    let n = replay_records(&mut reader, &mut pipeline, |_, h| csv.write(h)).unwrap();
    csv.finish().unwrap();
    n
}

/// Counts bytes written (the output's size without keeping it).
#[derive(Default)]
struct Count(u64);

impl Write for Count {
    fn write(&mut self, b: &[u8]) -> io::Result<usize> {
        self.0 += b.len() as u64;
        Ok(b.len())
    }
    fn flush(&mut self) -> io::Result<()> {
        Ok(())
    }
}

fn per_s(n: f64, d: Duration) -> f64 {
    n / d.as_secs_f64()
}

fn bench(c: &mut Criterion) {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("seed_test_760hz_10min.csv");
    let spec = spec();
    let rows = write_recording(
        &spec,
        BufWriter::new(File::create(&input).unwrap()),
        |_, _| {},
    )
    .unwrap();
    let output = dir.path().join("heading.csv");
    let size = std::fs::metadata(&input).unwrap().len();
    let mb_in = size as f64 / 1e6;

    // Everything in memory, for the parts on their own.
    let mut reader = RecordingReader::open(&input).unwrap();
    let device: DeviceInfo = device_info(&reader);
    let samples: Vec<Sample> = reader
        .by_ref()
        .map(|r| record_to_sample(&r.unwrap()))
        .collect();
    let pipeline = || {
        Pipeline::new(
            Config::default().pipeline,
            device.clone(),
            PipelineInit::default(),
        )
    };
    let mut p = pipeline();
    let outputs: Vec<HeadingOutput> = samples.iter().map(|s| p.push(s)).collect();
    let mut count = Count::default();
    replay(&input, &mut count);
    let mb_out = count.0 as f64 / 1e6;
    assert_eq!(samples.len() as u64, rows);
    println!(
        "input: simulated seed test at 760 Hz, {rows} rows, {:.1} s, {mb_in:.1} MB in, {mb_out:.1} MB out",
        rows as f64 / spec.real_odr_hz(),
    );

    // The headline figures: best of RUNS, wall clock and thread CPU.
    let to_file = best_of(RUNS, || {
        let f = File::create(&output).unwrap();
        replay(&input, BufWriter::with_capacity(1 << 18, f));
    });
    let to_sink = best_of(RUNS, || {
        replay(&input, io::sink());
    });
    for (what, (wall, cpu)) in [("to a file", to_file), ("to io::sink", to_sink)] {
        println!(
            "replay {what}: {:.3} s wall / {:.3} s cpu; {:.2} M rows/s, {:.0} MB/s in (wall; target <= 0.1 s, >= 200 MB/s)",
            wall.as_secs_f64(),
            cpu.as_secs_f64(),
            per_s(rows as f64, wall) / 1e6,
            per_s(mb_in, wall),
        );
    }

    // The parts: reader alone, pipeline alone, writer alone (thread CPU).
    let read_only = best_of(RUNS, || {
        let mut r = RecordingReader::open(&input).unwrap();
        let mut acc = 0i64;
        for rec in r.by_ref() {
            acc += i64::from(rec.unwrap().raw[2]);
        }
        black_box(acc);
    });
    let pipeline_only = best_of(RUNS, || {
        let mut p = pipeline();
        let mut acc = 0.0;
        for s in &samples {
            acc += p.push(black_box(s)).heading_deg;
        }
        black_box(acc);
    });
    let write_only = best_of(RUNS, || {
        let mut w = HeadingCsvWriter::new(io::sink()).unwrap();
        for h in &outputs {
            w.write(black_box(h)).unwrap();
        }
        w.finish().unwrap();
    });
    println!(
        "reader alone: {:.3} s cpu, {:.0} MB/s, {:.2} M rows/s",
        read_only.1.as_secs_f64(),
        per_s(mb_in, read_only.1),
        per_s(rows as f64, read_only.1) / 1e6,
    );
    println!(
        "pipeline alone (samples in memory): {:.3} s cpu, {:.1} M samples/s, {:.1} ns/sample (target >= 16 M/s)",
        pipeline_only.1.as_secs_f64(),
        per_s(rows as f64, pipeline_only.1) / 1e6,
        pipeline_only.1.as_secs_f64() * 1e9 / rows as f64,
    );
    println!(
        "heading CSV writer alone: {:.3} s cpu, {:.0} MB/s out, {:.2} M rows/s",
        write_only.1.as_secs_f64(),
        per_s(mb_out, write_only.1),
        per_s(rows as f64, write_only.1) / 1e6,
    );

    let mut g = c.benchmark_group("replay_seed_test_760hz_10min");
    g.sample_size(10).measurement_time(Duration::from_secs(8));
    g.bench_function("csv_in_csv_out_file", |b| {
        b.iter(|| {
            replay(
                &input,
                BufWriter::with_capacity(1 << 18, File::create(&output).unwrap()),
            )
        })
    });
    g.bench_function("csv_in_csv_out_sink", |b| {
        b.iter(|| replay(&input, io::sink()))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
