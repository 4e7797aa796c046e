//! Why a fit is refused. Every refusal is about the recordings or the
//! settings given (the user can act on it), so each one is bad input; the
//! messages name the file or the parameter at fault.

use super::fit::{MIN_MOTION_S, MIN_TURNED_DEG};

/// A fit that cannot be made, or a `--fix` that cannot be read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CalibError {
    #[error("calibrate: no recordings given")]
    NoRecordings,
    #[error(
        "{name}: no truth_heading_deg column and no expected_net_rotation_deg metadata: nothing \
         to fit against"
    )]
    NothingToFitAgainst { name: String },
    #[error("{name}: too few samples ({samples}) to calibrate from")]
    TooFewSamples { name: String, samples: usize },
    #[error(
        "{name}: the recording does not start still (it moves within its first {within} samples): \
         the zero-rate offset cannot be measured"
    )]
    MovesAtOnce { name: String, within: usize },
    #[error(
        "{name}: the still start lasts only {span_s:.2} s: at least 0.5 s is needed to measure the \
         zero-rate offset"
    )]
    StillStartTooShort { name: String, span_s: f64 },
    #[error(
        "{name}: the first {span_s:.1} s are not still ({axis} spread {spread_dps:.2} dps against a \
         no-motion threshold of {threshold_dps:.2} dps): the zero-rate offset cannot be \
         measured"
    )]
    StartNotStill {
        name: String,
        span_s: f64,
        axis: &'static str,
        spread_dps: f64,
        threshold_dps: f64,
    },
    #[error(
        "motion bias k0: the recordings hold only {motion_s:.1} s of motion (at least \
         {min} s needed)", min = MIN_MOTION_S
    )]
    TooLittleMotion { motion_s: f64 },
    #[error(
        "{param}: the recordings turn only {turned_deg:.0} deg in all (at least \
         {min} deg of turns needed); give turns or --fix {param}=VALUE", min = MIN_TURNED_DEG
    )]
    TooFewTurnsForTilt {
        param: &'static str,
        turned_deg: f64,
    },
    #[error("{param}: the z rate does not vary in motion")]
    RateDoesNotVary { param: &'static str },
    #[error(
        "scale_z: the recordings turn only {turned_deg:.0} deg in motion (at least {min} \
         deg needed); give turns or --fix scale_z=VALUE", min = MIN_TURNED_DEG
    )]
    TooFewTurnsForScale { turned_deg: f64 },
    #[error(
        "scale_z: confounded with the motion bias k0 (only {independent_pct:.1} % of the turn signal is \
         independent of the motion time: the turns go one way at one vibration level, so a \
         scale error and a bias in motion look the same); add a recording that turns both ways \
         (e.g. a driving loop or `simulate seed-test`) or a second run at another vibration \
         level, or --fix scale_z=VALUE"
    )]
    ScaleConfounded { independent_pct: f64 },
    #[error("motion bias k0: the motion rows are degenerate")]
    DegenerateRows,
    #[error("--fix {spec}: expected NAME=VALUE")]
    FixSyntax { spec: String },
    #[error("--fix {spec}: {value:?} is not a number")]
    FixNotANumber { spec: String, value: String },
    #[error(
        "--fix {spec}: unknown parameter {name:?} (scale_z, tilt_xz, tilt_yz, \
         k_vibration, k_temperature, bias_tempco)"
    )]
    FixUnknown { spec: String, name: String },
    #[error("--fix {spec}: {value} is outside {min}..={max}")]
    FixOutOfRange {
        spec: String,
        value: String,
        min: f64,
        max: f64,
    },
    /// The fit ran but its result is not a usable calibration (a scale of
    /// inf or 1e15 from recordings that do not determine it): nothing is
    /// written.
    #[error(
        "the fit gives {0}: the recordings do not determine this calibration (check their \
         truth or expected_net_rotation_deg, or --fix the parameter); nothing written"
    )]
    Degenerate(crate::pipeline::calibration::CalibrationValueError),
}

impl CalibError {
    /// True when the recordings or settings given are at fault (exit 2).
    /// Every refusal is today; the question is asked so that a failure of
    /// another kind can be added without every caller changing.
    pub fn is_bad_input(&self) -> bool {
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refusals_keep_their_text_with_the_limits_written_out() {
        assert_eq!(
            CalibError::TooLittleMotion { motion_s: 1.25 }.to_string(),
            "motion bias k0: the recordings hold only 1.2 s of motion (at least 5 s needed)"
        );
        assert_eq!(
            CalibError::TooFewTurnsForTilt {
                param: "tilt_yz",
                turned_deg: 90.4
            }
            .to_string(),
            "tilt_yz: the recordings turn only 90 deg in all (at least 180 deg of turns \
             needed); give turns or --fix tilt_yz=VALUE"
        );
        assert_eq!(
            CalibError::ScaleConfounded {
                independent_pct: 1.26
            }
            .to_string(),
            "scale_z: confounded with the motion bias k0 (only 1.3 % of the turn signal is \
             independent of the motion time: the turns go one way at one vibration level, so a \
             scale error and a bias in motion look the same); add a recording that turns both \
             ways (e.g. a driving loop or `simulate seed-test`) or a second run at another \
             vibration level, or --fix scale_z=VALUE"
        );
    }

    #[test]
    fn every_refusal_is_bad_input() {
        assert!(CalibError::NoRecordings.is_bad_input());
        assert!(CalibError::DegenerateRows.is_bad_input());
    }
}
