//! Motion profiles: the robot's true motion as a pure function of time
//! (body yaw rate, heading, whether the motors run, translational speed).
//!
//! A profile is a list of segments (still, straight, turn) with analytic
//! rates and headings, plus optional bumps overlaid on it. Turns have
//! raised-cosine rate ramps of `ramp_s` at each end (default 0.15 s: a robot
//! reaching 90 dps in 0.15 s, peak angular acceleration ~940 dps^2), and turn
//! exactly the angle asked for.

use std::str::FromStr;

use rand::Rng;

use super::noise::{Stream, rng};

/// Which motion to simulate.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ProfileKind {
    /// The paper's test: still, then cycles of left 360 / pause / right 360 / pause.
    SeedTest,
    /// A cleaning run in a rectangular room.
    Room,
    /// Still the whole time (warm-up active).
    Static,
    /// Still, N turns one way, still.
    Spin,
}

impl ProfileKind {
    pub const NAMES: &'static str = "seed-test, room, static, spin";

    pub fn name(self) -> &'static str {
        match self {
            ProfileKind::SeedTest => "seed-test",
            ProfileKind::Room => "room",
            ProfileKind::Static => "static",
            ProfileKind::Spin => "spin",
        }
    }
}

impl FromStr for ProfileKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "seed-test" => Ok(ProfileKind::SeedTest),
            "room" => Ok(ProfileKind::Room),
            "static" => Ok(ProfileKind::Static),
            "spin" => Ok(ProfileKind::Spin),
            _ => Err(format!(
                "unknown profile {s:?} (expected one of {})",
                Self::NAMES
            )),
        }
    }
}

/// The knobs of the profiles; each applies to the profiles named.
#[derive(Clone, Debug, PartialEq)]
pub struct ProfileOptions {
    /// Length of `room` and `static`, minutes.
    pub minutes: f64,
    /// Peak turn rate of `seed-test` and `spin`, and the fastest turn of `room`, dps.
    pub turn_rate_dps: f64,
    /// Number of full turns of `spin` (negative: clockwise).
    pub turns: i32,
    /// `spin` turns back as far after a short pause (a scale error then
    /// cancels at the end while the bias in motion does not: `calibrate`
    /// can tell them apart from one run).
    pub both_ways: bool,
    /// Number of left/right cycles of `seed-test`.
    pub cycles: u32,
    /// Length of each rate ramp of a turn, s.
    pub ramp_s: f64,
    /// The still window at the start (start-up calibration), s.
    pub still_s: f64,
    /// The still time at the end of `spin`, s.
    pub end_still_s: f64,
    /// Driving speed of `room`, m/s.
    pub speed_mps: f64,
    /// Times of bumps (short real jolts), s.
    pub bumps_s: Vec<f64>,
    /// Net yaw a bump leaves behind, degrees.
    pub bump_deg: f64,
    /// Boot while moving: no still start (`still_s` is ignored) and the
    /// robot is in motion at the first sample: `seed-test` and `spin` begin
    /// their first turn at full rate (no ramps on that turn), `room` its
    /// first lane with the motors running.
    pub moving_start: bool,
}

impl Default for ProfileOptions {
    fn default() -> Self {
        ProfileOptions {
            minutes: 30.0,
            turn_rate_dps: 90.0,
            turns: 10,
            both_ways: false,
            cycles: 30,
            ramp_s: 0.15,
            still_s: 10.0,
            end_still_s: 10.0,
            speed_mps: 0.25,
            bumps_s: Vec::new(),
            bump_deg: 3.0,
            moving_start: false,
        }
    }
}

/// The true motion at one instant.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct ProfilePoint {
    /// Rotation rate of the robot body about its x, y, z axes, dps (z is
    /// the vertical; x, y only from bumps — vibration is added by the source).
    pub body_rate_dps: [f64; 3],
    /// True heading, unwrapped, CCW positive, 0 at t = 0, degrees.
    pub heading_deg: f64,
    /// The drive (or turntable) motors are running.
    pub motors: bool,
    /// Translational speed, m/s.
    pub speed_mps: f64,
    /// Vibration while the motors run, relative to the platform's level
    /// (the floor: 1 nominal, lower on carpet, higher on tiles).
    pub vibration: f64,
}

/// What a segment does.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SegmentKind {
    /// Standing; `motors` true for an idle robot with its motors running.
    Still { motors: bool },
    /// Driving straight at a speed. The heading weaves by up to
    /// `weave_deg` about the lane direction (the robot's own steering
    /// corrections), a whole number of sine periods, so the run ends on it.
    Straight { speed_mps: f64, weave_deg: f64 },
    /// Turning in place by `angle_deg` (signed) at a peak rate.
    Turn {
        angle_deg: f64,
        peak_dps: f64,
        ramp_s: f64,
    },
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Segment {
    pub start_s: f64,
    pub duration_s: f64,
    /// Heading at the segment's start, degrees.
    pub heading0_deg: f64,
    /// Relative vibration level while the motors run.
    pub vibration: f64,
    pub kind: SegmentKind,
}

/// Length of a bump, s.
pub const BUMP_S: f64 = 0.5;
/// Peak rocking rate of a bump's jolt about x, dps.
pub const BUMP_JOLT_DPS: f64 = 15.0;

/// A profile: segments covering [0, duration) and bumps overlaid on them.
#[derive(Clone, Debug, PartialEq)]
pub struct Profile {
    pub kind: ProfileKind,
    pub segments: Vec<Segment>,
    pub duration_s: f64,
    pub bumps_s: Vec<f64>,
    pub bump_deg: f64,
}

impl Profile {
    /// Builds the profile; `seed` chooses the room's path (other profiles
    /// do not depend on it).
    pub fn build(kind: ProfileKind, o: &ProfileOptions, seed: u64) -> Profile {
        let moving;
        let o = if o.moving_start {
            moving = ProfileOptions {
                still_s: 0.0,
                ..o.clone()
            };
            &moving
        } else {
            o
        };
        // A moving start's first turn is at full rate from the first sample.
        let first_ramp = if o.moving_start { 0.0 } else { o.ramp_s };
        let mut b = Builder::new(f64::INFINITY);
        match kind {
            ProfileKind::SeedTest => {
                b.still(o.still_s, false);
                for c in 0..o.cycles {
                    let ramp = if c == 0 { first_ramp } else { o.ramp_s };
                    b.turn(360.0, o.turn_rate_dps, ramp);
                    b.still(0.35, false);
                    b.turn(-360.0, o.turn_rate_dps, o.ramp_s);
                    b.still(0.35, false);
                }
            }
            ProfileKind::Static => {
                b.still(o.minutes * 60.0, false);
            }
            ProfileKind::Spin => {
                b.still(o.still_s, false);
                let dir = f64::from(o.turns.signum());
                // One continuous turn: the rate stays up between revolutions.
                if o.turns != 0 {
                    b.turn(
                        dir * 360.0 * f64::from(o.turns.abs()),
                        o.turn_rate_dps,
                        first_ramp,
                    );
                    if o.both_ways {
                        b.still(0.35, false);
                        b.turn(
                            -dir * 360.0 * f64::from(o.turns.abs()),
                            o.turn_rate_dps,
                            o.ramp_s,
                        );
                    }
                }
                b.still(o.end_still_s, false);
            }
            ProfileKind::Room => {
                b = room(o, seed);
            }
        }
        let duration_s = b.t;
        Profile {
            kind,
            segments: b.segs,
            duration_s,
            bumps_s: o.bumps_s.clone(),
            bump_deg: o.bump_deg,
        }
    }

    /// The net rotation from start to end (truth), degrees.
    pub fn net_rotation_deg(&self) -> f64 {
        self.at(self.duration_s).heading_deg
    }

    /// The motion at `t_s` (clamped to the profile: before 0 it is the
    /// start, after the end the robot stands still at its final heading).
    pub fn at(&self, t_s: f64) -> ProfilePoint {
        let t = t_s.max(0.0);
        let i = self
            .segments
            .partition_point(|s| s.start_s <= t)
            .saturating_sub(1);
        let mut p = match self.segments.get(i) {
            Some(s) if t < s.start_s + s.duration_s => eval_segment(s, t - s.start_s),
            Some(s) => ProfilePoint {
                heading_deg: s.heading0_deg + segment_angle(s),
                ..Default::default()
            },
            None => ProfilePoint::default(),
        };
        for &tb in &self.bumps_s {
            let bump = bump_at(t - tb, self.bump_deg);
            p.heading_deg += bump.heading_deg;
            for k in 0..3 {
                p.body_rate_dps[k] += bump.body_rate_dps[k];
            }
        }
        p
    }
}

/// A bump `tau` seconds after it began: a half-sine yaw pulse leaving
/// `deg` behind, and one full sine period of rocking (no net tilt).
fn bump_at(tau: f64, deg: f64) -> ProfilePoint {
    use std::f64::consts::PI;
    if tau < 0.0 {
        return ProfilePoint::default();
    }
    if tau >= BUMP_S {
        return ProfilePoint {
            heading_deg: deg,
            ..Default::default()
        };
    }
    let yaw = deg * PI / (2.0 * BUMP_S) * (PI * tau / BUMP_S).sin();
    let rock = BUMP_JOLT_DPS * (2.0 * PI * tau / BUMP_S).sin();
    ProfilePoint {
        body_rate_dps: [rock, -0.6 * rock, yaw],
        heading_deg: deg * (1.0 - (PI * tau / BUMP_S).cos()) / 2.0,
        motors: false,
        speed_mps: 0.0,
        vibration: 0.0,
    }
}

fn segment_angle(s: &Segment) -> f64 {
    match s.kind {
        SegmentKind::Turn { angle_deg, .. } => angle_deg,
        _ => 0.0,
    }
}

fn eval_segment(s: &Segment, tau: f64) -> ProfilePoint {
    match s.kind {
        SegmentKind::Still { motors } => ProfilePoint {
            heading_deg: s.heading0_deg,
            motors,
            vibration: s.vibration,
            ..Default::default()
        },
        SegmentKind::Straight {
            speed_mps,
            weave_deg,
        } => {
            // Speed ramps of 0.3 s at both ends (informational only).
            let ramp = 0.3f64.min(s.duration_s / 2.0);
            let f = (tau / ramp)
                .min((s.duration_s - tau) / ramp)
                .clamp(0.0, 1.0);
            let (rate, weave) = weave_at(tau, s.duration_s, weave_deg);
            ProfilePoint {
                body_rate_dps: [0.0, 0.0, rate],
                heading_deg: s.heading0_deg + weave,
                motors: true,
                speed_mps: speed_mps * f,
                vibration: s.vibration,
            }
        }
        SegmentKind::Turn {
            angle_deg,
            peak_dps,
            ramp_s,
        } => {
            let (rate, angle) = turn_at(tau, angle_deg.abs(), peak_dps, ramp_s);
            let sg = angle_deg.signum();
            ProfilePoint {
                body_rate_dps: [0.0, 0.0, sg * rate],
                heading_deg: s.heading0_deg + sg * angle,
                motors: true,
                speed_mps: 0.0,
                vibration: s.vibration,
            }
        }
    }
}

/// Period of the heading weave on straight runs, about, s.
pub const WEAVE_PERIOD_S: f64 = 8.0;

/// Rate and heading offset of the weave `tau` into a straight run.
fn weave_at(tau: f64, duration: f64, amp_deg: f64) -> (f64, f64) {
    if amp_deg == 0.0 {
        return (0.0, 0.0);
    }
    let periods = (duration / WEAVE_PERIOD_S).round().max(1.0);
    let w = std::f64::consts::TAU * periods / duration;
    (amp_deg * w * (w * tau).cos(), amp_deg * (w * tau).sin())
}

/// Rate and angle turned `tau` into a turn of `angle` (> 0) with
/// raised-cosine ramps of `r` and plateau rate `w`.
fn turn_at(tau: f64, angle: f64, w: f64, r: f64) -> (f64, f64) {
    use std::f64::consts::PI;
    let p = angle / w - r; // plateau length (>= 0 by construction)
    if r <= 0.0 {
        return (w, w * tau);
    }
    if tau < r {
        let x = PI * tau / r;
        (
            w * (1.0 - x.cos()) / 2.0,
            w / 2.0 * (tau - r / PI * x.sin()),
        )
    } else if tau < r + p {
        (w, w * r / 2.0 + w * (tau - r))
    } else {
        let u = (tau - r - p).min(r);
        let x = PI * u / r;
        (
            w * (1.0 + x.cos()) / 2.0,
            w * r / 2.0 + w * p + w / 2.0 * (u + r / PI * x.sin()),
        )
    }
}

/// Appends segments one after the other, refusing what does not fit before
/// `limit_s`.
struct Builder {
    t: f64,
    heading: f64,
    limit_s: f64,
    segs: Vec<Segment>,
    full: bool,
    floor: f64,
}

impl Builder {
    fn new(limit_s: f64) -> Self {
        Builder {
            t: 0.0,
            heading: 0.0,
            limit_s,
            segs: Vec::new(),
            full: false,
            floor: 1.0,
        }
    }

    fn push(&mut self, duration_s: f64, kind: SegmentKind) -> bool {
        if self.full || duration_s <= 0.0 {
            return !self.full;
        }
        if self.t + duration_s > self.limit_s {
            self.full = true;
            return false;
        }
        self.segs.push(Segment {
            start_s: self.t,
            duration_s,
            heading0_deg: self.heading,
            vibration: self.floor,
            kind,
        });
        self.t += duration_s;
        self.heading += segment_angle(self.segs.last().expect("just pushed"));
        true
    }

    fn still(&mut self, d: f64, motors: bool) -> bool {
        self.push(d, SegmentKind::Still { motors })
    }

    fn straight(&mut self, d: f64, speed_mps: f64, weave_deg: f64) -> bool {
        // A straight run is cut short rather than dropped when time runs out.
        let d = if self.full {
            0.0
        } else {
            d.min(self.limit_s - self.t)
        };
        self.push(
            d,
            SegmentKind::Straight {
                speed_mps,
                weave_deg,
            },
        )
    }

    fn turn(&mut self, angle_deg: f64, rate_dps: f64, ramp_s: f64) -> bool {
        let a = angle_deg.abs();
        // A turn too short for two full ramps at this rate gets a lower peak.
        let (w, r) = if a / rate_dps >= ramp_s {
            (rate_dps, ramp_s)
        } else {
            (a / ramp_s, ramp_s)
        };
        self.push(
            a / w + r,
            SegmentKind::Turn {
                angle_deg,
                peak_dps: w,
                ramp_s: r,
            },
        )
    }
}

/// The `room` path. Heading 0 is the first lane; the walls are every 90 deg
/// from it. The robot mows boustrophedon lanes along one pair of walls
/// (U-turns of two 90-degree turns with a short sideways run), then follows
/// the perimeter once and mows across the other way. Along the way it
/// bounces off obstacles (30-70 deg turn, a short run of 1-4 s, turn back),
/// stops (motors off, 3-10 s) and idles with the motors running (2-6 s).
/// The vibration level changes from lane to lane (0.6-1.3 x nominal).
/// Lane and wall runs weave by up to 0.8 deg (period ~8 s) and end on the
/// lane direction; the turns take 0.5-1 x `turn_rate_dps`.
/// The last 5 s are still.
fn room(o: &ProfileOptions, seed: u64) -> Builder {
    let total = o.minutes * 60.0;
    let end_still = 5.0f64.min(total / 2.0);
    let mut r = rng(seed, Stream::Room);
    let mut b = Builder::new(total - end_still);
    b.still(o.still_s.min(total - end_still), false);
    let room_w: f64 = r.random_range(3.0..5.0);
    let room_l: f64 = r.random_range(4.0..7.0);
    let lane_gap = 0.3;
    let v = o.speed_mps;
    let turn_rate = |r: &mut rand_pcg::Pcg64| o.turn_rate_dps * r.random_range(0.5..1.0);
    let weave = |r: &mut rand_pcg::Pcg64| r.random_range(0.0..0.8);
    let mut along_long = true;
    while !b.full {
        let (lane_len, across) = if along_long {
            (room_l, room_w)
        } else {
            (room_w, room_l)
        };
        let lanes = (across / lane_gap).floor().max(1.0) as usize;
        let mut dir = 1.0;
        for _ in 0..lanes {
            if b.full {
                break;
            }
            // Floors differ across the room (rugs, tiles, thresholds).
            b.floor = r.random_range(0.6..1.3);
            let len = lane_len - 0.4;
            if r.random::<f64>() < 0.35 {
                let f = r.random_range(0.2..0.8);
                b.straight(len * f / v, v, weave(&mut r));
                let a = if r.random::<bool>() { 1.0 } else { -1.0 } * r.random_range(30.0..70.0);
                let w = turn_rate(&mut r);
                b.turn(a, w, o.ramp_s);
                b.straight(r.random_range(1.0..4.0), v, 0.0);
                b.turn(-a, w, o.ramp_s);
                b.straight(len * (1.0 - f) / v, v, weave(&mut r));
            } else {
                b.straight(len / v, v, weave(&mut r));
            }
            let x: f64 = r.random();
            if x < 0.15 {
                b.still(r.random_range(3.0..10.0), false);
            } else if x < 0.25 {
                b.still(r.random_range(2.0..6.0), true);
            }
            let w = turn_rate(&mut r);
            if r.random::<f64>() < 0.2 {
                b.turn(dir * 180.0, w, o.ramp_s);
            } else {
                b.turn(dir * 90.0, w, o.ramp_s);
                b.straight(lane_gap / v, v, 0.0);
                b.turn(dir * 90.0, w, o.ramp_s);
            }
            dir = -dir;
        }
        // Perimeter pass, then lanes across the other way.
        for side in [lane_len, across, lane_len, across] {
            let w = turn_rate(&mut r);
            b.turn(-90.0, w, o.ramp_s);
            b.straight((side - 0.4) / v, v, weave(&mut r));
        }
        let w = turn_rate(&mut r);
        b.turn(-90.0, w, o.ramp_s);
        along_long = !along_long;
    }
    // Fill to the end with stillness (the refused segment left a gap).
    b.full = false;
    b.limit_s = total;
    b.still(total - b.t, false);
    b
}

#[cfg(test)]
mod tests {
    use super::*;

    fn max_heading(p: &Profile, dt: f64) -> f64 {
        let n = (p.duration_s / dt) as usize;
        (0..=n)
            .map(|i| p.at(i as f64 * dt).heading_deg)
            .fold(f64::MIN, f64::max)
    }

    #[test]
    fn seed_test_peaks_at_360_and_ends_at_zero() {
        let p = Profile::build(ProfileKind::SeedTest, &ProfileOptions::default(), 1);
        assert!((p.net_rotation_deg()).abs() < 1e-9);
        assert!((max_heading(&p, 0.001) - 360.0).abs() < 1e-6);
        // 10 s + 30 x (2 x (4 s + 0.15 s ramp) + 2 x 0.35 s)
        assert!((p.duration_s - (10.0 + 30.0 * (2.0 * 4.15 + 0.7))).abs() < 1e-9);
        let mid = p.at(10.0 + 2.0);
        assert_eq!(mid.body_rate_dps[2], 90.0);
        assert!(mid.motors);
        assert!(!p.at(5.0).motors);
    }

    #[test]
    fn spin_ends_at_n_full_turns_in_either_direction() {
        for turns in [3, -2] {
            let o = ProfileOptions {
                turns,
                ..Default::default()
            };
            let p = Profile::build(ProfileKind::Spin, &o, 1);
            assert!((p.net_rotation_deg() - 360.0 * f64::from(turns)).abs() < 1e-9);
        }
    }

    #[test]
    fn a_spin_both_ways_turns_back_to_where_it_began() {
        let o = ProfileOptions {
            turns: 3,
            both_ways: true,
            ..Default::default()
        };
        let p = Profile::build(ProfileKind::Spin, &o, 1);
        assert!(p.net_rotation_deg().abs() < 1e-9);
        let peak = (0..2000)
            .map(|i| p.at(i as f64 * p.duration_s / 2000.0).heading_deg)
            .fold(0.0f64, f64::max);
        assert!((peak - 1080.0).abs() < 1.0, "{peak}");
    }

    #[test]
    fn the_rate_is_the_derivative_of_the_heading() {
        let o = ProfileOptions {
            minutes: 3.0,
            bumps_s: vec![4.0],
            ..Default::default()
        };
        for kind in [ProfileKind::SeedTest, ProfileKind::Room, ProfileKind::Spin] {
            let p = Profile::build(kind, &o, 5);
            let h = 1e-5;
            let mut t = 0.0;
            while t < p.duration_s.min(200.0) {
                let d = (p.at(t + h).heading_deg - p.at(t - h).heading_deg) / (2.0 * h);
                let w = p.at(t).body_rate_dps[2];
                assert!((d - w).abs() < 1e-3, "{kind:?} t={t}: {d} vs {w}");
                t += 0.0371;
            }
        }
    }

    #[test]
    fn a_bump_leaves_its_angle_and_no_rocking() {
        let o = ProfileOptions {
            minutes: 1.0,
            bumps_s: vec![4.0],
            bump_deg: 2.5,
            ..Default::default()
        };
        let p = Profile::build(ProfileKind::Static, &o, 1);
        assert_eq!(p.at(3.9).heading_deg, 0.0);
        assert!((p.at(4.0 + BUMP_S).heading_deg - 2.5).abs() < 1e-12);
        assert!(p.at(4.1).body_rate_dps[0].abs() > 1.0);
        assert_eq!(p.at(5.0).body_rate_dps, [0.0; 3]);
    }

    #[test]
    fn room_runs_straight_along_walls_except_short_bounces() {
        let p = Profile::build(ProfileKind::Room, &ProfileOptions::default(), 9);
        assert!((p.duration_s - 1800.0).abs() < 1e-9);
        let mut bounce_runs = 0;
        let mut wall_runs = 0;
        for s in &p.segments {
            if let SegmentKind::Straight { .. } = s.kind {
                let off = s.heading0_deg.rem_euclid(90.0);
                let aligned = off.min(90.0 - off) < 1e-9;
                if aligned {
                    wall_runs += 1;
                    // The weave ends where it started: on the wall direction.
                    let end = p.at(s.start_s + s.duration_s - 1e-9).heading_deg;
                    assert!((end - s.heading0_deg).abs() < 1e-6, "{end}");
                } else {
                    bounce_runs += 1;
                    assert!(s.duration_s <= 4.0, "long run at {}", s.heading0_deg);
                }
            }
        }
        assert!(wall_runs > 50, "{wall_runs}");
        assert!(bounce_runs > 5, "{bounce_runs}");
        assert!(
            p.segments
                .iter()
                .any(|s| s.kind == SegmentKind::Still { motors: true })
        );
        let last = p.segments.last().unwrap();
        assert_eq!(last.kind, SegmentKind::Still { motors: false });
        assert!(last.duration_s >= 5.0);
    }

    #[test]
    fn room_path_depends_on_the_seed_only() {
        let o = ProfileOptions::default();
        assert_eq!(
            Profile::build(ProfileKind::Room, &o, 3),
            Profile::build(ProfileKind::Room, &o, 3)
        );
        assert_ne!(
            Profile::build(ProfileKind::Room, &o, 3),
            Profile::build(ProfileKind::Room, &o, 4)
        );
    }

    #[test]
    fn a_moving_start_is_in_motion_at_the_first_sample() {
        let o = ProfileOptions {
            minutes: 1.0,
            moving_start: true,
            turns: 2,
            ..Default::default()
        };
        for kind in [ProfileKind::SeedTest, ProfileKind::Spin] {
            let p = Profile::build(kind, &o, 1);
            assert_eq!(p.at(0.0).body_rate_dps[2], 90.0, "{kind:?}");
            assert!((p.at(1.0).heading_deg - 90.0).abs() < 1e-9, "{kind:?}");
        }
        let spin = Profile::build(ProfileKind::Spin, &o, 1);
        assert!((spin.net_rotation_deg() - 720.0).abs() < 1e-9);
        let room = Profile::build(ProfileKind::Room, &o, 1);
        assert!(room.at(0.0).motors);
        assert!(matches!(
            room.segments[0].kind,
            SegmentKind::Straight { .. }
        ));
    }

    #[test]
    fn short_turns_keep_their_angle_with_a_lower_peak() {
        let mut b = Builder::new(f64::INFINITY);
        b.turn(5.0, 90.0, 0.15);
        let p = Profile {
            kind: ProfileKind::Spin,
            duration_s: b.t,
            segments: b.segs,
            bumps_s: vec![],
            bump_deg: 0.0,
        };
        assert!((p.net_rotation_deg() - 5.0).abs() < 1e-9);
    }
}
