//! The simulator: an L3GD20 on a robot (noise model, motion profiles), as a
//! signal source for the mock device and as a recording writer.
//!
//! - [`noise`]: one unit's error model ([`UnitParams`]) and its stochastic parts;
//! - [`profile`]: the true motion ([`Profile`]);
//! - [`source`]: [`SimSource`], the two together as a [`crate::signal::SignalSource`];
//! - here: [`SimSpec`] (everything a run depends on), [`simulate_records`]
//!   (the rows a recording would hold, with truth, without touching disk) and
//!   `l3gd20d simulate`.
//!
//! Rate noise: the datasheet's density (0.03 dps/sqrt(Hz)) in the gyro
//! (IEEE 952) convention DESIGN.md section 6 states: the angle random walk
//! is density x sqrt(t) (0.03 deg/sqrt(s): about 0.5 deg over the paper's
//! 270 s test), then through the chip's low-pass at the selected bandwidth
//! (first order; DC gain 1): about 0.25 dps per sample at 95 Hz / 25 Hz.
//! The 10 s start-up mean then carries about 0.0095 dps of noise, which
//! alone is ~2.5 deg (1 sigma) over the test's 260 s of turning.
//!
//! Time stamps are what a host reading the FIFO would write: the chip samples
//! at its real rate (nominal ODR times 1 + the unit's oscillator error), and
//! each FIFO batch of `fifo_batch` samples gets one stamping error (Gaussian,
//! `stamp_jitter_us`, clipped at 3 sigma) — so dt must come from `t_s`, never
//! from the nominal ODR.

pub mod noise;
pub mod profile;
pub mod source;

use std::fs::File;
use std::io::{self, BufWriter, IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;

pub use noise::UnitParams;
pub use profile::{Profile, ProfileKind, ProfileOptions, ProfilePoint};
pub use source::SimSource;

use crate::cli::usage;
use crate::recording::{Metadata, Record, RecordingWriter};
use crate::signal::{SignalSource, rate_to_counts, temp_to_raw};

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
    /// Left/right cycles of `seed-test` [default: 30].
    #[arg(long, value_name = "N")]
    pub cycles: Option<u32>,
    /// Rate ramp at each end of a turn, s.
    #[arg(long, value_name = "S", default_value_t = 0.15)]
    pub ramp_s: f64,
    /// Still window at the start (start-up calibration), s.
    #[arg(long, value_name = "S", default_value_t = 10.0)]
    pub still_s: f64,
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

/// Everything one simulated run depends on.
#[derive(Clone, Debug, PartialEq)]
pub struct SimSpec {
    pub kind: ProfileKind,
    pub options: ProfileOptions,
    pub unit: UnitParams,
    /// How the unit was chosen: its seed, `typical` or `ideal` (metadata).
    pub unit_label: String,
    pub seed: u64,
    /// Nominal ODR, Hz.
    pub odr_hz: f64,
    pub fs_dps: u32,
    pub bandwidth_hz: f64,
    /// Rocking level while the motors run, dps rms per axis.
    pub vibration_dps: f64,
    pub noise: bool,
    /// Ambient temperature; drawn from the seed when `None`.
    pub ambient_c: Option<f64>,
    pub stamp_jitter_us: f64,
    pub fifo_batch: u32,
}

/// Nominal ODRs of the L3GD20 and the datasheet's low-pass cut-offs for each.
pub const ODR_BANDWIDTHS: [(u32, [f64; 4]); 4] = [
    (95, [12.5, 25.0, 25.0, 25.0]),
    (190, [12.5, 25.0, 50.0, 70.0]),
    (380, [20.0, 25.0, 50.0, 100.0]),
    (760, [30.0, 35.0, 50.0, 100.0]),
];

/// Sensitivity at a full scale, dps per count.
pub fn sensitivity_dps(fs_dps: u32) -> Option<f64> {
    match fs_dps {
        250 => Some(8.75e-3),
        500 => Some(17.5e-3),
        2000 => Some(70e-3),
        _ => None,
    }
}

fn default_bandwidth(odr: u32) -> f64 {
    match odr {
        95 => 25.0,
        190 => 50.0,
        _ => 100.0,
    }
}

impl SimSpec {
    /// A run with every default: 95 Hz, 250 dps, robot vibration, unit seed 1.
    pub fn new(kind: ProfileKind, seed: u64) -> Self {
        SimSpec {
            kind,
            options: ProfileOptions::default(),
            unit: UnitParams::draw(1),
            unit_label: "1".into(),
            seed,
            odr_hz: 95.0,
            fs_dps: 250,
            bandwidth_hz: 25.0,
            vibration_dps: noise::ROBOT_VIBRATION_DPS,
            noise: true,
            ambient_c: None,
            stamp_jitter_us: 30.0,
            fifo_batch: 10,
        }
    }

    /// The same run with a drawn unit.
    pub fn with_unit_seed(mut self, unit_seed: u64) -> Self {
        self.unit = UnitParams::draw(unit_seed);
        self.unit_label = unit_seed.to_string();
        self
    }

    /// Validates the flags into a spec; a bad value is a usage error naming
    /// the flag.
    pub fn from_args(a: &SimulateArgs) -> anyhow::Result<Self> {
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

    /// The chip's real output data rate, Hz.
    pub fn real_odr_hz(&self) -> f64 {
        self.unit.real_odr_hz(self.odr_hz)
    }

    /// Sensitivity at the spec's full scale, dps per count.
    pub fn sensitivity_dps(&self) -> f64 {
        sensitivity_dps(self.fs_dps).unwrap_or(8.75e-3)
    }

    pub fn build_profile(&self) -> Profile {
        Profile::build(self.kind, &self.options, self.seed)
    }

    /// Number of rows a recording of the whole profile holds: every sample
    /// the chip takes in [0, duration).
    pub fn row_count(&self, duration_s: f64) -> u64 {
        (duration_s * self.real_odr_hz()).ceil().max(1.0) as u64
    }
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

/// The rows of a simulated recording, with truth, in order. Made by
/// [`simulate_records`].
pub struct SimRecords {
    source: SimSource,
    spec: SimSpec,
    meta: Metadata,
    k: u64,
    n: u64,
    period_s: f64,
    sens: f64,
    stamp: rand_pcg::Pcg64,
    batch_offset_s: f64,
    first_offset_s: f64,
    last_ns: Option<u64>,
}

impl SimRecords {
    /// The recording's metadata (format v1 keys plus every simulated parameter).
    pub fn metadata(&self) -> &Metadata {
        &self.meta
    }

    /// Total number of rows.
    pub fn len(&self) -> u64 {
        self.n
    }

    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// The source (for its profile and the run's drawn values).
    pub fn source(&self) -> &SimSource {
        &self.source
    }

    pub fn spec(&self) -> &SimSpec {
        &self.spec
    }

    /// The next row with `t_s` in integer nanoseconds (what the file holds).
    pub fn next_ns(&mut self) -> Option<(u64, [i16; 3], i8, f64)> {
        if self.k >= self.n {
            return None;
        }
        let k = self.k;
        self.k += 1;
        if k.is_multiple_of(u64::from(self.spec.fifo_batch)) && self.spec.noise {
            let sd = self.spec.stamp_jitter_us * 1e-6;
            self.batch_offset_s = (sd * noise::gauss(&mut self.stamp)).clamp(-3.0 * sd, 3.0 * sd);
            if k == 0 {
                self.first_offset_s = self.batch_offset_s;
            }
        }
        let t_real = k as f64 * self.period_s;
        let s = self.source.sample(t_real);
        let raw = s.rate_dps.map(|r| rate_to_counts(r, self.sens));
        let t_host = (t_real + self.batch_offset_s - self.first_offset_s).max(0.0);
        let mut t_ns = (t_host * 1e9).round() as u64;
        if let Some(p) = self.last_ns {
            t_ns = t_ns.max(p + 1);
        }
        self.last_ns = Some(t_ns);
        Some((t_ns, raw, temp_to_raw(s.temp_c), s.truth_heading_deg))
    }
}

impl Iterator for SimRecords {
    type Item = Record;
    fn next(&mut self) -> Option<Record> {
        self.next_ns().map(|(t_ns, raw, temp_raw, truth)| Record {
            // Bit-identical to parsing the 9-decimal t_s of the file.
            t_s: t_ns as f64 / 1e9,
            raw,
            temp_raw,
            truth_heading_deg: Some(truth),
        })
    }
}

/// The recording a spec describes, row by row, without touching disk.
pub fn simulate_records(spec: &SimSpec) -> SimRecords {
    let source = SimSource::new(spec);
    let duration = source.profile().duration_s;
    let n = spec.row_count(duration);
    let meta = metadata(spec, &source);
    SimRecords {
        n,
        period_s: 1.0 / spec.real_odr_hz(),
        sens: spec.sensitivity_dps(),
        stamp: noise::rng(spec.seed, noise::Stream::Stamp),
        batch_offset_s: 0.0,
        first_offset_s: 0.0,
        last_ns: None,
        k: 0,
        meta,
        source,
        spec: spec.clone(),
    }
}

fn metadata(spec: &SimSpec, src: &SimSource) -> Metadata {
    let p = src.profile();
    let o = &spec.options;
    let mut m = Metadata::default();
    m.set("odr_hz", spec.odr_hz);
    m.set("fs_dps", spec.fs_dps);
    m.set("bandwidth_hz", spec.bandwidth_hz);
    m.set("device", "simulated-l3gd20");
    m.set("source", "l3gd20d simulate");
    m.set("profile", spec.kind.name());
    m.set("seed", spec.seed);
    m.set("unit_seed", &spec.unit_label);
    m.set("duration_s", format!("{:.6}", p.duration_s));
    if matches!(
        spec.kind,
        ProfileKind::Spin | ProfileKind::SeedTest | ProfileKind::Static
    ) {
        m.set("expected_net_rotation_deg", p.net_rotation_deg());
    }
    match spec.kind {
        ProfileKind::SeedTest => {
            m.set("cycles", o.cycles);
            m.set("turn_rate_dps", o.turn_rate_dps);
        }
        ProfileKind::Spin => {
            m.set("turns", o.turns);
            m.set("turn_rate_dps", o.turn_rate_dps);
        }
        ProfileKind::Room => {
            m.set("minutes", o.minutes);
            m.set("speed_mps", o.speed_mps);
            m.set("turn_rate_dps", o.turn_rate_dps);
        }
        ProfileKind::Static => m.set("minutes", o.minutes),
    }
    if spec.kind != ProfileKind::Static {
        m.set("ramp_s", o.ramp_s);
    }
    m.set("still_s", o.still_s);
    if !o.bumps_s.is_empty() {
        let b: Vec<String> = o.bumps_s.iter().map(|b| b.to_string()).collect();
        m.set("bump_at_s", b.join(","));
        m.set("bump_deg", o.bump_deg);
    }
    m.set("sim_real_odr_hz", format!("{:.6}", spec.real_odr_hz()));
    m.set("sim_vibration_dps", spec.vibration_dps);
    m.set("sim_noise", spec.noise);
    m.set("sim_ambient_c", format!("{:.3}", src.ambient_c()));
    let t = src.turn_on_dps();
    m.set(
        "sim_turn_on_dps",
        format!("{:.6},{:.6},{:.6}", t[0], t[1], t[2]),
    );
    m.set("sim_stamp_jitter_us", spec.stamp_jitter_us);
    m.set("sim_fifo_batch", spec.fifo_batch);
    for (k, v) in spec.unit.metadata_pairs() {
        m.set(&k, v);
    }
    m.set(
        "note",
        "simulated; sim_* keys are the simulator's truth, not for the pipeline or calibrate",
    );
    m
}

/// Writes the whole recording of a spec; `progress(done, total)` is called
/// every few thousand rows. Returns the number of rows.
pub fn write_recording<W: Write>(
    spec: &SimSpec,
    out: W,
    mut progress: impl FnMut(u64, u64),
) -> io::Result<u64> {
    let mut rows = simulate_records(spec);
    let total = rows.len();
    let mut w = RecordingWriter::new(out, rows.metadata(), true)?;
    let mut done = 0u64;
    while let Some((t_ns, raw, temp, truth)) = rows.next_ns() {
        w.write_ns(t_ns, raw, temp, Some(truth))?;
        done += 1;
        if done.is_multiple_of(8192) {
            progress(done, total);
        }
    }
    progress(done, total);
    w.finish()?;
    Ok(done)
}

pub fn cmd_simulate(args: SimulateArgs) -> anyhow::Result<ExitCode> {
    let spec = SimSpec::from_args(&args)?;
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
        write_atomically(&args.output, |f| write_recording(&spec, f, show))?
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

/// Writes `path` through `path.tmp` and renames it into place, so an error
/// never leaves a partial file under the requested name.
fn write_atomically<T>(
    path: &Path,
    body: impl FnOnce(&mut BufWriter<File>) -> io::Result<T>,
) -> anyhow::Result<T> {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = PathBuf::from(tmp);
    let file =
        File::create(&tmp).with_context(|| format!("simulate: creating {}", tmp.display()))?;
    let mut w = BufWriter::with_capacity(1 << 16, file);
    let result = body(&mut w).and_then(|v| w.flush().map(|_| v));
    let v = match result {
        Ok(v) => v,
        Err(e) => {
            drop(w);
            let _ = std::fs::remove_file(&tmp);
            return Err(e).with_context(|| format!("simulate: writing {}", tmp.display()));
        }
    };
    drop(w);
    std::fs::rename(&tmp, path)
        .with_context(|| format!("simulate: renaming {} to {}", tmp.display(), path.display()))?;
    Ok(v)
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
        SimSpec::from_args(&w.a)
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
            assert!(crate::cli::is_usage_error(&e), "{args:?}");
            assert!(format!("{e:#}").contains(flag), "{args:?}: {e:#}");
        }
    }

    #[test]
    fn records_carry_truth_and_times_that_parse_back_bit_identically() {
        let mut s = SimSpec::new(ProfileKind::Spin, 2);
        s.options.turns = 1;
        let mut rows = simulate_records(&s);
        let mut n = 0;
        while let Some((t_ns, ..)) = rows.next_ns() {
            let text = format!("{}.{:09}", t_ns / 1_000_000_000, t_ns % 1_000_000_000);
            assert_eq!(
                text.parse::<f64>().unwrap().to_bits(),
                (t_ns as f64 / 1e9).to_bits()
            );
            n += 1;
        }
        assert_eq!(n, s.row_count(s.build_profile().duration_s));
        let last = simulate_records(&s).last().unwrap();
        assert!((last.truth_heading_deg.unwrap() - 360.0).abs() < 1e-9);
    }
}
