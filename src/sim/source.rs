//! [`SimSource`]: a simulated L3GD20 on a robot, as a [`SignalSource`].
//!
//! Per sample, in this order:
//! 1. the true body rates from the profile, plus the platform's rocking
//!    about x and y while the motors run (tones and broadband noise; the
//!    level follows the motors and the floor with a 0.1 s time constant;
//!    with `fan_through_pauses` the fan keeps [`FAN_VIBRATION_SHARE`] of it
//!    through the pauses and stops between the first and last motion);
//! 2. into the sensor frame through the tilt rotation, then per-axis scale
//!    error (with its temperature coefficient) and cross-axis sensitivity;
//! 3. plus the zero-rate level (offset at 25 degC, the power-up change, the
//!    temperature coefficient times the die temperature), the Gauss-Markov
//!    bias, the motion bias (vibration rectification on x, y, z, with the
//!    vibration power, and on the robot a z shift while any motor runs),
//!    white rate noise and vibration-induced z noise;
//! 4. through the chip's low-pass filter.
//!
//! Quantisation and saturation are the chip's (the mock device, or
//! [`super::simulate_records`]), not the source's. Not modelled: rate
//! nonlinearity (0.2 % FS, cancels on alternating turns), g-sensitivity
//! (a floor robot's accelerations are small), temperature of the oscillator.

use rand_pcg::Pcg64;

use super::noise::{
    BROADBAND_POWER_SHARE, FAN_VIBRATION_SHARE, GaussMarkov, LowPass, Stream, gauss, rng,
    white_sigma,
};
use super::profile::{Profile, ProfilePoint, SegmentKind};
use super::{Mounting, SimSpec};
use crate::signal::{SignalSource, SourceSample};

/// Time constant of the vibration level following the motors, s.
pub const MOTOR_SPINUP_S: f64 = 0.1;

/// A simulated unit running one profile. Deterministic for a spec.
pub struct SimSource {
    profile: Profile,
    spec: SimSpec,
    rot: [[f64; 3]; 3],
    ambient_c: f64,
    turn_on_dps: [f64; 3],
    tone_phase: [[f64; 3]; 2],
    gm: [GaussMarkov; 3],
    lpf: [LowPass; 3],
    white: Pcg64,
    walk: Pcg64,
    vib: Pcg64,
    /// The vibration's share of the driving level (follows the motors).
    motors: f64,
    /// Whether any motor runs (drive, or the fan), 0-1 (follows them).
    powered: f64,
    /// The fan runs over [start, end) s.
    fan_s: Option<(f64, f64)>,
    floor: f64,
    last_t: Option<f64>,
    /// The most recent true motion, for callers that want more truth.
    pub last_point: ProfilePoint,
}

impl SimSource {
    pub fn new(spec: &SimSpec) -> Self {
        let u = &spec.unit;
        let mut run = rng(spec.seed, Stream::Run);
        let ambient_c = spec
            .ambient_c
            .unwrap_or_else(|| 19.0 + 8.0 * rand::Rng::random::<f64>(&mut run));
        let mut turn_on_dps = [0.0; 3];
        let mut tone_phase = [[0.0; 3]; 2];
        if spec.noise {
            for t in &mut turn_on_dps {
                *t = u.turn_on_repeat_dps * gauss(&mut run);
            }
        }
        let mut vib = rng(spec.seed, Stream::Vibration);
        for axis in &mut tone_phase {
            for p in axis.iter_mut() {
                *p = std::f64::consts::TAU * rand::Rng::random::<f64>(&mut vib);
            }
        }
        let mut walk = rng(spec.seed, Stream::BiasWalk);
        let gm_sigma = |i: usize| {
            if spec.noise {
                u.bias_instability_dps[i]
            } else {
                0.0
            }
        };
        let gm = [0, 1, 2].map(|i| GaussMarkov::new(gm_sigma(i), u.bias_tau_s[i], &mut walk));
        let profile = spec.build_profile();
        let fan_s = spec
            .fan_through_pauses
            .then(|| fan_window(&profile))
            .flatten();
        SimSource {
            profile,
            fan_s,
            powered: 0.0,
            rot: u.body_to_sensor(),
            ambient_c,
            turn_on_dps,
            tone_phase,
            gm,
            lpf: [0, 1, 2].map(|_| LowPass::new(spec.bandwidth_hz)),
            white: rng(spec.seed, Stream::White),
            walk,
            vib,
            motors: 0.0,
            floor: 1.0,
            last_t: None,
            last_point: ProfilePoint::default(),
            spec: spec.clone(),
        }
    }

    pub fn profile(&self) -> &Profile {
        &self.profile
    }

    /// The ambient temperature of this run, degC.
    pub fn ambient_c(&self) -> f64 {
        self.ambient_c
    }

    /// The zero-rate change at this power-up (drawn from the run seed), dps.
    pub fn turn_on_dps(&self) -> [f64; 3] {
        self.turn_on_dps
    }

    fn rocking(&mut self, t: f64, level: f64) -> [f64; 2] {
        let u = &self.spec.unit;
        let mut out = [0.0; 2];
        if level <= 0.0 {
            return out;
        }
        let tone_amp = |share: f64| ((1.0 - BROADBAND_POWER_SHARE) * share * 2.0).sqrt();
        let bb = BROADBAND_POWER_SHARE.sqrt();
        for (a, o) in out.iter_mut().enumerate() {
            let mut s = 0.0;
            for k in 0..3 {
                let w = std::f64::consts::TAU * u.vibration_tones_hz[k];
                s += tone_amp(u.vibration_tone_share[k]) * (w * t + self.tone_phase[a][k]).sin();
            }
            s += bb * gauss(&mut self.vib);
            *o = level * u.vibration_axis_gain[a] * s;
        }
        out
    }
}

impl SignalSource for SimSource {
    fn sample(&mut self, t_s: f64) -> SourceSample {
        let dt = match self.last_t {
            Some(p) if t_s > p => t_s - p,
            _ => 1.0 / self.spec.real_odr_hz(),
        };
        self.last_t = Some(t_s);
        let p = self.profile.at(t_s);
        self.last_point = p;
        let fan = self.fan_s.is_some_and(|(a, b)| t_s >= a && t_s < b);
        let target = if p.motors {
            1.0
        } else if fan {
            FAN_VIBRATION_SHARE
        } else {
            0.0
        };
        let k = 1.0 - (-dt / MOTOR_SPINUP_S).exp();
        self.motors += (target - self.motors) * k;
        let on = if p.motors || fan { 1.0 } else { 0.0 };
        self.powered += (on - self.powered) * k;
        self.floor += (p.vibration - self.floor) * k;
        let level = self.spec.vibration_dps * self.motors * self.floor;

        let mut body = p.body_rate_dps;
        let rock = self.rocking(t_s, level);
        body[0] += rock[0];
        body[1] += rock[1];

        let u = &self.spec.unit;
        let temp_c = u.temperature_c(self.ambient_c, t_s);
        let mut sensor = [0.0; 3];
        for (i, s) in sensor.iter_mut().enumerate() {
            *s = (0..3).map(|j| self.rot[i][j] * body[j]).sum();
        }
        let zero = u.zero_rate_dps(temp_c);
        let coupling = match self.spec.mounting {
            Mounting::Robot => self.powered,
            Mounting::Turntable => 0.0,
        };
        let rect = u.rectification_dps(level, coupling);
        let mut rate = [0.0; 3];
        for i in 0..3 {
            let gain = 1.0 + u.scale_error[i] + u.scale_temp_coeff_per_c[i] * (temp_c - 25.0);
            let cross: f64 = (0..3)
                .filter(|&j| j != i)
                .map(|j| u.cross_axis[i][j] * sensor[j])
                .sum();
            let gm = if self.spec.noise {
                self.gm[i].step(dt, &mut self.walk)
            } else {
                0.0
            };
            let mut noise = 0.0;
            if self.spec.noise {
                noise = white_sigma(u.noise_density[i], dt) * gauss(&mut self.white);
                if i == 2 {
                    noise += u.vibration_z_noise_ratio * level * gauss(&mut self.white);
                }
            }
            let x = gain * sensor[i] + cross + zero[i] + self.turn_on_dps[i] + gm + rect[i] + noise;
            rate[i] = self.lpf[i].step(x, dt);
        }
        SourceSample {
            rate_dps: rate,
            temp_c,
            truth_heading_deg: p.heading_deg,
        }
    }
}

/// From the start of the first moving segment to the end of the last one:
/// when a cleaning robot's fan and brushes run.
fn fan_window(p: &Profile) -> Option<(f64, f64)> {
    let moving = |s: &&super::profile::Segment| !matches!(s.kind, SegmentKind::Still { .. });
    let first = p.segments.iter().find(moving)?;
    let last = p.segments.iter().rev().find(moving)?;
    Some((first.start_s, last.start_s + last.duration_s))
}
