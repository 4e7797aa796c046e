//! What the fit is given: the recordings (decoded rows with their truth) and
//! the settings, including the parameters held fixed.

use super::CalibError;
use crate::pipeline::PipelineConfig;
use crate::recording::Record;

/// One recording to fit against.
#[derive(Clone, Debug)]
pub struct FitInput {
    /// Names the recording in messages (its path).
    pub name: String,
    /// deg/s per count.
    pub sensitivity_dps: f64,
    pub records: Vec<Record>,
    /// From `# expected_net_rotation_deg=`; used when there is no truth column.
    pub expected_net_rotation_deg: Option<f64>,
}

impl FitInput {
    /// True when some row has a finite `truth_heading_deg`.
    pub fn has_truth(&self) -> bool {
        self.records
            .iter()
            .any(|r| r.truth_heading_deg.is_some_and(f64::is_finite))
    }

    /// Samples per second over the whole recording, from its time stamps.
    /// The fit measures the rate rather than trusting the `odr_hz` header,
    /// which a [`FitInput`] built in memory does not have.
    pub fn measured_rate_hz(&self) -> f64 {
        let recs = &self.records;
        let span = recs[recs.len() - 1].t_s - recs[0].t_s;
        (recs.len() - 1) as f64 / span.max(1e-9)
    }

    /// The device the pipeline is replayed as during the fit.
    pub(super) fn device(&self) -> crate::pipeline::DeviceInfo {
        crate::pipeline::DeviceInfo {
            sensitivity_dps: self.sensitivity_dps,
            odr_hz: self.measured_rate_hz().max(1.0),
        }
    }
}

/// Parameters held fixed instead of fitted.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Fixed {
    pub scale_z: Option<f64>,
    pub tilt_xz: Option<f64>,
    pub tilt_yz: Option<f64>,
    pub k_vibration: Option<f64>,
    pub k_temperature: Option<f64>,
    pub bias_tempco: Option<f64>,
    /// The heading each motion leaves, deg (`motion_bias_stop_deg`; 0:
    /// none).
    pub stop_deg: Option<f64>,
}

impl Fixed {
    /// Parses one `--fix NAME=VALUE`.
    pub fn set(&mut self, spec: &str) -> Result<(), CalibError> {
        let (name, value) = spec.split_once('=').ok_or_else(|| CalibError::FixSyntax {
            spec: spec.to_string(),
        })?;
        let v: f64 = value
            .trim()
            .parse()
            .ok()
            .filter(|v: &f64| v.is_finite())
            .ok_or_else(|| CalibError::FixNotANumber {
                spec: spec.to_string(),
                value: value.to_string(),
            })?;
        use crate::pipeline::calibration::limits;
        // The calibration file's ranges, so a fixed value is one the file
        // may hold (k: the motion bias's slopes, deg/s per (deg/s)^2 and
        // per degC).
        let (slot, (min, max)) = match name.trim() {
            "scale_z" => (&mut self.scale_z, limits::SCALE),
            "tilt_xz" => (&mut self.tilt_xz, (-limits::TILT, limits::TILT)),
            "tilt_yz" => (&mut self.tilt_yz, (-limits::TILT, limits::TILT)),
            "k_vibration" => (&mut self.k_vibration, (-limits::OFFSET, limits::OFFSET)),
            "k_temperature" => (
                &mut self.k_temperature,
                (-limits::BIAS_TEMPCO, limits::BIAS_TEMPCO),
            ),
            "bias_tempco" => (
                &mut self.bias_tempco,
                (-limits::BIAS_TEMPCO, limits::BIAS_TEMPCO),
            ),
            "motion_bias_stop_deg" => (&mut self.stop_deg, (-limits::STOP_DEG, limits::STOP_DEG)),
            other => {
                return Err(CalibError::FixUnknown {
                    spec: spec.to_string(),
                    name: other.to_string(),
                });
            }
        };
        if !(min..=max).contains(&v) {
            return Err(CalibError::FixOutOfRange {
                spec: spec.to_string(),
                value: value.trim().to_string(),
                min,
                max,
            });
        }
        *slot = Some(v);
        Ok(())
    }
}

/// How the fit tells motion from stillness (and measures vibration). The
/// motion bias only means something under the classification that applies
/// it: fit with the one the heading will be computed with.
#[derive(Clone, Debug, PartialEq)]
pub enum Classifier {
    /// The paper's test, |w| < 0.15/sqrt(Ts) on all axes ([`PaperPipeline`]).
    ///
    /// [`PaperPipeline`]: crate::pipeline::paper::PaperPipeline
    Paper,
    /// The pipeline's own motion state and vibration, replayed with this
    /// configuration and no calibration.
    Pipeline(Box<PipelineConfig>),
}

/// Settings of the fit.
#[derive(Clone, Debug, PartialEq)]
pub struct FitOptions {
    pub classifier: Classifier,
    /// Longest start-up window, seconds.
    pub startup_s: f64,
    /// Longest chunk of motion per regression row, seconds.
    pub chunk_s: f64,
    /// Window of the silent-axis variance, seconds (as the pipeline's).
    pub vibration_window_s: f64,
    pub fixed: Fixed,
}

impl Default for FitOptions {
    fn default() -> Self {
        FitOptions {
            classifier: Classifier::Pipeline(Box::default()),
            startup_s: 10.0,
            chunk_s: 1.0,
            vibration_window_s: 1.0,
            fixed: Fixed::default(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn input(times: &[f64]) -> FitInput {
        FitInput {
            name: "t".into(),
            sensitivity_dps: 1.0,
            records: times
                .iter()
                .map(|&t_s| Record {
                    t_s,
                    raw: [0; 3],
                    temp_raw: 0,
                    truth_heading_deg: None,
                })
                .collect(),
            expected_net_rotation_deg: None,
        }
    }

    #[test]
    fn the_rate_is_measured_from_the_time_stamps() {
        let i = input(&[0.0, 0.01, 0.02, 0.03, 0.04]);
        assert!((i.measured_rate_hz() - 100.0).abs() < 1e-9);
        assert!((i.device().odr_hz - 100.0).abs() < 1e-9);
    }

    #[test]
    fn the_pipeline_is_never_replayed_below_one_hertz() {
        let i = input(&[0.0, 10.0]);
        assert!((i.measured_rate_hz() - 0.1).abs() < 1e-12);
        assert_eq!(i.device().odr_hz, 1.0);
    }

    #[test]
    fn a_truth_column_of_only_gaps_is_no_truth() {
        let mut i = input(&[0.0, 0.01]);
        assert!(!i.has_truth());
        i.records[1].truth_heading_deg = Some(f64::NAN);
        assert!(!i.has_truth());
        i.records[0].truth_heading_deg = Some(3.0);
        assert!(i.has_truth());
    }

    #[test]
    fn fix_rejects_unknown_names_and_bad_numbers() {
        let mut f = Fixed::default();
        assert!(f.set("scale=1").unwrap_err().is_bad_input());
        assert!(f.set("scale_z=abc").unwrap_err().is_bad_input());
        assert!(f.set("scale_z").unwrap_err().is_bad_input());
        f.set("k_vibration=0.5").unwrap();
        assert_eq!(f.k_vibration, Some(0.5));
    }

    #[test]
    fn fix_messages_name_the_spec_and_the_choices() {
        let mut f = Fixed::default();
        assert_eq!(
            f.set("scale=1").unwrap_err().to_string(),
            "--fix scale=1: unknown parameter \"scale\" (scale_z, tilt_xz, tilt_yz, \
             k_vibration, k_temperature, bias_tempco)"
        );
        assert_eq!(
            f.set("scale_z=abc").unwrap_err().to_string(),
            "--fix scale_z=abc: \"abc\" is not a number"
        );
    }
}
