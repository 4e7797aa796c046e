//! Issue 15, item 3: a unit whose bias in motion lies beyond the band every
//! zero-rate period is believed in (`zero_rate_max_dps`, 1.5 deg/s) is
//! still learnt online. The simulated robot's shift scales with the
//! vibration power (the rectification kind), so at the room's faster runs a
//! unit of 1.2-1.6 deg/s at the robot's level implies well beyond the band.
//! Refusing every such period left the motion bias unlearnt: the heading
//! went 110-180 deg off (and its std covered only 35-86 % of the samples).

mod common;

use l3gd20d::pipeline::{DeviceInfo, Pipeline, PipelineConfig, PipelineInit};
use l3gd20d::recording::Record;
use l3gd20d::sim::{ProfileKind, SimSpec, UnitParams, simulate_records};

struct Run {
    final_error_deg: f64,
    /// Share of the running samples (CALIBRATING clear) with
    /// |error| <= 3 std.
    coverage: f64,
}

/// A room run of `minutes` whose z shift at the robot's vibration is
/// `shift_dps` (vibration-power kind, the fan through the pauses).
fn room(unit_seed: u64, seed: u64, shift_dps: f64, minutes: f64) -> Run {
    let mut spec = SimSpec::new(ProfileKind::Room, seed);
    spec.unit = UnitParams::draw(unit_seed);
    spec.unit.rectification_z_dps = shift_dps;
    spec.unit.rectification_offset_dps = 0.0;
    spec.options.minutes = minutes;
    let device = DeviceInfo {
        sensitivity_dps: spec.sensitivity_dps(),
        odr_hz: spec.odr_hz,
    };
    let recs: Vec<Record> = simulate_records(&spec).collect();
    let mut p = Pipeline::new(PipelineConfig::default(), device, PipelineInit::default());
    let out = common::replay_against_truth(&mut p, &recs);
    Run {
        final_error_deg: out.final_error_deg,
        coverage: out.covered(),
    }
}

/// Each (unit, seed, shift) room run of `minutes` ends within 3 deg of the
/// truth, its std covering 99 % of the running samples.
fn learnt(cases: &[(u64, u64, f64)], minutes: f64) {
    for &(unit, seed, shift) in cases {
        let r = room(unit, seed, shift, minutes);
        assert!(
            r.final_error_deg.abs() < 3.0,
            "unit {unit}, seed {seed}, shift {shift}: final error {:.2} deg",
            r.final_error_deg
        );
        assert!(
            r.coverage >= 0.99,
            "unit {unit}, seed {seed}, shift {shift}: coverage {:.1} %",
            100.0 * r.coverage
        );
    }
}

#[test]
fn a_bias_in_motion_beyond_the_prior_is_learnt_and_the_motion_before_corrected() {
    // 2 deg/s at the robot's vibration: the fast first run of room seed 2
    // implies about 3 deg/s, beyond the prior's 3 standard deviations, and
    // drift elimination locked the heading 45 deg off (std 2.7 deg).
    learnt(&[(202, 2, -2.0), (101, 2, -2.0)], 30.0);
}

#[test]
fn a_bias_in_motion_beyond_the_band_is_learnt_from_the_fans_pauses() {
    learnt(&[(101, 9, -1.6), (55, 9, 1.2), (202, 4, -1.2)], 20.0);
}
