//! The error model of one simulated L3GD20 unit: what differs from one
//! physical part to the next ([`UnitParams`]), and the small stochastic
//! building blocks the source composes ([`GaussMarkov`], [`LowPass`]).
//!
//! Ranges come from the L3GD20 datasheet (zero-rate level, 0.03 dps/degC,
//! 0.03 dps/sqrt(Hz), +-2 % sensitivity over temperature) and from the paper's
//! section IV (still means near 1 dps, tilt regressions of 0.001-0.034, a
//! z bias in motion that differs from the still bias by about 0.6 dps on the
//! robot and hardly at all on the turntable). Every unit is drawn from those
//! ranges so that nothing downstream can be tuned to one exact set.

use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, StandardNormal};
use rand_pcg::Pcg64;

/// The per-axis vibration level (rms of the rocking rate about x and y, dps)
/// of a robot vacuum driving on a hard floor; `--vibration robot`.
pub const ROBOT_VIBRATION_DPS: f64 = 4.0;
/// The vibration level of a lab turntable; `--vibration turntable`.
pub const TURNTABLE_VIBRATION_DPS: f64 = 0.25;
/// Range of the magnitude of a drawn unit's z shift in motion on the robot
/// (both parts of the motion bias together), dps: the paper's robot showed
/// about 0.6 (section IV); docs/architecture.md section 6 plans for 0.2-1.0.
pub const MOTION_BIAS_SHIFT_DPS: (f64, f64) = (0.2, 1.0);
/// The vibration of the fan and brushes alone (drive motors stopped), as a
/// share of the level while driving.
pub const FAN_VIBRATION_SHARE: f64 = 1.0;
/// Share of the vibration power in the broadband part (the rest is in tones).
pub const BROADBAND_POWER_SHARE: f64 = 0.4;

/// One simulated physical unit (sensor on its board, mounted on its robot).
/// Fields that are per axis are `[x, y, z]` in the sensor frame.
#[derive(Clone, Debug, PartialEq)]
pub struct UnitParams {
    /// Zero-rate level at 25 degC, dps.
    pub offset_dps: [f64; 3],
    /// Standard deviation of the change of the zero-rate level from one
    /// power-up to the next (the paper: means change "over 15 %"), dps.
    pub turn_on_repeat_dps: f64,
    /// Rate noise density, dps/sqrt(Hz): angle random walk density x sqrt(t).
    pub noise_density: [f64; 3],
    /// Bias instability: stationary standard deviation of a first-order
    /// Gauss-Markov bias, dps.
    pub bias_instability_dps: [f64; 3],
    /// Correlation time of that Gauss-Markov bias, s.
    pub bias_tau_s: [f64; 3],
    /// Zero-rate change with temperature, dps/degC.
    pub temp_coeff_dps_per_c: [f64; 3],
    /// Curvature of the zero-rate level against temperature, dps/degC^2
    /// (real parts are not linear; a linear fit leaves this behind).
    pub temp_coeff2_dps_per_c2: [f64; 3],
    /// Sensitivity (scale) error at 25 degC, as a fraction (0.01 = +1 %).
    pub scale_error: [f64; 3],
    /// Sensitivity change with temperature, fraction per degC.
    pub scale_temp_coeff_per_c: [f64; 3],
    /// Angle between the sensor's z axis and the vertical, degrees.
    pub tilt_deg: f64,
    /// Direction of that tilt in the body frame (0 = towards body x), degrees.
    pub tilt_azimuth_deg: f64,
    /// Cross-axis sensitivity: `cross_axis[i][j]` is the fraction of the rate
    /// about sensor axis j that appears on output i (diagonal unused).
    pub cross_axis: [[f64; 3]; 3],
    /// Vibration rectification: shift of the z output at the robot's
    /// vibration level ([`ROBOT_VIBRATION_DPS`]); it scales with the
    /// vibration power, dps. One part of the motion bias.
    pub rectification_z_dps: f64,
    /// The same for the x and y outputs, dps.
    pub rectification_xy_dps: [f64; 2],
    /// Shift of the z output while the motors run (drive, fan or brushes),
    /// whatever the vibration level (electrical coupling), dps. The other
    /// part of the motion bias; only on the robot (a turntable's motor is
    /// far from the sensor).
    pub rectification_offset_dps: f64,
    /// Vibration-induced noise on z (not a rotation), as a fraction of the
    /// rocking rms.
    pub vibration_z_noise_ratio: f64,
    /// Frequencies of the platform's vibration tones, Hz.
    pub vibration_tones_hz: [f64; 3],
    /// Share of the tonal vibration power in each tone (sums to 1).
    pub vibration_tone_share: [f64; 3],
    /// Rocking about x and y relative to the nominal level.
    pub vibration_axis_gain: [f64; 2],
    /// Self-heating of the board after power-up, degC.
    pub warmup_degc: f64,
    /// Time constant of that warm-up, s.
    pub warmup_tau_s: f64,
    /// Error of the real output data rate against the nominal one, percent.
    pub odr_error_pct: f64,
}

impl UnitParams {
    /// A fixed, mid-range unit (the paper's part: x and z still means near
    /// 1 dps, y near 0; a robot-level z rectification of -0.02 dps).
    pub fn typical() -> Self {
        UnitParams {
            offset_dps: [1.0, 0.05, 1.0],
            turn_on_repeat_dps: 0.1,
            noise_density: [0.03; 3],
            bias_instability_dps: [0.015; 3],
            bias_tau_s: [200.0; 3],
            temp_coeff_dps_per_c: [0.03, -0.03, 0.03],
            temp_coeff2_dps_per_c2: [0.0003, -0.0003, 0.0003],
            scale_error: [0.01, -0.01, 0.01],
            scale_temp_coeff_per_c: [0.00016, -0.00016, 0.00016],
            tilt_deg: 1.5,
            tilt_azimuth_deg: 30.0,
            cross_axis: [
                [0.0, 0.005, -0.005],
                [0.005, 0.0, 0.005],
                [-0.005, 0.005, 0.0],
            ],
            rectification_z_dps: -0.02,
            rectification_xy_dps: [-0.05, 0.03],
            rectification_offset_dps: 0.005,
            vibration_z_noise_ratio: 0.03,
            vibration_tones_hz: [6.0, 15.0, 32.0],
            vibration_tone_share: [0.5, 0.3, 0.2],
            vibration_axis_gain: [1.0, 0.9],
            warmup_degc: 3.0,
            warmup_tau_s: 300.0,
            odr_error_pct: 1.5,
        }
    }

    /// A perfect part: no offset, no noise, no tilt, no scale error, no
    /// temperature or vibration effects, exact ODR. Quantisation remains.
    pub fn ideal() -> Self {
        UnitParams {
            offset_dps: [0.0; 3],
            turn_on_repeat_dps: 0.0,
            noise_density: [0.0; 3],
            bias_instability_dps: [0.0; 3],
            bias_tau_s: [200.0; 3],
            temp_coeff_dps_per_c: [0.0; 3],
            temp_coeff2_dps_per_c2: [0.0; 3],
            scale_error: [0.0; 3],
            scale_temp_coeff_per_c: [0.0; 3],
            tilt_deg: 0.0,
            tilt_azimuth_deg: 0.0,
            cross_axis: [[0.0; 3]; 3],
            rectification_z_dps: 0.0,
            rectification_xy_dps: [0.0; 2],
            rectification_offset_dps: 0.0,
            vibration_z_noise_ratio: 0.0,
            vibration_tones_hz: [6.0, 15.0, 32.0],
            vibration_tone_share: [0.5, 0.3, 0.2],
            vibration_axis_gain: [1.0, 1.0],
            warmup_degc: 0.0,
            warmup_tau_s: 300.0,
            odr_error_pct: 0.0,
        }
    }

    /// Draws a plausible unit. The same seed always gives the same unit.
    pub fn draw(unit_seed: u64) -> Self {
        let mut r = rng(unit_seed, Stream::Unit);
        let n = |r: &mut Pcg64, sd: f64, lim: f64| (gauss(r) * sd).clamp(-lim, lim);
        let sign = |r: &mut Pcg64| if r.random::<bool>() { 1.0 } else { -1.0 };
        let mut u = UnitParams::typical();
        for i in 0..3 {
            u.offset_dps[i] = n(&mut r, 1.5, 10.0);
            u.noise_density[i] = r.random_range(0.027..0.038);
            u.bias_instability_dps[i] = r.random_range(0.01..0.02);
            u.bias_tau_s[i] = r.random_range(100.0..300.0);
            u.temp_coeff_dps_per_c[i] = sign(&mut r) * r.random_range(0.015..0.045);
            u.temp_coeff2_dps_per_c2[i] = n(&mut r, 0.0003, 0.001);
            u.scale_error[i] = n(&mut r, 0.01, 0.03);
            // Datasheet: about 2 % over -40..85 degC.
            u.scale_temp_coeff_per_c[i] = sign(&mut r) * r.random_range(0.00004..0.0002);
        }
        u.turn_on_repeat_dps = r.random_range(0.05..0.15);
        u.tilt_deg = r.random_range(0.8..2.2);
        u.tilt_azimuth_deg = r.random_range(0.0..360.0);
        for i in 0..3 {
            for j in 0..3 {
                u.cross_axis[i][j] = if i == j { 0.0 } else { n(&mut r, 0.005, 0.015) };
            }
        }
        // Placeholders, redrawn at the end (kept so that the parameters drawn
        // after them stay those of earlier versions for each unit seed).
        u.rectification_z_dps = sign(&mut r) * r.random_range(0.005..0.04);
        u.rectification_xy_dps = [
            sign(&mut r) * r.random_range(0.0..0.1),
            sign(&mut r) * r.random_range(0.0..0.1),
        ];
        u.rectification_offset_dps = n(&mut r, 0.005, 0.015);
        u.vibration_z_noise_ratio = r.random_range(0.01..0.05);
        u.vibration_tones_hz = [
            r.random_range(3.0..8.0),
            r.random_range(10.0..20.0),
            r.random_range(22.0..45.0),
        ];
        let w: [f64; 3] = [
            r.random_range(0.2..1.0),
            r.random_range(0.2..1.0),
            r.random_range(0.2..1.0),
        ];
        let s: f64 = w.iter().sum();
        u.vibration_tone_share = [w[0] / s, w[1] / s, w[2] / s];
        u.vibration_axis_gain = [r.random_range(0.75..1.25), r.random_range(0.75..1.25)];
        u.warmup_degc = r.random_range(1.5..5.0);
        u.warmup_tau_s = r.random_range(120.0..600.0);
        u.odr_error_pct = r.random_range(-3.0..3.0);
        // The motion bias on the robot (drawn last so that the other
        // parameters of a unit seed stay what they were): the paper's robot
        // (section IV, "big vibrations of the robot") had a z bias in motion
        // of -0.37 dps against a still mean near 1 dps and -1.0 on the
        // turntable, a shift of about 0.6 dps. Each unit gets a shift of
        // 0.2-1.0 dps, either sign, split at random between a part while the
        // motors run (electrical coupling of the drive, the fan and the
        // brushes) and a part proportional to the vibration power
        // (rectification), both at the robot's nominal level.
        let shift = sign(&mut r) * r.random_range(MOTION_BIAS_SHIFT_DPS.0..MOTION_BIAS_SHIFT_DPS.1);
        let split: f64 = r.random();
        u.rectification_z_dps = shift * split;
        u.rectification_offset_dps = shift * (1.0 - split);
        u
    }

    /// The z shift in motion at the robot's nominal vibration with the
    /// motors running: both parts of the motion bias, dps.
    pub fn motion_bias_shift_dps(&self) -> f64 {
        self.rectification_z_dps + self.rectification_offset_dps
    }

    /// The sensor's z axis (the body vertical as the sensor sees it) and the
    /// rotation from body to sensor frame, row-major: `rate_sensor = R * rate_body`.
    pub fn body_to_sensor(&self) -> [[f64; 3]; 3] {
        tilt_rotation(self.tilt_deg, self.tilt_azimuth_deg)
    }

    /// Die temperature at `t_s` after power-up for an ambient temperature.
    pub fn temperature_c(&self, ambient_c: f64, t_s: f64) -> f64 {
        if self.warmup_tau_s <= 0.0 {
            return ambient_c + self.warmup_degc;
        }
        ambient_c + self.warmup_degc * (1.0 - (-t_s / self.warmup_tau_s).exp())
    }

    /// The deterministic zero-rate level of each axis at a temperature
    /// (offset at 25 degC plus the temperature terms), dps.
    pub fn zero_rate_dps(&self, temp_c: f64) -> [f64; 3] {
        let d = temp_c - 25.0;
        let mut z = [0.0; 3];
        for (i, zi) in z.iter_mut().enumerate() {
            *zi = self.offset_dps[i]
                + self.temp_coeff_dps_per_c[i] * d
                + self.temp_coeff2_dps_per_c2[i] * d * d;
        }
        z
    }

    /// Output shift from vibration rectification for a rocking level (rms
    /// per axis, dps) and a motor activity in [0, 1].
    pub fn rectification_dps(&self, level_dps: f64, motors: f64) -> [f64; 3] {
        let p = (level_dps / ROBOT_VIBRATION_DPS).powi(2);
        [
            self.rectification_xy_dps[0] * p,
            self.rectification_xy_dps[1] * p,
            self.rectification_z_dps * p + self.rectification_offset_dps * motors,
        ]
    }

    /// The real output data rate for a nominal one.
    pub fn real_odr_hz(&self, nominal_hz: f64) -> f64 {
        nominal_hz * (1.0 + self.odr_error_pct / 100.0)
    }

    /// Every parameter as `(key, value)` metadata pairs (values without
    /// whitespace; vectors comma-separated).
    pub fn metadata_pairs(&self) -> Vec<(String, String)> {
        let v3 = |a: &[f64; 3]| format!("{},{},{}", g(a[0]), g(a[1]), g(a[2]));
        let v2 = |a: &[f64; 2]| format!("{},{}", g(a[0]), g(a[1]));
        let c = &self.cross_axis;
        let cross = format!(
            "{},{},{},{},{},{}",
            g(c[0][1]),
            g(c[0][2]),
            g(c[1][0]),
            g(c[1][2]),
            g(c[2][0]),
            g(c[2][1])
        );
        [
            ("sim_offset_dps", v3(&self.offset_dps)),
            ("sim_turn_on_repeat_dps", g(self.turn_on_repeat_dps)),
            ("sim_noise_density_dps_rthz", v3(&self.noise_density)),
            ("sim_bias_instability_dps", v3(&self.bias_instability_dps)),
            ("sim_bias_tau_s", v3(&self.bias_tau_s)),
            ("sim_temp_coeff_dps_per_c", v3(&self.temp_coeff_dps_per_c)),
            (
                "sim_temp_coeff2_dps_per_c2",
                v3(&self.temp_coeff2_dps_per_c2),
            ),
            ("sim_scale_error", v3(&self.scale_error)),
            (
                "sim_scale_temp_coeff_per_c",
                v3(&self.scale_temp_coeff_per_c),
            ),
            ("sim_tilt_deg", g(self.tilt_deg)),
            ("sim_tilt_azimuth_deg", g(self.tilt_azimuth_deg)),
            ("sim_cross_axis_xy_xz_yx_yz_zx_zy", cross),
            ("sim_rectification_z_dps", g(self.rectification_z_dps)),
            ("sim_rectification_xy_dps", v2(&self.rectification_xy_dps)),
            (
                "sim_rectification_offset_dps",
                g(self.rectification_offset_dps),
            ),
            (
                "sim_vibration_z_noise_ratio",
                g(self.vibration_z_noise_ratio),
            ),
            ("sim_vibration_tones_hz", v3(&self.vibration_tones_hz)),
            ("sim_vibration_tone_share", v3(&self.vibration_tone_share)),
            ("sim_vibration_axis_gain", v2(&self.vibration_axis_gain)),
            ("sim_warmup_degc", g(self.warmup_degc)),
            ("sim_warmup_tau_s", g(self.warmup_tau_s)),
            ("sim_odr_error_pct", g(self.odr_error_pct)),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect()
    }
}

/// A compact, exact-enough rendering of a parameter for metadata.
pub(crate) fn g(x: f64) -> String {
    let s = format!("{x:.6}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" { "0".into() } else { s.into() }
}

/// Rotation taking body-frame rates to the frame of a sensor whose z axis is
/// tilted by `tilt_deg` from the body vertical towards azimuth `az_deg`.
/// Its third column is the body z axis in sensor coordinates, so a pure yaw
/// rate w appears as `w * (sin(tilt) cos(az), sin(tilt) sin(az), cos(tilt))`
/// (the paper's a_xz, a_yz are the first two over the third).
pub fn tilt_rotation(tilt_deg: f64, az_deg: f64) -> [[f64; 3]; 3] {
    let th = tilt_deg.to_radians();
    let az = az_deg.to_radians();
    // Rodrigues about the horizontal axis k = (-sin az, cos az, 0) by th,
    // so that R * e_z = (sin th cos az, sin th sin az, cos th).
    let (kx, ky) = (-az.sin(), az.cos());
    let (s, c) = (th.sin(), th.cos());
    let v = 1.0 - c;
    [
        [c + kx * kx * v, kx * ky * v, ky * s],
        [kx * ky * v, c + ky * ky * v, -kx * s],
        [-ky * s, kx * s, c],
    ]
}

/// First-order Gauss-Markov process, exact discretisation for any step.
#[derive(Clone, Debug)]
pub struct GaussMarkov {
    sigma: f64,
    tau_s: f64,
    value: f64,
}

impl GaussMarkov {
    /// Starts in its stationary distribution (the bias has been wandering
    /// long before power-up... or rather, from a random turn-on state).
    pub fn new(sigma: f64, tau_s: f64, rng: &mut Pcg64) -> Self {
        GaussMarkov {
            sigma,
            tau_s,
            value: sigma * gauss(rng),
        }
    }

    pub fn value(&self) -> f64 {
        self.value
    }

    /// Advances by `dt_s` and returns the new value.
    pub fn step(&mut self, dt_s: f64, rng: &mut Pcg64) -> f64 {
        let phi = (-dt_s / self.tau_s).exp();
        self.value = phi * self.value + self.sigma * (1.0 - phi * phi).sqrt() * gauss(rng);
        self.value
    }
}

/// The chip's digital low-pass filter, modelled as first order at the
/// selected cut-off (the real chip cascades LPF1 and LPF2; one pole at the
/// documented bandwidth is the approximation). DC gain 1: it leaves the
/// low-frequency noise (the angle random walk) alone and lowers the
/// per-sample spread.
#[derive(Clone, Debug)]
pub struct LowPass {
    cutoff_hz: f64,
    state: Option<f64>,
}

impl LowPass {
    pub fn new(cutoff_hz: f64) -> Self {
        LowPass {
            cutoff_hz,
            state: None,
        }
    }

    /// The filter coefficient for a step.
    pub fn alpha(cutoff_hz: f64, dt_s: f64) -> f64 {
        1.0 - (-2.0 * std::f64::consts::PI * cutoff_hz * dt_s).exp()
    }

    pub fn step(&mut self, x: f64, dt_s: f64) -> f64 {
        let y = match self.state {
            None => x,
            Some(y) => y + Self::alpha(self.cutoff_hz, dt_s) * (x - y),
        };
        self.state = Some(y);
        y
    }
}

/// Per-sample standard deviation, at the filter input, of white rate noise of
/// density `density` sampled every `dt_s`, in the gyro (IEEE 952) convention
/// that docs/architecture.md section 6 uses: the angle random walk is `density x
/// sqrt(t)` (0.03 dps/sqrt(Hz): about 0.5 deg over the paper's 270 s test).
/// (Reading the density as one-sided and flat to Nyquist would give 1/sqrt(2)
/// of that: a quieter gyro than the targets assume.)
pub fn white_sigma(density: f64, dt_s: f64) -> f64 {
    density / dt_s.sqrt()
}

/// The per-sample standard deviation of that noise at the chip's output,
/// after the [`LowPass`] (about density * sqrt(noise bandwidth)).
pub fn output_noise_sigma(density: f64, dt_s: f64, cutoff_hz: f64) -> f64 {
    let a = LowPass::alpha(cutoff_hz, dt_s);
    white_sigma(density, dt_s) * (a / (2.0 - a)).sqrt()
}

/// Independent random streams, so that switching one effect off leaves the
/// realisation of the others unchanged.
#[derive(Clone, Copy, Debug)]
pub enum Stream {
    Unit = 1,
    White = 2,
    BiasWalk = 3,
    Vibration = 4,
    Stamp = 5,
    Room = 6,
    Run = 7,
}

/// A reproducible generator for one stream of one seed.
pub fn rng(seed: u64, stream: Stream) -> Pcg64 {
    Pcg64::seed_from_u64(splitmix(seed ^ splitmix(stream as u64)))
}

fn splitmix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A standard normal draw.
pub fn gauss(r: &mut Pcg64) -> f64 {
    StandardNormal.sample(r)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mat_vec(m: &[[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
        let mut o = [0.0; 3];
        for i in 0..3 {
            o[i] = m[i][0] * v[0] + m[i][1] * v[1] + m[i][2] * v[2];
        }
        o
    }

    #[test]
    fn tilt_projects_yaw_rate_onto_x_and_y() {
        let r = tilt_rotation(2.0, 30.0);
        let s = mat_vec(&r, [0.0, 0.0, 90.0]);
        let st = 2f64.to_radians().sin();
        assert!((s[0] - 90.0 * st * 30f64.to_radians().cos()).abs() < 1e-9);
        assert!((s[1] - 90.0 * st * 30f64.to_radians().sin()).abs() < 1e-9);
        assert!((s[2] - 90.0 * 2f64.to_radians().cos()).abs() < 1e-9);
    }

    #[test]
    fn tilt_rotation_is_orthonormal() {
        let r = tilt_rotation(1.7, 123.0);
        for i in 0..3 {
            for j in 0..3 {
                let d: f64 = (0..3).map(|k| r[i][k] * r[j][k]).sum();
                let want = if i == j { 1.0 } else { 0.0 };
                assert!((d - want).abs() < 1e-12, "{i}{j}: {d}");
            }
        }
    }

    #[test]
    fn units_are_deterministic_and_differ_between_seeds() {
        assert_eq!(UnitParams::draw(7), UnitParams::draw(7));
        assert_ne!(UnitParams::draw(7), UnitParams::draw(8));
    }

    #[test]
    fn drawn_units_stay_in_their_documented_ranges() {
        for s in 0..200 {
            let u = UnitParams::draw(s);
            for i in 0..3 {
                assert!(u.offset_dps[i].abs() <= 10.0);
                assert!((0.027..0.038).contains(&u.noise_density[i]));
                assert!((0.01..0.02).contains(&u.bias_instability_dps[i]));
                assert!((0.015..0.045).contains(&u.temp_coeff_dps_per_c[i].abs()));
                assert!(u.scale_error[i].abs() <= 0.03);
                assert!(u.temp_coeff2_dps_per_c2[i].abs() <= 0.001);
            }
            assert!((0.8..2.2).contains(&u.tilt_deg));
            let shift = u.motion_bias_shift_dps();
            assert!((0.2..1.0).contains(&shift.abs()), "{shift}");
            // Both parts carry the shift's sign.
            assert!(u.rectification_z_dps * shift >= 0.0);
            assert!(u.rectification_offset_dps * shift >= 0.0);
            assert!(u.odr_error_pct.abs() <= 3.0);
            assert!((u.vibration_tone_share.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn drawn_units_vary_in_sign_and_size() {
        let units: Vec<_> = (0..50).map(UnitParams::draw).collect();
        let pos = units.iter().filter(|u| u.rectification_z_dps > 0.0).count();
        assert!(pos > 5 && pos < 45, "{pos}");
        let big = units.iter().filter(|u| u.offset_dps[2].abs() > 1.0).count();
        assert!(big > 5, "{big}");
    }

    #[test]
    fn gauss_markov_has_its_stationary_variance_and_correlation() {
        let mut r = rng(3, Stream::BiasWalk);
        let (sigma, tau, dt) = (0.015, 20.0, 0.5);
        let mut gm = GaussMarkov::new(sigma, tau, &mut r);
        let n = 200_000;
        let (mut s2, mut lag) = (0.0, 0.0);
        let mut prev = gm.value();
        for _ in 0..n {
            let v = gm.step(dt, &mut r);
            s2 += v * v;
            lag += v * prev;
            prev = v;
        }
        let var = s2 / n as f64;
        assert!((var.sqrt() / sigma - 1.0).abs() < 0.05, "{}", var.sqrt());
        let rho = lag / s2;
        assert!((rho - (-dt / tau).exp()).abs() < 0.01, "{rho}");
    }

    #[test]
    fn low_pass_keeps_dc_and_lowers_white_noise_as_predicted() {
        let mut lp = LowPass::new(25.0);
        for _ in 0..1000 {
            lp.step(2.5, 1.0 / 95.0);
        }
        assert!((lp.step(2.5, 1.0 / 95.0) - 2.5).abs() < 1e-12);

        let dt = 1.0 / 95.0;
        let mut r = rng(4, Stream::White);
        let mut lp = LowPass::new(25.0);
        let sw = white_sigma(0.03, dt);
        let n = 200_000;
        let mut s2 = 0.0;
        for _ in 0..n {
            let y = lp.step(sw * gauss(&mut r), dt);
            s2 += y * y;
        }
        let sd = (s2 / n as f64).sqrt();
        let want = output_noise_sigma(0.03, dt, 25.0);
        assert!((sd / want - 1.0).abs() < 0.02, "{sd} vs {want}");
        // About density * sqrt(2 x noise bandwidth) in this convention:
        // between sqrt(50) (the cut-off) and sqrt(95) (no filter at all).
        assert!(want > 0.03 * 50f64.sqrt() && want < 0.03 * 95f64.sqrt());
    }

    #[test]
    fn rectification_scales_with_vibration_power_and_is_zero_when_off() {
        let u = UnitParams::typical();
        assert_eq!(u.rectification_dps(0.0, 0.0), [0.0; 3]);
        let r = u.rectification_dps(ROBOT_VIBRATION_DPS, 1.0);
        assert!((r[2] - (-0.02 + 0.005)).abs() < 1e-12);
        let half = u.rectification_dps(ROBOT_VIBRATION_DPS / 2.0, 1.0);
        assert!((half[2] - (-0.005 + 0.005)).abs() < 1e-12);
    }

    #[test]
    fn warmup_rises_exponentially_to_its_plateau() {
        let u = UnitParams::typical();
        assert_eq!(u.temperature_c(22.0, 0.0), 22.0);
        let t = u.temperature_c(22.0, u.warmup_tau_s);
        assert!((t - (22.0 + 3.0 * (1.0 - (-1f64).exp()))).abs() < 1e-12);
        assert!((u.temperature_c(22.0, 1e6) - 25.0).abs() < 1e-9);
    }
}
