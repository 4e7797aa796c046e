//! What drift elimination's learnt reference carries of the bias in motion
//! (stages 13 and 14).
//!
//! A learnt reference is the heading at the start of the first long
//! straight run: it carries whatever the bias in motion had left in the
//! heading by then, while its estimate was still being learnt. Each later
//! change of the online estimate (offset and vibration slope, not the drift:
//! that is the still bias moving) says how much that was; the reference is
//! moved by it, and its std's bias-in-motion part becomes what the
//! estimate's uncertainty now leaves along the motion before (its seconds
//! and their relative vibration: an offset learnt at one vibration and a
//! slope learnt at another leave the motion at a third uncertain, whatever
//! the estimate's std at the latest period's vibration). Changes during the
//! first run, before it is learnt, are gathered for it.

use super::motion_bias::Regressors;

/// Seconds moved: in all, and weighted by the online slopes' regressors.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Moved {
    s: f64,
    x_s: Regressors,
}

/// The motion before a reference's run, the heading's std and its
/// bias-in-motion part at the run's start.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct RunStart {
    before: Moved,
    std_deg: f64,
    motion_std_deg: f64,
}

/// The learnt reference's account of the bias in motion it carries.
#[derive(Clone, Debug, Default)]
pub struct LearntReference {
    moved: Moved,
    /// The run that may become the reference, or the one that did.
    run: RunStart,
    /// The shift gathered for `run` before it is learnt, deg.
    pending_deg: f64,
    learnt: bool,
}

impl LearntReference {
    /// One moving sample: `dt` s, the online slopes' regressors `x`.
    pub fn moving(&mut self, dt: f64, x: Regressors) {
        self.moved.s += dt;
        self.moved.x_s = self.moved.x_s.add(x, dt);
    }

    /// A straight run starts, at heading std `std_deg`; `along(s, x_s)` is
    /// the std (deg) the estimate's uncertainty leaves along a motion of
    /// `s` seconds whose regressors integrate to `x_s`: while no reference
    /// is learnt, the run may become it.
    pub fn run_started(&mut self, std_deg: f64, along: impl FnOnce(f64, Regressors) -> f64) {
        if !self.learnt {
            let before = self.moved;
            self.run = RunStart {
                before,
                std_deg,
                motion_std_deg: along(before.s, before.x_s),
            };
            self.pending_deg = 0.0;
        }
    }

    /// The run under way became the reference: the shift to give it, deg
    /// (what the estimate's changes since the run started say).
    pub fn learnt(&mut self) -> f64 {
        self.learnt = true;
        self.pending_deg
    }

    /// The online estimate moved by `d_offset_dps` (offset) and
    /// `d_slopes` (the slopes, per unit of their regressors); `along` as for
    /// [`Self::run_started`], with the estimate's uncertainty now. Once a
    /// reference is learnt: the shift to give it, deg, and its new std,
    /// deg; before, the shift is gathered for the run under way.
    pub fn estimate_moved(
        &mut self,
        d_offset_dps: f64,
        d_slopes: Regressors,
        along: impl FnOnce(f64, Regressors) -> f64,
    ) -> Option<(f64, f64)> {
        let before = self.run.before;
        let shift = -(d_offset_dps * before.s
            + d_slopes.vibration * before.x_s.vibration
            + d_slopes.beyond * before.x_s.beyond);
        if !self.learnt {
            self.pending_deg += shift;
            return None;
        }
        let rest = (self.run.std_deg.powi(2) - self.run.motion_std_deg.powi(2)).max(0.0);
        let now = along(before.s, before.x_s);
        Some((shift, (rest + now * now).sqrt()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An estimate of offset std `k` and vibration slope std `v`,
    /// independent.
    fn along(k: f64, v: f64) -> impl Fn(f64, Regressors) -> f64 {
        move |s, x_s| ((k * s).powi(2) + (v * x_s.vibration).powi(2)).sqrt()
    }

    /// The vibration regressor `v` alone.
    fn xv(v: f64) -> Regressors {
        Regressors {
            vibration: v,
            beyond: 0.0,
        }
    }

    #[test]
    fn a_later_estimate_moves_the_reference_by_what_it_carried_and_its_std_with_it() {
        let mut r = LearntReference::default();
        // 20 s moved, regressor 0.5 over the last 10 s.
        for i in 0..2000 {
            r.moving(0.01, xv(if i >= 1000 { 0.5 } else { 0.0 }));
        }
        r.run_started(3.0, along(0.1, 0.0));
        // During the first run, before it is learnt: gathered.
        assert_eq!(r.estimate_moved(0.02, xv(0.0), along(0.08, 0.0)), None);
        r.moving(0.01, xv(0.5));
        assert!((r.learnt() + 0.02 * 20.0).abs() < 1e-9);
        // A later run does not move the span: it is the reference's.
        r.run_started(1.0, along(0.01, 0.0));
        let (shift, std) = r.estimate_moved(0.01, xv(0.04), along(0.05, 0.2)).unwrap();
        assert!((shift + 0.01 * 20.0 + 0.04 * 5.0).abs() < 1e-9, "{shift}");
        // 3 deg at the run's start, of which 0.1 x 20 s the bias in motion;
        // now 0.05 x 20 s and 0.2 x 5 s.
        let want = (9.0 - 2.0f64.powi(2) + 1.0 + 1.0).sqrt();
        assert!((std - want).abs() < 1e-9, "{std} {want}");
    }

    #[test]
    fn the_std_is_the_estimates_along_the_motion_before_not_at_the_latest_vibration() {
        // The reference's motion was at the offset's vibration (regressor
        // 0); the estimate has since learnt its slope at another level, so
        // its std there is small while the offset's stays large.
        let mut r = LearntReference::default();
        r.moving(20.0, xv(0.0));
        r.run_started(5.0, along(0.3, 0.5));
        r.learnt();
        let (_, std) = r.estimate_moved(0.0, xv(0.1), along(0.2, 0.01)).unwrap();
        assert!((std - 4.0).abs() < 1e-9, "{std}");
    }

    #[test]
    fn a_run_that_is_not_learnt_leaves_nothing_behind() {
        let mut r = LearntReference::default();
        r.moving(10.0, xv(0.0));
        r.run_started(2.0, along(0.1, 0.0));
        r.estimate_moved(0.05, xv(0.0), along(0.05, 0.0));
        // It ended short; the next run starts afresh.
        r.moving(5.0, xv(0.0));
        r.run_started(2.0, along(0.05, 0.0));
        assert_eq!(r.learnt(), 0.0);
    }
}
