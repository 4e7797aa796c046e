//! Issue 16, item 3: drift elimination never snaps the heading to a wrong
//! direction. A robot whose bias in motion is far beyond what units are
//! (2 dps, the pipeline's prior is 0.8) and that cannot learn it online
//! (zero-rate periods off, quiet pauses) drives its heading 45 deg and more
//! off in a rectangular room; every sample that drift elimination pulls
//! must be pulled towards the truth's own direction, and a heading that far
//! off must say so (DEGRADED, or a std that covers the error).

use l3gd20d::pipeline::{DeviceInfo, Pipeline, PipelineConfig, PipelineInit};
use l3gd20d::recording::Record;
use l3gd20d::replay::record_to_sample;
use l3gd20d::sample::{Flags, wrap_deg};
use l3gd20d::sim::{ProfileKind, SimSpec, UnitParams, simulate_records};

/// One room run of `minutes` with a z shift of `shift_dps` while the motors
/// run; the pipeline's outputs beside the truth.
fn run(unit_seed: u64, seed: u64, shift_dps: f64, minutes: f64) -> Vec<(f64, f64, f64, Flags)> {
    let mut cfg = PipelineConfig::default();
    cfg.motion_bias.zero_rate = false;
    run_with(unit_seed, seed, shift_dps, minutes, cfg)
}

fn run_with(
    unit_seed: u64,
    seed: u64,
    shift_dps: f64,
    minutes: f64,
    cfg: PipelineConfig,
) -> Vec<(f64, f64, f64, Flags)> {
    let mut spec = SimSpec::new(ProfileKind::Room, seed);
    spec.unit = UnitParams::draw(unit_seed);
    spec.unit.rectification_z_dps = 0.0;
    spec.unit.rectification_offset_dps = shift_dps;
    spec.fan_through_pauses = false;
    spec.options.minutes = minutes;
    let rows = simulate_records(&spec);
    let device = DeviceInfo {
        sensitivity_dps: spec.sensitivity_dps(),
        odr_hz: spec.odr_hz,
    };
    let recs: Vec<Record> = rows.collect();
    let mut p = Pipeline::new(cfg, device, PipelineInit::default());
    recs.iter()
        .map(|r| {
            let o = p.push(&record_to_sample(r));
            let truth = r.truth_heading_deg.expect("the simulator writes the truth");
            (o.heading_deg, truth, o.heading_std_deg, o.flags)
        })
        .collect()
}

#[test]
fn a_heading_45_deg_off_is_never_pulled_to_a_wrong_direction() {
    let mut worst_off = 0.0f64;
    let mut pulled = 0usize;
    // Three units far beyond the prior, and one at the paper's magnitude
    // whose heading drift elimination does pull (so the pull check is not
    // vacuous).
    for (unit, seed, shift) in [(101, 1, 2.0), (202, 2, -2.0), (101, 3, -2.0), (202, 4, 0.3)] {
        let outs = run(unit, seed, shift, 10.0);
        let (mut running, mut honest) = (0usize, 0usize);
        let mut first_bad = None;
        for (i, &(h, truth, std, flags)) in outs.iter().enumerate() {
            if flags.contains(Flags::CALIBRATING) {
                continue;
            }
            let err = wrap_deg(h - truth);
            worst_off = worst_off.max(err.abs());
            if flags.contains(Flags::HDE_APPLIED) {
                pulled += 1;
                // A pull within the capture band of the truth's own
                // direction: the direction it lands on is the right one.
                assert!(
                    err.abs() < 15.0,
                    "unit {unit} seed {seed}: sample {i} pulled with the heading {err:.1} deg \
                     off the truth (std {std:.1})"
                );
            }
            running += 1;
            if err.abs() <= 3.0 * std || flags.contains(Flags::DEGRADED) {
                honest += 1;
            } else {
                first_bad.get_or_insert((i, err, std));
            }
        }
        // Hardly ever a confident wrong heading: the std covers the error
        // or the output is DEGRADED (docs/architecture.md section 6: 99 %).
        let share = honest as f64 / running.max(1) as f64;
        assert!(
            share >= 0.99,
            "unit {unit} seed {seed}: {:.1} % of running samples covered or DEGRADED; first not: {first_bad:?}",
            100.0 * share
        );
    }
    assert!(
        worst_off >= 45.0,
        "the motion bias drove the heading only {worst_off:.1} deg off: the test would prove nothing"
    );
    assert!(
        pulled > 0,
        "drift elimination never pulled: the pull check proved nothing"
    );
}

/// Pulls whose heading was more than 20 deg off the truth: each lands on a
/// wrong direction.
fn wrong_pulls(outs: &[(f64, f64, f64, Flags)]) -> usize {
    outs.iter()
        .filter(|(h, t, _, f)| f.contains(Flags::HDE_APPLIED) && wrap_deg(h - t).abs() > 20.0)
        .count()
}

#[test]
fn a_wide_capture_band_pulls_a_drifted_heading_only_when_the_std_allows() {
    // A slow drift that nothing learns (online refinement off) and a
    // capture band widened to 40 deg: the heading drifts into reach of the
    // wrong walls' directions.
    let mut cfg = PipelineConfig::default();
    cfg.motion_bias.refine_online = false;
    cfg.hde.capture_deg = 40.0;
    let mut ungated = cfg.clone();
    ungated.hde.unambiguous_sigma = 0.0;
    let mut wrong_without_gate = 0;
    for (unit, seed, shift) in [(101, 5, 0.45), (202, 6, -0.45)] {
        let gated = run_with(unit, seed, shift, 15.0, cfg.clone());
        assert_eq!(
            wrong_pulls(&gated),
            0,
            "unit {unit} seed {seed}: a wrong snap"
        );
        wrong_without_gate += wrong_pulls(&run_with(unit, seed, shift, 15.0, ungated.clone()));
    }
    // Without the std's say the same runs snap to wrong directions: the
    // case does test the gate.
    assert!(
        wrong_without_gate > 0,
        "the runs never came near a wrong direction"
    );
}
