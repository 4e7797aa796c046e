//! The mock device's fault schedule (`[device.mock_faults]`): a small thread
//! that turns the config's `[at_s, value]` lists into calls on the
//! [`MockHandle`] at their times, so the built daemon can be tested from
//! outside (docs/faults.md). Only ever started for `bus = "mock"`.

use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crate::backend::mock::MockHandle;
use crate::config::MockFaultsConfig;

use super::Shared;

/// The value a stuck output freezes at: plausible counts of a still gyro
/// with an offset, held far longer than its noise allows.
pub const STUCK_COUNTS: [i16; 3] = [12, -7, 31];

/// One change to the mock device.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Action {
    /// The next N transfers fail.
    Burst(u64),
    Disconnect,
    Reconnect,
    /// The next transfer blocks this long.
    Stall(Duration),
    Stuck(bool),
    Saturated(bool),
}

/// The actions of `cfg` in time order (stable for equal times, so an end
/// and a start at the same time apply in list order). Pure.
pub fn schedule(cfg: &MockFaultsConfig) -> Vec<(Duration, Action)> {
    let secs = |s: f64| Duration::from_secs_f64(s.max(0.0));
    let mut out = Vec::new();
    for [at, n] in &cfg.bursts {
        out.push((secs(*at), Action::Burst(*n as u64)));
    }
    for [at, d] in &cfg.disconnects {
        out.push((secs(*at), Action::Disconnect));
        out.push((secs(at + d), Action::Reconnect));
    }
    for [at, d] in &cfg.stalls {
        out.push((secs(*at), Action::Stall(secs(*d))));
    }
    for [at, d] in &cfg.stuck {
        out.push((secs(*at), Action::Stuck(true)));
        out.push((secs(at + d), Action::Stuck(false)));
    }
    for [at, d] in &cfg.saturated {
        out.push((secs(*at), Action::Saturated(true)));
        out.push((secs(at + d), Action::Saturated(false)));
    }
    out.sort_by_key(|(t, _)| *t);
    out
}

pub fn apply(handle: &MockHandle, action: Action) {
    match action {
        Action::Burst(n) => handle.fail_next(n),
        Action::Disconnect => handle.disconnect(),
        Action::Reconnect => handle.reconnect(),
        Action::Stall(d) => handle.stall_next(d.as_nanos() as u64),
        Action::Stuck(on) => handle.set_stuck_output(on.then_some(STUCK_COUNTS)),
        Action::Saturated(on) => handle.set_saturated(on),
    }
}

/// Applies the actions due at 0 s at once (before the start-up probe, so a
/// stall or a burst can hit the very first transfer); [`spawn`] leaves them
/// out.
pub fn apply_at_start(handle: &MockHandle, cfg: &MockFaultsConfig) {
    for (at, action) in schedule(cfg) {
        if at.is_zero() {
            tracing::info!(at_s = 0.0, ?action, "mock fault (before the probe)");
            apply(handle, action);
        }
    }
}

/// Runs the schedule from `start` until it is done or the daemon stops.
/// `None` when there is nothing to schedule. The actions due at 0 s are
/// [`apply_at_start`]'s.
pub fn spawn(
    handle: MockHandle,
    cfg: &MockFaultsConfig,
    start: Instant,
    shared: Arc<Shared>,
) -> std::io::Result<Option<JoinHandle<()>>> {
    let plan: Vec<_> = schedule(cfg)
        .into_iter()
        .filter(|(at, _)| !at.is_zero())
        .collect();
    if plan.is_empty() {
        return Ok(None);
    }
    std::thread::Builder::new()
        .name("l3gd20d-faults".into())
        .spawn(move || {
            for (at, action) in plan {
                // Sleep in slices so a stop is seen promptly.
                loop {
                    if shared.stop.load(Ordering::Relaxed) {
                        return;
                    }
                    let left = (start + at).saturating_duration_since(Instant::now());
                    if left.is_zero() {
                        break;
                    }
                    std::thread::sleep(left.min(Duration::from_millis(50)));
                }
                tracing::info!(at_s = at.as_secs_f64(), ?action, "mock fault");
                apply(&handle, action);
            }
        })
        .map(Some)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schedule_orders_starts_and_ends_in_time() {
        let cfg = MockFaultsConfig {
            bursts: vec![[5.0, 3.0]],
            disconnects: vec![[1.0, 2.0]],
            stalls: vec![[0.5, 0.25]],
            stuck: vec![[2.0, 1.0]],
            saturated: vec![[4.0, 0.5]],
            ..MockFaultsConfig::default()
        };
        let s = |x: f64| Duration::from_secs_f64(x);
        assert_eq!(
            schedule(&cfg),
            vec![
                (s(0.5), Action::Stall(s(0.25))),
                (s(1.0), Action::Disconnect),
                (s(2.0), Action::Stuck(true)),
                (s(3.0), Action::Reconnect),
                (s(3.0), Action::Stuck(false)),
                (s(4.0), Action::Saturated(true)),
                (s(4.5), Action::Saturated(false)),
                (s(5.0), Action::Burst(3)),
            ]
        );
    }

    #[test]
    fn no_faults_schedule_nothing() {
        assert!(schedule(&MockFaultsConfig::default()).is_empty());
    }
}
