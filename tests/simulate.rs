//! `l3gd20d simulate` and the simulator's model, end to end.

use std::path::Path;
use std::process::Command;

use l3gd20d::recording::Record;
use l3gd20d::signal::SignalSource;
use l3gd20d::sim::noise::output_noise_sigma;
use l3gd20d::sim::{ProfileKind, SimSource, SimSpec, UnitParams, simulate_records};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_l3gd20d"))
}

fn simulate(args: &[&str], out: &Path) -> std::process::Output {
    bin()
        .arg("simulate")
        .args(args)
        .arg("--output")
        .arg(out)
        .output()
        .expect("run l3gd20d")
}

/// Metadata pairs and rows (t_s, raw, temp, truth) of a simulated file.
struct Parsed {
    meta: Vec<(String, String)>,
    rows: Vec<(f64, [i16; 3], i8, f64)>,
}

impl Parsed {
    fn get(&self, k: &str) -> &str {
        &self
            .meta
            .iter()
            .find(|(a, _)| a == k)
            .unwrap_or_else(|| panic!("no {k}"))
            .1
    }
}

fn parse(text: &str) -> Parsed {
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("# l3gd20 recording v1"));
    let mut meta = Vec::new();
    let mut rows = Vec::new();
    for l in lines {
        if let Some(m) = l.strip_prefix("# ") {
            if m.split_whitespace().all(|w| w.contains('=')) {
                for w in m.split_whitespace() {
                    let (k, v) = w.split_once('=').unwrap();
                    meta.push((k.to_string(), v.to_string()));
                }
            } else {
                let (k, v) = m.split_once('=').unwrap();
                meta.push((k.to_string(), v.to_string()));
            }
        } else if l.starts_with("t_s,") {
            assert_eq!(l, "t_s,gx_raw,gy_raw,gz_raw,temp_raw,truth_heading_deg");
        } else {
            let f: Vec<&str> = l.split(',').collect();
            rows.push((
                f[0].parse().unwrap(),
                [
                    f[1].parse().unwrap(),
                    f[2].parse().unwrap(),
                    f[3].parse().unwrap(),
                ],
                f[4].parse().unwrap(),
                f[5].parse().unwrap(),
            ));
        }
    }
    Parsed { meta, rows }
}

fn quiet_ideal(kind: ProfileKind) -> SimSpec {
    let mut s = SimSpec::new(kind, 1);
    s.unit = UnitParams::ideal();
    s.noise = false;
    s.vibration_dps = 0.0;
    s
}

#[test]
fn same_seed_gives_a_byte_identical_file_and_another_seed_does_not() {
    let d = tempfile::tempdir().unwrap();
    let (a, b, c) = (d.path().join("a"), d.path().join("b"), d.path().join("c"));
    let args = ["spin", "--turns", "1", "--seed", "4"];
    assert!(simulate(&args, &a).status.success());
    assert!(simulate(&args, &b).status.success());
    assert!(
        simulate(&["spin", "--turns", "1", "--seed", "5"], &c)
            .status
            .success()
    );
    let (a, b, c) = (
        std::fs::read(a).unwrap(),
        std::fs::read(b).unwrap(),
        std::fs::read(c).unwrap(),
    );
    assert_eq!(a, b);
    assert_ne!(a, c);
}

#[test]
fn file_truth_and_row_count_follow_the_profile_and_the_real_rate() {
    let d = tempfile::tempdir().unwrap();
    let f = d.path().join("spin.csv");
    let out = simulate(&["spin", "--turns", "2", "--unit-seed", "3"], &f);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stderr).contains("rows"));
    let p = parse(&std::fs::read_to_string(&f).unwrap());
    assert_eq!(p.get("odr_hz"), "95");
    assert_eq!(p.get("fs_dps"), "250");
    assert_eq!(p.get("device"), "simulated-l3gd20");
    assert_eq!(p.get("source"), "l3gd20d simulate");
    assert_eq!(p.get("profile"), "spin");
    assert_eq!(p.get("unit_seed"), "3");
    assert_eq!(p.get("expected_net_rotation_deg"), "720");
    let real: f64 = p.get("sim_real_odr_hz").parse().unwrap();
    let dur: f64 = p.get("duration_s").parse().unwrap();
    assert_ne!(real, 95.0);
    assert_eq!(p.rows.len() as u64, (dur * real).ceil() as u64);
    let last = p.rows.last().unwrap();
    assert!((last.3 - 720.0).abs() < 1e-6);
    // t_s from 0, strictly increasing, at the real rate (not the nominal one).
    assert_eq!(p.rows[0].0, 0.0);
    assert!(p.rows.windows(2).all(|w| w[1].0 > w[0].0));
    let period = last.0 / (p.rows.len() - 1) as f64;
    assert!((period * real - 1.0).abs() < 1e-5, "{period} vs 1/{real}");
    // Batch stamping jitter: spacing varies by tens of microseconds.
    let dts: Vec<f64> = p.rows.windows(2).map(|w| w[1].0 - w[0].0).collect();
    let spread = dts.iter().cloned().fold(0.0, f64::max) - dts.iter().cloned().fold(1.0, f64::min);
    assert!(spread > 10e-6 && spread < 400e-6, "{spread}");
}

#[test]
fn seed_test_truth_peaks_at_360_and_ends_at_zero_in_the_file() {
    let d = tempfile::tempdir().unwrap();
    let f = d.path().join("st.csv");
    assert!(
        simulate(&["seed-test", "--cycles", "2"], &f)
            .status
            .success()
    );
    let p = parse(&std::fs::read_to_string(&f).unwrap());
    let peak = p.rows.iter().map(|r| r.3).fold(f64::MIN, f64::max);
    assert!((peak - 360.0).abs() < 0.01, "{peak}");
    assert!(p.rows.last().unwrap().3.abs() < 1e-6);
    assert_eq!(p.get("expected_net_rotation_deg"), "0");
}

#[test]
fn stdout_output_is_the_same_recording() {
    let d = tempfile::tempdir().unwrap();
    let f = d.path().join("s.csv");
    assert!(
        simulate(&["static", "--minutes", "0.05"], &f)
            .status
            .success()
    );
    let out = bin()
        .args(["simulate", "static", "--minutes", "0.05", "-o", "-"])
        .output()
        .unwrap();
    assert!(out.status.success());
    assert_eq!(out.stdout, std::fs::read(&f).unwrap());
}

#[test]
fn invalid_flags_exit_2_naming_the_flag() {
    let d = tempfile::tempdir().unwrap();
    let f = d.path().join("x.csv");
    let cases: &[(&[&str], &str)] = &[
        (&["walk"], "unknown profile"),
        (&["static", "--odr", "100"], "--odr"),
        (&["static", "--fs", "300"], "--fs"),
        (&["room", "--vibration", "loud"], "--vibration"),
        (&["room", "--minutes", "-1"], "--minutes"),
        (&["room", "--minutes", "nan"], "--minutes"),
        (&["seed-test", "--minutes", "3"], "--minutes"),
        (&["spin", "--tilt-deg", "45"], "--tilt-deg"),
        (&["spin", "--bandwidth-hz", "50"], "--bandwidth-hz"),
        (
            &["static", "--minutes", "1", "--bump-at", "70"],
            "--bump-at",
        ),
        (&["static", "--unit", "best"], "--unit"),
        (&["static", "--noise-density", "-0.1"], "--noise-density"),
        (&["static", "--fifo-batch", "40"], "--fifo-batch"),
        (&["spin", "--cycles", "3"], "--cycles"),
        (
            &["spin", "--vibration-z-noise", "1.5"],
            "--vibration-z-noise",
        ),
    ];
    for (args, needle) in cases {
        let out = simulate(args, &f);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
        assert!(!f.exists(), "{args:?} left a file");
    }
}

#[test]
fn the_vibration_noise_on_z_is_an_option_and_the_truth_says_it() {
    let d = tempfile::tempdir().unwrap();
    let f = d.path().join("z.csv");
    let args = ["seed-test", "--cycles", "1", "--unit-seed", "3"];
    let noisy = [&args[..], &["--vibration-z-noise", "0.3"]].concat();
    assert!(simulate(&noisy, &f).status.success());
    let p = parse(&std::fs::read_to_string(&f).unwrap());
    assert_eq!(p.get("sim_vibration_z_noise_ratio"), "0.3");
    // Driving (not turning): the z counts spread far more than the drawn
    // unit's few percent make them.
    let spread = |p: &Parsed| {
        let z: Vec<f64> = p
            .rows
            .iter()
            .filter(|r| r.0 > 11.0 && r.0 < 11.3)
            .map(|r| f64::from(r.1[2]))
            .collect();
        let m = z.iter().sum::<f64>() / z.len() as f64;
        (z.iter().map(|v| (v - m).powi(2)).sum::<f64>() / z.len() as f64).sqrt()
    };
    let loud = spread(&p);
    assert!(simulate(&args, &f).status.success());
    let drawn = parse(&std::fs::read_to_string(&f).unwrap());
    assert!(loud > 2.0 * spread(&drawn), "{loud} vs {}", spread(&drawn));
}

#[test]
fn an_unwritable_output_fails_without_leaving_a_file() {
    let d = tempfile::tempdir().unwrap();
    let f = d.path().join("no-such-dir").join("x.csv");
    let out = simulate(&["static", "--minutes", "0.05"], &f);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no-such-dir"));
    assert!(!f.exists());
}

#[test]
fn still_output_is_the_zero_rate_level_at_the_die_temperature() {
    let mut s = SimSpec::new(ProfileKind::Static, 2);
    s.options.minutes = 2.0;
    s.noise = false;
    s.unit = UnitParams::typical();
    s.unit.warmup_tau_s = 30.0;
    s.ambient_c = Some(21.0);
    let sens = s.sensitivity_dps();
    let u = s.unit.clone();
    let dt = 1.0 / s.real_odr_hz();
    for (k, r) in simulate_records(&s).enumerate() {
        let t = k as f64 * dt;
        let temp = u.temperature_c(21.0, t);
        let want = u.zero_rate_dps(temp);
        for (a, w) in want.iter().enumerate() {
            let got = f64::from(r.raw[a]) * sens;
            // Half a count of quantisation, plus the low-pass lag on the warm-up.
            assert!(
                (got - w).abs() <= sens * 0.5 + 1e-4,
                "t={t} axis {a}: {got} vs {w}"
            );
        }
        assert_eq!(r.temp_raw, l3gd20d::signal::temp_to_raw(temp));
    }
}

#[test]
fn still_noise_spread_matches_the_density_through_the_chip_filter() {
    let mut s = SimSpec::new(ProfileKind::Static, 3);
    s.options.minutes = 1.0;
    s.unit = UnitParams::typical();
    s.unit.warmup_degc = 0.0;
    let sens = s.sensitivity_dps();
    let z: Vec<f64> = simulate_records(&s)
        .map(|r| f64::from(r.raw[2]) * sens)
        .collect();
    let mean = z.iter().sum::<f64>() / z.len() as f64;
    let sd = (z.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / z.len() as f64).sqrt();
    let want = (output_noise_sigma(0.03, 1.0 / s.real_odr_hz(), s.bandwidth_hz).powi(2)
        + sens * sens / 12.0)
        .sqrt();
    assert!((sd / want - 1.0).abs() < 0.06, "{sd} vs {want}");
    // The mean is the zero-rate level plus this power-up's change, within the bias walk.
    let src = SimSource::new(&s);
    let zr = s.unit.zero_rate_dps(src.ambient_c())[2] + src.turn_on_dps()[2];
    assert!((mean - zr).abs() < 0.06, "{mean} vs {zr}");
}

fn plateau(s: &SimSpec, from: f64, to: f64) -> Vec<Record> {
    simulate_records(s)
        .filter(|r| r.t_s > from && r.t_s < to)
        .collect()
}

#[test]
fn quantisation_and_saturation_follow_each_full_scale() {
    for (fs, want) in [(250u32, 32767i16), (500, 17143), (2000, 4286)] {
        let mut s = quiet_ideal(ProfileKind::Spin);
        s.fs_dps = fs;
        s.options.turns = 2;
        s.options.turn_rate_dps = 300.0;
        let rows = plateau(&s, 11.0, 12.0);
        assert!(!rows.is_empty());
        for r in &rows {
            assert_eq!(r.raw, [0, 0, want], "fs {fs}");
        }
        let still = plateau(&s, 1.0, 9.0);
        assert!(still.iter().all(|r| r.raw == [0, 0, 0]));
    }
    let mut s = quiet_ideal(ProfileKind::Spin);
    s.options.turn_rate_dps = 300.0;
    s.options.turns = -1;
    assert!(plateau(&s, 10.5, 11.0).iter().all(|r| r.raw[2] == -32768));
}

#[test]
fn tilt_puts_the_yaw_rate_on_x_and_y_during_a_turn() {
    let mut s = quiet_ideal(ProfileKind::Spin);
    s.unit.tilt_deg = 2.0;
    s.unit.tilt_azimuth_deg = 30.0;
    let sens = s.sensitivity_dps();
    let st = 2f64.to_radians().sin();
    for r in plateau(&s, 11.0, 13.0) {
        let x = f64::from(r.raw[0]) * sens;
        let y = f64::from(r.raw[1]) * sens;
        assert!(
            (x - 90.0 * st * 30f64.to_radians().cos()).abs() <= sens,
            "{x}"
        );
        assert!(
            (y - 90.0 * st * 30f64.to_radians().sin()).abs() <= sens,
            "{y}"
        );
    }
}

#[test]
fn vibration_rectification_shifts_z_only_while_the_motors_run() {
    let mut s = quiet_ideal(ProfileKind::SeedTest);
    s.options.cycles = 2;
    s.vibration_dps = l3gd20d::sim::noise::ROBOT_VIBRATION_DPS;
    s.unit.rectification_z_dps = -0.5;
    let sens = s.sensitivity_dps();
    let mean_z = |rows: &[Record]| {
        rows.iter().map(|r| f64::from(r.raw[2]) * sens).sum::<f64>() / rows.len() as f64
    };
    // First left turn: plateau from 10.15 s to 14.0 s at +90 dps.
    let turn = plateau(&s, 10.8, 13.9);
    assert!(
        (mean_z(&turn) - (90.0 - 0.5)).abs() < 0.01,
        "{}",
        mean_z(&turn)
    );
    let sd_x = {
        let xs: Vec<f64> = turn.iter().map(|r| f64::from(r.raw[0]) * sens).collect();
        let m = xs.iter().sum::<f64>() / xs.len() as f64;
        (xs.iter().map(|v| (v - m).powi(2)).sum::<f64>() / xs.len() as f64).sqrt()
    };
    assert!(sd_x > 1.0, "the robot rocks about x: {sd_x}");
    let still = plateau(&s, 0.0, 9.9);
    assert_eq!(mean_z(&still), 0.0);
    s.vibration_dps = 0.0;
    assert!((mean_z(&plateau(&s, 10.8, 13.9)) - 90.0).abs() <= sens / 2.0);
}

#[test]
fn the_source_serves_the_mock_device_at_its_own_sample_times() {
    let s = SimSpec::new(ProfileKind::Spin, 7);
    let mut a = SimSource::new(&s);
    let mut b = SimSource::new(&s);
    let times: Vec<f64> = (0..2000)
        .map(|k| k as f64 * 0.0105 + 1e-5 * (k % 3) as f64)
        .collect();
    for &t in &times {
        let (x, y) = (a.sample(t), b.sample(t));
        assert_eq!(x, y);
        assert!(x.rate_dps.iter().all(|v| v.is_finite()));
    }
    assert!((a.sample(15.0).truth_heading_deg - b.profile().at(15.0).heading_deg).abs() < 1e-12);
}

/// Start-up bias removal (mean of z over the first 10 s) and integration
/// with dt from t_s: what the paper starts from.
fn plain_integration_error(s: &SimSpec) -> f64 {
    let sens = s.sensitivity_dps();
    let rows: Vec<Record> = simulate_records(s).collect();
    let still: Vec<f64> = rows
        .iter()
        .filter(|r| r.t_s < 10.0)
        .map(|r| f64::from(r.raw[2]))
        .collect();
    let bias = still.iter().sum::<f64>() / still.len() as f64;
    let mut h = 0.0;
    for w in rows.windows(2) {
        h += (f64::from(w[1].raw[2]) - bias) * sens * (w[1].t_s - w[0].t_s);
    }
    h - rows.last().unwrap().truth_heading_deg.unwrap()
}

#[test]
fn plain_integration_of_a_robot_seed_test_is_off_by_several_degrees() {
    let mut errors = Vec::new();
    for seed in 1..=5 {
        let mut s = SimSpec::new(ProfileKind::SeedTest, seed);
        s.unit = UnitParams::draw(seed);
        let e = plain_integration_error(&s);
        eprintln!("seed {seed}: plain integration final error {e:+.2} deg");
        errors.push(e.abs());
        // Without any noise or unit error the same integration is exact.
        let mut q = quiet_ideal(ProfileKind::SeedTest);
        q.seed = seed;
        q.stamp_jitter_us = 0.0;
        assert!(plain_integration_error(&q).abs() < 0.05);
    }
    // docs/architecture.md section 6: about 4 deg median on the robot; the angle random
    // walk alone is about 0.5 deg, so a median of 1.5 deg is already
    // well past noise.
    errors.sort_by(f64::total_cmp);
    assert!(
        errors[2] > 1.5,
        "median plain-integration error {:.2} deg",
        errors[2]
    );
}
