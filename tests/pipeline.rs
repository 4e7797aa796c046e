//! The pipeline end to end: real static recordings and short simulated runs.
//! Bounds are the docs/architecture.md section 6 targets where the run is the target's
//! own case, looser where the run is shortened to keep the test fast.

mod common;

use l3gd20d::pipeline::{DeviceInfo, Pipeline, PipelineConfig, PipelineInit};
use l3gd20d::recording::RecordingReader;
use l3gd20d::replay::record_to_sample;
use l3gd20d::sample::{Flags, HeadingOutput};
use l3gd20d::sim::profile::ProfileKind;
use l3gd20d::sim::{SimSpec, simulate_records};

/// The pipeline's output for a real recording; `None` where the recordings
/// are absent outside CI.
fn replay_file(name: &str) -> Option<Vec<HeadingOutput>> {
    let path = common::real_dir()?.join(name);
    let mut r = RecordingReader::open(&path).unwrap();
    let dev = DeviceInfo {
        sensitivity_dps: r.sensitivity_dps(),
        odr_hz: r.odr_hz(),
    };
    let mut p = Pipeline::new(PipelineConfig::default(), dev, PipelineInit::default());
    let mut out = Vec::new();
    while let Some(rec) = r.next_record().unwrap() {
        out.push(p.push(&record_to_sample(&rec)));
    }
    Some(out)
}

#[test]
fn real_static_recordings_hold_the_heading_within_a_hundredth_of_a_degree() {
    for name in [
        "mpu6050_static_2min_zup.csv",
        "mpu6050_static_2min_xup_remapped.csv",
        "mpu6050_static_2min_ydown_remapped.csv",
    ] {
        let Some(out) = replay_file(name) else { return };
        let worst = out.iter().map(|o| o.heading_deg.abs()).fold(0.0, f64::max);
        assert!(worst <= 0.01, "{name}: heading moved {worst} deg");
        let last = out.last().unwrap();
        assert!(
            !last.flags.intersects(Flags::CALIBRATING | Flags::DEGRADED),
            "{name}"
        );
    }
}

#[test]
fn a_recording_that_never_stands_still_still_gives_a_sensible_heading() {
    // Two hand turns, +720 deg expected (676 upstream): degraded, not stuck.
    let Some(out) = replay_file("mpu6050_rot_z_2x360ccw.csv") else {
        return;
    };
    let last = out.last().unwrap();
    assert!(!last.flags.contains(Flags::CALIBRATING));
    assert_eq!(last.flags & Flags::DEGRADED, Flags::DEGRADED);
    assert!(
        (last.heading_deg - 720.0).abs() < 60.0,
        "{}",
        last.heading_deg
    );
}

fn simulate(spec: &SimSpec) -> (f64, f64) {
    let mut recs = simulate_records(spec);
    let dev = DeviceInfo {
        sensitivity_dps: spec.sensitivity_dps(),
        odr_hz: spec.odr_hz,
    };
    let mut p = Pipeline::new(PipelineConfig::default(), dev, PipelineInit::default());
    let mut last = (0.0, 0.0);
    for rec in recs.by_ref() {
        let o = p.push(&record_to_sample(&rec));
        last = (o.heading_deg, rec.truth_heading_deg.unwrap());
    }
    last
}

#[test]
fn a_short_turntable_seed_test_ends_within_a_few_degrees() {
    // 6 cycles instead of 30, two units: the error is dominated by what a
    // pipeline cannot see without calibration (motors-on bias), so the bound
    // is loose; it catches a broken timebase, bias or integration.
    for unit in [3, 4] {
        let mut spec = SimSpec::new(ProfileKind::SeedTest, 11);
        spec.unit = l3gd20d::sim::noise::UnitParams::draw(unit);
        spec.on_turntable();
        spec.options.cycles = 6;
        let (h, truth) = simulate(&spec);
        assert!((h - truth).abs() < 3.0, "unit {unit}: {h} vs {truth}");
    }
}

#[test]
fn a_bump_during_start_up_does_not_end_in_a_wrong_heading() {
    let mut spec = SimSpec::new(ProfileKind::SeedTest, 12);
    spec.unit = l3gd20d::sim::noise::UnitParams::draw(5);
    spec.on_turntable();
    spec.options.cycles = 4;
    spec.options.bumps_s = vec![4.0];
    let (h, truth) = simulate(&spec);
    assert!((h - truth).abs() < 3.0, "{h} vs {truth}");
}
