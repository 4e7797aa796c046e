//! `l3gd20d echo`: print the published heading, like gpspipe. Samples go to
//! stdout (one line or one JSON object each); notes about waiting, gaps and
//! restarts go to stderr, so stdout stays machine-readable.
//!
//! A line's `t=` is the sample's CLOCK_MONOTONIC time in seconds (since the
//! machine booted), `dtemp=` the temperature change since start-up.

use std::io::Write as _;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::Context;

use crate::publish::text::{format_json, format_line};
use crate::publish::{PublishSettings, SequenceEvent, Subscriber};

/// `l3gd20d echo [--service-prefix P] [--count N] [--every S] [--json] [--status] [--config FILE]`
#[derive(Debug, clap::Args)]
pub struct EchoArgs {
    /// Prefix of the iceoryx2 service names (default: the config's, l3gd20d).
    #[arg(long, value_name = "P")]
    pub service_prefix: Option<String>,
    /// The daemon's configuration, for its `[publish]` iceoryx2 root path and
    /// prefix (needed only when it changes them).
    #[arg(long, value_name = "FILE")]
    pub config: Option<std::path::PathBuf>,
    /// Stop after N printed samples.
    #[arg(long, value_name = "N")]
    pub count: Option<u64>,
    /// Print at most one sample per S seconds of sample time (e.g. 1: one
    /// line a second instead of every sample, 95 a second at the default
    /// rate); the samples in between are skipped, not averaged.
    #[arg(long, value_name = "S")]
    pub every: Option<f64>,
    /// One JSON object per line.
    #[arg(long)]
    pub json: bool,
    /// Print the daemon's latest status (text, or JSON with --json) and exit.
    #[arg(long)]
    pub status: bool,
}

/// How long one wait lasts before the loop looks at signals and the daemon.
const POLL: Duration = Duration::from_millis(100);
/// Silence after which echo looks for a dead daemon.
const QUIET: Duration = Duration::from_secs(1);

fn stopped() -> bool {
    crate::shutdown::stop_requested()
}

pub fn run(args: EchoArgs) -> anyhow::Result<ExitCode> {
    let config = crate::config::Config::load_or_default(args.config.as_deref())?;
    let settings = config.publish.settings(args.service_prefix.as_deref());
    let origin = match (&args.service_prefix, &args.config) {
        (Some(_), _) => "--service-prefix".to_string(),
        (None, Some(file)) => format!("{}: [publish]", file.display()),
        (None, None) => "default settings".to_string(),
    };
    settings
        .validate()
        .map_err(|e| super::usage(anyhow::Error::new(e).context(origin)))?;
    // iceoryx2 warns at length when it removes a dead daemon's resources; echo
    // says so in one line itself (IOX2_LOG_LEVEL overrides).
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
    let every_ns = super::duration_ns(args.every, "--every")?;
    crate::shutdown::install_stop_handlers()?;
    if args.status {
        return print_status(&settings, args.json);
    }
    match echo(&settings, args.count, every_ns, args.json) {
        Err(e) if is_broken_pipe(&e) => Ok(ExitCode::SUCCESS),
        other => other.map(|()| ExitCode::SUCCESS),
    }
}

/// How long `--status` waits for a daemon's status.
const STATUS_WAIT: Duration = Duration::from_secs(3);

/// `--status`: the latest `StatusV2` (history 1: the last one published),
/// waiting up to [`STATUS_WAIT`]; exit 1 when there is none.
fn print_status(settings: &PublishSettings, json: bool) -> anyhow::Result<ExitCode> {
    use crate::publish::status_text::{format_status, format_status_json};
    let name = format!("{}/status", settings.service_prefix);
    let until = Instant::now() + STATUS_WAIT;
    let mut sub = loop {
        if let Some(sub) = Subscriber::try_open(settings)? {
            break sub;
        }
        if stopped() || Instant::now() >= until {
            note(format_args!("no daemon publishes {name}"));
            return Ok(ExitCode::FAILURE);
        }
        std::thread::sleep(POLL);
    };
    let left = until.saturating_duration_since(Instant::now());
    let Some(st) = sub.latest_status(left.max(POLL))? else {
        note(format_args!(
            "no status on {name} within {} s",
            STATUS_WAIT.as_secs()
        ));
        return Ok(ExitCode::FAILURE);
    };
    let mut text = String::new();
    if json {
        format_status_json(&st, &mut text);
    } else {
        format_status(&st, &mut text);
    }
    let mut out = std::io::stdout().lock();
    match writeln!(out, "{text}").and_then(|()| out.flush()) {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => {}
        r => r.context("cannot write to stdout")?,
    }
    Ok(ExitCode::SUCCESS)
}

fn is_broken_pipe(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.downcast_ref::<std::io::Error>()
            .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
    })
}

fn note(text: impl std::fmt::Display) {
    eprintln!("l3gd20d echo: {text}");
}

/// Lets through one sample per period of sample time (`--every`): the
/// first, then the first whose stamp is at least a period after the last
/// one let through. A stamp that goes back (a restarted daemon) starts over.
#[derive(Debug, Default)]
struct Every {
    period_ns: Option<u64>,
    last_ns: Option<u64>,
}

impl Every {
    fn new(period_ns: Option<u64>) -> Self {
        Every {
            period_ns,
            last_ns: None,
        }
    }

    fn take(&mut self, t_ns: u64) -> bool {
        let Some(period) = self.period_ns else {
            return true;
        };
        match self.last_ns {
            Some(last) if t_ns >= last && t_ns - last < period => false,
            _ => {
                self.last_ns = Some(t_ns);
                true
            }
        }
    }
}

fn echo(
    settings: &PublishSettings,
    count: Option<u64>,
    every_ns: Option<u64>,
    json: bool,
) -> anyhow::Result<()> {
    let heading_name = format!("{}/heading", settings.service_prefix);
    let mut printed = 0u64;
    if count == Some(0) {
        return Ok(());
    }
    let mut said_waiting = false;
    let mut sub = loop {
        if stopped() {
            return Ok(());
        }
        if let Some(sub) = Subscriber::try_open(settings)? {
            break sub;
        }
        if !said_waiting {
            note(format_args!(
                "no daemon publishes {heading_name} yet; waiting"
            ));
            said_waiting = true;
        }
        std::thread::sleep(POLL);
    };

    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    let mut said_gone = false;
    let mut last_activity = Instant::now();
    let mut last_sequence = None;
    let mut every = Every::new(every_ns);
    let mut line = String::new();
    loop {
        if stopped() {
            return Ok(());
        }
        while let Some(r) = sub.try_receive()? {
            last_activity = Instant::now();
            let seq = r.heading.sequence;
            match r.event {
                SequenceEvent::Gap { missed } => note(format_args!(
                    "{missed} samples missed before sequence {seq}"
                )),
                SequenceEvent::Restart => note(format_args!(
                    "daemon restarted (sequence {seq} after {})",
                    last_sequence.unwrap_or(0)
                )),
                SequenceEvent::First | SequenceEvent::Next => {}
            }
            last_sequence = Some(seq);
            if !every.take(r.heading.timestamp_ns) {
                continue;
            }
            line.clear();
            if json {
                format_json(&r.heading, &mut line);
            } else {
                format_line(&r.heading, &mut line);
            }
            writeln!(out, "{line}").context("cannot write to stdout")?;
            printed += 1;
            if count.is_some_and(|n| printed >= n) {
                out.flush().context("cannot write to stdout")?;
                return Ok(());
            }
        }
        out.flush().context("cannot write to stdout")?;
        // A daemon killed with SIGKILL still counts as a publisher until
        // someone removes its resources: do so when it has been quiet a while.
        if last_activity.elapsed() >= QUIET {
            sub.cleanup_dead_nodes();
            last_activity = Instant::now();
        }
        // The subscriber keeps the services alive, so a restarted daemon
        // reconnects to it: only say that we wait.
        if sub.publisher_count() == 0 {
            if !said_gone {
                note(format_args!(
                    "no daemon publishes {heading_name}; waiting for it to come back"
                ));
                said_gone = true;
            }
        } else {
            said_gone = false;
        }
        sub.wait(POLL)?;
    }
}

#[cfg(test)]
mod tests {
    use super::Every;

    #[test]
    fn every_lets_one_sample_per_period_through() {
        let mut e = Every::new(Some(1_000_000_000));
        // 95 Hz for 3 s: the first sample and then one a second.
        let taken: Vec<u64> = (0..285u64)
            .map(|i| 5_000_000_000 + i * 1_000_000_000 / 95)
            .filter(|&t| e.take(t))
            .collect();
        assert_eq!(taken.len(), 3, "{taken:?}");
        assert!(taken.windows(2).all(|w| w[1] - w[0] >= 1_000_000_000));
        // A restart (stamps back) prints at once.
        assert!(e.take(1_000));
    }

    #[test]
    fn without_a_period_every_sample_goes_through() {
        let mut e = Every::new(None);
        assert!((0..10).all(|t| e.take(t)));
    }
}
