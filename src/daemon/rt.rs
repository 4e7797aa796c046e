//! Real-time set-up for the acquisition thread: SCHED_FIFO priority, CPU
//! affinity, mlockall. Each is best effort: when the system does not permit
//! it (no CAP_SYS_NICE, no RLIMIT_MEMLOCK), the daemon warns and goes on.

use std::io;

/// Gives the calling thread SCHED_FIFO at `priority` (1..=99).
pub fn set_fifo_priority(priority: i32) -> io::Result<()> {
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: pthread_self is always valid for the calling thread; param lives
    // for the duration of the call.
    let rc = unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) };
    if rc == 0 {
        Ok(())
    } else {
        Err(io::Error::from_raw_os_error(rc))
    }
}

/// Pins the calling thread to the given CPUs.
pub fn set_affinity(cpus: &[usize]) -> io::Result<()> {
    // SAFETY: cpu_set_t is plain data; CPU_ZERO/CPU_SET only write inside it.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    for &cpu in cpus {
        if cpu >= libc::CPU_SETSIZE as usize {
            return Err(io::Error::new(
                io::ErrorKind::InvalidInput,
                format!("cpu {cpu} out of range"),
            ));
        }
        unsafe { libc::CPU_SET(cpu, &mut set) };
    }
    // SAFETY: pid 0 is the calling thread; the set is initialised above.
    let rc = unsafe { libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) };
    if rc == 0 {
        Ok(())
    } else {
        Err(io::Error::last_os_error())
    }
}

/// Sets the calling thread's timer slack (how late the kernel may end its
/// sleeps to coalesce wake-ups; 50 us by default) to `ns`.
pub fn set_timer_slack_ns(ns: u64) -> io::Result<()> {
    // SAFETY: PR_SET_TIMERSLACK takes a plain integer and touches only the
    // calling thread.
    let rc = unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, ns as libc::c_ulong, 0, 0, 0) };
    if rc == 0 {
        Ok(())
    } else {
        Err(io::Error::last_os_error())
    }
}

/// Locks current and future pages in memory (no page faults on the hot path).
pub fn lock_memory() -> io::Result<()> {
    // SAFETY: mlockall has no memory-safety preconditions.
    let rc = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
    if rc == 0 {
        Ok(())
    } else {
        Err(io::Error::last_os_error())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn affinity_to_an_impossible_cpu_is_an_error_not_a_panic() {
        assert!(set_affinity(&[usize::MAX]).is_err());
    }

    #[test]
    fn timer_slack_is_set_in_a_scratch_thread() {
        std::thread::spawn(|| {
            set_timer_slack_ns(1_000).unwrap();
            // SAFETY: PR_GET_TIMERSLACK has no arguments and reads the
            // calling thread's value.
            let got = unsafe { libc::prctl(libc::PR_GET_TIMERSLACK, 0, 0, 0, 0) };
            assert_eq!(got, 1_000);
        })
        .join()
        .unwrap();
    }

    #[test]
    fn affinity_to_cpu_zero_works_in_a_scratch_thread() {
        std::thread::spawn(|| set_affinity(&[0]).unwrap())
            .join()
            .unwrap();
    }
}
