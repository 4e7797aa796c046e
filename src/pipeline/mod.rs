//! The correction pipeline (DESIGN.md section 3): pure, deterministic, no I/O
//! and no clock of its own. One [`HeadingOutput`] per input [`Sample`]; the
//! same recording gives bit-identical output in replay, in the daemon and in
//! tests.
//!
//! Stages, each its own type with its own tests, composed by [`Pipeline`]:
//! [`decode`] -> [`timebase`] -> [`startup`] (until calibrated) ->
//! [`inclination`] (projection onto the vertical) -> [`vibration`] ->
//! [`stillness`] -> [`temperature`] and [`motion_bias`] -> [`kalman`] ->
//! [`hde`] -> output. [`fault`] watches for a stuck sensor. Every stage has an
//! `enabled` switch in its `[pipeline.<stage>]` table, so an ablation is one
//! flag away.

// Per-axis loops index several arrays at once; indices read clearer there.
#![allow(clippy::needless_range_loop)]

pub mod calibration;
pub mod decode;
pub mod fault;
pub mod hde;
pub mod inclination;
pub mod kalman;
pub mod motion_bias;
pub mod paper;
pub mod startup;
pub mod stillness;
pub mod temperature;
#[cfg(test)]
mod testing;
pub mod timebase;
pub mod vibration;
mod window;

pub use calibration::{Calibration, MotionBiasPoint};
pub use startup::BiasSource;
pub use temperature::{BiasBin, BiasTable};

use serde::{Deserialize, Serialize};

use crate::sample::{HeadingOutput, MotionState, Sample, flags};
use decode::Decoder;
use fault::{FaultConfig, StuckDetector};
use hde::{Hde, HdeConfig};
use inclination::{Inclination, InclinationConfig};
use kalman::{Kalman, KalmanConfig, Motion};
use motion_bias::{MotionBias, MotionBiasConfig};
use startup::{Startup, StartupConfig, StartupResult, StartupStep};
use stillness::{Still, Stillness, StillnessConfig};
use temperature::{Temperature, TemperatureConfig};
use timebase::{Timebase, TimebaseConfig};
use vibration::{Vibration, VibrationConfig};

/// The pipeline's settings: the `[pipeline]` table of the config.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PipelineConfig {
    /// Length of the still window at start-up whose mean is the zero-rate
    /// offset, seconds. Default 10.
    pub startup_s: f64,
    /// Give up waiting for a still start-up window after this long and fall
    /// back (flagged degraded), seconds. Default 20.
    pub startup_timeout_s: f64,
    /// Seconds of stillness after a degraded start that clear the degraded
    /// flag (the bias has been measured by then). Default 10.
    pub degraded_clear_still_s: f64,
    /// Time constant of the x/y bias tracking while still, seconds. Default 20.
    pub xy_bias_tau_s: f64,
    pub startup: StartupConfig,
    pub timebase: TimebaseConfig,
    pub stillness: StillnessConfig,
    pub inclination: InclinationConfig,
    pub vibration: VibrationConfig,
    pub motion_bias: MotionBiasConfig,
    pub temperature: TemperatureConfig,
    pub kalman: KalmanConfig,
    pub hde: HdeConfig,
    pub fault: FaultConfig,
}

impl Default for PipelineConfig {
    fn default() -> Self {
        PipelineConfig {
            startup_s: 10.0,
            startup_timeout_s: 20.0,
            degraded_clear_still_s: 10.0,
            xy_bias_tau_s: 20.0,
            startup: StartupConfig::default(),
            timebase: TimebaseConfig::default(),
            stillness: StillnessConfig::default(),
            inclination: InclinationConfig::default(),
            vibration: VibrationConfig::default(),
            motion_bias: MotionBiasConfig::default(),
            temperature: TemperatureConfig::default(),
            kalman: KalmanConfig::default(),
            hde: HdeConfig::default(),
            fault: FaultConfig::default(),
        }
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

/// Where the pipeline is, for the daemon's status.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PipelineStatus {
    /// Start-up calibration running: seconds of still data so far, restarts.
    Calibrating { still_s: f64, restarts: u32 },
    /// Calibrated; `degraded` while the start-up bias is a fallback not yet
    /// confirmed by enough stillness.
    Running {
        source: BiasSource,
        restarts: u32,
        degraded: bool,
    },
}

impl std::fmt::Display for PipelineStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            PipelineStatus::Calibrating { still_s, restarts } => write!(
                f,
                "calibrating: {still_s:.1} s still, window restarted {restarts} times"
            ),
            PipelineStatus::Running {
                source,
                restarts,
                degraded,
            } => write!(
                f,
                "running{}: bias from {}, start-up window restarted {restarts} times",
                if degraded { " (degraded)" } else { "" },
                source.as_str()
            ),
        }
    }
}

const MAX_LOOKBACK: usize = 64;

/// The stages that exist once start-up calibration is done.
#[derive(Clone, Debug)]
struct Running {
    result: StartupResult,
    /// x, y biases (tracked while still); z: the start-up value (the Kalman
    /// filter tracks the residual).
    bias: [f64; 3],
    noise: [f64; 3],
    stillness: Stillness,
    inclination: Inclination,
    vibration: Vibration,
    kalman: Kalman,
    hde: Hde,
    frozen_heading: Option<f64>,
    /// Still samples (yaw measurement, dt) waiting for confirmation.
    pending: [(f64, f64); MAX_LOOKBACK],
    pending_len: usize,
    pending_head: usize,
    lookback: usize,
    /// Settling samples (yaw measurement, its noise variance) waiting for
    /// confirmation.
    settle: [(f64, f64); MAX_LOOKBACK],
    settle_len: usize,
    settle_head: usize,
    /// Seconds since the robot last turned (infinite before the first turn).
    since_turn_s: f64,
    still_n: f64,
    still_s: f64,
    still_sum: [f64; 3],
    still_temp: f64,
    still_total_s: f64,
    moving_s: f64,
    last_run_end_h: Option<f64>,
    degraded: bool,
}

/// A gap longer than this many sample periods (lost FIFO levels, a device
/// gone and back) marks the output degraded until `degraded_clear_still_s`
/// of stillness have re-measured the bias.
pub const DEGRADING_GAP_PERIODS: f64 = 16.0;

/// The correction pipeline.
#[derive(Clone, Debug)]
pub struct Pipeline {
    config: PipelineConfig,
    calibration: Calibration,
    decoder: Decoder,
    timebase: Timebase,
    fault: StuckDetector,
    startup: Startup,
    motion_bias: MotionBias,
    temperature: Temperature,
    running: Option<Box<Running>>,
    heading_offset: f64,
    device: DeviceInfo,
}

impl Pipeline {
    pub fn new(config: PipelineConfig, device: DeviceInfo) -> Self {
        let calibration = Calibration::default();
        Pipeline {
            decoder: Decoder::new(device.sensitivity_dps),
            timebase: Timebase::new(config.timebase.clone(), device.odr_hz),
            fault: StuckDetector::new(config.fault.clone()),
            startup: Startup::new(
                config.startup.clone(),
                config.startup_s,
                config.startup_timeout_s,
            ),
            motion_bias: MotionBias::new(config.motion_bias.clone(), &calibration.motion_bias),
            temperature: Temperature::new(
                config.temperature.clone(),
                BiasTable::default(),
                calibration.bias_tempco_dps_per_c,
            ),
            calibration,
            config,
            running: None,
            heading_offset: 0.0,
            device,
        }
    }

    /// The device this pipeline decodes.
    pub fn device(&self) -> &DeviceInfo {
        &self.device
    }

    /// Restarts the start-up calibration (control request "re-calibrate"):
    /// the robot must stand still again; the heading is kept.
    pub fn recalibrate(&mut self) {
        let heading = self.current_heading();
        self.startup = Startup::new(
            self.config.startup.clone(),
            self.config.startup_s,
            self.config.startup_timeout_s,
        );
        self.running = None;
        self.heading_offset = 0.0;
        self.set_heading_deg(heading);
    }

    /// Applies a unit's calibration (before the first sample).
    pub fn with_calibration(mut self, calibration: Calibration) -> Self {
        self.motion_bias =
            MotionBias::new(self.config.motion_bias.clone(), &calibration.motion_bias);
        let table = self.temperature.table().clone();
        self.temperature = Temperature::new(
            self.config.temperature.clone(),
            table,
            calibration.bias_tempco_dps_per_c,
        );
        self.calibration = calibration;
        self
    }

    /// Starts from a persisted bias table (the daemon's state file): the
    /// start-up fallback, and the temperature slope in motion.
    pub fn with_bias_table(mut self, table: BiasTable) -> Self {
        self.temperature = Temperature::new(
            self.config.temperature.clone(),
            table,
            self.calibration.bias_tempco_dps_per_c,
        );
        self
    }

    /// The bias table as grown so far (for the daemon to persist).
    pub fn bias_table(&self) -> &BiasTable {
        self.temperature.table()
    }

    pub fn status(&self) -> PipelineStatus {
        match &self.running {
            None => PipelineStatus::Calibrating {
                still_s: self.startup.still_s(),
                restarts: self.startup.restarts(),
            },
            Some(r) => PipelineStatus::Running {
                source: r.result.source,
                restarts: r.result.restarts,
                degraded: r.degraded,
            },
        }
    }

    /// The start-up calibration's outcome, once done.
    pub fn startup_result(&self) -> Option<StartupResult> {
        self.running.as_ref().map(|r| r.result)
    }

    /// The current inclination coefficients (a_xz, a_yz), once running.
    pub fn tilt(&self) -> Option<[f64; 2]> {
        self.running.as_ref().map(|r| r.inclination.coeffs())
    }

    /// Sets the current heading (control request "set heading").
    pub fn set_heading_deg(&mut self, deg: f64) {
        let current = self.current_heading();
        self.heading_offset += deg - current;
    }

    fn current_heading(&self) -> f64 {
        let h = match &self.running {
            None => 0.0,
            Some(r) => r.frozen_heading.unwrap_or(r.kalman.heading()),
        };
        h + self.heading_offset
    }

    fn start_running(&mut self, res: StartupResult) {
        let period = self.timebase.period();
        let cfg = &self.config;
        let noise = res.noise;
        let kalman = Kalman::new(cfg.kalman.clone(), res.heading_deg, 0.0, res.bias_std_z)
            .with_lf_factor(res.lf_factor_z);
        let mut stillness = Stillness::new(cfg.stillness.clone(), period, noise);
        let still_now = res.source == BiasSource::StillWindow && cfg.stillness.enabled;
        if still_now {
            stillness.start_still();
        }
        self.running = Some(Box::new(Running {
            result: res,
            bias: res.bias,
            noise,
            stillness,
            inclination: Inclination::new(cfg.inclination.clone(), self.calibration.tilt),
            vibration: Vibration::new(&cfg.vibration, period),
            kalman,
            hde: Hde::new(cfg.hde.clone()),
            frozen_heading: still_now.then_some(res.heading_deg),
            pending: [(0.0, 0.0); MAX_LOOKBACK],
            pending_len: 0,
            pending_head: 0,
            lookback: ((cfg.stillness.lookback_s / period.max(1e-6)).round() as usize)
                .min(MAX_LOOKBACK),
            settle: [(0.0, 0.0); MAX_LOOKBACK],
            settle_len: 0,
            settle_head: 0,
            since_turn_s: f64::INFINITY,
            still_n: 0.0,
            still_s: 0.0,
            still_sum: [0.0; 3],
            still_temp: 0.0,
            still_total_s: 0.0,
            moving_s: 0.0,
            last_run_end_h: None,
            degraded: res.source.is_fallback(),
        }));
        if res.source == BiasSource::StillWindow {
            self.temperature
                .add_still(res.temp_abs_c, res.bias, res.still_s);
        }
    }

    /// Processes one sample.
    pub fn push(&mut self, s: &Sample) -> HeadingOutput {
        let d = self.decoder.step(s);
        let step = self.timebase.step(s.t_s);
        let dt = step.dt;
        let long_gap = step.gap && dt > DEGRADING_GAP_PERIODS * self.timebase.period();
        let mut out_flags = s.flags;
        if d.saturated {
            out_flags |= flags::SATURATED;
        }
        if step.gap {
            out_flags |= flags::GAP;
        }
        if self.fault.step(s.raw, dt) {
            out_flags |= flags::SENSOR_FAULT;
        }
        let mut out = HeadingOutput {
            t_s: s.t_s,
            temperature_c: d.temp_rel_c,
            ..HeadingOutput::default()
        };
        if self.running.is_none() {
            let table_bias = self.temperature.lookup(d.temp_abs_c);
            match self.startup.step(&d.w, dt, d.temp_abs_c, table_bias) {
                StartupStep::Collecting { .. } => {
                    out.heading_deg = self.heading_offset;
                    out.motion_state = MotionState::Calibrating;
                    out.flags = out_flags | flags::CALIBRATING;
                    return out;
                }
                StartupStep::Done(res) => {
                    // This sample is already in the start-up sums.
                    self.start_running(res);
                    let r = self.running.as_ref().expect("just started");
                    if r.degraded {
                        out_flags |= flags::DEGRADED;
                    }
                    out.heading_deg = r.kalman.heading() + self.heading_offset;
                    out.bias_dps = res.bias[2];
                    out.heading_std_deg = r.kalman.heading_std();
                    out.motion_state = if r.frozen_heading.is_some() {
                        MotionState::Still
                    } else {
                        MotionState::Straight
                    };
                    out.flags = out_flags;
                    return out;
                }
            }
        }
        let cal = &self.calibration;
        let cfg = &self.config;
        let db = self.temperature.bias_change(d.temp_abs_c);
        let r = self.running.as_mut().expect("running after start-up");
        r.kalman.shift_bias(db);

        let scale_t = 1.0 + cal.scale_tempco_per_c * d.temp_rel_c;
        let c: [f64; 3] = std::array::from_fn(|i| (d.w[i] - r.bias[i]) * cal.scale[i] * scale_t);
        let y = r.inclination.yaw_rate(&c);
        let kb = r.kalman.bias();
        let cz = [c[0], c[1], c[2] - kb];
        let vibr = r.vibration.step(r.inclination.residuals(&cz));
        let verdict = r.stillness.step(&[c[0], c[1], y - kb]);

        let noise_z2 = r.noise[2] * r.noise[2];
        let mut rate = 0.0;
        let mut motion_offset = 0.0;
        if verdict.is_still() {
            if verdict == Still::Entered {
                r.frozen_heading = Some(r.kalman.heading());
                // The quiet window that led here measures the bias too, at
                // the still noise (settling measured its older samples at a
                // larger noise, so counting them again adds little).
                let n = r.stillness.window_count().max(1) as f64;
                let m = r.stillness.window_mean(2) + kb;
                r.kalman.measure_bias(m, noise_z2 / n);
                r.settle_len = 0;
                r.still_n = 0.0;
                r.still_s = 0.0;
                r.still_sum = [0.0; 3];
                r.still_temp = 0.0;
            }
            // Delay the bias measurement until the sample is confirmed still.
            if r.lookback == 0 {
                r.kalman.still(y, noise_z2, dt);
            } else {
                if r.pending_len == r.lookback {
                    let (yo, dto) = r.pending[r.pending_head];
                    r.kalman.still(yo, noise_z2, dto);
                    r.pending_len -= 1;
                    r.pending_head = (r.pending_head + 1) % MAX_LOOKBACK;
                }
                let idx = (r.pending_head + r.pending_len) % MAX_LOOKBACK;
                r.pending[idx] = (y, dt);
                r.pending_len += 1;
            }
            let f = (dt / cfg.xy_bias_tau_s.max(1e-3)).min(1.0);
            r.bias[0] += f * (d.w[0] - r.bias[0]);
            r.bias[1] += f * (d.w[1] - r.bias[1]);
            r.still_n += 1.0;
            r.still_s += dt;
            r.still_total_s += dt;
            for i in 0..3 {
                r.still_sum[i] += d.w[i];
            }
            r.still_temp += d.temp_abs_c;
            if r.degraded && r.still_total_s >= cfg.degraded_clear_still_s {
                r.degraded = false;
            }
            out.motion_state = MotionState::Still;
        } else {
            if verdict == Still::Exited {
                r.frozen_heading = None;
                if r.still_n > 0.0 {
                    let n = r.still_n;
                    let mut b = r.still_sum.map(|v| v / n);
                    b[2] = r.result.bias[2] + r.kalman.bias();
                    self.temperature.add_still(r.still_temp / n, b, r.still_s);
                }
                self.motion_bias.still_measured(r.still_s);
            }
            motion_offset = self.motion_bias.offset(d.temp_rel_c, vibr);
            // Unconfirmed still samples were the onset of this motion.
            while r.pending_len > 0 {
                let (yo, dto) = r.pending[r.pending_head];
                r.kalman.moving(yo - motion_offset, noise_z2 + vibr, dto);
                r.pending_len -= 1;
                r.pending_head = (r.pending_head + 1) % MAX_LOOKBACK;
            }
            let k = self.motion_bias.scale_factor();
            rate = r
                .kalman
                .moving(kb + (y - kb) * k - motion_offset, noise_z2 + vibr, dt);
            r.moving_s += dt;
            r.inclination.step(&cz, dt, !d.saturated);
            let motion = r.kalman.motion();
            if matches!(motion, Motion::Turning | Motion::Accelerating) {
                r.since_turn_s = 0.0;
            } else {
                r.since_turn_s += dt;
            }
            // Settling after a turn: the yaw rate is zero while the motors
            // spin down, but the silent axes still ring, so the stillness
            // test waits. Each confirmed yaw-quiet sample measures the bias
            // with the still noise plus the ringing's excess variance (what
            // is left of the vibration, and of its rectification, weighs
            // little); motion resuming drops the unconfirmed ones.
            let quiet = if r.since_turn_s < cfg.stillness.settle_s {
                r.stillness.yaw_quiet()
            } else {
                None
            };
            match quiet {
                Some(excess) => {
                    if r.settle_len > 0 && r.settle_len >= r.lookback {
                        let (yo, ro) = r.settle[r.settle_head];
                        r.kalman.measure_bias(yo, ro);
                        r.settle_len -= 1;
                        r.settle_head = (r.settle_head + 1) % MAX_LOOKBACK;
                    }
                    let idx = (r.settle_head + r.settle_len) % MAX_LOOKBACK;
                    // Weighed by the square of how far the ringing has decayed
                    // against the last second's vibration: motors spinning
                    // down leave little (the yaw measures the bias), motors
                    // still running (a slow turn) count in full. (Linear in
                    // the share: robot after calibrate 1.58 / one run 2.20
                    // deg over 40 seeds x 2 units; squared: 1.57 / 2.10,
                    // f1tenth DS3 2.43 -> 1.39.)
                    let decayed = (excess / vibr.max(f64::MIN_POSITIVE)).min(1.0);
                    r.settle[idx] = (y, noise_z2 + excess * decayed * decayed);
                    r.settle_len += 1;
                }
                None => r.settle_len = 0,
            }
            let vib_ok = !cfg.vibration.enabled
                || vibr > cfg.hde.min_vibration_k * 0.5 * (r.noise[0].powi(2) + r.noise[1].powi(2));
            let h = r
                .hde
                .step(motion == Motion::Straight && vib_ok, r.kalman.heading(), dt);
            if h.applied {
                r.kalman.anchor_heading(h.correction_deg, h.fraction);
                out_flags |= flags::HDE_APPLIED;
            }
            if let Some(total) = h.run_total_deg {
                // Turned since the previous pulled run: the heading change
                // less this run's own pull.
                let now = r.kalman.heading();
                let turned = now - total - r.last_run_end_h.unwrap_or(now - total);
                self.motion_bias.refine(total, r.moving_s, turned);
                r.moving_s = 0.0;
                r.last_run_end_h = Some(now);
            }
            out.motion_state = match motion {
                Motion::Still | Motion::Straight => MotionState::Straight,
                Motion::Turning | Motion::Accelerating => MotionState::Turning,
            };
        }
        if long_gap {
            // The rate over the gap is unknown (it was integrated as the
            // sample after it): degraded until the bias is measured again
            // in a still period. The gap itself is no still time.
            r.degraded = true;
            r.still_total_s = 0.0;
        }
        if r.degraded {
            out_flags |= flags::DEGRADED;
        }
        out.heading_deg = r.frozen_heading.unwrap_or(r.kalman.heading()) + self.heading_offset;
        out.yaw_rate_dps = rate;
        out.bias_dps = r.result.bias[2] + r.kalman.bias() + motion_offset;
        out.heading_std_deg = r.kalman.heading_std();
        out.vibration = vibr;
        out.flags = out_flags;
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dev() -> DeviceInfo {
        DeviceInfo {
            sensitivity_dps: 8.75e-3,
            odr_hz: 100.0,
        }
    }

    fn sample(t: f64, raw: [i16; 3]) -> Sample {
        Sample {
            t_s: t,
            raw,
            temp_raw: 0,
            flags: 0,
        }
    }

    use super::testing::Noise;

    fn config(startup_s: f64) -> PipelineConfig {
        PipelineConfig {
            startup_s,
            ..PipelineConfig::default()
        }
    }

    #[test]
    fn startup_mean_is_removed_and_rate_is_integrated_with_measured_dt() {
        let mut p = Pipeline::new(config(1.0), dev());
        let mut last = HeadingOutput::default();
        // 2 s still with a bias of 100 counts, then 1 s at +1000 counts above bias.
        for i in 0..300 {
            let t = i as f64 * 0.01;
            let z = if i < 200 { 100 } else { 1100 };
            last = p.push(&sample(t, [0, 0, z]));
        }
        let expected = 1000.0 * 8.75e-3 * 0.01 * 100.0;
        assert!(
            (last.heading_deg - expected).abs() < 1e-6,
            "{}",
            last.heading_deg
        );
        assert!((last.yaw_rate_dps - 8.75).abs() < 1e-9);
        assert_eq!(last.motion_state, MotionState::Turning);
        assert_eq!(last.flags, 0);
    }

    #[test]
    fn output_is_calibrating_with_zero_heading_until_the_window_is_done() {
        let mut p = Pipeline::new(config(2.0), dev());
        let o = p.push(&sample(0.0, [10, 10, 10]));
        assert_eq!(o.flags & flags::CALIBRATING, flags::CALIBRATING);
        assert_eq!(o.motion_state, MotionState::Calibrating);
        assert!(matches!(p.status(), PipelineStatus::Calibrating { .. }));
        let mut n = Noise(1);
        let mut last = o;
        for i in 1..400 {
            let z = 100.0 + n.counts(20.0);
            last = p.push(&sample(i as f64 * 0.01, [0, 0, z.round() as i16]));
        }
        assert_eq!(last.flags & flags::CALIBRATING, 0);
        assert_eq!(last.motion_state, MotionState::Still);
        assert!(matches!(
            p.status(),
            PipelineStatus::Running {
                source: BiasSource::StillWindow,
                degraded: false,
                ..
            }
        ));
        assert!(!p.bias_table().bins.is_empty());
    }

    #[test]
    fn while_still_the_heading_does_not_move_at_all() {
        let mut p = Pipeline::new(config(2.0), dev());
        let mut n = Noise(2);
        let mut first = None;
        for i in 0..6000 {
            let raw = [
                (n.counts(20.0) - 30.0).round() as i16,
                (n.counts(20.0) + 10.0).round() as i16,
                (n.counts(20.0) + 150.0).round() as i16,
            ];
            let o = p.push(&sample(i as f64 * 0.01, raw));
            if i > 400 {
                assert_eq!(o.yaw_rate_dps, 0.0);
                let f = *first.get_or_insert(o.heading_deg);
                assert_eq!(o.heading_deg, f, "moved at sample {i}");
            }
        }
    }

    #[test]
    fn no_still_start_falls_back_degraded_and_keeps_the_turns() {
        let cfg = PipelineConfig {
            startup_s: 10.0,
            startup_timeout_s: 5.0,
            ..PipelineConfig::default()
        };
        let mut p = Pipeline::new(cfg, dev());
        let mut last = HeadingOutput::default();
        // Turning back and forth from the first sample for 20 s.
        let mut expected = 0.0;
        for i in 0..2000 {
            let t = i as f64 * 0.01;
            let z = (1500.0 + 1000.0 * (t * 5.0).sin()).round() as i16;
            if i > 0 {
                expected += f64::from(z) * 8.75e-3 * 0.01;
            }
            last = p.push(&sample(i as f64 * 0.01, [0, 0, z]));
        }
        assert_eq!(last.flags & flags::DEGRADED, flags::DEGRADED);
        assert!(matches!(
            p.status(),
            PipelineStatus::Running { degraded: true, .. }
        ));
        // Zero bias (nothing still): the whole rotation is kept.
        assert!(
            (last.heading_deg - expected).abs() < 0.1,
            "{} vs {expected}",
            last.heading_deg
        );
    }

    #[test]
    fn saturation_gap_and_input_flags_reach_the_output() {
        let mut p = Pipeline::new(config(0.5), dev());
        for i in 0..100 {
            p.push(&sample(i as f64 * 0.01, [0, 0, 0]));
        }
        let o = p.push(&Sample {
            t_s: 1.5,
            raw: [0, i16::MAX, 0],
            temp_raw: 0,
            flags: flags::SENSOR_FAULT,
        });
        assert_eq!(
            o.flags & (flags::SATURATED | flags::GAP | flags::SENSOR_FAULT),
            flags::SATURATED | flags::GAP | flags::SENSOR_FAULT
        );
    }

    #[test]
    fn a_long_gap_degrades_the_output_until_a_still_period_clears_it() {
        let cfg = PipelineConfig {
            degraded_clear_still_s: 2.0,
            ..config(1.0)
        };
        let mut p = Pipeline::new(cfg, dev());
        let mut n = Noise(5);
        let mut push = |p: &mut Pipeline, t: f64| {
            let z = (40.0 + n.counts(2.0)).round() as i16;
            let x = n.counts(2.0).round() as i16;
            p.push(&sample(t, [x, 0, z]))
        };
        let mut t = 0.0;
        for _ in 0..300 {
            let o = push(&mut p, t);
            t += 0.01;
            assert_eq!(o.flags & flags::DEGRADED, 0, "t {t}");
        }
        // A short gap (a few lost samples) is flagged but does not degrade.
        t += 0.05;
        let o = push(&mut p, t);
        assert_eq!(o.flags & (flags::GAP | flags::DEGRADED), flags::GAP);
        // Two seconds lost.
        t += 2.0;
        let o = push(&mut p, t);
        assert_eq!(
            o.flags & (flags::GAP | flags::DEGRADED),
            flags::GAP | flags::DEGRADED
        );
        let mut cleared_at = None;
        for i in 0..600 {
            t += 0.01;
            let o = push(&mut p, t);
            if o.flags & flags::DEGRADED == 0 {
                cleared_at = Some(i);
                break;
            }
        }
        let i = cleared_at.expect("still samples never cleared the degraded flag");
        assert!(
            i >= 190,
            "cleared after {i} samples, before 2 s of stillness"
        );
    }

    #[test]
    fn a_stuck_sensor_is_flagged() {
        let mut p = Pipeline::new(config(0.5), dev());
        let mut last = HeadingOutput::default();
        for i in 0..500 {
            last = p.push(&sample(i as f64 * 0.01, [3, 4, 5]));
        }
        assert_eq!(last.flags & flags::SENSOR_FAULT, flags::SENSOR_FAULT);
    }

    #[test]
    fn set_heading_moves_the_output_heading() {
        let mut p = Pipeline::new(config(0.5), dev());
        for i in 0..100 {
            p.push(&sample(i as f64 * 0.01, [0, 0, 0]));
        }
        p.set_heading_deg(90.0);
        let o = p.push(&sample(1.0, [0, 0, 0]));
        assert!((o.heading_deg - 90.0).abs() < 1e-9);
    }

    #[test]
    fn the_same_input_gives_bit_identical_output() {
        let run = || {
            let mut p = Pipeline::new(config(1.0), dev());
            let mut n = Noise(3);
            (0..3000)
                .map(|i| {
                    let z = 50.0 + n.counts(20.0) + if i > 1500 { 5000.0 } else { 0.0 };
                    p.push(&sample(i as f64 * 0.0105, [1, 2, z.round() as i16]))
                        .heading_deg
                        .to_bits()
                })
                .collect::<Vec<_>>()
        };
        assert_eq!(run(), run());
    }

    /// 2 s still (bias 100 counts), then per cycle a 1 s turn and a 0.35 s
    /// pause in which the silent axes ring down (`ring` counts, 0.1 s decay)
    /// and z shows `pause_z` counts. Returns the pipeline's z bias at the end.
    fn pauses_after_turns(settle_s: f64, pause_z: f64, ring: f64, cycles: usize) -> f64 {
        let mut cfg = config(2.0);
        cfg.stillness.settle_s = settle_s;
        let mut p = Pipeline::new(cfg, dev());
        let mut n = Noise(21);
        let mut t = 0.0;
        let mut last = HeadingOutput::default();
        let mut push = |p: &mut Pipeline, t: f64, x: f64, y: f64, z: f64| {
            let raw = [x, y, z].map(|v| (v + n.counts(20.0)).round() as i16);
            p.push(&sample(t, raw))
        };
        for _ in 0..200 {
            last = push(&mut p, t, 0.0, 0.0, 100.0);
            t += 0.01;
        }
        for _ in 0..cycles {
            for _ in 0..100 {
                last = push(&mut p, t, 0.0, 0.0, 100.0 + 5000.0);
                t += 0.01;
            }
            for k in 0..35 {
                let tau = k as f64 * 0.01;
                let v = ring * (-tau / 0.1).exp() * (2.0 * std::f64::consts::PI * 13.0 * tau).sin();
                last = push(&mut p, t, v, -v, pause_z);
                t += 0.01;
            }
        }
        last.bias_dps
    }

    #[test]
    fn a_pause_while_the_motors_spin_down_measures_the_bias() {
        // The bias moved by 10 counts (0.0875 deg/s) since start-up; the
        // silent axes ring (8.75 deg/s, 0.1 s decay) too long for the
        // stillness test in most pauses.
        let (start, truth) = (100.0 * 8.75e-3, 110.0 * 8.75e-3);
        let on = pauses_after_turns(0.6, 110.0, 1000.0, 30);
        let off = pauses_after_turns(0.0, 110.0, 1000.0, 30);
        assert!(on < truth && off < truth, "settling {on}, without {off}");
        assert!(
            on - start > 1.3 * (off - start),
            "settling {on}, without {off}, truth {truth}"
        );
    }

    #[test]
    fn a_slow_turn_with_the_motors_running_after_a_turn_barely_moves_the_bias() {
        // After one turn the robot keeps turning at 0.1 deg/s (11 counts)
        // with the silent axes vibrating at 1 deg/s amplitude.
        let run = |settle_s: f64| {
            let mut cfg = config(2.0);
            cfg.stillness.settle_s = settle_s;
            let mut p = Pipeline::new(cfg, dev());
            let mut n = Noise(22);
            let mut last = HeadingOutput::default();
            for i in 0..800 {
                let t = i as f64 * 0.01;
                let (v, z) = match i {
                    0..200 => (0.0, 100.0),
                    200..300 => (0.0, 5100.0),
                    _ => (114.0 * (2.0 * std::f64::consts::PI * 13.0 * t).sin(), 111.0),
                };
                let raw = [v, -v, z].map(|c| (c + n.counts(20.0)).round() as i16);
                last = p.push(&sample(t, raw));
            }
            last.bias_dps
        };
        let (on, off) = (run(0.6), run(0.0));
        assert!((on - off).abs() < 0.01, "settling {on}, without {off}");
    }

    #[test]
    fn config_rejects_unknown_keys_and_fills_defaults() {
        let c: PipelineConfig =
            toml::from_str("startup_s = 5.0\n[hde]\nenabled = false\n").unwrap();
        assert_eq!(c.startup_s, 5.0);
        assert!(!c.hde.enabled);
        assert_eq!(c.kalman, KalmanConfig::default());
        assert!(toml::from_str::<PipelineConfig>("[hde]\nenabeld = false\n").is_err());
    }
}
