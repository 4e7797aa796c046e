//! Stage 13: heading drift elimination (paper III.E.2, after Borenstein's
//! HDE). Rooms have orthogonal walls and a cleaning robot drives along them
//! most of the time. While it drives straight (vibration up, yaw rate near
//! zero) for long enough, and its heading lies within a capture band of a
//! dominant direction (every `spacing_deg` from a reference: configured, or
//! learned from the first long straight run), the heading is pulled gently
//! towards that direction.
//!
//! Guards: a minimum straight duration (short runs at other angles do
//! nothing); a curve guard (a heading change over the run beyond
//! `max_curve_deg` restarts the run); the capture band (well under 45 deg,
//! so 45-degree corridors are outside it and a false match does nothing).

use serde::{Deserialize, Serialize};

use crate::sample::wrap_deg;

/// `[pipeline.hde]`
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HdeConfig {
    /// Apply drift elimination. Default true.
    pub enabled: bool,
    /// Dominant directions are this far apart, degrees. Default 90.
    pub spacing_deg: f64,
    /// Reference direction, degrees (heading frame); unset: learned from the
    /// first straight run of `min_straight_s` (its heading at the start of
    /// the run). Default unset.
    pub reference_deg: Option<f64>,
    /// Pull only within this distance of a dominant direction, degrees. Default 8.
    pub capture_deg: f64,
    /// A straight run must last this long before it pulls, seconds. Default 4.
    pub min_straight_s: f64,
    /// A run whose heading wanders more than this from its start is a curve
    /// (the run restarts), degrees. Default 2.
    pub max_curve_deg: f64,
    /// Pull time constant, seconds: the error decays as exp(-t/tau). Default 2.
    pub tau_s: f64,
    /// Straight driving needs vibration above this multiple of the still
    /// noise variance of the silent axes (motors running). Default 2.
    pub min_vibration_k: f64,
    /// ... and the silent axes rocking beyond their still noise by at least
    /// this rms, deg/s: the motors run (the bias in motion applies, its
    /// uncertainty grows the heading's std, zero-rate periods measure it,
    /// drift elimination pulls). 0 (the default): the variance test alone.
    /// For a bench turntable whose drive rocks the sensor by a few tenths
    /// of a deg/s (the simulator's 0.25, twice the still noise variance),
    /// 0.5 keeps that from counting as motors: the paper's test there ends
    /// with a std of 4.4 deg instead of 12-35 (the uncalibrated robot's
    /// prior for the bias in motion over every turn), DEGRADED on 41 % of
    /// its samples instead of 88 %. Not on a robot: one whose motors rock
    /// the sensor by 0.3-0.5 deg/s rms with a bias in motion of 0.8 deg/s
    /// then ended the paper's test 213 deg off, covered at 3 % (0.4-9 deg,
    /// 100 % at 0).
    pub min_rocking_dps: f64,
    /// Pull only when the nearest dominant direction is unambiguous: the
    /// distance to it plus this many heading standard deviations stays
    /// within half the spacing (another direction is out of reach); 0: no
    /// such test. Default 3.
    pub unambiguous_sigma: f64,
}

impl Default for HdeConfig {
    fn default() -> Self {
        HdeConfig {
            enabled: true,
            spacing_deg: 90.0,
            reference_deg: None,
            capture_deg: 8.0,
            min_straight_s: 4.0,
            max_curve_deg: 2.0,
            tau_s: 2.0,
            min_vibration_k: 2.0,
            min_rocking_dps: 0.0,
            unambiguous_sigma: 3.0,
        }
    }
}

/// What drift elimination did on one sample.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct HdeStep {
    /// Heading correction to apply, degrees (0 when not applied).
    pub correction_deg: f64,
    /// The fraction of the heading error this correction removes.
    pub fraction: f64,
    pub applied: bool,
    /// A run that had pulled just ended: total correction of that run, degrees.
    pub run_total_deg: Option<f64>,
    /// The reference direction was learnt on this sample (from the heading
    /// at the start of the run, the sample that had `run_started`).
    pub reference_learnt: bool,
    /// A straight run started on this sample.
    pub run_started: bool,
    /// Within the capture band but not pulled: the heading's std leaves the
    /// nearest direction ambiguous.
    pub ambiguous: bool,
}

/// The drift eliminator.
#[derive(Clone, Debug)]
pub struct Hde {
    cfg: HdeConfig,
    reference: Option<f64>,
    in_run: bool,
    run_start_h: f64,
    run_first_h: f64,
    run_s: f64,
    run_total: f64,
}

impl Hde {
    pub fn new(cfg: HdeConfig) -> Self {
        Hde {
            reference: cfg.reference_deg,
            cfg,
            in_run: false,
            run_start_h: 0.0,
            run_first_h: 0.0,
            run_s: 0.0,
            run_total: 0.0,
        }
    }

    pub fn reference(&self) -> Option<f64> {
        self.reference
    }

    /// Moves a reference by `deg` (a learnt one found off by as much).
    pub fn shift_reference(&mut self, deg: f64) {
        if let Some(r) = self.reference.as_mut()
            && deg.is_finite()
        {
            *r += deg;
        }
    }

    fn end_run(&mut self) -> Option<f64> {
        let had = self.in_run && self.run_total != 0.0;
        let total = self.run_total;
        self.in_run = false;
        self.run_s = 0.0;
        self.run_total = 0.0;
        had.then_some(total)
    }

    /// One sample: `straight` = moving with near-zero yaw rate and motors
    /// running; `heading` the current heading and `std` its standard
    /// deviation, degrees; `dt` seconds.
    pub fn step(&mut self, straight: bool, heading: f64, std: f64, dt: f64) -> HdeStep {
        if !self.cfg.enabled {
            return HdeStep::default();
        }
        if !straight {
            return HdeStep {
                run_total_deg: self.end_run(),
                ..HdeStep::default()
            };
        }
        if !self.in_run || (heading - self.run_start_h).abs() > self.cfg.max_curve_deg {
            let total = self.end_run();
            self.in_run = true;
            self.run_start_h = heading;
            self.run_first_h = heading;
            return HdeStep {
                run_total_deg: total,
                run_started: true,
                ..HdeStep::default()
            };
        }
        self.run_s += dt;
        if self.run_s < self.cfg.min_straight_s {
            return HdeStep::default();
        }
        let Some(reference) = self.reference else {
            // The run's start: the heading has drifted least there (an
            // uncorrected rate error makes the run's mean lag behind).
            self.reference = Some(self.run_first_h);
            return HdeStep {
                reference_learnt: true,
                ..HdeStep::default()
            };
        };
        let sp = self.cfg.spacing_deg;
        let off = heading - reference;
        let nearest = reference + (off / sp).round() * sp;
        let err = wrap_deg(heading - nearest);
        if err.abs() > self.cfg.capture_deg {
            return HdeStep::default();
        }
        let k = self.cfg.unambiguous_sigma;
        let reach = err.abs() + k * std;
        // A NaN std is no certainty either.
        if k > 0.0 && (reach > 0.5 * sp || reach.is_nan()) {
            return HdeStep {
                ambiguous: true,
                ..HdeStep::default()
            };
        }
        let fraction = (dt / self.cfg.tau_s.max(1e-3)).min(1.0);
        let c = -err * fraction;
        // The run's start moves with the pull, so the curve guard sees only
        // the robot's own turning.
        self.run_start_h += c;
        self.run_total += c;
        HdeStep {
            correction_deg: c,
            fraction,
            applied: true,
            run_total_deg: None,
            reference_learnt: false,
            run_started: false,
            ambiguous: false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn drive(h: &mut Hde, heading: &mut f64, secs: f64, drift_dps: f64) -> usize {
        let mut applied = 0;
        for _ in 0..(secs * 100.0) as usize {
            *heading += drift_dps * 0.01;
            let s = h.step(true, *heading, 0.5, 0.01);
            *heading += s.correction_deg;
            applied += s.applied as usize;
        }
        applied
    }

    #[test]
    fn the_first_long_run_sets_the_reference_and_later_runs_are_pulled_to_it() {
        let mut h = Hde::new(HdeConfig::default());
        let mut hd = 10.0;
        drive(&mut h, &mut hd, 6.0, 0.0);
        assert!((h.reference().unwrap() - 10.0).abs() < 1e-9);
        h.step(false, hd, 0.5, 0.01);
        // Turn to about 100 + 3 deg of drift, drive 30 s.
        hd = 103.0;
        let n = drive(&mut h, &mut hd, 30.0, 0.0);
        assert!(n > 0);
        assert!((hd - 100.0).abs() < 0.3, "{hd}");
    }

    #[test]
    fn a_shifted_reference_moves_where_later_runs_are_pulled() {
        let mut h = Hde::new(HdeConfig::default());
        h.shift_reference(1.0);
        assert_eq!(h.reference(), None, "nothing learnt, nothing to move");
        let mut hd = 10.0;
        drive(&mut h, &mut hd, 6.0, 0.0);
        h.step(false, hd, 0.5, 0.01);
        // The heading at the first run's start was found 1.5 deg high.
        h.shift_reference(-1.5);
        h.shift_reference(f64::NAN);
        assert!((h.reference().unwrap() - 8.5).abs() < 1e-9);
        let mut hd = 100.0;
        drive(&mut h, &mut hd, 30.0, 0.0);
        assert!((hd - 98.5).abs() < 0.3, "{hd}");
    }

    #[test]
    fn short_runs_and_runs_outside_the_band_are_left_alone() {
        let cfg = HdeConfig {
            reference_deg: Some(0.0),
            ..HdeConfig::default()
        };
        let mut h = Hde::new(cfg);
        let mut hd = 3.0;
        assert_eq!(drive(&mut h, &mut hd, 3.0, 0.0), 0);
        h.step(false, hd, 0.5, 0.01);
        let mut hd = 45.0;
        assert_eq!(drive(&mut h, &mut hd, 60.0, 0.0), 0);
        assert_eq!(hd, 45.0);
    }

    #[test]
    fn a_curved_path_never_pulls() {
        let cfg = HdeConfig {
            reference_deg: Some(0.0),
            ..HdeConfig::default()
        };
        let mut h = Hde::new(cfg);
        let mut hd = 2.0;
        // 1 deg/s arc: 2 deg is passed every 2 s, shorter than min_straight_s.
        assert_eq!(drive(&mut h, &mut hd, 30.0, 1.0), 0);
    }

    #[test]
    fn an_uncertain_heading_is_not_pulled_to_an_ambiguous_direction() {
        let cfg = HdeConfig {
            reference_deg: Some(0.0),
            ..HdeConfig::default()
        };
        let mut h = Hde::new(cfg);
        let mut hd = 5.0;
        // 5 deg off with a std of 14 deg: 5 + 42 > 45, the robot may as well
        // be heading along the next wall: no pull, and it says so.
        let mut ambiguous = 0;
        for _ in 0..3000 {
            let s = h.step(true, hd, 14.0, 0.01);
            assert!(!s.applied);
            ambiguous += s.ambiguous as usize;
        }
        assert!(ambiguous > 0);
        assert_eq!(hd, 5.0);
        // At a std of 2 deg the same run is pulled.
        let mut n = 0;
        for _ in 0..3000 {
            let s = h.step(true, hd, 2.0, 0.01);
            hd += s.correction_deg;
            n += s.applied as usize;
        }
        assert!(n > 0 && hd.abs() < 0.1, "{hd}");
    }

    #[test]
    fn switched_off_nothing_happens() {
        let cfg = HdeConfig {
            enabled: false,
            reference_deg: Some(0.0),
            ..HdeConfig::default()
        };
        let mut h = Hde::new(cfg);
        let mut hd = 3.0;
        assert_eq!(drive(&mut h, &mut hd, 30.0, 0.0), 0);
    }
}
