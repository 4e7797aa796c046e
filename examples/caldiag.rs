//! Diagnostic (not a benchmark): per seed and unit, what `calibrate` fits on
//! the calibration runs against the simulated unit's true parameters, and the
//! paper test's final error with each part of the calibration left out.
//! Uses the simulator's true unit parameters, so it is for diagnosis only:
//! nothing here feeds the pipeline or `calibrate`.
//!
//! ```text
//! cargo run --release --example caldiag -- [turntable|robot] [SEEDS]
//!     fit vs truth, and the error with each part of the calibration left out
//! ... -- [turntable|robot] SEEDS budget      error budget, uncalibrated
//! ... -- [turntable|robot] SEEDS budgetcal   error budget, after calibrate
//! ... -- [turntable|robot] SEEDS variants    Kalman bias random walk variants
//! ... -- [turntable|robot] SEEDS k0 UNIT     k0 fitted from one run at a time
//! ... -- robot SEEDS room                    uncalibrated room: the worst straight-run ends
//! ```

use l3gd20d::calib::{FitInput, FitOptions, Fitted, fit};
use l3gd20d::pipeline::{Calibration, DeviceInfo, Pipeline, PipelineConfig, PipelineInit};
use l3gd20d::recording::Record;
use l3gd20d::replay::record_to_sample;
use l3gd20d::sim::noise::TURNTABLE_VIBRATION_DPS;
use l3gd20d::sim::{ProfileKind, SimSpec, UnitParams, simulate_records};

fn spec(kind: ProfileKind, turntable: bool, seed: u64, unit: u64, minutes: f64) -> SimSpec {
    let mut s = SimSpec::new(kind, seed);
    s.unit = UnitParams::draw(unit);
    s.unit_label = unit.to_string();
    s.options.minutes = minutes;
    s.options.still_s = 11.0;
    if turntable {
        s.on_turntable();
    }
    s
}

fn recs(s: &SimSpec) -> (Vec<Record>, DeviceInfo) {
    let d = DeviceInfo {
        sensitivity_dps: s.sensitivity_dps(),
        odr_hz: s.odr_hz,
    };
    (simulate_records(s).collect(), d)
}

fn final_err(recs: &[Record], d: &DeviceInfo, cal: Option<&Calibration>) -> f64 {
    let init = PipelineInit {
        calibration: cal.cloned().unwrap_or_default(),
        ..PipelineInit::default()
    };
    let mut p = Pipeline::new(PipelineConfig::default(), d.clone(), init);
    let mut last = 0.0;
    for r in recs {
        last = p.push(&record_to_sample(r)).heading_deg;
    }
    last - recs.last().unwrap().truth_heading_deg.unwrap()
}

/// What `calibrate` fits for one unit from its separate calibration runs:
/// `cal_runs()` paper tests (other seeds) and a 10-minute still warm-up,
/// each simulated with `edit` applied.
fn calibration_fit(turntable: bool, seed: u64, unit: u64, edit: impl Fn(&mut SimSpec)) -> Fitted {
    let input = |mut sp: SimSpec| {
        edit(&mut sp);
        let (r, d) = recs(&sp);
        FitInput {
            name: "x".into(),
            sensitivity_dps: d.sensitivity_dps,
            records: r,
            expected_net_rotation_deg: None,
        }
    };
    let mut all: Vec<FitInput> = (0..cal_runs())
        .map(|k| {
            input(spec(
                ProfileKind::SeedTest,
                turntable,
                seed + (1 + k) * 10_000,
                unit,
                0.0,
            ))
        })
        .collect();
    all.push(input(spec(
        ProfileKind::Static,
        false,
        seed + 90_000,
        unit,
        10.0,
    )));
    fit(&all, &FitOptions::default()).unwrap()
}

/// Calibration turn runs per fit: `L3GD20D_CAL_RUNS` (default 3).
fn cal_runs() -> u64 {
    std::env::var("L3GD20D_CAL_RUNS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(3)
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let turntable = args.get(1).is_none_or(|a| a == "turntable");
    let seeds: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(5);
    if args.get(3).is_some_and(|a| a == "budget") {
        budget(turntable, seeds, false);
        return;
    }
    if args.get(3).is_some_and(|a| a == "budgetcal") {
        budget(turntable, seeds, true);
        return;
    }
    if args.get(3).is_some_and(|a| a == "k0") {
        let unit = args.get(4).and_then(|s| s.parse().ok()).unwrap_or(202);
        let list: Vec<u64> = (1..=seeds).chain((1..=seeds).map(|s| s + 10_000)).collect();
        k0_spread(turntable, unit, &list);
        return;
    }
    if args.get(3).is_some_and(|a| a == "room") {
        room(seeds);
        return;
    }
    if args.get(3).is_some_and(|a| a == "variants") {
        variants(turntable, seeds);
        return;
    }
    println!(
        "seed unit | fit: scale_z tilt k0 kv kt bias_tempco | truth: 1/(1+se_z) rect_off rect_z*p tc_z | err: none full -scale -tilt -mb -tempco"
    );
    for unit in [101u64, 202] {
        for seed in 1..=seeds {
            let u = UnitParams::draw(unit);
            let f = calibration_fit(turntable, seed, unit, |_| {});
            let cal = f.calibration();
            let (r, d) = recs(&spec(ProfileKind::SeedTest, turntable, seed, unit, 0.0));
            let lvl = if turntable {
                TURNTABLE_VIBRATION_DPS
            } else {
                4.0
            };
            let p = (lvl / 4.0f64).powi(2);
            let e = |s: Option<&Estimate>| {
                s.map_or("-".to_string(), |e| {
                    format!("{:.4}±{:.4}", e.value, e.std_err.unwrap_or(f64::NAN))
                })
            };
            use l3gd20d::calib::Estimate;
            let mut no_scale = cal.clone();
            no_scale.scale = [1.0; 3];
            let mut no_tilt = cal.clone();
            no_tilt.tilt = None;
            let mut no_mb = cal.clone();
            no_mb.motion_bias.clear();
            let mut no_tc = cal.clone();
            no_tc.bias_tempco_dps_per_c = None;
            println!(
                "{seed} {unit} | {} {:?} {} {} {} {} | {:.5} {:.4} {:.4} {:.4} | {:.2} {:.2} {:.2} {:.2} {:.2} {:.2}",
                e(Some(&f.scale_z)),
                cal.tilt
                    .map(|t| [(t[0] * 1e4).round() / 1e4, (t[1] * 1e4).round() / 1e4]),
                e(Some(&f.k0_dps)),
                e(f.k_vibration.as_ref()),
                e(f.k_temperature.as_ref()),
                e(f.bias_tempco.as_ref()),
                1.0 / (1.0 + u.scale_error[2]),
                u.rectification_offset_dps,
                u.rectification_z_dps * p,
                u.temp_coeff_dps_per_c[2],
                final_err(&r, &d, None),
                final_err(&r, &d, Some(&cal)),
                final_err(&r, &d, Some(&no_scale)),
                final_err(&r, &d, Some(&no_tilt)),
                final_err(&r, &d, Some(&no_mb)),
                final_err(&r, &d, Some(&no_tc)),
            );
            for n in &f.notes {
                println!("   {n}");
            }
            println!(
                "   mb table {:?} scale {:?}",
                cal.motion_bias
                    .iter()
                    .map(|m| (m.vibration, m.offset_dps))
                    .collect::<Vec<_>>(),
                cal.scale
            );
        }
    }
}

/// Error budget: the uncalibrated pipeline's final error on the paper test
/// with one simulated error source switched off at a time (diagnosis only).
fn budget(turntable: bool, seeds: u64, with_cal: bool) {
    type Edit = fn(&mut SimSpec);
    let edits: [(&str, Edit); 10] = [
        ("all", |_| {}),
        ("-drifts", |s| {
            s.unit.bias_instability_dps = [0.0; 3];
            s.unit.warmup_degc = 0.0;
        }),
        ("-white-drifts", |s| {
            s.unit.noise_density = [0.0; 3];
            s.unit.bias_instability_dps = [0.0; 3];
            s.unit.warmup_degc = 0.0;
        }),
        ("-bias_instab", |s| s.unit.bias_instability_dps = [0.0; 3]),
        ("-warmup", |s| s.unit.warmup_degc = 0.0),
        ("-white", |s| s.unit.noise_density = [0.0; 3]),
        ("-rectif", |s| {
            s.unit.rectification_z_dps = 0.0;
            s.unit.rectification_offset_dps = 0.0;
            s.unit.rectification_xy_dps = [0.0; 2];
        }),
        ("-scale", |s| {
            s.unit.scale_error = [0.0; 3];
            s.unit.scale_temp_coeff_per_c = [0.0; 3];
        }),
        ("-cross", |s| s.unit.cross_axis = [[0.0; 3]; 3]),
        ("-vibznoise", |s| s.unit.vibration_z_noise_ratio = 0.0),
    ];
    print!("seed unit");
    for (n, _) in &edits {
        print!(" {n:>12}");
    }
    println!();
    let mut cols: Vec<Vec<f64>> = vec![Vec::new(); edits.len()];
    for unit in [101u64, 202] {
        for seed in 1..=seeds {
            print!("{seed} {unit}");
            for (k, (_, e)) in edits.iter().enumerate() {
                let mut s = spec(ProfileKind::SeedTest, turntable, seed, unit, 0.0);
                e(&mut s);
                let (r, d) = recs(&s);
                let cal = with_cal.then(|| calibration_fit(turntable, seed, unit, e).calibration());
                let v = final_err(&r, &d, cal.as_ref());
                cols[k].push(v);
                print!(" {v:>12.2}");
            }
            println!();
        }
    }
    print!("rms      ");
    for c in &cols {
        let rms = (c.iter().map(|v| v * v).sum::<f64>() / c.len() as f64).sqrt();
        print!(" {rms:>12.2}");
    }
    println!();
}

/// Uncalibrated paper test with Kalman/stillness variants: rms and median
/// |final error| over seeds and both units, and the still share of the pauses.
pub fn variants(turntable: bool, seeds: u64) {
    let base = PipelineConfig::default();
    let mut list: Vec<(String, PipelineConfig)> = vec![("default".into(), base.clone())];
    let grid: Vec<(f64, f64, f64)> = match std::env::var("L3GD20D_KALMAN_GRID") {
        // "rw,drift_rw,drift_init;..."
        Ok(g) => g
            .split(';')
            .map(|t| {
                let v: Vec<f64> = t.split(',').map(|x| x.parse().unwrap()).collect();
                (v[0], v[1], v[2])
            })
            .collect(),
        Err(_) => vec![(0.0003, 0.0, 0.0), (0.002, 0.0, 0.0), (0.005, 0.0, 0.0)],
    };
    for (rw, qd, pd) in grid {
        let mut c = base.clone();
        c.kalman.bias_rw_dps_per_sqrt_s = rw;
        c.kalman.bias_drift_rw = qd;
        c.kalman.bias_drift_init_dps_per_s = pd;
        list.push((format!("bias_rw {rw} drift_rw {qd} drift_init {pd}"), c));
    }
    for (name, c) in list {
        let mut errs = Vec::new();
        let mut still_share = Vec::new();
        for unit in [101u64, 202] {
            for seed in 1..=seeds {
                let (r, d) = recs(&spec(ProfileKind::SeedTest, turntable, seed, unit, 0.0));
                let mut p = Pipeline::new(c.clone(), d.clone(), PipelineInit::default());
                let (mut still, mut n) = (0usize, 0usize);
                let mut last = 0.0;
                for (i, rec) in r.iter().enumerate() {
                    let o = p.push(&record_to_sample(rec));
                    last = o.heading_deg;
                    // Truth not moving after start-up: a pause.
                    if i > 0
                        && rec.t_s > 12.0
                        && rec.truth_heading_deg == r[i - 1].truth_heading_deg
                    {
                        n += 1;
                        if o.motion_state == l3gd20d::sample::MotionState::Still {
                            still += 1;
                        }
                    }
                }
                errs.push(last - r.last().unwrap().truth_heading_deg.unwrap());
                still_share.push(still as f64 / n.max(1) as f64);
            }
        }
        let rms = (errs.iter().map(|v| v * v).sum::<f64>() / errs.len() as f64).sqrt();
        let mut a: Vec<f64> = errs.iter().map(|v| v.abs()).collect();
        a.sort_by(f64::total_cmp);
        let med = 0.5 * (a[a.len() / 2 - 1] + a[a.len() / 2]);
        let share = still_share.iter().sum::<f64>() / still_share.len() as f64;
        println!(
            "{name:>16}: rms {rms:.2} median {med:.2} worst {:.2} still share of pauses {share:.2}",
            a[a.len() - 1]
        );
    }
}

/// k0 fitted from one paper-test run at a time (plus the still warm-up run).
pub fn k0_spread(turntable: bool, unit: u64, seeds: &[u64]) {
    let input = |s: &SimSpec| {
        let (r, d) = recs(s);
        FitInput {
            name: "x".into(),
            sensitivity_dps: d.sensitivity_dps,
            records: r,
            expected_net_rotation_deg: None,
        }
    };
    let still = input(&spec(ProfileKind::Static, false, 90_001, unit, 10.0));
    for &seed in seeds {
        let run = input(&spec(ProfileKind::SeedTest, turntable, seed, unit, 0.0));
        let f = fit(&[run.clone(), still.clone()], &FitOptions::default()).unwrap();
        let g = fit(
            &[run, still.clone()],
            &FitOptions {
                classifier: l3gd20d::calib::Classifier::Pipeline(Box::new({
                    let mut c = PipelineConfig::default();
                    c.motion_bias.enabled = false;
                    c
                })),
                ..FitOptions::default()
            },
        )
        .unwrap();
        print!(
            "chunk k0 {:.4} ± {:.4} | ",
            g.k0_dps.value,
            g.k0_dps.std_err.unwrap_or(0.0)
        );
        let refine = f
            .notes
            .iter()
            .find(|n| n.contains("refined"))
            .cloned()
            .unwrap_or_default();
        println!("seed {seed}: k0 {:.4} ({refine})", f.k0_dps.value);
    }
}

/// Uncalibrated room runs: the straight runs whose end error is the largest,
/// with their length, heading and whether drift elimination pulled in them.
fn room(seeds: u64) {
    use l3gd20d::sample::Flags;
    use l3gd20d::sim::profile::SegmentKind;
    println!("seed unit | worst straight-run ends: t_end dur heading err pulled");
    for unit in [101u64, 202] {
        for seed in 1..=seeds {
            let s = spec(ProfileKind::Room, false, seed, unit, 30.0);
            let rows = simulate_records(&s);
            let profile = rows.source().profile().clone();
            let d = DeviceInfo {
                sensitivity_dps: s.sensitivity_dps(),
                odr_hz: s.odr_hz,
            };
            let recs: Vec<Record> = rows.collect();
            let mut p = Pipeline::new(PipelineConfig::default(), d, PipelineInit::default());
            let outs: Vec<_> = recs.iter().map(|r| p.push(&record_to_sample(r))).collect();
            let mut ends = Vec::new();
            for seg in &profile.segments {
                if !matches!(seg.kind, SegmentKind::Straight { .. }) {
                    continue;
                }
                let a = recs.partition_point(|r| r.t_s < seg.start_s);
                let b = recs.partition_point(|r| r.t_s < seg.start_s + seg.duration_s);
                if b <= a {
                    continue;
                }
                let e = outs[b - 1].heading_deg - recs[b - 1].truth_heading_deg.unwrap();
                let pulled = outs[a..b]
                    .iter()
                    .any(|o| o.flags.contains(Flags::HDE_APPLIED));
                ends.push((
                    e,
                    seg.start_s + seg.duration_s,
                    seg.duration_s,
                    seg.heading0_deg,
                    pulled,
                ));
            }
            ends.sort_by(|x, y| y.0.abs().total_cmp(&x.0.abs()));
            print!(
                "{seed} {unit} (z scale error {:+.2} %) |",
                100.0 * UnitParams::draw(unit).scale_error[2]
            );
            for (e, t, dur, h, pulled) in ends.iter().take(4) {
                print!(
                    " {t:.0} {dur:.1} {h:.0} {e:+.2} {}",
                    if *pulled { "P" } else { "-" }
                );
            }
            println!();
        }
    }
}
