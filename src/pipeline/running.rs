//! The stages that exist once start-up calibration is done (stages 5 to 13
//! of the list in the module docs), in the order they run.

use super::Unit;
use super::bias::GyroBias;
use super::decode::Decoded;
use super::degraded::DegradedLatch;
use super::delay::{DelayLine, delay_samples};
use super::hde::{Hde, HdeConfig};
use super::inclination::Inclination;
use super::kalman::{Kalman, Motion};
use super::learnt_reference::LearntReference;
use super::motion_bias::{Regressors, ZeroRateMeasurement};
use super::motion_noise::MotionNoise;
use super::pulled_runs::PulledRuns;
use super::settling::Settling;
use super::startup::{BiasSource, StartupResult};
use super::still_period::StillPeriod;
use super::stillness::{Still, Stillness};
use super::uncertainty::{Budget, MIN_STD_DEG, MovingStep};
use super::vibration::Vibration;
use super::zero_rate::ZeroRate;
use crate::sample::DegradedReasons;
use crate::sample::{Flags, HeadingOutput, MotionState};

/// The vibration (deg/s)^2 above which the motors run, from the silent
/// axes' still noise (std, deg/s): `min_vibration_k` times its variance,
/// and at least `min_rocking_dps` of rocking beyond it.
pub(super) fn motors_vibration(cfg: &HdeConfig, noise: [f64; 3]) -> f64 {
    let still = 0.5 * (noise[0].powi(2) + noise[1].powi(2));
    let rocking = if cfg.min_rocking_dps.is_finite() {
        cfg.min_rocking_dps.max(0.0).powi(2)
    } else {
        0.0
    };
    (cfg.min_vibration_k * still).max(still + rocking)
}

/// A slow-turn pause (`zero_rate_slow_dps`) must begin within this long of
/// a turn faster than [`SLOW_AFTER_TURN_DPS`], s.
const SLOW_AFTER_S: f64 = 0.5;

/// ... a turn this fast, deg/s (the paper's test turns at 90).
const SLOW_AFTER_TURN_DPS: f64 = 20.0;

/// Zero-rate periods agree when their implied biases in motion differ by at
/// most this many standard deviations of the difference (noise and path).
const AGREE_SIGMA: f64 = 2.0;

/// A zero-rate period implying a bias in motion beyond `zero_rate_max_dps`
/// is still plausible when it is within this many standard deviations of
/// what the online estimate predicts (its uncertainty, the period's noise
/// and the path allowance): a unit's bias in motion may be larger than the
/// band, and while it is unknown the estimate's prior says how large.
const PLAUSIBLE_SIGMA: f64 = 3.0;

/// What one sample gives the still and moving steps.
struct Yaw {
    /// The yaw measurement (bias and scale corrected, projected on the vertical), deg/s.
    y: f64,
    /// The Kalman filter's z bias residual before this sample, deg/s.
    kb: f64,
    /// Still noise variance of z, (deg/s)^2.
    noise_z2: f64,
    /// The silent axes' vibration, (deg/s)^2.
    vibr: f64,
    /// The silent axes' residuals (what the vibration is the variance of), deg/s.
    r: [f64; 2],
    dt: f64,
}

/// The running stages and their state.
#[derive(Clone, Debug)]
pub(super) struct Running {
    result: StartupResult,
    bias: GyroBias,
    noise: [f64; 3],
    stillness: Stillness,
    inclination: Inclination,
    vibration: Vibration,
    kalman: Kalman,
    /// The z noise in motion that the heading's random walk integrates.
    motion_noise: MotionNoise,
    hde: Hde,
    frozen_heading: Option<f64>,
    /// Still samples (yaw measurement, dt) waiting for confirmation.
    lookback: DelayLine<(f64, f64)>,
    settling: Settling,
    still_period: StillPeriod,
    pulled_runs: PulledRuns,
    zero_rate: ZeroRate,
    /// The bias in motion the last two zero-rate periods implied (online
    /// part, deg/s) and its standard deviation.
    zero_rate_recent: [Option<(f64, f64)>; 2],
    degraded: DegradedLatch,
    /// The systematic parts of the heading's std.
    budget: Budget,
    /// The last output's std exceeded the DEGRADED bound.
    std_above: bool,
    /// The heading's std when drift elimination's current run started.
    run_start_std: f64,
    /// Sample period, s (a longer dt is a gap).
    period: f64,
    /// The z scale's standard error when a calibration gives the scale.
    calibrated_scale_std: Option<f64>,
    /// The vibration above which the motors run (see `motors_running`).
    motors_vibration: f64,
    /// Seconds moved since the filter's rate was last beyond
    /// [`SLOW_AFTER_TURN_DPS`].
    since_fast_s: f64,
    /// The samples since the last one that was not yaw-quiet were all
    /// quiet, and the first of them a slow turn soon after a fast one (a
    /// slow-turn pause is open).
    slow_open: bool,
    /// Seconds the filter has called the motion a turn within
    /// `zero_rate_slow_dps`.
    slow_band_s: f64,
    /// Seconds since the last moving sample with the motors running.
    since_motors_s: f64,
    /// Still samples this soon after the motors ran measure no bias, s,
    /// when the bias in motion then was at least `spin_down_offset_dps`.
    spin_down_s: f64,
    spin_down_offset_dps: f64,
    /// The bias in motion at the last moving sample with the motors
    /// running, deg/s.
    motors_offset_dps: f64,
    /// What each motion leaves in the heading and its standard error, deg
    /// (`Calibration::motion_bias_stop_deg`; 0 without).
    stop_deg: f64,
    stop_std_deg: f64,
    /// The robot has moved since it was last still.
    moved: bool,
    /// What drift elimination's learnt reference carries of the bias in
    /// motion.
    reference: LearntReference,
}

impl Running {
    /// Starts from the start-up result at sample period `period`; a still
    /// start-up window goes into the bias table.
    pub(super) fn start(res: StartupResult, unit: &mut Unit, period: f64) -> Self {
        let cfg = &unit.config;
        let noise = res.noise;
        let kalman = Kalman::new(cfg.kalman.clone(), res.heading_deg, 0.0, res.bias_std_z)
            .with_lf_factor(res.lf_factor_z);
        let mut stillness = Stillness::new(cfg.stillness.clone(), period, noise);
        let still_now = res.source == BiasSource::StillWindow && cfg.stillness.enabled;
        if still_now {
            stillness.start_still();
        }
        let lookback = delay_samples(cfg.stillness.lookback_s, period);
        let motors_vibration = motors_vibration(&cfg.hde, noise);
        // Without the vibration stage the motors always run.
        let rocking_floor = if cfg.vibration.enabled {
            motors_vibration
        } else {
            0.0
        };
        let mut running = Running {
            result: res,
            bias: GyroBias::new(res.bias, cfg.xy_bias_tau_s),
            noise,
            stillness,
            inclination: Inclination::new(cfg.inclination.clone(), unit.calibration.tilt),
            vibration: Vibration::new(&cfg.vibration, period),
            kalman,
            motion_noise: MotionNoise::new(noise[2] * noise[2], res.lf_factor_z, period),
            hde: Hde::new(cfg.hde.clone()),
            frozen_heading: still_now.then_some(res.heading_deg),
            lookback: DelayLine::new(lookback),
            settling: Settling::new(cfg.stillness.settle_s, lookback),
            still_period: StillPeriod::default(),
            pulled_runs: PulledRuns::default(),
            zero_rate: ZeroRate::new(&cfg.motion_bias, period, res.lf_factor_z, rocking_floor),
            zero_rate_recent: [None; 2],
            degraded: DegradedLatch::new(res.source.is_fallback(), cfg.degraded_clear_still_s),
            budget: Budget::new(cfg.uncertainty.clone()),
            std_above: false,
            run_start_std: 0.0,
            period,
            motors_vibration,
            since_fast_s: f64::INFINITY,
            slow_open: false,
            slow_band_s: 0.0,
            since_motors_s: f64::INFINITY,
            spin_down_s: cfg.stillness.spin_down_s,
            spin_down_offset_dps: cfg.stillness.spin_down_offset_dps,
            motors_offset_dps: 0.0,
            // Part of the bias in motion: off with its stage.
            stop_deg: (cfg.motion_bias.enabled)
                .then_some(unit.calibration.motion_bias_stop_deg)
                .flatten()
                .unwrap_or(0.0),
            stop_std_deg: unit.calibration.motion_bias_stop_std_deg.unwrap_or(0.0),
            moved: false,
            reference: LearntReference::default(),
            calibrated_scale_std: (unit.calibration.scale != [1.0; 3]
                || !unit.calibration.motion_bias.is_empty())
            .then(|| {
                unit.calibration
                    .scale_std
                    .unwrap_or(cfg.uncertainty.calibrated_scale_std)
            }),
        };
        if res.source == BiasSource::StillWindow {
            unit.temperature
                .add_still(res.temp_abs_c, res.bias, res.still_s);
        }
        if res.saturated_deg > 0.0 {
            running.budget.clipped_at_start(res.saturated_deg);
        }
        running
    }

    /// The start-up calibration's outcome this phase began from.
    pub(super) fn startup_result(&self) -> StartupResult {
        self.result
    }

    /// The inclination coefficients (a_xz, a_yz) in use.
    pub(super) fn tilt(&self) -> [f64; 2] {
        self.inclination.coeffs()
    }

    /// Why the output is degraded (empty when it is not).
    pub(super) fn degraded_reasons(&self) -> DegradedReasons {
        let mut r = self.degraded.reasons();
        if self.std_above {
            r |= DegradedReasons::STD_ABOVE_BOUND;
        }
        r
    }

    /// The heading's std now, degrees (the filter's and the systematic
    /// parts).
    fn heading_std(&self, unit: &Unit) -> f64 {
        let (_, scale_std) = unit.motion_bias.online_std();
        self.budget.heading_std_with(
            self.kalman.heading_std(),
            // Nothing beyond the online state: a table's ambiguity beyond
            // its vibration span is its slopes' prior.
            0.0,
            unit.motion_bias.heading_std(),
            scale_std,
            self.calibrated_scale_std,
        )
    }

    /// The heading (before the user's offset).
    pub(super) fn heading(&self) -> f64 {
        self.frozen_heading.unwrap_or(self.kalman.heading())
    }

    /// The output of the sample that finished start-up (already in the
    /// start-up sums: no stage runs on it).
    pub(super) fn first_output(&self, mut out: HeadingOutput) -> HeadingOutput {
        if self.degraded.is_degraded() {
            out.flags |= Flags::DEGRADED;
        }
        out.heading_deg = self.kalman.heading();
        out.bias_dps = self.bias.z_startup_dps();
        out.heading_std_deg = self
            .kalman
            .heading_std()
            .hypot(self.budget.saturated_deg())
            .max(MIN_STD_DEG);
        out.motion_state = if self.frozen_heading.is_some() {
            MotionState::Still
        } else {
            MotionState::Straight
        };
        out
    }

    /// One sample; `out` carries its time, temperature and input flags.
    pub(super) fn step(
        &mut self,
        unit: &mut Unit,
        d: &Decoded,
        dt: f64,
        long_gap: bool,
        mut out: HeadingOutput,
    ) -> HeadingOutput {
        // 5. temperature: a known bias change goes into the filter.
        self.kalman
            .shift_bias(unit.temperature.bias_change(d.temp_abs_c));
        // 6. bias and scale.
        let cal = &unit.calibration;
        let scale_t = 1.0 + cal.scale_tempco_per_c * d.temp_rel_c;
        let u = self.bias.remove(&d.w);
        let c: [f64; 3] = std::array::from_fn(|i| u[i] * cal.scale[i] * scale_t);
        // 7. inclination, 8. vibration, 9. stillness.
        let y = self.inclination.yaw_rate(&c);
        let kb = self.kalman.bias();
        let cz = [c[0], c[1], c[2] - kb];
        let r = self.inclination.residuals(&cz);
        let vibr = self.vibration.step(r);
        let verdict = self.stillness.step(&[c[0], c[1], y - kb]);
        let m = Yaw {
            y,
            kb,
            noise_z2: self.noise[2] * self.noise[2],
            vibr,
            r,
            dt,
        };
        let gap_s = if dt > 1.5 * self.period {
            dt - self.period
        } else {
            0.0
        };
        self.since_motors_s += dt;
        let stepped = if verdict.is_still() {
            self.still(verdict == Still::Entered, d, &m);
            self.budget.still();
            if gap_s > 0.0 {
                self.budget.still_gap(gap_s);
            }
            Stepped::STILL
        } else {
            self.moving(verdict == Still::Exited, unit, d, &m, &cz, gap_s)
        };
        if stepped.hde_applied {
            out.flags |= Flags::HDE_APPLIED;
        }
        if self
            .degraded
            .step(verdict.is_still().then_some(dt), long_gap)
        {
            out.flags |= Flags::DEGRADED;
        }
        out.heading_deg = self.heading();
        out.yaw_rate_dps = stepped.rate;
        out.bias_dps = self.bias.z_dps(self.kalman.bias(), stepped.motion_offset);
        out.heading_std_deg = match stepped.std {
            Some(std) => std,
            None => self.heading_std(unit),
        };
        let std = out.heading_std_deg;
        self.std_above = std > self.budget.degraded_std_deg() || std.is_nan();
        if self.std_above {
            out.flags |= Flags::DEGRADED;
        }
        out.vibration = vibr;
        out.motion_state = stepped.state;
        out
    }

    /// Still: the heading is frozen; each sample, once the lookback has
    /// confirmed it, measures the bias; x and y follow their still rate.
    /// Within `spin_down_s` of the motors running, with a bias in motion to
    /// decay (`offset_decays`), no sample measures the z bias (the filter's
    /// bias only ages) nor goes into the bias table.
    fn still(&mut self, entered: bool, d: &Decoded, m: &Yaw) {
        let spun_down = self.since_motors_s >= self.spin_down_s || !self.offset_decays();
        if entered {
            self.stopped();
            self.frozen_heading = Some(self.kalman.heading());
            // The quiet window that led here measures the bias too, at the
            // still noise (settling measured its older samples at a larger
            // noise, so counting them again adds little).
            let n = self.stillness.window_count().max(1) as f64;
            let mean = self.stillness.window_mean(2) + m.kb;
            if spun_down {
                self.kalman.measure_bias(mean, m.noise_z2 / n);
            }
            self.settling.reset();
            self.still_period.start();
        }
        if let Some((y, dt)) = self.lookback.push((m.y, m.dt)) {
            // An infinite noise: the filter steps as still, learns nothing.
            let r = if spun_down { m.noise_z2 } else { f64::INFINITY };
            self.kalman.still(y, r, dt);
        }
        self.bias.track_still(&d.w, m.dt);
        if spun_down {
            self.still_period.add(&d.w, m.dt, d.temp_abs_c);
        }
    }

    /// Moving: the filter integrates the yaw rate less the motion bias; a
    /// still period just ended goes into the bias table; after a turn
    /// settling measures the bias; on a straight run drift elimination pulls
    /// the heading and its corrections refine the motion bias.
    fn moving(
        &mut self,
        exited: bool,
        unit: &mut Unit,
        d: &Decoded,
        m: &Yaw,
        cz: &[f64; 3],
        gap_s: f64,
    ) -> Stepped {
        if exited {
            self.end_still_period(unit);
        }
        // 10. motion bias, 11. the Kalman filter.
        let x = unit.motion_bias.regressors(m.vibr);
        let motion_offset = unit.motion_bias.offset_with(d.temp_rel_c, m.vibr, x);
        let r_meas = m.noise_z2 + m.vibr;
        let r_heading = self.motion_noise.variance(m.vibr);
        if exited || gap_s > 0.0 {
            self.motion_noise.reset();
        }
        // Unconfirmed still samples were the onset of this motion.
        while let Some((y, dt)) = self.lookback.pop() {
            self.kalman
                .moving_with(y - motion_offset, r_meas, r_heading, dt);
        }
        let k = unit.motion_bias.scale_factor();
        let y = m.kb + (m.y - m.kb) * k - motion_offset;
        let rate = self.kalman.moving_with(y, r_meas, r_heading, m.dt);
        self.moved = true;
        self.pulled_runs.moving(m.dt, x.vibration);
        self.inclination.step(cz, m.dt, !d.saturated);
        let motion = self.kalman.motion();
        let turning = matches!(motion, Motion::Turning | Motion::Accelerating);
        self.motion_noise
            .moving(m.y, m.vibr, motion == Motion::Straight);
        // 12. settling.
        // Settling measures while the motors spin down: not when a bias in
        // motion decays with them.
        let quiet = self.stillness.yaw_quiet().filter(|_| !self.offset_decays());
        if let Some((y, var)) = self
            .settling
            .step(turning, m.dt, quiet, m.y, m.noise_z2, m.vibr)
        {
            self.kalman.measure_bias(y, var);
        }
        // 13. zero-rate periods in motion.
        let motors = self.motors_running(unit, m.vibr);
        self.reference.moving(m.dt, x);
        if motors {
            // The bias in motion applies: the heading integrates the online
            // estimate's error (as the budget counts it, motors on only).
            unit.motion_bias.moving(m.dt, x);
            self.since_motors_s = 0.0;
            self.motors_offset_dps = motion_offset;
        }
        self.budget.moving(&MovingStep {
            dt: m.dt,
            rate,
            motors: motors && unit.config.motion_bias.enabled,
            gap_s,
            saturated_dps: if d.saturated_z { d.w[2].abs() } else { 0.0 },
        });
        let quiet = motors && self.yaw_quiet(motion, unit, m.dt);
        self.learn_zero_rate(quiet, unit, m, rate);
        // 14. heading drift elimination.
        let (hde_applied, std) =
            self.eliminate_drift(motion == Motion::Straight && motors, unit, m);
        Stepped {
            rate,
            motion_offset,
            state: if turning {
                MotionState::Turning
            } else {
                MotionState::Straight
            },
            hde_applied,
            std,
        }
    }

    /// Motion has just ended: what the calibration says each motion leaves
    /// beyond the bias in motion it subtracted (the motors' spin-up and
    /// down) is taken back from the heading.
    fn stopped(&mut self) {
        if std::mem::take(&mut self.moved) && self.stop_deg != 0.0 {
            self.kalman.anchor_heading(-self.stop_deg, 0.0);
            self.budget.stopped(self.stop_std_deg);
        }
    }

    /// The still period just ended: its mean is a point of the bias table,
    /// its length tells the motion-bias refinement the bias is fresh.
    fn end_still_period(&mut self, unit: &mut Unit) {
        self.frozen_heading = None;
        let z = self.bias.z_still_dps(self.kalman.bias());
        if let Some(p) = self.still_period.mean(z) {
            unit.temperature
                .add_still(p.temp_abs_c, p.bias, p.duration_s);
        }
        unit.motion_bias
            .still_measured(self.still_period.duration_s());
    }

    /// The bias in motion when the motors last ran is large enough that
    /// what is left of it as they spin down would bias a still measurement.
    fn offset_decays(&self) -> bool {
        self.motors_offset_dps.abs() >= self.spin_down_offset_dps
    }

    /// The yaw is quiet for a zero-rate period: the filter says straight,
    /// or, until a period has been used, it says a slow turn within
    /// `zero_rate_slow_dps`, for at least `zero_rate_guard_s`, that began
    /// within [`SLOW_AFTER_S`] of a fast turn (a unit whose bias in motion
    /// is beyond the turn threshold reads its pauses so).
    fn yaw_quiet(&mut self, motion: Motion, unit: &Unit, dt: f64) -> bool {
        let r = self.kalman.rate().abs();
        self.since_fast_s = if r > SLOW_AFTER_TURN_DPS {
            0.0
        } else {
            self.since_fast_s + dt
        };
        if motion == Motion::Straight {
            return true;
        }
        let cfg = &unit.config.motion_bias;
        let band = motion == Motion::Turning && r <= cfg.zero_rate_slow_dps;
        self.slow_band_s = if band { self.slow_band_s + dt } else { 0.0 };
        // The band must hold for a guard's length before the pause opens:
        // a turn's tail and the noise pass through it faster.
        let slow = band
            && unit.motion_bias.zero_rate_counts().0 == 0
            && (self.slow_open
                || (self.since_fast_s <= SLOW_AFTER_S
                    && self.slow_band_s >= cfg.zero_rate_guard_s));
        self.slow_open = slow;
        slow
    }

    /// The motors run: the silent axes vibrate well above their still
    /// noise (always, with the vibration stage off).
    fn motors_running(&self, unit: &Unit, vibr: f64) -> bool {
        !unit.config.vibration.enabled || vibr > self.motors_vibration
    }

    /// A yaw-quiet period with the motors running measures the motion bias;
    /// when the estimate moves, the heading is corrected for what the motion
    /// so far carries by the new estimate (the motion-bias model keeps the
    /// heading's covariance with its state).
    ///
    /// A quiet period may also be a slow curve. Two guards: the bias in
    /// motion it implies must be plausible (within `zero_rate_max_dps`, or
    /// within [`PLAUSIBLE_SIGMA`] of what the online estimate predicts with
    /// its uncertainty: a unit whose bias in motion is beyond the band is
    /// learnt while the prior allows it, and a curve beyond the band is
    /// refused once the estimate knows better), and it must agree with both
    /// periods before it within their noise and path allowance (a bias is
    /// the same from one period to the next; curves come and go).
    fn learn_zero_rate(&mut self, quiet: bool, unit: &mut Unit, m: &Yaw, rate: f64) {
        let Some(z) = self
            .zero_rate
            .step(quiet, rate, m.vibr, m.r, m.noise_z2, m.dt)
        else {
            return;
        };
        // The still bias the residual is relative to is uncertain too.
        let z = ZeroRateMeasurement {
            noise_var: z.noise_var + self.kalman.bias_std().powi(2),
            ..z
        };
        let cfg = &unit.config.motion_bias;
        let implied = z.residual_dps + unit.motion_bias.online_offset_at(z.vibration);
        // The agreement test keeps the configured (widest) allowance: it
        // tells curves from a bias, whatever the periods have shown.
        let path = cfg.zero_rate_path_dps.max(0.0);
        let sd = (z.noise_var + path * path).sqrt();
        let agrees = self.zero_rate_recent.iter().all(|r| {
            r.is_some_and(|(v, s)| (v - implied).abs() <= AGREE_SIGMA * (sd * sd + s * s).sqrt())
        });
        self.zero_rate_recent = [self.zero_rate_recent[1], Some((implied, sd))];
        let predicted = unit.motion_bias.online_std_at(z.vibration);
        let plausible = implied.abs() <= cfg.zero_rate_max_dps
            || z.residual_dps.abs() <= PLAUSIBLE_SIGMA * (sd * sd + predicted * predicted).sqrt();
        if !plausible && unit.motion_bias.zero_rate_counts().0 == 0 {
            // Before any period is used, one beyond the prior (a pause
            // that read as a slow turn, or a unit whose bias in motion is
            // beyond the prior's 3 sigma): the bias in motion may be that
            // large, over all the motion so far.
            self.budget.motion_bias_suspected(z.residual_dps);
        }
        if !plausible && agrees && cfg.enabled && cfg.refine_online {
            // Periods that agree on a bias in motion beyond what the
            // estimate allows: not a curve (those come and go) but a unit
            // beyond the prior. Its uncertainty is widened to say so, over
            // all the motion the heading carries, and this period is
            // learnt; or, when that was done already, the heading has
            // carried the difference since the last such finding, and its
            // std says so (the estimate cannot follow it).
            if !unit.motion_bias.beyond_prior(z.residual_dps) {
                self.budget.motion_bias_discrepancy(z.residual_dps.abs());
                return;
            }
        } else if !plausible || !agrees {
            return;
        }
        let before = unit.motion_bias.online_motion_terms();
        let used = unit.motion_bias.zero_rate(&z);
        if let Some(off) = unit.motion_bias.take_discrepancy() {
            self.budget.motion_bias_discrepancy(off);
        }
        if let Some(update) = used {
            self.budget.suspicion_resolved();
            // What the bias in motion proper (not the drift) now says the
            // learnt reference carried.
            let after = unit.motion_bias.online_motion_terms();
            let slopes_moved = Regressors {
                vibration: after.1.vibration - before.1.vibration,
                beyond: after.1.beyond - before.1.beyond,
            };
            let mb = &unit.motion_bias;
            if let Some((shift, std)) =
                self.reference
                    .estimate_moved(after.0 - before.0, slopes_moved, |s, x_s| {
                        mb.std_along_motion(s, x_s)
                    })
            {
                self.hde.shift_reference(shift);
                self.budget.reference_learnt(std);
            }
            self.kalman.anchor_heading(-update.heading_error_deg, 0.0);
            // The budget's segments keep what the online state does not
            // know: nothing of the table (its ambiguity beyond its span is
            // the online slopes' prior).
            self.budget.motion_bias_corrected(0.0);
        }
    }

    /// On straight runs with the motors on, drift elimination pulls the
    /// heading towards the room's axes; each pulled run refines the motion
    /// bias. Returns whether this sample was pulled, and the heading's std
    /// when it was computed here and nothing after it changed what it is
    /// computed from (the filter, the budget, the motion bias).
    fn eliminate_drift(&mut self, straight: bool, unit: &mut Unit, m: &Yaw) -> (bool, Option<f64>) {
        // Drift elimination reads the std only on straight samples.
        let std = if straight {
            self.heading_std(unit)
        } else {
            0.0
        };
        let h = self.hde.step(straight, self.kalman.heading(), std, m.dt);
        let unchanged = straight && !h.reference_learnt && !h.applied && h.run_total_deg.is_none();
        if h.run_started {
            self.run_start_std = std;
            let mb = &unit.motion_bias;
            self.reference
                .run_started(std, |s, x_s| mb.std_along_motion(s, x_s));
        }
        if h.reference_learnt {
            // The reference is the heading at the run's start: its error
            // is what the heading carried then.
            self.budget.reference_learnt(self.run_start_std);
            self.hde.shift_reference(self.reference.learnt());
        }
        if h.applied {
            self.kalman.anchor_heading(h.correction_deg, h.fraction);
            unit.motion_bias.heading_pulled(h.fraction);
            self.budget.pulled(h.fraction);
        }
        if let Some(total) = h.run_total_deg {
            let run = self.pulled_runs.run_ended(total, self.kalman.heading());
            if !run.first {
                unit.motion_bias
                    .refine(total, run.moving_s, run.turned_deg, run.vibration_s);
            }
        }
        (h.applied, unchanged.then_some(std))
    }
}

/// What the still or moving step gives the output.
struct Stepped {
    rate: f64,
    motion_offset: f64,
    state: MotionState,
    hde_applied: bool,
    /// The heading's std, when the step has it already.
    std: Option<f64>,
}

impl Stepped {
    const STILL: Stepped = Stepped {
        rate: 0.0,
        motion_offset: 0.0,
        state: MotionState::Still,
        hde_applied: false,
        std: None,
    };
}
