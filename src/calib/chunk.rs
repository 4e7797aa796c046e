//! The motion time cut into chunks (about `chunk_s`, ended at every still
//! period): each chunk's measured and true heading change, duration and
//! integrated vibration and temperature become one regression row.

use super::FitOptions;
use super::segment::SegmentedRecording;
use crate::pipeline::window::Window;

/// Change of the true rate between samples below which it is steady, deg/s.
const STEADY_DPS: f64 = 0.5;

/// Integrals over one chunk of motion.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(super) struct Chunk {
    /// sum(yaw dt), deg.
    pub meas: f64,
    /// Truth change, deg.
    pub truth: f64,
    /// Duration, s.
    pub t: f64,
    /// sum(vibr dt).
    pub vib: f64,
    /// sum(temp dt).
    pub temp: f64,
    /// The true rate's change over the chunk, deg/s (its rate at the last
    /// sample less that at the sample before its first): times the gyro's
    /// delay behind the truth (the chip's low-pass, the stamps), it is what
    /// the measured heading change lags the true one by.
    pub rate_change: f64,
    /// How many times motion ended into a still sample here.
    pub stops: f64,
    /// How many times motion began here after a still sample and ended
    /// later (a motion that runs to the end of its recording is not
    /// counted: the pipeline corrects for a motion at its stop).
    pub starts: f64,
    /// Index of the recording it comes from.
    pub file: usize,
    /// Time of its last sample after the middle of its recording's
    /// start-up window, s: how long the still bias has had to wander from
    /// the start-up mean every row is measured against.
    pub at_s: f64,
}

impl Chunk {
    fn add(&mut self, o: &Chunk) {
        self.meas += o.meas;
        self.truth += o.truth;
        self.t += o.t;
        self.vib += o.vib;
        self.temp += o.temp;
        self.rate_change += o.rate_change;
        self.stops += o.stops;
        self.starts += o.starts;
        self.at_s = self.at_s.max(o.at_s);
    }
}

/// The chunks of every recording, in order, and what they span.
#[derive(Clone, Debug, Default)]
pub(super) struct Chunks {
    /// Chunks of positive duration.
    pub rows: Vec<Chunk>,
    /// Turned angle by the truth column, deg.
    pub truth_turned_deg: f64,
    /// Turned angle of the net-rotation-only files, deg.
    pub net_turned_deg: f64,
    /// sum(vibr dt) and sum(dt) over the motion samples.
    pub vib_sum: f64,
    pub vib_t: f64,
    /// Lowest and highest relative temperature in motion, degC.
    pub temp_min: f64,
    pub temp_max: f64,
}

impl Chunks {
    /// Mean vibration over the motion samples, (deg/s)^2 (0 without motion).
    pub fn mean_vibration(&self) -> f64 {
        if self.vib_t > 0.0 {
            self.vib_sum / self.vib_t
        } else {
            0.0
        }
    }

    /// Ends `chunk` as a row (if it lasted) and starts the next; a start
    /// of motion still open in it moves with it.
    fn push(&mut self, chunk: &mut Chunk, file: usize, open: &mut Option<Opened>) {
        let pushed = chunk.t > 0.0;
        if pushed {
            self.rows.push(Chunk { file, ..*chunk });
        }
        if *open == Some(Opened::Current) {
            *open = pushed.then(|| Opened::Row(self.rows.len() - 1));
        }
        *chunk = Chunk::default();
    }

    /// Motion of recording `file` ended: the stop is counted on `chunk`,
    /// or on that recording's last row when `chunk` is empty (cut at the
    /// sample before).
    fn stop(&mut self, chunk: &mut Chunk, file: usize) {
        match self.rows.last_mut() {
            Some(last) if chunk.t <= 0.0 && last.file == file => last.stops += 1.0,
            _ => chunk.stops += 1.0,
        }
    }

    /// A start that never stopped (the recording ended in motion) is
    /// not counted.
    fn unstart(&mut self, chunk: &mut Chunk, open: Option<Opened>) {
        match open {
            Some(Opened::Current) => chunk.starts -= 1.0,
            Some(Opened::Row(i)) => self.rows[i].starts -= 1.0,
            None => {}
        }
    }
}

/// Where the motion that is going on began: in the chunk being built, or
/// in a row already pushed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum Opened {
    Current,
    Row(usize),
}

/// Cuts the motion of every recording into chunks, with the yaw rate taken
/// as the pipeline takes it given the tilt `a` = (a_xz, a_yz). A recording
/// with only a net rotation gives one chunk for its whole motion.
pub(super) fn cut(recordings: &[SegmentedRecording], a: [f64; 2], opts: &FitOptions) -> Chunks {
    let mut out = Chunks {
        temp_min: f64::INFINITY,
        temp_max: f64::NEG_INFINITY,
        ..Chunks::default()
    };
    let n_vib = |d: &SegmentedRecording| {
        (opts.vibration_window_s * d.input.measured_rate_hz())
            .round()
            .max(2.0) as usize
    };
    // The yaw rate as the pipeline takes it: the projection onto the
    // vertical the tilt gives (the silent axes' motion biases leak into it).
    let norm = (1.0 + a[0] * a[0] + a[1] * a[1]).sqrt();
    let yaw = |w: &[f64; 3]| (a[0] * w[0] + a[1] * w[1] + w[2]) / norm;
    for (file, d) in recordings.iter().enumerate() {
        let recs = &d.input.records;
        let n = n_vib(d);
        let mut vib = Window::<2>::new(n.max(2));
        let with_truth = d.input.has_truth();
        let mut chunk = Chunk::default();
        let mut whole = Chunk::default();
        let mut prev_truth_step: Option<f64> = None;
        // The true rate over the sample before, deg/s (0 where unknown).
        let mut prev_rate = 0.0;
        // Where the motion going on began (after a still sample).
        let mut open: Option<Opened> = None;
        // The still start-up comes before d.start.
        let mut was_still = true;
        let startup_mid_s = 0.5 * (recs[0].t_s + recs[d.start.saturating_sub(1)].t_s);
        for i in d.start..recs.len() {
            let w = d.w(i);
            vib.push([w[0] - a[0] * w[2], w[1] - a[1] * w[2]]);
            let dt = (recs[i].t_s - recs[i - 1].t_s).max(0.0);
            let truth_step = match (recs[i].truth_heading_deg, recs[i - 1].truth_heading_deg) {
                (Some(b), Some(a)) if a.is_finite() && b.is_finite() => Some(b - a),
                _ => None,
            };
            let rate = match truth_step {
                Some(step) if dt > 0.0 => step / dt,
                _ => 0.0,
            };
            let rate_change = rate - std::mem::replace(&mut prev_rate, rate);
            let moving = d.moving(i, &w);
            if !moving && !was_still {
                open = None;
                if with_truth {
                    out.stop(&mut chunk, file);
                } else {
                    whole.stops += 1.0;
                }
            }
            let started = moving && was_still;
            was_still = !moving;
            if !moving || (with_truth && truth_step.is_none()) {
                out.push(&mut chunk, file, &mut open);
                prev_truth_step = None;
                continue;
            }
            let vibr = match &d.pipeline {
                Some(m) => m[i].1,
                None => 0.5 * (vib.var(0) + vib.var(1)),
            };
            let temp = d.temp(i);
            out.vib_sum += vibr * dt;
            out.vib_t += dt;
            out.temp_min = out.temp_min.min(temp);
            out.temp_max = out.temp_max.max(temp);
            // Trapezoid: the truth is the heading at the sample times, so
            // pairing it with the rectangle sum would leave half a sample of
            // every rate change in the rows that cut a turn.
            let step = Chunk {
                meas: 0.5 * (yaw(&w) + yaw(&d.w(i - 1))) * dt,
                truth: truth_step.unwrap_or(0.0),
                t: dt,
                vib: vibr * dt,
                temp: temp * dt,
                rate_change,
                file,
                at_s: (recs[i].t_s - startup_mid_s).max(0.0),
                ..Chunk::default()
            };
            let target = if with_truth { &mut chunk } else { &mut whole };
            if started {
                target.starts += 1.0;
                open = Some(Opened::Current);
            }
            if with_truth {
                chunk.add(&step);
                out.truth_turned_deg += step.truth.abs();
                // Cut inside motion only where the true rate is steady (a
                // cut across a rate step would miscount a sample's turn).
                let steady = matches!(
                    (prev_truth_step, truth_step),
                    (Some(a), Some(b)) if (b - a).abs() <= STEADY_DPS * dt
                );
                if chunk.t >= opts.chunk_s && steady {
                    out.push(&mut chunk, file, &mut open);
                }
                prev_truth_step = truth_step;
            } else {
                whole.add(&step);
            }
        }
        // A motion running to the end is not given its lag back.
        if with_truth {
            out.unstart(&mut chunk, open.take());
            out.push(&mut chunk, file, &mut None);
        } else if let Some(net) = d.input.expected_net_rotation_deg {
            whole.starts -= if open.is_some() { 1.0 } else { 0.0 };
            whole.truth = net;
            out.net_turned_deg += net.abs();
            out.push(&mut whole, file, &mut None);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::super::segment::segment;
    use super::super::testing::{paper_opts, paper_test, record, unit};
    use super::*;

    #[test]
    fn chunks_last_about_chunk_s_and_add_up_to_the_turned_angle() {
        let input = record(&unit(), &paper_test(2, 0.0), 31, true);
        let opts = paper_opts();
        let s = segment(&input, &opts).unwrap();
        let c = cut(std::slice::from_ref(&s), [0.0, 0.0], &opts);
        assert!(c.rows.len() >= 12, "{} rows", c.rows.len());
        assert!(c.rows.iter().all(|r| r.t > 0.0 && r.t < 2.0 * opts.chunk_s));
        let truth: f64 = c.rows.iter().map(|r| r.truth.abs()).sum();
        // Two cycles of 360 deg left and right.
        assert!(
            (c.truth_turned_deg - 4.0 * 360.0).abs() < 5.0,
            "{}",
            c.truth_turned_deg
        );
        assert!((truth - c.truth_turned_deg).abs() < 1e-6 * truth);
        assert_eq!(c.net_turned_deg, 0.0);
    }

    #[test]
    fn every_motion_that_ends_counts_one_start_and_one_stop() {
        let opts = paper_opts();
        let count = |segs: &[(f64, f64, f64)], truth: bool| {
            let input = record(&unit(), segs, 34, truth);
            let s = segment(&input, &opts).unwrap();
            let c = cut(std::slice::from_ref(&s), [0.0, 0.0], &opts);
            let sum = |f: fn(&Chunk) -> f64| c.rows.iter().map(f).sum::<f64>();
            (sum(|r| r.starts), sum(|r| r.stops))
        };
        // Two cycles: four turns, each ending in a pause.
        assert_eq!(count(&paper_test(2, 0.0), true), (4.0, 4.0));
        // The true rate's changes add up to 0 from rest to rest, and the
        // rows that start a turn hold its rise.
        let input = record(&unit(), &paper_test(2, 0.0), 34, true);
        let s = segment(&input, &opts).unwrap();
        let c = cut(std::slice::from_ref(&s), [0.0, 0.0], &opts);
        let total: f64 = c.rows.iter().map(|r| r.rate_change).sum();
        assert!(total.abs() < 1e-9, "{total}");
        let first = c.rows.iter().find(|r| r.starts > 0.0).unwrap();
        assert!((first.rate_change - 90.0).abs() < 1.0, "{first:?}");
        // A last turn that runs to the end: its start is not counted.
        let mut segs = paper_test(1, 0.0);
        segs.push((2.0, 90.0, 0.0));
        assert_eq!(count(&segs, true), (2.0, 2.0));
        // The same in a net-rotation file's one row.
        assert_eq!(count(&segs, false), (2.0, 2.0));
        assert_eq!(count(&paper_test(2, 0.0), false), (4.0, 4.0));
    }

    #[test]
    fn a_net_rotation_file_gives_one_chunk_for_its_whole_motion() {
        let segs = [(10.0, 0.0, 0.0), (8.0, 90.0, 1.0), (1.0, 0.0, 0.0)];
        let input = record(&unit(), &segs, 32, false);
        let opts = paper_opts();
        let s = segment(&input, &opts).unwrap();
        let c = cut(std::slice::from_ref(&s), [0.0, 0.0], &opts);
        assert_eq!(c.rows.len(), 1);
        assert_eq!(c.rows[0].truth, input.expected_net_rotation_deg.unwrap());
        assert!(c.rows[0].t > 7.5, "{}", c.rows[0].t);
        assert_eq!(c.net_turned_deg, c.rows[0].truth.abs());
    }

    #[test]
    fn a_chunks_heading_error_is_the_motion_bias_times_its_duration() {
        // No noise, no scale error, no tilt: only k0 drives the error.
        let u = super::super::testing::Unit {
            noise_sd: 0.0,
            scale: 1.0,
            tilt: [0.0, 0.0],
            ..unit()
        };
        let input = record(&u, &paper_test(1, 0.0), 33, true);
        let opts = paper_opts();
        let s = segment(&input, &opts).unwrap();
        let c = cut(std::slice::from_ref(&s), [0.0, 0.0], &opts);
        for r in c.rows.iter().filter(|r| r.t > 0.5) {
            let err = r.meas - r.truth;
            // Counts are quantised to 8.75 mdps.
            assert!((err / r.t - u.k0).abs() < 0.02, "{err} over {} s", r.t);
        }
    }
}
