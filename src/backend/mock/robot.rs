//! The first signal source: a simple simulated robot. True yaw rate from a
//! piecewise-constant profile, a constant bias per axis and white noise.
//! The full noise model (bias instability, temperature, vibration, tilt)
//! lives in `crate::sim`; this one is small enough to predict by hand.

use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use rand_pcg::Pcg64;

use crate::signal::{SignalSource, SourceSample};

/// One stretch of constant true yaw rate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Segment {
    pub duration_s: f64,
    pub yaw_rate_dps: f64,
}

/// A piecewise-constant true yaw rate; after the last segment the robot is
/// still.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct YawProfile {
    segments: Vec<Segment>,
}

impl YawProfile {
    /// Never moves.
    pub fn still() -> Self {
        YawProfile::default()
    }

    /// Still for `still_s`, then turns at `rate_dps` for ever.
    pub fn still_then_turn(still_s: f64, rate_dps: f64) -> Self {
        YawProfile::segments(vec![
            Segment {
                duration_s: still_s,
                yaw_rate_dps: 0.0,
            },
            Segment {
                duration_s: f64::INFINITY,
                yaw_rate_dps: rate_dps,
            },
        ])
    }

    pub fn segments(segments: Vec<Segment>) -> Self {
        YawProfile { segments }
    }

    /// True yaw rate at `t_s`, deg/s. A segment owns [start, end).
    pub fn rate_dps(&self, t_s: f64) -> f64 {
        let mut start = 0.0;
        for s in &self.segments {
            if t_s < start + s.duration_s {
                return if t_s >= start { s.yaw_rate_dps } else { 0.0 };
            }
            start += s.duration_s;
        }
        0.0
    }

    /// True heading at `t_s`, degrees: the exact integral of the rate from 0.
    pub fn heading_deg(&self, t_s: f64) -> f64 {
        let mut start = 0.0;
        let mut heading = 0.0;
        for s in &self.segments {
            if t_s <= start {
                break;
            }
            let span = (t_s - start).min(s.duration_s);
            heading += span * s.yaw_rate_dps;
            start += s.duration_s;
        }
        heading
    }
}

/// The simple robot: the sensor's z axis is the robot's yaw axis, x and y
/// see no true rate.
#[derive(Clone, Debug)]
pub struct SimpleRobot {
    profile: YawProfile,
    bias_dps: [f64; 3],
    temp_c: f64,
    noise: Option<(Normal<f64>, Pcg64)>,
}

impl SimpleRobot {
    /// A noiseless, bias-free robot following `profile` at 25 degC.
    pub fn new(profile: YawProfile) -> Self {
        SimpleRobot {
            profile,
            bias_dps: [0.0; 3],
            temp_c: 25.0,
            noise: None,
        }
    }

    /// A constant zero-rate offset per axis, deg/s.
    pub fn with_bias(mut self, bias_dps: [f64; 3]) -> Self {
        self.bias_dps = bias_dps;
        self
    }

    /// White noise of `std_dps` per sample on each axis, seeded. (Per sample,
    /// not per sqrt(Hz): the source does not know the ODR; at ODR f and noise
    /// density d, std = d * sqrt(f / 2) for a bandwidth of f / 2.)
    /// A negative or non-finite std is treated as 0.
    pub fn with_noise(mut self, std_dps: f64, seed: u64) -> Self {
        let std = if std_dps.is_finite() && std_dps > 0.0 {
            std_dps
        } else {
            0.0
        };
        let normal = Normal::new(0.0, std).expect("std is finite and non-negative");
        self.noise = Some((normal, Pcg64::seed_from_u64(seed)));
        self
    }

    /// The die temperature the robot reports, degC (constant).
    pub fn with_temperature(mut self, temp_c: f64) -> Self {
        self.temp_c = temp_c;
        self
    }

    pub fn profile(&self) -> &YawProfile {
        &self.profile
    }
}

impl SignalSource for SimpleRobot {
    fn sample(&mut self, t_s: f64) -> SourceSample {
        let truth = [0.0, 0.0, self.profile.rate_dps(t_s)];
        let mut rate_dps = [0.0; 3];
        for (i, r) in rate_dps.iter_mut().enumerate() {
            *r = truth[i] + self.bias_dps[i];
            if let Some((normal, rng)) = &mut self.noise {
                *r += normal.sample(rng);
            }
        }
        SourceSample {
            rate_dps,
            temp_c: self.temp_c,
            truth_heading_deg: self.profile.heading_deg(t_s),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn heading_is_the_integral_of_the_profile() {
        let p = YawProfile::segments(vec![
            Segment {
                duration_s: 2.0,
                yaw_rate_dps: 0.0,
            },
            Segment {
                duration_s: 4.0,
                yaw_rate_dps: 90.0,
            },
            Segment {
                duration_s: 1.0,
                yaw_rate_dps: -30.0,
            },
        ]);
        assert_eq!(p.heading_deg(1.0), 0.0);
        assert_eq!(p.heading_deg(3.0), 90.0);
        assert_eq!(p.heading_deg(6.0), 360.0);
        assert_eq!(p.heading_deg(100.0), 330.0);
        assert_eq!(p.rate_dps(2.0), 90.0);
        assert_eq!(p.rate_dps(6.5), -30.0);
        assert_eq!(p.rate_dps(7.0), 0.0);
    }

    #[test]
    fn noiseless_robot_outputs_truth_plus_bias() {
        let mut r =
            SimpleRobot::new(YawProfile::still_then_turn(1.0, 45.0)).with_bias([0.5, -0.5, 2.0]);
        let s = r.sample(0.5);
        assert_eq!(s.rate_dps, [0.5, -0.5, 2.0]);
        let s = r.sample(3.0);
        assert_eq!(s.rate_dps, [0.5, -0.5, 47.0]);
        assert_eq!(s.truth_heading_deg, 90.0);
        assert_eq!(s.temp_c, 25.0);
    }

    #[test]
    fn noise_is_seeded_and_has_the_requested_spread() {
        let draw = |seed| {
            let mut r = SimpleRobot::new(YawProfile::still()).with_noise(0.2, seed);
            (0..5000)
                .map(|i| r.sample(i as f64 * 0.01).rate_dps[2])
                .collect::<Vec<_>>()
        };
        let a = draw(3);
        assert_eq!(a, draw(3));
        assert_ne!(a, draw(4));
        let mean = a.iter().sum::<f64>() / a.len() as f64;
        let var = a.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / a.len() as f64;
        assert!(mean.abs() < 0.02, "mean {mean}");
        assert!((var.sqrt() - 0.2).abs() < 0.01, "std {}", var.sqrt());
    }
}
