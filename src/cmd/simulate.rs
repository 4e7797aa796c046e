//! `l3gd20d simulate`: the flags of a simulated run, checked into a
//! [`SimSpec`], and the recording written to a file or stdout.

use std::io::{self, BufWriter, IsTerminal};
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;

use super::usage;
use crate::recording::sensitivity_dps;
use crate::sim::noise::{self, UnitParams};
use crate::sim::profile::{self, ProfileKind};
use crate::sim::{Mounting, ODR_BANDWIDTHS, SimSpec, default_bandwidth, write_recording};

/// `l3gd20d simulate PROFILE --output FILE [--seed N] [--minutes M] [--odr HZ] ...`
///
/// Unit parameters not given as flags are drawn from `--unit-seed`.
#[derive(Debug, Clone, clap::Args)]
#[command(allow_negative_numbers = true)]
pub struct SimulateArgs {
    /// seed-test | room | static | spin
    pub profile: String,
    /// Output recording (`-` for stdout).
    #[arg(long, short, value_name = "FILE")]
    pub output: PathBuf,
    /// Seed of the noise realisation (and of the room's path, the ambient
    /// temperature and the power-up offset change).
    #[arg(long, allow_negative_numbers = true, default_value_t = 1)]
    pub seed: u64,
    /// Seed of the simulated unit (its offsets, coefficients, tilt, ...) [default: 1].
    #[arg(
        long,
        allow_negative_numbers = true,
        value_name = "N",
        conflicts_with = "unit"
    )]
    pub unit_seed: Option<u64>,
    /// A fixed unit instead of a drawn one: typical | ideal.
    #[arg(long, allow_negative_numbers = true, value_name = "typical|ideal")]
    pub unit: Option<String>,
    /// Length of `room` and `static` [default: 30].
    #[arg(long, allow_negative_numbers = true, value_name = "M")]
    pub minutes: Option<f64>,
    /// Nominal output data rate: 95 | 190 | 380 | 760.
    #[arg(
        long,
        allow_negative_numbers = true,
        value_name = "HZ",
        default_value_t = 95
    )]
    pub odr: u32,
    /// The chip's low-pass cut-off, one of the datasheet's for the ODR
    /// (95: 12.5 25; 190: 12.5 25 50 70; 380: 20 25 50 100; 760: 30 35 50 100)
    /// [default: 25 / 50 / 100 / 100].
    #[arg(long, allow_negative_numbers = true, value_name = "HZ")]
    pub bandwidth_hz: Option<f64>,
    /// Full scale: 250 | 500 | 2000.
    #[arg(
        long,
        allow_negative_numbers = true,
        value_name = "DPS",
        default_value_t = 250
    )]
    pub fs: u32,
    /// Rocking while the motors run: turntable | robot | a level in dps rms per axis.
    #[arg(
        long,
        allow_negative_numbers = true,
        value_name = "turntable|robot|DPS",
        default_value = "robot"
    )]
    pub vibration: String,
    /// The fan and brushes run through the pauses and idle stops between the
    /// first and the last motion (vibration and the motors' part of the
    /// motion bias go on while the yaw rate is zero): auto = on for the
    /// robot, off for the turntable.
    #[arg(long, value_name = "auto|on|off", default_value = "auto")]
    pub fan: String,
    #[command(flatten)]
    pub model: Box<ModelFlags>,
    /// Host time-stamping error per FIFO batch (1 sigma), microseconds.
    #[arg(
        long,
        allow_negative_numbers = true,
        value_name = "US",
        default_value_t = 30.0
    )]
    pub stamp_jitter_us: f64,
    /// Samples per FIFO batch (watermark), 1-32.
    #[arg(
        long,
        allow_negative_numbers = true,
        value_name = "N",
        default_value_t = 10
    )]
    pub fifo_batch: u32,
    #[command(flatten)]
    pub motion: Box<MotionFlags>,
    /// No random noise: white noise, bias walk, power-up change, vibration z
    /// noise and stamping jitter off (vibration itself is motion: see --vibration).
    #[arg(long)]
    pub no_noise: bool,
}

/// Overrides of the drawn unit's parameters (`simulate` flags).
#[derive(Debug, Clone, Default, clap::Args)]
#[command(allow_negative_numbers = true)]
pub struct ModelFlags {
    /// Tilt of the sensor's z axis from vertical, degrees.
    #[arg(long, value_name = "DEG")]
    pub tilt_deg: Option<f64>,
    /// Direction of the tilt in the body frame, degrees.
    #[arg(long, value_name = "DEG")]
    pub tilt_azimuth_deg: Option<f64>,
    /// Scale error of every axis, percent.
    #[arg(long, value_name = "PCT")]
    pub scale_error_pct: Option<f64>,
    /// Rate noise density of every axis, dps/sqrt(Hz).
    #[arg(long, value_name = "DPS_RTHZ")]
    pub noise_density: Option<f64>,
    /// Bias instability (Gauss-Markov sigma) of every axis, dps.
    #[arg(long, value_name = "DPS")]
    pub bias_instability: Option<f64>,
    /// Gauss-Markov correlation time, s.
    #[arg(long, value_name = "S")]
    pub bias_tau_s: Option<f64>,
    /// Zero-rate level of z at 25 degC, dps.
    #[arg(long, value_name = "DPS")]
    pub zero_rate_dps: Option<f64>,
    /// Magnitude of the linear zero-rate change with temperature on every axis
    /// (each axis keeps its drawn sign), dps/degC.
    #[arg(long, value_name = "DPS_PER_C")]
    pub temp_coeff: Option<f64>,
    /// Warm-up after power-up, degC.
    #[arg(long, value_name = "DEGC")]
    pub warmup_degc: Option<f64>,
    /// Warm-up time constant, s.
    #[arg(long, value_name = "S")]
    pub warmup_tau_s: Option<f64>,
    /// Ambient temperature, degC [default: drawn from --seed, 19-27].
    #[arg(long, value_name = "DEGC")]
    pub ambient_c: Option<f64>,
    /// Vibration rectification: z shift at the robot's vibration level, dps.
    #[arg(long, value_name = "DPS")]
    pub rectification_dps: Option<f64>,
    /// z shift while the motors run, whatever the vibration, dps.
    #[arg(long, value_name = "DPS")]
    pub rectification_offset_dps: Option<f64>,
    /// Real ODR error against nominal, percent.
    #[arg(long, value_name = "PCT")]
    pub odr_error_pct: Option<f64>,
    /// Broadband noise the vibration puts on the z output (not a rotation),
    /// as a ratio of the silent axes' rocking [default: drawn, 0.01-0.05].
    #[arg(long, value_name = "RATIO")]
    pub vibration_z_noise: Option<f64>,
}

/// Profile options (`simulate` flags).
#[derive(Debug, Clone, clap::Args)]
#[command(allow_negative_numbers = true)]
pub struct MotionFlags {
    /// Peak turn rate (seed-test, spin; the fastest turn of room), dps.
    #[arg(long, value_name = "DPS", default_value_t = 90.0)]
    pub turn_rate_dps: f64,
    /// Full turns of `spin`, negative for clockwise [default: 10].
    #[arg(long, value_name = "N")]
    pub turns: Option<i32>,
    /// `spin` turns back as far after a 0.35 s pause: one run from which
    /// `calibrate` separates the z scale from the bias in motion.
    #[arg(long)]
    pub both_ways: bool,
    /// Left/right cycles of `seed-test` [default: 30].
    #[arg(long, value_name = "N")]
    pub cycles: Option<u32>,
    /// Rate ramp at each end of a turn, s.
    #[arg(long, value_name = "S", default_value_t = 0.15)]
    pub ramp_s: f64,
    /// Still window at the start (start-up calibration), s.
    #[arg(long, value_name = "S", default_value_t = 10.0)]
    pub still_s: f64,
    /// Boot while moving: no still start, in motion at the first sample
    /// (seed-test and spin: the first turn at full rate from the first sample).
    #[arg(long)]
    pub moving_start: bool,
    /// Still time at the end of `spin`, s.
    #[arg(long, value_name = "S", default_value_t = 10.0)]
    pub end_still_s: f64,
    /// Driving speed of `room`, m/s [default: 0.25].
    #[arg(long, value_name = "MPS")]
    pub speed_mps: Option<f64>,
    /// A bump (short jolt leaving a small real rotation) at this time, s; repeatable.
    #[arg(long, value_name = "S")]
    pub bump_at: Vec<f64>,
    /// Net yaw each bump leaves, degrees.
    #[arg(
        long,
        value_name = "DEG",
        default_value_t = 3.0,
        allow_hyphen_values = true
    )]
    pub bump_deg: f64,
}

/// Validates the flags into a spec; a bad value is a usage error naming the
/// flag.
pub fn spec_from_args(a: &SimulateArgs) -> anyhow::Result<SimSpec> {
    let kind: ProfileKind = a
        .profile
        .parse()
        .map_err(|e: String| usage(anyhow::anyhow!("{e}")))?;
    let mut s = SimSpec::new(kind, a.seed);

    let (unit, label) = match (&a.unit, a.unit_seed) {
        (Some(u), _) if u == "typical" => (UnitParams::typical(), "typical".to_string()),
        (Some(u), _) if u == "ideal" => (UnitParams::ideal(), "ideal".to_string()),
        (Some(u), _) => {
            return Err(bad("--unit", format!("{u:?} (expected typical or ideal)")));
        }
        (None, seed) => {
            let seed = seed.unwrap_or(1);
            (UnitParams::draw(seed), seed.to_string())
        }
    };
    s.unit = unit;
    s.unit_label = label;

    let bws = ODR_BANDWIDTHS
        .iter()
        .find(|(o, _)| *o == a.odr)
        .map(|(_, b)| b)
        .ok_or_else(|| bad("--odr", format!("{} (expected 95, 190, 380 or 760)", a.odr)))?;
    s.odr_hz = f64::from(a.odr);
    s.bandwidth_hz = match a.bandwidth_hz {
        None => default_bandwidth(a.odr),
        Some(b) if bws.contains(&b) => b,
        Some(b) => {
            return Err(bad(
                "--bandwidth-hz",
                format!("{b} (at --odr {} the chip offers {bws:?})", a.odr),
            ));
        }
    };
    if sensitivity_dps(a.fs).is_none() {
        return Err(bad("--fs", format!("{} (expected 250, 500 or 2000)", a.fs)));
    }
    s.fs_dps = a.fs;
    if a.vibration == "turntable" {
        s.on_turntable();
    }
    s.fan_through_pauses = match a.fan.as_str() {
        "auto" => s.mounting == Mounting::Robot,
        "on" => true,
        "off" => false,
        v => return Err(bad("--fan", format!("{v:?} (expected auto, on or off)"))),
    };
    s.vibration_dps = match a.vibration.as_str() {
        "robot" => noise::ROBOT_VIBRATION_DPS,
        "turntable" => noise::TURNTABLE_VIBRATION_DPS,
        v => match v.parse::<f64>() {
            Ok(x) if x.is_finite() && (0.0..=100.0).contains(&x) => x,
            _ => {
                return Err(bad(
                    "--vibration",
                    format!("{v:?} (expected turntable, robot or a level 0-100 dps)"),
                ));
            }
        },
    };
    s.noise = !a.no_noise;
    s.stamp_jitter_us = range("--stamp-jitter-us", a.stamp_jitter_us, 0.0, 100.0)?;
    if !(1..=32).contains(&a.fifo_batch) {
        return Err(bad(
            "--fifo-batch",
            format!("{} (expected 1-32)", a.fifo_batch),
        ));
    }
    s.fifo_batch = a.fifo_batch;
    s.ambient_c = opt_range("--ambient-c", a.model.ambient_c, -40.0, 85.0)?;

    // Unit overrides.
    let u = &mut s.unit;
    if let Some(t) = opt_range("--tilt-deg", a.model.tilt_deg, 0.0, 30.0)? {
        u.tilt_deg = t;
    }
    if let Some(t) = opt_range(
        "--tilt-azimuth-deg",
        a.model.tilt_azimuth_deg,
        -360.0,
        360.0,
    )? {
        u.tilt_azimuth_deg = t;
    }
    if let Some(p) = opt_range("--scale-error-pct", a.model.scale_error_pct, -20.0, 20.0)? {
        u.scale_error = [p / 100.0; 3];
    }
    if let Some(d) = opt_range("--noise-density", a.model.noise_density, 0.0, 10.0)? {
        u.noise_density = [d; 3];
    }
    if let Some(b) = opt_range("--bias-instability", a.model.bias_instability, 0.0, 10.0)? {
        u.bias_instability_dps = [b; 3];
    }
    if let Some(t) = opt_range("--bias-tau-s", a.model.bias_tau_s, 0.01, 1e6)? {
        u.bias_tau_s = [t; 3];
    }
    if let Some(z) = opt_range("--zero-rate-dps", a.model.zero_rate_dps, -100.0, 100.0)? {
        u.offset_dps[2] = z;
    }
    if let Some(c) = opt_range("--temp-coeff", a.model.temp_coeff, 0.0, 1.0)? {
        for k in &mut u.temp_coeff_dps_per_c {
            *k = if *k < 0.0 { -c } else { c };
        }
    }
    if let Some(w) = opt_range("--warmup-degc", a.model.warmup_degc, 0.0, 50.0)? {
        u.warmup_degc = w;
    }
    if let Some(t) = opt_range("--warmup-tau-s", a.model.warmup_tau_s, 0.1, 1e6)? {
        u.warmup_tau_s = t;
    }
    if let Some(r) = opt_range(
        "--rectification-dps",
        a.model.rectification_dps,
        -20.0,
        20.0,
    )? {
        u.rectification_z_dps = r;
    }
    if let Some(r) = opt_range(
        "--rectification-offset-dps",
        a.model.rectification_offset_dps,
        -20.0,
        20.0,
    )? {
        u.rectification_offset_dps = r;
    }
    if let Some(e) = opt_range("--odr-error-pct", a.model.odr_error_pct, -10.0, 10.0)? {
        u.odr_error_pct = e;
    }
    if let Some(r) = opt_range("--vibration-z-noise", a.model.vibration_z_noise, 0.0, 1.0)? {
        u.vibration_z_noise_ratio = r;
    }

    // Profile options, each only where it applies.
    let o = &mut s.options;
    let only = |flag: &str, given: bool, ok: bool, which: &str| {
        if given && !ok {
            Err(bad(
                flag,
                format!("does not apply to {} (only to {which})", kind.name()),
            ))
        } else {
            Ok(())
        }
    };
    use ProfileKind::*;
    only(
        "--minutes",
        a.minutes.is_some(),
        matches!(kind, Room | Static),
        "room and static",
    )?;
    only("--turns", a.motion.turns.is_some(), kind == Spin, "spin")?;
    only("--both-ways", a.motion.both_ways, kind == Spin, "spin")?;
    o.both_ways = a.motion.both_ways;
    only(
        "--cycles",
        a.motion.cycles.is_some(),
        kind == SeedTest,
        "seed-test",
    )?;
    only(
        "--speed-mps",
        a.motion.speed_mps.is_some(),
        kind == Room,
        "room",
    )?;
    if let Some(m) = opt_range("--minutes", a.minutes, 1e-3, 24.0 * 60.0)? {
        o.minutes = m;
    }
    if let Some(t) = a.motion.turns {
        if t.unsigned_abs() > 10_000 {
            return Err(bad("--turns", format!("{t} (expected -10000..10000)")));
        }
        o.turns = t;
    }
    if let Some(c) = a.motion.cycles {
        if c > 10_000 {
            return Err(bad("--cycles", format!("{c} (expected 0-10000)")));
        }
        o.cycles = c;
    }
    if let Some(v) = opt_range("--speed-mps", a.motion.speed_mps, 0.01, 5.0)? {
        o.speed_mps = v;
    }
    let fs = f64::from(a.fs);
    o.turn_rate_dps = range("--turn-rate-dps", a.motion.turn_rate_dps, 0.1, 2.0 * fs)?;
    o.ramp_s = range("--ramp-s", a.motion.ramp_s, 0.0, 10.0)?;
    o.still_s = range("--still-s", a.motion.still_s, 0.0, 3600.0)?;
    o.end_still_s = range("--end-still-s", a.motion.end_still_s, 0.0, 3600.0)?;
    o.moving_start = a.motion.moving_start;
    o.bump_deg = range("--bump-deg", a.motion.bump_deg, -90.0, 90.0)?;
    o.bumps_s = a.motion.bump_at.clone();
    let duration = s.build_profile().duration_s;
    for &b in &a.motion.bump_at {
        if !b.is_finite() || b < 0.0 || b + profile::BUMP_S > duration {
            return Err(bad(
                "--bump-at",
                format!(
                    "{b} (expected a time in 0..{:.3} s)",
                    duration - profile::BUMP_S
                ),
            ));
        }
    }
    Ok(s)
}

fn bad(flag: &str, what: String) -> anyhow::Error {
    usage(anyhow::anyhow!("simulate: invalid {flag}: {what}"))
}

fn range(flag: &str, v: f64, lo: f64, hi: f64) -> anyhow::Result<f64> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(v)
    } else {
        Err(bad(flag, format!("{v} (expected {lo} to {hi})")))
    }
}

fn opt_range(flag: &str, v: Option<f64>, lo: f64, hi: f64) -> anyhow::Result<Option<f64>> {
    v.map(|x| range(flag, x, lo, hi)).transpose()
}

pub fn run(args: SimulateArgs) -> anyhow::Result<ExitCode> {
    let spec = spec_from_args(&args)?;
    let tty = io::stderr().is_terminal();
    let show = |done: u64, total: u64| {
        if tty {
            eprint!(
                "\rsimulate: {done}/{total} rows ({}%)",
                done * 100 / total.max(1)
            );
        }
    };
    let duration = spec.build_profile().duration_s;
    let rows = if args.output.as_os_str() == "-" {
        let stdout = io::stdout();
        write_recording(
            &spec,
            BufWriter::with_capacity(1 << 16, stdout.lock()),
            show,
        )
        .context("simulate: writing to stdout")?
    } else {
        crate::atomic::write_file(&args.output, |w| write_recording(&spec, w, show))
            .context("simulate")?
    };
    if tty {
        eprintln!();
    }
    eprintln!(
        "simulate: {rows} rows, {duration:.3} s at {:.4} Hz ({} profile, seed {}, unit {}) -> {}",
        spec.real_odr_hz(),
        spec.kind.name(),
        spec.seed,
        spec.unit_label,
        args.output.display()
    );
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Wrap {
        #[command(flatten)]
        a: SimulateArgs,
    }

    fn spec(args: &[&str]) -> anyhow::Result<SimSpec> {
        let w = Wrap::try_parse_from(std::iter::once("simulate").chain(args.iter().copied()))
            .expect("clap accepts the flags");
        spec_from_args(&w.a)
    }

    #[test]
    fn flag_defaults_are_the_library_defaults() {
        assert_eq!(
            spec(&["static", "-o", "x"]).unwrap(),
            SimSpec::new(ProfileKind::Static, 1)
        );
        assert_eq!(
            spec(&["seed-test", "-o", "x", "--seed", "9"]).unwrap(),
            SimSpec::new(ProfileKind::SeedTest, 9)
        );
    }

    #[test]
    fn flags_override_the_drawn_unit_and_keep_the_rest() {
        let s = spec(&[
            "spin",
            "-o",
            "x",
            "--unit-seed",
            "5",
            "--tilt-deg",
            "2",
            "--temp-coeff",
            "0.03",
            "--scale-error-pct",
            "-1",
            "--odr",
            "380",
            "--fs",
            "2000",
            "--vibration",
            "turntable",
            "--turns",
            "-3",
        ])
        .unwrap();
        let drawn = UnitParams::draw(5);
        assert_eq!(s.unit.tilt_deg, 2.0);
        assert_eq!(s.unit.tilt_azimuth_deg, drawn.tilt_azimuth_deg);
        for i in 0..3 {
            assert_eq!(s.unit.temp_coeff_dps_per_c[i].abs(), 0.03);
            assert_eq!(
                s.unit.temp_coeff_dps_per_c[i].signum(),
                drawn.temp_coeff_dps_per_c[i].signum()
            );
        }
        assert_eq!(s.unit.scale_error, [-0.01; 3]);
        assert_eq!(s.unit.offset_dps, drawn.offset_dps);
        assert_eq!((s.odr_hz, s.bandwidth_hz, s.fs_dps), (380.0, 100.0, 2000));
        assert_eq!(s.vibration_dps, noise::TURNTABLE_VIBRATION_DPS);
        assert_eq!(s.mounting, Mounting::Turntable);
        assert!(!s.fan_through_pauses);
        assert_eq!(s.options.turns, -3);
        assert_eq!(s.build_profile().net_rotation_deg(), -1080.0);
    }

    #[test]
    fn bad_values_are_usage_errors_naming_the_flag() {
        for (args, flag) in [
            (vec!["static", "-o", "x", "--odr", "800"], "--odr"),
            (
                vec!["static", "-o", "x", "--warmup-tau-s", "0"],
                "--warmup-tau-s",
            ),
            (
                vec!["spin", "-o", "x", "--turn-rate-dps", "inf"],
                "--turn-rate-dps",
            ),
            (vec!["room", "-o", "x", "--speed-mps", "0"], "--speed-mps"),
            (
                vec!["static", "-o", "x", "--stamp-jitter-us", "500"],
                "--stamp-jitter-us",
            ),
        ] {
            let e = spec(&args).unwrap_err();
            assert!(super::super::is_usage_error(&e), "{args:?}");
            assert!(format!("{e:#}").contains(flag), "{args:?}: {e:#}");
        }
    }
}
