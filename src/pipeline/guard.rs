//! The pipeline's output boundary: no non-finite or absurd value leaves it.
//!
//! Every input is checked where it enters (config ranges, calibration, state
//! file, control requests, recording rows), so this should never fire; it is
//! the last line, so that a bug or an input combination nobody foresaw shows
//! as a flagged, counted fault instead of a NaN published with flags 0. A bad
//! output is replaced by the last good heading (rate 0), flagged
//! SENSOR_FAULT and DEGRADED, and counted ([`OutputGuard::rejected`]).
//!
//! Self-contained: [`super::Pipeline::push`] passes its result through
//! [`OutputGuard::check`] as its very last step, and nothing else in the
//! pipeline knows of it.

use crate::sample::{Flags, HeadingOutput};

/// Largest |unwrapped heading| accepted, degrees: 2.8e9 turns, decades of
/// turning at full scale. Beyond it a value is absurd, not a heading.
pub const MAX_HEADING_DEG: f64 = 1e12;
/// Largest |yaw rate| accepted, deg/s: twice the widest full scale (2000
/// deg/s) times the largest calibrated scale (2).
pub const MAX_RATE_DPS: f64 = 8000.0;

/// Holds the last good output and counts the replaced ones.
#[derive(Clone, Debug, Default)]
pub struct OutputGuard {
    last_good: Option<HeadingOutput>,
    rejected: u64,
}

/// True when every number of `o` is finite and within its range.
///
/// Every test is evaluated, without branches (`|x| <= bound` and
/// `0 <= x < inf` are false for a NaN and an infinity, so they test
/// finiteness too): this runs on every sample.
pub fn is_sane(o: &HeadingOutput) -> bool {
    let non_negative_finite = |v: f64| (0.0..f64::INFINITY).contains(&v);
    o.t_s.is_finite()
        & (o.heading_deg.abs() <= MAX_HEADING_DEG)
        & (o.yaw_rate_dps.abs() <= MAX_RATE_DPS)
        & (o.bias_dps.abs() <= MAX_RATE_DPS)
        & non_negative_finite(o.heading_std_deg)
        & o.temperature_c.is_finite()
        & non_negative_finite(o.vibration)
}

impl OutputGuard {
    /// `out` if sane; otherwise the last good heading, flagged.
    pub fn check(&mut self, out: HeadingOutput) -> HeadingOutput {
        if is_sane(&out) {
            self.last_good = Some(out);
            return out;
        }
        self.rejected += 1;
        let last = self.last_good.unwrap_or_default();
        let finite_or = |v: f64, other: f64| if v.is_finite() { v } else { other };
        HeadingOutput {
            t_s: finite_or(out.t_s, last.t_s),
            heading_deg: last.heading_deg,
            yaw_rate_dps: 0.0,
            bias_dps: last.bias_dps,
            heading_std_deg: last.heading_std_deg,
            temperature_c: finite_or(out.temperature_c, last.temperature_c),
            vibration: last.vibration,
            motion_state: out.motion_state,
            flags: out.flags | Flags::SENSOR_FAULT | Flags::DEGRADED,
        }
    }

    /// Outputs replaced since the start.
    pub fn rejected(&self) -> u64 {
        self.rejected
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn good(h: f64) -> HeadingOutput {
        HeadingOutput {
            t_s: 1.0,
            heading_deg: h,
            heading_std_deg: 0.1,
            ..HeadingOutput::default()
        }
    }

    #[test]
    fn a_good_output_passes_unchanged() {
        let mut g = OutputGuard::default();
        assert_eq!(g.check(good(12.0)), good(12.0));
        assert_eq!(g.rejected(), 0);
    }

    #[test]
    fn a_nan_or_absurd_output_keeps_the_last_good_heading_flagged_and_counted() {
        let mut g = OutputGuard::default();
        g.check(good(12.0));
        for bad in [
            HeadingOutput {
                heading_deg: f64::NAN,
                ..good(0.0)
            },
            HeadingOutput {
                bias_dps: f64::INFINITY,
                ..good(0.0)
            },
            HeadingOutput {
                heading_std_deg: f64::INFINITY,
                ..good(0.0)
            },
            good(-1.7e18),
        ] {
            let o = g.check(bad);
            assert_eq!(o.heading_deg, 12.0);
            assert_eq!(o.yaw_rate_dps, 0.0);
            assert!(o.flags.contains(Flags::SENSOR_FAULT | Flags::DEGRADED));
            assert!(is_sane(&o), "{o:?}");
        }
        assert_eq!(g.rejected(), 4);
    }

    /// `is_sane` as first written: a chain of finiteness and range tests.
    fn sane_reference(o: &HeadingOutput) -> bool {
        o.t_s.is_finite()
            && o.heading_deg.is_finite()
            && o.heading_deg.abs() <= MAX_HEADING_DEG
            && o.yaw_rate_dps.is_finite()
            && o.yaw_rate_dps.abs() <= MAX_RATE_DPS
            && o.bias_dps.is_finite()
            && o.bias_dps.abs() <= MAX_RATE_DPS
            && o.heading_std_deg.is_finite()
            && o.heading_std_deg >= 0.0
            && o.temperature_c.is_finite()
            && o.vibration.is_finite()
            && o.vibration >= 0.0
    }

    #[test]
    fn the_branch_free_test_agrees_with_the_chain_of_tests_on_every_edge() {
        let edges = |bound: f64| {
            [
                0.0,
                -0.0,
                1.0,
                -1.0,
                bound,
                -bound,
                bound * (1.0 + f64::EPSILON),
                -bound * (1.0 + f64::EPSILON),
                f64::MAX,
                f64::MIN,
                f64::MIN_POSITIVE,
                f64::INFINITY,
                f64::NEG_INFINITY,
                f64::NAN,
            ]
        };
        let base = good(1.0);
        let mut n = 0;
        for (field, bound) in [
            (0, 1e300),
            (1, MAX_HEADING_DEG),
            (2, MAX_RATE_DPS),
            (3, MAX_RATE_DPS),
            (4, 1e300),
            (5, 1e300),
            (6, 1e300),
        ] {
            for v in edges(bound) {
                let mut o = base;
                *[
                    &mut o.t_s,
                    &mut o.heading_deg,
                    &mut o.yaw_rate_dps,
                    &mut o.bias_dps,
                    &mut o.heading_std_deg,
                    &mut o.temperature_c,
                    &mut o.vibration,
                ][field] = v;
                assert_eq!(is_sane(&o), sane_reference(&o), "field {field} = {v}");
                n += usize::from(!is_sane(&o));
            }
        }
        // Each field has values the test rejects.
        assert!(n >= 7 * 3, "{n}");
    }

    #[test]
    fn a_bad_first_output_gives_heading_zero() {
        let mut g = OutputGuard::default();
        let o = g.check(HeadingOutput {
            heading_deg: f64::NAN,
            ..good(0.0)
        });
        assert_eq!(o.heading_deg, 0.0);
        assert!(is_sane(&o));
    }
}
