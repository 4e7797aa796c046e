//! The simulator: an L3GD20 on a robot (noise model, motion profiles), as a
//! signal source for the mock device and as a recording writer.
//!
//! - [`noise`]: one unit's error model ([`UnitParams`]) and its stochastic parts;
//! - [`profile`]: the true motion ([`Profile`]);
//! - [`source`]: [`SimSource`], the two together as a [`crate::signal::SignalSource`];
//! - here: [`SimSpec`] (everything a run depends on), [`simulate_records`]
//!   (the rows a recording would hold, with truth, without touching disk) and
//!   [`write_recording`].
//!
//! Rate noise: the datasheet's density (0.03 dps/sqrt(Hz)) in the gyro
//! (IEEE 952) convention docs/architecture.md section 6 states: the angle random walk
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

use std::io::{self, Write};

pub use noise::UnitParams;
pub use profile::{Profile, ProfileKind, ProfileOptions, ProfilePoint};
pub use source::SimSource;

use crate::recording::{Metadata, Record, RecordingWriter, sensitivity_dps};
use crate::signal::{SignalSource, rate_to_counts, temp_to_raw};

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
    /// What the gyro is mounted on: the robot's motion bias applies only
    /// on the robot.
    pub mounting: Mounting,
    /// The fan and brushes run from the first motion to the last, through
    /// the pauses and idle stops in between (a cleaning robot): the
    /// vibration, at [`noise::FAN_VIBRATION_SHARE`] of the driving level, and
    /// the motors' part of the motion bias do not stop when the yaw rate
    /// does. Off on the turntable.
    pub fan_through_pauses: bool,
    pub noise: bool,
    /// Ambient temperature; drawn from the seed when `None`.
    pub ambient_c: Option<f64>,
    pub stamp_jitter_us: f64,
    pub fifo_batch: u32,
}

/// What the gyro is mounted on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mounting {
    /// A wheeled robot: vibration from the drive (and the fan), and the
    /// unit's motion bias while the motors run.
    Robot,
    /// A lab turntable: the paper's turntable showed a motion bias close to
    /// the still bias, so the motors' part of the shift is off there and
    /// the vibration part is negligible at its low vibration.
    Turntable,
}

impl Mounting {
    pub fn name(self) -> &'static str {
        match self {
            Mounting::Robot => "robot",
            Mounting::Turntable => "turntable",
        }
    }
}

/// Nominal ODRs of the L3GD20 and the datasheet's low-pass cut-offs for each.
pub const ODR_BANDWIDTHS: [(u32, [f64; 4]); 4] = [
    (95, [12.5, 25.0, 25.0, 25.0]),
    (190, [12.5, 25.0, 50.0, 70.0]),
    (380, [20.0, 25.0, 50.0, 100.0]),
    (760, [30.0, 35.0, 50.0, 100.0]),
];

/// The low-pass cut-off a run uses when none is asked for.
pub fn default_bandwidth(odr: u32) -> f64 {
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
            mounting: Mounting::Robot,
            fan_through_pauses: true,
            noise: true,
            ambient_c: None,
            stamp_jitter_us: 30.0,
            fifo_batch: 10,
        }
    }

    /// The gyro on a lab turntable: its low vibration, no motor coupling,
    /// no fan.
    pub fn on_turntable(&mut self) {
        self.vibration_dps = noise::TURNTABLE_VIBRATION_DPS;
        self.mounting = Mounting::Turntable;
        self.fan_through_pauses = false;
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
    if o.moving_start {
        m.set("moving_start", "true");
    } else {
        m.set("still_s", o.still_s);
    }
    if spec.kind == ProfileKind::Spin && o.end_still_s != 10.0 {
        m.set("end_still_s", o.end_still_s);
    }
    if !o.bumps_s.is_empty() {
        let b: Vec<String> = o.bumps_s.iter().map(|b| b.to_string()).collect();
        m.set("bump_at_s", b.join(","));
        m.set("bump_deg", o.bump_deg);
    }
    m.set("sim_real_odr_hz", format!("{:.6}", spec.real_odr_hz()));
    m.set("sim_vibration_dps", spec.vibration_dps);
    m.set("sim_mounting", spec.mounting.name());
    m.set("sim_fan_through_pauses", spec.fan_through_pauses);
    m.set(
        "sim_motion_bias_shift_dps",
        noise::g(match spec.mounting {
            Mounting::Robot => spec.unit.motion_bias_shift_dps(),
            Mounting::Turntable => 0.0,
        }),
    );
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

#[cfg(test)]
mod tests {
    use super::*;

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
