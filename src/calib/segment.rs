//! A recording split for the fit: its still start (the zero-rate reference)
//! and, sample by sample, whether it moves and how much it vibrates, told
//! the way the heading will be computed.

use super::{CalibError, Classifier, FitInput, FitOptions};
use crate::pipeline::paper::paper_threshold_dps;
use crate::pipeline::{Pipeline, PipelineInit};
use crate::replay::record_to_sample;
use crate::sample::MotionState;

/// A recording split at its start-up window, with its motion classified.
pub(super) struct SegmentedRecording<'a> {
    pub input: &'a FitInput,
    /// Index of the first sample after the start-up window.
    pub start: usize,
    /// Start-up mean per axis, deg/s.
    pub mean: [f64; 3],
    /// The paper's no-motion threshold at this recording's sample period.
    pub threshold_dps: f64,
    /// Temperature of the first sample, degC (relative scale).
    pub temp0: f64,
    /// Standard error of the start-up mean of z, deg/s: the reference every
    /// motion bias of this file is measured against.
    pub startup_se_z: f64,
    /// Per sample (moving, vibration) from the pipeline, when it classifies.
    pub pipeline: Option<Vec<(bool, f64)>>,
}

impl SegmentedRecording<'_> {
    /// Sample `i`'s rates less the start-up mean, deg/s.
    pub fn w(&self, i: usize) -> [f64; 3] {
        let r = &self.input.records[i];
        let s = self.input.sensitivity_dps;
        [
            f64::from(r.raw[0]) * s - self.mean[0],
            f64::from(r.raw[1]) * s - self.mean[1],
            f64::from(r.raw[2]) * s - self.mean[2],
        ]
    }

    /// Whether sample `i` (rates `w`) is motion under the fit's classifier.
    pub fn moving(&self, i: usize, w: &[f64; 3]) -> bool {
        match &self.pipeline {
            Some(m) => m[i].0,
            None => w.iter().any(|v| v.abs() >= self.threshold_dps),
        }
    }

    /// Temperature of sample `i` relative to the first, degC.
    pub fn temp(&self, i: usize) -> f64 {
        -f64::from(self.input.records[i].temp_raw) - self.temp0
    }
}

/// Finds the still start of `input` and classifies its samples; refuses a
/// recording whose start is too short or not still.
pub(super) fn segment<'a>(
    input: &'a FitInput,
    opts: &FitOptions,
) -> Result<SegmentedRecording<'a>, CalibError> {
    let recs = &input.records;
    let name = &input.name;
    if recs.len() < 3 {
        return Err(CalibError::TooFewSamples {
            name: name.clone(),
            samples: recs.len(),
        });
    }
    let t0 = recs[0].t_s;
    let truth0 = recs[0].truth_heading_deg.filter(|v| v.is_finite());
    let s = input.sensitivity_dps;
    // The first few samples are the reference a still start stays near
    // (noise is far below the paper's no-motion threshold).
    let n_ref = recs.len().min(5);
    let mut reference = [0.0; 3];
    for r in &recs[..n_ref] {
        for (m, c) in reference.iter_mut().zip(r.raw) {
            *m += f64::from(c) * s / n_ref as f64;
        }
    }
    let ts_guess = (recs[n_ref - 1].t_s - t0).max(1e-6) / (n_ref - 1) as f64;
    let jump = 2.0 * paper_threshold_dps(ts_guess);
    // The start-up window is the still start: at most startup_s, ended where
    // the truth (noisy if it is a laser fit: hence a whole degree) or the
    // gyro itself says the robot moved.
    let mut end = recs
        .iter()
        .position(|r| {
            r.t_s - t0 >= opts.startup_s
                || matches!((truth0, r.truth_heading_deg), (Some(a), Some(b)) if (b - a).abs() > 1.0)
                || r
                    .raw
                    .iter()
                    .zip(reference)
                    .any(|(&c, m)| (f64::from(c) * s - m).abs() > jump)
        })
        .unwrap_or(recs.len());
    if end < 5 {
        return Err(CalibError::MovesAtOnce {
            name: name.clone(),
            within: end.max(1),
        });
    }
    // Motion may begin right at the boundary (or a sample before the truth
    // shows it): leave out the window's last quarter second.
    let t_end = recs[end.min(recs.len() - 1)].t_s - 0.25;
    while end > 2 && recs[end - 1].t_s > t_end {
        end -= 1;
    }
    let span = recs[end - 1].t_s - t0;
    if span < 0.5 || end < 5 {
        return Err(CalibError::StillStartTooShort {
            name: name.clone(),
            span_s: span,
        });
    }
    let n = end as f64;
    let mut mean = [0.0; 3];
    for r in &recs[..end] {
        for (m, c) in mean.iter_mut().zip(r.raw) {
            *m += f64::from(c) * s / n;
        }
    }
    let mut spread = [0.0f64; 3];
    for r in &recs[..end] {
        for ((sp, c), m) in spread.iter_mut().zip(r.raw).zip(mean) {
            *sp += (f64::from(c) * s - m).powi(2) / n;
        }
    }
    let ts = span / (n - 1.0);
    let threshold_dps = paper_threshold_dps(ts);
    for (axis, sp) in ["x", "y", "z"].into_iter().zip(spread) {
        // Noise at rest is well below the no-motion threshold; a spread of
        // half of it means the start was not still and its mean is no offset.
        if sp.sqrt() > threshold_dps / 2.0 {
            return Err(CalibError::StartNotStill {
                name: name.clone(),
                span_s: span,
                axis,
                spread_dps: sp.sqrt(),
                threshold_dps,
            });
        }
    }
    let pipeline = match &opts.classifier {
        Classifier::Paper => None,
        Classifier::Pipeline(cfg) => Some(pipeline_motion(input, cfg)),
    };
    Ok(SegmentedRecording {
        input,
        start: end,
        mean,
        threshold_dps,
        temp0: -f64::from(recs[0].temp_raw),
        startup_se_z: (spread[2] / n).sqrt(),
        pipeline,
    })
}

/// Per sample (moving, vibration) as the uncalibrated pipeline sees them.
fn pipeline_motion(input: &FitInput, cfg: &crate::pipeline::PipelineConfig) -> Vec<(bool, f64)> {
    let device = input.device();
    let lookback = if cfg.stillness.enabled {
        (cfg.stillness.lookback_s * device.odr_hz).round() as usize
    } else {
        0
    };
    let mut p = Pipeline::new(cfg.clone(), device, PipelineInit::default());
    let mut m: Vec<(bool, f64)> = input
        .records
        .iter()
        .map(|r| {
            let o = p.push(&record_to_sample(r));
            let moving = matches!(o.motion_state, MotionState::Straight | MotionState::Turning);
            (moving, o.vibration)
        })
        .collect();
    mark_lookback(&mut m, lookback);
    m
}

/// The pipeline reports the last `lookback` still samples before motion as
/// still but integrates them as motion once it resumes (so the onset of a
/// turn is not lost): they are motion for the fit too.
fn mark_lookback(m: &mut [(bool, f64)], lookback: usize) {
    for i in 1..m.len() {
        if m[i].0 && !m[i - 1].0 {
            for j in (i.saturating_sub(lookback)..i).rev() {
                if m[j].0 {
                    break;
                }
                m[j].0 = true;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::testing::{paper_opts, paper_test, record, unit};
    use super::*;

    #[test]
    fn the_pipelines_lookback_samples_before_motion_count_as_motion() {
        let mut m: Vec<(bool, f64)> = [true, false, false, false, false, true, false, true]
            .iter()
            .map(|&b| (b, 0.0))
            .collect();
        mark_lookback(&mut m, 2);
        let got: Vec<bool> = m.iter().map(|x| x.0).collect();
        assert_eq!(got, [true, false, false, true, true, true, true, true]);
    }

    #[test]
    fn the_still_start_ends_before_the_first_turn_and_gives_the_offsets() {
        let u = unit();
        let input = record(&u, &paper_test(1, 0.0), 21, true);
        let s = segment(&input, &paper_opts()).unwrap();
        // 10 s still at 95 Hz, less the last quarter second.
        let t_start = input.records[s.start].t_s;
        assert!(t_start > 9.5 && t_start <= 10.0, "{t_start}");
        for (m, o) in s.mean.iter().zip(u.offset) {
            assert!((m - o).abs() < 0.05, "{m} vs {o}");
        }
        assert!(s.startup_se_z > 0.0 && s.startup_se_z < 0.02);
        assert!(
            s.pipeline.is_none(),
            "the paper's test classifies on its own"
        );
    }

    #[test]
    fn the_paper_classifier_calls_a_turn_motion_and_the_still_start_still() {
        let input = record(&unit(), &paper_test(1, 0.0), 22, true);
        let s = segment(&input, &paper_opts()).unwrap();
        let turning = s.start + 200;
        assert!(s.moving(turning, &s.w(turning)));
        assert!(!s.moving(10, &s.w(10)));
    }

    #[test]
    fn the_pipeline_classifier_gives_a_state_and_vibration_per_sample() {
        let input = record(&unit(), &paper_test(1, 1.0), 23, true);
        let s = segment(&input, &super::super::FitOptions::default()).unwrap();
        let m = s.pipeline.as_ref().expect("pipeline classification");
        assert_eq!(m.len(), input.records.len());
        assert!(m[s.start + 200].0);
    }

    #[test]
    fn a_recording_of_two_samples_is_too_short() {
        let mut input = record(&unit(), &[(1.0, 0.0, 0.0)], 24, true);
        input.records.truncate(2);
        let e = segment(&input, &paper_opts()).err().unwrap();
        assert!(
            matches!(e, CalibError::TooFewSamples { samples: 2, .. }),
            "{e}"
        );
    }
}
