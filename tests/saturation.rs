//! Issue 16: a robot that turns faster than the full scale. The z output
//! clips at the full-scale reading (286.7 deg/s at 250 dps full scale), so
//! the rotation beyond it is never measured, and subtracting the bias from a
//! clipped reading errs by the bias too. The SATURATED flag was set on
//! those samples, but the std went on as if the reading were the rate: the
//! paper's test at 300 deg/s ended 23-193 deg off with the std covering
//! 2-26 % of the samples, and DEGRADED on a few. Now the std covers a true
//! rate up to twice the reading while z is clipped
//! (`saturation_excess_share`), so the heading is DEGRADED and covered.

use l3gd20d::evaluate::Coverage;
use l3gd20d::pipeline::{DeviceInfo, Pipeline, PipelineConfig, PipelineInit};
use l3gd20d::replay::record_to_sample;
use l3gd20d::sample::{Flags, wrap_deg};
use l3gd20d::sim::{ProfileKind, SimSpec, UnitParams, simulate_records};

struct Run {
    final_error_deg: f64,
    /// Share of the running samples (CALIBRATING clear) with |error| <= 3 std.
    coverage: f64,
    /// Share of the running samples after the first saturated one that are
    /// DEGRADED.
    degraded_after: f64,
    saturated: usize,
}

/// The paper's test on unit `unit_seed` turning at `rate_dps` (250 dps full
/// scale), through the pipeline with `cfg`.
fn paper_test(unit_seed: u64, rate_dps: f64, cfg: PipelineConfig) -> Run {
    let mut spec = SimSpec::new(ProfileKind::SeedTest, 5);
    spec.unit = UnitParams::draw(unit_seed);
    spec.options.turn_rate_dps = rate_dps;
    let device = DeviceInfo {
        sensitivity_dps: spec.sensitivity_dps(),
        odr_hz: spec.odr_hz,
    };
    let mut p = Pipeline::new(cfg, device, PipelineInit::default());
    let mut coverage = Coverage::default();
    let (mut after, mut degraded, mut saturated) = (0, 0, 0);
    let mut last = 0.0;
    for r in simulate_records(&spec) {
        let o = p.push(&record_to_sample(&r));
        let truth = r.truth_heading_deg.expect("the simulator writes the truth");
        let e = wrap_deg(o.heading_deg - truth);
        assert!(e.is_finite() && o.heading_std_deg.is_finite());
        saturated += usize::from(o.flags.contains(Flags::SATURATED));
        coverage.push(e, &o);
        if saturated > 0 && !o.flags.contains(Flags::CALIBRATING) {
            after += 1;
            degraded += usize::from(o.flags.contains(Flags::DEGRADED));
        }
        last = e;
    }
    Run {
        final_error_deg: last,
        coverage: coverage.covered as f64 / coverage.running.max(1) as f64,
        degraded_after: degraded as f64 / after.max(1) as f64,
        saturated,
    }
}

#[test]
fn turning_beyond_the_full_scale_is_degraded_and_covered_by_the_std() {
    for unit in [22, 33] {
        let r = paper_test(unit, 300.0, PipelineConfig::default());
        assert!(r.saturated > 1000, "unit {unit}: {} saturated", r.saturated);
        // The heading is far off: nothing measured the rotation beyond 286.7.
        assert!(
            r.final_error_deg.abs() > 20.0,
            "unit {unit}: {:.1}",
            r.final_error_deg
        );
        assert!(
            r.coverage >= 0.99,
            "unit {unit}: coverage {:.3}",
            r.coverage
        );
        assert!(
            r.degraded_after >= 0.99,
            "unit {unit}: {:.3}",
            r.degraded_after
        );
    }
}

#[test]
fn a_clipped_turn_that_start_up_counted_is_covered_too() {
    // At 500 deg/s the first turn is well into its clipped part when the
    // start-up window, still until then, is judged: start-up counts that
    // block's rotation, and the running phase starts 76 deg off. The
    // running phase's std used to start from the bias alone (2.5 deg) and
    // took a second of clipped samples to catch up: 98.7 % covered. Now
    // start-up's clipped samples count as the running phase's do.
    for unit in [21, 22, 33] {
        let r = paper_test(unit, 500.0, PipelineConfig::default());
        assert!(r.saturated > 1000, "unit {unit}: {} saturated", r.saturated);
        assert!(
            r.coverage >= 0.995,
            "unit {unit}: coverage {:.4}",
            r.coverage
        );
    }
}

#[test]
fn trusting_the_clipped_reading_is_what_lied() {
    // `saturation_excess_share = 0` is the std as it was: the same runs are
    // covered on a small share of their samples.
    let mut cfg = PipelineConfig::default();
    cfg.uncertainty.saturation_excess_share = 0.0;
    let r = paper_test(22, 300.0, cfg);
    assert!(r.coverage < 0.5, "coverage {:.3}", r.coverage);
}

#[test]
fn turning_within_the_full_scale_is_not_saturated_and_not_degraded_by_it() {
    // 260 deg/s plus a drawn zero-rate offset stays under the 286.7 reading.
    let r = paper_test(22, 260.0, PipelineConfig::default());
    assert_eq!(r.saturated, 0);
    assert!(r.final_error_deg.abs() < 5.0, "{:.2}", r.final_error_deg);
    assert!(r.coverage >= 0.99, "coverage {:.3}", r.coverage);
}
