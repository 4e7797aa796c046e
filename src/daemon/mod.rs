//! The daemon's parts for `l3gd20d run` and `l3gd20d record`: the
//! acquisition thread, the correction thread and the control plane
//! (docs/architecture.md section 1).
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
pub mod rt;

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, mpsc};
use std::time::Duration;

use crate::acquire::{self, Counters};
use crate::calib::file::CalibFileError;
use crate::config::{Bus, Config, ConfigError};
use crate::pipeline::{BiasTable, Calibration, Pipeline, PipelineInit};
use crate::publish::{PublishError, PublishSettings, StatusV1};
use crate::state::{LoadOutcome, StateStore};
use device::GyroError;

/// The command line's overrides of the config (`--mock`, `--service-prefix`).
#[derive(Clone, Debug, Default)]
pub struct Overrides {
    pub mock: Option<String>,
    pub service_prefix: Option<String>,
}

impl Overrides {
    pub fn apply(&self, cfg: &mut Config) -> Result<(), ConfigError> {
        if let Some(profile) = &self.mock {
            cfg.device.bus = Bus::Mock;
            cfg.device.mock_profile = profile.clone();
        }
        if let Some(p) = &self.service_prefix {
            crate::config::validate_service_prefix(p)
                .map_err(|e| ConfigError::Invalid(format!("--service-prefix: {e}")))?;
            cfg.publish.service_prefix = p.clone();
        }
        Ok(())
    }
}

/// Loads the config and applies the command-line overrides.
pub fn settings(
    config: Option<&std::path::Path>,
    overrides: &Overrides,
) -> Result<Config, ConfigError> {
    let mut cfg = Config::load_or_default(config)?;
    overrides.apply(&mut cfg)?;
    Ok(cfg)
}

/// Loads the calibration named by the config, if any.
pub fn load_calibration(cfg: &Config) -> Result<Option<Calibration>, CalibFileError> {
    cfg.calibration
        .file
        .as_deref()
        .map(crate::calib::file::load)
        .transpose()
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
    if a.handover_spin_us > 0
        && let Err(e) = rt::set_timer_slack_ns(correction::HANDOVER_TIMER_SLACK_NS)
    {
        // The due time the correction thread wakes for is only as good as
        // this thread's own wake-up.
        tracing::warn!(
            "acquire.handover_spin_us: cannot set the acquisition thread's timer slack ({e})"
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
pub fn probe_with_retries(
    acq: &mut dyn device::AcquireLoop,
) -> Result<l3gd20::Chip, device::GyroError> {
    const ATTEMPTS: u32 = 5;
    let mut delay = Duration::from_millis(10);
    let mut attempt = 1;
    loop {
        match acq.init() {
            Ok(chip) => return Ok(chip),
            Err(e) if e.is_bad_input() || attempt >= ATTEMPTS => return Err(e),
            Err(e) => {
                tracing::warn!("probe attempt {attempt} of {ATTEMPTS} failed: {e:#}; retrying");
                std::thread::sleep(delay);
                delay *= 4;
                attempt += 1;
            }
        }
    }
}

/// Why the daemon stopped on its own.
#[derive(Debug, thiserror::Error)]
pub enum DaemonError {
    /// The gyro could not be opened or stopped delivering.
    #[error(transparent)]
    Gyro(#[from] GyroError),
    /// The gyro (named as in messages: `/dev/spidev0.0`, `mock:room`) did
    /// not probe.
    #[error("{device}")]
    Probe {
        device: String,
        #[source]
        source: GyroError,
    },
    /// The services could not be created.
    #[error(transparent)]
    Publish(#[from] PublishError),
    #[error("cannot start the {what}")]
    Spawn {
        what: &'static str,
        #[source]
        source: std::io::Error,
    },
    #[error("the {0} thread panicked")]
    Panicked(&'static str),
    #[error("the correction thread ended before it could publish")]
    NoPublisher,
    #[error("cannot start the control plane: {0}")]
    ControlPlane(std::io::Error),
    /// A signal handler could not be installed.
    #[error(transparent)]
    Signal(#[from] std::io::Error),
    #[error("a worker thread stopped; see the log above")]
    WorkerStopped,
}

impl DaemonError {
    /// True when the configuration or the hardware found is wrong.
    pub fn is_bad_input(&self) -> bool {
        match self {
            DaemonError::Gyro(e) | DaemonError::Probe { source: e, .. } => e.is_bad_input(),
            DaemonError::Publish(e) => e.is_bad_input(),
            _ => false,
        }
    }
}

/// The threads started for an opened device.
pub type Started = (
    Option<std::thread::JoinHandle<()>>,
    std::thread::JoinHandle<Result<(), GyroError>>,
);

/// Starts the mock device's fault schedule (mock bus only) and the
/// acquisition thread, which runs with the configured real-time settings and
/// sets the stop flag when it ends.
pub fn start_acquisition(
    mut acq: Box<dyn device::AcquireLoop>,
    mock: Option<&crate::backend::mock::MockHandle>,
    wakeup: acquire::WakeupSource,
    cfg: &Config,
    opened: std::time::Instant,
    shared: &Arc<Shared>,
    mut producer: acquire::Producer,
) -> Result<Started, DaemonError> {
    let fault_schedule = match mock {
        Some(handle) => faults::spawn(
            handle.clone(),
            &cfg.device.mock_faults,
            opened,
            shared.clone(),
        )
        .map_err(|source| DaemonError::Spawn {
            what: "mock fault schedule",
            source,
        })?,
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
        .map_err(|source| DaemonError::Spawn {
            what: "acquisition thread",
            source,
        })?;
    Ok((fault_schedule, acquisition))
}

/// Everything `run` needs, checked and loaded by the command line.
pub struct RunJob {
    pub config: Config,
    /// The file to re-read on SIGHUP.
    pub config_path: Option<PathBuf>,
    /// The command line's overrides, kept in force across reloads.
    pub overrides: Overrides,
    pub log: crate::logging::LogHandle,
    pub calibration: Option<Calibration>,
    pub publish: PublishSettings,
    /// Stop after this long, nanoseconds.
    pub deadline_ns: Option<u64>,
    /// Seed of the mock device's simulated robot.
    pub mock_seed: u64,
    /// Called with about one heading a second (`run --watch`).
    pub watch: Option<correction::Watch>,
}

/// Runs the daemon until a stop signal, the deadline or a fatal error: opens
/// and probes the gyro, starts the threads, serves the control plane, and
/// saves the state at the end.
pub fn run(job: RunJob) -> Result<(), DaemonError> {
    let RunJob {
        config: cfg,
        config_path,
        overrides,
        log,
        calibration,
        publish,
        deadline_ns,
        mock_seed,
        watch,
    } = job;

    if cfg.acquire.mlockall
        && let Err(e) = rt::lock_memory()
    {
        tracing::warn!("acquire.mlockall: cannot lock memory ({e}); going on without");
    }

    let mut dev = device::open(&cfg, mock_seed)?;
    let opened = std::time::Instant::now();
    let chip = probe_with_retries(dev.acquire.as_mut()).map_err(|source| DaemonError::Probe {
        device: dev.name.clone(),
        source,
    })?;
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
            handover: acquire::Handover {
                spin_ns: u64::from(cfg.acquire.handover_spin_us) * 1_000,
            },
            watch,
        };
        std::thread::Builder::new()
            .name("l3gd20d-correct".into())
            .spawn(move || correction::run(ctx, consumer, pipeline, cmd_rx, ready_tx))
            .map_err(|source| DaemonError::Spawn {
                what: "correction thread",
                source,
            })?
    };
    // The publisher is created in the correction thread; fail early if it cannot be.
    match ready_rx.recv() {
        Ok(Ok(())) => {}
        Ok(Err(e)) => {
            let _ = correction.join();
            return Err(e.into());
        }
        Err(_) => return Err(DaemonError::NoPublisher),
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
        config_path,
        overrides,
        config: cfg,
        commands: cmd_tx,
        log,
        deadline_ns,
        store: store.clone(),
    };
    let outcome = control.run();

    shared.stop.store(true, Ordering::Relaxed);
    let acq_result = acquisition
        .join()
        .map_err(|_| DaemonError::Panicked("acquisition"))?;
    correction
        .join()
        .map_err(|_| DaemonError::Panicked("correction"))?;
    if let Some(t) = fault_schedule {
        let _ = t.join();
    }
    // The correction thread's last copy is final now.
    shared.save_state(&store);
    outcome?;
    acq_result?;
    let st = shared.status();
    tracing::info!(
        published = shared.published.load(Ordering::Relaxed),
        overruns = st.overruns,
        dropped = st.dropped,
        "stopped"
    );
    Ok(())
}
