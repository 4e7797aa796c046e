//! What drift elimination's learnt reference carries of the bias in motion
//! (stages 13 and 14).
//!
//! A learnt reference is the heading at the start of the first long
//! straight run: it carries whatever the bias in motion had left in the
//! heading by then, while its estimate was still being learnt. Each later
//! change of the online estimate (offset and vibration slope, not the drift:
//! that is the still bias moving) says how much that was; the reference is
//! moved by it, and its std's bias-in-motion part becomes the estimate's std
//! now times the seconds before. Changes during the first run, before it is
//! learnt, are gathered for it.

/// Seconds moved: in all, weighted by the online slope's relative-vibration
/// regressor, and with the motors running.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Moved {
    s: f64,
    xv_s: f64,
    motors_s: f64,
}

/// The motion before a reference's run, the heading's std and the
/// estimate's std at the run's start.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct RunStart {
    before: Moved,
    std_deg: f64,
    sigma_dps: f64,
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
    /// One moving sample: `dt` s, the online slope's regressor `xv`, whether
    /// the motors run.
    pub fn moving(&mut self, dt: f64, xv: f64, motors: bool) {
        self.moved.s += dt;
        self.moved.xv_s += xv * dt;
        if motors {
            self.moved.motors_s += dt;
        }
    }

    /// A straight run starts, at heading std `std_deg` and estimate std
    /// `sigma_dps`: while no reference is learnt, it may become it.
    pub fn run_started(&mut self, std_deg: f64, sigma_dps: f64) {
        if !self.learnt {
            self.run = RunStart {
                before: self.moved,
                std_deg,
                sigma_dps,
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
    /// `d_slope_dps` (vibration slope), its std now `sigma_dps`. Once a
    /// reference is learnt: the shift to give it, deg, and its new std,
    /// deg; before, the shift is gathered for the run under way.
    pub fn estimate_moved(
        &mut self,
        d_offset_dps: f64,
        d_slope_dps: f64,
        sigma_dps: f64,
    ) -> Option<(f64, f64)> {
        let before = self.run.before;
        let shift = -(d_offset_dps * before.s + d_slope_dps * before.xv_s);
        if !self.learnt {
            self.pending_deg += shift;
            return None;
        }
        let t = before.motors_s;
        let rest = (self.run.std_deg.powi(2) - (self.run.sigma_dps * t).powi(2)).max(0.0);
        let now = sigma_dps * t;
        Some((shift, (rest + now * now).sqrt()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_later_estimate_moves_the_reference_by_what_it_carried_and_its_std_with_it() {
        let mut r = LearntReference::default();
        // 20 s moved, 15 with the motors, regressor 0.5 over the last 10 s.
        for i in 0..2000 {
            r.moving(0.01, if i >= 1000 { 0.5 } else { 0.0 }, i >= 500);
        }
        r.run_started(3.0, 0.1);
        // During the first run, before it is learnt: gathered.
        assert_eq!(r.estimate_moved(0.02, 0.0, 0.08), None);
        r.moving(0.01, 0.5, true);
        assert!((r.learnt() + 0.02 * 20.0).abs() < 1e-9);
        // A later run does not move the span: it is the reference's.
        r.run_started(1.0, 0.01);
        let (shift, std) = r.estimate_moved(0.01, 0.04, 0.05).unwrap();
        assert!((shift + 0.01 * 20.0 + 0.04 * 5.0).abs() < 1e-9, "{shift}");
        // 3 deg at the run's start, of which 0.1 x 15 s the bias in motion;
        // now 0.05 x 15 s.
        let want = (9.0 - 1.5f64.powi(2) + 0.75f64.powi(2)).sqrt();
        assert!((std - want).abs() < 1e-9, "{std} {want}");
    }

    #[test]
    fn a_run_that_is_not_learnt_leaves_nothing_behind() {
        let mut r = LearntReference::default();
        r.moving(10.0, 0.0, true);
        r.run_started(2.0, 0.1);
        r.estimate_moved(0.05, 0.0, 0.05);
        // It ended short; the next run starts afresh.
        r.moving(5.0, 0.0, true);
        r.run_started(2.0, 0.05);
        assert_eq!(r.learnt(), 0.0);
    }
}
