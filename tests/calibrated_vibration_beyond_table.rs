//! Issue 15: a calibration table says nothing certain about vibrations its
//! recordings did not see. Counted as a std term that nothing learnt, that
//! ambiguity grew with every second moved there: the std reached hundreds
//! of degrees, drift elimination stopped pulling (it does not pull a
//! heading whose nearest direction is ambiguous), and the heading stayed
//! off and DEGRADED for the rest of the run. Now it is the online state's
//! prior (the vibration slope for a table of one level, a slope beyond the
//! span for one of more) and the zero-rate periods there learn it.
//!
//! Each case calibrates a simulated unit with `calibrate`'s fit and runs a
//! 30-minute room at another vibration level through the pipeline.

mod common;

use common::Replayed;
use l3gd20d::calib::{FitInput, FitOptions, fit};
use l3gd20d::pipeline::{Calibration, DeviceInfo, Pipeline, PipelineConfig, PipelineInit};
use l3gd20d::recording::Record;
use l3gd20d::sim::{ProfileKind, SimSpec, UnitParams, simulate_records};

/// A robot unit whose z bias in motion is `shift_dps` at the simulator's
/// vibration and scales with the vibration power, the fan through pauses.
fn spec(kind: ProfileKind, unit_seed: u64, seed: u64, shift_dps: f64) -> SimSpec {
    let mut s = SimSpec::new(kind, seed);
    s.unit = UnitParams::draw(unit_seed);
    s.unit.rectification_z_dps = shift_dps;
    s.unit.rectification_offset_dps = 0.0;
    s
}

fn device(s: &SimSpec) -> DeviceInfo {
    DeviceInfo {
        sensitivity_dps: s.sensitivity_dps(),
        odr_hz: s.odr_hz,
    }
}

fn input(s: &SimSpec, name: &str) -> FitInput {
    FitInput {
        name: name.into(),
        sensitivity_dps: s.sensitivity_dps(),
        records: simulate_records(s).collect(),
        expected_net_rotation_deg: None,
    }
}

/// Calibrates on a spin at the robot's vibration and a paper test at
/// `test_vibration_dps` (the README's procedure at 2.0: a table of two
/// levels; at the robot's own level: one).
fn calibrate(unit_seed: u64, shift_dps: f64, test_vibration_dps: f64) -> Calibration {
    let mut spin = spec(ProfileKind::Spin, unit_seed, 10_001, shift_dps);
    spin.options.both_ways = true;
    let mut test = spec(ProfileKind::SeedTest, unit_seed, 20_001, shift_dps);
    test.vibration_dps = test_vibration_dps;
    let inputs = [input(&spin, "spin"), input(&test, "seed test")];
    fit(&inputs, &FitOptions::default())
        .expect("the simulated recordings calibrate")
        .calibration()
}

/// A 30-minute room run at `vibration_dps` with the calibration.
fn room(unit_seed: u64, shift_dps: f64, vibration_dps: f64, cal: &Calibration) -> Replayed {
    let mut s = spec(ProfileKind::Room, unit_seed, 1, shift_dps);
    s.vibration_dps = vibration_dps;
    let recs: Vec<Record> = simulate_records(&s).collect();
    let init = PipelineInit {
        calibration: cal.clone(),
        ..PipelineInit::default()
    };
    let mut p = Pipeline::new(PipelineConfig::default(), device(&s), init);
    common::replay_against_truth(&mut p, &recs)
}

fn check(what: &str, r: &Replayed) {
    eprintln!(
        "{what}: final error {:.2} deg, std {:.2}, coverage {:.1} %, DEGRADED {:.1} %",
        r.final_error_deg,
        r.final_std_deg,
        100.0 * r.covered(),
        100.0 * r.degraded()
    );
    assert!(
        r.final_error_deg.abs() < 3.0,
        "{what}: final error {:.2} deg",
        r.final_error_deg
    );
    assert!(
        r.final_std_deg < 3.0,
        "{what}: final std {:.1} deg",
        r.final_std_deg
    );
    assert!(
        r.covered() >= 0.99,
        "{what}: coverage {:.1} %",
        100.0 * r.covered()
    );
    assert!(
        r.degraded() < 0.05,
        "{what}: DEGRADED on {:.1} % of the run",
        100.0 * r.degraded()
    );
}

#[test]
fn a_room_that_vibrates_beyond_a_two_level_tables_span_is_learnt_not_given_up() {
    // The README's procedure; the room at 1.5 times the simulator's
    // vibration amplitude (2.25 times its power, beyond the spin's level).
    // Before, the +0.63 runs ended 20 / 21 deg off with a std of 420-440
    // deg, DEGRADED 95 % of the run. Not yet met (issue 15's note): a unit
    // of -1 deg/s here (55) ends 5 deg off covered at 24 %, and at twice
    // the amplitude (4 times the power) some runs stay DEGRADED.
    for (unit, shift) in [(101, -0.63), (101, 0.63), (202, -0.63), (202, 0.63)] {
        let cal = calibrate(unit, shift, 2.0);
        assert!(cal.motion_bias.len() >= 2, "a table of two levels");
        let r = room(unit, shift, 6.0, &cal);
        check(&format!("unit {unit}, shift {shift}"), &r);
    }
}
