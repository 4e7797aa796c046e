//! End-to-end latency, CPU and memory of the daemon (docs/architecture.md section 6:
//! p99 <= 50 us, < 2 % of one core, < 16 MiB at 760 Hz), with iceoryx2's own
//! floor measured in the same run.
//!
//! ```sh
//! cargo bench --bench latency                      # 60 s per daemon run
//! cargo bench --bench latency -- --seconds 10      # shorter
//! cargo bench --bench latency -- --watermark 1     # drain every sample
//! cargo bench --bench latency -- --spin-us 0       # hand-over by unpark only
//! cargo bench --bench latency -- --help            # every flag
//! ```
//!
//! Not a criterion bench: one long run of a separate daemon process gives a
//! latency distribution and a CPU share, not a per-iteration time to average.
//!
//! What runs, for each subscriber mode (event wake-up: wait on the listener,
//! then drain; busy-poll: `try_receive` in a loop):
//! 1. `l3gd20d run` on the mock device at 760 Hz (temp config, its own
//!    `--service-prefix`, state in a temp dir); this process subscribes and
//!    records, per sample, CLOCK_MONOTONIC at receipt and `timestamp_ns`.
//!    The daemon's CPU over the measured window is the sum of its threads'
//!    run time from /proc/PID/task/TID/schedstat (nanoseconds; utime +
//!    stime from /proc/PID/stat, in 10 ms ticks, is printed beside it), its
//!    peak RSS (VmHWM from /proc/PID/status) is read at the end.
//! 2. The floor: this binary started again as a bare `Publisher` (no
//!    device, no ring, no pipeline) that publishes a batch of `watermark`
//!    samples every `watermark / 760` s, each stamped just before its
//!    publish, then notifies once, as the daemon does. Same subscriber code.
//!
//! Two latencies are reported. `timestamp_ns` is the sample's own time: the
//! acquisition stamps the newest sample of a FIFO drain with the read time
//! and spreads the older ones back by the sample period, so per sample
//! "receipt - timestamp_ns" includes up to (watermark - 1) / ODR of waiting
//! in the chip's FIFO, a choice of the watermark, not a cost of the daemon.
//! Per batch (samples received together; the newest of them), "receipt -
//! timestamp_ns" is from the FIFO read to the subscriber: what the daemon
//! adds, comparable with the floor's per-batch figure.

use std::fs;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use clap::{Parser, ValueEnum};
use l3gd20d::HeadingOutput;
use l3gd20d::clock::MonotonicClock;
use l3gd20d::publish::{PublishSettings, Publisher, SequenceEvent, Subscriber};

const ODR_HZ: f64 = 760.0;
const WARMUP: Duration = Duration::from_secs(2);

/// How the subscriber waits for samples.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum Mode {
    /// Wait on the listener, then drain.
    Event,
    /// `try_receive` in a loop.
    Busy,
}

impl Mode {
    fn name(self) -> &'static str {
        match self {
            Mode::Event => "event",
            Mode::Busy => "busy-poll",
        }
    }
}

/// End-to-end latency, CPU and memory of `l3gd20d run` on the mock device at
/// 760 Hz, beside iceoryx2's own floor (a bare publisher).
#[derive(Parser, Debug)]
#[command(name = "latency")]
struct Cli {
    /// Length of each daemon run, seconds.
    #[arg(long, default_value_t = 60.0)]
    seconds: f64,
    /// Length of each bare-publisher (floor) run, seconds.
    #[arg(long, default_value_t = 20.0)]
    floor_seconds: f64,
    /// FIFO watermark (8 is the shipped config; 1 drains every sample).
    #[arg(long, default_value_t = 8, value_parser = clap::value_parser!(u8).range(1..=31))]
    watermark: u8,
    /// The daemon's `acquire.handover_spin_us` (default: the shipped
    /// config's, not written to the bench's config).
    #[arg(long, value_parser = clap::value_parser!(u32).range(0..=2000))]
    spin_us: Option<u32>,
    /// Measure one subscriber mode only (default: both).
    #[arg(long, value_enum)]
    only: Option<Mode>,
    /// Passed by `cargo bench`; changes nothing.
    #[arg(long, hide = true)]
    bench: bool,
    /// Internal: run as the floor's bare publisher (PREFIX BATCH SECONDS).
    #[arg(long, hide = true, num_args = 3, value_names = ["PREFIX", "BATCH", "SECONDS"])]
    floor_publisher: Option<Vec<String>>,
    /// `cargo bench FILTER` passes its filter to every bench: this one runs
    /// only when a filter names it.
    filters: Vec<String>,
}

struct Args {
    seconds: f64,
    floor_seconds: f64,
    watermark: u8,
    spin_us: Option<u32>,
    modes: Vec<Mode>,
}

fn parse_args() -> anyhow::Result<Option<Args>> {
    let cli = Cli::parse();
    if let Some(p) = &cli.floor_publisher {
        floor_publisher(&p[0], p[1].parse()?, p[2].parse()?)?;
        return Ok(None);
    }
    // Skipping matters: 3 minutes otherwise spent for nothing on `cargo
    // bench pipeline`.
    if !cli.filters.is_empty() && !cli.filters.iter().any(|f| "latency".contains(f.as_str())) {
        return Ok(None);
    }
    Ok(Some(Args {
        seconds: cli.seconds,
        floor_seconds: cli.floor_seconds,
        watermark: cli.watermark,
        spin_us: cli.spin_us,
        modes: match cli.only {
            Some(m) => vec![m],
            None => vec![Mode::Event, Mode::Busy],
        },
    }))
}

fn main() -> anyhow::Result<()> {
    let Some(args) = parse_args()? else {
        return Ok(());
    };
    println!("{}", machine());
    println!(
        "daemon: l3gd20d run, mock device, {ODR_HZ} Hz, FIFO watermark {} ({:.2} ms per drain), \
         handover_spin_us {}, {} s per mode; floor: bare Publisher, same batches, {} s per mode",
        args.watermark,
        f64::from(args.watermark) / ODR_HZ * 1e3,
        args.spin_us.map_or(
            format!("{} (default)", l3gd20d::config::DEFAULT_HANDOVER_SPIN_US),
            |s| s.to_string()
        ),
        args.seconds,
        args.floor_seconds
    );
    let mut rows = Vec::new();
    for &mode in &args.modes {
        let d = daemon_run(&args, mode)?;
        rows.push(d);
        let f = floor_run(&args, mode)?;
        rows.push(f);
    }
    println!();
    println!("| run | subscriber | latency | n | p50 us | p99 us | p99.9 us | max us | gaps |");
    println!("|---|---|---|---|---|---|---|---|---|");
    for r in &rows {
        for (what, s) in [
            ("per sample (vs timestamp_ns)", &r.per_sample),
            ("per batch (newest sample)", &r.per_batch),
        ] {
            println!(
                "| {} | {} | {what} | {} | {:.1} | {:.1} | {:.1} | {:.1} | {} |",
                r.who,
                r.mode.name(),
                s.n,
                s.p50,
                s.p99,
                s.p999,
                s.max,
                r.gaps
            );
        }
    }
    println!();
    for pair in rows.chunks(2) {
        if let [d, f] = pair {
            println!(
                "{}: daemon per-batch / floor per-batch: p50 x{:.2}, p99 x{:.2} \
                 (daemon adds {:.1} us at p50, {:.1} us at p99)",
                d.mode.name(),
                d.per_batch.p50 / f.per_batch.p50,
                d.per_batch.p99 / f.per_batch.p99,
                d.per_batch.p50 - f.per_batch.p50,
                d.per_batch.p99 - f.per_batch.p99,
            );
        }
    }
    for r in &rows {
        if let Some(p) = &r.process {
            println!(
                "{} ({}): CPU {:.2} % of one core over {:.1} s [{}] ({:.2} % from utime+stime); VmHWM {:.1} MiB (VmRSS {:.1} MiB: \
                 anon {:.1}, file {:.1}, shmem {:.1})",
                r.who,
                r.mode.name(),
                p.cpu_share * 100.0,
                p.wall_s,
                p.threads,
                p.cpu_share_ticks * 100.0,
                p.hwm_kib as f64 / 1024.0,
                p.rss_kib as f64 / 1024.0,
                p.anon_kib as f64 / 1024.0,
                p.file_kib as f64 / 1024.0,
                p.shmem_kib as f64 / 1024.0,
            );
        }
    }
    Ok(())
}

// ---------------------------------------------------------------- runs

struct Run {
    who: &'static str,
    mode: Mode,
    per_sample: Stats,
    per_batch: Stats,
    gaps: u64,
    process: Option<ProcessFigures>,
}

impl Run {
    fn new(
        who: &'static str,
        mode: Mode,
        rec: &Recording,
        watermark: u8,
        process: Option<ProcessFigures>,
    ) -> Run {
        let (per_sample, per_batch) = rec.stats(watermark);
        Run {
            who,
            mode,
            per_sample,
            per_batch,
            gaps: rec.gaps,
            process,
        }
    }
}

/// Subscribes to the publisher process `child` (service prefix `prefix`),
/// records for `seconds`, and takes its CPU and memory figures over the
/// recording.
fn record_from(
    child: &mut Child,
    prefix: &str,
    dir: &Path,
    mode: Mode,
    seconds: f64,
) -> anyhow::Result<(Recording, Option<ProcessFigures>)> {
    let pid = child.id();
    let settings = PublishSettings::with_prefix(prefix);
    let mut sub = open_subscriber(&settings, child, dir)?;
    let rec = measure(&mut sub, mode, seconds, || ProcessSample::take(pid).ok())?;
    let figures = match (rec.before.as_ref(), ProcessSample::take(pid)) {
        (Some(b), Ok(a)) => Some(ProcessFigures::between(b, &a, pid)?),
        _ => None,
    };
    Ok((rec, figures))
}

fn daemon_run(args: &Args, mode: Mode) -> anyhow::Result<Run> {
    let dir = tempfile::tempdir()?;
    let config = dir.path().join("l3gd20d.toml");
    fs::write(
        &config,
        format!(
            "[device]\nbus = \"mock\"\nodr_hz = 760\nfifo_watermark = {}\n\n{}\
             [state]\ndirectory = {:?}\n\n[log]\nlevel = \"warn\"\n",
            args.watermark,
            args.spin_us.map_or(String::new(), |s| format!(
                "[acquire]\nhandover_spin_us = {s}\n\n"
            )),
            dir.path().join("state").display().to_string()
        ),
    )?;
    let prefix = format!("l3gd20d-bench-{}-{}", std::process::id(), mode.name());
    let stderr = fs::File::create(dir.path().join("daemon.stderr"))?;
    let child = Command::new(env!("CARGO_BIN_EXE_l3gd20d"))
        .arg("run")
        .arg("--config")
        .arg(&config)
        .args(["--service-prefix", &prefix])
        .args([
            "--duration",
            &(args.seconds + WARMUP.as_secs_f64() + 60.0).to_string(),
        ])
        .env_remove("RUST_LOG")
        .stdout(Stdio::null())
        .stderr(stderr)
        .spawn()?;
    let mut child = KillOnDrop(child);
    let pid = child.0.id();
    let (rec, figures) = record_from(&mut child.0, &prefix, dir.path(), mode, args.seconds)?;
    // SAFETY: signalling our own child by its pid.
    unsafe { libc::kill(pid as i32, libc::SIGTERM) };
    let status = child.0.wait()?;
    let log = fs::read_to_string(dir.path().join("daemon.stderr")).unwrap_or_default();
    if !status.success() || !log.trim().is_empty() {
        eprintln!("daemon exited {status}; its stderr:\n{log}");
    }
    Ok(Run::new("daemon", mode, &rec, args.watermark, figures))
}

fn floor_run(args: &Args, mode: Mode) -> anyhow::Result<Run> {
    let dir = tempfile::tempdir()?;
    let prefix = format!("l3gd20d-bench-floor-{}-{}", std::process::id(), mode.name());
    let child = Command::new(std::env::current_exe()?)
        .args([
            "--floor-publisher",
            &prefix,
            &args.watermark.to_string(),
            // Ends by itself just after the subscriber: a killed publisher
            // would leave stale iceoryx2 resources behind.
            &(args.floor_seconds + WARMUP.as_secs_f64() + 1.5).to_string(),
        ])
        .stdout(Stdio::null())
        .spawn()?;
    let mut child = KillOnDrop(child);
    let (rec, figures) = record_from(&mut child.0, &prefix, dir.path(), mode, args.floor_seconds)?;
    let status = child.0.wait()?;
    anyhow::ensure!(status.success(), "the floor publisher exited {status}");
    Ok(Run::new("floor", mode, &rec, args.watermark, figures))
}

/// Kills the child if the run fails half-way.
struct KillOnDrop(Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn open_subscriber(
    settings: &PublishSettings,
    child: &mut Child,
    dir: &Path,
) -> anyhow::Result<Subscriber> {
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        if let Some(s) = Subscriber::try_open(settings)? {
            return Ok(s);
        }
        if let Some(status) = child.try_wait()? {
            let log = fs::read_to_string(dir.join("daemon.stderr")).unwrap_or_default();
            anyhow::bail!("publisher exited {status} before its services appeared:\n{log}");
        }
        anyhow::ensure!(
            Instant::now() < deadline,
            "no services under {:?} after 20 s",
            settings.service_prefix
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The bare publisher: batches of `batch` samples at 760 Hz, each stamped
/// just before its publish, one notify per batch.
fn floor_publisher(prefix: &str, batch: u32, seconds: f64) -> anyhow::Result<()> {
    let mut publisher = Publisher::new(&PublishSettings::with_prefix(prefix))?;
    let period = Duration::from_secs_f64(f64::from(batch) / ODR_HZ);
    let out = HeadingOutput::default();
    let start = Instant::now();
    let mut k = 0u32;
    while start.elapsed().as_secs_f64() < seconds {
        k += 1;
        let due = start + period * k;
        if let Some(d) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(d);
        }
        for _ in 0..batch {
            publisher.publish(&out, MonotonicClock::now())?;
        }
        publisher.notify()?;
    }
    Ok(())
}

// ---------------------------------------------------------------- measuring

struct Recording {
    /// (receipt ns, timestamp_ns) per received sample, in order.
    samples: Vec<(u64, u64)>,
    gaps: u64,
    before: Option<ProcessSample>,
}

impl Recording {
    fn stats(&self, watermark: u8) -> (Stats, Stats) {
        let per_sample: Vec<u64> = self
            .samples
            .iter()
            .map(|&(r, t)| r.saturating_sub(t))
            .collect();
        // Samples received within a quarter of the drain period of the
        // previous one came in the same delivery; its newest is the last.
        let split = (f64::from(watermark) / ODR_HZ * 1e9 / 4.0) as u64;
        let mut per_batch = Vec::new();
        for (i, &(r, t)) in self.samples.iter().enumerate() {
            let last_of_batch = self
                .samples
                .get(i + 1)
                .is_none_or(|&(next, _)| next.saturating_sub(r) > split);
            if last_of_batch {
                per_batch.push(r.saturating_sub(t));
            }
        }
        (Stats::of(per_sample), Stats::of(per_batch))
    }
}

/// Discards `WARMUP`, takes `before` (the process's CPU), then records for
/// `seconds`.
fn measure(
    sub: &mut Subscriber,
    mode: Mode,
    seconds: f64,
    before: impl FnOnce() -> Option<ProcessSample>,
) -> anyhow::Result<Recording> {
    let warm_end = MonotonicClock::now() + WARMUP.as_nanos() as u64;
    let mut scratch = Vec::new();
    receive(sub, mode, warm_end, &mut scratch)?;
    let before = before();
    let end = MonotonicClock::now() + (seconds * 1e9) as u64;
    let capacity = (seconds * ODR_HZ * 1.2) as usize + 1024;
    let mut rec = Recording {
        samples: Vec::with_capacity(capacity),
        gaps: 0,
        before,
    };
    let gaps_before = sub.tracker().gaps();
    receive(sub, mode, end, &mut rec.samples)?;
    rec.gaps = sub.tracker().gaps() - gaps_before;
    anyhow::ensure!(
        !rec.samples.is_empty(),
        "received nothing in {seconds} s ({} mode)",
        mode.name()
    );
    Ok(rec)
}

fn receive(
    sub: &mut Subscriber,
    mode: Mode,
    until_ns: u64,
    out: &mut Vec<(u64, u64)>,
) -> anyhow::Result<()> {
    let mut record = |r: l3gd20d::publish::Received| {
        let now = MonotonicClock::now();
        if !matches!(r.event, SequenceEvent::Restart) {
            out.push((now, r.heading.timestamp_ns));
        }
    };
    match mode {
        Mode::Event => loop {
            sub.wait(Duration::from_millis(50))?;
            while let Some(r) = sub.try_receive()? {
                record(r);
            }
            if MonotonicClock::now() >= until_ns {
                return Ok(());
            }
        },
        Mode::Busy => {
            let mut spins = 0u32;
            loop {
                if let Some(r) = sub.try_receive()? {
                    record(r);
                    continue;
                }
                spins = spins.wrapping_add(1);
                if spins.is_multiple_of(256) && MonotonicClock::now() >= until_ns {
                    return Ok(());
                }
                std::hint::spin_loop();
            }
        }
    }
}

#[derive(Clone, Copy, Debug, Default)]
struct Stats {
    n: usize,
    p50: f64,
    p99: f64,
    p999: f64,
    max: f64,
}

impl Stats {
    /// Percentiles in microseconds of nanosecond values.
    fn of(mut v: Vec<u64>) -> Stats {
        if v.is_empty() {
            return Stats::default();
        }
        v.sort_unstable();
        let pct = |p: f64| v[((v.len() - 1) as f64 * p).round() as usize] as f64 / 1e3;
        Stats {
            n: v.len(),
            p50: pct(0.5),
            p99: pct(0.99),
            p999: pct(0.999),
            max: pct(1.0),
        }
    }
}

// ---------------------------------------------------------------- /proc

/// CPU time of a process at one moment: utime + stime ticks of the process
/// (/proc/PID/stat), and per thread the nanoseconds on CPU from
/// /proc/PID/task/TID/schedstat (exact, where ticks are sampled).
struct ProcessSample {
    at: Instant,
    ticks: u64,
    threads: Vec<(String, u64)>,
}

fn schedstat_ns(task: &Path) -> anyhow::Result<u64> {
    let s = fs::read_to_string(task.join("schedstat"))?;
    Ok(s.split_whitespace()
        .next()
        .ok_or_else(|| anyhow::anyhow!("{}: empty schedstat", task.display()))?
        .parse()?)
}

fn stat_ticks(path: &Path) -> anyhow::Result<(String, u64)> {
    let s = fs::read_to_string(path)?;
    let open = s.find('(').unwrap_or(0);
    let close = s
        .rfind(')')
        .ok_or_else(|| anyhow::anyhow!("{}: no comm", path.display()))?;
    let comm = s[open + 1..close].to_string();
    // Fields after "(comm)": state is field 3, utime 14, stime 15.
    let f: Vec<&str> = s[close + 1..].split_whitespace().collect();
    let utime: u64 = f
        .get(11)
        .ok_or_else(|| anyhow::anyhow!("short stat"))?
        .parse()?;
    let stime: u64 = f
        .get(12)
        .ok_or_else(|| anyhow::anyhow!("short stat"))?
        .parse()?;
    Ok((comm, utime + stime))
}

impl ProcessSample {
    fn take(pid: u32) -> anyhow::Result<ProcessSample> {
        let at = Instant::now();
        let (_, ticks) = stat_ticks(Path::new(&format!("/proc/{pid}/stat")))?;
        let mut threads = Vec::new();
        for e in fs::read_dir(format!("/proc/{pid}/task"))? {
            let e = e?;
            if let (Ok((comm, _)), Ok(ns)) =
                (stat_ticks(&e.path().join("stat")), schedstat_ns(&e.path()))
            {
                threads.push((comm, ns));
            }
        }
        threads.sort();
        Ok(ProcessSample { at, ticks, threads })
    }
}

struct ProcessFigures {
    wall_s: f64,
    /// From the threads' schedstat.
    cpu_share: f64,
    /// From utime + stime (10 ms ticks), as a cross-check.
    cpu_share_ticks: f64,
    /// "name 1.23 %" per thread with CPU time in the window.
    threads: String,
    hwm_kib: u64,
    rss_kib: u64,
    anon_kib: u64,
    file_kib: u64,
    shmem_kib: u64,
}

impl ProcessFigures {
    fn between(b: &ProcessSample, a: &ProcessSample, pid: u32) -> anyhow::Result<Self> {
        // SAFETY: sysconf has no preconditions.
        let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) }.max(1) as f64;
        let wall_s = (a.at - b.at).as_secs_f64();
        let share = |ns: u64| ns as f64 / 1e9 / wall_s;
        let mut threads = Vec::new();
        let mut total_ns = 0;
        for (name, t) in &a.threads {
            let before = b
                .threads
                .iter()
                .find(|(n, _)| n == name)
                .map_or(0, |(_, t)| *t);
            let d = t.saturating_sub(before);
            total_ns += d;
            if d > 0 {
                threads.push(format!("{name} {:.2} %", share(d) * 100.0));
            }
        }
        let status = fs::read_to_string(format!("/proc/{pid}/status"))?;
        let kib = |key: &str| -> u64 {
            status
                .lines()
                .find_map(|l| l.strip_prefix(key))
                .and_then(|v| v.split_whitespace().next())
                .and_then(|v| v.parse().ok())
                .unwrap_or(0)
        };
        Ok(ProcessFigures {
            wall_s,
            cpu_share: share(total_ns),
            cpu_share_ticks: a.ticks.saturating_sub(b.ticks) as f64 / hz / wall_s,
            threads: threads.join(", "),
            hwm_kib: kib("VmHWM:"),
            rss_kib: kib("VmRSS:"),
            anon_kib: kib("RssAnon:"),
            file_kib: kib("RssFile:"),
            shmem_kib: kib("RssShmem:"),
        })
    }
}

fn machine() -> String {
    let cpus = std::thread::available_parallelism().map_or(0, |n| n.get());
    let model = fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|c| {
            c.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|m| m.trim().to_string())
        })
        .unwrap_or_default();
    let load = fs::read_to_string("/proc/loadavg").unwrap_or_default();
    format!(
        "machine: {cpus} CPUs, {model}; load average {}",
        load.split_whitespace()
            .take(3)
            .collect::<Vec<_>>()
            .join(" ")
    )
}
