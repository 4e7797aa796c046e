//! The correction thread: pops samples from the ring, runs the pipeline,
//! publishes every heading, answers control requests and publishes the
//! status. It owns the iceoryx2 node and ports (they are not `Send`).

use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::sync::mpsc::{Receiver, SyncSender};
use std::time::{Duration, Instant};

use crate::acquire::{Consumer, Handover};
use crate::clock::MonotonicClock;
use crate::pipeline::{Calibration, Pipeline, PipelineConfig, PipelineStatus};
use crate::publish::message::REJECTED_OUTPUT_HOLD_S;
use crate::publish::{
    CalibrationState, ControlRequest, ControlResponse, DaemonState, DegradedReasons, HeadingV1,
    PublishError, Publisher, StatusV2,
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

/// What the correction thread knows that goes into the status, besides the
/// shared counters.
#[derive(Clone, Copy, Debug)]
pub struct StatusInputs<'a> {
    /// The last heading published (`None` before the first sample).
    pub last: Option<&'a HeadingOutput>,
    /// Where the pipeline is ([`Pipeline::status`]).
    pub pipeline: PipelineStatus,
    pub started: Instant,
    pub nominal_rate_hz: f64,
    /// The sequence number the next heading will carry.
    pub next_sequence: u64,
    pub gaps: u64,
    pub calibration_restarts: u32,
}

/// The daemon's degraded reasons: the pipeline's (fallback start, long
/// gap, ...) with the daemon's own: SENSOR_FAULT while the bus fails or a
/// transfer stalls (or the output is stuck), REJECTED_OUTPUT for
/// [`REJECTED_OUTPUT_HOLD_S`] seconds after the output guard replaced a
/// value.
pub fn degraded_reasons(
    pipeline: PipelineStatus,
    sensor_fault: bool,
    last_rejected_ns: u64,
    now_ns: u64,
) -> DegradedReasons {
    // Both phases carry their reasons (a provisional heading while the
    // start-up window is not complete).
    let mut r = pipeline.degraded();
    if sensor_fault {
        r |= DegradedReasons::SENSOR_FAULT;
    }
    if last_rejected_ns != 0
        && now_ns.saturating_sub(last_rejected_ns) <= REJECTED_OUTPUT_HOLD_S * 1_000_000_000
    {
        r |= DegradedReasons::REJECTED_OUTPUT;
    }
    r
}

/// The status the daemon reports, from the acquisition counters, the
/// pipeline and the last heading.
pub fn build_status(shared: &Shared, i: &StatusInputs<'_>) -> StatusV2 {
    let c = shared.counters.snapshot();
    let now = MonotonicClock::now();
    let last = i.last;
    let mut st = StatusV2 {
        timestamp_ns: now,
        uptime_ns: i.started.elapsed().as_nanos() as u64,
        sample_rate_hz: c.rate_hz,
        nominal_rate_hz: i.nominal_rate_hz,
        samples: c.samples,
        heading_sequence: i.next_sequence.saturating_sub(1),
        overruns: c.overruns,
        bus_errors: c.bus_errors,
        dropped: c.dropped,
        sequence_gaps: i.gaps,
        calibration_restarts: i.calibration_restarts,
        flags: last.map_or(0, |h| h.flags.bits()),
        published: shared.published.load(Ordering::Relaxed),
        lost_overrun: c.lost_overrun,
        lost_bus: c.lost_bus,
        // A transfer stalled now: its hole so far (docs/faults.md, 6).
        lost_stall: c.lost_stall + c.open_stall_loss(now, i.nominal_rate_hz),
        publish_failed: shared.publish_failed.load(Ordering::Relaxed),
        rejected_outputs: shared.rejected_outputs.load(Ordering::Relaxed),
        stalled_transfers: c.stalled_transfers,
        ..StatusV2::default()
    };
    let sensor_fault =
        c.sensor_fault || last.is_some_and(|h| h.flags.contains(Flags::SENSOR_FAULT));
    let reasons = degraded_reasons(
        i.pipeline,
        sensor_fault,
        shared.last_rejected_ns.load(Ordering::Relaxed),
        now,
    );
    st.set_degraded(reasons);
    let cal = match (last, i.pipeline) {
        (None, _) => CalibrationState::Pending,
        (Some(_), PipelineStatus::Calibrating { .. }) => CalibrationState::Running,
        (Some(_), PipelineStatus::Running { source, .. }) if source.is_fallback() => {
            CalibrationState::Fallback
        }
        (Some(_), PipelineStatus::Running { .. }) => CalibrationState::Done,
    };
    let state = match last {
        None => DaemonState::Starting,
        Some(h) if h.flags.contains(Flags::CALIBRATING) => DaemonState::Calibrating,
        Some(h) if h.flags.contains(Flags::DEGRADED) => DaemonState::Degraded,
        Some(_) if !reasons.is_empty() => DaemonState::Degraded,
        Some(_) => DaemonState::Running,
    };
    st.state = if sensor_fault {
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
/// absurd): counted, timed (the status's REJECTED_OUTPUT reason) and said
/// in the status's last error (the heading itself carries SENSOR_FAULT |
/// DEGRADED, so the state reads sensor-fault).
fn note_rejected_output(shared: &Shared) {
    let n = shared.rejected_outputs.fetch_add(1, Ordering::Relaxed) + 1;
    shared
        .last_rejected_ns
        .store(MonotonicClock::now().max(1), Ordering::Relaxed);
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
                        shared.publish_failed.fetch_add(1, Ordering::Relaxed);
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
                    // What this run has learnt (the bias table, the bias
                    // in motion) carries over, as it would to the next run.
                    let init =
                        super::BiasTableState::of(&pipeline).init(calibration.unwrap_or_default());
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
        let pipeline_now = pipeline.status();
        let status = || {
            build_status(
                &shared,
                &StatusInputs {
                    last: last_copy.as_ref(),
                    pipeline: pipeline_now,
                    started,
                    nominal_rate_hz: ctx.nominal_rate_hz,
                    next_sequence: seq,
                    gaps,
                    calibration_restarts: restarts_now,
                },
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
                &StatusInputs {
                    last: last.as_ref(),
                    pipeline: pipeline.status(),
                    started,
                    nominal_rate_hz: ctx.nominal_rate_hz,
                    next_sequence: publisher.next_sequence(),
                    gaps,
                    calibration_restarts: restarts,
                },
            );
            if let Err(e) = publisher.publish_status(&st) {
                tracing::debug!("status: {}", e.report());
            }
            *shared.status.lock().unwrap_or_else(|p| p.into_inner()) = st;
            *shared.bias_table.lock().unwrap_or_else(|p| p.into_inner()) =
                Some(super::BiasTableState::of(&pipeline));
            next_status = now + status_interval;
        }
    }
    let mut st = build_status(
        &shared,
        &StatusInputs {
            last: last.as_ref(),
            pipeline: pipeline.status(),
            started,
            nominal_rate_hz: ctx.nominal_rate_hz,
            next_sequence: publisher.next_sequence(),
            gaps,
            calibration_restarts: restarts,
        },
    );
    st.state = DaemonState::Stopping as u32;
    *shared.bias_table.lock().unwrap_or_else(|p| p.into_inner()) =
        Some(super::BiasTableState::of(&pipeline));
    let _ = publisher.publish_status(&st);
    *shared.status.lock().unwrap_or_else(|p| p.into_inner()) = st;
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipeline::BiasSource;

    const S: u64 = 1_000_000_000;

    fn running(degraded: DegradedReasons) -> PipelineStatus {
        PipelineStatus::Running {
            source: BiasSource::Table,
            restarts: 0,
            degraded,
        }
    }

    #[test]
    fn the_pipeline_s_reasons_are_or_ed_with_the_daemon_s() {
        let p = running(DegradedReasons::FALLBACK_START | DegradedReasons::LONG_GAP);
        assert_eq!(
            degraded_reasons(p, true, 0, 100 * S),
            DegradedReasons::FALLBACK_START
                | DegradedReasons::LONG_GAP
                | DegradedReasons::SENSOR_FAULT
        );
        assert_eq!(
            degraded_reasons(running(DegradedReasons::empty()), false, 0, 100 * S),
            DegradedReasons::empty()
        );
        let calibrating = PipelineStatus::Calibrating {
            still_s: 1.0,
            restarts: 0,
            degraded: DegradedReasons::empty(),
        };
        assert_eq!(
            degraded_reasons(calibrating, true, 0, S),
            DegradedReasons::SENSOR_FAULT
        );
        let provisional = PipelineStatus::Calibrating {
            still_s: 0.0,
            restarts: 0,
            degraded: DegradedReasons::PROVISIONAL_START,
        };
        assert_eq!(
            degraded_reasons(provisional, false, 0, S),
            DegradedReasons::PROVISIONAL_START
        );
    }

    #[test]
    fn a_rejected_output_is_a_reason_for_the_hold_time_only() {
        let p = running(DegradedReasons::empty());
        let at = 50 * S;
        let hold = REJECTED_OUTPUT_HOLD_S * S;
        assert_eq!(
            degraded_reasons(p, false, at, at + hold),
            DegradedReasons::REJECTED_OUTPUT
        );
        assert_eq!(
            degraded_reasons(p, false, at, at + hold + 1),
            DegradedReasons::empty()
        );
    }

    #[test]
    fn the_status_carries_the_lost_counts_by_cause_and_the_reasons() {
        let counters = std::sync::Arc::new(crate::acquire::Counters::default());
        counters.samples.store(1000, Ordering::Relaxed);
        counters.lost_overrun.store(3, Ordering::Relaxed);
        counters.lost_bus.store(40, Ordering::Relaxed);
        counters.lost_stall.store(500, Ordering::Relaxed);
        counters.dropped.store(6, Ordering::Relaxed);
        counters.sensor_fault.store(true, Ordering::Relaxed);
        let shared = Shared::new(counters);
        shared.published.store(990, Ordering::Relaxed);
        shared.publish_failed.store(4, Ordering::Relaxed);
        let last = HeadingOutput::default();
        let st = build_status(
            &shared,
            &StatusInputs {
                last: Some(&last),
                pipeline: running(DegradedReasons::FALLBACK_START),
                started: Instant::now(),
                nominal_rate_hz: 760.0,
                next_sequence: 990,
                gaps: 2,
                calibration_restarts: 0,
            },
        );
        assert_eq!(
            (st.published, st.lost_overrun, st.lost_bus, st.lost_stall),
            (990, 3, 40, 500)
        );
        assert_eq!((st.dropped, st.publish_failed, st.lost()), (6, 4, 553));
        assert_eq!(st.daemon_state(), Some(DaemonState::SensorFault));
        assert_eq!(st.calibration_state(), Some(CalibrationState::Fallback));
        assert_eq!(
            st.degraded(),
            DegradedReasons::FALLBACK_START | DegradedReasons::SENSOR_FAULT
        );
        assert_eq!(
            st.degraded_text(),
            "start-up window never completed, bias from the table; sensor fault"
        );
    }
}
