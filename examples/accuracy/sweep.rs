//! The motion-bias sweep (`--sweep`): the robot's bias in motion at the
//! paper's magnitude and beyond, over drawn units and seeds.

use std::time::Instant;

use super::{
    Args, CAL_SEED_OFFSET, Heading, Method, Metric, STILL_S, Score, UNIT_SEEDS, cell, par_map,
    print_honesty, records, replay, score, straight_runs,
};
use l3gd20d::calib::{FitInput, FitOptions, fit};
use l3gd20d::pipeline::Calibration;
use l3gd20d::recording::Record;
use l3gd20d::sample::HeadingOutput;
use l3gd20d::sim::{Profile, ProfileKind, SimSpec, UnitParams};

/// The robot's z shift in motion, deg/s.
const SHIFTS: [f64; 8] = [-2.0, -1.0, -0.63, -0.3, 0.3, 0.63, 1.0, 2.0];

/// The range of the bias in motion, deg/s: the `all` column and the
/// targets; the shifts beyond it (the paper's robot and beyond, calibrate's
/// range) get columns of their own.
const TARGET_SHIFT_DPS: f64 = 1.0;
/// The calibration's second run is at this vibration level, dps rms (half the
/// robot's: a quarter of its power).
const CAL_LOW_VIBRATION_DPS: f64 = 2.0;

/// How the shift depends on the vibration.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Kind {
    /// All of it proportional to the vibration power (rectification).
    VibrationPower,
    /// All of it while the motors run, whatever the vibration.
    Constant,
}

impl Kind {
    fn name(self) -> &'static str {
        match self {
            Kind::VibrationPower => "vibration power",
            Kind::Constant => "constant while motors run",
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Case {
    Robot,
    RobotCalibrated,
    Room,
    RoomCalibrated,
}

impl Case {
    const ALL: [Case; 4] = [
        Case::Robot,
        Case::RobotCalibrated,
        Case::Room,
        Case::RoomCalibrated,
    ];

    fn name(self) -> &'static str {
        match self {
            Case::Robot => "paper test, robot",
            Case::RobotCalibrated => "paper test, robot, after calibrate",
            Case::Room => "room, end of straight runs",
            Case::RoomCalibrated => "room, after calibrate, end of straight runs",
        }
    }

    fn target(self, fan: bool) -> &'static str {
        match (self, fan) {
            (Case::Robot, true) => "median <= 3",
            (Case::Robot, false) => "",
            (Case::RobotCalibrated, _) => "median <= 1, worst <= 2",
            (Case::Room, _) => "<= 1, no snap",
            (Case::RoomCalibrated, _) => "<= 0.7",
        }
    }
}

/// One drawn world: a unit with its shift, the pause behaviour.
#[derive(Clone, Copy, Debug)]
struct World {
    unit_seed: u64,
    shift: f64,
    kind: Kind,
    fan: bool,
}

impl World {
    fn spec(&self, kind: ProfileKind, seed: u64, minutes: f64) -> SimSpec {
        let mut s = SimSpec::new(kind, seed);
        s.unit = UnitParams::draw(self.unit_seed);
        s.unit_label = self.unit_seed.to_string();
        s.options.minutes = minutes;
        s.options.still_s = STILL_S;
        let u = &mut s.unit;
        match self.kind {
            Kind::VibrationPower => {
                u.rectification_z_dps = self.shift;
                u.rectification_offset_dps = 0.0;
            }
            Kind::Constant => {
                u.rectification_z_dps = 0.0;
                u.rectification_offset_dps = self.shift;
            }
        }
        s.fan_through_pauses = self.fan;
        s
    }

    /// The README's procedure: one spin at the robot's vibration and one
    /// paper test at a lower one, other seeds of the same unit.
    fn calibrate(&self, seed: u64) -> Result<Calibration, String> {
        let input = |spec: &SimSpec, name: &str| {
            let (recs, device, _) = records(spec);
            FitInput {
                name: name.into(),
                sensitivity_dps: device.sensitivity_dps,
                records: recs,
                expected_net_rotation_deg: None,
            }
        };
        let mut spin = self.spec(ProfileKind::Spin, seed + CAL_SEED_OFFSET, 0.0);
        spin.options.both_ways = true;
        let mut low = self.spec(ProfileKind::SeedTest, seed + 2 * CAL_SEED_OFFSET, 0.0);
        // Diagnosis: L3GD20D_SWEEP_CAL_ONE_LEVEL=1 keeps the paper test at
        // the robot's vibration, so that calibrate writes a table of one
        // level (it fits no vibration slope).
        if std::env::var_os("L3GD20D_SWEEP_CAL_ONE_LEVEL").is_none() {
            low.vibration_dps = CAL_LOW_VIBRATION_DPS;
        }
        // Diagnosis: the same names in the calibration runs.
        switch_off_by("L3GD20D_CAL_OFF", &mut spin)?;
        switch_off_by("L3GD20D_CAL_OFF", &mut low)?;
        let inputs = [input(&spin, "spin"), input(&low, "seed test")];
        let f = fit(&inputs, &FitOptions::default()).map_err(|e| e.to_string())?;
        // Diagnosis: L3GD20D_SWEEP_CAL_Z=1 prints the fit's bias in motion at
        // the spin's turning vibration against the truth, in its standard
        // errors (as `coverage` does for its own units).
        if std::env::var_os("L3GD20D_SWEEP_CAL_Z").is_some() {
            let v = turning_vibration(&inputs[0], spin.odr_hz);
            let mb = f.motion_bias_at(v);
            let se = f.motion_bias_se_at(v).unwrap_or(0.0);
            let kv = f.k_vibration.map_or(0.0, |e| e.value);
            let truth = self.shift;
            let kv_se = f.k_vibration.and_then(|e| e.std_err).unwrap_or(f64::NAN);
            eprintln!(
                "cal-z unit={} seed={seed} kind={} fan={} vibration={v:.2} bias={mb:.4} se={se:.4} \
                 truth={truth} z={:.2} k_vibration={kv:.5}+-{kv_se:.5}",
                self.unit_seed,
                self.kind.name().replace(' ', "_"),
                self.fan,
                (mb - truth) / se,
            );
        }
        Ok(f.calibration())
    }
}

/// One run's score, or the calibration's refusal.
type Outcome = Result<Score, String>;

/// One sweep run replayed through the full pipeline.
struct WorldRun {
    recs: Vec<Record>,
    outs: Vec<HeadingOutput>,
    profile: Profile,
    calibration: Option<Calibration>,
}

/// Simulates `case` in world `w` (the test run edited by `edit`),
/// calibrates when the case says so (the calibration edited by `edit_cal`)
/// and replays the full pipeline.
fn replay_world(
    case: Case,
    w: &World,
    seed: u64,
    minutes: f64,
    edit: impl FnOnce(&mut SimSpec) -> Result<(), String>,
    edit_cal: impl FnOnce(Calibration) -> Result<Calibration, String>,
) -> Result<WorldRun, String> {
    let kind = match case {
        Case::Robot | Case::RobotCalibrated => ProfileKind::SeedTest,
        Case::Room | Case::RoomCalibrated => ProfileKind::Room,
    };
    let mut spec = w.spec(kind, seed, minutes);
    edit(&mut spec)?;
    let (recs, device, profile) = records(&spec);
    let calibration = match case {
        Case::RobotCalibrated | Case::RoomCalibrated => Some(edit_cal({
            let mut c = w.calibrate(seed)?;
            // Diagnosis: L3GD20D_SWEEP_TABLE_STD_SCALE=F multiplies the
            // table's stated std (how far the pipeline trusts it against
            // what it learns online).
            if let Some(f) = env_f64("L3GD20D_SWEEP_TABLE_STD_SCALE")? {
                c.motion_bias_std_dps = c.motion_bias_std_dps.map(|s| s * f);
            }
            c
        })?),
        Case::Robot | Case::Room => None,
    };
    let mut h: Box<dyn Heading> = Method::Full.build(&device, calibration.as_ref(), 0.0);
    let outs = replay(h.as_mut(), &recs);
    Ok(WorldRun {
        recs,
        outs,
        profile,
        calibration,
    })
}

/// Diagnosis (`L3GD20D_SWEEP_EXACT_TABLE`): the fitted table's bias in
/// motion replaced by the truth, which a table can state only for a shift
/// constant while the motors run; `nostop` drops the fitted stop term too.
/// What is left of the error is the pipeline's, not the calibration's.
fn exact_table(mut c: Calibration, w: &World, how: &str) -> Result<Calibration, String> {
    if w.kind != Kind::Constant {
        return Err(
            "L3GD20D_SWEEP_EXACT_TABLE: only for KIND 1 (constant while motors run)".into(),
        );
    }
    // In the pipeline's units: after the calibration's z scale.
    let scale_z = c.scale[2];
    for p in &mut c.motion_bias {
        p.offset_dps = w.shift * scale_z;
    }
    match how {
        "nostop" => c.motion_bias_stop_deg = None,
        "1" | "" => {}
        x => return Err(format!("L3GD20D_SWEEP_EXACT_TABLE={x:?}: 1 or nostop")),
    }
    Ok(c)
}

fn run_one(case: Case, w: &World, seed: u64, minutes: f64) -> Outcome {
    let run = replay_world(case, w, seed, minutes, |_| Ok(()), Ok)?;
    let metric = match case {
        Case::Room | Case::RoomCalibrated => Metric::StraightRuns(straight_runs(&run.profile)),
        Case::Robot | Case::RobotCalibrated => Metric::Truth,
    };
    Ok(score(&run.recs, &run.outs, &metric))
}

/// `--sweep-trace CASE:KIND:FAN:SHIFT:SEED:UNIT` (indices into `Case::ALL`,
/// [vibration power, constant], [quiet, fan], `SHIFTS`): one sweep run's
/// per-sample output, with the calibration's motion-bias terms on stderr.
///
/// Diagnosis: `L3GD20D_SWEEP_SHIFT=DPS` replaces the shift (0: a unit
/// without a bias in motion), `L3GD20D_TRACE_RUNS=FILE` writes the profile's
/// straight runs as `start_s,end_s` lines (the room's metric is taken at
/// their ends), `L3GD20D_SWEEP_OFF` / `L3GD20D_CAL_OFF` switch error
/// sources off in the test run / the calibration runs,
/// `L3GD20D_SWEEP_VIBRATION=DPS` sets the test run's vibration level and
/// `L3GD20D_SWEEP_EXACT_TABLE=1|nostop` gives the pipeline the true table
/// ([`exact_table`]); `L3GD20D_SWEEP_TABLE_STD_SCALE=F` multiplies the
/// fitted table's std and `L3GD20D_SWEEP_CAL_Z=1` prints the fit's bias in
/// motion against the truth in standard errors (both in the sweep too);
/// `L3GD20D_SWEEP_RUNS=1` prints each sweep run's final and largest error
/// and coverage with its `CASE:KIND:FAN:SHIFT:SEED:UNIT` for this trace;
/// `L3GD20D_SWEEP_CAL_ONE_LEVEL=1` calibrates on two runs at the robot's
/// vibration (a table of one level) instead of the README's procedure.
pub(super) fn trace(p: &[u64]) -> Result<(), String> {
    let case = *Case::ALL.get(p[0] as usize).ok_or("CASE < 4")?;
    let kind = [Kind::VibrationPower, Kind::Constant][p[1].min(1) as usize];
    let shift = match env_f64("L3GD20D_SWEEP_SHIFT")? {
        Some(s) => s,
        None => *SHIFTS.get(p[3] as usize).ok_or("SHIFT < 8")?,
    };
    let w = World {
        unit_seed: p[5],
        shift,
        kind,
        fan: p[2] != 0,
    };
    let vibration = env_f64("L3GD20D_SWEEP_VIBRATION")?;
    let exact = std::env::var("L3GD20D_SWEEP_EXACT_TABLE").ok();
    let edit = |spec: &mut SimSpec| {
        switch_off(spec)?;
        if let Some(v) = vibration {
            spec.vibration_dps = v;
        }
        Ok(())
    };
    let edit_cal = |c: Calibration| match &exact {
        Some(how) => exact_table(c, &w, how),
        None => Ok(c),
    };
    let run = replay_world(case, &w, p[4], 30.0, edit, edit_cal)?;
    if let Some(c) = &run.calibration {
        eprintln!(
            "calibration: {:?} std {:?} scale_std {:?} stop {:?} +- {:?} deg",
            c.motion_bias,
            c.motion_bias_std_dps,
            c.scale_std,
            c.motion_bias_stop_deg,
            c.motion_bias_stop_std_deg
        );
    }
    if let Ok(f) = std::env::var("L3GD20D_TRACE_RUNS") {
        let runs: String = straight_runs(&run.profile)
            .iter()
            .map(|r| format!("{},{}\n", r.0, r.1))
            .collect();
        std::fs::write(&f, runs).map_err(|e| format!("L3GD20D_TRACE_RUNS={f}: {e}"))?;
    }
    super::print_trace(&run.recs, &run.outs);
    Ok(())
}

/// The number in the environment variable `var`, if it is set.
fn env_f64(var: &str) -> Result<Option<f64>, String> {
    match std::env::var(var) {
        Ok(v) => v.parse().map(Some).map_err(|e| format!("{var}={v:?}: {e}")),
        Err(_) => Ok(None),
    }
}

/// Diagnosis: `L3GD20D_SWEEP_OFF=gm,warmup,tempco,noise,vibnoise,tilt,cross,
/// odr,scale,rectxy,jitter` switches error sources off in the test run
/// (`L3GD20D_CAL_OFF` in the sweep's calibration runs).
fn switch_off(spec: &mut SimSpec) -> Result<(), String> {
    switch_off_by("L3GD20D_SWEEP_OFF", spec)
}

/// The error sources the environment variable `var` names, switched off in
/// `spec`'s unit.
fn switch_off_by(var: &str, spec: &mut SimSpec) -> Result<(), String> {
    let Ok(off) = std::env::var(var) else {
        return Ok(());
    };
    let u = &mut spec.unit;
    for o in off.split(',') {
        match o {
            "gm" => u.bias_instability_dps = [0.0; 3],
            "warmup" => u.warmup_degc = 0.0,
            "tempco" => {
                u.temp_coeff_dps_per_c = [0.0; 3];
                u.temp_coeff2_dps_per_c2 = [0.0; 3];
            }
            "noise" => u.noise_density = [1e-4; 3],
            "vibnoise" => u.vibration_z_noise_ratio = 0.0,
            "tilt" => u.tilt_deg = 0.0,
            "cross" => u.cross_axis = [[0.0; 3]; 3],
            "odr" => u.odr_error_pct = 0.0,
            "scale" => {
                u.scale_error = [0.0; 3];
                u.scale_temp_coeff_per_c = [0.0; 3];
            }
            "rectxy" => u.rectification_xy_dps = [0.0; 2],
            "jitter" => spec.stamp_jitter_us = 0.0,
            "" => {}
            x => return Err(format!("{var}: unknown {x:?}")),
        }
    }
    Ok(())
}

pub(super) fn run(args: &Args) {
    let started = Instant::now();
    // The room's 30-minute runs are the cost; the paper test's 5 minutes
    // take three times the seeds (a cell's median of 4 runs is noise).
    let seeds = if args.quick { 1 } else { args.seeds.min(2) };
    let robot_seeds = if args.quick { 1 } else { 3 * seeds };
    // Diagnosis: L3GD20D_SWEEP_CASES=0,1 (indices into Case::ALL) and
    // L3GD20D_SWEEP_SEEDS=N run only those cases, with N seeds.
    let only: Option<Vec<usize>> = std::env::var("L3GD20D_SWEEP_CASES")
        .ok()
        .map(|v| v.split(',').filter_map(|x| x.parse().ok()).collect());
    let seeds = std::env::var("L3GD20D_SWEEP_SEEDS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(seeds);
    let robot_seeds = std::env::var("L3GD20D_SWEEP_SEEDS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(robot_seeds);
    let minutes = if args.quick { 10.0 } else { 30.0 };
    let mut jobs = Vec::new();
    for (ci, case) in Case::ALL.into_iter().enumerate() {
        if only.as_ref().is_some_and(|o| !o.contains(&ci)) {
            continue;
        }
        let seeds = match case {
            Case::Robot | Case::RobotCalibrated => robot_seeds,
            Case::Room | Case::RoomCalibrated => seeds,
        };
        for kind in [Kind::VibrationPower, Kind::Constant] {
            for fan in [false, true] {
                for (si, &shift) in SHIFTS.iter().enumerate() {
                    for &unit_seed in &UNIT_SEEDS {
                        for seed in 1..=seeds {
                            let w = World {
                                unit_seed,
                                shift,
                                kind,
                                fan,
                            };
                            jobs.push((case, w, si, seed));
                        }
                    }
                }
            }
        }
    }
    let results: Vec<(usize, Outcome)> = par_map(&jobs, args.threads, |(case, w, _, seed)| {
        run_one(*case, w, *seed, minutes)
    })
    .into_iter()
    .enumerate()
    .collect();
    // Diagnosis: L3GD20D_SWEEP_RUNS=1 prints each run's figures.
    if std::env::var_os("L3GD20D_SWEEP_RUNS").is_some() {
        for (j, o) in &results {
            let (c, w, si, seed) = &jobs[*j];
            let what = match o {
                Ok(s) => format!(
                    "final {:.2} max {:.2} coverage {:.2} %",
                    s.final_deg,
                    s.max_deg,
                    s.honesty.map_or(f64::NAN, |h| 100.0 * h.coverage)
                ),
                Err(e) => e.clone(),
            };
            eprintln!(
                "run {}:{}:{}:{si}:{seed}:{} shift {} {what}",
                Case::ALL.iter().position(|x| x == c).unwrap_or(0),
                match w.kind {
                    Kind::VibrationPower => 0,
                    Kind::Constant => 1,
                },
                u8::from(w.fan),
                w.unit_seed,
                w.shift,
            );
        }
    }

    println!(
        "`cargo run --release --example accuracy -- --sweep{}` ({} seed(s) x {} units per cell \
         for the paper test, {} x {} for the room of {minutes:.0} min, {:.0} s)\n",
        if args.quick { " --quick" } else { "" },
        robot_seeds,
        UNIT_SEEDS.len(),
        seeds,
        UNIT_SEEDS.len(),
        started.elapsed().as_secs_f64()
    );
    println!(
        "Motion-bias sweep: heading error in degrees, `median / worst` per cell (robot: at the end \
         of the paper's test; room: the largest error at the end of a straight run). Columns: the \
         robot's z shift in motion, deg/s. `fan`: the fan and brushes run through the pauses and \
         idle stops. `failed`: calibrate refused.\n"
    );
    let mut header = String::from("| case | shift | pauses | target |");
    let mut rule = String::from("|---|---|---|---|");
    for s in SHIFTS {
        if s.abs() > TARGET_SHIFT_DPS {
            header.push_str(&format!(" {s:+} (beyond) |"));
        } else {
            header.push_str(&format!(" {s:+} |"));
        }
        rule.push_str("---|");
    }
    header.push_str(&format!(
        " all within +-{TARGET_SHIFT_DPS} | wrong snaps (pulled runs > 3 deg further off, all shifts) |"
    ));
    rule.push_str("---|---|");
    println!("{header}\n{rule}");
    for case in Case::ALL {
        for kind in [Kind::VibrationPower, Kind::Constant] {
            for fan in [false, true] {
                let pick = |si: Option<usize>| -> Vec<&Outcome> {
                    results
                        .iter()
                        .filter(|(j, _)| {
                            let (c, w, s, _) = &jobs[*j];
                            *c == case
                                && w.kind == kind
                                && w.fan == fan
                                && si.map_or(SHIFTS[*s].abs() <= TARGET_SHIFT_DPS, |si| *s == si)
                        })
                        .map(|(_, o)| o)
                        .collect()
                };
                let show = |os: &[&Outcome]| -> String {
                    let ok: Vec<Score> =
                        os.iter().filter_map(|o| o.as_ref().ok().copied()).collect();
                    let failed = os.len() - ok.len();
                    let mut c = if ok.is_empty() {
                        "-".to_string()
                    } else {
                        cell(&ok, |s| s.final_deg)
                    };
                    if failed > 0 {
                        c.push_str(&format!(" ({failed} failed)"));
                    }
                    c
                };
                let mut line = format!(
                    "| {} | {} | {} | {} |",
                    case.name(),
                    kind.name(),
                    if fan { "fan" } else { "quiet" },
                    case.target(fan)
                );
                for si in 0..SHIFTS.len() {
                    line.push_str(&format!(" {} |", show(&pick(Some(si)))));
                }
                let all = pick(None);
                let every: Vec<&Outcome> =
                    (0..SHIFTS.len()).flat_map(|si| pick(Some(si))).collect();
                let ok = || every.iter().filter_map(|o| o.as_ref().ok());
                let snaps: u32 = ok().map(|s| s.wrong_snaps).sum();
                let drifting: u32 = ok().map(|s| s.pulled_drifting).sum();
                line.push_str(&format!(" {} | {snaps} ({drifting}) |", show(&all)));
                println!("{line}");
            }
        }
    }
    // The heading std's honesty per row, over all its shifts.
    let mut honesty_rows: Vec<(String, Vec<Score>)> = Vec::new();
    for case in Case::ALL {
        for kind in [Kind::VibrationPower, Kind::Constant] {
            for fan in [false, true] {
                let ok: Vec<Score> = results
                    .iter()
                    .filter(|(j, _)| {
                        let (c, w, _, _) = &jobs[*j];
                        *c == case && w.kind == kind && w.fan == fan
                    })
                    .filter_map(|(_, o)| o.as_ref().ok().copied())
                    .collect();
                honesty_rows.push((
                    format!(
                        "{}, {}, {}",
                        case.name(),
                        kind.name(),
                        if fan { "fan" } else { "quiet" }
                    ),
                    ok,
                ));
            }
        }
    }
    println!();
    print_honesty(honesty_rows.iter().map(|(l, s)| (l.as_str(), s.as_slice())));
    let errors: Vec<&String> = results
        .iter()
        .filter_map(|(_, o)| o.as_ref().err())
        .collect();
    if let Some(e) = errors.first() {
        println!(
            "\n{} calibration(s) refused; the first said: {e}",
            errors.len()
        );
    }
    coverage(args, true);
    coverage(args, false);
}

/// Per term of one unit's fit: (value, standard error, truth); `None` when
/// refused or without a standard error.
type Terms = [Option<(f64, f64, f64)>; 4];

/// Whether `calibrate`'s standard errors hold: over drawn units (each with
/// its own motion-bias shift and split), the README's procedure (one spin,
/// one seed test at half the vibration, the fan through the pauses), the
/// share of fitted terms within 3 standard errors of the simulator's truth.
/// Terms: tilt_xz, tilt_yz, scale_z (at the runs' temperature) and the bias
/// in motion at the robot's vibration (k0 + k_vibration x the spin's mean
/// vibration while turning, its standard error with the two terms'
/// correlation counted; until 2026-12-18 the high end of the rows'
/// vibration, which sits above the robot's level: the fit looked twice as
/// far off as it is, and the terms were added as if independent).
pub(super) fn coverage(args: &Args, fan: bool) {
    use l3gd20d::sim::simulate_records;
    let units: u64 = if args.quick { 10 } else { 40 };
    let started = Instant::now();
    let ids: Vec<u64> = (1..=units).collect();
    let out: Vec<(u64, Terms)> = par_map(&ids, args.threads, |&u| {
        let mk = |kind: ProfileKind, seed: u64| {
            let mut s = SimSpec::new(kind, seed);
            s.unit = UnitParams::draw(u);
            s.unit_label = u.to_string();
            s.options.still_s = STILL_S;
            s.fan_through_pauses = fan;
            // Diagnosis: L3GD20D_COVERAGE_OFF (the names of
            // L3GD20D_SWEEP_OFF) switches them off in the calibration runs.
            if let Err(e) = switch_off_by("L3GD20D_COVERAGE_OFF", &mut s) {
                panic!("{e}");
            }
            // Diagnosis: L3GD20D_COVERAGE_SHIFT_SCALE=F multiplies both
            // parts of each unit's bias in motion (2: up to 2 dps).
            match env_f64("L3GD20D_COVERAGE_SHIFT_SCALE") {
                Ok(Some(f)) => {
                    s.unit.rectification_z_dps *= f;
                    s.unit.rectification_offset_dps *= f;
                }
                Ok(None) => {}
                Err(e) => panic!("{e}"),
            }
            s
        };
        let mut spin = mk(ProfileKind::Spin, 7 * CAL_SEED_OFFSET + u);
        spin.options.both_ways = true;
        let mut low = mk(ProfileKind::SeedTest, 8 * CAL_SEED_OFFSET + u);
        low.vibration_dps = CAL_LOW_VIBRATION_DPS;
        let mut temps = Vec::new();
        let inputs: Vec<FitInput> = [(&spin, 3600.0), (&low, 21600.0)]
            .iter()
            .map(|(spec, turned)| {
                let rows = simulate_records(spec);
                let src = rows.source();
                let mid = src.profile().duration_s / 2.0;
                temps.push((spec.unit.temperature_c(src.ambient_c(), mid), *turned));
                let sens = spec.sensitivity_dps();
                FitInput {
                    name: spec.kind.name().into(),
                    sensitivity_dps: sens,
                    records: rows.collect(),
                    expected_net_rotation_deg: None,
                }
            })
            .collect();
        let res = match fit(&inputs, &FitOptions::default()) {
            Ok(f) => {
                let w: f64 = temps.iter().map(|t| t.1).sum();
                let temp = temps.iter().map(|t| t.0 * t.1).sum::<f64>() / w;
                let (txz, tyz, sz) = truth_geometry(&spin.unit, temp);
                let shift = spin.unit.motion_bias_shift_dps();
                // The simulator's shift is defined at the robot's rocking
                // level, which the spin runs at.
                let v = turning_vibration(&inputs[0], spin.odr_hz);
                let mb = f.motion_bias_at(v);
                // k0's and k_vibration's correlation counted.
                let mb_se = f.motion_bias_se_at(v).unwrap_or(0.0);
                let t = |e: &l3gd20d::calib::Estimate, truth: f64| {
                    e.std_err.map(|se| (e.value, se, truth))
                };
                [
                    t(&f.tilt_xz, txz),
                    t(&f.tilt_yz, tyz),
                    t(&f.scale_z, sz),
                    Some((mb, mb_se, shift)),
                ]
            }
            Err(_) => [None; 4],
        };
        (u, res)
    });
    // Diagnosis: L3GD20D_COVERAGE_UNITS=1 prints each unit's terms.
    if std::env::var_os("L3GD20D_COVERAGE_UNITS").is_some() {
        for (u, r) in &out {
            eprintln!("unit {u} fan {fan}: {r:?}");
        }
    }
    let names = [
        "tilt_xz",
        "tilt_yz",
        "scale_z",
        "bias in motion at the robot's vibration",
    ];
    println!(
        "\ncalibrate's standard errors over {units} drawn units (spin + seed test at {CAL_LOW_VIBRATION_DPS} dps, \
         {}; {:.0} s): share of fits within 3 standard errors of the truth, and the \
         median |error| / standard error\n",
        if fan {
            "fan through pauses"
        } else {
            "quiet pauses: the motors stop"
        },
        started.elapsed().as_secs_f64()
    );
    println!("| term | within 3 se | median |error|/se | refused |\n|---|---|---|---|");
    let (mut all_in, mut all_n) = (0usize, 0usize);
    for (k, name) in names.iter().enumerate() {
        let mut z: Vec<f64> = out
            .iter()
            .filter_map(|(_, r)| r[k])
            .map(|(v, se, t)| {
                if se > 0.0 {
                    (v - t).abs() / se
                } else {
                    f64::INFINITY
                }
            })
            .collect();
        let refused = out.iter().filter(|(_, r)| r[k].is_none()).count();
        let inside = z.iter().filter(|&&x| x <= 3.0).count();
        all_in += inside;
        all_n += z.len();
        let med = super::median(&mut z);
        println!(
            "| {name} | {inside} / {} ({:.0} %) | {med:.2} | {refused} |",
            z.len(),
            100.0 * inside as f64 / z.len().max(1) as f64
        );
    }
    println!(
        "| all | {all_in} / {all_n} ({:.0} %) | | |",
        100.0 * all_in as f64 / all_n.max(1) as f64
    );
}

/// The mean vibration the default pipeline measures while `input` turns,
/// (deg/s)^2: the level the fit's k_vibration is per unit of.
fn turning_vibration(input: &FitInput, odr_hz: f64) -> f64 {
    use l3gd20d::pipeline::{DeviceInfo, Pipeline, PipelineConfig, PipelineInit};
    use l3gd20d::sample::MotionState;
    let device = DeviceInfo {
        sensitivity_dps: input.sensitivity_dps,
        odr_hz,
    };
    let mut p = Pipeline::new(PipelineConfig::default(), device, PipelineInit::default());
    let (mut sum, mut n) = (0.0f64, 0.0f64);
    for r in &input.records {
        let o = p.push(&l3gd20d::replay::record_to_sample(r));
        if o.motion_state == MotionState::Turning && o.vibration.is_finite() {
            sum += o.vibration;
            n += 1.0;
        }
    }
    if n > 0.0 { sum / n } else { 0.0 }
}

/// The fit's tilt (x and y on z) and scale_z (the projected yaw over the
/// true yaw) of a unit for a pure yaw at a temperature: from its mounting,
/// scale errors and cross-axis sensitivity.
fn truth_geometry(u: &UnitParams, temp_c: f64) -> (f64, f64, f64) {
    let r = u.body_to_sensor();
    let axis = [r[0][2], r[1][2], r[2][2]];
    let o: Vec<f64> = (0..3)
        .map(|i| {
            let gain = 1.0 + u.scale_error[i] + u.scale_temp_coeff_per_c[i] * (temp_c - 25.0);
            let cross: f64 = (0..3)
                .filter(|&j| j != i)
                .map(|j| u.cross_axis[i][j] * axis[j])
                .sum();
            gain * axis[i] + cross
        })
        .collect();
    let (a, b) = (o[0] / o[2], o[1] / o[2]);
    let norm = (1.0 + a * a + b * b).sqrt();
    (a, b, (a * o[0] + b * o[1] + o[2]) / norm)
}
