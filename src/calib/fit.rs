//! The fit, as its steps in order: segment each recording at its still
//! start, survey the samples after it (tilt and still bias against
//! temperature), cut the motion into chunks, regress the chunks' heading
//! errors on the columns they determine (standard errors that count the
//! rows' correlation and each recording's start-up mean), and refine k0 by
//! replaying the pipeline. Nothing is shrunk towards 0: a term the data
//! determine is given as fitted, one they cannot separate is left out (or
//! refused), saying so.

use super::chunk::{self, Chunks};
use super::lsq::{Normal, SlopeFit};
use super::segment::{SegmentedRecording, segment};
use super::{CalibError, Classifier, Estimate, FitInput, FitOptions, Fitted, Fixed, refine};

/// Below this share a column is taken as determined by the others.
const MIN_INDEPENDENCE: f64 = 0.05;
/// The vibration and temperature terms need real variety, not noise.
const MIN_INDEPENDENCE_OPTIONAL: f64 = 0.1;
/// Turned angle below which scale and tilt are not determined, degrees.
pub(super) const MIN_TURNED_DEG: f64 = 180.0;
/// Motion time below which the motion bias is not determined, seconds.
pub(super) const MIN_MOTION_S: f64 = 5.0;
/// Relative temperature span below which its term is not fitted, degC.
pub(super) const MIN_TEMP_SPAN_C: f64 = 2.0;
/// Still time below which the still bias slope is not fitted, seconds.
pub(super) const MIN_STILL_S: f64 = 60.0;

/// The rows' errors are correlated over about this long (the still bias
/// wanders with a time constant of minutes), s: the span of the Bartlett
/// kernel of the standard errors.
const CORRELATION_SPAN_S: f64 = 120.0;

/// Parameter columns of the chunk regression: `(scale_z - 1) * truth_change
/// + k0 * T + k_vibration * sum(vibr dt) + k_temperature * sum(temp dt)
/// + stop_start * starts + stop_end * stops` (deg per start and stop of
/// motion in the chunk, see `fit_stops`) `- delay * rate_change` (the gyro
/// behind the truth, see `choose_columns`).
const SCALE: usize = 0;
const K0: usize = 1;
const KV: usize = 2;
const KT: usize = 3;
const STARTS: usize = 4;
const STOPS: usize = 5;
const DELAY: usize = 6;
const NPAR: usize = 7;

/// The heading each motion leaves is used when it is at least this many
/// standard errors.
const STOP_SIGMA: f64 = 2.0;
/// Fewest stops (motion ending in a still sample) to fit it from.
const MIN_STOPS: f64 = 5.0;

/// Fits a calibration from the recordings.
pub fn fit(inputs: &[FitInput], opts: &FitOptions) -> Result<Fitted, CalibError> {
    let recordings = segment_all(inputs, opts)?;
    let survey = survey(&recordings);
    let bias_tempco = still_bias_tempco(&survey, &opts.fixed);
    require_motion(&survey)?;
    let tilt = fit_tilt(&survey, &opts.fixed)?;
    let chunks = chunk::cut(&recordings, [tilt[0].value, tilt[1].value], opts);
    let rows = Rows::new(&chunks, &opts.fixed, bias_tempco.as_ref());
    let (cols, mut notes) = choose_columns(&rows.normal, &chunks, &opts.fixed)?;
    let startup_se: Vec<f64> = recordings.iter().map(|d| d.startup_se_z).collect();
    let mut r = regress(&rows, &cols, opts, &startup_se)?;
    if matches!(opts.classifier, Classifier::Pipeline(_)) {
        r = fit_stops(&rows, &chunks, opts, &cols, &startup_se, r, &mut notes)?;
    }
    let mut fitted = Fitted {
        scale_z: r.scale_z,
        tilt_xz: tilt[0],
        tilt_yz: tilt[1],
        k0_dps: r.k0,
        k_vibration: r.k_vibration,
        k0_kv_correlation: r.k0_kv_correlation,
        k_temperature: r.k_temperature,
        stop_deg: r.stop_deg,
        delay_s: r.delay_s,
        bias_tempco,
        rows: rows.normal.rows,
        residual_rms_deg: r.residual_rms_deg,
        mean_vibration: chunks.mean_vibration(),
        vibration_range: percentile_range(rows.vibration),
        notes,
    };
    if let Classifier::Pipeline(cfg) = &opts.classifier {
        refine::refine_in_loop(&recordings, cfg, &mut fitted);
    }
    Ok(fitted)
}

/// Step 1: every recording needs something to fit against and a still start.
fn segment_all<'a>(
    inputs: &'a [FitInput],
    opts: &FitOptions,
) -> Result<Vec<SegmentedRecording<'a>>, CalibError> {
    if inputs.is_empty() {
        return Err(CalibError::NoRecordings);
    }
    let mut out = Vec::with_capacity(inputs.len());
    for input in inputs {
        if !input.has_truth() && input.expected_net_rotation_deg.is_none() {
            return Err(CalibError::NothingToFitAgainst {
                name: input.name.clone(),
            });
        }
        out.push(segment(input, opts)?);
    }
    Ok(out)
}

/// What the samples after start-up show before any chunking.
#[derive(Clone, Debug, Default)]
struct Survey {
    /// x and y on z over the motion samples of every file (same mounting).
    tilt: [SlopeFit; 2],
    /// z against relative temperature over the still samples.
    still: SlopeFit,
    still_t_min: f64,
    still_t_max: f64,
    still_s: f64,
    turned_deg: f64,
    motion_s: f64,
}

/// Step 2: tilt from the motion samples, and the still bias against
/// temperature from the still samples: the zero-rate change the pipeline
/// carries through motion.
fn survey(recordings: &[SegmentedRecording]) -> Survey {
    let mut s = Survey {
        still_t_min: f64::INFINITY,
        still_t_max: f64::NEG_INFINITY,
        ..Survey::default()
    };
    for d in recordings {
        let recs = &d.input.records;
        for i in d.start..recs.len() {
            let w = d.w(i);
            let dt = (recs[i].t_s - recs[i - 1].t_s).max(0.0);
            if d.moving(i, &w) {
                s.tilt[0].push(w[2], w[0]);
                s.tilt[1].push(w[2], w[1]);
                s.turned_deg += w[2].abs() * dt;
                s.motion_s += dt;
            } else {
                let temp = d.temp(i);
                s.still.push(temp, w[2]);
                s.still_t_min = s.still_t_min.min(temp);
                s.still_t_max = s.still_t_max.max(temp);
                s.still_s += dt;
            }
        }
    }
    s
}

/// Step 3: the still bias slope, when the still data span enough
/// temperature and time.
fn still_bias_tempco(survey: &Survey, fixed: &Fixed) -> Option<Estimate> {
    match fixed.bias_tempco {
        Some(v) => Some(Estimate::fixed(v)),
        None if survey.still_t_max - survey.still_t_min >= MIN_TEMP_SPAN_C
            && survey.still_s >= MIN_STILL_S =>
        {
            survey.still.solve().map(|(v, se)| Estimate::fitted(v, se))
        }
        None => None,
    }
}

/// The motion bias needs motion to be seen in.
fn require_motion(survey: &Survey) -> Result<(), CalibError> {
    if survey.motion_s < MIN_MOTION_S {
        return Err(CalibError::TooLittleMotion {
            motion_s: survey.motion_s,
        });
    }
    Ok(())
}

/// Step 4: the tilt (a_xz, a_yz), fitted unless fixed.
fn fit_tilt(survey: &Survey, fixed: &Fixed) -> Result<[Estimate; 2], CalibError> {
    let mut tilt = [Estimate::fixed(0.0); 2];
    for (k, (param, fixed)) in [("tilt_xz", fixed.tilt_xz), ("tilt_yz", fixed.tilt_yz)]
        .into_iter()
        .enumerate()
    {
        tilt[k] = match fixed {
            Some(v) => Estimate::fixed(v),
            None => {
                if survey.turned_deg < MIN_TURNED_DEG {
                    return Err(CalibError::TooFewTurnsForTilt {
                        param,
                        turned_deg: survey.turned_deg,
                    });
                }
                let (v, se) = survey.tilt[k]
                    .solve()
                    .ok_or(CalibError::RateDoesNotVary { param })?;
                Estimate::fitted(v, se)
            }
        };
    }
    Ok(tilt)
}

/// Step 5: the chunks as weighted regression rows (weight 1/T: angle random
/// walk grows with T), the fixed parameters and the still bias slope moved to
/// the left-hand side.
struct Rows {
    normal: Normal<NPAR>,
    /// Each row's mean vibration, (deg/s)^2.
    vibration: Vec<f64>,
    /// Each row as regressed: columns, left-hand side, weight, recording,
    /// duration (for the standard errors).
    each: Vec<Row>,
}

#[derive(Clone, Copy, Debug)]
struct Row {
    x: [f64; NPAR],
    y: f64,
    w: f64,
    file: usize,
    t: f64,
    /// When the row ends after its recording's start-up mean, s.
    at: f64,
}

impl Rows {
    fn new(chunks: &Chunks, fx: &Fixed, bias_tempco: Option<&Estimate>) -> Self {
        let mut rows = Rows {
            normal: Normal::default(),
            vibration: Vec::with_capacity(chunks.rows.len()),
            each: Vec::with_capacity(chunks.rows.len()),
        };
        let fixed = [
            fx.scale_z.map(|s| s - 1.0),
            None,
            fx.k_vibration,
            fx.k_temperature,
            // A fixed value is all the stops'.
            fx.stop_deg.map(|_| 0.0),
            fx.stop_deg,
            None,
        ];
        for c in &chunks.rows {
            let x = [
                c.truth,
                c.t,
                c.vib,
                c.temp,
                c.starts,
                c.stops,
                -c.rate_change,
            ];
            let mut y = c.meas - c.truth;
            for (xi, f) in x.iter().zip(fixed) {
                if let Some(f) = f {
                    y -= f * xi;
                }
            }
            // The still bias moves with temperature in motion too: what is
            // left is the motion bias proper.
            if let Some(b) = bias_tempco {
                y -= b.value * c.temp;
            }
            rows.normal.push(x, y, 1.0 / c.t);
            rows.vibration.push(c.vib / c.t);
            rows.each.push(Row {
                x,
                y,
                w: 1.0 / c.t,
                file: c.file,
                t: c.t,
                at: c.at_s,
            });
        }
        rows
    }
}

/// Step 6: which columns the rows determine, in order of need. A needed
/// column they cannot determine is refused; an optional one is left out
/// with a note.
fn choose_columns(
    normal: &Normal<NPAR>,
    chunks: &Chunks,
    fx: &Fixed,
) -> Result<(Vec<usize>, Vec<String>), CalibError> {
    let mut notes = Vec::new();
    let mut cols = vec![K0];
    if fx.scale_z.is_none() {
        let turned_deg = chunks.truth_turned_deg + chunks.net_turned_deg;
        if turned_deg < MIN_TURNED_DEG {
            return Err(CalibError::TooFewTurnsForScale { turned_deg });
        }
        let ind = normal.independence(&cols, SCALE);
        if ind < MIN_INDEPENDENCE {
            return Err(CalibError::ScaleConfounded {
                independent_pct: ind * 100.0,
            });
        }
        cols.push(SCALE);
    }
    // The gyro runs behind the truth (the chip's low-pass, a few ms; the
    // stamps): a row that starts a turn misses rate x delay of it, the one
    // that ends the turn gains it. Rows ending in a turn's ramp-up and
    // others in its ramp-down weigh those differently, and the scale took
    // them for a 0.03-0.04 % error whenever stops cut the motion (quiet
    // pauses). A nuisance term: fitted when the rows' rate changes say
    // it, not written to the file (the heading lags, it does not drift).
    if normal.independence(&cols, DELAY) >= MIN_INDEPENDENCE_OPTIONAL {
        cols.push(DELAY);
    }
    if fx.k_vibration.is_none() {
        let ind = normal.independence(&cols, KV);
        if ind >= MIN_INDEPENDENCE_OPTIONAL {
            cols.push(KV);
        } else {
            notes.push(format!(
                "k_vibration not fitted: the vibration hardly varies between motion chunks \
                 ({:.1} % independent of the motion time); the motion bias is k0 alone",
                ind * 100.0
            ));
        }
    }
    if fx.k_temperature.is_none() {
        let span = chunks.temp_max - chunks.temp_min;
        let ind = normal.independence(&cols, KT);
        if span >= MIN_TEMP_SPAN_C && ind >= MIN_INDEPENDENCE_OPTIONAL {
            cols.push(KT);
        } else {
            notes.push(format!(
                "k_temperature not fitted: the recordings span {:.1} degC in motion (at least \
                 {MIN_TEMP_SPAN_C} needed)",
                span.max(0.0)
            ));
        }
    }
    Ok((cols, notes))
}

/// The chunk regression's estimates.
struct Regression {
    scale_z: Estimate,
    k0: Estimate,
    k_vibration: Option<Estimate>,
    /// Correlation of the k0 and k_vibration estimates (both fitted).
    k0_kv_correlation: Option<f64>,
    k_temperature: Option<Estimate>,
    stop_deg: Option<Estimate>,
    delay_s: Option<Estimate>,
    residual_rms_deg: f64,
}

/// Step 6b: what each motion leaves in the heading beyond the bias in
/// motion times its duration. The motors spin up after the motion starts
/// and down before the pipeline calls the robot still (or the other way
/// round): the bias in motion acts for less (or more) time than the
/// pipeline subtracts it over. On the simulator's robot, with a constant
/// shift of 1 deg/s while the motors run, each motion leaves about 0.26
/// deg. Without these columns, recordings with different stop rates (a
/// spin, a paper test) give k0 different values and the fit makes up a
/// vibration slope from it. The pipeline takes it back as it enters still
/// ([`crate::pipeline::Calibration::motion_bias_stop_deg`]).
///
/// Two columns, the starts in the rows they begin in and the stops in the
/// rows they end in (each where its part of the error arises); the file
/// holds their sum. Fitted with the pipeline's classification only (the
/// one that applies it), when the rows hold enough stops, the columns are
/// independent and the sum is determined (at least [`STOP_SIGMA`]
/// standard errors: it is taken back at every stop, so an undetermined one
/// adds its error once per stop).
fn fit_stops(
    rows: &Rows,
    chunks: &Chunks,
    opts: &FitOptions,
    cols: &[usize],
    startup_se: &[f64],
    first: Regression,
    notes: &mut Vec<String>,
) -> Result<Regression, CalibError> {
    if let Some(v) = opts.fixed.stop_deg {
        return Ok(Regression {
            stop_deg: Some(Estimate::fixed(v)),
            ..first
        });
    }
    let stops: f64 = chunks.rows.iter().map(|c| c.stops).sum();
    if stops < MIN_STOPS {
        notes.push(format!(
            "motion_bias_stop_deg not fitted: the recordings stop {stops} times in motion \
             (at least {MIN_STOPS} needed)"
        ));
        return Ok(first);
    }
    let mut with = cols.to_vec();
    with.extend([STARTS, STOPS]);
    let ind = [STARTS, STOPS].map(|c| {
        let others: Vec<usize> = with.iter().copied().filter(|&k| k != c).collect();
        rows.normal.independence(&others, c)
    });
    if ind.iter().any(|&i| i < MIN_INDEPENDENCE_OPTIONAL) {
        notes.push(format!(
            "motion_bias_stop_deg not fitted: the starts and stops hardly vary apart from the \
             motion time ({:.1} % and {:.1} % independent)",
            ind[0] * 100.0,
            ind[1] * 100.0
        ));
        return Ok(first);
    }
    let next = regress(rows, &with, opts, startup_se)?;
    let stop = next.stop_deg.expect("stop columns fitted");
    // Determined: a standard error, and the value at least STOP_SIGMA of
    // them (false for a NaN).
    let determined = stop
        .std_err
        .is_some_and(|se| stop.value.abs() >= STOP_SIGMA * se);
    if !determined {
        notes.push(format!(
            "motion_bias_stop_deg not fitted: the stops do not determine it ({}, under \
             {STOP_SIGMA} standard errors)",
            stop.describe("deg", 4)
        ));
        return Ok(first);
    }
    Ok(next)
}

/// Step 7: the solve over the chosen columns, with standard errors that
/// hold (`covariance`).
fn regress(
    rows: &Rows,
    cols: &[usize],
    opts: &FitOptions,
    startup_se: &[f64],
) -> Result<Regression, CalibError> {
    let normal = &rows.normal;
    let fx = &opts.fixed;
    let sol = normal.solve(cols).ok_or(CalibError::DegenerateRows)?;
    let rss = normal.residual(cols, sol.beta.as_slice());
    let dof = normal.rows as f64 - cols.len() as f64;
    let cov = (dof > 0.0).then(|| covariance(rows, cols, &sol, startup_se, wander_q(opts)));
    let est = |col: usize| -> Option<Estimate> {
        let k = cols.iter().position(|&c| c == col)?;
        Some(Estimate::fitted(
            sol.beta[k],
            cov.as_ref().map(|c| c[(k, k)].max(0.0).sqrt()),
        ))
    };
    let scale_z = match fx.scale_z {
        Some(v) => Estimate::fixed(v),
        None => {
            let e = est(SCALE).expect("scale column fitted");
            Estimate {
                value: 1.0 + e.value,
                ..e
            }
        }
    };
    let k0_kv_correlation = match (
        cov.as_ref(),
        cols.iter().position(|&c| c == K0),
        cols.iter().position(|&c| c == KV),
    ) {
        (Some(c), Some(a), Some(b)) if fx.k_vibration.is_none() => {
            let d = (c[(a, a)] * c[(b, b)]).sqrt();
            (d > 0.0).then(|| (c[(a, b)] / d).clamp(-1.0, 1.0))
        }
        _ => None,
    };
    Ok(Regression {
        scale_z,
        k0: est(K0).expect("k0 column fitted"),
        k0_kv_correlation,
        k_vibration: fx.k_vibration.map(Estimate::fixed).or_else(|| est(KV)),
        k_temperature: fx.k_temperature.map(Estimate::fixed).or_else(|| est(KT)),
        stop_deg: stop_sum(cols, &sol.beta, cov.as_ref()),
        delay_s: est(DELAY),
        // Weighted residual per row, scaled back to a 1 s chunk.
        residual_rms_deg: (rss / normal.rows.max(1) as f64 * opts.chunk_s).sqrt(),
    })
}

/// What the file holds: the start's and the stop's columns added, with the
/// standard error of the sum (their covariance counted).
fn stop_sum(
    cols: &[usize],
    beta: &nalgebra::DVector<f64>,
    cov: Option<&nalgebra::DMatrix<f64>>,
) -> Option<Estimate> {
    let a = cols.iter().position(|&c| c == STARTS)?;
    let b = cols.iter().position(|&c| c == STOPS)?;
    let se = cov.map(|c| (c[(a, a)] + c[(b, b)] + 2.0 * c[(a, b)]).max(0.0).sqrt());
    Some(Estimate::fitted(beta[a] + beta[b], se))
}

/// How fast the still bias wanders from a recording's start-up mean,
/// (deg/s)^2 per s: the pipeline's own bias random walk
/// (`[pipeline.kalman] bias_rw_dps_per_sqrt_s`, squared).
fn wander_q(opts: &FitOptions) -> f64 {
    let rw = match &opts.classifier {
        Classifier::Pipeline(cfg) => cfg.kalman.bias_rw_dps_per_sqrt_s,
        Classifier::Paper => {
            crate::pipeline::kalman::KalmanConfig::default().bias_rw_dps_per_sqrt_s
        }
    };
    if rw.is_finite() { rw * rw } else { 0.0 }
}

/// The covariance of the estimates, from three sources the plain residual
/// formula misses:
/// - the rows of one recording are correlated (the still bias wanders over
///   minutes, so neighbouring chunks err alike): a heteroscedasticity and
///   autocorrelation consistent (Newey-West, Bartlett kernel over
///   [`CORRELATION_SPAN_S`]) sandwich within each recording;
/// - every row of a recording is relative to its start-up mean, whose own
///   error `startup_se` (deg/s) shifts all of them by se x T: its effect on
///   the estimates is exact, A^-1 (sum of that recording's w x T) se;
/// - after the start-up the still bias wanders away from that mean (a
///   random walk of `q` (deg/s)^2 per s: variance q x t at t s after it),
///   and a wander slow against a recording's length leaves no trace in its
///   residuals, since the fit takes it for motion bias (on the simulator's
///   units, whose bias wanders by 0.01-0.02 dps over minutes, the
///   standard errors of the bias in motion were 2.3 times too small without
///   it, over the accuracy sweep's calibrations). Row i of a recording errs
///   by b(at_i) T_i, and cov(b(s), b(t)) = q min(s, t), so the recording
///   adds A^-1 (q sum_k (at_k - at_(k-1)) S_k S_k^T) A^-1, S_k the sum of
///   w x T x the row over the rows from k on (in time order).
fn covariance(
    rows: &Rows,
    cols: &[usize],
    sol: &super::lsq::Solution,
    startup_se: &[f64],
    q: f64,
) -> nalgebra::DMatrix<f64> {
    use nalgebra::{DMatrix, DVector};
    let n = cols.len();
    let ainv = &sol.cov;
    // Scores g = w x e per row, in order.
    let mut meat = DMatrix::<f64>::zeros(n, n);
    let mut shift: Vec<DVector<f64>> = vec![DVector::zeros(n); startup_se.len()];
    let mut wander = DMatrix::<f64>::zeros(n, n);
    let mut start = 0;
    let each = &rows.each;
    while start < each.len() {
        let file = each[start].file;
        let end = start + each[start..].iter().take_while(|r| r.file == file).count();
        let block = &each[start..end];
        let g: Vec<DVector<f64>> = block
            .iter()
            .map(|r| {
                let fit: f64 = cols
                    .iter()
                    .enumerate()
                    .map(|(k, &c)| sol.beta[k] * r.x[c])
                    .sum();
                let e = r.y - fit;
                DVector::from_fn(n, |k, _| r.w * r.x[cols[k]] * e)
            })
            .collect();
        let mean_t = block.iter().map(|r| r.t).sum::<f64>() / block.len() as f64;
        let lags = ((CORRELATION_SPAN_S / mean_t.max(1e-3)).round() as usize).min(block.len() - 1);
        for (i, gi) in g.iter().enumerate() {
            meat += gi * gi.transpose();
            for l in 1..=lags.min(i) {
                let k = 1.0 - l as f64 / (lags as f64 + 1.0);
                let gj = &g[i - l];
                meat += (gi * gj.transpose() + gj * gi.transpose()) * k;
            }
        }
        if q > 0.0 {
            // Going back in time, `tail` sums the rows after this one (none
            // after the last, whose own interval is then empty).
            let mut tail = DVector::<f64>::zeros(n);
            let mut later = block[block.len() - 1].at;
            for r in block.iter().rev() {
                wander += &tail * tail.transpose() * (q * (later - r.at).max(0.0));
                for k in 0..n {
                    tail[k] += r.w * r.x[cols[k]] * r.t;
                }
                later = r.at;
            }
            wander += &tail * tail.transpose() * (q * later.max(0.0));
        }
        if let Some(s) = shift.get_mut(file) {
            for r in block {
                for k in 0..n {
                    s[k] += r.w * r.x[cols[k]] * r.t;
                }
            }
        }
        start = end;
    }
    let mut cov = ainv * meat * ainv;
    // Small samples: the residuals understate the errors by dof / rows.
    let rows_n = each.len() as f64;
    cov *= rows_n / (rows_n - n as f64).max(1.0);
    for (s, se) in shift.iter().zip(startup_se) {
        let d = ainv * s * *se;
        cov += &d * d.transpose();
    }
    cov += ainv * wander * ainv;
    cov
}

/// The 5th and 95th percentiles (0, 0 when empty).
fn percentile_range(mut v: Vec<f64>) -> (f64, f64) {
    if v.is_empty() {
        return (0.0, 0.0);
    }
    v.sort_by(f64::total_cmp);
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
    (at(0.05), at(0.95))
}

#[cfg(test)]
mod tests {
    use super::super::testing::{Unit, paper_opts, paper_test, record, unit};
    use super::*;

    /// `motions` motions of three rows each (1-2.2 s, turning 90 deg/s
    /// either way), with a bias in motion of 0.4 deg/s and `start` / `stop`
    /// deg left in the first and last row of each, plus 0.02 deg of noise.
    fn stop_chunks(motions: usize, start: f64, stop: f64) -> Chunks {
        let mut rows = Vec::new();
        let mut rng = rand_pcg::Pcg64::seed_from_u64(7);
        use rand::{Rng, SeedableRng};
        for m in 0..motions {
            for k in 0..3 {
                let t = 1.0 + 1.2 * rng.random::<f64>();
                let truth = if m % 2 == 0 { 90.0 } else { -90.0 } * t;
                let (first, last) = (k == 0, k == 2);
                let mut meas = truth + 0.4 * t + 0.02 * (rng.random::<f64>() - 0.5) * 3.46;
                meas += if first { start } else { 0.0 } + if last { stop } else { 0.0 };
                rows.push(chunk::Chunk {
                    meas,
                    truth,
                    t,
                    starts: if first { 1.0 } else { 0.0 },
                    stops: if last { 1.0 } else { 0.0 },
                    ..chunk::Chunk::default()
                });
            }
        }
        Chunks {
            rows,
            truth_turned_deg: 1e4,
            ..Chunks::default()
        }
    }

    fn fit_stop_chunks(c: &Chunks) -> (Regression, Vec<String>) {
        let opts = FitOptions::default();
        let rows = Rows::new(c, &opts.fixed, None);
        let (cols, mut notes) = choose_columns(&rows.normal, c, &opts.fixed).unwrap();
        let first = regress(&rows, &cols, &opts, &[0.0]).unwrap();
        let r = fit_stops(&rows, c, &opts, &cols, &[0.0], first, &mut notes).unwrap();
        (r, notes)
    }

    #[test]
    fn the_still_bias_wander_after_start_up_widens_k0_as_a_random_walks_mean() {
        // N rows of 1 s at 1..N s after the start-up mean, k0 alone: a
        // random walk of q per s adds q (N + 1)(2N + 1) / 6N to k0's
        // variance (the variance of its mean over the rows), whatever the
        // residuals say; rows all at 0 s add nothing.
        let n = 50;
        let mut c = Chunks::default();
        for i in 0..n {
            c.rows.push(chunk::Chunk {
                meas: 0.3 + 0.01 * ((i * 7) % 5) as f64,
                t: 1.0,
                at_s: (i + 1) as f64,
                ..chunk::Chunk::default()
            });
        }
        let opts = FitOptions::default();
        let rows = Rows::new(&c, &opts.fixed, None);
        let sol = rows.normal.solve(&[K0]).unwrap();
        let q = 1e-6;
        let with = covariance(&rows, &[K0], &sol, &[0.0], q)[(0, 0)];
        let without = covariance(&rows, &[K0], &sol, &[0.0], 0.0)[(0, 0)];
        let nf = n as f64;
        let expected = q * (nf + 1.0) * (2.0 * nf + 1.0) / (6.0 * nf);
        let ratio = (with - without) / expected;
        assert!((ratio - 1.0).abs() < 1e-9, "{ratio}");
        for r in &mut c.rows {
            r.at_s = 0.0;
        }
        let rows = Rows::new(&c, &opts.fixed, None);
        let at_start = covariance(&rows, &[K0], &sol, &[0.0], q)[(0, 0)];
        assert!((at_start - without).abs() < 1e-15, "{at_start} {without}");
        // The default options take the pipeline's bias random walk.
        assert_eq!(wander_q(&opts), 1e-6);
    }

    #[test]
    fn the_gyros_delay_behind_the_truth_is_fitted_and_does_not_bias_the_scale() {
        // Each motion: a row that starts the turn (rate 0 -> 90), one inside
        // it and one that ends it (90 -> 0, slowing down: half the mean
        // rate); the gyro runs 10 ms behind the truth. Without the delay's
        // column the scale takes the rows' unequal share of it for an error.
        let mut c = stop_chunks(40, 0.0, 0.0);
        for (i, r) in c.rows.iter_mut().enumerate() {
            let rate = r.truth / r.t;
            let k = i % 3;
            if k == 2 {
                let noise = r.meas - r.truth - 0.4 * r.t;
                r.truth *= 0.5;
                r.meas = r.truth + 0.4 * r.t + noise;
            }
            r.rate_change = match k {
                0 => rate,
                2 => -rate,
                _ => 0.0,
            };
            r.meas -= 0.01 * r.rate_change;
        }
        let opts = FitOptions::default();
        let rows = Rows::new(&c, &opts.fixed, None);
        let (cols, _) = choose_columns(&rows.normal, &c, &opts.fixed).unwrap();
        assert!(cols.contains(&DELAY), "{cols:?}");
        let r = regress(&rows, &cols, &opts, &[0.0]).unwrap();
        let d = r.delay_s.expect("delay fitted");
        assert!((d.value - 0.01).abs() < 0.001, "{d:?}");
        let se = r.scale_z.std_err.unwrap();
        assert!((r.scale_z.value - 1.0).abs() < 3.0 * se, "{:?}", r.scale_z);
        let plain = regress(&rows, &[K0, SCALE], &opts, &[0.0]).unwrap();
        let off = (plain.scale_z.value - 1.0).abs();
        assert!(off > 10.0 * se, "{:?}", plain.scale_z);
    }

    #[test]
    fn what_each_motion_leaves_is_fitted_apart_from_the_bias_in_motion() {
        let (r, _) = fit_stop_chunks(&stop_chunks(40, 0.1, 0.16));
        let stop = r.stop_deg.expect("fitted");
        let se = stop.std_err.unwrap();
        assert!(
            (stop.value - 0.26).abs() < 3.0 * se && se < 0.02,
            "{stop:?}"
        );
        assert!((r.k0.value - 0.4).abs() < 0.01, "{:?}", r.k0);
        // Without the columns the same rows give k0 the stops' share.
        let rows = Rows::new(&stop_chunks(40, 0.1, 0.16), &Fixed::default(), None);
        let plain = regress(&rows, &[K0, SCALE], &FitOptions::default(), &[0.0]).unwrap();
        assert!(plain.k0.value > 0.45, "{:?}", plain.k0);
    }

    #[test]
    fn what_each_motion_leaves_is_not_fitted_from_a_few_stops_nor_when_not_determined() {
        let (r, notes) = fit_stop_chunks(&stop_chunks(3, 0.1, 0.16));
        assert!(r.stop_deg.is_none());
        assert!(
            notes.iter().any(|n| n.contains("stop 3 times")),
            "{notes:?}"
        );
        let (r, notes) = fit_stop_chunks(&stop_chunks(40, 0.0, 0.0));
        assert!(r.stop_deg.is_none(), "{:?}", r.stop_deg);
        assert!(
            notes.iter().any(|n| n.contains("do not determine")),
            "{notes:?}"
        );
    }

    #[test]
    fn known_motion_bias_scale_and_tilt_are_recovered_within_their_uncertainty() {
        let u = unit();
        let input = record(&u, &paper_test(6, 2.0), 1, true);
        let f = fit(&[input], &paper_opts()).unwrap();
        let check = |name: &str, e: Estimate, truth: f64| {
            let se = e.std_err.unwrap();
            assert!(
                se > 0.0 && se < 0.05 * truth.abs().max(0.1),
                "{name}: se {se}"
            );
            assert!(
                (e.value - truth).abs() < 4.0 * se,
                "{name}: {} +- {se} vs {truth}",
                e.value
            );
        };
        check("k0", f.k0_dps, u.k0);
        check("scale_z", f.scale_z, u.scale);
        check("tilt_xz", f.tilt_xz, u.tilt[0]);
        check("tilt_yz", f.tilt_yz, u.tilt[1]);
        assert!(
            f.k_vibration.is_none(),
            "one vibration level cannot give k1"
        );
        assert!(f.notes.iter().any(|n| n.contains("k_vibration")));
        assert!(f.k_temperature.is_none());
    }

    #[test]
    fn one_recording_states_k0_as_well_as_its_start_up_mean_allows() {
        // A motion bias three start-up standard errors from 0: one recording
        // is all `calibrate` gets, and its k0 must survive shrinkage.
        let noise_sd = 0.3;
        let se_startup = noise_sd / (10.0f64 * 95.0).sqrt();
        let u = Unit {
            k0: 3.0 * se_startup,
            noise_sd,
            ..unit()
        };
        let input = record(&u, &paper_test(12, 0.0), 4, true);
        let f = fit(&[input], &FitOptions::default()).unwrap();
        let se = f.k0_dps.std_err.unwrap();
        assert!(
            se > 0.7 * se_startup && se < 1.5 * se_startup,
            "k0 se {se} vs start-up {se_startup}"
        );
        assert!(
            (f.k0_dps.value - u.k0).abs() < 4.0 * se,
            "{} +- {se} vs {} ({:?})",
            f.k0_dps.value,
            u.k0,
            f.notes
        );
        assert!(
            f.k0_dps.value > 0.3 * u.k0,
            "{} shrunk away",
            f.k0_dps.value
        );
    }

    #[test]
    fn still_bias_slope_with_temperature_comes_from_the_still_samples() {
        let u = Unit {
            warm_c_per_min: 1.0,
            tempco: 0.03,
            ..unit()
        };
        // A 5-minute still warm-up, then the paper's test.
        let mut segs = vec![(10.0, 0.0, 0.0), (300.0, 0.0, 0.0)];
        segs.extend(paper_test(4, 2.0).into_iter().skip(1));
        let f = fit(&[record(&u, &segs, 11, true)], &paper_opts()).unwrap();
        let b = f.bias_tempco.expect("bias_tempco fitted");
        // Temperature is read in whole degrees: allow for the quantisation.
        assert!((b.value - 0.03).abs() < 0.005, "{b:?}");
        // With the still slope taken out, the motion bias is the unit's.
        assert!((f.k0_dps.value - u.k0).abs() < 0.03, "{:?}", f.k0_dps);
        let cal = f.calibration();
        let tempco = cal.bias_tempco_dps_per_c.unwrap();
        assert!((tempco - b.value / f.scale_z.value).abs() < 1e-12);
    }

    #[test]
    fn vibration_dependence_is_fitted_when_vibration_varies() {
        let u = Unit { kv: 0.1, ..unit() };
        let mut segs = paper_test(4, 0.5);
        segs.extend(paper_test(4, 3.0).into_iter().skip(1));
        let input = record(&u, &segs, 2, true);
        let f = fit(&[input], &paper_opts()).unwrap();
        let kv = f.k_vibration.expect("k_vibration fitted");
        let se = kv.std_err.unwrap();
        assert!(
            (kv.value - 0.1).abs() < 4.0 * se + 0.01,
            "{} +- {se}",
            kv.value
        );
        let k0 = f.k0_dps;
        assert!(
            (k0.value - 0.37).abs() < 4.0 * k0.std_err.unwrap() + 0.02,
            "{k0:?}"
        );
    }

    #[test]
    fn a_recording_without_turns_is_refused_naming_the_parameter() {
        let segs = [(10.0, 0.0, 0.0), (60.0, 0.0, 2.0)];
        let input = record(&unit(), &segs, 3, true);
        let e = fit(&[input], &paper_opts()).unwrap_err();
        assert!(e.is_bad_input());
        let msg = e.to_string();
        assert!(msg.contains("tilt_xz") && msg.contains("turn"), "{msg}");
    }

    #[test]
    fn no_turns_with_scale_and_tilt_fixed_fits_the_motion_bias_alone() {
        let segs = [(10.0, 0.0, 0.0), (60.0, 0.0, 2.0)];
        let input = record(&unit(), &segs, 4, true);
        let mut opts = paper_opts();
        for f in ["scale_z=1", "tilt_xz=0", "tilt_yz=0"] {
            opts.fixed.set(f).unwrap();
        }
        let f = fit(&[input], &opts).unwrap();
        let se = f.k0_dps.std_err.unwrap();
        assert!((f.k0_dps.value - 0.37).abs() < 4.0 * se, "{:?}", f.k0_dps);
        assert!(f.scale_z.fixed);
    }

    #[test]
    fn a_still_recording_is_refused_for_lack_of_motion() {
        let input = record(&unit(), &[(30.0, 0.0, 0.0)], 5, true);
        let e = fit(&[input], &paper_opts()).unwrap_err();
        assert!(e.is_bad_input());
        assert!(e.to_string().contains("k0"), "{e}");
    }

    #[test]
    fn net_rotation_in_one_direction_confounds_scale_with_motion_bias() {
        let segs = [(10.0, 0.0, 0.0), (8.0, 90.0, 1.0), (1.0, 0.0, 0.0)];
        let input = record(&unit(), &segs, 6, false);
        assert_eq!(input.expected_net_rotation_deg.map(f64::round), Some(720.0));
        let e = fit(&[input], &paper_opts()).unwrap_err();
        let msg = e.to_string();
        assert!(e.is_bad_input());
        assert!(
            msg.contains("scale_z") && msg.contains("confounded"),
            "{msg}"
        );
    }

    #[test]
    fn net_rotation_with_scale_fixed_gives_the_motion_bias() {
        let u = unit();
        let segs = [(10.0, 0.0, 0.0), (8.0, 90.0, 1.0), (1.0, 0.0, 0.0)];
        let input = record(&u, &segs, 7, false);
        let mut opts = paper_opts();
        opts.fixed.set("scale_z=1.01").unwrap();
        let f = fit(&[input], &opts).unwrap();
        // One row: no residual to estimate the error, but the value is exact
        // up to noise (0.3 dps white over 8 s: a few mdps).
        assert!(f.k0_dps.std_err.is_none());
        assert!((f.k0_dps.value - 0.37).abs() < 0.02, "{:?}", f.k0_dps);
    }

    #[test]
    fn a_recording_without_truth_or_net_rotation_is_refused_naming_the_file() {
        let mut input = record(&unit(), &paper_test(2, 1.0), 8, false);
        input.expected_net_rotation_deg = None;
        let e = fit(&[input], &paper_opts()).unwrap_err();
        assert!(e.is_bad_input());
        assert!(e.to_string().contains("synthetic-8"), "{e}");
    }

    #[test]
    fn a_start_that_is_not_still_is_refused() {
        let segs = [(5.0, 30.0, 1.0), (20.0, -30.0, 1.0)];
        let input = record(&unit(), &segs, 9, false);
        let e = fit(&[input], &paper_opts()).unwrap_err();
        assert!(e.is_bad_input());
        let msg = e.to_string();
        assert!(
            msg.contains("not start still") || msg.contains("not still"),
            "{msg}"
        );
    }

    #[test]
    fn the_survey_sees_the_tilt_as_the_slope_of_each_silent_axis_on_z() {
        let u = unit();
        let input = record(&u, &paper_test(4, 0.0), 51, true);
        let opts = paper_opts();
        let recs = segment_all(std::slice::from_ref(&input), &opts).unwrap();
        let s = survey(&recs);
        assert!(s.turned_deg > 4.0 * 2.0 * 360.0 * 0.95, "{}", s.turned_deg);
        assert!(
            s.motion_s > 30.0 && s.still_s < 5.0,
            "{} {}",
            s.motion_s,
            s.still_s
        );
        let tilt = fit_tilt(&s, &Fixed::default()).unwrap();
        // The sensor sees x = a_xz r and z = scale r: the slope is a / scale.
        assert!(
            (tilt[0].value - u.tilt[0] / u.scale).abs() < 1e-3,
            "{:?}",
            tilt[0]
        );
        assert!(
            (tilt[1].value - u.tilt[1] / u.scale).abs() < 1e-3,
            "{:?}",
            tilt[1]
        );
    }

    #[test]
    fn a_fixed_tilt_is_held_even_without_turns() {
        let s = Survey::default();
        let fixed = Fixed {
            tilt_xz: Some(0.01),
            tilt_yz: Some(-0.02),
            ..Fixed::default()
        };
        let tilt = fit_tilt(&s, &fixed).unwrap();
        assert_eq!(tilt, [Estimate::fixed(0.01), Estimate::fixed(-0.02)]);
        let e = fit_tilt(&s, &Fixed::default()).unwrap_err();
        assert!(matches!(
            e,
            CalibError::TooFewTurnsForTilt {
                param: "tilt_xz",
                ..
            }
        ));
    }

    #[test]
    fn the_still_slope_needs_two_degrees_and_a_minute_of_still_data() {
        let mut s = Survey {
            still_t_min: 0.0,
            still_t_max: 3.0,
            still_s: 30.0,
            ..Survey::default()
        };
        for k in 0..100 {
            let t = f64::from(k) * 0.03;
            s.still.push(t, 0.02 * t);
        }
        assert!(still_bias_tempco(&s, &Fixed::default()).is_none(), "30 s");
        s.still_s = 60.0;
        let e = still_bias_tempco(&s, &Fixed::default()).unwrap();
        assert!((e.value - 0.02).abs() < 1e-12 && !e.fixed);
        s.still_t_max = 1.0;
        assert!(still_bias_tempco(&s, &Fixed::default()).is_none(), "1 degC");
        let fixed = Fixed {
            bias_tempco: Some(0.5),
            ..Fixed::default()
        };
        assert_eq!(still_bias_tempco(&s, &fixed), Some(Estimate::fixed(0.5)));
    }

    #[test]
    fn a_fixed_parameter_is_no_column_of_the_regression() {
        let input = record(&unit(), &paper_test(4, 2.0), 52, true);
        let mut opts = paper_opts();
        let recs = segment_all(std::slice::from_ref(&input), &opts).unwrap();
        let chunks = chunk::cut(&recs, [0.0, 0.0], &opts);
        let rows = Rows::new(&chunks, &opts.fixed, None);
        let (cols, notes) = choose_columns(&rows.normal, &chunks, &opts.fixed).unwrap();
        // The delay is a nuisance term the rows' rate changes determine.
        assert_eq!(cols, [K0, SCALE, DELAY]);
        assert_eq!(notes.len(), 2, "{notes:?}");
        opts.fixed.set("scale_z=1").unwrap();
        opts.fixed.set("k_vibration=0").unwrap();
        opts.fixed.set("k_temperature=0").unwrap();
        let (cols, notes) = choose_columns(&rows.normal, &chunks, &opts.fixed).unwrap();
        assert_eq!(cols, [K0, DELAY]);
        assert!(notes.is_empty());
    }

    #[test]
    fn a_fixed_scale_moves_to_the_left_hand_side_of_each_row() {
        let c = chunk::Chunks {
            rows: vec![chunk::Chunk {
                meas: 101.0,
                truth: 100.0,
                t: 2.0,
                vib: 0.0,
                temp: 0.0,
                file: 0,
                ..chunk::Chunk::default()
            }],
            ..chunk::Chunks::default()
        };
        let fixed = Fixed {
            scale_z: Some(1.01),
            ..Fixed::default()
        };
        let rows = Rows::new(&c, &fixed, None);
        // y = 1 - 0.01 * 100 = 0, weight 1/2.
        assert!(rows.normal.b[K0].abs() < 1e-12, "{}", rows.normal.b[K0]);
        assert_eq!(rows.normal.a[K0][K0], 2.0);
        assert_eq!(rows.vibration, [0.0]);
    }

    #[test]
    fn percentiles_of_nothing_are_zero_and_of_many_the_5th_and_95th() {
        assert_eq!(percentile_range(Vec::new()), (0.0, 0.0));
        let v: Vec<f64> = (0..=100).rev().map(f64::from).collect();
        assert_eq!(percentile_range(v), (5.0, 95.0));
    }
}
