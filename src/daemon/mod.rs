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
use crate::pipeline::{BiasBin, BiasTable, Calibration, MotionBiasPrior, Pipeline, PipelineInit};
use crate::publish::{PublishError, PublishSettings, StatusV2};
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
    /// Headings computed but not published (iceoryx2 failed).
    pub publish_failed: AtomicU64,
    /// Pipeline outputs the output guard replaced (`pipeline::guard`).
    pub rejected_outputs: AtomicU64,
    /// CLOCK_MONOTONIC time of the last replaced output, ns (0: none yet).
    pub last_rejected_ns: AtomicU64,
    /// The last status the correction thread built.
    pub status: Mutex<StatusV2>,
    /// The acquisition thread's counters.
    pub counters: Arc<Counters>,
    /// The pipeline's bias table (and its bias in motion) as last copied by
    /// the correction thread, for the control plane to persist.
    pub bias_table: Mutex<Option<BiasTableState>>,
}

impl Shared {
    pub fn new(counters: Arc<Counters>) -> Self {
        Shared {
            stop: AtomicBool::new(false),
            heartbeat: AtomicU64::new(0),
            published: AtomicU64::new(0),
            publish_failed: AtomicU64::new(0),
            rejected_outputs: AtomicU64::new(0),
            last_rejected_ns: AtomicU64::new(0),
            status: Mutex::new(StatusV2::default()),
            counters,
            bias_table: Mutex::new(None),
        }
    }

    pub fn status(&self) -> StatusV2 {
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
            // Never persist what would be refused at the next start.
            if let Err(e) = check_bias_state(&table) {
                tracing::error!("not saving the bias table: {e}");
                return;
            }
            match store.save(BIAS_TABLE_STATE, &table) {
                Ok(()) => tracing::debug!(
                    bins = table.bins.len(),
                    motion_bias = table.motion_bias.is_some(),
                    "bias table saved"
                ),
                Err(e) => tracing::warn!(
                    "cannot save the bias table in {}: {e}",
                    store.directory().display()
                ),
            }
        }
    }
}

/// A bus transfer that has not returned after this long is abandoned: the
/// status says SENSOR_FAULT with the device and the time in its last error,
/// and the daemon no longer waits for it to stop (a spidev or i2c-dev
/// transfer cannot be cancelled from user space; the process exit ends it).
pub const TRANSFER_TIMEOUT: Duration = Duration::from_secs(1);

/// How long a stopping daemon waits for the acquisition thread before it
/// leaves it behind (blocked in a transfer): well inside the unit's
/// `TimeoutStopSec=10s`.
pub const ACQUIRE_STOP_TIMEOUT: Duration = Duration::from_secs(3);

/// The control plane's check of the transfer under way (each tick): one
/// that has run longer than [`TRANSFER_TIMEOUT`] is reported once, as a
/// sensor fault naming `device`.
pub fn check_stalled_transfer(shared: &Shared, device: &str, now_ns: u64) {
    let c = &shared.counters;
    let since = c.transfer_since_ns.load(Ordering::Relaxed);
    let limit = TRANSFER_TIMEOUT.as_nanos() as u64;
    if since == 0 || now_ns.saturating_sub(since) <= limit {
        return;
    }
    if c.stall_reported.swap(true, Ordering::Relaxed) {
        return;
    }
    c.stalled_transfers.fetch_add(1, Ordering::Relaxed);
    c.sensor_fault.store(true, Ordering::Relaxed);
    let text = format!(
        "{device}: bus transfer blocked for more than {} ms; abandoned, no samples until it returns",
        TRANSFER_TIMEOUT.as_millis()
    );
    tracing::error!("{text}");
    *c.last_error.lock().unwrap_or_else(|p| p.into_inner()) = Some(text);
}

/// Waits up to `limit` for `handle`'s thread to end; `None` if it did not
/// (it is then left running, detached).
pub fn join_within<T>(
    handle: std::thread::JoinHandle<T>,
    limit: Duration,
) -> Option<std::thread::Result<T>> {
    let until = std::time::Instant::now() + limit;
    while !handle.is_finished() {
        if std::time::Instant::now() >= until {
            return None;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    Some(handle.join())
}

/// The stop line's account of every sample: published, dropped from the
/// ring, not published, lost in overruns, to bus errors and re-probes, in
/// stalls; and the outputs replaced by the output guard (published).
pub fn stop_summary(shared: &Shared) -> String {
    let c = shared.counters.snapshot();
    format!(
        "published={} acquired={} dropped={} publish_failed={} lost_overrun={} lost_bus={} \
         lost_stall={} overruns={} bus_errors={} stalled_transfers={} rejected_outputs={}",
        shared.published.load(Ordering::Relaxed),
        c.samples,
        c.dropped,
        shared.publish_failed.load(Ordering::Relaxed),
        c.lost_overrun,
        c.lost_bus,
        c.lost_stall,
        c.overruns,
        c.bus_errors,
        c.stalled_transfers,
        shared.rejected_outputs.load(Ordering::Relaxed),
    )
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

/// Largest |zero-rate offset| a persisted bias bin may hold, deg/s: the
/// L3GD20's is of order 10 (datasheet: +-10 at 250 dps, +-75 at 2000 dps).
pub const MAX_TABLE_BIAS_DPS: f64 = 100.0;
/// Largest |bin temperature|, degC: OUT_TEMP is a signed byte.
pub const MAX_TABLE_TEMP_C: f64 = 128.0;
/// Largest bin weight, seconds of still data (the pipeline caps it far below).
pub const MAX_TABLE_WEIGHT_S: f64 = 1e7;
/// Most bins in a table (one per degC of the signed byte's range).
pub const MAX_TABLE_BINS: usize = 256;

/// The bias table's values within their documented ranges: every number
/// finite, |bias| <= [`MAX_TABLE_BIAS_DPS`], |temp_c| <= [`MAX_TABLE_TEMP_C`],
/// weight in 0..=[`MAX_TABLE_WEIGHT_S`], at most [`MAX_TABLE_BINS`] bins.
/// The error names the bin and the value.
pub fn check_bias_table(t: &BiasTable) -> Result<(), String> {
    if t.bins.len() > MAX_TABLE_BINS {
        return Err(format!("{} bins, more than {MAX_TABLE_BINS}", t.bins.len()));
    }
    for (i, b) in t.bins.iter().enumerate() {
        for (axis, &v) in b.bias_dps.iter().enumerate() {
            let (key, max) = (
                format_args!("bins[{i}].bias_dps[{axis}]"),
                MAX_TABLE_BIAS_DPS,
            );
            in_range(key, v, -max, max, "deg/s")?;
        }
        let key = format_args!("bins[{i}].temp_c");
        in_range(key, b.temp_c, -MAX_TABLE_TEMP_C, MAX_TABLE_TEMP_C, "degC")?;
        in_range(
            format_args!("bins[{i}].weight_s"),
            b.weight_s,
            0.0,
            MAX_TABLE_WEIGHT_S,
            "s",
        )?;
    }
    Ok(())
}

/// `v` finite and within `lo..=hi`; else the error names `key` and `v`.
fn in_range(key: std::fmt::Arguments, v: f64, lo: f64, hi: f64, unit: &str) -> Result<(), String> {
    if v.is_finite() && (lo..=hi).contains(&v) {
        Ok(())
    } else {
        Err(format!("{key} = {v} is outside {lo}..={hi} {unit}"))
    }
}

/// The data of the `bias-table` state file: the temperature-binned still
/// bias table and, optional (files written before it load unchanged), the
/// bias in motion the pipeline learnt online ([`Pipeline::motion_bias_estimate`]):
///
/// ```toml
/// [[data.bins]]
/// temp_c = 31.0
/// bias_dps = [0.41, -0.22, 1.03]
/// weight_s = 20.0
///
/// [data.motion_bias]
/// offset_dps = -0.62
/// std_dps = 0.03
/// ```
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BiasTableState {
    /// Bins sorted by temperature (see [`BiasTable`]).
    pub bins: Vec<BiasBin>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub motion_bias: Option<MotionBiasState>,
}

/// `[data.motion_bias]` of the `bias-table` state file: the z bias in
/// motion less the still bias, learnt without a calibration's motion-bias
/// table (ignored when one is in force).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MotionBiasState {
    /// deg/s, within +-[`MAX_MOTION_BIAS_DPS`].
    pub offset_dps: f64,
    /// Its standard deviation, deg/s, within 0..=[`MAX_MOTION_BIAS_DPS`].
    pub std_dps: f64,
}

impl BiasTableState {
    /// What the daemon persists of a pipeline.
    pub fn of(pipeline: &Pipeline) -> Self {
        BiasTableState {
            bins: pipeline.bias_table().bins.clone(),
            motion_bias: pipeline.motion_bias_estimate().map(|m| MotionBiasState {
                offset_dps: m.offset_dps,
                std_dps: m.std_dps,
            }),
        }
    }

    /// The still bias table.
    pub fn table(&self) -> BiasTable {
        BiasTable {
            bins: self.bins.clone(),
        }
    }

    /// The bias in motion for [`PipelineInit::motion_bias`].
    pub fn motion_bias(&self) -> Option<MotionBiasPrior> {
        self.motion_bias.map(|m| MotionBiasPrior {
            offset_dps: m.offset_dps,
            std_dps: m.std_dps,
        })
    }

    /// The pipeline's start from this state and `calibration`.
    pub fn init(&self, calibration: Calibration) -> PipelineInit {
        PipelineInit {
            calibration,
            bias_table: self.table(),
            motion_bias: self.motion_bias(),
        }
    }
}

/// Largest |bias in motion| and its std a state file may hold, deg/s: the
/// online estimate's safety limit is at most this
/// (`[pipeline.motion_bias] refine_max_dps`, 0..=10).
pub const MAX_MOTION_BIAS_DPS: f64 = 10.0;

/// The state file's values within their documented ranges
/// ([`check_bias_table`], and `motion_bias.offset_dps` in
/// +-[`MAX_MOTION_BIAS_DPS`], `motion_bias.std_dps` in
/// 0..=[`MAX_MOTION_BIAS_DPS`]). The error names the key and the value.
pub fn check_bias_state(s: &BiasTableState) -> Result<(), String> {
    check_bias_table(&s.table())?;
    if let Some(m) = s.motion_bias {
        let max = MAX_MOTION_BIAS_DPS;
        in_range(
            format_args!("motion_bias.offset_dps"),
            m.offset_dps,
            -max,
            max,
            "deg/s",
        )?;
        in_range(
            format_args!("motion_bias.std_dps"),
            m.std_dps,
            0.0,
            max,
            "deg/s",
        )?;
    }
    Ok(())
}

/// The persisted bias table (and bias in motion), if a valid one is there;
/// anything else is logged and ignored (never fatal).
pub fn load_bias_table(store: &StateStore) -> Option<BiasTableState> {
    match store.load_valid::<BiasTableState>(BIAS_TABLE_STATE, check_bias_state) {
        LoadOutcome::Loaded(t) => {
            tracing::info!(
                bins = t.bins.len(),
                motion_bias = t.motion_bias.is_some(),
                dir = %store.directory().display(),
                "bias table loaded"
            );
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
/// Each attempt's start is published in [`Counters::transfer_since_ns`], so
/// a watcher can see it block ([`probe_at_start`]).
pub fn probe_with_retries(
    acq: &mut dyn device::AcquireLoop,
) -> Result<l3gd20::Chip, device::GyroError> {
    const ATTEMPTS: u32 = 5;
    let counters = acq.counters();
    let mut delay = Duration::from_millis(10);
    let mut attempt = 1;
    loop {
        counters.transfer_since_ns.store(
            crate::clock::MonotonicClock::now().max(1),
            Ordering::Relaxed,
        );
        let result = acq.init();
        counters.transfer_since_ns.store(0, Ordering::Relaxed);
        match result {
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

/// How [`probe_at_start`] ended.
pub enum StartProbe {
    /// The gyro answered; the device comes back for the threads.
    Found(Box<dyn device::AcquireLoop>, l3gd20::Chip),
    /// A stop signal or the deadline came first, while no transfer was
    /// stalled (the probe thread is left to finish on its own).
    Stopped,
}

/// The start-up probe ([`probe_with_retries`]) on a thread of its own, so
/// that a bus transfer which never returns cannot hold the daemon: the
/// caller's thread watches it, reports a transfer blocked for longer than
/// [`TRANSFER_TIMEOUT`] (sensor fault, a last error naming `device`, the
/// log and the sd_notify STATUS line), and gives up on SIGINT/SIGTERM
/// ([`crate::shutdown`]'s flag, whose handlers the caller installed) or at
/// `deadline`. Giving up on a stalled transfer is an error naming the
/// device; the blocked thread is left behind (the process exit ends it).
pub fn probe_at_start(
    acq: Box<dyn device::AcquireLoop>,
    device: &str,
    shared: &Shared,
    deadline: Option<std::time::Instant>,
) -> Result<StartProbe, DaemonError> {
    let (tx, rx) = mpsc::sync_channel(1);
    std::thread::Builder::new()
        .name("l3gd20d-probe".into())
        .spawn(move || {
            let mut acq = acq;
            let r = probe_with_retries(acq.as_mut());
            let _ = tx.send((acq, r));
        })
        .map_err(|source| DaemonError::Spawn {
            what: "probe thread",
            source,
        })?;
    let started = std::time::Instant::now();
    let mut said = false;
    loop {
        match rx.recv_timeout(Duration::from_millis(20)) {
            Ok((acq, Ok(chip))) => return Ok(StartProbe::Found(acq, chip)),
            Ok((_, Err(source))) => {
                return Err(DaemonError::Probe {
                    device: device.to_string(),
                    source,
                });
            }
            Err(mpsc::RecvTimeoutError::Disconnected) => {
                return Err(DaemonError::Panicked("probe"));
            }
            Err(mpsc::RecvTimeoutError::Timeout) => {}
        }
        check_stalled_transfer(shared, device, crate::clock::MonotonicClock::now());
        let stalled = shared.counters.stall_reported.load(Ordering::Relaxed);
        if stalled && !said {
            said = true;
            let text = shared.counters.snapshot().last_error.unwrap_or_default();
            let _ = sd_notify::notify(&[sd_notify::NotifyState::Status(&format!(
                "sensor-fault: start-up probe: {text}"
            ))]);
        }
        let why = if crate::shutdown::stop_requested() {
            Some("a stop signal")
        } else if deadline.is_some_and(|d| std::time::Instant::now() >= d) {
            Some("the --duration deadline")
        } else {
            None
        };
        if let Some(why) = why {
            if !stalled {
                tracing::info!("{why} during the start-up probe of {device}: stopping");
                return Ok(StartProbe::Stopped);
            }
            return Err(DaemonError::ProbeStalled {
                device: device.to_string(),
                blocked_ms: started.elapsed().as_millis() as u64,
                why,
            });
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
    /// The start-up probe's bus transfer never returned; stopped by `why`.
    #[error(
        "{device}: the start-up probe's bus transfer blocked and never returned \
         (gave up after {blocked_ms} ms on {why}); check the wiring and the bus driver"
    )]
    ProbeStalled {
        device: String,
        blocked_ms: u64,
        why: &'static str,
    },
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

    // SIGINT/SIGTERM as a flag until the control plane's own handlers take
    // over (the probe below may block; the control plane reads the flag too).
    crate::shutdown::install_stop_handlers()?;
    let begun = std::time::Instant::now();
    let mut dev = device::open(&cfg, mock_seed)?;
    let opened = std::time::Instant::now();
    if let Some(h) = dev.mock.as_ref() {
        faults::apply_at_start(h, &cfg.device.mock_faults);
    }
    let shared = Arc::new(Shared::new(dev.acquire.counters()));
    let deadline = deadline_ns.map(|d| begun + Duration::from_nanos(d));
    let (acquire_loop, chip) = match probe_at_start(dev.acquire, &dev.name, &shared, deadline)? {
        StartProbe::Found(acq, chip) => (acq, chip),
        StartProbe::Stopped => return Ok(()),
    };
    dev.acquire = acquire_loop;
    // The probe's stall report (if any) is over: it returned.
    shared
        .counters
        .stall_reported
        .store(false, Ordering::Relaxed);
    shared.counters.sensor_fault.store(false, Ordering::Relaxed);
    device::check_odr_for_chip(chip, cfg.device.odr_hz).map_err(|source| DaemonError::Probe {
        device: dev.name.clone(),
        source,
    })?;
    tracing::info!(device = %dev.name, chip = %chip, odr_hz = dev.device_info.odr_hz, "gyro found");
    // --duration counts from the start, the probe included.
    let deadline_ns = deadline_ns.map(|d| d.saturating_sub(begun.elapsed().as_nanos() as u64));

    let (mut producer, consumer) = acquire::ring(cfg.acquire.ring_capacity);
    // Only a correction thread that spins profits from an early wake-up.
    producer.set_early_wake(cfg.acquire.handover_spin_us > 0);

    let store = state_store(&cfg);
    let pipeline = Pipeline::new(
        cfg.pipeline.clone(),
        dev.device_info.clone(),
        load_bias_table(&store)
            .unwrap_or_default()
            .init(calibration.unwrap_or_default()),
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
        device: dev.name.clone(),
    };
    let outcome = control.run();

    shared.stop.store(true, Ordering::Relaxed);
    let acq_result = match join_within(acquisition, ACQUIRE_STOP_TIMEOUT) {
        Some(r) => r.map_err(|_| DaemonError::Panicked("acquisition"))?,
        None => {
            tracing::error!(
                "{}: the acquisition thread did not stop within {} s (blocked in a bus transfer); leaving it behind",
                dev.name,
                ACQUIRE_STOP_TIMEOUT.as_secs()
            );
            // Its hole will never be closed by a sample: count it now.
            let c = shared.counters.snapshot();
            let open =
                c.open_stall_loss(crate::clock::MonotonicClock::now(), dev.device_info.odr_hz);
            shared
                .counters
                .lost_stall
                .fetch_add(open, Ordering::Relaxed);
            Ok(())
        }
    };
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
    tracing::info!("stopped: {}", stop_summary(&shared));
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(dir: &std::path::Path, data: &str) {
        let text = format!(
            "format = \"l3gd20d-state\"\nversion = 1\nname = \"bias-table\"\nsaved_unix_s = 0\n\n{data}"
        );
        std::fs::write(dir.join("bias-table.toml"), text).unwrap();
    }

    const BIN: &str =
        "[[data.bins]]\ntemp_c = 31.0\nbias_dps = [0.1, -0.2, 1.0]\nweight_s = 20.0\n";

    #[test]
    fn a_bias_table_file_without_the_bias_in_motion_still_loads() {
        let dir = tempfile::tempdir().unwrap();
        write(dir.path(), BIN);
        let s = load_bias_table(&StateStore::new(dir.path())).expect("loads");
        assert_eq!(s.bins.len(), 1);
        assert_eq!(s.motion_bias, None);
        assert_eq!(s.init(Calibration::default()).motion_bias, None);
    }

    #[test]
    fn the_bias_in_motion_round_trips_through_the_state_file() {
        let dir = tempfile::tempdir().unwrap();
        let store = StateStore::new(dir.path());
        let state = BiasTableState {
            bins: vec![BiasBin {
                temp_c: 31.0,
                bias_dps: [0.1, -0.2, 1.0],
                weight_s: 20.0,
            }],
            motion_bias: Some(MotionBiasState {
                offset_dps: -0.62,
                std_dps: 0.03,
            }),
        };
        store.save(BIAS_TABLE_STATE, &state).unwrap();
        let text = std::fs::read_to_string(dir.path().join("bias-table.toml")).unwrap();
        assert!(text.contains("[data.motion_bias]"), "{text}");
        assert_eq!(load_bias_table(&store), Some(state.clone()));
        let init = state.init(Calibration::default());
        assert_eq!(
            init.motion_bias,
            Some(MotionBiasPrior {
                offset_dps: -0.62,
                std_dps: 0.03
            })
        );
        assert_eq!(init.bias_table.bins, state.bins);
        // Without one, the key is left out (an older build reads the file).
        let bare = BiasTableState {
            motion_bias: None,
            ..state
        };
        store.save(BIAS_TABLE_STATE, &bare).unwrap();
        let text = std::fs::read_to_string(dir.path().join("bias-table.toml")).unwrap();
        assert!(!text.contains("motion_bias"), "{text}");
    }

    #[test]
    fn a_bias_in_motion_out_of_range_or_unknown_is_refused_naming_the_key() {
        for (data, key) in [
            (
                "[data.motion_bias]\noffset_dps = 11.0\nstd_dps = 0.1\n",
                "motion_bias.offset_dps = 11",
            ),
            (
                "[data.motion_bias]\noffset_dps = 0.5\nstd_dps = nan\n",
                "motion_bias.std_dps = NaN",
            ),
            ("[data.motion_bias]\noffset_dps = 0.5\n", "std_dps"),
            (
                "[data.motion_bias]\noffset_dps = 0.5\nstd_dps = 0.1\nscale = 1.0\n",
                "scale",
            ),
        ] {
            let dir = tempfile::tempdir().unwrap();
            write(dir.path(), &format!("{BIN}\n{data}"));
            match StateStore::new(dir.path())
                .load_valid::<BiasTableState>(BIAS_TABLE_STATE, check_bias_state)
            {
                LoadOutcome::Corrupt { reason, .. } => {
                    assert!(reason.contains(key), "{key}: {reason}")
                }
                other => panic!("{key}: {other:?}"),
            }
        }
    }
}
