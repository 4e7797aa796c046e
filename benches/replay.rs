//! Replay throughput, CSV in and CSV out (docs/architecture.md section 6), on
//! a realistic recording: the simulator's noisy seed test (`l3gd20d simulate
//! seed-test --odr 760`, 66 cycles: 10 minutes, about 451 000 rows with the
//! truth column), written by `l3gd20d::sim::write_recording` before any
//! timing. Prints rows/s and MB/s, and the parts on their own: the reader,
//! the pipeline (samples already in memory), the heading CSV writer; and
//! the replay on two or three threads (`replay_threaded`: reading ahead,
//! writing behind, both), wall and process CPU time (all threads).
//! `cargo bench --bench replay`.

mod common;
use common::{best_of, thread_cpu};
use std::fs::File;
use std::hint::black_box;
use std::io::{self, BufWriter, Write};
use std::path::Path;
use std::time::{Duration, Instant};

use criterion::{Criterion, criterion_group, criterion_main};
use l3gd20d::config::Config;
use l3gd20d::pipeline::{DeviceInfo, Pipeline, PipelineInit};
use l3gd20d::recording::{HeadingCsvWriter, RecordingReader};
use l3gd20d::replay::{
    Threads, device_info, pipeline_for, record_to_sample, replay_records, replay_threaded,
};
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

/// [`replay`] spread over threads as `threads` says.
fn replay_on<W: Write + Send>(path: &Path, out: W, threads: Threads) -> u64 {
    let config = Config::default();
    let mut reader = RecordingReader::open(path).unwrap();
    let mut pipeline = pipeline_for(&reader, &config.pipeline, None);
    let mut csv = HeadingCsvWriter::new(out).unwrap();
    let n = replay_threaded(&mut reader, &mut pipeline, threads, |_, h| csv.write(h)).unwrap();
    csv.finish().unwrap();
    n
}

/// CPU time of the whole process (every thread of a threaded replay).
fn process_cpu() -> Duration {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes into the timespec we own.
    unsafe { libc::clock_gettime(libc::CLOCK_PROCESS_CPUTIME_ID, &mut ts) };
    Duration::new(ts.tv_sec as u64, ts.tv_nsec as u32)
}

/// Runs `f` `runs` times; the best wall, the best process CPU time (every
/// thread) and the best CPU time of this thread (the pipeline's).
fn best_of_process(runs: u32, mut f: impl FnMut()) -> [Duration; 3] {
    let mut best = [Duration::MAX; 3];
    for _ in 0..runs {
        let (w, c, t) = (Instant::now(), process_cpu(), thread_cpu());
        f();
        let now = [w.elapsed(), process_cpu() - c, thread_cpu() - t];
        for (b, n) in best.iter_mut().zip(now) {
            *b = (*b).min(n);
        }
    }
    best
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

/// The machine's load average (1, 5, 15 min): the figures mean little
/// without it on a shared machine.
fn load() -> String {
    let l = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    l.split_whitespace().take(3).collect::<Vec<_>>().join(" ")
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
        "input: simulated seed test at 760 Hz, {rows} rows, {:.1} s, {mb_in:.1} MB in, {mb_out:.1} MB out; \
         {} CPUs, load average {}",
        rows as f64 / spec.real_odr_hz(),
        std::thread::available_parallelism().map_or(0, |n| n.get()),
        load(),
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

    // The same on threads: wall and process CPU (all threads), best of RUNS
    // each, the one-thread path again beside them (its CPU here is the
    // process's too), in interleaved rounds (the machine's load drifts).
    let ahead = Threads {
        write_behind: false,
        ..Threads::DEFAULT
    };
    let behind = Threads {
        read_ahead: false,
        ..Threads::DEFAULT
    };
    let both = Threads::DEFAULT;
    let chunks = |chunk_rows, channel_chunks| Threads {
        chunk_rows,
        channel_chunks,
        ..both
    };
    let variants: Vec<(String, Threads)> = vec![
        ("one thread".into(), Threads::ONE),
        ("read ahead (2 threads)".into(), ahead),
        ("write behind (2 threads)".into(), behind),
        ("both (3 threads)".into(), both),
        ("both, 1024-row chunks, 4 in flight".into(), chunks(1024, 4)),
        (
            "both, 16384-row chunks, 2 in flight".into(),
            chunks(16384, 2),
        ),
    ];
    let mut best = vec![[Duration::MAX; 3]; variants.len()];
    let rounds = 4;
    for _ in 0..rounds {
        for ((_, t), b) in variants.iter().zip(best.iter_mut()) {
            let now = best_of_process(3, || {
                let f = File::create(&output).unwrap();
                replay_on(&input, BufWriter::with_capacity(1 << 18, f), *t);
            });
            for (b, n) in b.iter_mut().zip(now) {
                *b = (*b).min(n);
            }
        }
    }
    println!(
        "replay to a file on threads, best of {} each in {rounds} interleaved rounds ({}-row chunks, \
         {} in flight per hand-over unless said; the default is both):",
        3 * rounds,
        Threads::DEFAULT.chunk_rows,
        Threads::DEFAULT.channel_chunks,
    );
    for ((what, _), [wall, cpu, main]) in variants.iter().zip(&best) {
        println!(
            "  {what}: {:.3} s wall, {:.3} s cpu (all threads; the pipeline's thread {:.3} s); \
             {:.2} M rows/s, {:.0} MB/s in (wall)",
            wall.as_secs_f64(),
            cpu.as_secs_f64(),
            main.as_secs_f64(),
            per_s(rows as f64, *wall) / 1e6,
            per_s(mb_in, *wall),
        );
    }

    println!("load average now {}", load());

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
    g.bench_function("csv_in_csv_out_file_threaded", |b| {
        b.iter(|| {
            replay_on(
                &input,
                BufWriter::with_capacity(1 << 18, File::create(&output).unwrap()),
                Threads::DEFAULT,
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
