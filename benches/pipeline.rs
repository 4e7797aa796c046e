//! Pipeline throughput on one core, no I/O (docs/architecture.md section 6: >= 16 M
//! samples/s). The input is a simulated 30-minute cleaning run in a room
//! (`crate::sim`, profile `room`, 95 Hz, the realistic noise model),
//! generated before any timing; the default config; then one variant per
//! stage switched off, to show what each stage costs.
//!
//! `cargo bench --bench pipeline`

mod common;
use common::best_of;
use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use l3gd20d::config::Config;
use l3gd20d::pipeline::{DeviceInfo, Pipeline, PipelineConfig, PipelineInit};
use l3gd20d::replay::record_to_sample;
use l3gd20d::sample::Sample;
use l3gd20d::sim::{ProfileKind, SimSpec, simulate_records};

fn input() -> (Vec<Sample>, DeviceInfo) {
    let spec = SimSpec::new(ProfileKind::Room, 1);
    let device = DeviceInfo {
        sensitivity_dps: spec.sensitivity_dps(),
        odr_hz: spec.odr_hz,
    };
    let samples = simulate_records(&spec)
        .map(|r| record_to_sample(&r))
        .collect();
    (samples, device)
}

/// Runs a fresh pipeline over every sample; returns a value that depends on
/// every output so nothing is optimised away.
fn run(config: &PipelineConfig, device: &DeviceInfo, samples: &[Sample]) -> f64 {
    let mut p = Pipeline::new(config.clone(), device.clone(), PipelineInit::default());
    let mut acc = 0.0;
    for s in samples {
        let out = p.push(black_box(s));
        acc += out.heading_deg + f64::from(out.flags.bits());
    }
    acc
}

/// The default config with one stage switched off.
fn variants() -> Vec<(&'static str, PipelineConfig)> {
    let base = Config::default().pipeline;
    let off = |f: fn(&mut PipelineConfig)| {
        let mut c = base.clone();
        f(&mut c);
        c
    };
    vec![
        ("default", base.clone()),
        ("no_stillness", off(|c| c.stillness.enabled = false)),
        ("no_inclination", off(|c| c.inclination.enabled = false)),
        ("no_vibration", off(|c| c.vibration.enabled = false)),
        ("no_motion_bias", off(|c| c.motion_bias.enabled = false)),
        ("no_temperature", off(|c| c.temperature.enabled = false)),
        ("no_kalman", off(|c| c.kalman.enabled = false)),
        ("no_hde", off(|c| c.hde.enabled = false)),
        ("no_fault", off(|c| c.fault.enabled = false)),
    ]
}

fn bench(c: &mut Criterion) {
    let t = Instant::now();
    let (samples, device) = input();
    let n = samples.len() as f64;
    println!(
        "input: simulated room run, {} samples at {} Hz ({:.1} min), generated in {:.2} s (not timed)",
        samples.len(),
        device.odr_hz,
        n / device.odr_hz / 60.0,
        t.elapsed().as_secs_f64()
    );
    // Interleaved rounds, best per variant: on a shared machine the load
    // drifts, and the minimum CPU time is the least disturbed run.
    let variants = variants();
    let mut best = vec![(Duration::MAX, Duration::MAX); variants.len()];
    for _round in 0..4 {
        for (i, (_, cfg)) in variants.iter().enumerate() {
            let (wall, cpu) = best_of(5, || {
                black_box(run(cfg, &device, &samples));
            });
            best[i].0 = best[i].0.min(wall);
            best[i].1 = best[i].1.min(cpu);
        }
    }
    for ((name, _), (wall, cpu)) in variants.iter().zip(&best) {
        println!(
            "pipeline {name:>15}: {:6.2} M samples/s cpu ({:6.2} M/s wall), {:5.1} ns/sample (target >= 16 M/s)",
            n / cpu.as_secs_f64() / 1e6,
            n / wall.as_secs_f64() / 1e6,
            cpu.as_secs_f64() * 1e9 / n,
        );
    }

    let mut g = c.benchmark_group("pipeline_room_95hz");
    g.throughput(Throughput::Elements(samples.len() as u64));
    g.sample_size(10).measurement_time(Duration::from_secs(5));
    for (name, cfg) in &variants {
        g.bench_function(*name, |b| b.iter(|| run(cfg, &device, &samples)));
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
