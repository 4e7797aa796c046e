//! `l3gd20d calibrate` end to end: simulated recordings on disk through the
//! binary, the written TOML back through `calib::file::load`, and refusals.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use l3gd20d::calib::{FitOptions, file, fit};
use l3gd20d::cmd::calibrate::read_input;
use l3gd20d::recording::RecordingWriter;
use l3gd20d::sim::{ProfileKind, SimSpec, UnitParams, simulate_records};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_l3gd20d"))
}

fn run(args: &[&str]) -> Output {
    bin().args(args).output().expect("the binary runs")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A unit whose motion bias is known exactly: no warm-up, no bias walk, no
/// power-up change, so the z bias in motion minus the start-up mean is the
/// rectification at the robot's level plus the motor offset.
fn steady_unit() -> UnitParams {
    let mut u = UnitParams::draw(7);
    u.warmup_degc = 0.0;
    u.bias_instability_dps = [0.0; 3];
    u.turn_on_repeat_dps = 0.0;
    u
}

fn known_motion_bias(u: &UnitParams) -> f64 {
    u.rectification_z_dps + u.rectification_offset_dps
}

/// The paper's test, shortened to `cycles` cycles (about 9 s each).
fn write_seed_test(dir: &Path, name: &str, unit: &UnitParams, seed: u64, cycles: u32) -> PathBuf {
    let mut spec = SimSpec::new(ProfileKind::SeedTest, seed);
    spec.unit = unit.clone();
    spec.options.cycles = cycles;
    write_spec(dir, name, &spec)
}

fn write_spec(dir: &Path, name: &str, spec: &SimSpec) -> PathBuf {
    let mut rows = simulate_records(spec);
    let path = dir.join(name);
    let file = std::fs::File::create(&path).unwrap();
    let mut w = RecordingWriter::new(std::io::BufWriter::new(file), rows.metadata(), true).unwrap();
    while let Some((t_ns, raw, temp, truth)) = rows.next_ns() {
        w.write_ns(t_ns, raw, temp, Some(truth)).unwrap();
    }
    w.finish().unwrap();
    path
}

#[test]
fn known_motion_bias_is_recovered_within_its_uncertainty() {
    let dir = tempfile::tempdir().unwrap();
    let u = steady_unit();
    let rec = write_seed_test(dir.path(), "cal.csv", &u, 11, 6);
    let input = read_input(&rec).unwrap();
    let f = fit(&[input], &FitOptions::default()).unwrap();
    let truth = known_motion_bias(&u);
    let se = f.k0_dps.std_err.expect("an uncertainty");
    // The standard error is a lower bound (correlated samples): allow 4 of
    // them, and never less than 0.02 dps.
    let tol = (4.0 * se).max(0.02);
    assert!(
        (f.k0_dps.value - truth).abs() < tol,
        "k0 {} +- {se} against {truth}",
        f.k0_dps.value
    );
    // The unit's z scale error, seen through the fitted scale.
    let s = f.scale_z.value - 1.0;
    assert!(
        (s - u.scale_error[2]).abs() < 0.003,
        "scale {s} vs {}",
        u.scale_error[2]
    );
}

#[test]
fn calibrate_writes_a_file_that_loads_and_prints_uncertainties() {
    let dir = tempfile::tempdir().unwrap();
    let rec = write_seed_test(dir.path(), "cal.csv", &steady_unit(), 12, 4);
    let out = dir.path().join("cal.toml");
    let o = run(&[
        "calibrate",
        rec.to_str().unwrap(),
        "--output",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("k0") && stdout.contains("+-"), "{stdout}");
    let cal = file::load(&out).unwrap();
    assert!(cal.tilt.is_some());
    assert_eq!(cal.motion_bias.len(), 1, "one vibration level: k0 alone");
    assert!(stdout.contains("k_vibration not fitted"), "{stdout}");
}

#[test]
fn a_recording_without_turns_is_refused_naming_the_parameter() {
    let dir = tempfile::tempdir().unwrap();
    // 10 s still, then 40 s of vibration with no turn (driving straight).
    let mut text = String::from(
        "# l3gd20 recording v1\n# odr_hz=95 fs_dps=250\nt_s,gx_raw,gy_raw,gz_raw,temp_raw,truth_heading_deg\n",
    );
    for i in 0..50 * 95 {
        let t = f64::from(i) / 95.0;
        let (gx, gy) = if t < 10.0 {
            (3, -2)
        } else {
            ([400, -400][i as usize % 2], [-350, 350][i as usize % 2])
        };
        let gz = if t < 10.0 { 100 } else { 140 };
        text.push_str(&format!("{t:.6},{gx},{gy},{gz},0,0.0\n"));
    }
    let rec = dir.path().join("straight.csv");
    std::fs::write(&rec, text).unwrap();
    let out = dir.path().join("cal.toml");
    let o = run(&[
        "calibrate",
        rec.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(e.contains("tilt_xz") && e.contains("turn"), "{e}");
    assert!(!out.exists(), "nothing is written when the fit is refused");
}

#[test]
fn bad_input_files_exit_2_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("cal.toml");
    let out = out.to_str().unwrap();

    let missing = dir.path().join("missing.csv");
    let o = run(&["calibrate", missing.to_str().unwrap(), "-o", out]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("missing.csv"), "{}", stderr(&o));

    let bad = dir.path().join("bad.csv");
    std::fs::write(
        &bad,
        "# l3gd20 recording v1\n# odr_hz=95 fs_dps=250\nt_s,gx_raw,gy_raw,gz_raw,temp_raw\n0.0,1,2,x,0\n",
    )
    .unwrap();
    let o = run(&["calibrate", bad.to_str().unwrap(), "-o", out]);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(e.contains("bad.csv") && e.contains("gz_raw"), "{e}");

    let no_truth = dir.path().join("no_truth.csv");
    let mut text = String::from(
        "# l3gd20 recording v1\n# odr_hz=95 fs_dps=250\nt_s,gx_raw,gy_raw,gz_raw,temp_raw\n",
    );
    for i in 0..2000 {
        text.push_str(&format!("{:.6},1,2,3,0\n", f64::from(i) / 95.0));
    }
    std::fs::write(&no_truth, text).unwrap();
    let o = run(&["calibrate", no_truth.to_str().unwrap(), "-o", out]);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(
        e.contains("no_truth.csv") && e.contains("expected_net_rotation_deg"),
        "{e}"
    );

    let o = run(&[
        "calibrate",
        no_truth.to_str().unwrap(),
        "-o",
        out,
        "--fix",
        "scale=1",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("scale"), "{}", stderr(&o));
}

/// Quiet pauses (the motors stop) and a shift of -1 deg/s while they run:
/// each motion leaves what the motors' spin-up and spin-down take from it,
/// which the fit gives as `stop` (and the file as `motion_bias_stop_deg`),
/// and the gyro's delay behind the truth no longer passes for a scale error.
#[test]
fn with_quiet_pauses_the_stops_and_the_delay_are_fitted_and_k0_is_the_units() {
    let dir = tempfile::tempdir().unwrap();
    let mut u = steady_unit();
    u.rectification_z_dps = 0.0;
    u.rectification_offset_dps = -1.0;
    let mut spin = SimSpec::new(ProfileKind::Spin, 21);
    spin.options.both_ways = true;
    let mut seed = SimSpec::new(ProfileKind::SeedTest, 22);
    seed.options.cycles = 12;
    seed.vibration_dps = 2.0;
    for s in [&mut spin, &mut seed] {
        s.unit = u.clone();
        s.fan_through_pauses = false;
    }
    let files = [
        write_spec(dir.path(), "spin.csv", &spin),
        write_spec(dir.path(), "seed.csv", &seed),
    ];
    let inputs: Vec<_> = files.iter().map(|f| read_input(f).unwrap()).collect();
    let f = fit(&inputs, &FitOptions::default()).unwrap();
    let stop = f.stop_deg.expect("24 stops determine it");
    let se = stop.std_err.unwrap();
    assert!(
        stop.value > 0.1 && stop.value < 0.5 && se < 0.05,
        "{stop:?}"
    );
    let k0 = f.k0_dps;
    let k0_se = k0.std_err.unwrap();
    assert!((k0.value + 1.0).abs() < (4.0 * k0_se).max(0.02), "{k0:?}");
    let delay = f.delay_s.expect("the turns' rate changes determine it");
    assert!(delay.value > 0.0 && delay.value < 0.02, "{delay:?}");
    // Through the binary: printed, and written to the file.
    let out = dir.path().join("cal.toml");
    let o = run(&[
        "calibrate",
        files[0].to_str().unwrap(),
        files[1].to_str().unwrap(),
        "--output",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("stop  ") && stdout.contains("delay "),
        "{stdout}"
    );
    let cal = file::load(&out).unwrap();
    let written = cal.motion_bias_stop_deg.expect("written");
    assert!((written - stop.value / f.scale_z.value).abs() < 1e-9);
    assert!(cal.motion_bias_stop_std_deg.is_some());
}
