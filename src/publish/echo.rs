//! `l3gd20d echo`: print the published heading, like gpspipe. Samples go to
//! stdout (one line or one JSON object each); notes about waiting, gaps and
//! restarts go to stderr, so stdout stays machine-readable.

use std::fmt::Write as _;
use std::io::Write as _;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::Context;

use super::message::HeadingV1;
use super::services::PublishSettings;
use super::subscriber::{SequenceEvent, Subscriber};
use crate::sample::flags;

/// `l3gd20d echo [--service-prefix P] [--count N] [--json] [--config FILE]`
#[derive(Debug, clap::Args)]
pub struct EchoArgs {
    /// Prefix of the iceoryx2 service names (default: the config's, l3gd20d).
    #[arg(long, value_name = "P")]
    pub service_prefix: Option<String>,
    /// The daemon's configuration, for its `[publish]` iceoryx2 root path and
    /// prefix (needed only when it changes them).
    #[arg(long, value_name = "FILE")]
    pub config: Option<std::path::PathBuf>,
    /// Stop after N samples.
    #[arg(long, value_name = "N")]
    pub count: Option<u64>,
    /// One JSON object per line.
    #[arg(long)]
    pub json: bool,
}

/// How long one wait lasts before the loop looks at signals and the daemon.
const POLL: Duration = Duration::from_millis(100);
/// Silence after which echo looks for a dead daemon.
const QUIET: Duration = Duration::from_secs(1);

fn stopped() -> bool {
    crate::signals::stop_requested()
}

pub fn cmd_echo(args: EchoArgs) -> anyhow::Result<ExitCode> {
    let config = crate::config::Config::load_or_default(args.config.as_deref())?;
    let settings = PublishSettings::from_config(&config.publish, args.service_prefix.as_deref());
    let origin = match (&args.service_prefix, &args.config) {
        (Some(_), _) => "--service-prefix".to_string(),
        (None, Some(file)) => format!("{}: [publish]", file.display()),
        (None, None) => "default settings".to_string(),
    };
    settings
        .validate()
        .map_err(|e| crate::cli::usage(e.context(origin)))?;
    // iceoryx2 warns at length when it removes a dead daemon's resources; echo
    // says so in one line itself (IOX2_LOG_LEVEL overrides).
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
    crate::signals::install_stop_handlers()?;
    match echo(&settings, args.count, args.json) {
        Err(e) if is_broken_pipe(&e) => Ok(ExitCode::SUCCESS),
        other => other.map(|()| ExitCode::SUCCESS),
    }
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

fn echo(settings: &PublishSettings, count: Option<u64>, json: bool) -> anyhow::Result<()> {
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

const FLAG_NAMES: [(u32, &str); 6] = [
    (flags::CALIBRATING, "calibrating"),
    (flags::DEGRADED, "degraded"),
    (flags::SATURATED, "saturated"),
    (flags::GAP, "gap"),
    (flags::HDE_APPLIED, "hde"),
    (flags::SENSOR_FAULT, "sensor-fault"),
];

fn motion_name(h: &HeadingV1) -> &'static str {
    h.motion().map_or("unknown", |m| m.as_str())
}

/// `t=12.345678901 seq=4 heading=40.000deg rate=5.000dps std=0.250deg state=turning flags=0x10(hde)`
pub fn format_line(h: &HeadingV1, out: &mut String) {
    let _ = write!(
        out,
        "t={}.{:09} seq={} heading={:.3}deg unwrapped={:.3}deg rate={:.3}dps std={:.3}deg \
         bias={:.4}dps temp={:.2}C state={} flags=0x{:02x}",
        h.timestamp_ns / 1_000_000_000,
        h.timestamp_ns % 1_000_000_000,
        h.sequence,
        h.heading_rad.to_degrees(),
        h.heading_unwrapped_rad.to_degrees(),
        h.yaw_rate_rad_s.to_degrees(),
        h.heading_std_rad.to_degrees(),
        (h.bias_rad_s as f64).to_degrees(),
        h.temperature_c,
        motion_name(h),
        h.flags,
    );
    let names: Vec<&str> = FLAG_NAMES
        .iter()
        .filter(|(bit, _)| h.flags & bit != 0)
        .map(|(_, n)| *n)
        .collect();
    if !names.is_empty() {
        let _ = write!(out, "({})", names.join(","));
    }
}

/// One JSON object with every `HeadingV1` field under its own name, plus
/// `motion` (the state's name). Non-finite numbers are `null`.
pub fn format_json(h: &HeadingV1, out: &mut String) {
    fn num(out: &mut String, key: &str, v: f64, first: bool) {
        let sep = if first { "" } else { "," };
        if v.is_finite() {
            let _ = write!(out, "{sep}\"{key}\":{v}");
        } else {
            let _ = write!(out, "{sep}\"{key}\":null");
        }
    }
    out.push('{');
    let _ = write!(
        out,
        "\"timestamp_ns\":{},\"sequence\":{}",
        h.timestamp_ns, h.sequence
    );
    num(out, "heading_rad", h.heading_rad, false);
    num(out, "heading_unwrapped_rad", h.heading_unwrapped_rad, false);
    num(out, "yaw_rate_rad_s", h.yaw_rate_rad_s, false);
    num(out, "heading_std_rad", h.heading_std_rad, false);
    // f32 printed as f32 (shortest form), not widened to f64 digits.
    for (key, v) in [
        ("bias_rad_s", h.bias_rad_s),
        ("temperature_c", h.temperature_c),
    ] {
        if v.is_finite() {
            let _ = write!(out, ",\"{key}\":{v}");
        } else {
            let _ = write!(out, ",\"{key}\":null");
        }
    }
    let _ = write!(
        out,
        ",\"motion_state\":{},\"motion\":\"{}\",\"flags\":{}}}",
        h.motion_state,
        motion_name(h),
        h.flags
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    fn heading() -> HeadingV1 {
        HeadingV1 {
            timestamp_ns: 12_000_000_345,
            sequence: 4,
            heading_rad: 40f64.to_radians(),
            heading_unwrapped_rad: 400f64.to_radians(),
            yaw_rate_rad_s: 5f64.to_radians(),
            heading_std_rad: 0.25f64.to_radians(),
            bias_rad_s: -0.5,
            temperature_c: 1.5,
            motion_state: 3,
            flags: flags::HDE_APPLIED | flags::GAP,
        }
    }

    #[test]
    fn text_line_shows_degrees_state_and_flag_names() {
        let mut s = String::new();
        format_line(&heading(), &mut s);
        assert!(
            s.starts_with("t=12.000000345 seq=4 heading=40.000deg unwrapped=400.000deg"),
            "{s}"
        );
        assert!(s.contains("rate=5.000dps std=0.250deg"), "{s}");
        assert!(
            s.contains("temp=1.50C state=turning flags=0x18(gap,hde)"),
            "{s}"
        );
    }

    #[test]
    fn text_line_without_flags_has_no_names() {
        let mut s = String::new();
        format_line(&HeadingV1::default(), &mut s);
        assert!(s.ends_with("state=calibrating flags=0x00"), "{s}");
    }

    #[test]
    fn json_has_every_field_and_round_trips_the_numbers() {
        let h = heading();
        let mut s = String::new();
        format_json(&h, &mut s);
        assert!(s.starts_with('{') && s.ends_with('}'), "{s}");
        let field = |key: &str| -> String {
            let start = s
                .find(&format!("\"{key}\":"))
                .unwrap_or_else(|| panic!("{key} in {s}"))
                + key.len()
                + 3;
            let rest = &s[start..];
            rest[..rest.find([',', '}']).unwrap()].to_string()
        };
        assert_eq!(field("timestamp_ns"), "12000000345");
        assert_eq!(field("sequence"), "4");
        assert_eq!(field("heading_rad").parse::<f64>().unwrap(), h.heading_rad);
        assert_eq!(
            field("heading_unwrapped_rad").parse::<f64>().unwrap(),
            h.heading_unwrapped_rad
        );
        assert_eq!(
            field("yaw_rate_rad_s").parse::<f64>().unwrap(),
            h.yaw_rate_rad_s
        );
        assert_eq!(
            field("heading_std_rad").parse::<f64>().unwrap(),
            h.heading_std_rad
        );
        assert_eq!(field("bias_rad_s"), "-0.5");
        assert_eq!(field("temperature_c"), "1.5");
        assert_eq!(field("motion_state"), "3");
        assert_eq!(field("motion"), "\"turning\"");
        assert_eq!(field("flags"), "24");
    }

    #[test]
    fn json_writes_null_for_non_finite_numbers() {
        let h = HeadingV1 {
            heading_std_rad: f64::INFINITY,
            bias_rad_s: f32::NAN,
            ..Default::default()
        };
        let mut s = String::new();
        format_json(&h, &mut s);
        assert!(s.contains("\"heading_std_rad\":null"), "{s}");
        assert!(s.contains("\"bias_rad_s\":null"), "{s}");
    }
}
