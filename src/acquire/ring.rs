//! The queue between the acquire thread and the correction thread: a
//! bounded single-producer single-consumer ring that drops its oldest sample
//! rather than block the producer. Every pushed sample carries a sequence
//! number, so the consumer marks [`Flags::GAP`] on exactly the first sample
//! after a hole.
//!
//! The hand-over: the producer announces when its next batch is due
//! ([`Producer::batch_due`], from the acquisition loop's schedule). With a
//! [`Handover`] spin window the consumer ([`Consumer::pop_batch`]) sleeps
//! until just before that time and then polls the ring (yielding the CPU
//! between polls), so the batch is taken the moment it is pushed, without a
//! futex wake-up of a parked thread (tens of microseconds on a loaded or
//! virtualised machine); outside the window (no announcement, the producer
//! late or stopped) it parks and is unparked by the push, as without a
//! window, which is also the default (docs/performance.md, "The
//! hand-over", has the measurements).

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::Thread;
use std::time::Duration;

use crossbeam_queue::ArrayQueue;

use super::{SampleSink, Stamped, lock};
use crate::clock::MonotonicClock;
use crate::sample::Flags;

struct Slot {
    seq: u64,
    s: Stamped,
}

struct RingShared {
    q: ArrayQueue<Slot>,
    dropped: AtomicU64,
    /// The consumer's thread while it waits in [`Consumer::pop_timeout`].
    waiter: Mutex<Option<Thread>>,
    /// When the producer's next batch is due, CLOCK_MONOTONIC ns (0: not
    /// announced).
    next_due_ns: AtomicU64,
}

/// How [`Consumer::pop_batch`] waits for a batch.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct Handover {
    /// The spin window, nanoseconds: the consumer wakes this long before a
    /// batch is due and spins on the ring until it comes, for at most this
    /// long after it was due. 0: it parks until the push (a futex wake-up
    /// per batch).
    pub spin_ns: u64,
}

/// The acquire side of the ring. Not `Clone`: one producer.
pub struct Producer {
    shared: Arc<RingShared>,
    next_seq: u64,
}

/// The correction side of the ring. Not `Clone`: one consumer.
pub struct Consumer {
    shared: Arc<RingShared>,
    expect_seq: u64,
}

/// A bounded single-producer single-consumer ring of `capacity` samples
/// (at least 1). The producer never blocks: when the ring is full it drops
/// the oldest sample and counts it.
pub fn ring(capacity: usize) -> (Producer, Consumer) {
    let shared = Arc::new(RingShared {
        q: ArrayQueue::new(capacity.max(1)),
        dropped: AtomicU64::new(0),
        waiter: Mutex::new(None),
        next_due_ns: AtomicU64::new(0),
    });
    (
        Producer {
            shared: shared.clone(),
            next_seq: 0,
        },
        Consumer {
            shared,
            expect_seq: 0,
        },
    )
}

impl Producer {
    /// Pushes a sample; returns true when the oldest one was dropped to make
    /// room.
    pub fn push(&mut self, s: Stamped) -> bool {
        let seq = self.next_seq;
        self.next_seq += 1;
        let dropped = self.shared.q.force_push(Slot { seq, s }).is_some();
        if dropped {
            self.shared.dropped.fetch_add(1, Ordering::Relaxed);
        }
        // try_lock: never wait on the consumer; if it is registering right
        // now it checks the queue after registering anyway.
        if let Ok(w) = self.shared.waiter.try_lock()
            && let Some(t) = w.as_ref()
        {
            t.unpark();
        }
        dropped
    }

    /// Samples dropped so far because the consumer fell behind.
    pub fn dropped(&self) -> u64 {
        self.shared.dropped.load(Ordering::Relaxed)
    }

    /// Announces when the next batch is expected (CLOCK_MONOTONIC ns), for
    /// [`Consumer::pop_batch`].
    pub fn batch_due(&mut self, due_ns: u64) {
        self.shared.next_due_ns.store(due_ns, Ordering::Relaxed);
    }
}

impl Consumer {
    /// The oldest sample, with [`Flags::GAP`] added when samples were
    /// dropped just before it.
    pub fn pop(&mut self) -> Option<Stamped> {
        let Slot { seq, mut s } = self.shared.q.pop()?;
        if seq != self.expect_seq {
            s.flags |= Flags::GAP;
        }
        self.expect_seq = seq + 1;
        Some(s)
    }

    /// Like [`Consumer::pop`], but waits up to `timeout` for a sample.
    pub fn pop_timeout(&mut self, timeout: Duration) -> Option<Stamped> {
        if let Some(s) = self.pop() {
            return Some(s);
        }
        *lock(&self.shared.waiter) = Some(std::thread::current());
        let r = match self.pop() {
            Some(s) => Some(s),
            None => {
                std::thread::park_timeout(timeout);
                self.pop()
            }
        };
        *lock(&self.shared.waiter) = None;
        r
    }

    /// Like [`Consumer::pop_timeout`], but with a spin window waits the
    /// way [`Handover`] says: asleep until `spin_ns` before the announced
    /// batch, then spinning until it comes or `spin_ns` after it was due,
    /// then parked. Returns `None` after `timeout`.
    pub fn pop_batch(&mut self, handover: Handover, timeout: Duration) -> Option<Stamped> {
        if let Some(s) = self.pop() {
            return Some(s);
        }
        let spin = handover.spin_ns;
        if spin == 0 {
            return self.pop_timeout(timeout);
        }
        let deadline = MonotonicClock::now().saturating_add(timeout.as_nanos() as u64);
        loop {
            let now = MonotonicClock::now();
            if now >= deadline {
                return None;
            }
            let due = self.shared.next_due_ns.load(Ordering::Relaxed);
            if now < due.saturating_sub(spin) {
                // Early: sleep until the window opens.
                let wake = due.saturating_sub(spin).min(deadline);
                std::thread::sleep(Duration::from_nanos(wake - now));
            } else if due != 0 && now < due.saturating_add(spin) {
                // Yield rather than spin flat out: on a busy machine the
                // acquisition thread (or anyone) may need this CPU, and a
                // thread that burns its share waits longer when it next wakes.
                std::thread::yield_now();
            } else {
                // No batch announced, or it is late beyond the window (the
                // producer stalls, errs or has stopped): park until a push.
                return self.pop_timeout(Duration::from_nanos(deadline - now));
            }
            if let Some(s) = self.pop() {
                return Some(s);
            }
        }
    }

    pub fn len(&self) -> usize {
        self.shared.q.len()
    }

    pub fn is_empty(&self) -> bool {
        self.shared.q.is_empty()
    }

    pub fn capacity(&self) -> usize {
        self.shared.q.capacity()
    }

    /// Samples dropped so far because this consumer fell behind.
    pub fn dropped(&self) -> u64 {
        self.shared.dropped.load(Ordering::Relaxed)
    }
}

impl SampleSink for Producer {
    fn push(&mut self, s: Stamped) -> bool {
        Producer::push(self, s)
    }

    fn batch_due(&mut self, due_ns: u64) {
        Producer::batch_due(self, due_ns)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::clock::Clock;

    fn st(t: u64, v: i16) -> Stamped {
        Stamped {
            t_ns: t,
            raw: [v, 0, 0],
            temp_raw: 0,
            flags: Flags::empty(),
        }
    }

    #[test]
    fn ring_drops_oldest_and_flags_the_next_sample_as_gap() {
        let (mut p, mut c) = ring(3);
        for i in 0..5 {
            let dropped = p.push(st(i, i as i16));
            assert_eq!(dropped, i >= 3, "push {i}");
        }
        assert_eq!(p.dropped(), 2);
        let a = c.pop().unwrap();
        assert_eq!(a.raw[0], 2);
        assert!(a.flags.contains(Flags::GAP));
        let b = c.pop().unwrap();
        assert_eq!((b.raw[0], b.flags), (3, Flags::empty()));
        let d = c.pop().unwrap();
        assert_eq!((d.raw[0], d.flags), (4, Flags::empty()));
        assert!(c.pop().is_none());
        p.push(st(9, 9));
        assert_eq!(c.pop().unwrap().flags, Flags::empty());
    }

    #[test]
    fn pop_batch_takes_an_announced_batch_and_an_unannounced_one() {
        let spin = Handover { spin_ns: 200_000 };
        let (mut p, mut c) = ring(64);
        let h = std::thread::spawn(move || {
            // Announced: the consumer sleeps, then polls until the push.
            let due = MonotonicClock::now() + 5_000_000;
            p.batch_due(due);
            MonotonicClock.sleep_until_ns(due);
            p.push(st(1, 1));
            // Not announced anew (the old due is past the window): the
            // consumer parks and the push unparks it.
            std::thread::sleep(Duration::from_millis(5));
            p.push(st(2, 2));
            p
        });
        let a = c
            .pop_batch(spin, Duration::from_secs(10))
            .expect("announced batch");
        assert_eq!(a.raw[0], 1);
        let b = c
            .pop_batch(spin, Duration::from_secs(10))
            .expect("unannounced batch");
        assert_eq!(b.raw[0], 2);
        h.join().unwrap();
        // Nothing more comes: None once the timeout has passed.
        assert!(c.pop_batch(spin, Duration::from_millis(5)).is_none());
        assert!(
            c.pop_batch(Handover::default(), Duration::from_millis(5))
                .is_none()
        );
    }

    #[test]
    fn ring_ends_are_send() {
        fn is_send<T: Send>() {}
        is_send::<Producer>();
        is_send::<Consumer>();
    }

    #[test]
    fn ring_delivers_in_order_across_threads() {
        let (mut p, mut c) = ring(1024);
        let h = std::thread::spawn(move || {
            for i in 0..10_000u64 {
                p.push(st(i, 0));
            }
            p
        });
        let mut got = Vec::new();
        while got.len() < 10_000 {
            match c.pop_timeout(Duration::from_millis(50)) {
                Some(s) => got.push(s),
                None => {
                    if h.is_finished() && c.is_empty() {
                        break;
                    }
                }
            }
        }
        let p = h.join().unwrap();
        // Whatever was dropped shows as a gap; the rest is in order.
        let gaps = got.iter().filter(|s| s.flags.contains(Flags::GAP)).count() as u64;
        assert_eq!(got.len() as u64 + p.dropped(), 10_000);
        assert!(gaps <= p.dropped());
        assert_eq!(p.dropped() > 0, gaps > 0);
        assert!(got.windows(2).all(|w| w[0].t_ns < w[1].t_ns));
    }
}
