//! Stage 15: the heading's uncertainty budget. The Kalman filter's heading
//! variance holds the random part (angle random walk, the still bias's
//! uncertainty and random walk). What it does not hold are the systematic
//! errors, which grow with time moved or angle turned instead of with its
//! square root:
//!
//! - **the bias in motion** (stage 10): what the online estimate's error
//!   put into the heading while the motors ran, as the motion-bias model
//!   tracks it (the heading's variance from its state, less what each
//!   zero-rate period took out of all the past motion: `model_std_deg`);
//!   `quiet_motion_bias_dps` times the seconds moved while the motors do
//!   not run. A calibration table's ambiguity at vibrations it did not
//!   see is the model's own (its slopes' priors: the vibration slope for a
//!   table of one level, the slope beyond the span for one of more), so
//!   zero-rate periods there learn it. The budget can still count a
//!   deviation the model does not know, segment by segment (the pipeline
//!   passes none since the table's extrapolation became the model's:
//!   counted here it grew linearly with nothing to learn it, and rooms
//!   beyond a table's span ended 9-56 deg off with a std of 400-1500
//!   deg): its deviation
//!   times the seconds moved. A zero-rate period that moves the estimate
//!   locks that segment in at the new deviation; the segments before it
//!   stay. Their errors are correlated, not equal: the estimate of a
//!   bias that stays is the better the later, and the error of an earlier
//!   estimate is the later one's plus what was learnt since, independent of
//!   it, so two segments' errors have the later estimate's variance as their
//!   covariance. The locked variance is the sum of T_k T_l P_max(k,l) over
//!   the segments (lengths T, estimate variances P); with no correction at
//!   all it is the current deviation times the time, as if summed linearly;
//!   A zero-rate period beyond the prior before any period was used (a
//!   unit beyond its 3 sigma, a pause that reads as a slow turn) suggests
//!   that bias over all the motion so far: it counts, linearly, until a
//!   period is used (the estimate's prior is then widened for it and the
//!   heading corrected, or it was not a bias in motion). Counted for good
//!   instead, it blocked drift elimination's pulls in room runs (a wide
//!   std makes the nearest direction ambiguous);
//! - **the z scale**: its standard deviation (the online estimate's, or
//!   `calibrated_scale_std` with a calibration) times the net angle turned
//!   (a scale error cancels over a turn and its return);
//! - **gaps**: the rate over a gap is integrated blind (`gap_rate_dps`
//!   plus half the rate, times the missing time);
//! - **the timebase**: each sample's rate is integrated over the period
//!   before its stamp, so in a turn the heading runs ahead of the true one by
//!   up to half a period, less the chip's low-pass lag, which the pipeline
//!   does not know (a quarter of a period at 95-380 Hz with the datasheet's
//!   bandwidths): `timing_periods` x the period x the rate, while turning
//!   only (it does not accumulate: the lead is gone when the turn ends);
//! - **saturation**: while z reads full scale the robot turns faster than
//!   the chip measures, and the bias subtracted from a clipped reading is
//!   not in it either: the rotation beyond the reading, up to
//!   `saturation_excess_share` of it (default 1: a true rate up to twice the
//!   full scale), at 3 sigma, summed linearly (one sign through a turn).
//!   Nothing measures it afterwards but a pull. Clipped samples the
//!   start-up counted as motion (a turn that began as its window closed)
//!   count from the running phase's first sample ([`Budget::clipped_at_start`]).
//!   On the paper's test at 300
//!   deg/s (250 dps full scale) the heading ended 23-193 deg off with the
//!   std covering 2-26 % of the samples; now 99-100 %, DEGRADED.
//!
//! Drift elimination's pull shrinks every part by the fraction it removes
//! and leaves `wall_std_deg` (how straight a robot runs along its wall). The
//! output's std is the root of the sum of squares; above `degraded_std_deg`
//! the output is flagged DEGRADED (`DegradedReasons::STD_ABOVE_BOUND`).

use serde::{Deserialize, Serialize};

/// The smallest std the output states, degrees: no heading is known better
/// than this (the published value's own rounding, a still start's first
/// samples), and a std of 0 would claim an exact heading.
pub const MIN_STD_DEG: f64 = 0.01;

/// `[pipeline.uncertainty]`
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct UncertaintyConfig {
    /// The output is DEGRADED while its heading std exceeds this, degrees.
    /// Default 5.
    pub degraded_std_deg: f64,
    /// Standard deviation of the bias in motion while the motors do not
    /// run (a turntable, a hand turn: no vibration to rectify; what is
    /// left is of the order of the bias instability), deg/s. Default 0.01.
    pub quiet_motion_bias_dps: f64,
    /// Standard deviation of the z scale with a calibration (fraction).
    /// Default 0.005.
    pub calibrated_scale_std: f64,
    /// What a drift-elimination pull leaves: how far from its wall's
    /// direction a robot drives, degrees. Default 1.
    pub wall_std_deg: f64,
    /// Rate uncertainty over a gap besides half the rate, deg/s. Default 2.
    pub gap_rate_dps: f64,
    /// How far the heading's time may be from its sample's stamp, in sample
    /// periods (the integration's half period less the chip's unknown
    /// low-pass lag); times the rate, it is the heading's uncertainty in a
    /// turn. Default 0.5.
    pub timing_periods: f64,
    /// While the z axis reads full scale the robot turns faster than the
    /// chip measures, by an unknown amount: the std covers (at 3 sigma) a
    /// true rate beyond the reading by this share of it. Default 1 (up to
    /// twice the full scale).
    pub saturation_excess_share: f64,
}

impl Default for UncertaintyConfig {
    fn default() -> Self {
        UncertaintyConfig {
            degraded_std_deg: 5.0,
            quiet_motion_bias_dps: 0.01,
            calibrated_scale_std: 0.005,
            wall_std_deg: 1.0,
            gap_rate_dps: 2.0,
            timing_periods: 0.5,
            saturation_excess_share: 1.0,
        }
    }
}

/// The systematic parts of the heading's uncertainty.
#[derive(Clone, Debug)]
pub struct Budget {
    cfg: UncertaintyConfig,
    /// Motion-bias error that never becomes correctable (without the
    /// motors; an estimate found off by a discrepancy), degrees, summed
    /// linearly.
    locked_deg: f64,
    /// Variance of the motion-bias error of the segments a zero-rate period
    /// corrected, deg^2 (the sum of T_k T_l P_max(k,l)).
    learnt_var: f64,
    /// Their total length, s.
    learnt_s: f64,
    /// Seconds moved with the motors running since the last correction.
    segment_s: f64,
    /// Seconds moved with the motors running since the last discrepancy.
    since_discrepancy_s: f64,
    /// A bias in motion beyond the prior that zero-rate periods suggest and
    /// nothing has confirmed or learnt yet, deg/s: it may have been there
    /// over all the motion with the motors running (`learnt_s` +
    /// `segment_s`: what pulls left of those seconds).
    suspected_dps: f64,
    /// Net angle turned since the last pull, degrees.
    turned_deg: f64,
    /// Variance of the blind integration over gaps, deg^2.
    gap_var: f64,
    /// What pulls left behind, degrees.
    wall_deg: f64,
    /// The heading's std when drift elimination learnt its reference
    /// direction: every pull after carries it, degrees.
    reference_std_deg: f64,
    /// The timebase's part at this sample (rate x period x
    /// `timing_periods`), degrees; 0 while still.
    timing_deg: f64,
    /// The rotation the chip may not have measured while z read full scale
    /// (the reading x `saturation_excess_share` x the time, over 3: one
    /// sign through a turn, so summed linearly), degrees.
    saturated_deg: f64,
}

/// One moving sample as the budget sees it.
#[derive(Clone, Copy, Debug)]
pub struct MovingStep {
    pub dt: f64,
    /// The corrected yaw rate, deg/s.
    pub rate: f64,
    /// The motors run (the bias in motion applies).
    pub motors: bool,
    /// Time missing before this sample beyond one period, s (0 without a gap).
    pub gap_s: f64,
    /// |z rate| read at full scale, deg/s (0 when z is not saturated): the
    /// true rate is beyond it.
    pub saturated_dps: f64,
}

impl Budget {
    pub fn new(cfg: UncertaintyConfig) -> Self {
        Budget {
            cfg,
            locked_deg: 0.0,
            learnt_var: 0.0,
            learnt_s: 0.0,
            segment_s: 0.0,
            since_discrepancy_s: 0.0,
            suspected_dps: 0.0,
            turned_deg: 0.0,
            gap_var: 0.0,
            wall_deg: 0.0,
            reference_std_deg: 0.0,
            timing_deg: 0.0,
            saturated_deg: 0.0,
        }
    }

    /// Drift elimination learnt its reference direction from the heading
    /// while its std was `std_deg`: the directions it pulls to are off by
    /// as much.
    pub fn reference_learnt(&mut self, std_deg: f64) {
        self.reference_std_deg = finite_nonneg(std_deg);
    }

    /// Start-up counted rotation whose clipped z samples read `read_deg`
    /// (|deg/s| x s): their excess beyond full scale counts as the running
    /// phase's own clipped samples do.
    pub fn clipped_at_start(&mut self, read_deg: f64) {
        self.saturated_deg += clipped_excess_std_deg(self.cfg.saturation_excess_share, read_deg);
    }

    /// The std of the clipped samples' excess so far, deg.
    pub fn saturated_deg(&self) -> f64 {
        self.saturated_deg
    }

    pub fn degraded_std_deg(&self) -> f64 {
        self.cfg.degraded_std_deg
    }

    /// One moving sample.
    #[inline]
    pub fn moving(&mut self, s: &MovingStep) {
        let dt = finite_nonneg(s.dt);
        if s.motors {
            self.segment_s += dt;
            self.since_discrepancy_s += dt;
        } else {
            self.locked_deg += finite_nonneg(self.cfg.quiet_motion_bias_dps) * dt;
        }
        if s.rate.is_finite() {
            self.turned_deg += s.rate * dt;
        }
        self.timing_deg = finite_nonneg(self.cfg.timing_periods) * dt * finite_nonneg(s.rate.abs());
        let gap = finite_nonneg(s.gap_s);
        if gap > 0.0 {
            let r = finite_nonneg(self.cfg.gap_rate_dps) + 0.5 * s.rate.abs();
            self.gap_var += (r * gap).powi(2);
        }
        // Rare: a clipped z (false for a NaN).
        if s.saturated_dps > 0.0 {
            let share = finite_nonneg(self.cfg.saturation_excess_share);
            self.saturated_deg += share * finite_nonneg(s.saturated_dps) * dt / 3.0;
        }
    }

    /// A still sample: the heading is frozen, its time does not matter.
    pub fn still(&mut self) {
        self.timing_deg = 0.0;
    }

    /// A gap while still (the heading is frozen, but what happened in the
    /// gap is not known): `gap_s` missing seconds.
    pub fn still_gap(&mut self, gap_s: f64) {
        let gap = finite_nonneg(gap_s);
        self.gap_var += (finite_nonneg(self.cfg.gap_rate_dps) * gap).powi(2);
    }

    /// A zero-rate period moved the motion-bias estimate and the heading was
    /// corrected since the last correction: that segment now carries the new
    /// estimate's deviation `std_dps` (deg/s) and is locked in.
    pub fn motion_bias_corrected(&mut self, std_dps: f64) {
        self.learnt_var += self.segment_var(finite_nonneg(std_dps));
        self.learnt_s += self.segment_s;
        self.segment_s = 0.0;
    }

    /// What the open segment adds to the learnt variance at the estimate's
    /// deviation `std_dps`: its own T^2 P and its covariance with every
    /// learnt segment, 2 T P sum(T_k), deg^2.
    fn segment_var(&self, std_dps: f64) -> f64 {
        let t = self.segment_s;
        std_dps * std_dps * (t * t + 2.0 * t * self.learnt_s)
    }

    /// The zero-rate periods showed the bias-in-motion estimate off by
    /// `offset_dps` (deg/s) beyond its stated uncertainty: the heading has
    /// carried that error for the motors-running time since the last such
    /// finding, whatever the estimate's std said.
    pub fn motion_bias_discrepancy(&mut self, offset_dps: f64) {
        self.locked_deg += finite_nonneg(offset_dps) * self.since_discrepancy_s;
        self.since_discrepancy_s = 0.0;
    }

    /// A zero-rate period suggests a bias in motion of `offset_dps` (deg/s)
    /// beyond what the estimate allows, before any period was used (a unit
    /// beyond the prior, a pause that reads as a slow turn): until periods
    /// confirm and learn it
    /// ([`Self::suspicion_resolved`]), the heading may carry it over all the
    /// motion so far, and its std says so.
    pub fn motion_bias_suspected(&mut self, offset_dps: f64) {
        self.suspected_dps = self.suspected_dps.max(finite_nonneg(offset_dps.abs()));
    }

    /// A zero-rate period was used: what the periods suggested is learnt
    /// (the estimate's prior was widened for it, and the heading corrected
    /// over all the motion), or was not a bias in motion.
    pub fn suspicion_resolved(&mut self) {
        self.suspected_dps = 0.0;
    }

    /// Motion ended and the heading was corrected by what the calibration
    /// says each motion leaves ([`Calibration::motion_bias_stop_deg`]):
    /// `error_deg` is its standard error. One number for every stop, so its
    /// errors add up linearly.
    ///
    /// [`Calibration::motion_bias_stop_deg`]: super::Calibration::motion_bias_stop_deg
    pub fn stopped(&mut self, error_deg: f64) {
        self.locked_deg += finite_nonneg(error_deg);
    }

    /// Drift elimination removed `fraction` of the heading error.
    pub fn pulled(&mut self, fraction: f64) {
        let f = if fraction.is_finite() {
            fraction.clamp(0.0, 1.0)
        } else {
            0.0
        };
        let keep = 1.0 - f;
        self.locked_deg *= keep;
        self.learnt_var *= keep * keep;
        self.learnt_s *= keep;
        self.segment_s *= keep;
        self.since_discrepancy_s *= keep;
        self.turned_deg *= keep;
        self.gap_var *= keep * keep;
        self.saturated_deg *= keep;
        let wall = finite_nonneg(self.cfg.wall_std_deg).hypot(self.reference_std_deg);
        self.wall_deg = keep * self.wall_deg + f * wall;
    }

    /// The heading's standard deviation, degrees: the filter's `kalman_std`
    /// with the systematic parts at the current motion-bias deviation
    /// `motion_bias_std` (deg/s) and the online scale deviation `scale_std`
    /// (fraction), bounded by `calibrated_scale_std` when a calibration
    /// gives the scale: [`Self::heading_std_with`] without the online
    /// model's part (the tests of the budget's own parts use it).
    #[cfg(test)]
    pub fn heading_std(
        &self,
        kalman_std: f64,
        motion_bias_std: f64,
        scale_std: f64,
        calibrated_scale_std: Option<f64>,
    ) -> f64 {
        self.heading_std_with(
            kalman_std,
            motion_bias_std,
            0.0,
            scale_std,
            calibrated_scale_std,
        )
    }

    /// The heading's standard deviation, degrees: the filter's `kalman_std`
    /// with the systematic parts. The bias in motion's part is what the
    /// online estimate accounts for itself, `model_std_deg` (the heading
    /// error its state's error left: the zero-rate periods correct that part
    /// of all past motion, not segment by segment), plus the segments at
    /// `motion_bias_std` (deg/s), what it does not know (the table's
    /// extrapolation). The online scale deviation `scale_std` (fraction) is
    /// bounded by `calibrated_scale_std` when a calibration gives the scale.
    pub fn heading_std_with(
        &self,
        kalman_std: f64,
        motion_bias_std: f64,
        model_std_deg: f64,
        scale_std: f64,
        calibrated_scale_std: Option<f64>,
    ) -> f64 {
        let scale = match calibrated_scale_std {
            Some(c) => finite_nonneg(scale_std).min(finite_nonneg(c)),
            None => finite_nonneg(scale_std),
        };
        let open = self.segment_var(finite_nonneg(motion_bias_std));
        let mb = self.locked_deg
            + self.suspected_dps * (self.learnt_s + self.segment_s)
            + (self.learnt_var + open + finite_nonneg(model_std_deg).powi(2)).sqrt();
        let sc = scale * self.turned_deg.abs();
        let v = finite_nonneg(kalman_std).powi(2)
            + mb * mb
            + sc * sc
            + self.gap_var
            + self.saturated_deg * self.saturated_deg
            + self.wall_deg * self.wall_deg
            + self.timing_deg * self.timing_deg;
        v.sqrt().max(MIN_STD_DEG)
    }
}

/// The std of what clipped z samples that read `read_deg` (|deg/s| x s)
/// may lack beyond full scale, deg: `share` (`saturation_excess_share`) of
/// the reading at 3 sigma. Start-up's provisional std and the running
/// phase's first one count it alike.
pub fn clipped_excess_std_deg(share: f64, read_deg: f64) -> f64 {
    finite_nonneg(share) * finite_nonneg(read_deg) / 3.0
}

fn finite_nonneg(v: f64) -> f64 {
    if v.is_finite() && v > 0.0 { v } else { 0.0 }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn step(motors: bool, rate: f64) -> MovingStep {
        MovingStep {
            dt: 0.01,
            rate,
            motors,
            gap_s: 0.0,
            saturated_dps: 0.0,
        }
    }

    #[test]
    fn the_bias_in_motion_grows_the_std_linearly_with_time_moved() {
        let mut b = Budget::new(UncertaintyConfig::default());
        for _ in 0..1000 {
            b.moving(&step(true, 0.0));
        }
        // 10 s at 0.5 deg/s.
        assert!((b.heading_std(0.0, 0.5, 0.0, None) - 5.0).abs() < 1e-9);
        for _ in 0..1000 {
            b.moving(&step(true, 0.0));
        }
        assert!((b.heading_std(0.0, 0.5, 0.0, None) - 10.0).abs() < 1e-9);
    }

    #[test]
    fn a_suspected_bias_counts_over_all_the_motion_until_resolved() {
        let mut b = Budget::new(UncertaintyConfig::default());
        for _ in 0..1000 {
            b.moving(&step(true, 0.0));
        }
        // Not while the motors are off.
        for _ in 0..1000 {
            b.moving(&step(false, 0.0));
        }
        let before = b.heading_std(0.0, 0.0, 0.0, None);
        b.motion_bias_suspected(-4.0);
        b.motion_bias_suspected(3.0);
        // 10 s of motors at 4 deg/s, on top of 10 s of quiet bias.
        let suspected = b.heading_std(0.0, 0.0, 0.0, None);
        assert!((suspected - before - 40.0).abs() < 1e-9, "{suspected}");
        // A pull takes half of it (and leaves half of the wall's 1 deg).
        b.pulled(0.5);
        let pulled = b.heading_std(0.0, 0.0, 0.0, None);
        assert!((pulled - 0.5 * suspected).abs() < 0.01, "{pulled}");
        b.suspicion_resolved();
        assert!(
            b.heading_std(0.0, 0.0, 0.0, None) < 0.51,
            "{}",
            b.heading_std(0.0, 0.0, 0.0, None)
        );
    }

    #[test]
    fn a_correction_locks_the_segment_at_the_new_deviation() {
        let mut b = Budget::new(UncertaintyConfig::default());
        for _ in 0..1000 {
            b.moving(&step(true, 0.0));
        }
        b.motion_bias_corrected(0.05);
        // 10 s at the new 0.05: 0.5 deg, whatever the deviation now.
        assert!((b.heading_std(0.0, 0.01, 0.0, None) - 0.5).abs() < 1e-9);
    }

    #[test]
    fn the_timebase_counts_while_turning_and_not_once_still() {
        let mut b = Budget::new(UncertaintyConfig::default());
        b.moving(&step(false, 0.0));
        let straight = b.heading_std(0.0, 0.0, 0.0, None);
        b.moving(&step(false, -200.0));
        let turning = b.heading_std(0.0, 0.0, 0.0, None);
        // Half of the 0.01 s period at 200 deg/s, on top of 10 ms of quiet bias.
        assert!((turning - 1.0).abs() < 1e-6, "{turning}");
        b.moving(&step(false, 0.0));
        assert!(b.heading_std(0.0, 0.0, 0.0, None) < 2.0 * straight);
        b.moving(&step(false, 200.0));
        b.still();
        assert!(b.heading_std(0.0, 0.0, 0.0, None) < 0.02);
    }

    #[test]
    fn corrected_segments_covary_by_the_later_estimate() {
        let mut b = Budget::new(UncertaintyConfig::default());
        let ten_s = |b: &mut Budget| {
            for _ in 0..1000 {
                b.moving(&step(true, 0.0));
            }
        };
        ten_s(&mut b);
        b.motion_bias_corrected(0.05);
        ten_s(&mut b);
        // Open: the second 10 s at 0.03, covarying with the first by 0.03^2.
        let want = (0.25f64 + 0.03f64.powi(2) * (100.0 + 2.0 * 10.0 * 10.0)).sqrt();
        assert!((b.heading_std(0.0, 0.03, 0.0, None) - want).abs() < 1e-9);
        b.motion_bias_corrected(0.03);
        assert!((b.heading_std(0.0, 0.03, 0.0, None) - want).abs() < 1e-9);
        // Under the linear sum of the two (0.5 + 0.3), above either alone.
        assert!(want < 0.8 && want > 0.5, "{want}");
        // A pull that removes half the error halves it.
        b.pulled(0.5);
        let left = b.heading_std(0.0, 0.03, 0.0, None);
        let wall = 0.5 * UncertaintyConfig::default().wall_std_deg;
        assert!(
            (left - (0.25 * want * want + wall * wall).sqrt()).abs() < 1e-9,
            "{left}"
        );
    }

    #[test]
    fn a_scale_error_counts_the_net_turn_only() {
        let mut b = Budget::new(UncertaintyConfig::default());
        for _ in 0..400 {
            b.moving(&step(false, 90.0));
        }
        let quiet = 0.01 * 4.0;
        // Still turning: the timebase's half period (0.005 s) x 90 deg/s.
        let timing = 0.5 * 0.01 * 90.0;
        let there = b.heading_std(0.0, 0.0, 0.01, None);
        let want = (3.6f64.powi(2) + quiet * quiet + timing * timing).sqrt();
        assert!((there - want).abs() < 1e-9, "{there}");
        for _ in 0..400 {
            b.moving(&step(false, -90.0));
        }
        b.still();
        let back = b.heading_std(0.0, 0.0, 0.01, None);
        assert!((back - 2.0 * quiet).abs() < 1e-6, "{back}");
        // A calibration bounds the scale's part.
        for _ in 0..400 {
            b.moving(&step(false, 90.0));
        }
        assert!(b.heading_std(0.0, 0.0, 0.01, Some(0.005)) < there);
    }

    #[test]
    fn a_pull_shrinks_everything_towards_the_walls_deviation() {
        let mut b = Budget::new(UncertaintyConfig {
            wall_std_deg: 1.0,
            ..UncertaintyConfig::default()
        });
        for _ in 0..2000 {
            b.moving(&step(true, 0.0));
        }
        assert!(b.heading_std(0.0, 0.5, 0.0, None) > 9.0);
        for _ in 0..2000 {
            b.pulled(0.005);
        }
        let s = b.heading_std(0.0, 0.5, 0.0, None);
        assert!((s - 1.0).abs() < 0.01, "{s}");
        // A reference learnt at 2 deg of std: the pulls carry it.
        b.reference_learnt(2.0);
        for _ in 0..2000 {
            b.pulled(0.005);
        }
        let s = b.heading_std(0.0, 0.5, 0.0, None);
        assert!((s - 5f64.sqrt()).abs() < 0.02, "{s}");
    }

    #[test]
    fn a_saturated_z_covers_a_rate_beyond_the_reading_linearly_until_a_pull() {
        let mut b = Budget::new(UncertaintyConfig::default());
        // 0.3 s at a full-scale reading of 286.7 deg/s: a true rate up to
        // twice it leaves up to 86 deg unmeasured, covered at 3 sigma (the
        // steps' rate 0 keeps the timebase's part out).
        for _ in 0..30 {
            b.moving(&MovingStep {
                saturated_dps: 286.7,
                ..step(true, 0.0)
            });
        }
        let s = b.heading_std(0.0, 0.0, 0.0, None);
        assert!((3.0 * s - 286.7 * 0.3).abs() < 1e-6, "{s}");
        // One sign through a turn: a second turn adds linearly.
        for _ in 0..30 {
            b.moving(&MovingStep {
                saturated_dps: 286.7,
                ..step(true, 0.0)
            });
        }
        let s2 = b.heading_std(0.0, 0.0, 0.0, None);
        assert!((s2 - 2.0 * s).abs() < 1e-6, "{s2}");
        b.pulled(0.75);
        assert!((b.heading_std(0.0, 0.0, 0.0, None) - 0.25 * s2).abs() < 0.3);
        let mut trust = Budget::new(UncertaintyConfig {
            saturation_excess_share: 0.0,
            ..UncertaintyConfig::default()
        });
        trust.moving(&MovingStep {
            saturated_dps: 286.7,
            ..step(true, 0.0)
        });
        assert!(trust.heading_std(0.0, 0.0, 0.0, None) < 0.1);
    }

    #[test]
    fn gaps_and_the_filter_add_in_quadrature_and_nothing_is_nan() {
        let mut b = Budget::new(UncertaintyConfig::default());
        b.moving(&MovingStep {
            gap_s: 1.0,
            ..step(false, 10.0)
        });
        let s = b.heading_std(3.0, f64::NAN, f64::INFINITY, None);
        assert!(s.is_finite());
        assert!(s >= (9.0f64 + 49.0).sqrt() - 1e-9, "{s}");
        b.moving(&step(true, f64::NAN));
        b.pulled(f64::NAN);
        assert!(b.heading_std(0.0, 0.0, 0.0, None).is_finite());
    }
}
