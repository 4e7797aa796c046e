//! `l3gd20d run` and `l3gd20d record`: the acquisition thread, the correction
//! thread and the control plane, wired together (DESIGN.md section 1).
//!
//! ```text
//! acquire thread ──SPSC ring──> correction thread ──> iceoryx2 (heading, status, control)
//!  (driver, FIFO)               (pipeline, publisher)
//! control plane (tokio, main thread): signals, sd_notify, watchdog, reload, state
//! ```
//!
//! The acquisition thread never blocks on the correction thread (the ring
//! drops the oldest sample and counts it). iceoryx2 ports are not `Send`, so
//! the publisher is created inside the correction thread.

pub mod control;
pub mod correction;
pub mod device;
pub mod faults;
pub mod record;
pub mod rt;

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, mpsc};
use std::time::Duration;

use anyhow::Context;

use crate::acquire::{self, Counters};
use crate::config::{Bus, Config};
use crate::pipeline::{BiasTable, Calibration, Pipeline, PipelineInit};
use crate::publish::{PublishSettings, StatusV1};
use crate::state::{LoadOutcome, StateStore};

/// `l3gd20d run [--config FILE] [--mock[=PROFILE]] [--service-prefix P]`
#[derive(Debug, clap::Args)]
pub struct RunArgs {
    /// Configuration file (TOML); defaults apply where it is silent.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Use the register-level mock device with a simulated robot instead of
    /// the configured bus; PROFILE is a `simulate` profile (default: room).
    #[arg(long, value_name = "PROFILE", num_args = 0..=1, default_missing_value = "room", require_equals = true)]
    pub mock: Option<String>,
    /// Prefix of the iceoryx2 service names (default from the config: l3gd20d).
    #[arg(long, value_name = "P")]
    pub service_prefix: Option<String>,
    /// Also print the heading to stdout, one line per second.
    #[arg(long)]
    pub watch: bool,
    /// Seed of the mock device's simulated robot.
    #[arg(long, value_name = "N", default_value_t = 1)]
    pub mock_seed: u64,
    /// Stop after this many seconds (default: until SIGTERM/SIGINT).
    #[arg(long, value_name = "S")]
    pub duration: Option<f64>,
}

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

/// The command line's overrides of the config (`--mock`, `--service-prefix`).
#[derive(Clone, Debug, Default)]
pub struct Overrides {
    pub mock: Option<String>,
    pub service_prefix: Option<String>,
}

impl Overrides {
    pub fn apply(&self, cfg: &mut Config) -> anyhow::Result<()> {
        if let Some(profile) = &self.mock {
            cfg.device.bus = Bus::Mock;
            cfg.device.mock_profile = profile.clone();
        }
        if let Some(p) = &self.service_prefix {
            crate::config::validate_service_prefix(p)
                .map_err(|e| crate::cli::usage(anyhow::anyhow!("--service-prefix: {e}")))?;
            cfg.publish.service_prefix = p.clone();
        }
        Ok(())
    }
}

/// Loads the config and applies the command-line overrides.
pub fn settings(config: Option<&std::path::Path>, overrides: &Overrides) -> anyhow::Result<Config> {
    let mut cfg = Config::load_or_default(config)?;
    overrides.apply(&mut cfg)?;
    Ok(cfg)
}

/// Loads the calibration named by the config, if any.
pub fn load_calibration(cfg: &Config) -> anyhow::Result<Option<Calibration>> {
    cfg.calibration
        .file
        .as_deref()
        .map(|p| crate::calib::file::load(p).map_err(crate::cli::usage))
        .transpose()
}

/// Duration flag to a deadline check.
fn duration_ns(d: Option<f64>, flag: &str) -> anyhow::Result<Option<u64>> {
    match d {
        None => Ok(None),
        Some(s) if s.is_finite() && s > 0.0 => Ok(Some((s * 1e9) as u64)),
        Some(s) => Err(crate::cli::usage(anyhow::anyhow!(
            "{flag}: {s} is not a positive number of seconds"
        ))),
    }
}

/// State shared between the threads and the control plane.
pub struct Shared {
    pub stop: AtomicBool,
    /// Loop iterations of the correction thread (its heartbeat).
    pub heartbeat: AtomicU64,
    /// Headings published.
    pub published: AtomicU64,
    /// The last status the correction thread built.
    pub status: Mutex<StatusV1>,
    /// The acquisition thread's counters.
    pub counters: Arc<Counters>,
    /// The pipeline's bias table as last copied by the correction thread,
    /// for the control plane to persist.
    pub bias_table: Mutex<Option<BiasTable>>,
}

impl Shared {
    pub fn new(counters: Arc<Counters>) -> Self {
        Shared {
            stop: AtomicBool::new(false),
            heartbeat: AtomicU64::new(0),
            published: AtomicU64::new(0),
            status: Mutex::new(StatusV1::default()),
            counters,
            bias_table: Mutex::new(None),
        }
    }

    pub fn status(&self) -> StatusV1 {
        *self.status.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Writes the last copied bias table to the state directory. A failure
    /// (unwritable directory, disk full) is logged; the daemon goes on.
    pub fn save_state(&self, store: &StateStore) {
        let table = self
            .bias_table
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .clone();
        if let Some(table) = table {
            match store.save(BIAS_TABLE_STATE, &table) {
                Ok(()) => tracing::debug!(bins = table.bins.len(), "bias table saved"),
                Err(e) => tracing::warn!(
                    "cannot save the bias table in {}: {e}",
                    store.directory().display()
                ),
            }
        }
    }
}

/// The state file of the temperature-binned bias table.
pub const BIAS_TABLE_STATE: &str = "bias-table";

/// The state directory: the config's; but the mock device's simulated unit
/// must not overwrite the real unit's table, so with the mock and the default
/// directory it is a scratch directory instead.
pub fn state_store(cfg: &Config) -> StateStore {
    let default = crate::config::StateConfig::default().directory;
    if cfg.device.bus == Bus::Mock && cfg.state.directory == default {
        StateStore::new(std::env::temp_dir().join("l3gd20d-mock-state"))
    } else {
        StateStore::new(cfg.state.directory.clone())
    }
}

/// The persisted bias table, if a valid one is there; anything else is
/// logged and ignored (never fatal).
pub fn load_bias_table(store: &StateStore) -> Option<BiasTable> {
    match store.load::<BiasTable>(BIAS_TABLE_STATE) {
        LoadOutcome::Loaded(t) => {
            tracing::info!(bins = t.bins.len(), dir = %store.directory().display(), "bias table loaded");
            Some(t)
        }
        LoadOutcome::Missing => None,
        LoadOutcome::Corrupt { moved_to, reason } => {
            tracing::warn!(
                "ignoring the bias table in {} ({reason}); moved to {}",
                store.directory().display(),
                moved_to.map_or("nowhere".into(), |p| p.display().to_string())
            );
            None
        }
        LoadOutcome::Unreadable(e) => {
            tracing::warn!(
                "cannot read the bias table in {}: {e}",
                store.directory().display()
            );
            None
        }
    }
}

/// Sets up the acquisition thread's scheduling from the config; each part is
/// best effort and warns when not permitted.
fn apply_realtime(cfg: &Config) {
    let a = &cfg.acquire;
    if a.rt_priority > 0
        && let Err(e) = rt::set_fifo_priority(a.rt_priority as i32)
    {
        tracing::warn!(
            "acquire.rt_priority = {}: cannot set SCHED_FIFO ({e}); running without real-time priority",
            a.rt_priority
        );
    }
    if !a.cpu_affinity.is_empty()
        && let Err(e) = rt::set_affinity(&a.cpu_affinity)
    {
        tracing::warn!(
            "acquire.cpu_affinity = {:?}: cannot pin the acquisition thread ({e})",
            a.cpu_affinity
        );
    }
}

/// Probes at start, retrying transient bus errors a few times (a glitch at
/// power-up must not cost a restart); a wrong WHO_AM_I is final at once.
pub(crate) fn probe_with_retries(
    acq: &mut dyn device::AcquireLoop,
) -> anyhow::Result<l3gd20::Chip> {
    const ATTEMPTS: u32 = 5;
    let mut delay = Duration::from_millis(10);
    let mut attempt = 1;
    loop {
        match acq.init() {
            Ok(chip) => return Ok(chip),
            Err(e) if crate::cli::is_usage_error(&e) || attempt >= ATTEMPTS => return Err(e),
            Err(e) => {
                tracing::warn!("probe attempt {attempt} of {ATTEMPTS} failed: {e:#}; retrying");
                std::thread::sleep(delay);
                delay *= 4;
                attempt += 1;
            }
        }
    }
}

/// The threads started for an opened device.
type Started = (
    Option<std::thread::JoinHandle<()>>,
    std::thread::JoinHandle<anyhow::Result<()>>,
);

/// Starts the mock device's fault schedule (mock bus only) and the
/// acquisition thread, which runs with the configured real-time settings and
/// sets the stop flag when it ends.
pub(crate) fn start_acquisition(
    mut acq: Box<dyn device::AcquireLoop>,
    mock: Option<&crate::backend::mock::MockHandle>,
    wakeup: acquire::WakeupSource,
    cfg: &Config,
    opened: std::time::Instant,
    shared: &Arc<Shared>,
    mut producer: acquire::Producer,
) -> anyhow::Result<Started> {
    let fault_schedule = match mock {
        Some(handle) => faults::spawn(
            handle.clone(),
            &cfg.device.mock_faults,
            opened,
            shared.clone(),
        )
        .context("cannot start the mock fault schedule")?,
        None => None,
    };
    let shared = shared.clone();
    let cfg = cfg.clone();
    let acquisition = std::thread::Builder::new()
        .name("l3gd20d-acquire".into())
        .spawn(move || {
            apply_realtime(&cfg);
            let r = acq.run(&shared.stop, &mut producer, wakeup);
            // Returns only when stopped or on a fatal error: either way the
            // other threads stop too.
            shared.stop.store(true, Ordering::Relaxed);
            r
        })
        .context("cannot start the acquisition thread")?;
    Ok((fault_schedule, acquisition))
}

pub fn cmd_run(args: RunArgs) -> anyhow::Result<ExitCode> {
    let overrides = Overrides {
        mock: args.mock.clone(),
        service_prefix: args.service_prefix.clone(),
    };
    let cfg = settings(args.config.as_deref(), &overrides)?;
    let log = crate::logging::init(&cfg.log)?;
    let deadline = duration_ns(args.duration, "--duration")?;
    let calibration = load_calibration(&cfg)?;
    let publish = PublishSettings::from_config(&cfg.publish, None);
    publish.validate().map_err(crate::cli::usage)?;

    if cfg.acquire.mlockall
        && let Err(e) = rt::lock_memory()
    {
        tracing::warn!("acquire.mlockall: cannot lock memory ({e}); going on without");
    }

    let mut dev = device::open(&cfg, args.mock_seed)?;
    let opened = std::time::Instant::now();
    let chip = probe_with_retries(dev.acquire.as_mut()).with_context(|| dev.name.clone())?;
    tracing::info!(device = %dev.name, chip = %chip, odr_hz = dev.device_info.odr_hz, "gyro found");

    let shared = Arc::new(Shared::new(dev.acquire.counters()));
    let (producer, consumer) = acquire::ring(cfg.acquire.ring_capacity);

    let store = state_store(&cfg);
    let pipeline = Pipeline::new(
        cfg.pipeline.clone(),
        dev.device_info.clone(),
        PipelineInit {
            calibration: calibration.unwrap_or_default(),
            bias_table: load_bias_table(&store).unwrap_or_default(),
        },
    );

    let (ready_tx, ready_rx) = mpsc::sync_channel(1);
    let (cmd_tx, cmd_rx) = mpsc::channel();
    let correction = {
        let shared = shared.clone();
        let ctx = correction::Context {
            shared,
            publish,
            status_interval: Duration::from_secs_f64(cfg.publish.status_interval_s),
            nominal_rate_hz: dev.device_info.odr_hz,
            watch: args.watch,
        };
        std::thread::Builder::new()
            .name("l3gd20d-correct".into())
            .spawn(move || correction::run(ctx, consumer, pipeline, cmd_rx, ready_tx))
            .context("cannot start the correction thread")?
    };
    // The publisher is created in the correction thread; fail early if it cannot be.
    match ready_rx.recv() {
        Ok(Ok(())) => {}
        Ok(Err(e)) => {
            let _ = correction.join();
            return Err(e);
        }
        Err(_) => anyhow::bail!("the correction thread ended before it could publish"),
    }

    let (fault_schedule, acquisition) = start_acquisition(
        dev.acquire,
        dev.mock.as_ref(),
        dev.wakeup.clone(),
        &cfg,
        opened,
        &shared,
        producer,
    )?;

    let control = control::ControlPlane {
        shared: shared.clone(),
        config_path: args.config.clone(),
        overrides,
        config: cfg,
        commands: cmd_tx,
        log,
        deadline_ns: deadline,
        store: store.clone(),
    };
    let outcome = control.run();

    shared.stop.store(true, Ordering::Relaxed);
    let acq_result = acquisition
        .join()
        .map_err(|_| anyhow::anyhow!("the acquisition thread panicked"))?;
    let corr_result = correction
        .join()
        .map_err(|_| anyhow::anyhow!("the correction thread panicked"))?;
    if let Some(t) = fault_schedule {
        let _ = t.join();
    }
    // The correction thread's last copy is final now.
    shared.save_state(&store);
    outcome?;
    acq_result?;
    corr_result?;
    let st = shared.status();
    tracing::info!(
        published = shared.published.load(Ordering::Relaxed),
        overruns = st.overruns,
        dropped = st.dropped,
        "stopped"
    );
    Ok(ExitCode::SUCCESS)
}

pub fn cmd_record(args: RecordArgs) -> anyhow::Result<ExitCode> {
    record::cmd_record(args)
}
