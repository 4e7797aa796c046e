//! The replay-in-the-loop refinement of k0.
//!
//! The chunk regression measures the motion bias against the start-up mean,
//! but the pipeline also re-measures the bias in every still pause (and
//! corrects the heading for it backwards), so part of what the regression
//! calls motion bias the pipeline removes already. Replaying each
//! calibration recording through the pipeline with the fitted calibration,
//! and once more with the motion bias moved by a probe, gives how the
//! pipeline's heading error depends on the offset; the least-squares offset
//! change over all files' error traces is added to k0. Its standard error
//! comes from the spread of the per-file changes (the files are independent,
//! unlike the 1 s chunks), and k0 is shrunk by it.

use super::Fitted;
use super::segment::SegmentedRecording;
use super::shrink::shrinkage;
use crate::pipeline::{Calibration, DeviceInfo, Pipeline, PipelineConfig, PipelineInit};
use crate::recording::Record;
use crate::replay::record_to_sample;

/// Size of the motion-bias probe, deg/s.
const LOOP_PROBE_DPS: f64 = 0.01;

/// Moves `f`'s k0 by what the pipeline, replayed over the recordings with
/// the fitted calibration, still sees of it; notes the change.
pub(super) fn refine_in_loop(
    recordings: &[SegmentedRecording],
    cfg: &PipelineConfig,
    f: &mut Fitted,
) {
    if !cfg.motion_bias.enabled {
        return;
    }
    let base = f.calibration();
    let mut probe = base.clone();
    for p in &mut probe.motion_bias {
        p.offset_dps += LOOP_PROBE_DPS;
    }
    let mut per_file = Vec::new();
    let (mut num, mut den) = (0.0, 0.0);
    let mut floor2 = 0.0;
    for d in recordings {
        let recs = &d.input.records;
        let net = d.input.expected_net_rotation_deg;
        if !d.input.has_truth() && net.is_none() {
            continue;
        }
        let device = d.input.device();
        let (e0, startup_se) = loop_errors(recs, &device, cfg, &base, net);
        let (e1, _) = loop_errors(recs, &device, cfg, &probe, net);
        let (mut n, mut m) = (0.0, 0.0);
        for (a, b) in e0.iter().zip(&e1) {
            let s = (b - a) / LOOP_PROBE_DPS;
            n += a * s;
            m += s * s;
        }
        // A file without motion does not see the offset.
        if m > 1e-6 {
            num += n;
            den += m;
            per_file.push(-n / m);
            // The pipeline's start-up standard error counts the samples'
            // correlation; the segmenter's does not.
            let se = startup_se.unwrap_or(d.startup_se_z).max(d.startup_se_z);
            floor2 += se * se;
        }
    }
    if den <= 0.0 {
        return;
    }
    let delta = -num / den;
    let k = per_file.len() as f64;
    // A few files can agree by chance: no file's offset is known better
    // than the start-up mean it is relative to.
    let floor = floor2.sqrt() / k;
    // One file has no spread to show: its offset is known as well as its
    // start-up mean (the chunk regression's error, from residuals of
    // correlated samples, says far less and would shrink k0 away).
    let se = if k >= 2.0 {
        let mean = per_file.iter().sum::<f64>() / k;
        let var = per_file.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (k - 1.0);
        (var / k).sqrt().max(floor)
    } else {
        floor
    };
    // The calibration divides the offset by scale_z (true units).
    let k0 = &mut f.k0_dps;
    k0.value += delta * f.scale_z.value;
    k0.std_err = Some(se * f.scale_z.value);
    let keep = shrinkage(k0);
    f.notes.push(format!(
        "k0 refined by {:+.4} dps replaying the pipeline over {} recordings{}",
        delta * f.scale_z.value,
        per_file.len(),
        if keep < 1.0 {
            format!(", then shrunk to {:.0} % for its uncertainty", keep * 100.0)
        } else {
            String::new()
        }
    ));
    k0.value *= keep;
    // Keep the vibration term's table consistent with the shrunk k0.
    if let Some(kv) = f.k_vibration.as_mut() {
        kv.value *= keep;
    }
}

/// The pipeline's heading error per sample after start-up (relative to the
/// error when it starts running), against the truth column; or, with only a
/// net rotation, the one error at the end. Also the pipeline's start-up
/// standard error of the z bias.
fn loop_errors(
    recs: &[Record],
    device: &DeviceInfo,
    cfg: &PipelineConfig,
    cal: &Calibration,
    net: Option<f64>,
) -> (Vec<f64>, Option<f64>) {
    let init = PipelineInit {
        calibration: cal.clone(),
        ..PipelineInit::default()
    };
    let mut p = Pipeline::new(cfg.clone(), device.clone(), init);
    let mut out = Vec::with_capacity(recs.len());
    let mut origin: Option<(f64, f64)> = None;
    let mut last = 0.0;
    for r in recs {
        let o = p.push(&record_to_sample(r));
        if o.flags.contains(crate::sample::Flags::CALIBRATING) {
            continue;
        }
        last = o.heading_deg;
        match r.truth_heading_deg.filter(|v| v.is_finite()) {
            Some(t) => {
                let (h0, t0) = *origin.get_or_insert((o.heading_deg, t));
                out.push((o.heading_deg - h0) - (t - t0));
            }
            None if net.is_some() => {
                origin.get_or_insert((o.heading_deg, 0.0));
            }
            None => {}
        }
    }
    if out.is_empty()
        && let (Some(net), Some((h0, _))) = (net, origin)
    {
        out.push(last - h0 - net);
    }
    (out, p.startup_result().map(|r| r.bias_std_z))
}

#[cfg(test)]
mod tests {
    use super::super::testing::{paper_test, record, unit};
    use super::*;

    #[test]
    fn the_loop_error_is_zero_when_the_pipeline_starts_running() {
        let input = record(&unit(), &paper_test(1, 0.0), 41, true);
        let device = input.device();
        let (e, se) = loop_errors(
            &input.records,
            &device,
            &PipelineConfig::default(),
            &Calibration::default(),
            None,
        );
        assert_eq!(e[0], 0.0);
        assert!(
            e.len() < input.records.len(),
            "start-up samples are left out"
        );
        assert!(se.is_some_and(|s| s > 0.0));
    }

    #[test]
    fn a_net_rotation_file_gives_one_loop_error_at_its_end() {
        let segs = [(10.0, 0.0, 0.0), (8.0, 90.0, 1.0), (1.0, 0.0, 0.0)];
        let input = record(&unit(), &segs, 42, false);
        let (e, _) = loop_errors(
            &input.records,
            &input.device(),
            &PipelineConfig::default(),
            &Calibration::default(),
            input.expected_net_rotation_deg,
        );
        assert_eq!(e.len(), 1);
        // Uncalibrated: the unit's 1 % scale error over 720 deg, give or take
        // its motion bias.
        assert!(e[0].abs() > 1.0 && e[0].abs() < 20.0, "{}", e[0]);
    }

    #[test]
    fn the_refinement_is_skipped_without_the_pipelines_motion_bias_stage() {
        let input = record(&unit(), &paper_test(2, 0.0), 43, true);
        let opts = super::super::testing::paper_opts();
        let mut f = super::super::fit(std::slice::from_ref(&input), &opts).unwrap();
        let before = f.clone();
        let s = super::super::segment::segment(&input, &opts).unwrap();
        let mut cfg = PipelineConfig::default();
        cfg.motion_bias.enabled = false;
        refine_in_loop(std::slice::from_ref(&s), &cfg, &mut f);
        assert_eq!(f, before);
        refine_in_loop(std::slice::from_ref(&s), &PipelineConfig::default(), &mut f);
        assert!(
            f.notes.iter().any(|n| n.contains("k0 refined")),
            "{:?}",
            f.notes
        );
        assert!(f.k0_dps.std_err.is_some());
    }
}
