//! A soak of the built daemon on the mock device with faults injected at
//! random (seeded): bursts of bus errors, disconnects, FIFO-overrunning
//! stalls, stuck and saturated output. The daemon runs in its own process;
//! this test's process is the independent subscriber (the Rust client).
//! Afterwards every sequence number is accounted for (received, or counted
//! in a gap), every sample the chip produced is accounted for (published, or
//! lost by cause in the daemon's `StatusV2`), the daemon stops cleanly on
//! SIGTERM, no iceoryx2 file of the test's prefix is left, and the daemon's
//! memory stayed flat.
//!
//! Two tests: a short soak (25 s at 760 Hz) in the normal suite, and the
//! issue's 10-minute soak at 760 Hz, ignored by default (it takes 10
//! minutes): `cargo test --test soak -- --ignored --nocapture`.
//! `L3GD20D_SOAK_S` overrides either's length, `L3GD20D_SOAK_SEED` the fault
//! draw (default 1), `L3GD20D_SOAK_ODR` the rate.
//!
//! The accounting, with its tolerances:
//! - Inside the daemon (final `StatusV2`, state stopping): `samples` read
//!   from the FIFO = `published + dropped + publish_failed`, up to
//!   [`IN_FLIGHT`] samples the acquisition thread read after the correction
//!   thread took its last status.
//! - Against the chip: over the span of the received stamps the chip made
//!   about span x measured rate samples (the expectation). Each was
//!   received, missed in a sequence gap, or counted lost by the daemon
//!   (`lost_overrun + lost_bus + lost_stall + dropped + publish_failed`).
//!   The lost counts are estimated from the stamps either side of each
//!   hole, so each hole may be off by one sample, and the measured rate
//!   (restarted after every fault) by 0.1 %: the tolerance is
//!   `2 + 0.001 x expected + holes`, holes being the input gaps the daemon
//!   counted (`sequence_gaps`).

mod common;

use std::time::{Duration, Instant};

use common::*;
use l3gd20d::publish::DaemonState;
use l3gd20d::sample::Flags;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

fn env_or<T: std::str::FromStr>(name: &str, default: T) -> T {
    match std::env::var(name) {
        Ok(v) => v
            .parse()
            .unwrap_or_else(|_| panic!("{name}={v:?} is not a valid value")),
        Err(_) => default,
    }
}

/// A `[device.mock_faults]` table with one fault every 2..6 s between 3 s
/// and `length_s - 4` s.
/// What was drawn: the table, and how many of each kind (burst,
/// disconnect, stall, stuck, saturated).
fn random_faults(length_s: f64, seed: u64) -> (String, [usize; 5]) {
    let mut rng = Pcg64::seed_from_u64(seed);
    let (mut bursts, mut disconnects, mut stalls, mut stuck, mut saturated) =
        (vec![], vec![], vec![], vec![], vec![]);
    let mut t = 3.0;
    let mut n = [0; 5];
    loop {
        t += rng.random_range(2.0..6.0);
        let kind = rng.random_range(0..5);
        let len = match kind {
            0 => 0.0,
            1 => rng.random_range(0.05..1.5),
            2 => rng.random_range(0.1..0.8),
            3 => rng.random_range(3.0..5.0),
            _ => rng.random_range(0.2..1.0),
        };
        if t + len > length_s - 4.0 {
            break;
        }
        let pair = |v: f64| format!("[{t:.3}, {v:.3}]");
        match kind {
            0 => bursts.push(pair(rng.random_range(1..13) as f64)),
            1 => disconnects.push(pair(len)),
            2 => stalls.push(pair(len)),
            3 => stuck.push(pair(len)),
            _ => saturated.push(pair(len)),
        }
        t += len;
        n[kind] += 1;
    }
    let list = |v: &[String]| format!("[{}]", v.join(", "));
    let table = format!(
        "[device.mock_faults]\nbus_error_rate = 0.002\nbursts = {}\ndisconnects = {}\n\
         stalls = {}\nstuck = {}\nsaturated = {}\n",
        list(&bursts),
        list(&disconnects),
        list(&stalls),
        list(&stuck),
        list(&saturated)
    );
    (table, n)
}

fn rss_kib(pid: u32) -> Option<u64> {
    let text = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = text.lines().find(|l| l.starts_with("VmRSS:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

fn median(v: &mut [u64]) -> u64 {
    v.sort_unstable();
    v[v.len() / 2]
}

/// Samples the acquisition thread may read after the correction thread's
/// final status: one FIFO's worth (a batch is at most the 32-level FIFO),
/// twice.
const IN_FLIGHT: u64 = 64;

#[test]
fn short_soak_accounts_for_every_sample() {
    soak(
        env_or("L3GD20D_SOAK_S", 25.0),
        env_or("L3GD20D_SOAK_ODR", 760),
    );
}

#[test]
#[ignore = "takes 10 minutes (the issue's soak): cargo test --test soak -- --ignored --nocapture"]
fn ten_minute_soak_at_760_hz_accounts_for_every_sample_and_leaks_nothing() {
    soak(
        env_or("L3GD20D_SOAK_S", 600.0),
        env_or("L3GD20D_SOAK_ODR", 760),
    );
}

fn soak(length_s: f64, odr: u32) {
    let seed: u64 = env_or("L3GD20D_SOAK_SEED", 1);
    assert!(length_s >= 20.0, "L3GD20D_SOAK_S must be at least 20");
    let (faults, n_faults) = random_faults(length_s, seed);
    eprintln!("soak: {length_s} s at {odr} Hz, seed {seed}, faults {n_faults:?}\n{faults}");
    let env = Env::new("soak", &format!("{faults}[device]\nodr_hz = {odr}\n"));
    let mut d = env.start("room", "daemon");
    let pid = d.child.id();
    let mut sub = open_subscriber(&env.settings());

    let started = Instant::now();
    let mut rss = Vec::new();
    let mut next_rss = started;
    let mut received = 0u64;
    let mut first_seq = None;
    let mut last_seq = 0;
    let mut flagged = 0u32;
    let (mut t_first, mut t_last) = (None, 0u64);
    while started.elapsed().as_secs_f64() < length_s {
        if let Some(r) = sub.receive_timeout(Duration::from_millis(50)).unwrap() {
            first_seq.get_or_insert(r.heading.sequence);
            t_first.get_or_insert(r.heading.timestamp_ns);
            t_last = r.heading.timestamp_ns;
            last_seq = r.heading.sequence;
            received += 1;
            flagged |= r.heading.flags;
        }
        if Instant::now() >= next_rss {
            d.assert_running();
            rss.extend(rss_kib(pid));
            next_rss += Duration::from_secs(1);
        }
    }
    let status = sub.latest_status(Duration::from_secs(5)).unwrap();

    d.signal(libc::SIGTERM);
    // Drain what was published up to the stop.
    let mut quiet_since = Instant::now();
    while quiet_since.elapsed() < Duration::from_secs(1) {
        if let Some(r) = sub.receive_timeout(Duration::from_millis(50)).unwrap() {
            last_seq = r.heading.sequence;
            t_last = r.heading.timestamp_ns;
            received += 1;
            quiet_since = Instant::now();
        }
    }
    let final_status = sub.latest_status(Duration::from_millis(500)).unwrap();
    let log = d.stop_cleanly();

    let t = sub.tracker();
    let first = first_seq.expect("nothing received");
    assert_eq!(t.restarts(), 0, "the daemon restarted during the soak");
    assert_eq!(
        received + t.missed(),
        last_seq - first + 1,
        "sequence numbers unaccounted for: {received} received, {} missed in {} gaps, \
         sequences {first}..={last_seq}",
        t.missed(),
        t.gaps()
    );
    // The status published at the stop names the last heading sequence:
    // nothing was published after what this subscriber accounted for.
    if let Some(st) = final_status.filter(|s| s.daemon_state() == Some(DaemonState::Stopping)) {
        assert_eq!(
            st.heading_sequence, last_seq,
            "the daemon published past the last sequence accounted for"
        );
    } else {
        eprintln!("soak: the stopping status was not received; checked up to {last_seq}");
    }
    let status = status.expect("no status");
    eprintln!(
        "soak: {received} received, {} missed, {} bus errors, {} overruns, flags seen {flagged:#x}",
        t.missed(),
        status.bus_errors,
        status.overruns
    );
    assert!(status.bus_errors > 0, "no fault reached the daemon");

    // Every sample the chip made over the received span is accounted for.
    let stop_line = log
        .lines()
        .find(|l| l.contains("stopped: published="))
        .unwrap_or_else(|| panic!("no stop line in the log:\n{log}"));
    let st = final_status
        .filter(|s| s.daemon_state() == Some(DaemonState::Stopping))
        .unwrap_or(status);
    eprintln!(
        "soak: daemon StatusV2 ({}): samples {} published {} | lost by cause: overrun {} bus {} \
         stall {} dropped {} publish_failed {} (sum {}) | rejected_outputs {} stalled_transfers {} \
         sequence_gaps {} degraded_reasons {:#x} ({})",
        st.daemon_state().map_or("unknown", |s| s.as_str()),
        st.samples,
        st.published,
        st.lost_overrun,
        st.lost_bus,
        st.lost_stall,
        st.dropped,
        st.publish_failed,
        st.lost(),
        st.rejected_outputs,
        st.stalled_transfers,
        st.sequence_gaps,
        st.degraded_reasons,
        st.degraded_text()
    );
    eprintln!("soak: stop line: {stop_line}");
    // Inside the daemon: what was read is published, dropped or failed.
    let through = st.published + st.dropped + st.publish_failed;
    assert!(
        st.samples >= through && st.samples - through <= IN_FLIGHT,
        "read {} samples, published {} + dropped {} + publish_failed {} = {through}",
        st.samples,
        st.published,
        st.dropped,
        st.publish_failed
    );
    // Against the chip, with the subscriber's own count.
    let lost = st.lost();
    let span_s = (t_last - t_first.unwrap()) as f64 * 1e-9;
    let expected = span_s * status.sample_rate_hz + 1.0;
    let accounted = (received + t.missed() + lost) as f64;
    let tolerance = 2.0 + 0.001 * expected + st.sequence_gaps as f64;
    eprintln!(
        "soak: {span_s:.1} s at {:.3} Hz measured: expected {expected:.0} samples; \
         received {received} + missed {} + lost by the daemon {lost} = {accounted:.0} \
         ({:+.0}, {:+.3} %; tolerance {tolerance:.0})",
        status.sample_rate_hz,
        t.missed(),
        accounted - expected,
        100.0 * (accounted - expected) / expected
    );
    assert!(
        (accounted - expected).abs() <= tolerance,
        "samples unaccounted for: expected {expected:.0}, accounted {accounted:.0}, \
         tolerance {tolerance:.0}"
    );
    assert_ne!(flagged & Flags::GAP.bits(), 0, "no gap was ever flagged");
    if n_faults[3] > 0 {
        assert_ne!(
            flagged & Flags::SENSOR_FAULT.bits(),
            0,
            "a stuck output was never flagged"
        );
    }
    if n_faults[4] > 0 {
        assert_ne!(
            flagged & Flags::SATURATED.bits(),
            0,
            "saturation was never flagged"
        );
    }

    // Memory flat: the last third of the run is not above the first third by
    // more than a margin (allocator noise, lazily touched pages).
    assert!(rss.len() >= 9, "too few RSS samples: {rss:?}");
    let third = rss.len() / 3;
    let early = median(&mut rss[..third].to_vec());
    let late = median(&mut rss[rss.len() - third..].to_vec());
    eprintln!("soak: VmRSS median first third {early} KiB, last third {late} KiB");
    assert!(
        late <= early + early / 5 + 1024,
        "RSS grew from {early} KiB to {late} KiB: {rss:?}"
    );

    drop(sub);
    assert_eq!(
        env.root_files(),
        Vec::<std::path::PathBuf>::new(),
        "iceoryx2 files left under the root path"
    );
    assert_eq!(
        env.shm_files(),
        Vec::<String>::new(),
        "shared memory left in /dev/shm"
    );
    assert!(!log.contains("panicked"));
}
