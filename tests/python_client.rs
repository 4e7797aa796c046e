//! The Python client (clients/python) against a Rust publisher: the layout
//! tests, then samples and status across the process and language boundary.
//! Needs the project's venv (scripts/python-venv.sh); without it the tests
//! are skipped with a note, except under CI, where they fail.

use std::path::PathBuf;
use std::process::{Command, Output, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use l3gd20d::publish::{DaemonState, DegradedReasons, PublishSettings, Publisher, StatusV2};
use l3gd20d::sample::Flags;
use l3gd20d::{HeadingOutput, MotionState};

/// Generous: only reached when something is broken.
const TIMEOUT: Duration = Duration::from_secs(20);

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The venv's python, or `None` (skip) outside CI.
fn python() -> Option<PathBuf> {
    let py = repo().join(".venv/bin/python");
    if py.exists() {
        return Some(py);
    }
    let msg = format!(
        "{} is missing: run scripts/python-venv.sh to create the venv with iceoryx2==0.10.0",
        py.display()
    );
    if std::env::var_os("CI").is_some() {
        panic!("{msg}");
    }
    eprintln!("skipping the Python client test: {msg}");
    None
}

fn unique_settings() -> PublishSettings {
    static N: AtomicU64 = AtomicU64::new(0);
    PublishSettings::with_prefix(format!(
        "l3gd20d-pytest-{}-{}",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    ))
}

fn output(i: u64) -> HeadingOutput {
    HeadingOutput {
        t_s: i as f64 * 0.01,
        heading_deg: 7.5 * i as f64 - 100.0,
        yaw_rate_dps: 750.0,
        bias_dps: 0.25 * i as f64,
        heading_std_deg: 0.5,
        temperature_c: -2.5,
        vibration: 0.0,
        motion_state: MotionState::Straight,
        flags: Flags::DEGRADED,
    }
}

fn status() -> StatusV2 {
    let mut s = StatusV2 {
        state: DaemonState::Running as u32,
        sample_rate_hz: 759.5,
        samples: 4242,
        bus_errors: 1,
        published: 4100,
        lost_overrun: 7,
        lost_bus: 30,
        lost_stall: 105,
        ..Default::default()
    };
    s.set_last_error("i2c: nack at 0x6b");
    s.set_degraded(DegradedReasons::LONG_GAP | DegradedReasons::SENSOR_FAULT);
    s
}

/// Publishes sample after sample (and the status once) in its own thread
/// until dropped.
struct Daemon {
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Daemon {
    fn start(settings: &PublishSettings) -> Daemon {
        Daemon::start_every(settings, Duration::from_millis(5))
    }

    /// Publishes a sample every `period` (in slices of 5 ms, so a drop is quick).
    fn start_every(settings: &PublishSettings, period: Duration) -> Daemon {
        let settings = settings.clone();
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let thread = std::thread::spawn(move || {
            let mut p = Publisher::new(&settings).expect("publisher starts");
            p.publish_status(&status()).unwrap();
            ready_tx.send(()).unwrap();
            let mut i = 0;
            while !flag.load(Ordering::Relaxed) {
                p.publish(&output(i), 1_000_000 * i).unwrap();
                p.notify().unwrap();
                p.poll_control(|_| panic!("no control in this test"))
                    .unwrap();
                i += 1;
                let until = Instant::now() + period;
                while Instant::now() < until && !flag.load(Ordering::Relaxed) {
                    std::thread::sleep(Duration::from_millis(5));
                }
            }
        });
        ready_rx.recv_timeout(TIMEOUT).expect("publisher ready");
        Daemon {
            stop,
            thread: Some(thread),
        }
    }
}

impl Drop for Daemon {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// Runs the client to completion, killing it after [`TIMEOUT`].
fn run_client(py: &PathBuf, args: &[&str]) -> Output {
    let child = Command::new(py)
        .arg(repo().join("clients/python/l3gd20d_client.py"))
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("python starts");
    let pid = child.id();
    let done = Arc::new(AtomicBool::new(false));
    let done2 = done.clone();
    let watchdog = std::thread::spawn(move || {
        let deadline = Instant::now() + TIMEOUT;
        while !done2.load(Ordering::Relaxed) {
            if Instant::now() > deadline {
                // SAFETY: kill with the pid of our own child.
                unsafe { libc::kill(pid as i32, libc::SIGKILL) };
                return;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    });
    let out = child.wait_with_output().unwrap();
    done.store(true, Ordering::Relaxed);
    watchdog.join().unwrap();
    out
}

fn json_field<'a>(line: &'a str, key: &str) -> &'a str {
    let start = line
        .find(&format!("\"{key}\": "))
        .unwrap_or_else(|| panic!("{key} in {line}"))
        + key.len()
        + 4;
    let rest = &line[start..];
    &rest[..rest.find([',', '}']).unwrap()]
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * b.abs().max(1.0)
}

#[test]
fn python_layout_tests_pass() {
    let Some(py) = python() else { return };
    let out = Command::new(&py)
        .args(["-m", "unittest", "discover", "-s"])
        .arg(repo().join("clients/python"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn python_client_prints_the_published_samples() {
    let Some(py) = python() else { return };
    let settings = unique_settings();
    let _daemon = Daemon::start(&settings);
    let out = run_client(
        &py,
        &[
            "--service-prefix",
            &settings.service_prefix,
            "--count",
            "5",
            "--json",
        ],
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "status {:?}\nstdout {stdout}\nstderr {}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    let lines: Vec<&str> = stdout.lines().collect();
    assert_eq!(lines.len(), 5, "{stdout}");
    let first: u64 = json_field(lines[0], "sequence").parse().unwrap();
    for (k, line) in lines.iter().enumerate() {
        let seq: u64 = json_field(line, "sequence").parse().unwrap();
        // The client keeps up with 200 Hz: consecutive samples.
        assert_eq!(seq, first + k as u64, "{line}");
        let o = output(seq);
        let f = |key: &str| json_field(line, key).parse::<f64>().unwrap();
        assert_eq!(
            json_field(line, "timestamp_ns"),
            (1_000_000 * seq).to_string()
        );
        assert!(
            close(f("heading_unwrapped_rad"), o.heading_deg.to_radians()),
            "{line}"
        );
        let wrapped = l3gd20d::publish::message::wrap_rad(o.heading_deg.to_radians());
        assert!(close(f("heading_rad"), wrapped), "{line}");
        assert!(close(f("yaw_rate_rad_s"), 750f64.to_radians()), "{line}");
        assert!(close(f("heading_std_rad"), 0.5f64.to_radians()), "{line}");
        let bias = o.bias_dps.to_radians() as f32;
        assert!((f("bias_rad_s") - bias as f64).abs() < 1e-9, "{line}");
        assert_eq!(f("temperature_c"), -2.5);
        assert_eq!(json_field(line, "motion_state"), "2");
        assert_eq!(json_field(line, "motion"), "\"straight\"");
        assert_eq!(
            json_field(line, "flags"),
            Flags::DEGRADED.bits().to_string()
        );
    }
}

/// Starts the client on `settings` without --count, waits for its first
/// line (or, with `wait_for_line` false, half a second), sends SIGTERM and
/// returns its exit status and stderr.
fn sigterm_client(
    py: &PathBuf,
    settings: &PublishSettings,
    wait_for_line: bool,
) -> (std::process::ExitStatus, String) {
    use std::io::{BufRead, BufReader, Read};
    let mut child = Command::new(py)
        .arg(repo().join("clients/python/l3gd20d_client.py"))
        .args(["--service-prefix", &settings.service_prefix])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("python starts");
    if wait_for_line {
        let mut first = String::new();
        BufReader::new(child.stdout.as_mut().unwrap())
            .read_line(&mut first)
            .unwrap();
        assert!(!first.is_empty(), "the client printed nothing");
    } else {
        std::thread::sleep(Duration::from_millis(500));
    }
    // Let it enter its wait (well inside the 2 s between samples).
    std::thread::sleep(Duration::from_millis(300));
    // SAFETY: kill(2) on our own child's pid.
    assert_eq!(unsafe { libc::kill(child.id() as i32, libc::SIGTERM) }, 0);
    let deadline = Instant::now() + TIMEOUT;
    let status = loop {
        if let Some(st) = child.try_wait().unwrap() {
            break st;
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            panic!("the client did not end within {TIMEOUT:?} of SIGTERM");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let mut stderr = String::new();
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut stderr)
        .unwrap();
    (status, stderr)
}

#[test]
fn sigterm_ends_the_python_client_with_status_0_while_receiving_or_waiting() {
    let Some(py) = python() else { return };
    let settings = unique_settings();
    // One sample every 2 s: the client is in iceoryx2's wait when SIGTERM
    // comes, which then fails with InterruptSignal before the handler runs.
    let daemon = Daemon::start_every(&settings, Duration::from_secs(2));
    let (status, stderr) = sigterm_client(&py, &settings, true);
    assert_eq!(status.code(), Some(0), "{stderr}");
    assert!(!stderr.contains("Traceback"), "{stderr}");
    drop(daemon);
    // No daemon: the client waits for the services; SIGTERM ends that too.
    let (status, stderr) = sigterm_client(&py, &unique_settings(), false);
    assert_eq!(status.code(), Some(0), "{stderr}");
    assert!(!stderr.contains("Traceback"), "{stderr}");
}

#[test]
fn python_client_reads_the_status() {
    let Some(py) = python() else { return };
    let settings = unique_settings();
    let _daemon = Daemon::start(&settings);
    let out = run_client(
        &py,
        &["--service-prefix", &settings.service_prefix, "--status"],
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "stdout {stdout}\nstderr {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let line = stdout.trim();
    assert_eq!(json_field(line, "state_name"), "\"running\"");
    assert_eq!(json_field(line, "samples"), "4242");
    assert_eq!(json_field(line, "bus_errors"), "1");
    assert_eq!(json_field(line, "sample_rate_hz"), "759.5");
    assert_eq!(json_field(line, "last_error"), "\"i2c: nack at 0x6b\"");
    // StatusV2: the lost counts by cause and the degraded reasons.
    assert_eq!(json_field(line, "published"), "4100");
    assert_eq!(json_field(line, "lost_stall"), "105");
    assert_eq!(json_field(line, "lost"), "142");
    assert_eq!(json_field(line, "degraded_reasons"), "34");
    assert_eq!(
        json_field(line, "degraded_text"),
        "\"a long input gap was integrated blind; sensor fault\""
    );
    assert!(
        line.contains("\"degraded\": [\"long-gap\", \"sensor-fault\"]"),
        "{line}"
    );
}

/// Field-by-field equality of a Python JSON line and the Rust sample with
/// the same sequence number. Python prints floats in their shortest
/// round-trip form, so parsing them back gives the very same bits.
fn assert_same(line: &str, h: &l3gd20d::publish::HeadingV1) {
    let f64_of = |key: &str| json_field(line, key).parse::<f64>().unwrap();
    assert_eq!(
        json_field(line, "timestamp_ns"),
        h.timestamp_ns.to_string(),
        "{line}"
    );
    assert_eq!(
        f64_of("heading_rad").to_bits(),
        h.heading_rad.to_bits(),
        "{line}"
    );
    assert_eq!(
        f64_of("heading_unwrapped_rad").to_bits(),
        h.heading_unwrapped_rad.to_bits(),
        "{line}"
    );
    assert_eq!(
        f64_of("yaw_rate_rad_s").to_bits(),
        h.yaw_rate_rad_s.to_bits(),
        "{line}"
    );
    assert_eq!(
        f64_of("heading_std_rad").to_bits(),
        h.heading_std_rad.to_bits(),
        "{line}"
    );
    // ctypes widens f32 to a Python float exactly; narrowing back is exact.
    assert_eq!(
        (f64_of("bias_rad_s") as f32).to_bits(),
        h.bias_rad_s.to_bits(),
        "{line}"
    );
    assert_eq!(
        (f64_of("temperature_c") as f32).to_bits(),
        h.temperature_c.to_bits(),
        "{line}"
    );
    assert_eq!(
        json_field(line, "motion_state"),
        h.motion_state.to_string(),
        "{line}"
    );
    assert_eq!(json_field(line, "flags"), h.flags.to_string(), "{line}");
}

/// `l3gd20d run --mock` with the Python client and a Rust subscriber side by
/// side: every sample the Python client prints is, field for field, the one
/// the Rust subscriber received with that sequence number (the Rust side is
/// checked against the simulated truth in tests/daemon.rs).
#[test]
fn python_client_sees_what_a_rust_subscriber_sees_from_the_daemon() {
    let Some(py) = python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("l3gd20d.toml");
    std::fs::write(&cfg, "[pipeline]\nstartup_s = 0.5\n").unwrap();
    let settings = unique_settings();
    let daemon = Command::new(env!("CARGO_BIN_EXE_l3gd20d"))
        .args([
            "run",
            "--mock=static",
            "--service-prefix",
            &settings.service_prefix,
        ])
        .arg("--config")
        .arg(&cfg)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("l3gd20d run starts");
    struct Kill(std::process::Child);
    impl Drop for Kill {
        fn drop(&mut self) {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
    let mut guard = Kill(daemon);

    let deadline = Instant::now() + TIMEOUT;
    let mut sub = loop {
        if let Some(s) = l3gd20d::publish::Subscriber::try_open(&settings).unwrap() {
            break s;
        }
        assert!(
            Instant::now() < deadline,
            "the daemon's services never appeared"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    let prefix = settings.service_prefix.clone();
    let py2 = py.clone();
    let client = std::thread::spawn(move || {
        run_client(
            &py2,
            &["--service-prefix", &prefix, "--count", "120", "--json"],
        )
    });
    let mut seen = std::collections::HashMap::new();
    while !client.is_finished() {
        assert!(
            Instant::now() < deadline + TIMEOUT,
            "python client never finished"
        );
        if let Some(r) = sub.receive_timeout(Duration::from_millis(50)).unwrap() {
            seen.insert(r.heading.sequence, r.heading);
        }
    }
    while let Some(r) = sub.try_receive().unwrap() {
        seen.insert(r.heading.sequence, r.heading);
    }
    let out = client.join().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "stdout {stdout}\nstderr {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let lines: Vec<&str> = stdout.lines().collect();
    assert_eq!(lines.len(), 120, "{stdout}");
    let mut compared = 0;
    let mut calibrated = 0;
    for line in &lines {
        let seq: u64 = json_field(line, "sequence").parse().unwrap();
        if let Some(h) = seen.get(&seq) {
            assert_same(line, h);
            compared += 1;
            calibrated += usize::from(h.flags & Flags::CALIBRATING.bits() == 0);
        }
    }
    // The Rust subscriber joined first and keeps up: it has them all.
    assert_eq!(compared, 120, "compared {compared} of 120");
    // 120 samples at 95 Hz outlast the 0.5 s start-up window: real values
    // (bias, rate) were compared, not only the zeros of calibration.
    assert!(calibrated > 0, "every sample was still calibrating");

    // SAFETY: kill(2) on our own child's pid.
    assert_eq!(unsafe { libc::kill(guard.0.id() as i32, libc::SIGTERM) }, 0);
    assert!(
        guard.0.wait().unwrap().success(),
        "SIGTERM stops the daemon cleanly"
    );
}
