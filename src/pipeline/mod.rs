//! The correction pipeline (docs/architecture.md section 3): pure, deterministic, no I/O
//! and no clock of its own. One [`HeadingOutput`] per input [`Sample`]; the
//! same recording gives bit-identical output in replay, in the daemon and in
//! tests.
//!
//! Stages, each its own type with its own tests, in the order
//! [`Pipeline::push`] runs them:
//! 1. [`decode`]: counts to deg/s, temperature;
//! 2. [`timebase`]: dt from the timestamps, gaps;
//! 3. [`fault`]: a stuck sensor;
//! 4. [`startup`]: the zero-rate offset, until it is measured;
//! 5. [`temperature`]: the bias change with temperature (and, when a still
//!    period ends, its point in the bias table);
//! 6. [`bias`]: the offset removed (x and y tracked while still) and the scale;
//! 7. [`inclination`]: the projection onto the vertical;
//! 8. [`vibration`]: the silent axes' variance;
//! 9. [`stillness`]: still or moving; while still the heading is frozen,
//!    the samples measure the bias once confirmed ([`delay`]) and a
//!    [`still_period`] is summed;
//! 10. [`motion_bias`]: in motion, the offset of the bias from the still one;
//! 11. [`kalman`]: heading and bias;
//! 12. [`settling`]: after a turn, yaw-quiet samples measure the bias;
//! 13. [`zero_rate`]: yaw-quiet periods with the motors running (a pause
//!     with the fan on, an idle stop, a straight run) measure the motion
//!     bias;
//! 14. [`hde`]: heading drift elimination on straight runs, whose
//!     corrections refine the motion bias ([`pulled_runs`]); it pulls only
//!     when the heading's std leaves the nearest direction unambiguous;
//! 15. [`uncertainty`]: the heading's std, the filter's random part and the
//!     systematic ones (the bias in motion, the scale, gaps); above its
//!     bound the output is DEGRADED;
//!
//! then the [`degraded`] latch and the output, which passes the [`guard`]
//! (no non-finite or absurd value leaves the pipeline). Every stage has an `enabled`
//! switch in its `[pipeline.<stage>]` table, so an ablation is one flag away.

// Per-axis loops index several arrays at once; indices read clearer there.
#![allow(clippy::needless_range_loop)]

pub mod bias;
pub mod calibration;
pub mod decode;
pub mod degraded;
pub mod delay;
pub mod fault;
pub mod guard;
pub mod hde;
pub mod inclination;
pub mod kalman;
pub mod learnt_reference;
pub mod motion_bias;
pub mod motion_noise;
pub mod paper;
pub mod pulled_runs;
mod running;
pub mod settling;
pub mod startup;
pub mod still_period;
pub mod stillness;
pub mod temperature;
#[cfg(test)]
mod testing;
pub mod timebase;
pub mod uncertainty;
pub mod vibration;
pub mod window;
pub mod zero_rate;

pub use calibration::{Calibration, MotionBiasPoint};
pub use degraded::DEGRADING_GAP_PERIODS;
pub use startup::BiasSource;
pub use temperature::{BiasBin, BiasTable};

use serde::{Deserialize, Serialize};

use crate::sample::{DegradedReasons, Flags, HeadingOutput, MotionState, Sample};
use decode::Decoder;
use degraded::is_long_gap;
use fault::{FaultConfig, StuckSensor};
use hde::HdeConfig;
use inclination::InclinationConfig;
use kalman::KalmanConfig;
use motion_bias::{MotionBias, MotionBiasConfig};
use running::Running;
pub use startup::MotionBiasPrior;
use startup::{Carry, Startup, StartupConfig, StartupResult, StartupStep, TableBias};
use stillness::StillnessConfig;
use temperature::{Temperature, TemperatureConfig};
use timebase::{Timebase, TimebaseConfig};
use uncertainty::UncertaintyConfig;
use vibration::VibrationConfig;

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
    pub uncertainty: UncertaintyConfig,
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
            uncertainty: UncertaintyConfig::default(),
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

/// Where the pipeline is, for the daemon's status; [`PipelineStatus::degraded`]
/// gives why the output is DEGRADED in either phase.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PipelineStatus {
    /// Start-up calibration running: seconds of still data so far, restarts;
    /// `degraded` is [`DegradedReasons::PROVISIONAL_START`] while the robot
    /// moves and the heading is provisional (empty while it stands still).
    Calibrating {
        still_s: f64,
        restarts: u32,
        degraded: DegradedReasons,
    },
    /// Calibrated; `degraded` holds why the output is degraded (empty when
    /// it is not): a fallback start-up bias not yet confirmed by enough
    /// stillness, a long gap, ...
    Running {
        source: BiasSource,
        restarts: u32,
        degraded: DegradedReasons,
    },
}

impl PipelineStatus {
    /// Why the output is DEGRADED now (empty when it is not), in either phase.
    pub fn degraded(&self) -> DegradedReasons {
        match *self {
            PipelineStatus::Calibrating { degraded, .. }
            | PipelineStatus::Running { degraded, .. } => degraded,
        }
    }
}

impl std::fmt::Display for PipelineStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            PipelineStatus::Calibrating {
                still_s,
                restarts,
                degraded,
            } => write!(
                f,
                "calibrating{}: {still_s:.1} s still, window restarted {restarts} times",
                if degraded.is_empty() {
                    String::new()
                } else {
                    format!(" (degraded: {})", degraded.describe())
                },
            ),
            PipelineStatus::Running {
                source,
                restarts,
                degraded,
            } => write!(
                f,
                "running{}: bias from {}, start-up window restarted {restarts} times",
                if degraded.is_empty() {
                    String::new()
                } else {
                    format!(" (degraded: {})", degraded.describe())
                },
                source.as_str()
            ),
        }
    }
}

/// What a pipeline starts from besides its settings: the unit's
/// calibration and the bias table persisted from earlier runs. Both only
/// make sense before the first sample, so they are given at construction.
#[derive(Clone, Debug, Default)]
pub struct PipelineInit {
    pub calibration: Calibration,
    /// The start-up fallback, and the temperature slope in motion.
    pub bias_table: BiasTable,
    /// The bias in motion (less the still bias) an earlier run learnt
    /// online ([`Pipeline::motion_bias_estimate`], persisted in the state
    /// file with the bias table): the provisional heading of a moving start
    /// removes it and counts its std (widened by
    /// [`motion_bias::CALIBRATION_WANDER_DPS`]) instead of the motion-bias
    /// stage's prior. It must have been learnt with a calibration's
    /// motion-bias table in force: with one it is ignored (the online part
    /// is only what that table missed).
    pub motion_bias: Option<MotionBiasPrior>,
}

/// What outlives a re-calibration: the settings, the unit's calibration and
/// what the pipeline has learned about the unit.
#[derive(Clone, Debug)]
struct Unit {
    config: PipelineConfig,
    calibration: Calibration,
    temperature: Temperature,
    motion_bias: MotionBias,
}

/// Start-up calibration until it has a bias, then the running stages.
#[derive(Clone, Debug)]
enum Phase {
    Starting(Box<Startup>),
    Running(Box<Running>),
}

impl Phase {
    /// `calibrated`: the unit's calibration has a motion-bias table;
    /// `persisted`: an earlier run's bias in motion (see
    /// [`PipelineInit::motion_bias`]).
    fn starting(
        config: &PipelineConfig,
        device: &DeviceInfo,
        calibrated: bool,
        persisted: Option<MotionBiasPrior>,
    ) -> Self {
        Phase::Starting(Box::new(
            Startup::new(
                config.startup.clone(),
                config.startup_s,
                config.startup_timeout_s,
            )
            .with_zero_rate_level(startup::datasheet_zero_rate_level_dps(
                device.sensitivity_dps,
            ))
            .with_motion_bias(startup_motion_bias(config, calibrated, persisted))
            .with_saturation_share(config.uncertainty.saturation_excess_share),
        ))
    }
}

/// The motion-bias stage's prior: how far the bias in motion may be from
/// the still one (the offset and its vibration slope at the nominal
/// vibration), deg/s.
fn motion_bias_prior_std(config: &PipelineConfig, calibrated: bool) -> f64 {
    let mb = &config.motion_bias;
    if calibrated {
        mb.refine_prior_dps.hypot(0.5 * mb.refine_prior_dps)
    } else {
        mb.uncalibrated_prior_dps
            .hypot(mb.uncalibrated_vibration_prior_dps)
    }
}

/// The bias in motion start-up removes while the robot moves: an earlier
/// run's estimate when it is more certain than the stage's prior (its std
/// widened by how far a unit's bias in motion moves between runs), else 0
/// with the prior. Only the prior when the motion-bias stage is off (the
/// running phase removes none either) or a calibration's table is in force
/// (the persisted estimate is learnt without one).
fn startup_motion_bias(
    config: &PipelineConfig,
    calibrated: bool,
    persisted: Option<MotionBiasPrior>,
) -> MotionBiasPrior {
    persisted_motion_bias(config, calibrated, persisted).unwrap_or(MotionBiasPrior {
        offset_dps: 0.0,
        std_dps: motion_bias_prior_std(config, calibrated),
    })
}

/// What an earlier run's bias in motion (the state file's) is worth at this
/// start, for the start-up and the motion-bias stage alike: its std widened
/// by [`motion_bias::CALIBRATION_WANDER_DPS`] (it may have moved since), its
/// offset within `refine_max_dps`; kept only with the stage on, without a
/// calibration's table, finite, and more certain than the stage's prior.
fn persisted_motion_bias(
    config: &PipelineConfig,
    calibrated: bool,
    persisted: Option<MotionBiasPrior>,
) -> Option<MotionBiasPrior> {
    if !config.motion_bias.enabled || calibrated {
        return None;
    }
    let p = persisted.filter(|p| p.offset_dps.is_finite() && p.std_dps.is_finite())?;
    let std_dps = p.std_dps.abs().hypot(motion_bias::CALIBRATION_WANDER_DPS);
    let max = config.motion_bias.refine_max_dps.max(0.0);
    (std_dps < motion_bias_prior_std(config, calibrated)).then_some(MotionBiasPrior {
        offset_dps: p.offset_dps.clamp(-max, max),
        std_dps,
    })
}

/// Largest zero-rate change with temperature the datasheet gives, deg/s per
/// degC: the table's uncertainty grows by it outside its bins.
const TABLE_EXTRAPOLATION_DPS_PER_C: f64 = 0.03;

/// The persisted table's bias at `temp_c` with its standard deviation.
fn table_bias(temperature: &Temperature, cfg: &StartupConfig, temp_c: f64) -> Option<TableBias> {
    let bias = temperature.lookup(temp_c)?;
    let bins = &temperature.table().bins;
    let outside = match (bins.first(), bins.last()) {
        (Some(lo), Some(hi)) => (lo.temp_c - temp_c).max(temp_c - hi.temp_c).max(0.0),
        _ => 0.0,
    };
    Some(TableBias {
        bias,
        std_dps: cfg.table_bias_std_dps + TABLE_EXTRAPOLATION_DPS_PER_C * outside,
    })
}

/// The correction pipeline.
#[derive(Clone, Debug)]
pub struct Pipeline {
    unit: Unit,
    decoder: Decoder,
    timebase: Timebase,
    stuck: StuckSensor,
    phase: Phase,
    /// What a moving start hands on to the running phase (the correction
    /// still being spread, the start-up rotation's std); `None` after a
    /// still start.
    carry: Option<Carry>,
    /// The bias in motion this run started from ([`PipelineInit::motion_bias`]),
    /// carried forward by [`Pipeline::motion_bias_estimate`] when this run
    /// learns none.
    persisted_motion_bias: Option<MotionBiasPrior>,
    heading_offset: f64,
    device: DeviceInfo,
    guard: guard::OutputGuard,
}

impl Pipeline {
    pub fn new(config: PipelineConfig, device: DeviceInfo, init: PipelineInit) -> Self {
        let PipelineInit {
            calibration,
            bias_table,
            motion_bias,
        } = init;
        let calibrated = !calibration.motion_bias.is_empty();
        Pipeline {
            decoder: Decoder::new(device.sensitivity_dps),
            timebase: Timebase::new(config.timebase.clone(), device.odr_hz),
            stuck: StuckSensor::new(config.fault.clone()),
            phase: Phase::starting(&config, &device, calibrated, motion_bias),
            carry: None,
            persisted_motion_bias: motion_bias,
            unit: Unit {
                motion_bias: MotionBias::new(config.motion_bias.clone(), &calibration.motion_bias)
                    .with_calibrated_std(calibration.motion_bias_std_dps)
                    .with_persisted(persisted_motion_bias(&config, calibrated, motion_bias)),
                temperature: Temperature::new(
                    config.temperature.clone(),
                    bias_table,
                    calibration.bias_tempco_dps_per_c,
                ),
                calibration,
                config,
            },
            heading_offset: 0.0,
            device,
            guard: guard::OutputGuard::default(),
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
        self.phase = Phase::starting(
            &self.unit.config,
            &self.device,
            !self.unit.calibration.motion_bias.is_empty(),
            self.motion_bias_estimate(),
        );
        self.carry = None;
        self.heading_offset = 0.0;
        self.set_heading_deg(heading);
    }

    /// The bias table as grown so far (for the daemon to persist).
    pub fn bias_table(&self) -> &BiasTable {
        self.unit.temperature.table()
    }

    /// The bias in motion less the still bias, for the daemon to persist
    /// with the bias table (the next run's [`PipelineInit::motion_bias`]):
    /// the motion-bias stage's online estimate (offset and its std, at the
    /// vibration it learnt it at) once it has learnt one (its std under
    /// half the stage's prior), else what this run started from. `None`
    /// with a calibration's motion-bias table in force (the online part is
    /// only what the table missed; start-up uses the prior then) or with
    /// the online refinement off.
    pub fn motion_bias_estimate(&self) -> Option<MotionBiasPrior> {
        let cfg = &self.unit.config.motion_bias;
        let uncalibrated = self.unit.calibration.motion_bias.is_empty();
        if !(cfg.enabled && cfg.refine_online && uncalibrated) {
            return None;
        }
        let (offset_dps, std_dps) = self.unit.motion_bias.persistable();
        if offset_dps.is_finite()
            && std_dps.is_finite()
            && std_dps < 0.5 * cfg.uncalibrated_prior_dps
        {
            Some(MotionBiasPrior {
                offset_dps,
                std_dps,
            })
        } else {
            self.persisted_motion_bias
        }
    }

    pub fn status(&self) -> PipelineStatus {
        match &self.phase {
            Phase::Starting(startup) => PipelineStatus::Calibrating {
                still_s: startup.still_s(),
                restarts: startup.restarts(),
                degraded: if startup.provisional().is_some() {
                    DegradedReasons::PROVISIONAL_START
                } else {
                    DegradedReasons::empty()
                },
            },
            Phase::Running(r) => PipelineStatus::Running {
                source: r.startup_result().source,
                restarts: r.startup_result().restarts,
                degraded: r.degraded_reasons() | self.carry_reasons(),
            },
        }
    }

    /// The start-up calibration's outcome, once done.
    pub fn startup_result(&self) -> Option<StartupResult> {
        match &self.phase {
            Phase::Starting(_) => None,
            Phase::Running(r) => Some(r.startup_result()),
        }
    }

    /// The current inclination coefficients (a_xz, a_yz), once running.
    pub fn tilt(&self) -> Option<[f64; 2]> {
        match &self.phase {
            Phase::Starting(_) => None,
            Phase::Running(r) => Some(r.tilt()),
        }
    }

    /// Sets the current heading (control request "set heading"). A heading
    /// that is not finite or beyond [`guard::MAX_HEADING_DEG`] changes
    /// nothing and returns false; a non-finite current heading (it cannot
    /// be, the output guard aside) is replaced, not offset.
    pub fn set_heading_deg(&mut self, deg: f64) -> bool {
        if !(deg.is_finite() && deg.abs() <= guard::MAX_HEADING_DEG) {
            return false;
        }
        let current = self.current_heading();
        if current.is_finite() && self.heading_offset.is_finite() {
            self.heading_offset += deg - current;
        } else {
            self.heading_offset = deg;
        }
        true
    }

    /// Outputs the [`guard`] replaced (non-finite or absurd) since the start.
    pub fn rejected_outputs(&self) -> u64 {
        self.guard.rejected()
    }

    /// PROVISIONAL_START while a moving start's correction is still being spread.
    fn carry_reasons(&self) -> DegradedReasons {
        if self.carry.is_some_and(|c| c.is_provisional()) {
            DegradedReasons::PROVISIONAL_START
        } else {
            DegradedReasons::empty()
        }
    }

    fn current_heading(&self) -> f64 {
        let h = match &self.phase {
            Phase::Starting(s) => s.provisional().map_or(0.0, |p| p.heading_deg),
            Phase::Running(r) => r.heading() + self.carry.map_or(0.0, |c| c.blend.offset()),
        };
        h + self.heading_offset
    }

    /// Processes one sample: the stages in the order they run.
    pub fn push(&mut self, s: &Sample) -> HeadingOutput {
        // 1. decode, 2. timebase, 3. fault.
        let d = self.decoder.step(s);
        let step = self.timebase.step(s.t_s);
        let long_gap = is_long_gap(step.gap, step.dt, self.timebase.period());
        let stuck = self.stuck.step(s.raw, step.dt);
        let out = HeadingOutput {
            t_s: s.t_s,
            temperature_c: d.temp_rel_c,
            flags: input_flags(s.flags, d.saturated, step.gap, stuck),
            ..HeadingOutput::default()
        };
        let mut out = match &mut self.phase {
            // 4. start-up calibration (this sample is in its sums).
            Phase::Starting(startup) => {
                let table = table_bias(
                    &self.unit.temperature,
                    &self.unit.config.startup,
                    d.temp_abs_c,
                );
                if d.saturated_z {
                    startup.clipped(d.w[2], step.dt);
                }
                match startup.step(&d.w, step.dt, d.temp_abs_c, table) {
                    StartupStep::Collecting { provisional, .. } => {
                        let out = HeadingOutput {
                            motion_state: MotionState::Calibrating,
                            flags: out.flags | Flags::CALIBRATING,
                            ..out
                        };
                        match provisional {
                            // Moving during start-up: a provisional heading.
                            Some(p) => HeadingOutput {
                                heading_deg: p.heading_deg,
                                heading_std_deg: p.std_deg,
                                yaw_rate_dps: p.rate_dps,
                                bias_dps: p.bias_z_dps,
                                flags: out.flags | Flags::DEGRADED,
                                ..out
                            },
                            // Still since the start: held at 0, with the
                            // rotation the noise could hide as its std.
                            None => HeadingOutput {
                                heading_std_deg: startup.still_std_deg(),
                                ..out
                            },
                        }
                    }
                    StartupStep::Done(res) => {
                        let carry = startup.carry();
                        self.carry = (!carry.is_empty()).then_some(carry);
                        let running = Running::start(res, &mut self.unit, self.timebase.period());
                        let out = running.first_output(out);
                        self.phase = Phase::Running(Box::new(running));
                        apply_carry(self.carry.as_mut(), 0.0, out)
                    }
                }
            }
            // 5. to 13.
            Phase::Running(r) => {
                let out = r.step(&mut self.unit, &d, step.dt, long_gap, out);
                apply_carry(self.carry.as_mut(), step.dt, out)
            }
        };
        out.heading_deg += self.heading_offset;
        self.guard.check(out)
    }
}

/// A moving start's carry on a running output: the correction still being
/// spread (advanced by `dt`) is added to the heading and counted in its std
/// with the start-up rotation's own; DEGRADED while what is left of the
/// correction exceeds the std without it.
fn apply_carry(carry: Option<&mut Carry>, dt: f64, mut out: HeadingOutput) -> HeadingOutput {
    let Some(c) = carry else {
        return out;
    };
    let offset = c.blend.step(dt);
    out.heading_deg += offset;
    out.heading_std_deg = c.combine_std(out.heading_std_deg);
    if c.is_provisional() {
        out.flags |= Flags::DEGRADED;
    }
    out
}

/// The sample's own flags, and what decoding, the timebase and the stuck
/// sensor test found.
fn input_flags(input: Flags, saturated: bool, gap: bool, stuck: bool) -> Flags {
    let mut f = input;
    if saturated {
        f |= Flags::SATURATED;
    }
    if gap {
        f |= Flags::GAP;
    }
    if stuck {
        f |= Flags::SENSOR_FAULT;
    }
    f
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipeline::hde::HdeConfig;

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
            flags: Flags::empty(),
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
        let mut p = Pipeline::new(config(1.0), dev(), PipelineInit::default());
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
        assert_eq!(last.flags, Flags::empty());
    }

    #[test]
    fn the_calibration_given_at_construction_scales_the_rate() {
        let init = PipelineInit {
            calibration: Calibration {
                scale: [1.0, 1.0, 2.0],
                ..Calibration::default()
            },
            ..PipelineInit::default()
        };
        let mut p = Pipeline::new(config(1.0), dev(), init);
        let mut last = HeadingOutput::default();
        for i in 0..300 {
            let z = if i < 200 { 100 } else { 1100 };
            last = p.push(&sample(i as f64 * 0.01, [0, 0, z]));
        }
        let expected = 2.0 * 1000.0 * 8.75e-3 * 0.01 * 100.0;
        assert!(
            (last.heading_deg - expected).abs() < 1e-6,
            "{}",
            last.heading_deg
        );
    }

    #[test]
    fn the_bias_table_given_at_construction_is_the_start_up_fallback() {
        let mut bias_table = BiasTable::default();
        bias_table.add(0.0, [0.0, 0.0, 0.5], 60.0, 600.0);
        let init = PipelineInit {
            bias_table,
            ..PipelineInit::default()
        };
        let cfg = PipelineConfig {
            startup_timeout_s: 2.0,
            ..config(1.0)
        };
        let mut p = Pipeline::new(cfg, dev(), init);
        for i in 0..300 {
            let t = i as f64 * 0.01;
            let z = (1500.0 + 1000.0 * (t * 5.0).sin()).round() as i16;
            p.push(&sample(t, [0, 0, z]));
        }
        assert!(matches!(
            p.status(),
            PipelineStatus::Running {
                source: BiasSource::Table,
                degraded,
                ..
            } if degraded == DegradedReasons::FALLBACK_START
        ));
        assert_eq!(p.startup_result().map(|r| r.bias[2]), Some(0.5));
    }

    #[test]
    fn the_persisted_bias_in_motion_is_used_at_start_and_carried_forward() {
        let persisted = MotionBiasPrior {
            offset_dps: 0.6,
            std_dps: 0.04,
        };
        let cfg = config(2.0);
        let used = startup_motion_bias(&cfg, false, Some(persisted));
        assert_eq!(used.offset_dps, 0.6);
        assert!((used.std_dps - 0.04f64.hypot(motion_bias::CALIBRATION_WANDER_DPS)).abs() < 1e-12);
        // Less certain than the stage's prior: the prior.
        let vague = MotionBiasPrior {
            offset_dps: 0.6,
            std_dps: 5.0,
        };
        let prior = startup_motion_bias(&cfg, false, Some(vague));
        assert_eq!(prior.offset_dps, 0.0);
        assert_eq!(prior.std_dps, motion_bias_prior_std(&cfg, false));
        // Not finite: the prior; beyond the stage's limit: at the limit.
        let nan = MotionBiasPrior {
            offset_dps: f64::NAN,
            std_dps: 0.04,
        };
        assert_eq!(startup_motion_bias(&cfg, false, Some(nan)), prior);
        let far = MotionBiasPrior {
            offset_dps: 9.0,
            std_dps: 0.04,
        };
        let limit = cfg.motion_bias.refine_max_dps;
        assert_eq!(
            startup_motion_bias(&cfg, false, Some(far)).offset_dps,
            limit
        );
        // The stage starts from the same.
        assert_eq!(
            persisted_motion_bias(&cfg, false, Some(far))
                .unwrap()
                .offset_dps,
            limit
        );
        // With a calibration's motion-bias table: not used, not persisted.
        assert_eq!(
            startup_motion_bias(&cfg, true, Some(persisted)).offset_dps,
            0.0
        );
        let cal = Calibration {
            motion_bias: vec![MotionBiasPoint {
                vibration: 1.0,
                temperature_c: 0.0,
                offset_dps: -0.5,
            }],
            ..Calibration::default()
        };
        let init = |calibration, motion_bias| PipelineInit {
            calibration,
            motion_bias,
            ..PipelineInit::default()
        };
        let p = Pipeline::new(cfg.clone(), dev(), init(cal, Some(persisted)));
        assert_eq!(p.motion_bias_estimate(), None);
        // Nothing learnt in this run: what it started from goes on (the
        // running phase starts from it too), a little wider for the time
        // between the runs.
        let mut p = Pipeline::new(
            cfg.clone(),
            dev(),
            init(Calibration::default(), Some(persisted)),
        );
        for i in 0..300 {
            p.push(&sample(i as f64 * 0.01, [0, 0, 50]));
        }
        let est = p.motion_bias_estimate().expect("carried forward");
        assert_eq!(est.offset_dps, persisted.offset_dps);
        let wider = persisted.std_dps.hypot(motion_bias::CALIBRATION_WANDER_DPS);
        assert!(
            est.std_dps >= persisted.std_dps && est.std_dps <= wider + 1e-3,
            "{est:?}"
        );
        let p = Pipeline::new(cfg, dev(), PipelineInit::default());
        assert_eq!(p.motion_bias_estimate(), None);
    }

    #[test]
    fn recalibrating_restarts_start_up_and_keeps_the_heading() {
        let mut p = Pipeline::new(config(0.5), dev(), PipelineInit::default());
        let mut t = 0.0;
        for i in 0..200 {
            let z = if i < 100 { 0 } else { 1000 };
            p.push(&sample(t, [0, 0, z]));
            t += 0.01;
        }
        let before = p.push(&sample(t, [0, 0, 0])).heading_deg;
        p.recalibrate();
        assert!(matches!(p.status(), PipelineStatus::Calibrating { .. }));
        assert_eq!(p.startup_result(), None);
        t += 0.01;
        let o = p.push(&sample(t, [0, 0, 0]));
        assert_eq!(o.motion_state, MotionState::Calibrating);
        assert!(
            (o.heading_deg - before).abs() < 1e-9,
            "{} vs {before}",
            o.heading_deg
        );
    }

    #[test]
    fn output_is_calibrating_with_zero_heading_until_the_window_is_done() {
        let mut p = Pipeline::new(config(2.0), dev(), PipelineInit::default());
        let o = p.push(&sample(0.0, [10, 10, 10]));
        assert_eq!(o.flags & Flags::CALIBRATING, Flags::CALIBRATING);
        assert_eq!(o.motion_state, MotionState::Calibrating);
        assert!(matches!(p.status(), PipelineStatus::Calibrating { .. }));
        // Held at 0 with an honest std: never 0; the noise integrated over
        // the still samples (0.175 deg/s over 200 x 0.01 s: 0.025 deg).
        assert_eq!(o.heading_std_deg, uncertainty::MIN_STD_DEG);
        let mut n = Noise(1);
        let mut last = o;
        let mut std = o.heading_std_deg;
        for i in 1..400 {
            let z = 100.0 + n.counts(20.0);
            last = p.push(&sample(i as f64 * 0.01, [0, 0, z.round() as i16]));
            if last.flags.contains(Flags::CALIBRATING) {
                assert_eq!(last.heading_deg, 0.0);
                assert!(
                    last.heading_std_deg >= uncertainty::MIN_STD_DEG,
                    "sample {i}"
                );
                std = last.heading_std_deg;
            }
        }
        assert!(std > 0.02 && std < 0.03, "{std}");
        assert!(!last.flags.contains(Flags::CALIBRATING));
        assert_eq!(last.motion_state, MotionState::Still);
        assert!(matches!(
            p.status(),
            PipelineStatus::Running {
                source: BiasSource::StillWindow,
                degraded,
                ..
            } if degraded.is_empty()
        ));
        assert!(!p.bias_table().bins.is_empty());
    }

    #[test]
    fn while_still_the_heading_does_not_move_at_all() {
        let mut p = Pipeline::new(config(2.0), dev(), PipelineInit::default());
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
        let mut p = Pipeline::new(cfg, dev(), PipelineInit::default());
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
        assert_eq!(last.flags & Flags::DEGRADED, Flags::DEGRADED);
        assert!(matches!(
            p.status(),
            PipelineStatus::Running {
                degraded: DegradedReasons::FALLBACK_START,
                ..
            }
        ));
        // Zero bias (nothing still): the whole rotation is kept.
        assert!(
            (last.heading_deg - expected).abs() < 0.1,
            "{} vs {expected}",
            last.heading_deg
        );
    }

    #[test]
    fn a_moving_start_is_provisional_from_the_first_sample_and_refined_without_a_jump() {
        let mut p = Pipeline::new(config(2.0), dev(), PipelineInit::default());
        let mut n = Noise(7);
        // Turning at 35 deg/s (4000 counts) for 4 s with a bias of 100
        // counts (0.875 deg/s), then still.
        let mut prev: Option<HeadingOutput> = None;
        let mut handed_over = false;
        for i in 0..1500 {
            let t = i as f64 * 0.01;
            let z = 100.0 + if i < 400 { 4000.0 } else { 0.0 } + n.counts(20.0);
            let o = p.push(&sample(t, [0, 0, z.round() as i16]));
            let calibrating = o.flags.contains(Flags::CALIBRATING);
            if i < 400 {
                assert_eq!(
                    o.flags & (Flags::CALIBRATING | Flags::DEGRADED),
                    Flags::CALIBRATING | Flags::DEGRADED,
                    "sample {i}"
                );
                assert_eq!(p.status().degraded(), DegradedReasons::PROVISIONAL_START);
            }
            if !calibrating {
                handed_over = true;
                // Provisional in running only while the correction left
                // exceeds the std (here the 3.5 deg correction is within it
                // by the hand-over: the std counts the motion-bias prior).
                if p.status()
                    .degraded()
                    .contains(DegradedReasons::PROVISIONAL_START)
                {
                    assert!(o.flags.contains(Flags::DEGRADED));
                }
            }
            assert!(o.heading_std_deg.is_finite());
            if let Some(q) = prev
                && i > 400
            {
                // Still: the heading moves only by the spread correction.
                assert!((o.heading_deg - q.heading_deg).abs() < 0.03, "sample {i}");
            }
            prev = Some(o);
        }
        assert!(handed_over);
        let last = prev.unwrap();
        // The blend has ended: the final estimate, not degraded.
        assert!(p.status().degraded().is_empty(), "{}", p.status());
        assert!(!last.flags.contains(Flags::DEGRADED));
        let truth = 4000.0 * 8.75e-3 * 4.0;
        assert!(
            (last.heading_deg - truth).abs() < 0.5,
            "{} vs {truth}",
            last.heading_deg
        );
    }

    #[test]
    fn saturation_gap_and_input_flags_reach_the_output() {
        let mut p = Pipeline::new(config(0.5), dev(), PipelineInit::default());
        for i in 0..100 {
            p.push(&sample(i as f64 * 0.01, [0, 0, 0]));
        }
        let o = p.push(&Sample {
            t_s: 1.5,
            raw: [0, i16::MAX, 0],
            temp_raw: 0,
            flags: Flags::SENSOR_FAULT,
        });
        assert_eq!(
            o.flags & (Flags::SATURATED | Flags::GAP | Flags::SENSOR_FAULT),
            Flags::SATURATED | Flags::GAP | Flags::SENSOR_FAULT
        );
    }

    #[test]
    fn a_long_gap_degrades_the_output_until_a_still_period_clears_it() {
        let cfg = PipelineConfig {
            degraded_clear_still_s: 2.0,
            ..config(1.0)
        };
        let mut p = Pipeline::new(cfg, dev(), PipelineInit::default());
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
            assert!(!o.flags.contains(Flags::DEGRADED), "t {t}");
        }
        // A short gap (a few lost samples) is flagged but does not degrade.
        t += 0.05;
        let o = push(&mut p, t);
        assert_eq!(o.flags & (Flags::GAP | Flags::DEGRADED), Flags::GAP);
        // Two seconds lost.
        t += 2.0;
        let o = push(&mut p, t);
        assert_eq!(
            o.flags & (Flags::GAP | Flags::DEGRADED),
            Flags::GAP | Flags::DEGRADED
        );
        let mut cleared_at = None;
        for i in 0..600 {
            t += 0.01;
            let o = push(&mut p, t);
            if !o.flags.contains(Flags::DEGRADED) {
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
        let mut p = Pipeline::new(config(0.5), dev(), PipelineInit::default());
        let mut last = HeadingOutput::default();
        for i in 0..500 {
            last = p.push(&sample(i as f64 * 0.01, [3, 4, 5]));
        }
        assert_eq!(last.flags & Flags::SENSOR_FAULT, Flags::SENSOR_FAULT);
    }

    #[test]
    fn set_heading_moves_the_output_heading() {
        let mut p = Pipeline::new(config(0.5), dev(), PipelineInit::default());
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
            let mut p = Pipeline::new(config(1.0), dev(), PipelineInit::default());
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
        let mut p = Pipeline::new(cfg, dev(), PipelineInit::default());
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
            let mut p = Pipeline::new(cfg, dev(), PipelineInit::default());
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

    /// 2 s still, then 60 s of turns at +-90 deg/s (2 s each way) with the
    /// silent axes rocking at `rocking_dps` rms (13 Hz) over 0.175 deg/s of
    /// still noise: the heading's std at the end, degrees.
    fn std_after_turns_rocking(rocking_dps: f64, min_rocking_dps: f64) -> f64 {
        let mut cfg = config(2.0);
        cfg.hde.min_rocking_dps = min_rocking_dps;
        let mut p = Pipeline::new(cfg, dev(), PipelineInit::default());
        let mut n = Noise(31);
        let amp = rocking_dps * std::f64::consts::SQRT_2 / 8.75e-3;
        let mut last = HeadingOutput::default();
        for i in 0..6200 {
            let t = i as f64 * 0.01;
            let (v, z) = if i < 200 {
                (0.0, 100.0)
            } else {
                let turn = if (i - 200) / 200 % 2 == 0 { 1.0 } else { -1.0 };
                let v = amp * (2.0 * std::f64::consts::PI * 13.0 * t).sin();
                (v, 100.0 + turn * 90.0 / 8.75e-3)
            };
            let raw = [v, -v, z].map(|c| (c + n.counts(20.0)).round() as i16);
            last = p.push(&sample(t, raw));
        }
        last.heading_std_deg
    }

    #[test]
    fn a_turntables_rocking_is_the_motors_running_unless_configured() {
        // 0.25 deg/s of rocking (the simulator's turntable) is twice the
        // still noise's variance: by default the motors run, and the
        // heading's std takes the uncalibrated robot's prior for the bias
        // in motion (0.8 deg/s) over the whole minute; a robot's motors may
        // rock the sensor as little. `min_rocking_dps` 0.5 says it is a
        // turntable.
        let turntable = std_after_turns_rocking(0.25, 0.5);
        let default = std_after_turns_rocking(0.25, HdeConfig::default().min_rocking_dps);
        let robot = std_after_turns_rocking(1.0, 0.5);
        assert!(turntable < 6.0, "turntable {turntable}");
        assert!(default > 20.0, "by default {default}");
        assert!(robot > 20.0, "robot {robot}");
    }

    #[test]
    fn the_motors_threshold_is_the_larger_of_the_two_tests() {
        let noise = [0.2, 0.2, 0.2];
        let turntable = HdeConfig {
            min_rocking_dps: 0.5,
            ..HdeConfig::default()
        };
        // 0.04 (deg/s)^2 of still noise: 0.04 + 0.25 of rocking.
        assert!((running::motors_vibration(&turntable, noise) - 0.29).abs() < 1e-12);
        let loud = [2.0, 2.0, 2.0];
        assert!((running::motors_vibration(&turntable, loud) - 8.0).abs() < 1e-12);
        // By default twice the still noise variance.
        let hde = HdeConfig::default();
        assert!((running::motors_vibration(&hde, noise) - 0.08).abs() < 1e-12);
    }

    /// 2 s still (bias 100 counts), then `cycles` of a 1 s turn at +-90
    /// deg/s and a 0.5 s pause, the motors rocking the silent axes (2.5
    /// deg/s rms) throughout and adding `motion_bias_dps` to z: the final
    /// heading error, degrees (the truth ends where it began).
    fn pauses_with_a_bias_in_motion(motion_bias_dps: f64, slow_dps: f64, cycles: usize) -> f64 {
        pauses_with_a_bias_in_motion_run(motion_bias_dps, slow_dps, cycles).0
    }

    /// [`pauses_with_a_bias_in_motion`]: the final heading error and the
    /// largest |error| / std after the first cycle.
    fn pauses_with_a_bias_in_motion_run(
        motion_bias_dps: f64,
        slow_dps: f64,
        cycles: usize,
    ) -> (f64, f64) {
        let mut cfg = config(2.0);
        cfg.motion_bias.zero_rate_slow_dps = slow_dps;
        let mut p = Pipeline::new(cfg, dev(), PipelineInit::default());
        let mut n = Noise(41);
        let mb = motion_bias_dps / 8.75e-3;
        let mut t = 0.0;
        let mut last = HeadingOutput::default();
        let (mut truth, mut worst) = (0.0, 0.0f64);
        let mut push = |p: &mut Pipeline, t: f64, z: f64, moving: bool| {
            let v = if moving { rocking(t) } else { 0.0 };
            let z = 100.0 + z + if moving { mb } else { 0.0 };
            let raw = [v, -v, z].map(|c| (c + n.counts(20.0)).round() as i16);
            p.push(&sample(t, raw))
        };
        for _ in 0..200 {
            last = push(&mut p, t, 0.0, false);
            t += 0.01;
        }
        for c in 0..cycles {
            let rate = if c % 2 == 0 { 90.0 } else { -90.0 };
            for k in 0..150 {
                let z = if k < 100 { rate / 8.75e-3 } else { 0.0 };
                last = push(&mut p, t, z, true);
                // The heading integrates each rate over the period before
                // its sample.
                if k < 100 {
                    truth += rate * 0.01;
                }
                if c > 0 && !last.flags.contains(Flags::CALIBRATING) {
                    worst = worst.max((last.heading_deg - truth).abs() / last.heading_std_deg);
                }
                t += 0.01;
            }
        }
        (last.heading_deg - truth, worst)
    }

    #[test]
    fn a_bias_in_motion_beyond_the_turn_threshold_is_learnt_from_the_pauses() {
        // 4 deg/s: every pause reads as a slow turn (over 3 deg/s).
        let learnt = pauses_with_a_bias_in_motion(4.0, 6.0, 20);
        let off = pauses_with_a_bias_in_motion(4.0, 0.0, 20);
        // 30 s of motion at 4 deg/s: 120 deg unless the pauses teach it.
        assert!(off.abs() > 100.0, "without slow pauses {off}");
        assert!(learnt.abs() < 5.0, "with them {learnt}");
        // A unit within the threshold is learnt either way.
        let within = pauses_with_a_bias_in_motion(1.0, 6.0, 20);
        assert!(within.abs() < 5.0, "{within}");
    }

    #[test]
    fn a_pause_read_as_a_slow_turn_counts_in_the_std_until_the_bias_is_learnt() {
        // The first turn's 4 deg of bias in motion are in the heading before
        // any pause; the first two pauses cannot be used yet (they must
        // agree with two before them), and the heading carries 4 deg/s more
        // until the third is: the std says so from the first on (without
        // it the error reached 4.8 std). What is left uncovered is the first
        // turn itself (the prior's 0.8 deg/s).
        let (end, worst) = pauses_with_a_bias_in_motion_run(4.0, 6.0, 20);
        assert!(end.abs() < 5.0, "{end}");
        assert!(
            worst <= 3.0,
            "largest |error| / std after the first pause {worst}"
        );
    }

    /// 2 s still, then a 1 s turn at 90 deg/s, `straight_s` of straight
    /// driving and 30 s of a steady arc at 4 deg/s, the motors rocking the
    /// silent axes from the turn on: the final heading, degrees.
    fn arc_after(straight_s: f64) -> f64 {
        let mut p = Pipeline::new(config(2.0), dev(), PipelineInit::default());
        let mut n = Noise(43);
        let straight = (straight_s * 100.0) as usize;
        let mut last = HeadingOutput::default();
        for i in 0..(300 + straight + 3000) {
            let t = i as f64 * 0.01;
            let (v, z) = match i {
                0..200 => (0.0, 0.0),
                200..300 => (rocking(t), 90.0),
                _ if i < 300 + straight => (rocking(t), 0.0),
                _ => (rocking(t), 4.0),
            };
            let raw = [v, -v, 100.0 + z / 8.75e-3].map(|c| (c + n.counts(20.0)).round() as i16);
            last = p.push(&sample(t, raw));
        }
        last.heading_deg
    }

    #[test]
    fn a_steady_slow_arc_is_not_taken_for_a_pause() {
        // The truth: 90 deg of turn and 120 of arc. An arc that begins
        // half a second or more after the turn is not a slow-turn pause
        // (a spiral, a curved wall), even before any period was used.
        for straight_s in [1.0, 3.0] {
            let h = arc_after(straight_s);
            assert!(
                (h - 210.0).abs() < 5.0,
                "after {straight_s} s straight: {h}"
            );
        }
    }

    /// A calibration whose bias in motion is `offset_dps` (one table point).
    fn bias_in_motion(offset_dps: f64) -> Calibration {
        Calibration {
            motion_bias: vec![MotionBiasPoint {
                vibration: 10.0,
                temperature_c: 0.0,
                offset_dps,
            }],
            ..Calibration::default()
        }
    }

    /// The motors' rocking of a silent axis at time `t`, counts (13 Hz).
    fn rocking(t: f64) -> f64 {
        400.0 * (2.0 * std::f64::consts::PI * 13.0 * t).sin()
    }

    /// 2 s still (bias 100 counts), then per cycle a 1 s turn with the
    /// motors rocking the silent axes and a calibrated bias in motion of
    /// 1 deg/s (114 counts), and a 1 s pause in which the motors spin down
    /// (rocking and bias in motion decay with 0.1 s). Returns the pipeline's
    /// z bias at the end of the last pause.
    fn pauses_after_motors_stop(spin_down_s: f64, cycles: usize) -> f64 {
        let mut cfg = config(2.0);
        cfg.stillness.spin_down_s = spin_down_s;
        let init = PipelineInit {
            calibration: bias_in_motion(114.0 * 8.75e-3),
            ..PipelineInit::default()
        };
        let mut p = Pipeline::new(cfg, dev(), init);
        let mut n = Noise(23);
        let mut t = 0.0;
        let mut last = HeadingOutput::default();
        let mut push = |p: &mut Pipeline, t: f64, x: f64, y: f64, z: f64| {
            let raw = [x, y, z].map(|v| (v + n.counts(5.0)).round() as i16);
            p.push(&sample(t, raw))
        };
        for _ in 0..200 {
            last = push(&mut p, t, 0.0, 0.0, 100.0);
            t += 0.01;
        }
        for _ in 0..cycles {
            for _ in 0..100 {
                last = push(&mut p, t, rocking(t), -rocking(t), 100.0 + 5000.0 + 114.0);
                t += 0.01;
            }
            for k in 0..100 {
                let decay = (-(k as f64) * 0.01 / 0.1).exp();
                let v = rocking(t) * decay;
                last = push(&mut p, t, v, -v, 100.0 + 114.0 * decay);
                t += 0.01;
            }
        }
        last.bias_dps
    }

    #[test]
    fn the_motors_spin_down_does_not_go_into_the_still_bias() {
        let truth = 100.0 * 8.75e-3;
        let kept_out = pauses_after_motors_stop(0.25, 20);
        let taken = pauses_after_motors_stop(0.0, 20);
        // Without the guard, what is left of the bias in motion when the
        // pause turns still goes into the bias: 0.012 deg/s here, against
        // 0.004 with it.
        assert!(
            (kept_out - truth).abs() < 0.006,
            "with the guard {kept_out}, truth {truth}"
        );
        assert!(
            taken - truth > 2.0 * (kept_out - truth).abs(),
            "without the guard {taken}, with {kept_out}, truth {truth}"
        );
    }

    /// Turns with the motors' rocking, each followed by a pause, under a
    /// calibration with `stop_deg` and a bias in motion; the last output and
    /// how many times the pipeline entered still.
    fn turns_with_stops(stop_deg: Option<f64>, motion_bias: bool) -> (HeadingOutput, usize) {
        let mut cfg = config(2.0);
        cfg.hde.enabled = false;
        cfg.motion_bias.enabled = motion_bias;
        let init = PipelineInit {
            calibration: Calibration {
                motion_bias_stop_deg: stop_deg,
                motion_bias_stop_std_deg: stop_deg.map(|_| 0.02),
                ..bias_in_motion(0.5)
            },
            ..PipelineInit::default()
        };
        let mut p = Pipeline::new(cfg, dev(), init);
        let mut n = Noise(29);
        let mut t = 0.0;
        let mut last = HeadingOutput::default();
        let mut stills = 0;
        for i in 0..2600 {
            // 2 s still, then 8 cycles of a 2 s turn and a 1 s pause.
            let turning = i >= 200 && (i - 200) % 300 < 200;
            let (x, z) = if turning {
                (rocking(t), 100.0 + 3000.0)
            } else {
                (0.0, 100.0)
            };
            let raw = [x, -x, z].map(|v| (v + n.counts(5.0)).round() as i16);
            let o = p.push(&sample(t, raw));
            let was_moving = matches!(
                last.motion_state,
                MotionState::Straight | MotionState::Turning
            );
            if o.motion_state == MotionState::Still && was_moving {
                stills += 1;
            }
            last = o;
            t += 0.01;
        }
        (last, stills)
    }

    #[test]
    fn what_each_motion_leaves_is_taken_back_at_every_stop() {
        let (without, n) = turns_with_stops(None, true);
        let (with, n_with) = turns_with_stops(Some(0.3), true);
        assert_eq!(n, n_with);
        assert_eq!(n, 8, "one still entry per pause");
        let taken = without.heading_deg - with.heading_deg;
        assert!(
            (taken - 0.3 * n as f64).abs() < 1e-9,
            "{taken} over {n} stops"
        );
        // Its standard error adds up over the stops.
        assert!(with.heading_std_deg > without.heading_std_deg);
        // Part of the bias in motion: off with its stage.
        let (off, _) = turns_with_stops(None, false);
        let (off_with, _) = turns_with_stops(Some(0.3), false);
        assert_eq!(off.heading_deg, off_with.heading_deg);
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
