//! The iceoryx2 services end to end in one process: a publisher thread and a
//! subscriber (or control client) in the test thread, each owning its own
//! node and ports, on a service prefix of its own so tests run in parallel.

use std::f64::consts::PI;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc;
use std::thread::JoinHandle;
use std::time::Duration;

use l3gd20d::publish::message::{ControlRequestV1, request_kind};
use l3gd20d::publish::services::HEADING_SUBSCRIBER_BUFFER;
use l3gd20d::publish::{
    CalibrationState, ControlClient, ControlCode, ControlRequest, ControlResponse, DaemonState,
    PublishSettings, Publisher, SequenceEvent, StatusV2, Subscriber,
};
use l3gd20d::sample::Flags;
use l3gd20d::{HeadingOutput, MotionState};

/// Generous: only reached when something is broken.
const TIMEOUT: Duration = Duration::from_secs(10);

fn unique_settings() -> PublishSettings {
    static N: AtomicU64 = AtomicU64::new(0);
    PublishSettings::with_prefix(format!(
        "l3gd20d-test-{}-{}",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    ))
}

fn output(i: u64) -> HeadingOutput {
    HeadingOutput {
        t_s: i as f64 * 0.01,
        heading_deg: 10.0 * i as f64,
        yaw_rate_dps: 1.0 + i as f64,
        bias_dps: -0.5,
        heading_std_deg: 0.25,
        temperature_c: 1.5,
        vibration: 0.0,
        motion_state: MotionState::Turning,
        flags: Flags::HDE_APPLIED,
    }
}

enum Cmd {
    /// Publish outputs `range` (timestamp = 1000 * i), then notify once.
    Publish(std::ops::Range<u64>),
    Status(Box<StatusV2>),
    /// Reply when every command before this one is done.
    Sync(mpsc::Sender<()>),
}

/// A daemon stand-in: owns a [`Publisher`] in its own thread, runs commands
/// and answers control requests like the correction loop would.
struct Daemon {
    tx: Option<mpsc::Sender<Cmd>>,
    thread: Option<JoinHandle<Vec<ControlRequest>>>,
}

impl Daemon {
    fn start(settings: &PublishSettings) -> Daemon {
        let settings = settings.clone();
        let (tx, rx) = mpsc::channel::<Cmd>();
        let (ready_tx, ready_rx) = mpsc::channel();
        let thread = std::thread::spawn(move || {
            let mut publisher = Publisher::new(&settings).expect("publisher starts");
            ready_tx.send(()).unwrap();
            let mut status = StatusV2::default();
            let mut seen = Vec::new();
            loop {
                match rx.recv_timeout(Duration::from_millis(1)) {
                    Ok(Cmd::Publish(range)) => {
                        for i in range {
                            publisher.publish(&output(i), 1000 * i).unwrap();
                        }
                        publisher.notify().unwrap();
                    }
                    Ok(Cmd::Status(s)) => {
                        status = *s;
                        publisher.publish_status(&status).unwrap();
                    }
                    Ok(Cmd::Sync(done)) => done.send(()).unwrap(),
                    Err(mpsc::RecvTimeoutError::Timeout) => {}
                    Err(mpsc::RecvTimeoutError::Disconnected) => return seen,
                }
                publisher
                    .poll_control(|req| {
                        seen.push(req);
                        match req {
                            ControlRequest::SetHeading { heading_rad } if heading_rad > PI => {
                                ControlResponse::error(ControlCode::InvalidArgument, status)
                            }
                            ControlRequest::SetHeading { .. } => ControlResponse::ok(status),
                            ControlRequest::Recalibrate => {
                                status.calibration = CalibrationState::Running as u32;
                                ControlResponse::ok(status)
                            }
                            ControlRequest::GetStatus => ControlResponse::ok(status),
                        }
                    })
                    .unwrap();
            }
        });
        ready_rx.recv_timeout(TIMEOUT).expect("publisher ready");
        Daemon {
            tx: Some(tx),
            thread: Some(thread),
        }
    }

    fn send(&self, cmd: Cmd) {
        self.tx.as_ref().unwrap().send(cmd).unwrap();
    }

    fn publish(&self, range: std::ops::Range<u64>) {
        self.send(Cmd::Publish(range));
        self.sync();
    }

    fn sync(&self) {
        let (tx, rx) = mpsc::channel();
        self.send(Cmd::Sync(tx));
        rx.recv_timeout(TIMEOUT).expect("daemon thread answers");
    }

    /// Stops the thread and returns the control requests it served.
    fn stop(mut self) -> Vec<ControlRequest> {
        self.tx.take();
        self.thread.take().unwrap().join().expect("daemon thread")
    }
}

impl Drop for Daemon {
    fn drop(&mut self) {
        self.tx.take();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn receive(sub: &mut Subscriber) -> l3gd20d::publish::Received {
    sub.receive_timeout(TIMEOUT)
        .unwrap()
        .expect("a heading within the timeout")
}

#[test]
fn late_joiner_gets_the_last_sample_with_its_values() {
    let settings = unique_settings();
    let daemon = Daemon::start(&settings);
    daemon.publish(0..5);

    let mut sub = Subscriber::open(&settings).unwrap();
    let first = receive(&mut sub);
    assert_eq!(first.event, SequenceEvent::First);
    let h = first.heading;
    assert_eq!(h.sequence, 4);
    assert_eq!(h.timestamp_ns, 4000);
    assert!((h.heading_rad - 40f64.to_radians()).abs() < 1e-12);
    assert!((h.heading_unwrapped_rad - 40f64.to_radians()).abs() < 1e-12);
    assert!((h.yaw_rate_rad_s - 5f64.to_radians()).abs() < 1e-12);
    assert!((h.heading_std_rad - 0.25f64.to_radians()).abs() < 1e-12);
    assert!((h.bias_rad_s - (-0.5f64).to_radians() as f32).abs() < 1e-9);
    assert_eq!(h.temperature_c, 1.5);
    assert_eq!(h.motion_state, MotionState::Turning as u32);
    assert_eq!(h.flags, Flags::HDE_APPLIED.bits());
    // History is one sample: nothing older follows.
    assert!(sub.try_receive().unwrap().is_none());

    daemon.publish(5..8);
    for seq in 5..8 {
        let r = receive(&mut sub);
        assert_eq!((r.heading.sequence, r.event), (seq, SequenceEvent::Next));
    }
    assert_eq!(sub.tracker().gaps(), 0);
    assert_eq!(sub.publisher_count(), 1);
}

#[test]
fn overflow_of_a_stalled_subscriber_is_counted_as_a_gap() {
    let settings = unique_settings();
    let daemon = Daemon::start(&settings);
    let mut sub = Subscriber::open(&settings).unwrap();
    daemon.publish(0..1);
    assert_eq!(receive(&mut sub).heading.sequence, 0);

    // The subscriber reads nothing while 200 samples go out: its buffer keeps
    // the newest ones and the publisher is never held up.
    daemon.publish(1..201);
    let r = receive(&mut sub);
    let missed = 200 - HEADING_SUBSCRIBER_BUFFER as u64;
    assert_eq!(r.event, SequenceEvent::Gap { missed });
    assert_eq!(r.heading.sequence, 1 + missed);
    let mut last = r.heading.sequence;
    while let Some(r) = sub.try_receive().unwrap() {
        assert_eq!(r.event, SequenceEvent::Next);
        last = r.heading.sequence;
    }
    assert_eq!(last, 200);
    assert_eq!((sub.tracker().gaps(), sub.tracker().missed()), (1, missed));
}

#[test]
fn restarted_publisher_is_seen_as_a_restart() {
    let settings = unique_settings();
    let daemon = Daemon::start(&settings);
    let mut sub = Subscriber::open(&settings).unwrap();
    daemon.publish(0..3);
    for _ in 0..3 {
        receive(&mut sub);
    }
    daemon.stop();

    // The subscriber keeps the service alive; the new daemon opens it again.
    let daemon = Daemon::start(&settings);
    daemon.publish(0..2);
    let r = receive(&mut sub);
    assert_eq!((r.heading.sequence, r.event), (0, SequenceEvent::Restart));
    assert_eq!(receive(&mut sub).event, SequenceEvent::Next);
    assert_eq!(sub.tracker().restarts(), 1);
    assert_eq!(sub.tracker().gaps(), 0);
}

#[test]
fn status_is_published_with_history_for_late_subscribers() {
    let settings = unique_settings();
    let daemon = Daemon::start(&settings);
    let mut status = StatusV2 {
        state: DaemonState::Degraded as u32,
        calibration: CalibrationState::Fallback as u32,
        sample_rate_hz: 94.7,
        samples: 12345,
        overruns: 2,
        bus_errors: 3,
        dropped: 4,
        sequence_gaps: 5,
        uptime_ns: 99_000_000_000,
        ..Default::default()
    };
    status.set_last_error("fifo overrun at sample 12000");
    daemon.send(Cmd::Status(Box::new(status)));
    daemon.sync();

    let mut sub = Subscriber::open(&settings).unwrap();
    let got = sub.latest_status(TIMEOUT).unwrap().expect("a status");
    assert_eq!(got, status);
    assert_eq!(got.daemon_state(), Some(DaemonState::Degraded));
    assert_eq!(got.last_error(), "fifo overrun at sample 12000");
}

#[test]
fn control_requests_round_trip() {
    let settings = unique_settings();
    let daemon = Daemon::start(&settings);
    let status = StatusV2 {
        state: DaemonState::Running as u32,
        samples: 777,
        ..Default::default()
    };
    daemon.send(Cmd::Status(Box::new(status)));
    daemon.sync();

    let client = ControlClient::open(&settings).unwrap();
    let r = client.request(ControlRequest::GetStatus, TIMEOUT).unwrap();
    assert_eq!(r.code, ControlCode::Ok);
    assert_eq!(r.status.samples, 777);

    let r = client
        .request(ControlRequest::SetHeading { heading_rad: 1.25 }, TIMEOUT)
        .unwrap();
    assert_eq!(r.code, ControlCode::Ok);
    let r = client
        .request(ControlRequest::SetHeading { heading_rad: 4.0 }, TIMEOUT)
        .unwrap();
    assert_eq!(r.code, ControlCode::InvalidArgument);

    let r = client
        .request(ControlRequest::Recalibrate, TIMEOUT)
        .unwrap();
    assert_eq!(r.code, ControlCode::Ok);
    assert_eq!(
        r.status.calibration_state(),
        Some(CalibrationState::Running)
    );

    // Requests that do not decode never reach the handler.
    let unknown = ControlRequestV1 {
        kind: 99,
        reserved: 0,
        arg: 0.0,
    };
    let r = client.request_wire(unknown, TIMEOUT).unwrap();
    assert_eq!(r.code, ControlCode::UnknownRequest as u32);
    assert_eq!(r.status.samples, 777);
    let nan = ControlRequestV1 {
        kind: request_kind::SET_HEADING,
        reserved: 0,
        arg: f64::NAN,
    };
    let r = client.request_wire(nan, TIMEOUT).unwrap();
    assert_eq!(r.code, ControlCode::InvalidArgument as u32);

    drop(client);
    assert_eq!(
        daemon.stop(),
        vec![
            ControlRequest::GetStatus,
            ControlRequest::SetHeading { heading_rad: 1.25 },
            ControlRequest::SetHeading { heading_rad: 4.0 },
            ControlRequest::Recalibrate,
        ]
    );
}

#[test]
fn clients_find_nothing_and_create_nothing_without_a_daemon() {
    let settings = unique_settings();
    assert!(Subscriber::try_open(&settings).unwrap().is_none());
    let e = Subscriber::open(&settings).err().expect("no daemon");
    assert!(format!("{e:#}").contains("daemon"), "{e:#}");
    assert!(ControlClient::open(&settings).is_err());
    // Still nothing: opening did not create the services.
    assert!(Subscriber::try_open(&settings).unwrap().is_none());
}

#[test]
fn a_second_publisher_on_the_same_prefix_is_refused() {
    let settings = unique_settings();
    let _daemon = Daemon::start(&settings);
    let e = std::thread::spawn(move || Publisher::new(&settings).err())
        .join()
        .unwrap()
        .expect("second publisher refused");
    assert!(format!("{e:#}").contains("another daemon"), "{e:#}");
}

#[test]
fn custom_root_path_and_prefix_are_used_by_both_sides() {
    let dir = tempfile::tempdir().unwrap();
    let settings = PublishSettings {
        root_path: Some(dir.path().to_path_buf()),
        iceoryx2_prefix: Some(format!("l3t{}_", std::process::id())),
        ..unique_settings()
    };
    let daemon = Daemon::start(&settings);
    daemon.publish(0..1);
    let mut sub = Subscriber::open(&settings).unwrap();
    assert_eq!(receive(&mut sub).heading.sequence, 0);
    // iceoryx2's defaults do not see these services.
    let default_side = PublishSettings::with_prefix(settings.service_prefix.clone());
    assert!(Subscriber::try_open(&default_side).unwrap().is_none());
    assert!(std::fs::read_dir(dir.path()).unwrap().next().is_some());
}

/// `l3gd20d echo` as a child process, its output lines arriving on channels.
struct Echo {
    child: std::process::Child,
    stdout: mpsc::Receiver<String>,
    stderr: mpsc::Receiver<String>,
}

impl Echo {
    fn spawn(settings: &PublishSettings, extra: &[&str]) -> Echo {
        use std::io::BufRead;
        use std::process::{Command, Stdio};
        let mut child = Command::new(env!("CARGO_BIN_EXE_l3gd20d"))
            .arg("echo")
            .args(["--service-prefix", &settings.service_prefix])
            .args(extra)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("l3gd20d echo starts");
        fn pump(r: impl std::io::Read + Send + 'static) -> mpsc::Receiver<String> {
            let (tx, rx) = mpsc::channel();
            std::thread::spawn(move || {
                for line in std::io::BufReader::new(r).lines() {
                    let Ok(line) = line else { break };
                    if tx.send(line).is_err() {
                        break;
                    }
                }
            });
            rx
        }
        let stdout = pump(child.stdout.take().unwrap());
        let stderr = pump(child.stderr.take().unwrap());
        Echo {
            child,
            stdout,
            stderr,
        }
    }

    /// Waits for a stderr line containing `text`.
    fn expect_note(&self, text: &str) -> String {
        loop {
            let line = self
                .stderr
                .recv_timeout(TIMEOUT)
                .unwrap_or_else(|_| panic!("echo said nothing containing {text:?}"));
            if line.contains(text) {
                return line;
            }
        }
    }

    /// Publishes on `daemon` (sequence from `*next`) until echo printed `n`
    /// more lines; returns them.
    fn lines_while_publishing(&self, daemon: &Daemon, next: &mut u64, n: usize) -> Vec<String> {
        let mut lines = Vec::new();
        let deadline = std::time::Instant::now() + TIMEOUT;
        while lines.len() < n {
            assert!(
                std::time::Instant::now() < deadline,
                "echo printed {lines:?}"
            );
            daemon.publish(*next..*next + 1);
            *next += 1;
            while let Ok(line) = self.stdout.recv_timeout(Duration::from_millis(10)) {
                lines.push(line);
            }
        }
        lines
    }

    fn wait_exit(mut self) -> std::process::ExitStatus {
        let deadline = std::time::Instant::now() + TIMEOUT;
        loop {
            if let Some(status) = self.child.try_wait().unwrap() {
                return status;
            }
            if std::time::Instant::now() > deadline {
                let _ = self.child.kill();
                panic!("echo did not exit");
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

fn json_field<'a>(line: &'a str, key: &str) -> &'a str {
    let start = line
        .find(&format!("\"{key}\":"))
        .unwrap_or_else(|| panic!("{key} in {line}"))
        + key.len()
        + 3;
    let rest = &line[start..];
    &rest[..rest.find([',', '}']).unwrap()]
}

#[test]
fn echo_waits_for_the_daemon_then_prints_count_json_lines() {
    let settings = unique_settings();
    let echo = Echo::spawn(&settings, &["--count", "3", "--json"]);
    echo.expect_note("waiting");

    let daemon = Daemon::start(&settings);
    let mut next = 0;
    let lines = echo.lines_while_publishing(&daemon, &mut next, 3);
    assert_eq!(lines.len(), 3, "{lines:?}");
    let first: u64 = json_field(&lines[0], "sequence").parse().unwrap();
    for (k, line) in lines.iter().enumerate() {
        let seq: u64 = json_field(line, "sequence").parse().unwrap();
        assert_eq!(seq, first + k as u64, "{line}");
        assert_eq!(json_field(line, "timestamp_ns"), (1000 * seq).to_string());
        let unwrapped: f64 = json_field(line, "heading_unwrapped_rad").parse().unwrap();
        assert_eq!(unwrapped, (10.0 * seq as f64).to_radians());
        assert_eq!(json_field(line, "motion"), "\"turning\"");
        assert_eq!(
            json_field(line, "flags"),
            Flags::HDE_APPLIED.bits().to_string()
        );
    }
    assert!(echo.wait_exit().success());
}

#[test]
fn echo_reports_a_daemon_restart_and_goes_on() {
    let settings = unique_settings();
    let daemon = Daemon::start(&settings);
    let echo = Echo::spawn(&settings, &["--count", "6"]);
    let mut next = 0;
    let before = echo.lines_while_publishing(&daemon, &mut next, 3);
    daemon.stop();

    let daemon = Daemon::start(&settings);
    let mut next = 0;
    let after = echo.lines_while_publishing(&daemon, &mut next, 6 - before.len());
    echo.expect_note("daemon restarted");
    assert!(after[0].contains(" seq=0 "), "{after:?}");
    assert!(before[0].starts_with("t=") && before[0].contains("state=turning"));
    assert!(echo.wait_exit().success());
}

#[test]
fn echo_exits_0_on_sigint() {
    let settings = unique_settings();
    let echo = Echo::spawn(&settings, &[]);
    echo.expect_note("waiting");
    // SAFETY: kill with a pid we own and a standard signal number.
    assert_eq!(
        unsafe { libc::kill(echo.child.id() as i32, libc::SIGINT) },
        0
    );
    assert_eq!(echo.wait_exit().code(), Some(0));
}

#[test]
fn echo_refuses_a_bad_prefix_with_status_2() {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_l3gd20d"))
        .args(["echo", "--service-prefix", "a//b"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("service prefix"));
}

const HELPER_ENV: &str = "L3GD20D_TEST_HELPER_PREFIX";

/// Not a test: the body of the process that `sigkilled_daemon_leaves_nothing_in_the_way`
/// kills. It publishes three samples, says "ready" and waits to die.
#[test]
#[ignore = "helper process, started by sigkilled_daemon_leaves_nothing_in_the_way"]
fn helper_publisher_process() {
    let Ok(prefix) = std::env::var(HELPER_ENV) else {
        return;
    };
    let mut p = Publisher::new(&PublishSettings::with_prefix(prefix)).unwrap();
    for i in 0..3 {
        p.publish(&output(i), 1000 * i).unwrap();
    }
    p.notify().unwrap();
    println!("ready");
    loop {
        p.poll_control(|_| ControlResponse::ok(StatusV2::default()))
            .ok();
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// Starts `helper_publisher_process` (this test binary, re-executed) as a
/// separate publisher process and waits until it says it is ready.
fn spawn_helper_publisher(settings: &PublishSettings) -> std::process::Child {
    use std::io::BufRead;
    let mut child = std::process::Command::new(std::env::current_exe().unwrap())
        .args([
            "--ignored",
            "--exact",
            "helper_publisher_process",
            "--nocapture",
        ])
        .env(HELPER_ENV, &settings.service_prefix)
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let stdout = child.stdout.take().unwrap();
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in std::io::BufReader::new(stdout)
            .lines()
            .map_while(Result::ok)
        {
            if line.contains("ready") {
                let _ = tx.send(());
            }
        }
    });
    rx.recv_timeout(TIMEOUT).expect("helper publisher ready");
    child
}

#[test]
fn sigkilled_daemon_leaves_nothing_in_the_way() {
    // iceoryx2 warns at length when it removes the dead node; expected here.
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
    let settings = unique_settings();
    let mut child = spawn_helper_publisher(&settings);
    let mut sub = Subscriber::open(&settings).unwrap();
    assert_eq!(receive(&mut sub).heading.sequence, 2);
    child.kill().unwrap(); // SIGKILL: no cleanup in the child
    child.wait().unwrap();

    // The dead publisher would hold the only publisher slot; the new daemon
    // removes it at start and takes over the existing services.
    let daemon = Daemon::start(&settings);
    daemon.publish(0..1);
    let r = receive(&mut sub);
    assert_eq!((r.heading.sequence, r.event), (0, SequenceEvent::Restart));
}

#[test]
fn echo_notices_a_sigkilled_daemon_and_takes_the_next_one() {
    // iceoryx2 warns at length when it removes the dead node; expected here.
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
    let settings = unique_settings();
    let mut child = spawn_helper_publisher(&settings);
    let echo = Echo::spawn(&settings, &["--count", "2"]);
    let first = echo.stdout.recv_timeout(TIMEOUT).expect("history sample");
    assert!(first.contains(" seq=2 "), "{first}");
    child.kill().unwrap();
    child.wait().unwrap();
    echo.expect_note("waiting for it to come back");

    let daemon = Daemon::start(&settings);
    let mut next = 0;
    let lines = echo.lines_while_publishing(&daemon, &mut next, 1);
    assert!(lines[0].contains(" seq=0 "), "{lines:?}");
    echo.expect_note("daemon restarted");
    assert!(echo.wait_exit().success());
}

#[test]
fn a_service_squatted_with_other_settings_is_a_clear_error() {
    let settings = unique_settings();
    let node = settings.node("squatter").unwrap();
    let name = settings.names().unwrap().heading;
    let _squat = node
        .service_builder(&name)
        .publish_subscribe::<l3gd20d::publish::HeadingV1>()
        .history_size(0)
        .subscriber_max_buffer_size(2)
        .create()
        .unwrap();
    let e = std::thread::spawn(move || Publisher::new(&settings).err())
        .join()
        .unwrap()
        .expect("refused");
    let msg = format!("{e:#}");
    assert!(
        msg.contains("other settings") && msg.contains("/heading"),
        "{msg}"
    );
}
