//! Accuracy benchmark (docs/architecture.md section 6): simulates each target case over
//! several seeds and two simulated units, replays it in memory through plain
//! integration, the paper's method as published, the full pipeline and the
//! full pipeline with one stage switched off at a time, then replays every
//! real recording in a directory. Prints one Markdown table.
//!
//! ```text
//! cargo run --release --example accuracy [-- --seeds N] [--quick] [--real DIR] [--threads N]
//! cargo run --release --example accuracy -- --sweep [--seeds N] [--quick] [--threads N]
//! ```
//!
//! `--sweep`: the motion-bias sweep instead (docs/architecture.md section 6:
//! a robot's bias in motion of 0.2-1.0 dps and beyond): shifts of -1.0 to
//! +1.0 dps, all in the vibration power or all while the motors run, with
//! quiet pauses or the fan through them, for the paper's test on the robot
//! and the room run, each without and after `calibrate` (one spin and one
//! seed test at half the vibration, as the README's procedure).

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Instant;

use l3gd20d::calib::{Classifier, FitInput, FitOptions, Fixed, fit};
use l3gd20d::pipeline::paper::{PaperConfig, PaperPipeline};
use l3gd20d::pipeline::{Calibration, DeviceInfo, Pipeline, PipelineConfig, PipelineInit};
use l3gd20d::recording::{Record, RecordingReader};
use l3gd20d::replay::record_to_sample;
use l3gd20d::sample::{Flags, HeadingOutput, Sample, wrap_deg};
use l3gd20d::sim::profile::SegmentKind;
use l3gd20d::sim::{Profile, ProfileKind, SimSpec, UnitParams, simulate_records};

/// Unit seeds of the two simulated units (sim's unit draw).
const UNIT_SEEDS: [u64; 2] = [101, 202];
/// Still time at the start of every simulated run, s.
const STILL_S: f64 = 11.0;
/// Number of separate paper-test runs `calibrate` sees per unit.
const CAL_TURN_RUNS: u64 = 3;
/// Length of the still warm-up calibration run, minutes.
const CAL_STILL_MIN: f64 = 10.0;
/// Still start of the bumped case, s.
const BUMPED_STILL_S: f64 = 20.0;
/// Seed offset of the separate calibration run of the same unit.
const CAL_SEED_OFFSET: u64 = 10_000;

/// Anything that turns samples into headings.
trait Heading {
    fn push(&mut self, s: &Sample) -> HeadingOutput;
}

impl Heading for Pipeline {
    fn push(&mut self, s: &Sample) -> HeadingOutput {
        Pipeline::push(self, s)
    }
}

impl Heading for PaperPipeline {
    fn push(&mut self, s: &Sample) -> HeadingOutput {
        PaperPipeline::push(self, s)
    }
}

/// One column of the table.
#[derive(Clone, Copy, Debug)]
enum Method {
    /// Start-up mean removed, z integrated: the paper's threshold at 0 so
    /// that nothing is ever still.
    Plain,
    /// The paper's section IV, constant k (fitted by `calibrate` on the
    /// calibration run where the case has one, else 0).
    Paper,
    Full,
    /// The full pipeline with one stage off.
    Without(Stage),
}

#[derive(Clone, Copy, Debug)]
enum Stage {
    Timebase,
    Stillness,
    Inclination,
    Vibration,
    MotionBias,
    Temperature,
    Kalman,
    Hde,
}

const STAGES: [Stage; 8] = [
    Stage::Timebase,
    Stage::Stillness,
    Stage::Inclination,
    Stage::Vibration,
    Stage::MotionBias,
    Stage::Temperature,
    Stage::Kalman,
    Stage::Hde,
];

impl Stage {
    fn name(self) -> &'static str {
        match self {
            Stage::Timebase => "timebase",
            Stage::Stillness => "stillness",
            Stage::Inclination => "inclination",
            Stage::Vibration => "vibration",
            Stage::MotionBias => "motion bias",
            Stage::Temperature => "temperature",
            Stage::Kalman => "kalman",
            Stage::Hde => "hde",
        }
    }

    fn switch_off(self, c: &mut PipelineConfig) {
        match self {
            Stage::Timebase => c.timebase.enabled = false,
            Stage::Stillness => c.stillness.enabled = false,
            Stage::Inclination => c.inclination.enabled = false,
            Stage::Vibration => c.vibration.enabled = false,
            Stage::MotionBias => c.motion_bias.enabled = false,
            Stage::Temperature => c.temperature.enabled = false,
            Stage::Kalman => c.kalman.enabled = false,
            Stage::Hde => c.hde.enabled = false,
        }
    }
}

impl Method {
    fn all() -> Vec<Method> {
        let mut v = vec![Method::Plain, Method::Paper, Method::Full];
        v.extend(STAGES.iter().map(|&s| Method::Without(s)));
        v
    }

    fn header(self) -> String {
        match self {
            Method::Plain => "plain".into(),
            Method::Paper => "paper".into(),
            Method::Full => "full".into(),
            Method::Without(s) => format!("-{}", s.name()),
        }
    }

    fn build(
        self,
        device: &DeviceInfo,
        cal: Option<&Calibration>,
        paper_k: f64,
    ) -> Box<dyn Heading> {
        match self {
            Method::Plain => Box::new(PaperPipeline::new(
                PaperConfig {
                    threshold_dps: Some(0.0),
                    ..PaperConfig::default()
                },
                device.clone(),
            )),
            Method::Paper => Box::new(PaperPipeline::new(
                PaperConfig {
                    k_dps: paper_k,
                    ..PaperConfig::default()
                },
                device.clone(),
            )),
            Method::Full | Method::Without(_) => {
                let mut cfg = PipelineConfig::default();
                if let Method::Without(s) = self {
                    s.switch_off(&mut cfg);
                }
                let init = PipelineInit {
                    calibration: cal.cloned().unwrap_or_default(),
                    ..PipelineInit::default()
                };
                Box::new(Pipeline::new(cfg, device.clone(), init))
            }
        }
    }
}

/// What is measured on one run.
#[derive(Clone, Copy, Debug, Default)]
struct Score {
    /// |error| at the end (for the room: the largest |error| at the end of a
    /// straight run), degrees.
    final_deg: f64,
    /// Largest |error| over the run, degrees.
    max_deg: f64,
    /// Straight runs whose drift-elimination pulls moved the heading more
    /// than 3 deg away from the truth by the run's end (the lane's weave and
    /// the reference's own error are up to about 1.5 deg) (a snap to a wrong
    /// direction): the end error against the same error without the pulls'
    /// corrections.
    wrong_snaps: u32,
    /// Straight runs that drift elimination pulled and that ended more than
    /// 3 deg further off than they began (the pulls too weak for the drift,
    /// or a wrong snap).
    pulled_drifting: u32,
    /// How honest the stated heading std is over the running samples
    /// (CALIBRATING clear), where there is a truth per sample.
    honesty: Option<Honesty>,
}

/// The stated heading std against the error, over one run's running samples.
#[derive(Clone, Copy, Debug, Default)]
struct Honesty {
    /// Share of running samples with |error| <= 3 std.
    coverage: f64,
    /// Share of running samples with |error| <= 3 std or flagged DEGRADED.
    coverage_or_degraded: f64,
    /// Share flagged DEGRADED.
    degraded: f64,
    /// rms(error / std): well under 1/3 means a padded std.
    rms_ratio: f64,
    /// Median stated std, degrees.
    median_std: f64,
}

/// Per-sample errors (heading - truth) against the stated std.
fn honesty(recs: &[Record], outs: &[HeadingOutput]) -> Option<Honesty> {
    let mut n = 0usize;
    let (mut covered, mut covered_or_deg, mut degraded) = (0usize, 0usize, 0usize);
    let mut sum_r2 = 0.0;
    let mut stds = Vec::new();
    for (r, o) in recs.iter().zip(outs) {
        let Some(truth) = r.truth_heading_deg else {
            continue;
        };
        if o.flags.contains(Flags::CALIBRATING) {
            continue;
        }
        let e = (o.heading_deg - truth).abs();
        let sd = o.heading_std_deg;
        n += 1;
        let ok = e <= 3.0 * sd;
        let deg = o.flags.contains(Flags::DEGRADED);
        covered += ok as usize;
        covered_or_deg += (ok || deg) as usize;
        degraded += deg as usize;
        let ratio = if sd > 0.0 {
            e / sd
        } else if e > 0.0 {
            1e6
        } else {
            0.0
        };
        sum_r2 += ratio * ratio;
        stds.push(sd);
    }
    if n == 0 {
        return None;
    }
    let nf = n as f64;
    Some(Honesty {
        coverage: covered as f64 / nf,
        coverage_or_degraded: covered_or_deg as f64 / nf,
        degraded: degraded as f64 / nf,
        rms_ratio: (sum_r2 / nf).sqrt(),
        median_std: median(&mut stds),
    })
}

/// How a case is scored.
#[derive(Clone, Debug)]
enum Metric {
    /// Against the truth column, final and max.
    Truth,
    /// Against the truth at the end of every straight run of the profile.
    StraightRuns(Vec<(f64, f64)>),
    /// Heading change between two row indices against an expected value.
    Rows {
        from: usize,
        to: usize,
        expected_deg: f64,
    },
    /// Final heading against an expected net rotation (no truth column).
    Net(f64),
}

fn score(recs: &[Record], outs: &[HeadingOutput], metric: &Metric) -> Score {
    let err = |i: usize| outs[i].heading_deg - recs[i].truth_heading_deg.unwrap_or(f64::NAN);
    match metric {
        Metric::Truth => {
            let n = outs.len();
            let max = (0..n)
                .map(|i| err(i).abs())
                .filter(|e| e.is_finite())
                .fold(0.0, f64::max);
            Score {
                final_deg: err(n - 1).abs(),
                max_deg: max,
                wrong_snaps: 0,
                pulled_drifting: 0,
                honesty: honesty(recs, outs),
            }
        }
        Metric::StraightRuns(runs) => {
            let n = outs.len();
            let max = (0..n).map(|i| err(i).abs()).fold(0.0, f64::max);
            let mut worst_end = 0.0f64;
            let mut snaps = 0;
            let mut drifting = 0;
            for &(t0, t1) in runs {
                let a = recs.partition_point(|r| r.t_s < t0);
                let b = recs.partition_point(|r| r.t_s < t1);
                if b <= a || b == 0 {
                    continue;
                }
                let e = err(b - 1).abs();
                worst_end = worst_end.max(e);
                // A wrong snap: drift elimination pulled during this run and
                // the run ended more than 3 deg further off than it began
                // (drift within one calibrated run is well under that).
                let pulled = outs[a..b]
                    .iter()
                    .any(|o| o.flags.contains(Flags::HDE_APPLIED));
                let e0 = if a > 0 { err(a - 1).abs() } else { 0.0 };
                if pulled && e > e0 + 3.0 {
                    drifting += 1;
                }
                // What the pulls moved: the heading's step on each pulled
                // sample less the rate's own (near 0 on a straight run).
                let pulls: f64 = (a.max(1)..b)
                    .filter(|&i| outs[i].flags.contains(Flags::HDE_APPLIED))
                    .map(|i| {
                        let dt = recs[i].t_s - recs[i - 1].t_s;
                        wrap_deg(outs[i].heading_deg - outs[i - 1].heading_deg)
                            - outs[i].yaw_rate_dps * dt
                    })
                    .sum();
                let end = wrap_deg(err(b - 1));
                if end.abs() > wrap_deg(end - pulls).abs() + 3.0 {
                    snaps += 1;
                }
            }
            Score {
                final_deg: worst_end,
                max_deg: max,
                wrong_snaps: snaps,
                pulled_drifting: drifting,
                honesty: honesty(recs, outs),
            }
        }
        Metric::Rows {
            from,
            to,
            expected_deg,
        } => {
            let h0 = outs[*from].heading_deg;
            let d = outs[*to].heading_deg - h0;
            let max = outs[*from..=*to]
                .iter()
                .map(|o| (o.heading_deg - h0).abs())
                .fold(0.0, f64::max);
            Score {
                final_deg: (d - expected_deg).abs(),
                max_deg: (max - expected_deg.abs()).abs(),
                wrong_snaps: 0,
                pulled_drifting: 0,
                honesty: None,
            }
        }
        Metric::Net(expected) => Score {
            final_deg: (outs[outs.len() - 1].heading_deg - expected).abs(),
            max_deg: f64::NAN,
            wrong_snaps: 0,
            pulled_drifting: 0,
            honesty: None,
        },
    }
}

fn replay(h: &mut dyn Heading, recs: &[Record]) -> Vec<HeadingOutput> {
    recs.iter().map(|r| h.push(&record_to_sample(r))).collect()
}

/// A simulated case.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Case {
    PaperTurntable,
    PaperTurntableCalibrated,
    PaperRobot,
    PaperRobotCalibrated,
    /// The same, with `calibrate` given a single paper test of the unit.
    PaperRobotCalibratedOneRun,
    Still30,
    BumpedStartup,
    Room30,
    Room30Calibrated,
    /// Reference, not a target: the turntable paper test with white noise
    /// as the unit's only error (no drift, rectification, scale, tilt):
    /// what the bias information in the start-up window and the pauses
    /// allows at best.
    PaperTurntableWhiteOnly,
}

const CASES: [Case; 10] = [
    Case::PaperTurntable,
    Case::PaperTurntableCalibrated,
    Case::PaperRobot,
    Case::PaperRobotCalibrated,
    Case::PaperRobotCalibratedOneRun,
    Case::Still30,
    Case::BumpedStartup,
    Case::Room30,
    Case::Room30Calibrated,
    Case::PaperTurntableWhiteOnly,
];

impl Case {
    fn name(self) -> &'static str {
        match self {
            Case::PaperTurntable => "paper test, turntable",
            Case::PaperTurntableCalibrated => "paper test, turntable, after calibrate",
            Case::PaperRobot => "paper test, robot",
            Case::PaperRobotCalibrated => "paper test, robot, after calibrate",
            Case::PaperRobotCalibratedOneRun => {
                "paper test, robot, after calibrate on one run only"
            }
            Case::Still30 => "still 30 min, warm-up (heading moved)",
            Case::BumpedStartup => "paper test, turntable, bumped 4 s into a 20 s still start",
            Case::Room30 => "room 30 min, end of straight runs",
            Case::Room30Calibrated => "room 30 min, after calibrate, end of straight runs",
            Case::PaperTurntableWhiteOnly => {
                "reference: paper test, turntable, white noise the only error"
            }
        }
    }

    fn target(self) -> &'static str {
        match self {
            Case::PaperTurntable
            | Case::PaperTurntableCalibrated
            | Case::PaperRobot
            | Case::PaperRobotCalibrated
            | Case::PaperRobotCalibratedOneRun => "<= 1",
            Case::Still30 => "<= 0.05",
            Case::BumpedStartup => "<= 1",
            Case::Room30 | Case::Room30Calibrated => "<= 1, no snap",
            Case::PaperTurntableWhiteOnly => "",
        }
    }

    fn spec(self, seed: u64, unit_seed: u64, minutes: f64) -> SimSpec {
        let kind = match self {
            Case::Still30 => ProfileKind::Static,
            Case::Room30 | Case::Room30Calibrated => ProfileKind::Room,
            _ => ProfileKind::SeedTest,
        };
        let mut s = SimSpec::new(kind, seed);
        s.unit = UnitParams::draw(unit_seed);
        s.unit_label = unit_seed.to_string();
        s.options.minutes = minutes;
        // The paper: "in no-motion state over 10 seconds" before motion; the
        // pipeline's start-up window is 10 s, so the robot waits a little
        // longer than that.
        s.options.still_s = STILL_S;
        match self {
            Case::PaperTurntable
            | Case::PaperTurntableCalibrated
            | Case::BumpedStartup
            | Case::PaperTurntableWhiteOnly => s.on_turntable(),
            _ => {}
        }
        if self == Case::PaperTurntableWhiteOnly {
            let u = &mut s.unit;
            u.bias_instability_dps = [0.0; 3];
            u.temp_coeff_dps_per_c = [0.0; 3];
            u.temp_coeff2_dps_per_c2 = [0.0; 3];
            u.warmup_degc = 0.0;
            u.scale_error = [0.0; 3];
            u.scale_temp_coeff_per_c = [0.0; 3];
            u.tilt_deg = 0.0;
            u.cross_axis = [[0.0; 3]; 3];
            u.rectification_z_dps = 0.0;
            u.rectification_xy_dps = [0.0; 2];
            u.rectification_offset_dps = 0.0;
            u.vibration_z_noise_ratio = 0.0;
        }
        if self == Case::BumpedStartup {
            // Bumped 4 s into start-up; the robot waits for the calibrating
            // flag to clear, so the still start is long enough for a
            // restarted window.
            s.options.bumps_s = vec![4.0];
            s.options.still_s = BUMPED_STILL_S;
        }
        s
    }
}

fn records(spec: &SimSpec) -> (Vec<Record>, DeviceInfo, Profile) {
    let rows = simulate_records(spec);
    let profile = rows.source().profile().clone();
    let device = DeviceInfo {
        sensitivity_dps: spec.sensitivity_dps(),
        odr_hz: spec.odr_hz,
    };
    (rows.collect(), device, profile)
}

fn straight_runs(p: &Profile) -> Vec<(f64, f64)> {
    p.segments
        .iter()
        .filter(|s| matches!(s.kind, SegmentKind::Straight { .. }))
        .map(|s| (s.start_s, s.start_s + s.duration_s))
        .collect()
}

/// Fits the unit's calibration on its separate calibration runs (other
/// seeds): `runs` of the paper's tests on the same platform and, with more
/// than one, a 10-minute still warm-up for the zero-rate change with
/// temperature. Gives the full model
/// for the pipeline and a constant k (the paper's test alone) for the
/// paper's method.
fn calibrate_unit(platform: Case, seed: u64, unit_seed: u64, runs: u64) -> (Calibration, f64) {
    let input = |spec: &SimSpec, name: &str| {
        let (recs, device, _) = records(spec);
        FitInput {
            name: format!("{name}, unit {unit_seed}"),
            sensitivity_dps: device.sensitivity_dps,
            records: recs,
            expected_net_rotation_deg: None,
        }
    };
    // Several turn runs: one run's bias wander (bias instability) would
    // otherwise go into k0 whole.
    let turns: Vec<FitInput> = (0..runs)
        .map(|k| {
            let spec = platform.spec(seed + (1 + k) * CAL_SEED_OFFSET, unit_seed, 0.0);
            input(&spec, "calibration turns")
        })
        .collect();
    let still = input(
        &Case::Still30.spec(seed + 9 * CAL_SEED_OFFSET, unit_seed, CAL_STILL_MIN),
        "calibration warm-up",
    );
    let mut all = turns.clone();
    if runs > 1 {
        all.push(still);
    }
    let full =
        fit(&all, &FitOptions::default()).expect("the calibration runs determine the calibration");
    // The paper's k is fitted under the paper's own no-motion test.
    let constant = FitOptions {
        classifier: Classifier::Paper,
        fixed: Fixed {
            k_vibration: Some(0.0),
            k_temperature: Some(0.0),
            bias_tempco: Some(0.0),
            ..Fixed::default()
        },
        ..FitOptions::default()
    };
    let k = fit(&turns, &constant).expect("the calibration runs determine k0");
    (full.calibration(), -k.k0_dps.value)
}

/// One row of the table: per method the scores of every run.
struct Row {
    label: String,
    target: String,
    scores: Vec<Vec<Score>>,
}

/// The full pipeline's output of one run, with the truth, as CSV on stdout.
fn trace(case: Case, seed: u64, unit_seed: u64) {
    let spec = case.spec(seed, unit_seed, 30.0);
    let (recs, device, _) = records(&spec);
    let cal = case_calibration(case, seed, unit_seed).map(|(c, _)| c);
    let mut h = Method::Full.build(&device, cal.as_ref(), 0.0);
    let outs = replay(h.as_mut(), &recs);
    print_trace(&recs, &outs);
}

/// Per-sample output and truth as CSV on stdout.
fn print_trace(recs: &[Record], outs: &[HeadingOutput]) {
    println!("t_s,truth_deg,heading_deg,std_deg,flags,motion_state,bias_dps,vibration");
    for (r, o) in recs.iter().zip(outs) {
        println!(
            "{:.3},{:.4},{:.4},{:.4},{},{},{:.5},{:.4}",
            r.t_s,
            r.truth_heading_deg.unwrap_or(f64::NAN),
            o.heading_deg,
            o.heading_std_deg,
            o.flags.bits(),
            o.motion_state as u32,
            o.bias_dps,
            o.vibration
        );
    }
}

/// The calibration a case is run with (and the paper's constant k).
fn case_calibration(case: Case, seed: u64, unit_seed: u64) -> Option<(Calibration, f64)> {
    let platform = match case {
        Case::PaperTurntableCalibrated => Some(Case::PaperTurntable),
        Case::PaperRobotCalibrated | Case::PaperRobotCalibratedOneRun | Case::Room30Calibrated => {
            Some(Case::PaperRobot)
        }
        _ => None,
    };
    let runs = if case == Case::PaperRobotCalibratedOneRun {
        1
    } else {
        CAL_TURN_RUNS
    };
    platform.map(|p| calibrate_unit(p, seed, unit_seed, runs))
}

fn run_case(case: Case, seed: u64, unit_seed: u64, methods: &[Method], minutes: f64) -> Vec<Score> {
    let spec = case.spec(seed, unit_seed, minutes);
    let (recs, device, profile) = records(&spec);
    let (cal, paper_k) = match case_calibration(case, seed, unit_seed) {
        Some((c, k)) => (Some(c), k),
        None => (None, 0.0),
    };
    let metric = match case {
        Case::Room30 | Case::Room30Calibrated => Metric::StraightRuns(straight_runs(&profile)),
        _ => Metric::Truth,
    };
    methods
        .iter()
        .map(|m| {
            let mut h = m.build(&device, cal.as_ref(), paper_k);
            let outs = replay(h.as_mut(), &recs);
            score(&recs, &outs, &metric)
        })
        .collect()
}

/// A real recording and how it is scored.
fn real_cases(dir: &Path) -> Vec<(PathBuf, Vec<Record>, DeviceInfo, Metric, String)> {
    let mut files: Vec<PathBuf> = match std::fs::read_dir(dir) {
        Ok(d) => d
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "csv"))
            .collect(),
        Err(e) => {
            eprintln!(
                "accuracy: {}: {e} (no real recordings replayed)",
                dir.display()
            );
            return Vec::new();
        }
    };
    files.sort();
    let mut out = Vec::new();
    for path in files {
        let mut reader = match RecordingReader::open(&path) {
            Ok(r) => r,
            Err(e) => {
                eprintln!("accuracy: skipping {e}");
                continue;
            }
        };
        let device = DeviceInfo {
            sensitivity_dps: reader.sensitivity_dps(),
            odr_hz: reader.odr_hz(),
        };
        let meta = reader.metadata().clone();
        let recs: Result<Vec<Record>, _> = reader.by_ref().collect();
        let recs = match recs {
            Ok(r) if !r.is_empty() => r,
            Ok(_) => continue,
            Err(e) => {
                eprintln!("accuracy: skipping {e}");
                continue;
            }
        };
        let z_turn = meta.get("z_turn_samples").and_then(|v| {
            let (a, b) = v.split_once('-')?;
            Some((
                a.trim().parse::<usize>().ok()?,
                b.trim().parse::<usize>().ok()?,
            ))
        });
        let net: Option<f64> = meta
            .get("expected_net_rotation_deg")
            .and_then(|v| v.trim().parse().ok());
        let has_truth = recs.iter().any(|r| r.truth_heading_deg.is_some());
        let (metric, what) = if let Some((a, b)) = z_turn {
            let to = b.min(recs.len()) - 1;
            (
                Metric::Rows {
                    from: a.min(to),
                    to,
                    expected_deg: -360.0,
                },
                format!("z turn rows {a}-{b} vs -360"),
            )
        } else if has_truth {
            let static_file = recs.iter().all(|r| r.truth_heading_deg == Some(0.0));
            (
                Metric::Truth,
                if static_file {
                    "static: heading moved".to_string()
                } else {
                    "vs truth".to_string()
                },
            )
        } else if let Some(n) = net {
            (Metric::Net(n), format!("final vs net {n}"))
        } else {
            eprintln!("accuracy: {}: no truth, skipped", path.display());
            continue;
        };
        out.push((path, recs, device, metric, what));
    }
    out
}

/// `f` over every job on `threads` threads taking the next job as they come
/// free; the results in the jobs' order.
fn par_map<J: Sync, R: Send>(jobs: &[J], threads: usize, f: impl Fn(&J) -> R + Sync) -> Vec<R> {
    let next = Mutex::new(0usize);
    let done: Mutex<Vec<(usize, R)>> = Mutex::new(Vec::with_capacity(jobs.len()));
    std::thread::scope(|s| {
        for _ in 0..threads.max(1) {
            s.spawn(|| {
                loop {
                    let j = {
                        let mut n = next.lock().unwrap();
                        let j = *n;
                        *n += 1;
                        j
                    };
                    let Some(job) = jobs.get(j) else {
                        break;
                    };
                    let r = f(job);
                    done.lock().unwrap().push((j, r));
                }
            });
        }
    });
    let mut done = done.into_inner().unwrap();
    done.sort_by_key(|(j, _)| *j);
    done.into_iter().map(|(_, r)| r).collect()
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n == 0 {
        return f64::NAN;
    }
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

fn fmt(v: f64) -> String {
    if !v.is_finite() {
        "-".into()
    } else if v < 0.1 {
        format!("{v:.3}")
    } else if v < 10.0 {
        format!("{v:.2}")
    } else {
        format!("{v:.0}")
    }
}

fn cell(scores: &[Score], pick: impl Fn(&Score) -> f64) -> String {
    let mut v: Vec<f64> = scores.iter().map(pick).collect();
    if v.len() == 1 {
        return fmt(v[0]);
    }
    let worst = v.iter().copied().fold(f64::NAN, f64::max);
    format!("{} / {}", fmt(median(&mut v)), fmt(worst))
}

struct Args {
    seeds: u64,
    quick: bool,
    real: PathBuf,
    threads: usize,
    sweep: bool,
    /// `--trace CASE:SEED:UNIT`: the full pipeline's per-sample output of
    /// one run of the main table's case number CASE, as CSV on stdout.
    trace: Option<(usize, u64, u64)>,
    /// `--sweep-trace CASE:KIND:FAN:SHIFT:SEED:UNIT`: one sweep run's trace.
    sweep_trace: Option<Vec<u64>>,
}

fn parse_args() -> Result<Args, String> {
    let mut a = Args {
        seeds: 20,
        quick: false,
        real: PathBuf::from("/work/shared/data/real"),
        threads: 2,
        sweep: false,
        trace: None,
        sweep_trace: None,
    };
    let mut it = std::env::args().skip(1);
    while let Some(x) = it.next() {
        match x.as_str() {
            "--seeds" => {
                a.seeds = it
                    .next()
                    .and_then(|v| v.parse().ok())
                    .filter(|&n| n > 0)
                    .ok_or("--seeds needs a positive integer")?
            }
            "--quick" => a.quick = true,
            "--sweep" => a.sweep = true,
            "--trace" => {
                let v = it.next().ok_or("--trace needs CASE:SEED:UNIT")?;
                let p: Vec<u64> = v.split(':').filter_map(|x| x.parse().ok()).collect();
                if p.len() != 3 || p[0] as usize >= CASES.len() {
                    return Err(format!(
                        "--trace {v:?}: CASE:SEED:UNIT, CASE < {}",
                        CASES.len()
                    ));
                }
                a.trace = Some((p[0] as usize, p[1], p[2]));
            }
            "--sweep-trace" => {
                let v = it
                    .next()
                    .ok_or("--sweep-trace needs CASE:KIND:FAN:SHIFT:SEED:UNIT")?;
                let p: Vec<u64> = v.split(':').filter_map(|x| x.parse().ok()).collect();
                if p.len() != 6 {
                    return Err(format!(
                        "--sweep-trace {v:?}: CASE:KIND:FAN:SHIFT:SEED:UNIT"
                    ));
                }
                a.sweep_trace = Some(p);
            }
            "--real" => a.real = it.next().ok_or("--real needs a directory")?.into(),
            "--threads" => {
                a.threads = it
                    .next()
                    .and_then(|v| v.parse().ok())
                    .filter(|&n| n > 0)
                    .ok_or("--threads needs a positive integer")?
            }
            other => return Err(format!("unknown argument {other:?}")),
        }
    }
    Ok(a)
}

fn main() {
    let args = match parse_args() {
        Ok(a) => a,
        Err(e) => {
            eprintln!(
                "accuracy: {e}\nusage: accuracy [--seeds N] [--quick] [--real DIR] [--threads N] [--sweep]"
            );
            std::process::exit(2);
        }
    };
    if let Some(p) = &args.sweep_trace {
        if let Err(e) = sweep::trace(p) {
            eprintln!("accuracy: {e}");
            std::process::exit(2);
        }
        return;
    }
    if args.sweep {
        sweep::run(&args);
        return;
    }
    if let Some((c, seed, unit)) = args.trace {
        trace(CASES[c], seed, unit);
        return;
    }
    let started = Instant::now();
    let methods = Method::all();
    // --quick: 2 seeds and 5-minute long cases, for a fast look.
    let (seeds, minutes) = if args.quick {
        (args.seeds.min(2), 5.0)
    } else {
        (args.seeds, 30.0)
    };
    let mut jobs = Vec::new();
    for case in CASES {
        for &unit in &UNIT_SEEDS {
            for seed in 1..=seeds {
                jobs.push((case, seed, unit));
            }
        }
    }
    let results: Vec<(Case, Vec<Score>)> = par_map(&jobs, args.threads, |&(case, seed, unit)| {
        (case, run_case(case, seed, unit, &methods, minutes))
    });

    let mut rows = Vec::new();
    for case in CASES {
        let per_run: Vec<&Vec<Score>> = results
            .iter()
            .filter(|(c, _)| *c == case)
            .map(|(_, s)| s)
            .collect();
        let by_method: Vec<Vec<Score>> = (0..methods.len())
            .map(|m| per_run.iter().map(|s| s[m]).collect())
            .collect();
        rows.push(Row {
            label: case.name().to_string(),
            target: case.target().to_string(),
            scores: by_method,
        });
    }
    for (path, recs, device, metric, what) in real_cases(&args.real) {
        let by_method = methods
            .iter()
            .map(|m| {
                let mut h = m.build(&device, None, 0.0);
                let outs = replay(h.as_mut(), &recs);
                vec![score(&recs, &outs, &metric)]
            })
            .collect();
        let name = path
            .file_name()
            .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
        let target = if what.starts_with("static") {
            "<= 0.01"
        } else {
            ""
        };
        rows.push(Row {
            label: format!("real: {name} ({what})"),
            target: target.into(),
            scores: by_method,
        });
    }

    let elapsed = started.elapsed().as_secs_f64();
    let cmd: Vec<String> = std::env::args().skip(1).collect();
    println!(
        "`cargo run --release --example accuracy{}{}` ({} seeds x {} units, {:.0} s)\n",
        if cmd.is_empty() { "" } else { " -- " },
        cmd.join(" "),
        seeds,
        UNIT_SEEDS.len(),
        elapsed
    );
    println!(
        "Heading error in degrees, `median / worst` over seeds and units; simulated long cases \
         {minutes:.0} min. `final`: at the end (room: the largest error at the end of a straight run); \
         `max`: over the whole run (z-turn rows: overshoot of the turn). Columns: plain = start-up \
         mean removed and integrated; paper = the paper's method as published (threshold \
         0.15/sqrt(Ts), constant k); full = the pipeline; -X = the pipeline with stage X off.\n"
    );
    let mut header = String::from("| case | metric | target |");
    let mut rule = String::from("|---|---|---|");
    for m in &methods {
        header.push_str(&format!(" {} |", m.header()));
        rule.push_str("---|");
    }
    println!("{header}\n{rule}");
    for row in &rows {
        for (metric, pick) in [
            ("final", (|s: &Score| s.final_deg) as fn(&Score) -> f64),
            ("max", |s: &Score| s.max_deg),
        ] {
            let target = if metric == "final" {
                row.target.as_str()
            } else {
                ""
            };
            let mut line = format!("| {} | {metric} | {target} |", row.label);
            for s in &row.scores {
                line.push_str(&format!(" {} |", cell(s, pick)));
            }
            println!("{line}");
        }
        if row.label.starts_with("room") {
            for (what, target, pick) in [
                (
                    "wrong snaps: pulls that moved a run's end > 3 deg away from the truth (all runs)",
                    "0",
                    (|x: &Score| x.wrong_snaps) as fn(&Score) -> u32,
                ),
                (
                    "pulled runs that ended > 3 deg further off than they began (all runs)",
                    "",
                    |x: &Score| x.pulled_drifting,
                ),
            ] {
                let mut line = format!("| {} | {what} | {target} |", row.label);
                for s in &row.scores {
                    line.push_str(&format!(" {} |", s.iter().map(pick).sum::<u32>()));
                }
                println!("{line}");
            }
        }
    }
    let full = methods
        .iter()
        .position(|m| matches!(m, Method::Full))
        .expect("the full pipeline is a method");
    println!();
    print_honesty(
        rows.iter()
            .map(|r| (r.label.as_str(), r.scores[full].as_slice())),
    );
    moving_start::table(&args.real, seeds, args.threads);
}

/// The heading std's honesty table (issue 16's targets): per case, over
/// its runs, the coverage (share of running samples with |error| <= 3 std;
/// worst run), the same counting DEGRADED samples as covered, rms(error /
/// std) (lowest run: under 0.3 the std is padded), the median std and the
/// largest DEGRADED share.
fn print_honesty<'a>(rows: impl Iterator<Item = (&'a str, &'a [Score])>) {
    println!(
        "Heading std of the full pipeline over the running samples (CALIBRATING clear), \
         `median / worst` over runs: coverage = share with |error| <= 3 std (target >= 99 %), \
         cov|deg = the same counting DEGRADED samples as covered, rms(e/std) (>= 0.3: not \
         padded), median std (deg), DEGRADED share (< 5 % where the error stays under 2 deg).\n"
    );
    println!("| case | coverage % | cov\\|deg % | rms(e/std) | std deg | degraded % |");
    println!("|---|---|---|---|---|---|");
    for (label, scores) in rows {
        let h: Vec<Honesty> = scores.iter().filter_map(|s| s.honesty).collect();
        if h.is_empty() {
            continue;
        }
        let pct = |v: f64| format!("{:.1}", 100.0 * v);
        // `median / worst`, the worst being the lowest (`low`) or highest.
        let cell = |f: fn(&Honesty) -> f64, low: bool, show: &dyn Fn(f64) -> String| {
            let mut v: Vec<f64> = h.iter().map(f).collect();
            let worst = if low {
                v.iter().copied().fold(f64::INFINITY, f64::min)
            } else {
                v.iter().copied().fold(f64::NEG_INFINITY, f64::max)
            };
            if v.len() == 1 {
                show(worst)
            } else {
                format!("{} / {}", show(median(&mut v)), show(worst))
            }
        };
        let lo = |f, show: &dyn Fn(f64) -> String| cell(f, true, show);
        let hi = |f, show: &dyn Fn(f64) -> String| cell(f, false, show);
        println!(
            "| {label} | {} | {} | {} | {} | {} |",
            lo(|x| x.coverage, &pct),
            lo(|x| x.coverage_or_degraded, &pct),
            lo(|x| x.rms_ratio, &|v| format!("{v:.2}")),
            hi(|x| x.median_std, &fmt),
            hi(|x| x.degraded, &pct),
        );
    }
}

mod moving_start;
mod sweep;
