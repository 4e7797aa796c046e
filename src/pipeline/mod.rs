//! The correction pipeline (DESIGN.md section 3): pure, deterministic, no I/O
//! and no clock of its own. One [`HeadingOutput`] per input [`Sample`]; the
//! same recording gives bit-identical output in replay, in the daemon and in
//! tests.
//!
//! This is the plain baseline (start-up bias removal plus integration with dt
//! from the timestamps); the stages of DESIGN.md section 3 replace it.

pub mod calibrate;
pub mod calibration;
pub mod paper;

pub use calibration::Calibration;

use serde::{Deserialize, Serialize};

use crate::sample::{HeadingOutput, MotionState, Sample, flags};

/// The pipeline's settings: the `[pipeline]` table of the config.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PipelineConfig {
    /// Length of the still window at start-up whose mean is the zero-rate
    /// offset, seconds.
    pub startup_s: f64,
}

impl Default for PipelineConfig {
    fn default() -> Self {
        PipelineConfig { startup_s: 10.0 }
    }
}

/// What the pipeline needs to know about the device it reads.
#[derive(Clone, Debug, PartialEq)]
pub struct DeviceInfo {
    /// Sensitivity, deg/s per count (8.75e-3, 17.5e-3 or 70e-3).
    pub sensitivity_dps: f64,
    /// Nominal output data rate, Hz (only a first guess: dt comes from `t_s`).
    pub odr_hz: f64,
}

/// The correction pipeline.
#[derive(Clone, Debug)]
pub struct Pipeline {
    config: PipelineConfig,
    device: DeviceInfo,
    // start-up window
    n_cal: u64,
    sum_cal: [f64; 3],
    t_first: Option<f64>,
    calibrated: bool,
    bias_dps: [f64; 3],
    temp0: Option<f64>,
    // integration
    t_prev: Option<f64>,
    heading_deg: f64,
}

impl Pipeline {
    pub fn new(config: PipelineConfig, device: DeviceInfo) -> Self {
        Pipeline {
            config,
            device,
            n_cal: 0,
            sum_cal: [0.0; 3],
            t_first: None,
            calibrated: false,
            bias_dps: [0.0; 3],
            temp0: None,
            t_prev: None,
            heading_deg: 0.0,
        }
    }

    /// Processes one sample.
    pub fn push(&mut self, s: &Sample) -> HeadingOutput {
        let sens = self.device.sensitivity_dps;
        let w = [
            f64::from(s.raw[0]) * sens,
            f64::from(s.raw[1]) * sens,
            f64::from(s.raw[2]) * sens,
        ];
        let temp = -f64::from(s.temp_raw);
        let temp0 = *self.temp0.get_or_insert(temp);
        let t_first = *self.t_first.get_or_insert(s.t_s);
        let mut out_flags = s.flags;
        if s.raw.iter().any(|&c| c == i16::MAX || c == i16::MIN) {
            out_flags |= flags::SATURATED;
        }
        let dt = self.t_prev.map_or(0.0, |tp| (s.t_s - tp).max(0.0));
        self.t_prev = Some(s.t_s);

        let (rate, state) = if !self.calibrated {
            if s.t_s - t_first < self.config.startup_s {
                for (acc, v) in self.sum_cal.iter_mut().zip(w) {
                    *acc += v;
                }
                self.n_cal += 1;
                out_flags |= flags::CALIBRATING;
                (0.0, MotionState::Calibrating)
            } else {
                self.finish_calibration();
                let r = w[2] - self.bias_dps[2];
                self.heading_deg += r * dt;
                (r, MotionState::Turning)
            }
        } else {
            let r = w[2] - self.bias_dps[2];
            self.heading_deg += r * dt;
            (r, MotionState::Turning)
        };
        HeadingOutput {
            t_s: s.t_s,
            heading_deg: self.heading_deg,
            yaw_rate_dps: rate,
            bias_dps: self.bias_dps[2],
            heading_std_deg: 0.0,
            temperature_c: temp - temp0,
            vibration: 0.0,
            motion_state: state,
            flags: out_flags,
        }
    }

    fn finish_calibration(&mut self) {
        if self.n_cal > 0 {
            for (b, acc) in self.bias_dps.iter_mut().zip(self.sum_cal) {
                *b = acc / self.n_cal as f64;
            }
        }
        self.calibrated = true;
    }

    /// Sets the current heading (control request "set heading").
    pub fn set_heading_deg(&mut self, deg: f64) {
        self.heading_deg = deg;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dev() -> DeviceInfo {
        DeviceInfo {
            sensitivity_dps: 8.75e-3,
            odr_hz: 95.0,
        }
    }

    #[test]
    fn startup_mean_is_removed_and_rate_is_integrated_with_measured_dt() {
        let mut p = Pipeline::new(PipelineConfig { startup_s: 1.0 }, dev());
        let mut last = HeadingOutput::default();
        // 1 s still with a bias of 100 counts, then 1 s at +1000 counts above bias.
        for i in 0..200 {
            let t = i as f64 * 0.01;
            let z = if t < 1.0 { 100 } else { 1100 };
            last = p.push(&Sample {
                t_s: t,
                raw: [0, 0, z],
                temp_raw: 0,
                flags: 0,
            });
        }
        // 100 moving samples, each integrated over its 0.01 s interval.
        let expected = 1000.0 * 8.75e-3 * 0.01 * 100.0;
        assert!(
            (last.heading_deg - expected).abs() < 1e-9,
            "{}",
            last.heading_deg
        );
    }
}
