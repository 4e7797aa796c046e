//! The control plane: a small tokio runtime on the main thread for signals
//! (SIGTERM/SIGINT stop, SIGHUP reloads), sd_notify (READY, STATUS,
//! WATCHDOG) and the end of a `--duration` run.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::sync::mpsc::Sender;
use std::time::Duration;

use sd_notify::NotifyState;
use tokio::signal::unix::{SignalKind, signal};

use super::correction::Command;
use super::{DaemonError, Shared};
use crate::clock::MonotonicClock;
use crate::config::Config;
use crate::logging::LogHandle;
use crate::publish::DaemonState;

pub struct ControlPlane {
    pub shared: Arc<Shared>,
    pub config_path: Option<PathBuf>,
    pub overrides: super::Overrides,
    pub config: Config,
    pub commands: Sender<Command>,
    pub log: LogHandle,
    pub deadline_ns: Option<u64>,
    pub store: crate::state::StateStore,
    /// The gyro's name in messages (`/dev/spidev0.0`, `mock:room`).
    pub device: String,
}

/// How often the control plane looks at the threads.
const TICK: Duration = Duration::from_millis(250);

/// Progress seen since the last watchdog feed: the correction thread loops,
/// and the acquisition thread either delivers samples or keeps retrying.
struct Liveness {
    heartbeat: u64,
    acquire: u64,
}

impl Liveness {
    fn now(shared: &Shared) -> Self {
        let c = &shared.counters;
        Liveness {
            heartbeat: shared.heartbeat.load(Ordering::Relaxed),
            acquire: c.samples.load(Ordering::Relaxed)
                + c.bus_errors.load(Ordering::Relaxed)
                + c.wrong_id.load(Ordering::Relaxed),
        }
    }
}

fn notify(states: &[NotifyState]) {
    // Outside systemd NOTIFY_SOCKET is unset and this does nothing.
    if let Err(e) = sd_notify::notify(states) {
        tracing::debug!("sd_notify: {e}");
    }
}

fn status_line(shared: &Shared) -> String {
    let st = shared.status();
    let state = st.daemon_state().map_or("unknown", DaemonState::as_str);
    let c = shared.counters.snapshot();
    format!(
        "{state}: {:.1} Hz, {} samples, {} overruns, {} dropped, {} bus errors, {} lost",
        st.sample_rate_hz,
        st.samples,
        st.overruns,
        st.dropped,
        st.bus_errors,
        c.lost_overrun + c.lost_bus + c.lost_stall
    )
}

fn save_interval_ns(cfg: &Config) -> u64 {
    (cfg.state.save_interval_s * 1e9) as u64
}

impl ControlPlane {
    /// Runs until a stop signal, the deadline, or a thread failure.
    pub fn run(mut self) -> Result<(), DaemonError> {
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .map_err(DaemonError::ControlPlane)?;
        rt.block_on(self.serve())
    }

    async fn serve(&mut self) -> Result<(), DaemonError> {
        let mut sigterm = signal(SignalKind::terminate())?;
        let mut sigint = signal(SignalKind::interrupt())?;
        let mut sighup = signal(SignalKind::hangup())?;
        let mut tick = tokio::time::interval(TICK);
        let started = MonotonicClock::now();
        let watchdog = sd_notify::watchdog_enabled();
        let mut last_feed = Liveness::now(&self.shared);
        let mut fed_at = started;
        let mut ready = false;
        let mut last_status = String::new();
        let mut next_save = started + save_interval_ns(&self.config);

        loop {
            tokio::select! {
                _ = sigterm.recv() => { tracing::info!("SIGTERM: stopping"); break; }
                _ = sigint.recv() => { tracing::info!("SIGINT: stopping"); break; }
                _ = sighup.recv() => self.reload(),
                _ = tick.tick() => {
                    if self.shared.stop.load(Ordering::Relaxed) {
                        return Err(DaemonError::WorkerStopped);
                    }
                    let now = MonotonicClock::now();
                    super::check_stalled_transfer(&self.shared, &self.device, now);
                    if !ready && self.shared.published.load(Ordering::Relaxed) > 0 {
                        ready = true;
                        tracing::info!(prefix = %self.config.publish.service_prefix, "publishing");
                        notify(&[NotifyState::Ready]);
                    }
                    let line = status_line(&self.shared);
                    if ready && line != last_status {
                        notify(&[NotifyState::Status(&line)]);
                        last_status = line;
                    }
                    if let Some(period) = watchdog {
                        // Feed at half the period, and only on real progress:
                        // a hung thread must let systemd restart us.
                        let p = Liveness::now(&self.shared);
                        let half = period.as_nanos() as u64 / 2;
                        if now.saturating_sub(fed_at) >= half
                            && p.heartbeat != last_feed.heartbeat
                            && p.acquire != last_feed.acquire
                        {
                            notify(&[NotifyState::Watchdog]);
                            last_feed = p;
                            fed_at = now;
                        }
                    }
                    if now >= next_save {
                        self.shared.save_state(&self.store);
                        next_save = now + save_interval_ns(&self.config);
                    }
                    if self.deadline_ns.is_some_and(|d| now.saturating_sub(started) >= d) {
                        break;
                    }
                    // A signal that came before the streams above existed
                    // (during the start-up probe) set the shutdown flag.
                    if crate::shutdown::stop_requested() {
                        tracing::info!("stop signal received at start: stopping");
                        break;
                    }
                }
            }
        }
        notify(&[NotifyState::Stopping]);
        self.shared.stop.store(true, Ordering::Relaxed);
        Ok(())
    }

    /// SIGHUP: re-reads the config, applies what can change live and says
    /// what needs a restart. A bad file changes nothing.
    fn reload(&mut self) {
        let Some(path) = self.config_path.clone() else {
            tracing::info!("SIGHUP: no --config file to reload");
            return;
        };
        let new = match Config::load(&path).and_then(|mut c| {
            // The command line's overrides stay in force.
            self.overrides.apply(&mut c)?;
            Ok(c)
        }) {
            Ok(c) => c,
            Err(e) => {
                tracing::error!("SIGHUP: {e:#}; keeping the running configuration");
                return;
            }
        };
        let (live, restart) = Config::live_changes(&self.config, &new);
        if !restart.is_empty() {
            tracing::warn!(
                "SIGHUP: these changes need a restart and were not applied: {}",
                restart.join(", ")
            );
        }
        if live.is_empty() {
            tracing::info!("SIGHUP: nothing to change");
            return;
        }
        if new.log != self.config.log
            && let Err(e) = self.log.set_filter(&new.log)
        {
            tracing::error!("SIGHUP: log: {e:#}");
        }
        if new.publish.status_interval_s != self.config.publish.status_interval_s {
            let _ = self
                .commands
                .send(Command::StatusInterval(Duration::from_secs_f64(
                    new.publish.status_interval_s,
                )));
        }
        if new.pipeline != self.config.pipeline || new.calibration != self.config.calibration {
            match super::load_calibration(&new) {
                Ok(calibration) => {
                    let _ = self.commands.send(Command::Reconfigure {
                        pipeline: Box::new(new.pipeline.clone()),
                        calibration,
                    });
                }
                Err(e) => {
                    tracing::error!("SIGHUP: {e:#}; keeping the running pipeline");
                    return;
                }
            }
        }
        tracing::info!("SIGHUP: applied {}", live.join(", "));
        // Keep what was not applied as it runs, so the next diff is honest.
        let mut applied = new;
        applied.device = self.config.device.clone();
        applied.acquire = self.config.acquire.clone();
        applied.publish.iceoryx2_root_path = self.config.publish.iceoryx2_root_path.clone();
        applied.publish.iceoryx2_prefix = self.config.publish.iceoryx2_prefix.clone();
        applied.state = self.config.state.clone();
        self.config = applied;
    }
}
