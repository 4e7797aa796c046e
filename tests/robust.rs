//! Hostile inputs through the built binary (issue "never NaN, never hung"):
//! every external value is checked where it enters, every file read is a
//! bounded regular file, every wait on the acquisition path has an end.
//! docs/faults.md has a row per case. Waits are bounded (common::PATIENCE);
//! no test asserts how long anything took.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::Duration;

use common::{BIN, Env, collect, open_subscriber};
use l3gd20d::publish::{ControlClient, ControlCode, ControlRequest, DaemonState, DegradedReasons};
use l3gd20d::sample::Flags;

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

fn run(args: &[&str]) -> Output {
    Command::new(BIN).args(args).output().unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn mkfifo(p: &Path) {
    let c = std::ffi::CString::new(p.as_os_str().as_encoded_bytes()).unwrap();
    // SAFETY: a valid NUL-terminated path.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
}

/// Exit 2 with exactly one error line that contains every `needle`.
fn assert_usage(o: &Output, needles: &[&str]) {
    let e = stderr(o);
    assert_eq!(o.status.code(), Some(2), "{e}");
    for n in needles {
        assert!(e.contains(n), "{n:?} not in {e}");
    }
    assert!(!e.contains("panicked"), "{e}");
}

// Case 3: [pipeline] ranges, at check-config, run and SIGHUP.

#[test]
fn pipeline_values_out_of_range_fail_check_config_naming_key_and_line() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("bad.toml");
    std::fs::write(
        &cfg,
        "[pipeline]\nstartup_s = -5\nstartup_timeout_s = -1\n[pipeline.kalman]\nbias_drift_rw = nan\n",
    )
    .unwrap();
    let o = run(&["check-config", cfg.to_str().unwrap()]);
    assert_usage(
        &o,
        &[
            "bad.toml:2: pipeline.startup_s: -5 is outside 0.5..=600 s",
            "bad.toml:3: pipeline.startup_timeout_s: -1 is outside 1..=3600 s",
            "bad.toml:5: pipeline.kalman.bias_drift_rw: NaN is not a finite number in 0..=1",
        ],
    );
    let o = run(&[
        "replay",
        data("seed_test_2cycles.csv").to_str().unwrap(),
        "--config",
        cfg.to_str().unwrap(),
    ]);
    assert_usage(&o, &["pipeline.kalman.bias_drift_rw"]);
    assert!(o.stdout.is_empty(), "nothing replayed with a bad config");
}

#[test]
fn a_sighup_with_a_nan_pipeline_value_keeps_the_running_config() {
    let env = Env::new("hupnan", "");
    let mut daemon = env.start("room", "d");
    let mut sub = open_subscriber(&env.settings());
    collect(&mut sub, "running", |s| s.headings.len() > 200);
    let good = std::fs::read_to_string(&env.config).unwrap();
    std::fs::write(
        &env.config,
        good.replace("[pipeline]\n", "[pipeline]\nxy_bias_tau_s = nan\n"),
    )
    .unwrap();
    daemon.signal(libc::SIGHUP);
    common::wait_for("the reload's refusal in the log", || {
        daemon
            .log_text()
            .contains("keeping the running configuration")
    });
    let seen = collect(&mut sub, "headings after the reload", |s| {
        s.headings.len() > 300
    });
    daemon.assert_running();
    for h in &seen.headings {
        assert!(
            h.heading_rad.is_finite() && h.bias_rad_s.is_finite(),
            "{h:?}"
        );
    }
    let log = daemon.stop_cleanly();
    assert!(log.contains("pipeline.xy_bias_tau_s"), "{log}");
}

// Case 1: set heading with a finite but absurd value.

#[test]
fn set_heading_1e308_is_refused_and_a_later_set_heading_still_works() {
    let env = Env::new("seth", "");
    let daemon = env.start("room", "d");
    let mut sub = open_subscriber(&env.settings());
    collect(&mut sub, "headings", |s| s.headings.len() > 50);
    let control = ControlClient::open(&env.settings()).unwrap();
    let ask = |rad: f64| {
        control
            .request(
                ControlRequest::SetHeading { heading_rad: rad },
                Duration::from_secs(10),
            )
            .unwrap()
            .code
    };
    assert_eq!(ask(1e308), ControlCode::InvalidArgument);
    assert_eq!(ask(f64::NAN), ControlCode::InvalidArgument);
    assert_eq!(ask(1.0), ControlCode::Ok);
    // Drain what was published before the request took effect, then look.
    collect(&mut sub, "more headings", |s| s.headings.len() > 100);
    let seen = collect(&mut sub, "headings after set", |s| s.headings.len() > 50);
    for h in &seen.headings {
        assert!(h.heading_unwrapped_rad.is_finite(), "{h:?}");
    }
    let last = seen.headings.last().unwrap();
    assert!(
        (last.heading_unwrapped_rad - 1.0).abs() < 0.5,
        "heading {} rad after set to 1 rad",
        last.heading_unwrapped_rad
    );
    daemon.stop_cleanly();
}

// Case 2: a state file with NaN / inf / 1e300 values.

#[test]
fn a_state_file_with_nan_or_huge_biases_is_moved_aside_and_never_written_back() {
    for bad in ["nan", "inf", "1e300"] {
        let env = Env::new("statenan", "");
        let state = env.dir.path().join("state");
        std::fs::create_dir_all(&state).unwrap();
        let file = state.join("bias-table.toml");
        std::fs::write(
            &file,
            format!(
                "format = \"l3gd20d-state\"\nversion = 1\nname = \"bias-table\"\nsaved_unix_s = 0\n\
                 [[data.bins]]\ntemp_c = -20.0\nbias_dps = [{bad}, {bad}, {bad}]\nweight_s = 60.0\n"
            ),
        )
        .unwrap();
        let daemon = env.start("room", "d");
        let mut sub = open_subscriber(&env.settings());
        let seen = collect(&mut sub, "headings", |s| s.headings.len() > 200);
        for h in &seen.headings {
            assert!(
                h.heading_rad.is_finite() && h.bias_rad_s.is_finite(),
                "{h:?}"
            );
        }
        let log = daemon.stop_cleanly();
        assert!(log.contains("ignoring the bias table"), "{bad}: {log}");
        assert!(log.contains("bins[0].bias_dps[0]"), "{bad}: {log}");
        let aside = std::fs::read_dir(&state)
            .unwrap()
            .flatten()
            .any(|e| e.file_name().to_string_lossy().contains(".corrupt-"));
        assert!(aside, "{bad}: the bad file was moved aside");
        let saved = std::fs::read_to_string(&file).unwrap_or_default();
        assert!(!saved.contains(bad), "{bad} written back: {saved}");
    }
}

// Cases 4 and 5: calibrations, written and read.

/// `tests/data/spin_1turn.csv` without its truth column, labelled with a
/// net rotation of `label` degrees.
fn labelled_spin(dir: &Path, label: f64) -> PathBuf {
    let text = std::fs::read_to_string(data("spin_1turn.csv")).unwrap();
    let mut out = String::new();
    for line in text.lines() {
        if line.starts_with('#') {
            let kept: Vec<&str> = line
                .split(' ')
                .filter(|w| !w.starts_with("expected_net_rotation_deg="))
                .collect();
            out.push_str(&kept.join(" "));
            out.push('\n');
            if line.starts_with("# l3gd20 recording") {
                out.push_str(&format!("# expected_net_rotation_deg={label}\n"));
            }
        } else {
            let cols: Vec<&str> = line.split(',').take(5).collect();
            out.push_str(&cols.join(","));
            out.push('\n');
        }
    }
    let p = dir.join(format!("spin_{label}.csv"));
    std::fs::write(&p, out).unwrap();
    p
}

#[test]
fn calibrate_refuses_a_degenerate_fit_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let plus = labelled_spin(dir.path(), 360.0);
    let minus = labelled_spin(dir.path(), -360.0);
    let far = labelled_spin(dir.path(), -7200.0);
    let out = dir.path().join("cal.toml");
    for other in [&minus, &far] {
        let o = run(&[
            "calibrate",
            plus.to_str().unwrap(),
            other.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
        ]);
        assert_usage(&o, &["the fit gives scale[2]", "nothing written"]);
        assert!(!out.exists(), "a degenerate calibration was written");
    }
    // Recordings that determine the calibration still give one.
    let o = run(&[
        "calibrate",
        data("spin_1turn.csv").to_str().unwrap(),
        data("seed_test_2cycles.csv").to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(out.exists());
}

#[test]
fn calibrate_refuses_fixed_values_outside_the_calibration_ranges() {
    let dir = tempfile::tempdir().unwrap();
    let plus = labelled_spin(dir.path(), 360.0);
    let out = dir.path().join("cal.toml");
    for fix in [
        "scale_z=0",
        "scale_z=-1",
        "scale_z=1e-320",
        "scale_z=1e308",
        "tilt_xz=1e308",
    ] {
        let o = run(&[
            "calibrate",
            plus.to_str().unwrap(),
            "--fix",
            fix,
            "-o",
            out.to_str().unwrap(),
        ]);
        assert_usage(&o, &[&format!("--fix {fix}: "), "is outside"]);
        assert!(!out.exists(), "{fix}: written");
    }
}

#[test]
fn calibrations_with_huge_values_or_extra_elements_are_refused_naming_the_line() {
    let dir = tempfile::tempdir().unwrap();
    let rec = data("static_15s.csv");
    for (text, needle) in [
        (
            "scale = [1.0, 1.0, 1e300]\n",
            "cal.toml:1: scale[2]: 1e300 is outside 0.5..=2",
        ),
        (
            "\n[[motion_bias]]\nvibration = 0.1\noffset_dps = 1e300\n",
            "cal.toml:4: motion_bias[0].offset_dps: 1e300 is outside -10..=10",
        ),
        (
            "scale = [1, 1, 1, \"x\", {a = 1}]\n",
            "cal.toml:1:19: scale: has 5 elements, expected exactly 3 numbers",
        ),
    ] {
        let cal = dir.path().join("cal.toml");
        std::fs::write(&cal, text).unwrap();
        let o = run(&[
            "replay",
            rec.to_str().unwrap(),
            "--calibration",
            cal.to_str().unwrap(),
        ]);
        assert_usage(&o, &[needle]);
        assert!(o.stdout.is_empty());
    }
}

// Case 6: a bus transfer that never returns.

#[test]
fn a_transfer_that_never_returns_is_reported_and_sigterm_still_stops_the_daemon() {
    let env = Env::new("stall", "[device.mock_faults]\nstalls = [[1.0, 1e9]]\n");
    let daemon = env.start("room", "d");
    let mut sub = open_subscriber(&env.settings());
    let seen = collect(&mut sub, "a sensor-fault status naming the stall", |s| {
        s.statuses.last().is_some_and(|st| {
            st.daemon_state() == Some(DaemonState::SensorFault)
                && st.last_error().contains("bus transfer blocked")
        })
    });
    let st = seen.statuses.last().unwrap();
    assert!(st.last_error().contains("mock"), "{}", st.last_error());
    assert_eq!(st.stalled_transfers, 1);
    // The hole so far is in the account while the transfer is stalled ...
    assert!(st.lost_stall > 0, "{st:?}");
    assert!(
        st.degraded().contains(DegradedReasons::SENSOR_FAULT),
        "{:#x} {}",
        st.degraded_reasons,
        st.degraded_text()
    );
    // The same through `echo --status`, text and JSON.
    let config = env.config.to_str().unwrap();
    let text = run(&[
        "echo",
        "--status",
        "--config",
        config,
        "--service-prefix",
        &env.prefix,
    ]);
    let out = String::from_utf8_lossy(&text.stdout);
    assert!(text.status.success(), "{}", stderr(&text));
    assert!(out.starts_with("state: sensor-fault"), "{out}");
    assert!(out.contains("1 stalled transfers"), "{out}");
    assert!(out.contains("sensor fault"), "{out}");
    let json = run(&[
        "echo",
        "--status",
        "--json",
        "--config",
        config,
        "--service-prefix",
        &env.prefix,
    ]);
    let out = String::from_utf8_lossy(&json.stdout);
    assert!(out.contains("\"stalled_transfers\":1,"), "{out}");
    assert!(out.contains("\"state_name\":\"sensor-fault\""), "{out}");
    let log = daemon.stop_cleanly();
    assert!(log.contains("did not stop within"), "{log}");
    assert!(log.contains("stalled_transfers=1"), "{log}");
    // ... and in the stop line once the transfer is abandoned.
    assert!(!log.contains(" lost_stall=0 "), "{log}");
}

#[test]
fn a_transfer_that_never_returns_does_not_outlast_duration() {
    let env = Env::new("stalld", "[device.mock_faults]\nstalls = [[0.5, 1e9]]\n");
    let o = Command::new(BIN)
        .args([
            "run",
            "--mock",
            "--duration",
            "3",
            "--service-prefix",
            &env.prefix,
            "--config",
        ])
        .arg(&env.config)
        .output()
        .unwrap();
    let e = stderr(&o);
    assert!(o.status.success(), "{e}");
    assert!(e.contains("bus transfer blocked"), "{e}");
}

#[test]
fn record_with_a_transfer_that_never_returns_ends_at_its_duration() {
    let env = Env::new("stallr", "[device.mock_faults]\nstalls = [[0.5, 1e9]]\n");
    let out = env.dir.path().join("rec.csv");
    let o = Command::new(BIN)
        .args(["record", "--mock", "--duration", "3", "--output"])
        .arg(&out)
        .arg("--config")
        .arg(&env.config)
        .output()
        .unwrap();
    let e = stderr(&o);
    assert!(o.status.success(), "{e}");
    assert!(e.contains("bus transfer blocked"), "{e}");
    assert!(
        std::fs::read_to_string(&out)
            .unwrap()
            .starts_with("# l3gd20 recording v1")
    );
}

/// Waits (bounded by PATIENCE) for `child` to exit.
fn wait_exit(child: &mut std::process::Child) -> std::process::ExitStatus {
    let mut status = None;
    common::wait_for("the process to exit", || {
        status = child.try_wait().unwrap();
        status.is_some()
    });
    status.unwrap()
}

#[test]
fn a_stall_in_the_first_probe_is_reported_by_device_and_sigterm_stops_run() {
    // At 0 s: the very first transfer, the start-up probe, blocks for ever.
    let env = Env::new("stall0", "[device.mock_faults]\nstalls = [[0.0, 1e9]]\n");
    let mut daemon = env.start("room", "d");
    common::wait_for("the stalled probe to be reported", || {
        daemon.log_text().contains("bus transfer blocked")
    });
    daemon.signal(libc::SIGTERM);
    let status = wait_exit(&mut daemon.child);
    let log = daemon.log_text();
    assert_eq!(status.code(), Some(1), "{log}");
    assert!(
        log.contains("mock:room: the start-up probe's bus transfer blocked"),
        "{log}"
    );
    assert!(log.contains("a stop signal"), "{log}");
    assert!(!log.contains("panicked"), "{log}");
}

#[test]
fn a_stall_in_the_first_probe_does_not_outlast_duration() {
    let env = Env::new("stall0d", "[device.mock_faults]\nstalls = [[0.0, 1e9]]\n");
    for cmd in ["run", "record"] {
        let mut c = Command::new(BIN);
        c.args([cmd, "--mock", "--duration", "2", "--config"])
            .arg(&env.config);
        if cmd == "run" {
            c.args(["--service-prefix", &env.prefix]);
        } else {
            c.arg("--output").arg(env.dir.path().join("rec.csv"));
        }
        let o = c.output().unwrap();
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(1), "{cmd}: {e}");
        assert!(e.contains("mock:room: bus transfer blocked"), "{cmd}: {e}");
        assert!(e.contains("the --duration deadline"), "{cmd}: {e}");
        assert!(!e.contains("panicked"), "{cmd}: {e}");
    }
}

#[test]
fn a_short_stall_in_the_first_probe_delays_the_start_only() {
    let env = Env::new("stall0s", "[device.mock_faults]\nstalls = [[0.0, 1.5]]\n");
    let daemon = env.start("room", "d");
    let mut sub = open_subscriber(&env.settings());
    collect(&mut sub, "headings after the stall", |s| {
        s.headings.len() > 50
    });
    let log = daemon.stop_cleanly();
    assert!(log.contains("bus transfer blocked"), "reported: {log}");
    assert!(log.contains("gyro found"), "{log}");
}

// Case 7: a state file that is a FIFO or a symlink to /dev/zero.

#[test]
fn a_state_file_that_is_a_fifo_or_dev_zero_is_refused_and_the_daemon_publishes() {
    for kind in ["fifo", "zero"] {
        let env = Env::new("statefifo", "");
        let state = env.dir.path().join("state");
        std::fs::create_dir_all(&state).unwrap();
        let file = state.join("bias-table.toml");
        if kind == "fifo" {
            mkfifo(&file);
        } else {
            std::os::unix::fs::symlink("/dev/zero", &file).unwrap();
        }
        let daemon = env.start("room", "d");
        let mut sub = open_subscriber(&env.settings());
        collect(&mut sub, "headings", |s| s.headings.len() > 100);
        let log = daemon.stop_cleanly();
        assert!(log.contains("not a regular file"), "{kind}: {log}");
    }
}

// Case 8: no size limits.

#[test]
fn check_config_refuses_dev_zero_a_fifo_and_a_huge_file() {
    let dir = tempfile::tempdir().unwrap();
    let zero = dir.path().join("zero.toml");
    std::os::unix::fs::symlink("/dev/zero", &zero).unwrap();
    assert_usage(
        &run(&["check-config", zero.to_str().unwrap()]),
        &["zero.toml: is a character device, not a regular file"],
    );
    let fifo = dir.path().join("fifo.toml");
    mkfifo(&fifo);
    assert_usage(
        &run(&["check-config", fifo.to_str().unwrap()]),
        &["fifo.toml: is a FIFO (named pipe), not a regular file"],
    );
    let big = dir.path().join("big.toml");
    std::fs::write(&big, "#".repeat(2 << 20)).unwrap();
    assert_usage(
        &run(&["check-config", big.to_str().unwrap()]),
        &["big.toml: 2097152 bytes is larger than the 1024 KiB limit"],
    );
}

fn recording_with(dir: &Path, name: &str, edit: impl Fn(&mut Vec<String>, usize)) -> PathBuf {
    let text = std::fs::read_to_string(data("static_15s.csv")).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let header = lines.iter().position(|l| l.starts_with("t_s")).unwrap();
    edit(&mut lines, header);
    let p = dir.join(name);
    std::fs::write(&p, lines.join("\n") + "\n").unwrap();
    p
}

#[test]
fn recording_metadata_is_bounded() {
    let dir = tempfile::tempdir().unwrap();
    let many = recording_with(dir.path(), "many.csv", |l, header| {
        let pairs: Vec<String> = (0..2000).map(|i| format!("k{i}=v")).collect();
        l.insert(header, format!("# {}", pairs.join(" ")));
    });
    assert_usage(
        &run(&["replay", many.to_str().unwrap()]),
        &["many.csv:", "more metadata than 1024 pairs"],
    );
    let long = recording_with(dir.path(), "long.csv", |l, header| {
        for i in 0..400 {
            l.insert(header, format!("# note{i}={}", "x".repeat(1000)));
        }
    });
    assert_usage(
        &run(&["replay", long.to_str().unwrap()]),
        &["long.csv:", "256 KiB before the header"],
    );
}

// Case 9: implausible recordings.

#[test]
fn an_implausible_rate_or_time_step_in_a_recording_exits_2_naming_the_line() {
    let dir = tempfile::tempdir().unwrap();
    let slow = recording_with(dir.path(), "slow.csv", |l, _| {
        l[1] = l[1].replace("odr_hz=95", "odr_hz=0.001");
    });
    assert_usage(
        &run(&["replay", slow.to_str().unwrap()]),
        &["slow.csv:2: metadata odr_hz: expected a rate in 10..=10000 Hz"],
    );
    let step = recording_with(dir.path(), "step.csv", |l, header| {
        let mut cols: Vec<String> = l[header + 50].split(',').map(str::to_string).collect();
        cols[0] = "1e290".into();
        l[header + 50] = cols.join(",");
    });
    assert_usage(
        &run(&["replay", step.to_str().unwrap()]),
        &["column t_s: expected a finite number of seconds within 1e9"],
    );
    let jump = recording_with(dir.path(), "jump.csv", |l, header| {
        for row in l.iter_mut().skip(header + 50) {
            let mut cols: Vec<String> = row.split(',').map(str::to_string).collect();
            let t: f64 = cols[0].parse().unwrap();
            cols[0] = format!("{}", t + 5e6);
            *row = cols.join(",");
        }
    });
    assert_usage(
        &run(&["replay", jump.to_str().unwrap()]),
        &["column t_s: expected a step of at most 1e6 s"],
    );
}

// Case 10: an L3GD20H rate on an L3GD20.

#[test]
fn an_l3gd20h_rate_on_the_l3gd20_mock_exits_2_naming_the_key() {
    let env = Env::new("odr100", "[device]\nodr_hz = 100\n");
    let o = Command::new(BIN)
        .args([
            "run",
            "--mock",
            "--duration",
            "5",
            "--service-prefix",
            &env.prefix,
            "--config",
        ])
        .arg(&env.config)
        .output()
        .unwrap();
    assert_usage(
        &o,
        &[
            "device.odr_hz: 100 Hz is not a rate of the L3GD20 found",
            "95, 190, 380, 760",
        ],
    );
}

// Case 11: exit codes and messages.

#[test]
fn a_directory_as_input_or_output_exits_2_with_one_message() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path().to_str().unwrap();
    let o = run(&["replay", d]);
    assert_usage(&o, &["cannot open: is a directory, not a regular file"]);
    assert_eq!(stderr(&o).matches("directory").count(), 1, "{}", stderr(&o));
    let spin = labelled_spin(dir.path(), 360.0);
    let o = run(&["calibrate", spin.to_str().unwrap(), "-o", d]);
    assert_usage(&o, &[": is a directory"]);
    let o = run(&[
        "calibrate",
        spin.to_str().unwrap(),
        "-o",
        &format!("{d}/no/such/dir/cal.toml"),
    ]);
    assert_usage(&o, &["does not exist"]);
}

#[test]
fn a_bad_expected_net_rotation_names_its_line() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(labelled_spin(dir.path(), 360.0)).unwrap();
    let bad = dir.path().join("bad.csv");
    std::fs::write(
        &bad,
        text.replace(
            "expected_net_rotation_deg=360",
            "expected_net_rotation_deg=abc",
        ),
    )
    .unwrap();
    let out = dir.path().join("cal.toml");
    let o = run(&[
        "calibrate",
        bad.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ]);
    assert_usage(
        &o,
        &["bad.csv:2: metadata expected_net_rotation_deg=\"abc\" is not a number"],
    );
}

// Case 14: a burst of failed transfers at 760 Hz.

#[test]
fn a_burst_of_failed_transfers_at_760_hz_costs_little_and_every_loss_is_counted() {
    let env = Env::new(
        "burst760",
        "[device]\nodr_hz = 760\n[device.mock_faults]\nbursts = [[2.0, 50]]\n",
    );
    let daemon = env.start("room", "d");
    let mut sub = open_subscriber(&env.settings());
    // Until 6 s of sample time past the burst's start.
    let seen = collect(&mut sub, "headings 6 s past the burst", |s| {
        s.span_s() > 8.0
    });
    let st = seen.statuses.last().copied().unwrap();
    assert!(st.bus_errors >= 50, "bus errors {}", st.bus_errors);
    // The heading resumed: the longest hole in the stamps is short (it was
    // ~45 s when the retry delay grew to 1 s per failure). This is sample
    // time, not the test's run time.
    let (_, hole) = seen.largest_jump();
    assert!(hole < 2.0, "largest hole in the stamps {hole} s");
    let log = daemon.stop_cleanly();
    let line = log
        .lines()
        .find(|l| l.contains("stopped: published="))
        .expect("a stop line");
    assert!(line.contains("lost_bus="), "{line}");
    assert!(line.contains("lost_overrun="), "{line}");
    // The heading flags what it lost.
    assert!(
        seen.any_flag(Flags::GAP.bits()),
        "no GAP flag after the burst"
    );
}
