//! The replay-in-the-loop refinement of k0.
//!
//! The chunk regression measures the motion bias against the start-up mean,
//! but the pipeline also re-measures the bias in every still pause (and
//! corrects the heading for it backwards), so part of what the regression
//! calls motion bias the pipeline removes already. Replaying each
//! calibration recording through the pipeline with the fitted calibration,
//! and once more with the motion bias moved by a probe, gives how the
//! pipeline's heading error depends on the offset; the least-squares offset
//! change over all files' error traces is added to k0. The replays run with
//! the online refinement off: the table is what the pipeline needs before it
//! learns anything. Its standard error is the larger of the regression's
//! and the spread of the per-file changes (the files are independent,
//! unlike the 1 s chunks). Nothing is shrunk.

use super::Fitted;
use super::segment::SegmentedRecording;
use crate::pipeline::{Calibration, DeviceInfo, Pipeline, PipelineConfig, PipelineInit};
use crate::recording::Record;
use crate::replay::record_to_sample;

/// Size of the motion-bias probe, deg/s.
const LOOP_PROBE_DPS: f64 = 0.01;
/// The share of the vibration probe's trace the offset probe's must leave
/// unexplained for the two to be refined together (1 - correlation^2).
const MIN_PROBE_INDEPENDENCE: f64 = 0.02;

/// Moves `f`'s k0 (and, when fitted, k_vibration) by what the pipeline,
/// replayed over the recordings with the fitted calibration, still sees of
/// them; notes the change.
///
/// One probe per term: the table's offset moved by [`LOOP_PROBE_DPS`]
/// (k0), and by that much times vibration / mean vibration (k_vibration).
/// Each file's error trace and its changes under the probes give one least
/// squares for the term changes over all files.
pub(super) fn refine_in_loop(
    recordings: &[SegmentedRecording],
    cfg: &PipelineConfig,
    f: &mut Fitted,
) {
    if !cfg.motion_bias.enabled {
        return;
    }
    let mut cfg = cfg.clone();
    cfg.motion_bias.refine_online = false;
    let cfg = &cfg;
    let base = f.calibration();
    let vmean = f.mean_vibration.max(1e-9);
    let with_kv = f.k_vibration.is_some_and(|e| !e.fixed);
    let mut probes = vec![base.clone()];
    for p in &mut probes[0].motion_bias {
        p.offset_dps += LOOP_PROBE_DPS;
    }
    if with_kv {
        let mut pv = base.clone();
        for p in &mut pv.motion_bias {
            p.offset_dps += LOOP_PROBE_DPS * p.vibration / vmean;
        }
        probes.push(pv);
    }
    let np = probes.len();
    let mut jtj = [[0.0; 2]; 2];
    let mut jte = [0.0; 2];
    let mut per_file = Vec::new();
    let mut floor2 = 0.0;
    for d in recordings {
        let recs = &d.input.records;
        let net = d.input.expected_net_rotation_deg;
        if !d.input.has_truth() && net.is_none() {
            continue;
        }
        let device = d.input.device();
        let (e0, startup_se) = loop_errors(recs, &device, cfg, &base, net);
        let sens: Vec<Vec<f64>> = probes
            .iter()
            .map(|p| {
                let (e1, _) = loop_errors(recs, &device, cfg, p, net);
                e0.iter()
                    .zip(&e1)
                    .map(|(a, b)| (b - a) / LOOP_PROBE_DPS)
                    .collect()
            })
            .collect();
        let m: f64 = sens[0].iter().map(|s| s * s).sum();
        // A file without motion does not see the offset.
        if m <= 1e-6 {
            continue;
        }
        let n: f64 = e0.iter().zip(&sens[0]).map(|(a, s)| a * s).sum();
        per_file.push(-n / m);
        for (k, e) in e0.iter().enumerate() {
            for i in 0..np {
                jte[i] += sens[i][k] * e;
                for j in 0..np {
                    jtj[i][j] += sens[i][k] * sens[j][k];
                }
            }
        }
        // The pipeline's start-up standard error counts the samples'
        // correlation; the segmenter's does not.
        let se = startup_se.unwrap_or(d.startup_se_z).max(d.startup_se_z);
        floor2 += se * se;
    }
    let delta = match np {
        1 if jtj[0][0] > 0.0 => [-jte[0] / jtj[0][0], 0.0],
        2 => {
            let det = jtj[0][0] * jtj[1][1] - jtj[0][1] * jtj[1][0];
            // Two probes the files can hardly tell apart (their traces
            // correlate beyond 0.99: one vibration level): k0 alone.
            if det.abs() <= MIN_PROBE_INDEPENDENCE * jtj[0][0] * jtj[1][1] {
                if jtj[0][0] <= 0.0 {
                    return;
                }
                [-jte[0] / jtj[0][0], 0.0]
            } else {
                [
                    -(jtj[1][1] * jte[0] - jtj[0][1] * jte[1]) / det,
                    -(jtj[0][0] * jte[1] - jtj[1][0] * jte[0]) / det,
                ]
            }
        }
        _ => return,
    };
    let k = per_file.len() as f64;
    // A few files can agree by chance: no file's offset is known better
    // than the start-up mean it is relative to.
    let floor = floor2.sqrt() / k;
    // With more files than terms, their spread says how well the offset is
    // known; the regression's error (correlated rows, start-up means
    // counted) is the other bound.
    let spread = if k > np as f64 {
        let mean = per_file.iter().sum::<f64>() / k;
        let var = per_file.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (k - 1.0);
        (var / k).sqrt()
    } else {
        0.0
    };
    let se = spread.max(floor);
    // The calibration divides the offset by scale_z (true units).
    let sz = f.scale_z.value;
    let k0 = &mut f.k0_dps;
    k0.value += delta[0] * sz;
    let loop_se = se * sz;
    k0.std_err = Some(k0.std_err.map_or(loop_se, |s| s.max(loop_se)));
    let mut note = format!(
        "k0 refined by {:+.4} dps replaying the pipeline over {} recordings",
        delta[0] * sz,
        per_file.len(),
    );
    if let (true, Some(kv)) = (with_kv, f.k_vibration.as_mut()) {
        let dkv = delta[1] / vmean * sz;
        kv.value += dkv;
        note.push_str(&format!(", k_vibration by {dkv:+.5} dps/dps^2"));
    }
    f.notes.push(note);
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
