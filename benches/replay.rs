//! Replay throughput, CSV in and CSV out (docs/architecture.md section 6: a 10-minute
//! 760 Hz recording in < 0.3 s). `cargo bench --bench replay`.

mod common;
use common::best_of;
use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::Path;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use l3gd20d::config::Config;
use l3gd20d::recording::{HeadingCsvWriter, Metadata, RecordingReader, RecordingWriter};
use l3gd20d::replay::{pipeline_for, replay_records};
use rand::{Rng, SeedableRng};

const ODR_HZ: f64 = 760.0;
const ROWS: u64 = 10 * 60 * 760;

/// A 10-minute 760 Hz recording: noisy counts around a bias, with turns.
fn write_recording(path: &Path) {
    let mut meta = Metadata::default();
    meta.set("odr_hz", 760);
    meta.set("fs_dps", 250);
    meta.set("source", "benches/replay.rs");
    let out = BufWriter::new(File::create(path).unwrap());
    let mut w = RecordingWriter::new(out, &meta, true).unwrap();
    let mut rng = rand_pcg::Pcg64::seed_from_u64(1);
    let mut truth = 0.0;
    for i in 0..ROWS {
        let t_ns = (i as f64 * 1e9 / ODR_HZ) as u64;
        let rate = if (i / 7600) % 2 == 1 { 90.0 } else { 0.0 };
        truth += rate / ODR_HZ;
        let n = |rng: &mut rand_pcg::Pcg64| rng.random_range(-40..=40);
        let raw = [
            20 + n(&mut rng),
            -15 + n(&mut rng),
            (rate / 8.75e-3) as i16 + 60 + n(&mut rng),
        ];
        w.write_ns(t_ns, raw, -((i / 100_000) as i8), Some(truth))
            .unwrap();
    }
    w.finish().unwrap();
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

fn bench(c: &mut Criterion) {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("760hz_10min.csv");
    write_recording(&input);
    let output = dir.path().join("heading.csv");
    let size = std::fs::metadata(&input).unwrap().len();

    // The headline figures: best of 5 runs, wall clock and thread CPU.
    let n = replay(&input, io::sink());
    assert_eq!(n, ROWS);
    let to_file = best_of(5, || {
        let f = File::create(&output).unwrap();
        replay(&input, BufWriter::with_capacity(1 << 18, f));
    });
    let to_sink = best_of(5, || {
        replay(&input, io::sink());
    });
    println!(
        "replay of {n} rows ({:.1} MB in): to a file {:.3} s wall / {:.3} s cpu; \
         to io::sink {:.3} s wall / {:.3} s cpu (target < 0.3 s)",
        size as f64 / 1e6,
        to_file.0.as_secs_f64(),
        to_file.1.as_secs_f64(),
        to_sink.0.as_secs_f64(),
        to_sink.1.as_secs_f64(),
    );

    let mut g = c.benchmark_group("replay_10min_760hz");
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
