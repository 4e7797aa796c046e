//! Logging: tracing with native journald records (structured fields) when
//! running under systemd, plain text on stderr otherwise, filtered by
//! `RUST_LOG` when set, else by `[log] level`.
//!
//! Event fields become journal fields without a prefix (`device = %path`
//! becomes `DEVICE=/dev/spidev0.0`, queryable with `journalctl DEVICE=...`),
//! so avoid the field names journald gives meaning to (`priority`,
//! `message` other than the event's own, `syslog_identifier`, `code_*`).
//!
//! iceoryx2's own log is routed into tracing too (target `iceoryx2`, its
//! origin as a field), so `iceoryx2=warn` in the filter applies and its
//! messages reach the journal like ours.

use std::io::IsTerminal;
use std::os::fd::AsFd;
use std::sync::Mutex;

use tracing_subscriber::layer::SubscriberExt;
use tracing_subscriber::{EnvFilter, Layer, Registry, reload};

use crate::config::{LogConfig, LogFormat};

/// Why logging could not be set up or changed.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    /// `[log] level` is not a filter.
    #[error("log.level: {level:?}: {reason}")]
    Level { level: String, reason: String },
    #[error("cannot change the log filter: {0}")]
    Reload(String),
    #[error("cannot install the logger: {0}")]
    Install(String),
}

impl LogError {
    /// True when the configuration was at fault.
    pub fn is_bad_input(&self) -> bool {
        matches!(self, LogError::Level { .. })
    }
}

/// Where records go once [`init`] has run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LogTarget {
    /// Native journald records.
    Journald,
    /// Text on stderr; `timestamps` is false when stderr is itself the journal
    /// (it stamps every line already).
    Stderr { timestamps: bool },
}

/// The installed subscriber: change its filter on SIGHUP with [`LogHandle::set_filter`].
#[derive(Clone)]
pub struct LogHandle {
    filter: reload::Handle<EnvFilter, Registry>,
    target: LogTarget,
}

impl std::fmt::Debug for LogHandle {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LogHandle")
            .field("target", &self.target)
            .field("filter", &self.current_filter())
            .finish()
    }
}

impl LogHandle {
    pub fn target(&self) -> LogTarget {
        self.target
    }

    /// Applies `config.level` (unless `RUST_LOG` is set, which keeps winning).
    /// The target (`format`) cannot change after [`init`].
    pub fn set_filter(&self, config: &LogConfig) -> Result<(), LogError> {
        let (filter, warning) = build_filter(env_rust_log().as_deref(), &config.level)?;
        self.filter
            .reload(filter)
            .map_err(|e| LogError::Reload(e.to_string()))?;
        sync_iceoryx2_level();
        if let Some(w) = warning {
            tracing::warn!("{w}");
        }
        Ok(())
    }

    /// The filter in effect, as directives (`info`, `warn,l3gd20d=debug`).
    pub fn current_filter(&self) -> String {
        self.filter
            .with_current(|f| f.to_string())
            .unwrap_or_default()
    }
}

static INSTALLED: Mutex<Option<LogHandle>> = Mutex::new(None);

/// iceoryx2's logger, forwarding to tracing.
struct Iceoryx2ToTracing;

impl iceoryx2_log::Log for Iceoryx2ToTracing {
    fn log(
        &self,
        level: iceoryx2_log::LogLevel,
        origin: std::fmt::Arguments,
        message: std::fmt::Arguments,
    ) {
        use iceoryx2_log::LogLevel as L;
        match level {
            L::Trace => tracing::trace!(target: "iceoryx2", origin = %origin, "{message}"),
            L::Debug => tracing::debug!(target: "iceoryx2", origin = %origin, "{message}"),
            L::Info => tracing::info!(target: "iceoryx2", origin = %origin, "{message}"),
            L::Warn => tracing::warn!(target: "iceoryx2", origin = %origin, "{message}"),
            L::Error | L::Fatal => {
                tracing::error!(target: "iceoryx2", origin = %origin, "{message}")
            }
        }
    }
}

static ICEORYX2_TO_TRACING: Iceoryx2ToTracing = Iceoryx2ToTracing;

/// iceoryx2 formats only messages at or above its own level: keep it at the
/// most verbose level our filter can let through, so nothing is formatted in vain.
fn sync_iceoryx2_level() {
    use iceoryx2_log::LogLevel as L;
    use tracing::level_filters::LevelFilter;
    let level = match LevelFilter::current() {
        LevelFilter::TRACE => L::Trace,
        LevelFilter::DEBUG => L::Debug,
        LevelFilter::INFO => L::Info,
        LevelFilter::WARN => L::Warn,
        LevelFilter::ERROR => L::Error,
        _ => L::Fatal,
    };
    iceoryx2_log::set_log_level(level);
}

/// Installs the global subscriber. A second call does not install another:
/// it applies the new filter to the installed one and returns its handle.
/// Fails (without panicking) only when some other global subscriber was
/// installed first, or the filter does not parse.
pub fn init(config: &LogConfig) -> Result<LogHandle, LogError> {
    let mut installed = INSTALLED.lock().unwrap_or_else(|p| p.into_inner());
    if let Some(handle) = installed.as_ref() {
        handle.set_filter(config)?;
        return Ok(handle.clone());
    }
    let (filter, filter_warning) = build_filter(env_rust_log().as_deref(), &config.level)?;
    let journal_stream = std::env::var("JOURNAL_STREAM").ok();
    let wanted = choose_target(config.format, journal_stream.as_deref(), stderr_id());

    let mut warnings: Vec<String> = filter_warning.into_iter().collect();
    let (filter_layer, filter_handle) = reload::Layer::new(filter);
    let (journald, target) = match wanted {
        LogTarget::Journald => match tracing_journald::layer() {
            Ok(layer) => (
                Some(
                    layer
                        .with_syslog_identifier("l3gd20d".to_string())
                        .with_field_prefix(None),
                ),
                LogTarget::Journald,
            ),
            Err(e) => {
                warnings.push(format!(
                    "journald is not reachable ({e}); logging to stderr instead"
                ));
                (
                    None,
                    LogTarget::Stderr {
                        timestamps: journal_stream.is_none(),
                    },
                )
            }
        },
        stderr => (None, stderr),
    };
    let text = match target {
        LogTarget::Journald => None,
        LogTarget::Stderr { timestamps } => {
            let layer = tracing_subscriber::fmt::layer()
                .compact()
                .with_writer(std::io::stderr)
                .with_ansi(std::io::stderr().is_terminal());
            Some(if timestamps {
                layer.boxed()
            } else {
                layer.without_time().boxed()
            })
        }
    };
    let subscriber = Registry::default()
        .with(filter_layer)
        .with(journald)
        .with(text);
    tracing::subscriber::set_global_default(subscriber)
        .map_err(|e| LogError::Install(e.to_string()))?;
    if !iceoryx2_log::set_logger(&ICEORYX2_TO_TRACING) {
        warnings.push(
            "iceoryx2 had logged before logging was set up; its log stays on the console".into(),
        );
    }
    sync_iceoryx2_level();
    for w in warnings {
        tracing::warn!("{w}");
    }
    let handle = LogHandle {
        filter: filter_handle,
        target,
    };
    *installed = Some(handle.clone());
    Ok(handle)
}

fn env_rust_log() -> Option<String> {
    std::env::var("RUST_LOG")
        .ok()
        .filter(|s| !s.trim().is_empty())
}

/// The filter from `RUST_LOG` when set and valid, else from the config level;
/// a bad `RUST_LOG` falls back to the config with a warning (a typo in the
/// environment must not stop the daemon), a bad config level is an error.
fn build_filter(
    rust_log: Option<&str>,
    level: &str,
) -> Result<(EnvFilter, Option<String>), LogError> {
    let parse = |s: &str| EnvFilter::builder().parse(s);
    // The config level is checked even when RUST_LOG overrides it, so a bad
    // config fails the same way with and without the variable.
    let from_config = parse(level).map_err(|e| LogError::Level {
        level: level.to_string(),
        reason: e.to_string(),
    })?;
    match rust_log.map(|env| (env, parse(env))) {
        None => Ok((from_config, None)),
        Some((_, Ok(f))) => Ok((f, None)),
        Some((env, Err(e))) => Ok((
            from_config,
            Some(format!(
                "RUST_LOG={env:?} is not a valid filter ({e}); using log.level {level:?}"
            )),
        )),
    }
}

/// Device and inode of stderr, to compare with `JOURNAL_STREAM`.
fn stderr_id() -> Option<(u64, u64)> {
    let fd = std::io::stderr();
    let fd = fd.as_fd();
    let mut st = std::mem::MaybeUninit::<libc::stat>::uninit();
    // SAFETY: fstat writes a `stat` into the buffer we own; the fd is stderr,
    // borrowed for the call.
    let rc = unsafe { libc::fstat(std::os::fd::AsRawFd::as_raw_fd(&fd), st.as_mut_ptr()) };
    if rc != 0 {
        return None;
    }
    // SAFETY: fstat returned 0, so it filled the struct.
    let st = unsafe { st.assume_init() };
    Some((st.st_dev, st.st_ino))
}

/// Is stderr the journal stream systemd gave us? `JOURNAL_STREAM` is
/// `DEVICE:INODE` of that stream (systemd.exec(5)); a child started from a
/// service's shell inherits the variable with a different stderr, hence the
/// comparison rather than the mere presence.
fn stderr_is_journal(journal_stream: Option<&str>, stderr: Option<(u64, u64)>) -> bool {
    let parsed = journal_stream.and_then(|v| {
        let (dev, ino) = v.split_once(':')?;
        Some((dev.parse::<u64>().ok()?, ino.parse::<u64>().ok()?))
    });
    parsed.is_some() && parsed == stderr
}

/// The target for a configured format, given `JOURNAL_STREAM` and stderr's identity.
pub fn choose_target(
    format: LogFormat,
    journal_stream: Option<&str>,
    stderr: Option<(u64, u64)>,
) -> LogTarget {
    let under_journal = stderr_is_journal(journal_stream, stderr);
    match format {
        LogFormat::Journald => LogTarget::Journald,
        LogFormat::Auto if under_journal => LogTarget::Journald,
        LogFormat::Auto | LogFormat::Stderr => LogTarget::Stderr {
            timestamps: !under_journal,
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn auto_picks_journald_only_when_stderr_is_the_journal_stream() {
        let id = Some((64769, 12345));
        assert_eq!(
            choose_target(LogFormat::Auto, Some("64769:12345"), id),
            LogTarget::Journald
        );
        assert_eq!(
            choose_target(LogFormat::Auto, Some("64769:999"), id),
            LogTarget::Stderr { timestamps: true }
        );
        assert_eq!(
            choose_target(LogFormat::Auto, None, id),
            LogTarget::Stderr { timestamps: true }
        );
        assert_eq!(
            choose_target(LogFormat::Auto, Some("garbage"), id),
            LogTarget::Stderr { timestamps: true }
        );
    }

    #[test]
    fn explicit_formats_are_obeyed() {
        let id = Some((1, 2));
        assert_eq!(
            choose_target(LogFormat::Journald, None, id),
            LogTarget::Journald
        );
        assert_eq!(
            choose_target(LogFormat::Stderr, Some("1:2"), id),
            LogTarget::Stderr { timestamps: false }
        );
    }

    #[test]
    fn rust_log_wins_over_the_config_and_a_bad_one_falls_back() {
        let (f, w) = build_filter(Some("debug"), "warn").unwrap();
        assert_eq!((f.to_string(), w), ("debug".to_string(), None));
        let (f, w) = build_filter(Some("x=loud"), "warn").unwrap();
        assert_eq!(f.to_string(), "warn");
        assert!(w.unwrap().contains("RUST_LOG"));
        let (f, _) = build_filter(None, "warn,l3gd20d=debug").unwrap();
        let shown = f.to_string();
        assert!(
            shown.contains("l3gd20d=debug") && shown.contains("warn"),
            "{shown}"
        );
        assert!(build_filter(None, "l3gd20d=loud").is_err());
        assert!(build_filter(Some("debug"), "l3gd20d=loud").is_err());
    }

    #[test]
    fn init_twice_does_not_panic_and_the_second_call_sets_the_filter() {
        let quiet = LogConfig {
            level: "off".into(),
            format: LogFormat::Stderr,
        };
        let first = init(&quiet).unwrap();
        let second = init(&LogConfig {
            level: "error".into(),
            ..quiet.clone()
        })
        .unwrap();
        let expected = env_rust_log()
            .filter(|e| EnvFilter::builder().parse(e).is_ok())
            .unwrap_or_else(|| "error".to_string());
        assert_eq!(second.current_filter(), expected);
        assert_eq!(first.current_filter(), expected);
        first.set_filter(&quiet).unwrap();
        assert!(
            init(&LogConfig {
                level: "l3gd20d=loud".into(),
                ..quiet
            })
            .is_err()
        );
    }

    #[derive(Clone, Default)]
    struct Captured(std::sync::Arc<Mutex<Vec<(String, tracing::Level, String)>>>);

    impl<S: tracing::Subscriber> Layer<S> for Captured {
        fn on_event(
            &self,
            event: &tracing::Event<'_>,
            _: tracing_subscriber::layer::Context<'_, S>,
        ) {
            struct Fields(String);
            impl tracing::field::Visit for Fields {
                fn record_debug(&mut self, f: &tracing::field::Field, v: &dyn std::fmt::Debug) {
                    self.0.push_str(&format!("{}={v:?};", f.name()));
                }
            }
            let mut fields = Fields(String::new());
            event.record(&mut fields);
            let m = event.metadata();
            self.0
                .lock()
                .unwrap()
                .push((m.target().to_string(), *m.level(), fields.0));
        }
    }

    #[test]
    fn iceoryx2_messages_become_tracing_events_with_their_origin() {
        use iceoryx2_log::{Log, LogLevel};
        let captured = Captured::default();
        let subscriber = Registry::default().with(captured.clone());
        tracing::subscriber::with_default(subscriber, || {
            ICEORYX2_TO_TRACING.log(
                LogLevel::Warn,
                format_args!("Node::new"),
                format_args!("stale node {} removed", 7),
            );
            ICEORYX2_TO_TRACING.log(LogLevel::Fatal, format_args!(""), format_args!("boom"));
        });
        let got = captured.0.lock().unwrap().clone();
        assert_eq!(
            got,
            [
                (
                    "iceoryx2".to_string(),
                    tracing::Level::WARN,
                    "message=stale node 7 removed;origin=Node::new;".to_string()
                ),
                (
                    "iceoryx2".to_string(),
                    tracing::Level::ERROR,
                    "message=boom;origin=;".to_string()
                ),
            ]
        );
    }
}
