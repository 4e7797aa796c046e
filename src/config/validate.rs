//! Range and combination checks on a parsed [`Config`]. Pure: each problem
//! names its dotted key; [`super::locate`] adds the line.

use std::collections::BTreeSet;
use std::ops::Range;
use std::path::Path;

use iceoryx2::prelude::{FileName, SemanticString, ServiceName};

use super::{Bus, Config, PipelineConfig};

/// One thing wrong with a config, at a dotted key (`device.spi_speed_hz`,
/// `acquire.cpu_affinity[1]`). `span` is set when the parser located it exactly.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Problem {
    pub key: String,
    pub message: String,
    pub span: Option<Range<usize>>,
}

/// The L3GD20's SPI clock limit (datasheet: fc(SPC) max 10 MHz).
pub const SPI_MAX_HZ: u32 = 10_000_000;
/// Below this a full FIFO (32 x 6 bytes) takes longer than a watermark period to read.
pub const SPI_MIN_HZ: u32 = 10_000;
/// ODR codes 00..11: L3GD20, then L3GD20H / L3G4200D.
pub const ODR_HZ: [u32; 8] = [95, 190, 380, 760, 100, 200, 400, 800];
pub const FULL_SCALE_DPS: [u32; 3] = [250, 500, 2000];
pub const I2C_ADDRESSES: [u8; 2] = [0x6B, 0x6A];
/// Two full hardware FIFOs: a smaller ring would drop on any scheduling hiccup.
pub const RING_MIN: usize = 64;
pub const RING_MAX: usize = 1 << 20;
/// glibc's CPU_SETSIZE.
pub const MAX_CPU: usize = 1024;
/// Upper bound of `acquire.handover_spin_us`.
pub const HANDOVER_SPIN_MAX_US: u32 = 2000;

struct Checker(Vec<Problem>);

impl Checker {
    fn fail(&mut self, key: impl Into<String>, message: impl Into<String>) {
        self.0.push(Problem {
            key: key.into(),
            message: message.into(),
            span: None,
        });
    }

    fn interval(&mut self, key: &str, v: f64, min: f64, max: f64) {
        if !(v.is_finite() && (min..=max).contains(&v)) {
            self.fail(key, format!("{v} s is outside {min}..={max} s"));
        }
    }

    /// `v` finite and in `min..=max` (`unit` names what it counts).
    fn range(&mut self, key: &str, v: f64, min: f64, max: f64, unit: &str) {
        if !(v.is_finite() && (min..=max).contains(&v)) {
            let unit = if unit.is_empty() {
                String::new()
            } else {
                format!(" {unit}")
            };
            use crate::pipeline::calibration::show;
            self.fail(
                key,
                if v.is_finite() {
                    format!("{} is outside {}..={}{unit}", show(v), show(min), show(max))
                } else {
                    format!(
                        "{v} is not a finite number in {}..={}{unit}",
                        show(min),
                        show(max)
                    )
                },
            );
        }
    }

    fn non_empty_path(&mut self, key: &str, p: &Path) {
        if p.as_os_str().is_empty() {
            self.fail(key, "must not be empty");
        }
    }
}

fn mock_faults(k: &mut Checker, f: &super::MockFaultsConfig) {
    let r = f.bus_error_rate;
    if !(r.is_finite() && (0.0..1.0).contains(&r)) {
        k.fail(
            "device.mock_faults.bus_error_rate",
            format!("{r} is outside 0..1 (a probability below 1)"),
        );
    }
    let lists = [
        ("bursts", &f.bursts, "transfers"),
        ("disconnects", &f.disconnects, "s"),
        ("stalls", &f.stalls, "s"),
        ("stuck", &f.stuck, "s"),
        ("saturated", &f.saturated, "s"),
    ];
    for (name, list, unit) in lists {
        for (i, [at, v]) in list.iter().enumerate() {
            let key = format!("device.mock_faults.{name}[{i}]");
            if !(at.is_finite() && *at >= 0.0) {
                k.fail(&key, format!("start {at} s is not a time >= 0"));
            }
            let whole = unit != "transfers" || v.fract() == 0.0;
            if !(v.is_finite() && *v > 0.0 && whole) {
                k.fail(&key, format!("{v} is not a positive number of {unit}"));
            }
        }
    }
}

/// The documented range of every `[pipeline]` number (config/l3gd20d.toml
/// gives the same ranges): `(key below "pipeline.", value, min, max, unit)`.
/// Within them the pipeline's output is finite (the property test
/// `tests/pipeline.rs` feeds random configs from these ranges).
pub fn pipeline_ranges(p: &PipelineConfig) -> Vec<(&'static str, f64, f64, f64, &'static str)> {
    let (st, tb, sl, inc) = (&p.startup, &p.timebase, &p.stillness, &p.inclination);
    let (mb, te, ka, hde, f) = (&p.motion_bias, &p.temperature, &p.kalman, &p.hde, &p.fault);
    let un = &p.uncertainty;
    let mut v = vec![
        ("startup_s", p.startup_s, 0.5, 600.0, "s"),
        ("startup_timeout_s", p.startup_timeout_s, 1.0, 3600.0, "s"),
        (
            "degraded_clear_still_s",
            p.degraded_clear_still_s,
            0.0,
            3600.0,
            "s",
        ),
        ("xy_bias_tau_s", p.xy_bias_tau_s, 0.1, 86400.0, "s"),
        ("startup.block_s", st.block_s, 0.05, 10.0, "s"),
        (
            "startup.max_noise_dps",
            st.max_noise_dps,
            0.01,
            100.0,
            "deg/s",
        ),
        ("startup.max_bias_dps", st.max_bias_dps, 0.1, 500.0, "deg/s"),
        ("startup.var_ratio", st.var_ratio, 1.0, 1000.0, ""),
        ("startup.jump_sigma", st.jump_sigma, 0.5, 100.0, ""),
        ("startup.jump_abs_dps", st.jump_abs_dps, 0.0, 10.0, "deg/s"),
        ("startup.min_fallback_s", st.min_fallback_s, 0.0, 600.0, "s"),
        (
            "startup.default_noise_dps",
            st.default_noise_dps,
            0.001,
            100.0,
            "deg/s",
        ),
        (
            "timebase.smoothing_samples",
            tb.smoothing_samples,
            1.0,
            1e6,
            "samples",
        ),
        ("timebase.gap_periods", tb.gap_periods, 1.0, 1e6, "periods"),
        ("timebase.gap_jitter_k", tb.gap_jitter_k, 0.0, 1000.0, ""),
        ("stillness.window_s", sl.window_s, 0.01, 10.0, "s"),
        ("stillness.lookback_s", sl.lookback_s, 0.0, 10.0, "s"),
        ("stillness.mean_k", sl.mean_k, 0.0, 100.0, ""),
        (
            "stillness.mean_abs_dps",
            sl.mean_abs_dps,
            0.0,
            10.0,
            "deg/s",
        ),
        ("stillness.var_k", sl.var_k, 1.0, 100.0, ""),
        ("stillness.inst_k", sl.inst_k, 0.5, 100.0, ""),
        ("stillness.exit_inst_k", sl.exit_inst_k, 0.5, 100.0, ""),
        ("stillness.exit_mean_k", sl.exit_mean_k, 0.0, 100.0, ""),
        ("stillness.exit_var_k", sl.exit_var_k, 1.0, 100.0, ""),
        (
            "stillness.noise_floor_dps",
            sl.noise_floor_dps,
            1e-4,
            10.0,
            "deg/s",
        ),
        ("stillness.settle_s", sl.settle_s, 0.0, 10.0, "s"),
        (
            "inclination.min_rate_dps",
            inc.min_rate_dps,
            0.0,
            2000.0,
            "deg/s",
        ),
        ("inclination.memory_s", inc.memory_s, 1.0, 1e6, "s"),
        (
            "inclination.min_evidence",
            inc.min_evidence,
            0.0,
            1e9,
            "(deg/s)^2 s",
        ),
        ("inclination.max_coeff", inc.max_coeff, 0.0, 0.5, ""),
        ("vibration.window_s", p.vibration.window_s, 0.02, 60.0, "s"),
        (
            "motion_bias.refine_prior_dps",
            mb.refine_prior_dps,
            1e-6,
            10.0,
            "deg/s",
        ),
        (
            "motion_bias.refine_prior_scale",
            mb.refine_prior_scale,
            1e-6,
            0.5,
            "",
        ),
        (
            "motion_bias.refine_floor_deg",
            mb.refine_floor_deg,
            1e-3,
            90.0,
            "deg",
        ),
        (
            "motion_bias.refine_arw_deg_per_sqrt_s",
            mb.refine_arw_deg_per_sqrt_s,
            0.0,
            10.0,
            "deg/sqrt(s)",
        ),
        (
            "motion_bias.refine_offset_walk",
            mb.refine_offset_walk,
            0.0,
            1.0,
            "deg/s/sqrt(s)",
        ),
        (
            "motion_bias.refine_drift_walk",
            mb.refine_drift_walk,
            0.0,
            1.0,
            "deg/s/sqrt(s)",
        ),
        (
            "motion_bias.refine_still_s",
            mb.refine_still_s,
            0.0,
            3600.0,
            "s",
        ),
        (
            "motion_bias.refine_scale_walk",
            mb.refine_scale_walk,
            0.0,
            1.0,
            "1/sqrt(s)",
        ),
        (
            "motion_bias.refine_gate_sigma",
            mb.refine_gate_sigma,
            0.0,
            100.0,
            "",
        ),
        (
            "motion_bias.refine_max_dps",
            mb.refine_max_dps,
            0.0,
            10.0,
            "deg/s",
        ),
        (
            "motion_bias.refine_max_scale",
            mb.refine_max_scale,
            0.0,
            0.5,
            "",
        ),
        ("temperature.max_weight_s", te.max_weight_s, 1.0, 1e7, "s"),
        ("temperature.min_still_s", te.min_still_s, 0.0, 3600.0, "s"),
        (
            "kalman.bias_rw_dps_per_sqrt_s",
            ka.bias_rw_dps_per_sqrt_s,
            0.0,
            1.0,
            "deg/s/sqrt(s)",
        ),
        (
            "kalman.bias_drift_rw",
            ka.bias_drift_rw,
            0.0,
            1.0,
            "deg/s^2/sqrt(s)",
        ),
        (
            "kalman.bias_drift_init_dps_per_s",
            ka.bias_drift_init_dps_per_s,
            0.0,
            1.0,
            "deg/s^2",
        ),
        (
            "kalman.jerk_straight",
            ka.jerk_straight,
            1e-3,
            1e7,
            "deg/s^3/sqrt(Hz)",
        ),
        (
            "kalman.jerk_turning",
            ka.jerk_turning,
            1e-3,
            1e7,
            "deg/s^3/sqrt(Hz)",
        ),
        (
            "kalman.jerk_accelerating",
            ka.jerk_accelerating,
            1e-3,
            1e7,
            "deg/s^3/sqrt(Hz)",
        ),
        (
            "kalman.turn_rate_dps",
            ka.turn_rate_dps,
            0.0,
            2000.0,
            "deg/s",
        ),
        ("kalman.accel_dps2", ka.accel_dps2, 0.0, 1e6, "deg/s^2"),
        ("hde.spacing_deg", hde.spacing_deg, 1.0, 360.0, "deg"),
        ("hde.capture_deg", hde.capture_deg, 0.0, 45.0, "deg"),
        ("hde.min_straight_s", hde.min_straight_s, 0.0, 3600.0, "s"),
        ("hde.max_curve_deg", hde.max_curve_deg, 0.0, 90.0, "deg"),
        ("hde.tau_s", hde.tau_s, 0.01, 3600.0, "s"),
        ("hde.min_vibration_k", hde.min_vibration_k, 0.0, 1000.0, ""),
        (
            "hde.min_rocking_dps",
            hde.min_rocking_dps,
            0.0,
            100.0,
            "deg/s",
        ),
        ("fault.stuck_s", f.stuck_s, 0.0, 3600.0, "s"),
        (
            "fault.stuck_samples",
            f64::from(f.stuck_samples),
            1.0,
            1e9,
            "samples",
        ),
        // Added with issue 15; kept last so that the property test's draws
        // for the keys before them stay what they were.
        (
            "motion_bias.uncalibrated_prior_dps",
            mb.uncalibrated_prior_dps,
            1e-6,
            10.0,
            "deg/s",
        ),
        (
            "motion_bias.uncalibrated_vibration_prior_dps",
            mb.uncalibrated_vibration_prior_dps,
            0.0,
            10.0,
            "deg/s",
        ),
        (
            "motion_bias.zero_rate_path_dps",
            mb.zero_rate_path_dps,
            0.0,
            10.0,
            "deg/s",
        ),
        (
            "motion_bias.zero_rate_min_s",
            mb.zero_rate_min_s,
            0.0,
            60.0,
            "s",
        ),
        (
            "motion_bias.zero_rate_guard_s",
            mb.zero_rate_guard_s,
            0.0,
            10.0,
            "s",
        ),
        (
            "motion_bias.zero_rate_chunk_s",
            mb.zero_rate_chunk_s,
            0.0,
            600.0,
            "s",
        ),
        (
            "motion_bias.zero_rate_flatness",
            mb.zero_rate_flatness,
            0.0,
            1000.0,
            "",
        ),
        (
            "motion_bias.zero_rate_max_dps",
            mb.zero_rate_max_dps,
            0.0,
            10.0,
            "deg/s",
        ),
        (
            "motion_bias.zero_rate_slow_dps",
            mb.zero_rate_slow_dps,
            0.0,
            20.0,
            "deg/s",
        ),
        // Added with issue 16, last for the same reason.
        (
            "hde.unambiguous_sigma",
            hde.unambiguous_sigma,
            0.0,
            10.0,
            "",
        ),
        (
            "uncertainty.degraded_std_deg",
            un.degraded_std_deg,
            0.01,
            180.0,
            "deg",
        ),
        (
            "uncertainty.quiet_motion_bias_dps",
            un.quiet_motion_bias_dps,
            0.0,
            10.0,
            "deg/s",
        ),
        (
            "uncertainty.calibrated_scale_std",
            un.calibrated_scale_std,
            0.0,
            0.5,
            "",
        ),
        (
            "uncertainty.wall_std_deg",
            un.wall_std_deg,
            0.0,
            45.0,
            "deg",
        ),
        (
            "uncertainty.gap_rate_dps",
            un.gap_rate_dps,
            0.0,
            2000.0,
            "deg/s",
        ),
        // Added with issue 16 (the provisional heading); last for the same reason.
        ("startup.sample_sigma", st.sample_sigma, 1.0, 1000.0, ""),
        (
            "startup.table_bias_std_dps",
            st.table_bias_std_dps,
            0.0,
            100.0,
            "deg/s",
        ),
        ("startup.blend_s", st.blend_s, 0.0, 600.0, "s"),
        // Added with issue 15 (the learnt zero-rate allowance); last too.
        (
            "motion_bias.zero_rate_path_min_dps",
            mb.zero_rate_path_min_dps,
            0.0,
            10.0,
            "deg/s",
        ),
        (
            "uncertainty.timing_periods",
            un.timing_periods,
            0.0,
            100.0,
            "periods",
        ),
        // Added with issue 15 (the motors' spin-down); last too.
        ("stillness.spin_down_s", sl.spin_down_s, 0.0, 10.0, "s"),
        (
            "stillness.spin_down_offset_dps",
            sl.spin_down_offset_dps,
            0.0,
            100.0,
            "deg/s",
        ),
        (
            "motion_bias.zero_rate_falling_ratio",
            mb.zero_rate_falling_ratio,
            0.0,
            1.0,
            "",
        ),
        // Added with issue 16 (a saturated z axis); last too.
        (
            "uncertainty.saturation_excess_share",
            un.saturation_excess_share,
            0.0,
            100.0,
            "",
        ),
        // Added with issue 15 (the early allowance under a calibration).
        (
            "motion_bias.zero_rate_path_calibrated_dps",
            mb.zero_rate_path_calibrated_dps,
            0.0,
            10.0,
            "deg/s",
        ),
    ];
    if let Some(r) = hde.reference_deg {
        v.push(("hde.reference_deg", r, -360.0, 360.0, "deg"));
    }
    v
}

/// Every problem in `c`, in table order; empty when the config is valid.
pub fn validate(c: &Config) -> Vec<Problem> {
    let mut k = Checker(Vec::new());
    let d = &c.device;

    if let Some(p) = &d.path {
        k.non_empty_path("device.path", p);
        let file = p.file_name().and_then(|f| f.to_str()).unwrap_or("");
        match d.bus {
            Bus::Spi if file.starts_with("i2c-") => k.fail(
                "device.path",
                format!("{} is an i2c-dev node but bus = \"spi\"", p.display()),
            ),
            Bus::I2c if file.starts_with("spidev") => k.fail(
                "device.path",
                format!("{} is a spidev node but bus = \"i2c\"", p.display()),
            ),
            _ => {}
        }
    }
    if d.spi_speed_hz > SPI_MAX_HZ {
        k.fail(
            "device.spi_speed_hz",
            format!("{} is above the L3GD20's 10 MHz maximum", d.spi_speed_hz),
        );
    } else if d.spi_speed_hz < SPI_MIN_HZ {
        k.fail(
            "device.spi_speed_hz",
            format!(
                "{} is below {SPI_MIN_HZ} Hz, too slow to drain the FIFO",
                d.spi_speed_hz
            ),
        );
    }
    if !I2C_ADDRESSES.contains(&d.i2c_address) {
        k.fail(
            "device.i2c_address",
            format!(
                "0x{:02X} is not an L3GD20 address (0x6B with SDO high, 0x6A with SDO low)",
                d.i2c_address
            ),
        );
    }
    if !ODR_HZ.contains(&d.odr_hz) {
        k.fail(
            "device.odr_hz",
            format!(
                "{} Hz is not an output data rate of the L3GD20 (95, 190, 380, 760) \
                 or L3GD20H (100, 200, 400, 800)",
                d.odr_hz
            ),
        );
    }
    if !FULL_SCALE_DPS.contains(&d.full_scale_dps) {
        k.fail(
            "device.full_scale_dps",
            format!("{} is not 250, 500 or 2000 deg/s", d.full_scale_dps),
        );
    }
    if d.bandwidth > 3 {
        k.fail(
            "device.bandwidth",
            format!("{} is outside 0..=3", d.bandwidth),
        );
    }
    if !(1..=31).contains(&d.fifo_watermark) {
        k.fail(
            "device.fifo_watermark",
            format!("{} is outside 1..=31 samples", d.fifo_watermark),
        );
    }
    if let Some(g) = &d.drdy_gpio {
        k.non_empty_path("device.drdy_gpio.chip", &g.chip);
        if d.bus == Bus::Mock {
            k.fail(
                "device.drdy_gpio",
                "the mock device has no interrupt line (bus = \"mock\" polls); remove drdy_gpio",
            );
        }
    }
    if let Err(e) = d.mock_profile.parse::<crate::sim::ProfileKind>() {
        k.fail("device.mock_profile", e);
    }
    mock_faults(&mut k, &d.mock_faults);

    for (key, v, min, max, unit) in pipeline_ranges(&c.pipeline) {
        k.range(&format!("pipeline.{key}"), v, min, max, unit);
    }

    let a = &c.acquire;
    if !(RING_MIN..=RING_MAX).contains(&a.ring_capacity) {
        k.fail(
            "acquire.ring_capacity",
            format!(
                "{} is outside {RING_MIN}..={RING_MAX} samples",
                a.ring_capacity
            ),
        );
    }
    if a.handover_spin_us > HANDOVER_SPIN_MAX_US {
        k.fail(
            "acquire.handover_spin_us",
            format!(
                "{} is outside 0..={HANDOVER_SPIN_MAX_US} us (0 = no spinning)",
                a.handover_spin_us
            ),
        );
    }
    if a.rt_priority > 99 {
        k.fail(
            "acquire.rt_priority",
            format!(
                "{} is outside 0..=99 (0 = no real-time, 1..=99 SCHED_FIFO)",
                a.rt_priority
            ),
        );
    }
    let mut seen = BTreeSet::new();
    for (i, &cpu) in a.cpu_affinity.iter().enumerate() {
        let key = format!("acquire.cpu_affinity[{i}]");
        if cpu >= MAX_CPU {
            k.fail(key, format!("core {cpu} is not below {MAX_CPU}"));
        } else if !seen.insert(cpu) {
            k.fail(key, format!("core {cpu} is listed twice"));
        }
    }

    let p = &c.publish;
    if let Err(e) = validate_service_prefix(&p.service_prefix) {
        k.fail("publish.service_prefix", e);
    }
    if let Some(root) = &p.iceoryx2_root_path {
        let bytes = root.as_os_str().as_encoded_bytes();
        if !root.is_absolute() {
            k.fail(
                "publish.iceoryx2_root_path",
                format!("{} is not an absolute path", root.display()),
            );
        } else if iceoryx2::prelude::Path::new(bytes).is_err() {
            k.fail(
                "publish.iceoryx2_root_path",
                format!("{} is not a valid iceoryx2 path", root.display()),
            );
        }
    }
    if let Some(prefix) = &p.iceoryx2_prefix
        && (prefix.is_empty() || FileName::new(prefix.as_bytes()).is_err())
    {
        k.fail(
            "publish.iceoryx2_prefix",
            format!("{prefix:?} is not a valid iceoryx2 file prefix (a file name, no '/')"),
        );
    }
    k.interval(
        "publish.status_interval_s",
        p.status_interval_s,
        0.01,
        3600.0,
    );

    k.non_empty_path("state.directory", &c.state.directory);
    k.interval(
        "state.save_interval_s",
        c.state.save_interval_s,
        1.0,
        86400.0,
    );

    if let Some(f) = &c.calibration.file {
        k.non_empty_path("calibration.file", f);
    }

    if c.log.level.trim().is_empty() {
        k.fail("log.level", "must not be empty (e.g. \"info\")");
    } else if let Err(e) = tracing_subscriber::EnvFilter::builder().parse(&c.log.level) {
        k.fail(
            "log.level",
            format!("{:?} is not a RUST_LOG-style filter: {e}", c.log.level),
        );
    }
    k.0
}

/// Checks an iceoryx2 service-name prefix (`[publish] service_prefix` or
/// `--service-prefix`): non-empty, ASCII letters, digits, `-`, `_`, `.` and
/// `/`-separated non-empty segments, short enough that `{prefix}/control` is a
/// valid iceoryx2 service name.
pub fn validate_service_prefix(prefix: &str) -> Result<(), String> {
    if prefix.is_empty() {
        return Err("must not be empty".to_string());
    }
    if let Some(bad) = prefix
        .chars()
        .find(|&ch| !(ch.is_ascii_alphanumeric() || "-_./".contains(ch)))
    {
        return Err(format!(
            "{prefix:?} contains {bad:?}; use letters, digits, '-', '_', '.', '/'"
        ));
    }
    if prefix.split('/').any(str::is_empty) {
        return Err(format!(
            "{prefix:?} has an empty segment (leading, trailing or double '/')"
        ));
    }
    let longest = format!("{prefix}/heading");
    if longest.len() > ServiceName::max_len() || ServiceName::new(&longest).is_err() {
        return Err(format!(
            "{prefix:?} is too long for iceoryx2 service names ({} bytes at most with \"/heading\")",
            ServiceName::max_len()
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn keys(c: &Config) -> Vec<String> {
        validate(c).into_iter().map(|p| p.key).collect()
    }

    #[test]
    fn the_defaults_are_valid() {
        assert_eq!(validate(&Config::default()), vec![]);
    }

    #[test]
    fn spi_speed_above_10_mhz_is_refused() {
        let mut c = Config::default();
        c.device.spi_speed_hz = 10_000_000;
        assert!(keys(&c).is_empty());
        c.device.spi_speed_hz = 10_000_001;
        assert_eq!(keys(&c), ["device.spi_speed_hz"]);
    }

    #[test]
    fn every_listed_rate_is_accepted_and_others_are_not() {
        let mut c = Config::default();
        for odr in ODR_HZ {
            c.device.odr_hz = odr;
            assert!(keys(&c).is_empty(), "{odr}");
        }
        c.device.odr_hz = 96;
        assert_eq!(keys(&c), ["device.odr_hz"]);
    }

    #[test]
    fn a_gpio_with_the_mock_bus_is_a_combination_error() {
        let mut c = Config::default();
        c.device.drdy_gpio = Some(super::super::GpioLine {
            chip: "/dev/gpiochip0".into(),
            line: 4,
        });
        assert!(keys(&c).is_empty());
        c.device.bus = Bus::Mock;
        assert_eq!(keys(&c), ["device.drdy_gpio"]);
    }

    #[test]
    fn a_path_of_the_other_bus_is_refused() {
        let mut c = Config::default();
        c.device.path = Some("/dev/i2c-1".into());
        assert_eq!(keys(&c), ["device.path"]);
        c.device.bus = Bus::I2c;
        assert!(keys(&c).is_empty());
    }

    #[test]
    fn duplicate_cores_name_the_array_item() {
        let mut c = Config::default();
        c.acquire.cpu_affinity = vec![1, 2, 1, 5000];
        assert_eq!(
            keys(&c),
            ["acquire.cpu_affinity[2]", "acquire.cpu_affinity[3]"]
        );
    }

    #[test]
    fn service_prefixes_follow_the_rules() {
        for ok in ["l3gd20d", "robot1/gyro", "test-42_a.b"] {
            assert_eq!(validate_service_prefix(ok), Ok(()), "{ok}");
        }
        for bad in [
            "",
            "/l3gd20d",
            "a//b",
            "a/",
            "with space",
            "ü",
            &"x".repeat(250),
        ] {
            assert!(validate_service_prefix(bad).is_err(), "{bad:?}");
        }
    }

    #[test]
    fn a_bad_log_filter_is_refused() {
        let mut c = Config::default();
        c.log.level = "l3gd20d=loud".into();
        assert_eq!(keys(&c), ["log.level"]);
        c.log.level = "warn,l3gd20d::daemon=debug".into();
        assert!(keys(&c).is_empty());
    }

    #[test]
    fn pipeline_numbers_outside_their_ranges_are_refused() {
        let mut c = Config::default();
        c.pipeline.kalman.bias_drift_rw = f64::NAN;
        c.pipeline.startup_s = -5.0;
        c.pipeline.startup_timeout_s = -1.0;
        c.pipeline.hde.reference_deg = Some(f64::INFINITY);
        c.pipeline.fault.stuck_samples = 0;
        assert_eq!(
            keys(&c),
            [
                "pipeline.startup_s",
                "pipeline.startup_timeout_s",
                "pipeline.kalman.bias_drift_rw",
                "pipeline.fault.stuck_samples",
                "pipeline.hde.reference_deg",
            ]
        );
        let msg = &validate(&c)[0].message;
        assert_eq!(msg, "-5 is outside 0.5..=600 s");
    }

    #[test]
    fn every_pipeline_default_is_inside_its_range() {
        for (key, v, min, max, _) in pipeline_ranges(&PipelineConfig::default()) {
            assert!(
                (min..=max).contains(&v),
                "{key} = {v} outside {min}..={max}"
            );
        }
    }

    #[test]
    fn intervals_reject_nan_and_zero() {
        let mut c = Config::default();
        c.publish.status_interval_s = f64::NAN;
        c.state.save_interval_s = 0.0;
        assert_eq!(
            keys(&c),
            ["publish.status_interval_s", "state.save_interval_s"]
        );
    }
}
