//! Synthetic recordings for the fit's unit tests: not a full simulation, a
//! unit whose every term is known.

use rand::SeedableRng;
use rand_distr::{Distribution, Normal as Gauss};

use super::{Classifier, FitInput, FitOptions};
use crate::recording::Record;

const SENS: f64 = 8.75e-3;

/// The fit's arithmetic is tested under the paper's classification (the
/// synthetic data below are not a full simulation).
pub fn paper_opts() -> FitOptions {
    FitOptions {
        classifier: Classifier::Paper,
        ..FitOptions::default()
    }
}

/// A small synthetic unit: the true rate goes through scale, tilt,
/// start-up offset, a motion bias k0 + kv*vibr and white noise; the robot
/// vibrates (silent-axis noise of `vib_sd`) while moving.
pub struct Unit {
    pub offset: [f64; 3],
    pub scale: f64,
    pub tilt: [f64; 2],
    pub k0: f64,
    pub kv: f64,
    pub noise_sd: f64,
    /// Warm-up, degC per minute, and the z zero-rate change per degC.
    pub warm_c_per_min: f64,
    pub tempco: f64,
}

/// `segments`: (duration s, target yaw rate dps, vibration sd dps). The
/// rate slews to its target at 900 dps/s, as a turntable or robot does;
/// the truth is the exact integral of that piecewise-linear rate.
pub fn record(unit: &Unit, segments: &[(f64, f64, f64)], seed: u64, with_truth: bool) -> FitInput {
    let hz = 95.0;
    let dt = 1.0 / hz;
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
    let g = Gauss::new(0.0, 1.0).unwrap();
    let mut i = 0u32;
    let mut heading = 0.0;
    let mut rate: f64 = 0.0;
    let mut records = Vec::new();
    for &(dur, target, vib) in segments {
        let n = (dur * hz).round() as usize;
        for _ in 0..n {
            let prev = rate;
            rate = target.clamp(rate - 900.0 * dt, rate + 900.0 * dt);
            if i > 0 {
                heading += 0.5 * (prev + rate) * dt;
            }
            let moving = rate != 0.0 || vib > 0.0;
            let vibr = vib * vib;
            let temp = unit.warm_c_per_min * f64::from(i) * dt / 60.0;
            let bias = if moving {
                unit.k0 + unit.kv * vibr
            } else {
                0.0
            } + unit.tempco * temp;
            // A tilted sensor sees the rotation along (a_xz, a_yz, 1)/norm.
            let norm = (1.0 + unit.tilt[0].powi(2) + unit.tilt[1].powi(2)).sqrt();
            let r = rate / norm;
            let mut w = [
                unit.offset[0] + unit.tilt[0] * r + vib * g.sample(&mut rng),
                unit.offset[1] + unit.tilt[1] * r + vib * g.sample(&mut rng),
                unit.offset[2] + unit.scale * r + bias,
            ];
            for v in w.iter_mut() {
                *v += unit.noise_sd * g.sample(&mut rng);
            }
            records.push(Record {
                t_s: f64::from(i) * dt,
                raw: w.map(|v| (v / SENS).round() as i16),
                temp_raw: -(temp.round() as i8),
                truth_heading_deg: with_truth.then_some(heading),
            });
            i += 1;
        }
    }
    FitInput {
        name: format!("synthetic-{seed}"),
        sensitivity_dps: SENS,
        records,
        expected_net_rotation_deg: (!with_truth).then_some(heading),
    }
}

pub fn unit() -> Unit {
    Unit {
        offset: [0.8, -0.3, 1.1],
        scale: 1.01,
        tilt: [0.014, -0.03],
        k0: 0.37,
        kv: 0.0,
        noise_sd: 0.3,
        warm_c_per_min: 0.0,
        tempco: 0.0,
    }
}

/// The paper's test, `cycles` times: left 360 at 90 dps, pause, right.
pub fn paper_test(cycles: usize, vib: f64) -> Vec<(f64, f64, f64)> {
    let mut s = vec![(10.0, 0.0, 0.0)];
    for _ in 0..cycles {
        s.extend([
            (4.0, 90.0, vib),
            (0.35, 0.0, vib),
            (4.0, -90.0, vib),
            (0.35, 0.0, vib),
        ]);
    }
    s
}
