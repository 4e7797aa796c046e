//! `l3gd20d record`: raw samples from any device (real or mock) into a
//! recording in format v1. SIGINT/SIGTERM (or `--duration`) end it cleanly:
//! the last line whole and the file flushed.

use std::fs::File;
use std::io::{BufWriter, IsTerminal, Write};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;

use anyhow::Context;

use super::{duration_ns, usage};
use crate::acquire;
use crate::clock::MonotonicClock;
use crate::daemon::{Overrides, Shared, device};
use crate::recording::{Metadata, RecordingWriter};

/// `l3gd20d record --output FILE [--config FILE] [--mock[=PROFILE]] [--duration S]`
#[derive(Debug, clap::Args)]
pub struct RecordArgs {
    /// The recording to write (format v1).
    #[arg(long, short, value_name = "FILE")]
    pub output: PathBuf,
    /// Configuration file (TOML): its `[device]` settings say what to record from.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Record from the mock device with a simulated robot (default profile: room).
    #[arg(long, value_name = "PROFILE", num_args = 0..=1, default_missing_value = "room", require_equals = true)]
    pub mock: Option<String>,
    /// Seed of the mock device's simulated robot.
    #[arg(long, value_name = "N", default_value_t = 1)]
    pub mock_seed: u64,
    /// Stop after this many seconds (default: until SIGINT/SIGTERM).
    #[arg(long, value_name = "S")]
    pub duration: Option<f64>,
}

pub fn run(args: RecordArgs) -> anyhow::Result<ExitCode> {
    let overrides = Overrides {
        mock: args.mock.clone(),
        service_prefix: None,
    };
    let cfg = crate::daemon::settings(args.config.as_deref(), &overrides)?;
    let _log = crate::logging::init(&cfg.log)?;
    let deadline = duration_ns(args.duration, "--duration")?;
    crate::shutdown::install_stop_handlers()?;

    let begun = std::time::Instant::now();
    let mut dev = device::open(&cfg, args.mock_seed)?;
    let opened = std::time::Instant::now();
    if let Some(h) = dev.mock.as_ref() {
        crate::daemon::faults::apply_at_start(h, &cfg.device.mock_faults);
    }
    let shared = Arc::new(Shared::new(dev.acquire.counters()));
    let probe_deadline = deadline.map(|d| begun + Duration::from_nanos(d));
    let chip = match crate::daemon::probe_at_start(dev.acquire, &dev.name, &shared, probe_deadline)?
    {
        crate::daemon::StartProbe::Found(acq, chip) => {
            dev.acquire = acq;
            chip
        }
        crate::daemon::StartProbe::Stopped => return Ok(ExitCode::SUCCESS),
    };
    shared
        .counters
        .stall_reported
        .store(false, Ordering::Relaxed);
    shared.counters.sensor_fault.store(false, Ordering::Relaxed);
    device::check_odr_for_chip(chip, cfg.device.odr_hz).with_context(|| dev.name.clone())?;

    let mut meta = Metadata::default();
    meta.set("odr_hz", dev.device_info.odr_hz);
    meta.set("fs_dps", cfg.device.full_scale_dps);
    meta.set(
        "device",
        format!(
            "{}@{}",
            chip.name(),
            dev.name.replace(char::is_whitespace, "_")
        ),
    );
    meta.set("source", "l3gd20d-record");
    if let Ok(now) = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH) {
        meta.set("started_unix_s", now.as_secs());
    }
    if dev.mock.is_some() {
        meta.set("mock_seed", args.mock_seed);
    }

    let file = File::create(&args.output)
        .with_context(|| format!("{}: cannot create", args.output.display()))
        .map_err(usage)?;
    let mut writer = RecordingWriter::new(BufWriter::with_capacity(1 << 16, file), &meta, false)
        .with_context(|| format!("{}: cannot write", args.output.display()))?;

    let (producer, mut consumer) = acquire::ring(cfg.acquire.ring_capacity);
    let (fault_schedule, acquisition) = crate::daemon::start_acquisition(
        dev.acquire,
        dev.mock.as_ref(),
        dev.wakeup.clone(),
        &cfg,
        opened,
        &shared,
        producer,
    )?;

    let started = MonotonicClock::now();
    let tty = std::io::stderr().is_terminal();
    // Said at once, terminal or not: a log shows what is being recorded.
    eprintln!(
        "record: {} ({}) -> {}, {}; {}",
        dev.name,
        chip.name(),
        args.output.display(),
        match args.duration {
            Some(d) => format!("for {d} s"),
            None => "until Ctrl-C (SIGINT) or SIGTERM".to_string(),
        },
        args.config.as_ref().map_or_else(
            || "config defaults (no --config)".to_string(),
            |p| format!("config {}", p.display())
        ),
    );
    let mut next_progress = started;
    let mut next_flush = started;
    let mut t0: Option<u64> = None;
    let mut rows = 0u64;
    let write_err = |e: std::io::Error| anyhow::anyhow!("{}: {e}", args.output.display());
    let result: anyhow::Result<()> = (|| {
        loop {
            let now = MonotonicClock::now();
            crate::daemon::check_stalled_transfer(&shared, &dev.name, now);
            let done = crate::shutdown::stop_requested()
                || shared.stop.load(Ordering::Relaxed)
                || deadline.is_some_and(|d| now.saturating_sub(started) >= d);
            if done {
                break;
            }
            if let Some(s) = consumer.pop_timeout(Duration::from_millis(50)) {
                let mut next = Some(s);
                while let Some(s) = next {
                    let base = *t0.get_or_insert(s.t_ns);
                    writer
                        .write_ns(s.t_ns - base, s.raw, s.temp_raw, None)
                        .map_err(write_err)?;
                    rows += 1;
                    next = consumer.pop();
                }
            }
            if now >= next_flush {
                // A crash loses at most a second of samples.
                writer.flush().map_err(write_err)?;
                next_flush = now + 1_000_000_000;
            }
            if now >= next_progress {
                let c = shared.counters.snapshot();
                let status = format!(
                    "{rows} samples, {:.1} Hz, {} overruns, {} dropped, {} bus errors",
                    c.rate_hz, c.overruns, c.dropped, c.bus_errors
                );
                // A terminal gets one line rewritten twice a second; a log
                // or a pipe a line every 10 s.
                if tty {
                    eprint!("\r{status}   ");
                    next_progress = now + 500_000_000;
                } else {
                    if now > started {
                        eprintln!("record: {status}");
                    }
                    next_progress = now + 10_000_000_000;
                }
            }
        }
        // What the acquisition thread delivered before the stop is kept.
        while let Some(s) = consumer.pop() {
            let base = *t0.get_or_insert(s.t_ns);
            writer
                .write_ns(s.t_ns - base, s.raw, s.temp_raw, None)
                .map_err(write_err)?;
            rows += 1;
        }
        Ok(())
    })();
    shared.stop.store(true, Ordering::Relaxed);
    let acq = match crate::daemon::join_within(acquisition, crate::daemon::ACQUIRE_STOP_TIMEOUT) {
        Some(r) => r.map_err(|_| anyhow::anyhow!("the acquisition thread panicked"))?,
        None => {
            tracing::error!(
                "{}: the acquisition thread did not stop (blocked in a bus transfer); leaving it behind",
                dev.name
            );
            Ok(())
        }
    };
    if let Some(t) = fault_schedule {
        let _ = t.join();
    }
    let mut out = writer.finish().map_err(write_err)?;
    out.flush().map_err(write_err)?;
    out.get_ref().sync_all().map_err(write_err)?;
    if tty {
        eprintln!();
    }
    result?;
    acq?;
    let c = shared.counters.snapshot();
    let span_s = (MonotonicClock::now().saturating_sub(started)) as f64 / 1e9;
    eprintln!(
        "record: {}: {rows} samples in {span_s:.1} s, {:.1} Hz measured, {} overruns, {} dropped, \
         {} bus errors, {} lost in overruns, {} lost to bus errors, {} lost in stalls",
        args.output.display(),
        c.rate_hz,
        c.overruns,
        c.dropped,
        c.bus_errors,
        c.lost_overrun,
        c.lost_bus,
        c.lost_stall
    );
    Ok(ExitCode::SUCCESS)
}
