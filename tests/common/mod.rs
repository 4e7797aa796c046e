//! Helpers shared by the integration tests (`mod common;`): the real
//! recordings' directory, and the harness of tests/faults.rs and
//! tests/soak.rs: the built daemon on the mock device in a private world
//! (service prefix, iceoryx2 prefix and root path, state directory), and a
//! subscriber that records what it sees.
#![allow(dead_code)] // each test crate uses its own part

use std::fs::File;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use l3gd20d::publish::{DaemonState, HeadingV1, PublishSettings, StatusV2, Subscriber};

pub const BIN: &str = env!("CARGO_BIN_EXE_l3gd20d");
/// The mock's ODR with the default config.
pub const ODR_HZ: f64 = 95.0;
/// Generous bound on every wait: the machines running this are shared.
pub const PATIENCE: Duration = Duration::from_secs(60);

/// One test's private world: config, iceoryx2 files, state, logs.
pub struct Env {
    pub dir: tempfile::TempDir,
    pub prefix: String,
    pub iox_prefix: String,
    pub config: PathBuf,
}

impl Env {
    /// `extra` is appended to the config (e.g. a `[device.mock_faults]` table).
    pub fn new(test: &str, extra: &str) -> Env {
        Env::with_state(test, extra, None)
    }

    /// Like [`Env::new`], with the state directory at `state` instead of
    /// the test's own.
    pub fn with_state(test: &str, extra: &str, state: Option<&Path>) -> Env {
        let dir = tempfile::tempdir().unwrap();
        let pid = std::process::id();
        let prefix = format!("l3gd20d-faults-{pid}-{test}");
        // Short: it starts every shared-memory file name.
        let iox_prefix = format!("lf{}{}_", pid % 100_000, &test[..test.len().min(6)]);
        let root = dir.path().join("iox");
        let state = state.map_or_else(|| dir.path().join("state"), Path::to_path_buf);
        let body = format!(
            "[pipeline]\nstartup_s = 1.0\ndegraded_clear_still_s = 2.0\n\
             [publish]\nstatus_interval_s = 0.2\niceoryx2_root_path = \"{}/\"\niceoryx2_prefix = \"{iox_prefix}\"\n\
             [state]\ndirectory = \"{}\"\nsave_interval_s = 1.0\n{extra}",
            root.display(),
            state.display()
        );
        let config = dir.path().join("l3gd20d.toml");
        std::fs::write(&config, body).unwrap();
        Env {
            dir,
            prefix,
            iox_prefix,
            config,
        }
    }

    pub fn settings(&self) -> PublishSettings {
        PublishSettings {
            service_prefix: self.prefix.clone(),
            root_path: Some(self.dir.path().join("iox/")),
            iceoryx2_prefix: Some(self.iox_prefix.clone()),
        }
    }

    pub fn log(&self, name: &str) -> PathBuf {
        self.dir.path().join(format!("{name}.log"))
    }

    /// Starts `l3gd20d run --mock=PROFILE`; stderr goes to `{log}.log`.
    pub fn start(&self, profile: &str, log: &str) -> Daemon {
        let err = File::create(self.log(log)).unwrap();
        let child = Command::new(BIN)
            .arg("run")
            .arg(format!("--mock={profile}"))
            .arg("--service-prefix")
            .arg(&self.prefix)
            .arg("--config")
            .arg(&self.config)
            .stdout(Stdio::null())
            .stderr(Stdio::from(err))
            .spawn()
            .unwrap();
        Daemon {
            child,
            log: self.log(log),
        }
    }

    /// Files of this test's iceoryx2 prefix in /dev/shm, except the
    /// `*.global_mgmt` segment iceoryx2 0.10 keeps per prefix by design.
    pub fn shm_files(&self) -> Vec<String> {
        std::fs::read_dir("/dev/shm")
            .map(|d| {
                d.filter_map(|e| e.ok())
                    .map(|e| e.file_name().to_string_lossy().into_owned())
                    .filter(|n| n.starts_with(&self.iox_prefix) && !n.ends_with(".global_mgmt"))
                    .collect()
            })
            .unwrap_or_default()
    }

    /// Files under this test's iceoryx2 root path (services, nodes).
    pub fn root_files(&self) -> Vec<PathBuf> {
        fn walk(p: &Path, out: &mut Vec<PathBuf>) {
            if let Ok(d) = std::fs::read_dir(p) {
                for e in d.flatten() {
                    let path = e.path();
                    if path.is_dir() {
                        walk(&path, out);
                    } else {
                        out.push(path);
                    }
                }
            }
        }
        let mut out = Vec::new();
        walk(&self.dir.path().join("iox"), &mut out);
        out
    }
}

impl Drop for Env {
    fn drop(&mut self) {
        // The per-prefix management segment outlives every node; remove it
        // so the tests leave /dev/shm as they found it.
        if let Ok(d) = std::fs::read_dir("/dev/shm") {
            for e in d.flatten() {
                if e.file_name()
                    .to_string_lossy()
                    .starts_with(&self.iox_prefix)
                {
                    let _ = std::fs::remove_file(e.path());
                }
            }
        }
    }
}

pub struct Daemon {
    pub child: Child,
    pub log: PathBuf,
}

impl Daemon {
    pub fn log_text(&self) -> String {
        let mut s = String::new();
        if let Ok(mut f) = File::open(&self.log) {
            let _ = f.read_to_string(&mut s);
        }
        s
    }

    pub fn signal(&self, sig: i32) {
        // SAFETY: kill(2) on our own child's pid.
        let rc = unsafe { libc::kill(self.child.id() as i32, sig) };
        assert_eq!(rc, 0, "kill failed");
    }

    pub fn assert_running(&mut self) {
        if let Some(st) = self.child.try_wait().unwrap() {
            panic!("the daemon exited ({st:?}):\n{}", self.log_text());
        }
    }

    /// SIGTERM, then the exit must be clean and the log free of panics.
    pub fn stop_cleanly(mut self) -> String {
        self.signal(libc::SIGTERM);
        let until = Instant::now() + PATIENCE;
        let status = loop {
            if let Some(st) = self.child.try_wait().unwrap() {
                break st;
            }
            assert!(Instant::now() < until, "the daemon ignored SIGTERM");
            std::thread::sleep(Duration::from_millis(20));
        };
        let log = self.log_text();
        assert!(
            status.success(),
            "SIGTERM must stop cleanly: {status:?}\n{log}"
        );
        assert!(!log.contains("panicked"), "{log}");
        log
    }
}

impl Drop for Daemon {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

pub fn open_subscriber(settings: &PublishSettings) -> Subscriber {
    let until = Instant::now() + PATIENCE;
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

/// Everything one subscriber saw.
#[derive(Default)]
pub struct Seen {
    pub headings: Vec<HeadingV1>,
    pub statuses: Vec<StatusV2>,
}

impl Seen {
    pub fn states(&self) -> impl Iterator<Item = Option<DaemonState>> + '_ {
        self.statuses.iter().map(|s| s.daemon_state())
    }

    pub fn any_flag(&self, f: u32) -> bool {
        self.headings.iter().any(|h| h.flags & f != 0)
    }

    /// Span of the received headings' daemon time, seconds.
    pub fn span_s(&self) -> f64 {
        match (self.headings.first(), self.headings.last()) {
            (Some(a), Some(b)) => (b.timestamp_ns - a.timestamp_ns) as f64 * 1e-9,
            _ => 0.0,
        }
    }

    /// Index of the largest jump of the timestamps, and its length in s.
    pub fn largest_jump(&self) -> (usize, f64) {
        self.headings
            .windows(2)
            .enumerate()
            .map(|(i, w)| (i + 1, (w[1].timestamp_ns - w[0].timestamp_ns) as f64 * 1e-9))
            .fold((0, 0.0), |a, b| if b.1 > a.1 { b } else { a })
    }
}

/// Receives headings and statuses until `done` says so; panics after
/// [`PATIENCE`] with `what` it was waiting for.
pub fn collect(sub: &mut Subscriber, what: &str, mut done: impl FnMut(&Seen) -> bool) -> Seen {
    let mut seen = Seen::default();
    let until = Instant::now() + PATIENCE;
    loop {
        while let Some(r) = sub.receive_timeout(Duration::from_millis(20)).unwrap() {
            seen.headings.push(r.heading);
            if seen.headings.len() % 64 == 0 {
                break;
            }
        }
        // The status service is created just after the heading one: an
        // error here at start is a race, retried on the next round.
        if let Ok(Some(st)) = sub.latest_status(Duration::ZERO) {
            seen.statuses.push(st);
        }
        if done(&seen) {
            return seen;
        }
        assert!(
            Instant::now() < until,
            "gave up waiting for {what}: {} headings over {:.1} s, states {:?}",
            seen.headings.len(),
            seen.span_s(),
            seen.states().collect::<Vec<_>>()
        );
    }
}

pub fn assert_stamps_increase(seen: &Seen) {
    for w in seen.headings.windows(2) {
        assert!(
            w[1].timestamp_ns > w[0].timestamp_ns,
            "timestamps must increase: {} then {} (sequences {} {})",
            w[0].timestamp_ns,
            w[1].timestamp_ns,
            w[0].sequence,
            w[1].sequence
        );
    }
}

/// Samples are never stamped closer together than the chip makes them (a
/// batch read after a stall squeezed into a few nanoseconds would integrate
/// the lost time wrongly): any 16 consecutive stamps span at least half of
/// 16 sample periods (host jitter is under one period per batch).
pub fn assert_stamps_no_denser_than_the_odr(seen: &Seen) {
    let min_ns = (0.5 * 16.0 / ODR_HZ * 1e9) as u64;
    for w in seen.headings.windows(17) {
        let span = w[16].timestamp_ns - w[0].timestamp_ns;
        assert!(
            span >= min_ns,
            "17 samples stamped within {span} ns (sequences {}..{})",
            w[0].sequence,
            w[16].sequence
        );
    }
}

/// The sequence is continuous for this subscriber: nothing published was lost
/// on the way, and no restart.
pub fn assert_no_sequence_loss(sub: &Subscriber) {
    let t = sub.tracker();
    assert_eq!(
        (t.gaps(), t.missed(), t.restarts()),
        (0, 0, 0),
        "sequence gaps, missed, restarts"
    );
}

pub fn spawn_echo(env: &Env, name: &str) -> Child {
    Command::new(BIN)
        .args(["echo", "--service-prefix", &env.prefix, "--config"])
        .arg(&env.config)
        .stdout(Stdio::from(
            File::create(env.log(&format!("{name}.out"))).unwrap(),
        ))
        .stderr(Stdio::from(
            File::create(env.log(&format!("{name}.err"))).unwrap(),
        ))
        .spawn()
        .unwrap()
}

pub fn lines_of(path: &Path) -> usize {
    std::fs::read_to_string(path).map_or(0, |t| t.lines().count())
}

pub fn wait_for(what: &str, mut cond: impl FnMut() -> bool) {
    let until = Instant::now() + PATIENCE;
    while !cond() {
        assert!(Instant::now() < until, "gave up waiting for {what}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// The real recordings beside the repository: CI puts `shared/` beside its
/// clone. Missing is a failure under CI and a skip elsewhere.
pub fn real_dir() -> Option<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/real");
    if dir.is_dir() {
        return Some(dir);
    }
    assert!(
        std::env::var("CI").as_deref() != Ok("true"),
        "{} is missing (CI must provide shared/ beside the clone)",
        dir.display()
    );
    eprintln!("skipping: {} not found", dir.display());
    None
}

/// What a simulated recording replayed against its truth column gave.
pub struct Replayed {
    /// Running samples covered by 3 std, and DEGRADED.
    pub coverage: l3gd20d::evaluate::Coverage,
    /// The last sample's error (signed, wrapped) and std, deg.
    pub final_error_deg: f64,
    pub final_std_deg: f64,
}

impl Replayed {
    /// Share of the running samples (CALIBRATING clear) within 3 std.
    pub fn covered(&self) -> f64 {
        self.coverage.covered as f64 / self.coverage.running.max(1) as f64
    }

    /// Share of the running samples flagged DEGRADED.
    pub fn degraded(&self) -> f64 {
        self.coverage.degraded as f64 / self.coverage.running.max(1) as f64
    }
}

/// Replays simulated `recs` through `p`, every output finite, each error
/// against the truth column.
pub fn replay_against_truth(
    p: &mut l3gd20d::pipeline::Pipeline,
    recs: &[l3gd20d::recording::Record],
) -> Replayed {
    let mut out = Replayed {
        coverage: l3gd20d::evaluate::Coverage::default(),
        final_error_deg: 0.0,
        final_std_deg: 0.0,
    };
    for r in recs {
        let o = p.push(&l3gd20d::replay::record_to_sample(r));
        let truth = r.truth_heading_deg.expect("the simulator writes the truth");
        let e = l3gd20d::sample::wrap_deg(o.heading_deg - truth);
        assert!(e.is_finite() && o.heading_std_deg.is_finite());
        out.coverage.push(e, &o);
        out.final_error_deg = e;
        out.final_std_deg = o.heading_std_deg;
    }
    out
}
