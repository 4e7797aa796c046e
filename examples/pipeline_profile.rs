//! The pipeline alone on realistic simulated data, for profiling and for
//! comparing two builds: runs the default pipeline over the simulator's
//! noisy seed test at 760 Hz (66 cycles, as `benches/replay.rs`) or the
//! 30-minute room run at 95 Hz (as `benches/pipeline.rs`), samples in
//! memory, and prints the best thread CPU time per sample, the motion
//! states seen and a hash of every output bit (equal hashes: the same
//! outputs, bit for bit).
//!
//! `cargo run --release --example pipeline_profile -- [seed|room] [RUNS]`;
//! under `valgrind --tool=callgrind
//! --toggle-collect='l3gd20d::pipeline::Pipeline::push'` with RUNS = 1 it
//! gives the instructions per sample, which the load of a shared machine
//! does not move.

use std::hint::black_box;

use l3gd20d::config::Config;
use l3gd20d::pipeline::{DeviceInfo, Pipeline, PipelineInit};
use l3gd20d::replay::record_to_sample;
use l3gd20d::sample::{HeadingOutput, Sample};
use l3gd20d::sim::{ProfileKind, SimSpec, default_bandwidth, simulate_records};

/// CPU time of this thread, seconds.
fn thread_cpu_s() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes into the timespec we own.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

fn spec(kind: &str) -> Result<SimSpec, String> {
    match kind {
        "seed" => {
            let mut s = SimSpec::new(ProfileKind::SeedTest, 1);
            s.odr_hz = 760.0;
            s.bandwidth_hz = default_bandwidth(760);
            s.options.cycles = 66;
            Ok(s)
        }
        "room" => Ok(SimSpec::new(ProfileKind::Room, 1)),
        other => Err(format!("unknown input {other:?}: seed or room")),
    }
}

/// FNV-1a over every field of the output.
fn hash(h: u64, o: &HeadingOutput) -> u64 {
    let fields = [
        o.t_s.to_bits(),
        o.heading_deg.to_bits(),
        o.yaw_rate_dps.to_bits(),
        o.bias_dps.to_bits(),
        o.heading_std_deg.to_bits(),
        o.temperature_c.to_bits(),
        o.vibration.to_bits(),
        u64::from(o.flags.bits()),
        o.motion_state as u64,
    ];
    fields
        .iter()
        .fold(h, |h, &v| (h ^ v).wrapping_mul(0x100_0000_01b3))
}

fn main() -> Result<(), String> {
    let args: Vec<String> = std::env::args().collect();
    let kind = args.get(1).map_or("seed", String::as_str);
    let runs: usize = match args.get(2) {
        Some(s) => s.parse().map_err(|e| format!("RUNS {s:?}: {e}"))?,
        None => 10,
    };
    let spec = spec(kind)?;
    let device = DeviceInfo {
        sensitivity_dps: spec.sensitivity_dps(),
        odr_hz: spec.odr_hz,
    };
    let samples: Vec<Sample> = simulate_records(&spec)
        .map(|r| record_to_sample(&r))
        .collect();
    let config = Config::default().pipeline;
    let mut states = [0usize; 4];
    let mut digest = 0xcbf2_9ce4_8422_2325;
    let mut best = f64::INFINITY;
    for run in 0..runs.max(1) {
        let mut p = Pipeline::new(config.clone(), device.clone(), PipelineInit::default());
        let t0 = thread_cpu_s();
        if run == 0 {
            for s in &samples {
                let o = p.push(black_box(s));
                states[o.motion_state as usize] += 1;
                digest = hash(digest, &o);
            }
        } else {
            for s in &samples {
                black_box(p.push(black_box(s)).heading_deg);
            }
        }
        best = best.min(thread_cpu_s() - t0);
    }
    let n = samples.len() as f64;
    println!(
        "{kind}: {} samples at {} Hz, best of {runs}: {best:.4} s cpu, {:.2} M samples/s, {:.1} ns/sample",
        samples.len(),
        spec.odr_hz,
        n / best / 1e6,
        best * 1e9 / n,
    );
    println!(
        "motion states (calibrating, still, straight, turning): {states:?}; output hash {digest:016x}"
    );
    Ok(())
}
