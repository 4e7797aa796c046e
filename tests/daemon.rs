//! The daemon end to end: `l3gd20d run` on the mock device with a simulated
//! robot, an independent subscriber in this test, signals, exit codes; and
//! the record/replay round trip.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use l3gd20::L3gd20;
use l3gd20d::acquire::{Acquirer, AcquirerSettings, Stamped};
use l3gd20d::backend::mock::{MockConfig, MockL3gd20};
use l3gd20d::clock::{Clock, VirtualClock};
use l3gd20d::pipeline::{DeviceInfo, Pipeline, PipelineConfig};
use l3gd20d::publish::{PublishSettings, Subscriber};
use l3gd20d::recording::reader::RecordingReader;
use l3gd20d::recording::{Metadata, RecordingWriter};
use l3gd20d::sample::Flags;
use l3gd20d::sim::{ProfileKind, SimSource, SimSpec};

const BIN: &str = env!("CARGO_BIN_EXE_l3gd20d");

fn unique_prefix(test: &str) -> String {
    format!("l3gd20d-test-{}-{test}", std::process::id())
}

struct Daemon(Child);

impl Drop for Daemon {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn signal(child: &Child, sig: i32) {
    // SAFETY: kill(2) on our own child's pid.
    let rc = unsafe { libc::kill(child.id() as i32, sig) };
    assert_eq!(rc, 0, "kill failed");
}

fn write_config(dir: &Path, body: &str) -> PathBuf {
    let p = dir.join("l3gd20d.toml");
    std::fs::File::create(&p)
        .unwrap()
        .write_all(body.as_bytes())
        .unwrap();
    p
}

/// Waits (bounded, generous: machines are shared) for the daemon's services.
fn open_subscriber(settings: &PublishSettings) -> Subscriber {
    let until = Instant::now() + Duration::from_secs(30);
    loop {
        if let Ok(Some(s)) = Subscriber::try_open(settings) {
            return s;
        }
        assert!(
            Instant::now() < until,
            "the daemon's services never appeared"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[test]
fn daemon_on_the_mock_publishes_a_heading_that_follows_the_simulated_truth() {
    let dir = tempfile::tempdir().unwrap();
    // A short start-up window so the test sees the turns soon.
    let cfg = write_config(dir.path(), "[pipeline]\nstartup_s = 3.0\n");
    let prefix = unique_prefix("truth");
    let child = Command::new(BIN)
        .args([
            "run",
            "--mock=spin",
            "--mock-seed",
            "4",
            "--service-prefix",
            &prefix,
        ])
        .arg("--config")
        .arg(&cfg)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let daemon = Daemon(child);
    let settings = PublishSettings::with_prefix(prefix.as_str());
    let mut sub = open_subscriber(&settings);

    // The spin profile: 10 s still, then turns at 90 dps. Collect 16 s.
    let spec = SimSpec::new(ProfileKind::Spin, 4);
    let profile = spec.build_profile();
    let mut first: Option<(u64, u64)> = None;
    let mut last = None;
    let mut calibrating_seen = false;
    let until = Instant::now() + Duration::from_secs(90);
    while Instant::now() < until {
        let Some(r) = sub.receive_timeout(Duration::from_millis(500)).unwrap() else {
            continue;
        };
        let h = r.heading;
        let (t0, seq0) = *first.get_or_insert((h.timestamp_ns, h.sequence));
        assert!(h.sequence >= seq0);
        if h.flags & Flags::CALIBRATING.bits() != 0 {
            calibrating_seen = true;
            assert_eq!(
                h.heading_unwrapped_rad, 0.0,
                "the heading moves while calibrating"
            );
        }
        last = Some(h);
        if h.timestamp_ns - t0 > 16_000_000_000 {
            break;
        }
    }
    let last = last.expect("no heading received");
    let (t0, _) = first.unwrap();
    assert!(
        calibrating_seen || first.unwrap().1 > 0,
        "start-up calibration was never flagged"
    );
    assert!(
        last.timestamp_ns - t0 > 16_000_000_000,
        "the daemon published less than 16 s"
    );
    // The subscriber may have joined late: its first sample's daemon time is
    // its sequence number of sample periods after start.
    let t_daemon = (last.timestamp_ns - t0) as f64 * 1e-9 + first.unwrap().1 as f64 / 95.0;
    let truth = profile.at(t_daemon).heading_deg;
    let heading = last.heading_unwrapped_rad.to_degrees();
    assert!(
        truth > 300.0,
        "the profile should be turning by now (truth {truth})"
    );
    // Loose: the subscriber's time base is a few samples off, and a start-up
    // bias error of 1 dps over 6 s is 6 deg at most.
    assert!(
        (heading - truth).abs() < 15.0,
        "heading {heading} vs truth {truth}"
    );

    signal(&daemon.0, libc::SIGTERM);
    let mut daemon = daemon;
    let status = daemon.0.wait().unwrap();
    let mut stderr = String::new();
    std::io::Read::read_to_string(daemon.0.stderr.as_mut().unwrap(), &mut stderr).unwrap();
    assert!(
        status.success(),
        "SIGTERM must stop the daemon cleanly: {status:?}\n{stderr}"
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
}

#[test]
fn daemon_reloads_on_sighup_and_keeps_publishing() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = write_config(dir.path(), "[pipeline]\nstartup_s = 1.0\n");
    let prefix = unique_prefix("hup");
    let child = Command::new(BIN)
        .args(["run", "--mock=static", "--service-prefix", &prefix])
        .arg("--config")
        .arg(&cfg)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut daemon = Daemon(child);
    let settings = PublishSettings::with_prefix(prefix.as_str());
    let mut sub = open_subscriber(&settings);
    let wait_one = |sub: &mut Subscriber| {
        let until = Instant::now() + Duration::from_secs(30);
        loop {
            if let Some(r) = sub.receive_timeout(Duration::from_millis(500)).unwrap() {
                return r.heading;
            }
            assert!(Instant::now() < until, "no heading");
        }
    };
    let before = wait_one(&mut sub);
    // A live change (the start-up window) and one that needs a restart.
    write_config(
        dir.path(),
        "[pipeline]\nstartup_s = 2.0\n[device]\nodr_hz = 190\n",
    );
    signal(&daemon.0, libc::SIGHUP);
    std::thread::sleep(Duration::from_millis(500));
    let mut after = wait_one(&mut sub);
    while after.sequence <= before.sequence + 100 {
        after = wait_one(&mut sub);
    }
    signal(&daemon.0, libc::SIGTERM);
    let status = daemon.0.wait().unwrap();
    let mut stderr = String::new();
    std::io::Read::read_to_string(daemon.0.stderr.as_mut().unwrap(), &mut stderr).unwrap();
    assert!(status.success(), "{stderr}");
    assert!(
        stderr.contains("need a restart"),
        "SIGHUP must say what it cannot apply:\n{stderr}"
    );
    assert!(stderr.contains("device.odr_hz"), "{stderr}");
}

#[test]
fn run_on_a_missing_spidev_exits_2_naming_the_device_and_the_os_error() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = write_config(
        dir.path(),
        "[device]\nbus = \"spi\"\npath = \"/dev/spidev9.9\"\n",
    );
    let out = Command::new(BIN)
        .args(["run", "--config"])
        .arg(&cfg)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("/dev/spidev9.9: No such file or directory (os error 2)"),
        "{stderr}"
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
}

#[test]
fn record_from_the_mock_then_replay_gives_a_file_per_sample() {
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("mock.csv");
    let out = Command::new(BIN)
        .args(["record", "--mock=spin", "--duration", "1.5", "--output"])
        .arg(&rec)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // It says what it records and, at the end, what it wrote.
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.lines()
            .any(|l| l.starts_with("record: ") && l.contains(" -> ") && l.contains("for 1.5 s")),
        "{err}"
    );
    assert!(err.contains(" samples in "), "{err}");
    let text = std::fs::read_to_string(&rec).unwrap();
    assert!(text.starts_with("# l3gd20 recording v1\n"));
    assert!(text.ends_with('\n'), "the last line must be whole");
    let rows = text.lines().filter(|l| !l.starts_with('#')).count() - 1;
    assert!(rows > 50, "only {rows} rows in 1.5 s at 95 Hz");

    let replay = Command::new(BIN).arg("replay").arg(&rec).output().unwrap();
    assert!(
        replay.status.success(),
        "{}",
        String::from_utf8_lossy(&replay.stderr)
    );
    let csv = String::from_utf8(replay.stdout).unwrap();
    assert_eq!(
        csv.lines().filter(|l| !l.starts_with('#')).count(),
        rows + 1,
        "one heading row per sample (after the header; `#` lines are comments)"
    );
}

#[test]
fn record_stops_cleanly_on_sigint_with_the_last_line_whole() {
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("sigint.csv");
    let mut child = Command::new(BIN)
        .args(["record", "--mock=static", "--output"])
        .arg(&rec)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Wait until rows are flushed (record flushes every second).
    let until = Instant::now() + Duration::from_secs(30);
    while std::fs::read_to_string(&rec).map_or(0, |t| t.lines().count()) < 10 {
        assert!(Instant::now() < until, "record wrote nothing");
        std::thread::sleep(Duration::from_millis(100));
    }
    signal(&child, libc::SIGINT);
    let status = child.wait().unwrap();
    assert!(status.success());
    let text = std::fs::read_to_string(&rec).unwrap();
    assert!(text.ends_with('\n'));
    let mut reader = RecordingReader::new(text.as_bytes(), "sigint.csv").unwrap();
    let mut n = 0;
    while reader.next_record().unwrap().is_some() {
        n += 1;
    }
    assert!(n >= 5);
}

/// Acquisition on the mock device in virtual time, exactly as the daemon
/// runs it; returns the stamped samples.
fn acquire_virtual(seconds: u64) -> Vec<Stamped> {
    let clock = VirtualClock::new(0);
    let spec = SimSpec::new(ProfileKind::SeedTest, 9);
    let dev = MockL3gd20::new(MockConfig::default(), clock.clone(), SimSource::new(&spec));
    let mut acq = Acquirer::new(
        L3gd20::new_with_spi(dev),
        clock.clone(),
        AcquirerSettings::default(),
    );
    acq.init().unwrap();
    let period = acq.watermark_period_ns();
    let mut out = Vec::new();
    while clock.now_ns() < seconds * 1_000_000_000 {
        clock.advance_ns(period);
        acq.step(&mut out).unwrap();
    }
    out
}

#[test]
fn a_recording_of_a_mock_run_replays_bit_identically_to_the_live_pipeline() {
    let samples = acquire_virtual(40);
    assert!(samples.len() > 3500);
    let device = DeviceInfo {
        sensitivity_dps: 8.75e-3,
        odr_hz: 95.0,
    };

    // Live: what the daemon's correction thread computes.
    let t0 = samples[0].t_ns;
    let mut live = Pipeline::new(
        PipelineConfig::default(),
        device.clone(),
        l3gd20d::pipeline::PipelineInit::default(),
    );
    let live_out: Vec<_> = samples
        .iter()
        .map(|s| live.push(&s.to_sample(t0)))
        .collect();

    // Recorded, parsed back, replayed.
    let mut meta = Metadata::default();
    meta.set("odr_hz", 95);
    meta.set("fs_dps", 250);
    let mut w = RecordingWriter::new(Vec::new(), &meta, false).unwrap();
    for s in &samples {
        w.write_ns(s.t_ns - t0, s.raw, s.temp_raw, None).unwrap();
    }
    let bytes = w.finish().unwrap();
    let mut reader = RecordingReader::new(bytes.as_slice(), "mem.csv").unwrap();
    let mut replay = Pipeline::new(
        PipelineConfig::default(),
        device,
        l3gd20d::pipeline::PipelineInit::default(),
    );
    let mut i = 0;
    while let Some(r) = reader.next_record().unwrap() {
        let o = replay.push(&l3gd20d::replay::record_to_sample(&r));
        let l = &live_out[i];
        assert_eq!(o.t_s.to_bits(), l.t_s.to_bits(), "t_s of row {i}");
        assert_eq!(
            o.heading_deg.to_bits(),
            l.heading_deg.to_bits(),
            "heading of row {i}"
        );
        assert_eq!(o, *l, "row {i}");
        i += 1;
    }
    assert_eq!(i, live_out.len());
    assert!(
        live_out.last().unwrap().heading_deg.abs() > 1.0,
        "the seed test should have moved"
    );
}

#[test]
fn daemon_persists_its_bias_table_and_survives_a_corrupt_state_file() {
    let dir = tempfile::tempdir().unwrap();
    let state = dir.path().join("state");
    let body = format!(
        "[pipeline]\nstartup_s = 1.0\n[state]\ndirectory = \"{}\"\nsave_interval_s = 1.0\n",
        state.display()
    );
    let cfg = write_config(dir.path(), &body);
    let run = |test: &str| {
        Command::new(BIN)
            .args([
                "run",
                "--mock=static",
                "--duration",
                "3",
                "--service-prefix",
            ])
            .arg(unique_prefix(test))
            .arg("--config")
            .arg(&cfg)
            .output()
            .unwrap()
    };
    let out = run("state1");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let file = state.join("bias-table.toml");
    let text = std::fs::read_to_string(&file).expect("the bias table was not saved");
    assert!(text.contains("l3gd20d-state"), "{text}");
    assert!(text.contains("bins"), "{text}");

    // A second start loads it.
    let out = run("state2");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(stderr.contains("bias table loaded"), "{stderr}");

    // A corrupt file is moved aside and ignored; the daemon still runs.
    std::fs::write(&file, "this is not toml = = =\n").unwrap();
    let out = run("state3");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(stderr.contains("ignoring the bias table"), "{stderr}");
    let moved = std::fs::read_dir(&state)
        .unwrap()
        .filter_map(|e| e.ok())
        .any(|e| e.file_name().to_string_lossy().contains("corrupt"));
    assert!(moved, "the corrupt file was not moved aside");
    assert!(
        std::fs::read_to_string(&file)
            .unwrap()
            .contains("l3gd20d-state"),
        "a new table was saved"
    );
}
