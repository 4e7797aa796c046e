//! The correction thread: pops samples from the ring, runs the pipeline,
//! publishes every heading, answers control requests and publishes the
//! status. It owns the iceoryx2 node and ports (they are not `Send`).

use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::sync::mpsc::{Receiver, SyncSender};
use std::time::{Duration, Instant};

use crate::acquire::{Consumer, Handover};
use crate::clock::MonotonicClock;
use crate::pipeline::{Calibration, Pipeline, PipelineConfig, PipelineInit};
use crate::publish::{
    CalibrationState, ControlRequest, ControlResponse, DaemonState, HeadingV1, PublishError,
    Publisher, StatusV1,
};
use crate::sample::{Flags, HeadingOutput};

use super::Shared;

/// Changes the control plane sends on SIGHUP.
pub enum Command {
    /// New pipeline parameters and calibration (restarts the pipeline's
    /// filters but keeps the heading).
    Reconfigure {
        pipeline: Box<PipelineConfig>,
        calibration: Option<Calibration>,
    },
    /// New status period.
    StatusInterval(Duration),
}

pub struct Context {
    pub shared: Arc<Shared>,
    pub publish: crate::publish::PublishSettings,
    pub status_interval: Duration,
    pub nominal_rate_hz: f64,
    /// How the thread waits for a batch (`acquire.handover_spin_us`).
    pub handover: Handover,
    /// Shown one heading a second.
    pub watch: Option<Watch>,
}

/// What `run --watch` does with a heading.
pub type Watch = Box<dyn FnMut(&HeadingV1) + Send>;

/// How long the thread waits for a sample before it looks at control
/// requests, commands and the stop flag.
const WAIT: Duration = Duration::from_millis(20);

/// The timer slack of both threads when the hand-over spins.
pub const HANDOVER_TIMER_SLACK_NS: u64 = 1_000;

/// The status the daemon reports, from the acquisition counters and the last
/// heading.
pub fn build_status(
    shared: &Shared,
    last: Option<&HeadingOutput>,
    started: Instant,
    nominal_rate_hz: f64,
    next_sequence: u64,
    gaps: u64,
    calibration_restarts: u32,
) -> StatusV1 {
    let c = shared.counters.snapshot();
    let mut st = StatusV1 {
        timestamp_ns: MonotonicClock::now(),
        uptime_ns: started.elapsed().as_nanos() as u64,
        sample_rate_hz: c.rate_hz,
        nominal_rate_hz,
        samples: c.samples,
        heading_sequence: next_sequence.saturating_sub(1),
        overruns: c.overruns,
        bus_errors: c.bus_errors,
        dropped: c.dropped,
        sequence_gaps: gaps,
        calibration_restarts,
        flags: last.map_or(0, |h| h.flags.bits()),
        ..StatusV1::default()
    };
    let (state, cal) = match last {
        None => (DaemonState::Starting, CalibrationState::Pending),
        Some(h) if h.flags.contains(Flags::CALIBRATING) => {
            (DaemonState::Calibrating, CalibrationState::Running)
        }
        Some(h) if h.flags.contains(Flags::DEGRADED) => {
            (DaemonState::Degraded, CalibrationState::Fallback)
        }
        Some(_) => (DaemonState::Running, CalibrationState::Done),
    };
    st.state = if c.sensor_fault || last.is_some_and(|h| h.flags.contains(Flags::SENSOR_FAULT)) {
        DaemonState::SensorFault as u32
    } else {
        state as u32
    };
    st.calibration = cal as u32;
    if let Some(e) = &c.last_error {
        st.set_last_error(e);
    }
    st
}

/// A pipeline output was replaced by the output guard (non-finite or
/// absurd): counted, and said in the status's last error (the heading itself
/// carries SENSOR_FAULT | DEGRADED, so the state reads sensor-fault).
fn note_rejected_output(shared: &Shared) {
    let n = shared.rejected_outputs.fetch_add(1, Ordering::Relaxed) + 1;
    let text = format!("{n} pipeline outputs not finite or out of range; last good heading kept");
    if n.is_power_of_two() {
        tracing::error!("{text}");
    }
    *shared
        .counters
        .last_error
        .lock()
        .unwrap_or_else(|p| p.into_inner()) = Some(text);
}

/// The thread's body. Reports on `ready` whether the services could be
/// created, then runs until the shared stop flag is set.
pub fn run(
    ctx: Context,
    mut consumer: Consumer,
    mut pipeline: Pipeline,
    commands: Receiver<Command>,
    ready: SyncSender<Result<(), PublishError>>,
) {
    let mut publisher = match Publisher::new(&ctx.publish) {
        Ok(p) => p,
        Err(e) => {
            let _ = ready.send(Err(e));
            return;
        }
    };
    if publisher.stale_nodes_removed() > 0 {
        tracing::info!(
            nodes = publisher.stale_nodes_removed(),
            "removed the iceoryx2 resources of dead nodes"
        );
    }
    let _ = ready.send(Ok(()));
    if ctx.handover.spin_ns > 0 {
        // The sleep before each batch must end on time, not up to the
        // default 50 us slack late, or the window misses the batch.
        if let Err(e) = super::rt::set_timer_slack_ns(HANDOVER_TIMER_SLACK_NS) {
            tracing::warn!(
                "acquire.handover_spin_us: cannot set the correction thread's timer slack ({e})"
            );
        }
    }

    let shared = ctx.shared;
    let started = Instant::now();
    let mut status_interval = ctx.status_interval;
    let mut next_status = started;
    let mut next_watch = started;
    let mut t0_ns: Option<u64> = None;
    let mut last: Option<HeadingOutput> = None;
    let mut gaps = 0u64;
    let mut restarts = 0u32;
    let mut publish_failures = 0u64;
    let mut watch = ctx.watch;
    let mut rejected_seen = 0u64;

    while !shared.stop.load(Ordering::Relaxed) {
        shared.heartbeat.fetch_add(1, Ordering::Relaxed);
        if let Some(first) = consumer.pop_batch(ctx.handover, WAIT) {
            let mut next = Some(first);
            while let Some(st) = next {
                let t0 = *t0_ns.get_or_insert(st.t_ns);
                let mut sample = st.to_sample(t0);
                if shared.counters.sensor_fault.load(Ordering::Relaxed) {
                    sample.flags |= Flags::SENSOR_FAULT;
                }
                let out = pipeline.push(&sample);
                if pipeline.rejected_outputs() != rejected_seen {
                    rejected_seen = pipeline.rejected_outputs();
                    note_rejected_output(&shared);
                }
                if out.flags.contains(Flags::GAP) {
                    gaps += 1;
                }
                match publisher.publish(&out, st.t_ns) {
                    Ok(_) => {
                        shared.published.fetch_add(1, Ordering::Relaxed);
                    }
                    Err(e) => {
                        publish_failures += 1;
                        if publish_failures.is_power_of_two() {
                            tracing::warn!(
                                failures = publish_failures,
                                "publishing the heading failed: {}",
                                e.report()
                            );
                        }
                    }
                }
                if let Some(show) = watch.as_mut()
                    && Instant::now() >= next_watch
                {
                    show(&crate::publish::heading_v1(
                        &out,
                        st.t_ns,
                        publisher.next_sequence().saturating_sub(1),
                    ));
                    next_watch += Duration::from_secs(1);
                }
                last = Some(out);
                next = consumer.pop();
            }
            if let Err(e) = publisher.notify() {
                tracing::debug!("notify failed: {}", e.report());
            }
        }

        while let Ok(cmd) = commands.try_recv() {
            match cmd {
                Command::Reconfigure {
                    pipeline: pcfg,
                    calibration,
                } => {
                    let heading = last.map_or(0.0, |h| h.heading_deg);
                    let init = PipelineInit {
                        calibration: calibration.unwrap_or_default(),
                        ..PipelineInit::default()
                    };
                    let mut p = Pipeline::new(*pcfg, pipeline.device().clone(), init);
                    p.set_heading_deg(heading);
                    pipeline = p;
                    rejected_seen = 0;
                    restarts += 1;
                    tracing::info!(
                        "pipeline reconfigured; start-up calibration restarts (keep the robot still)"
                    );
                }
                Command::StatusInterval(d) => status_interval = d,
            }
        }

        let (seq, last_copy, restarts_now) = (publisher.next_sequence(), last, restarts);
        let status = || {
            build_status(
                &shared,
                last_copy.as_ref(),
                started,
                ctx.nominal_rate_hz,
                seq,
                gaps,
                restarts_now,
            )
        };
        let mut recalibrate = false;
        let mut set_heading = None;
        let answered = publisher.poll_control(|req| {
            match req {
                ControlRequest::SetHeading { heading_rad } => {
                    set_heading = Some(heading_rad.to_degrees())
                }
                ControlRequest::Recalibrate => recalibrate = true,
                ControlRequest::GetStatus => {}
            }
            ControlResponse::ok(status())
        });
        if let Err(e) = answered {
            tracing::debug!("control: {}", e.report());
        }
        if let Some(deg) = set_heading {
            if pipeline.set_heading_deg(deg) {
                tracing::info!(heading_deg = deg, "heading set by a control request");
            } else {
                tracing::warn!(
                    heading_deg = deg,
                    "set-heading request out of range; ignored"
                );
            }
        }
        if recalibrate {
            let heading = last.map_or(0.0, |h| h.heading_deg);
            pipeline.recalibrate();
            pipeline.set_heading_deg(heading);
            restarts += 1;
            tracing::info!("re-calibration requested: keep the robot still");
        }

        let now = Instant::now();
        if now >= next_status {
            let st = build_status(
                &shared,
                last.as_ref(),
                started,
                ctx.nominal_rate_hz,
                publisher.next_sequence(),
                gaps,
                restarts,
            );
            if let Err(e) = publisher.publish_status(&st) {
                tracing::debug!("status: {}", e.report());
            }
            *shared.status.lock().unwrap_or_else(|p| p.into_inner()) = st;
            *shared.bias_table.lock().unwrap_or_else(|p| p.into_inner()) =
                Some(pipeline.bias_table().clone());
            next_status = now + status_interval;
        }
    }
    let mut st = build_status(
        &shared,
        last.as_ref(),
        started,
        ctx.nominal_rate_hz,
        publisher.next_sequence(),
        gaps,
        restarts,
    );
    st.state = DaemonState::Stopping as u32;
    *shared.bias_table.lock().unwrap_or_else(|p| p.into_inner()) =
        Some(pipeline.bias_table().clone());
    let _ = publisher.publish_status(&st);
    *shared.status.lock().unwrap_or_else(|p| p.into_inner()) = st;
}
