//! Timing helpers shared by the benchmarks (`mod common;`).

use std::time::{Duration, Instant};

/// CPU time of this thread: on a shared machine wall time measures the
/// neighbours as much as the code under test.
pub fn thread_cpu() -> Duration {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes into the timespec we own.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    Duration::new(ts.tv_sec as u64, ts.tv_nsec as u32)
}

/// Runs `f` `runs` times; returns the best wall and the best CPU time.
pub fn best_of(runs: u32, mut f: impl FnMut()) -> (Duration, Duration) {
    let mut best = (Duration::MAX, Duration::MAX);
    for _ in 0..runs {
        let (w, c) = (Instant::now(), thread_cpu());
        f();
        best.0 = best.0.min(w.elapsed());
        best.1 = best.1.min(thread_cpu() - c);
    }
    best
}
