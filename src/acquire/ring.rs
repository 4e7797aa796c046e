//! The queue between the acquire thread and the correction thread: a
//! bounded single-producer single-consumer ring that drops its oldest sample
//! rather than block the producer. Every pushed sample carries a sequence
//! number, so the consumer marks [`Flags::GAP`] on exactly the first sample
//! after a hole.
//!
//! The hand-over: the producer pushes a whole FIFO batch and then wakes the
//! consumer once ([`Producer::batch_end`]), with no lock on either side: a
//! parked consumer is unparked (one futex wake-up per batch), a running one
//! is not disturbed. With a [`Handover`] spin window the producer also wakes
//! the consumer when it starts the batch's bus transfer
//! ([`Producer::batch_start`]), so the consumer's wake-up overlaps the
//! transfer and it is already polling the ring ([`Consumer::pop_batch`],
//! yielding the CPU between polls) when the batch is pushed; past the window
//! it parks again. docs/performance.md, "The hand-over", has the
//! measurements.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering, fence};
use std::sync::{Arc, OnceLock};
use std::thread::Thread;
use std::time::{Duration, Instant};

use crossbeam_queue::ArrayQueue;

use super::{SampleSink, Stamped};
use crate::sample::Flags;

struct Slot {
    seq: u64,
    s: Stamped,
}

struct RingShared {
    q: ArrayQueue<Slot>,
    dropped: AtomicU64,
    /// The consumer's thread, set the first time it waits.
    consumer: OnceLock<Thread>,
    /// The consumer is parked (or about to park) and needs an unpark.
    parked: AtomicBool,
    /// The producer has started a batch's transfer and not pushed it yet.
    coming: AtomicBool,
}

impl RingShared {
    /// Unparks the consumer if it waits. The SeqCst fence pairs with the
    /// consumer's in [`Consumer::park`]: either the producer sees `parked`
    /// or the consumer sees what was pushed (or `coming`) before it sleeps.
    fn wake(&self) {
        fence(Ordering::SeqCst);
        if self.parked.load(Ordering::Relaxed)
            && self.parked.swap(false, Ordering::Relaxed)
            && let Some(t) = self.consumer.get()
        {
            t.unpark();
        }
    }
}

/// How [`Consumer::pop_batch`] waits for a batch.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct Handover {
    /// The spin window, nanoseconds: woken when the producer starts a
    /// batch's transfer, the consumer polls the ring for at most this long
    /// for the batch, then parks until it is pushed. 0: it parks until the
    /// push, and the producer does not wake it early.
    pub spin_ns: u64,
}

/// The acquire side of the ring. Not `Clone`: one producer.
pub struct Producer {
    shared: Arc<RingShared>,
    next_seq: u64,
    /// Wake the consumer at the start of a batch ([`Handover`] spin window).
    early_wake: bool,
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
        consumer: OnceLock::new(),
        parked: AtomicBool::new(false),
        coming: AtomicBool::new(false),
    });
    (
        Producer {
            shared: shared.clone(),
            next_seq: 0,
            early_wake: false,
        },
        Consumer {
            shared,
            expect_seq: 0,
        },
    )
}

impl Producer {
    /// Pushes a sample; returns true when the oldest one was dropped to make
    /// room. Does not wake the consumer: [`Producer::batch_end`] does, once
    /// per batch.
    pub fn push(&mut self, s: Stamped) -> bool {
        let seq = self.next_seq;
        self.next_seq += 1;
        let dropped = self.shared.q.force_push(Slot { seq, s }).is_some();
        if dropped {
            self.shared.dropped.fetch_add(1, Ordering::Relaxed);
        }
        dropped
    }

    /// Samples dropped so far because the consumer fell behind.
    pub fn dropped(&self) -> u64 {
        self.shared.dropped.load(Ordering::Relaxed)
    }

    /// Wake the consumer when a batch's transfer starts too (set from the
    /// consumer's [`Handover`]: only a consumer that spins profits).
    pub fn set_early_wake(&mut self, on: bool) {
        self.early_wake = on;
    }

    /// A batch's transfer starts: with early wake-up on, the consumer is
    /// woken now, so that its wake-up overlaps the transfer.
    pub fn batch_start(&mut self) {
        if self.early_wake {
            self.shared.coming.store(true, Ordering::Relaxed);
            self.shared.wake();
        }
    }

    /// The batch (any number of samples, none included) is pushed: wakes
    /// the consumer if it is parked.
    pub fn batch_end(&mut self) {
        self.shared.coming.store(false, Ordering::Relaxed);
        self.shared.wake();
    }
}

impl Drop for Producer {
    fn drop(&mut self) {
        self.batch_end();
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

    /// Like [`Consumer::pop`], but waits up to `timeout` for a batch (no
    /// spin window).
    pub fn pop_timeout(&mut self, timeout: Duration) -> Option<Stamped> {
        self.pop_batch(Handover::default(), timeout)
    }

    /// Like [`Consumer::pop`], but waits up to `timeout` for a batch, the
    /// way [`Handover`] says: parked until the producer starts or ends a
    /// batch; with a spin window, polling the ring from the start of the
    /// batch's transfer for at most `spin_ns`, then parked until the push.
    /// Returns `None` after `timeout` (or earlier, on a spurious wake-up).
    pub fn pop_batch(&mut self, handover: Handover, timeout: Duration) -> Option<Stamped> {
        if let Some(s) = self.pop() {
            return Some(s);
        }
        let started = Instant::now();
        let spin = Duration::from_nanos(handover.spin_ns);
        // Once a window has run out, wait for the push (the transfer is
        // slow, stalled or failing): no second window for the same batch.
        let mut window_used = false;
        loop {
            if !spin.is_zero() && !window_used && self.shared.coming.load(Ordering::Relaxed) {
                window_used = true;
                let until = Instant::now() + spin;
                while self.shared.coming.load(Ordering::Relaxed) && Instant::now() < until {
                    if let Some(s) = self.pop() {
                        return Some(s);
                    }
                    // Yield rather than spin flat out: on a busy machine the
                    // acquisition thread may need this CPU.
                    std::thread::yield_now();
                }
                if let Some(s) = self.pop() {
                    return Some(s);
                }
            }
            let left = timeout.checked_sub(started.elapsed())?;
            if left.is_zero() {
                return None;
            }
            let watch_coming = !spin.is_zero() && !window_used;
            self.park(left, watch_coming);
            if let Some(s) = self.pop() {
                return Some(s);
            }
            if started.elapsed() >= timeout {
                return None;
            }
        }
    }

    /// Parks for at most `timeout` unless a sample is in the ring (or,
    /// with `watch_coming`, a batch has started). The SeqCst fence pairs
    /// with the producer's in `RingShared::wake`.
    fn park(&mut self, timeout: Duration, watch_coming: bool) {
        let me = std::thread::current();
        let registered = self.shared.consumer.get_or_init(|| me.clone());
        if registered.id() != me.id() {
            // The consumer moved to another thread after its first wait:
            // the producer unparks the first one, so poll here instead.
            std::thread::sleep(timeout.min(Duration::from_millis(1)));
            return;
        }
        self.shared.parked.store(true, Ordering::Relaxed);
        fence(Ordering::SeqCst);
        let ready = !self.shared.q.is_empty()
            || (watch_coming && self.shared.coming.load(Ordering::Relaxed));
        if !ready {
            std::thread::park_timeout(timeout);
        }
        self.shared.parked.store(false, Ordering::Relaxed);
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

    fn batch_start(&mut self) {
        Producer::batch_start(self)
    }

    fn batch_end(&mut self) {
        Producer::batch_end(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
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
    fn pop_batch_takes_batches_woken_early_late_or_not_at_all() {
        let spin = Handover { spin_ns: 200_000 };
        let (mut p, mut c) = ring(64);
        p.set_early_wake(true);
        let h = std::thread::spawn(move || {
            // Woken at the start: the consumer polls until the push.
            std::thread::sleep(Duration::from_millis(5));
            p.batch_start();
            p.push(st(1, 1));
            p.batch_end();
            // A transfer longer than the window: the consumer polls, then
            // parks, and the end of the batch unparks it.
            std::thread::sleep(Duration::from_millis(5));
            p.batch_start();
            std::thread::sleep(Duration::from_millis(5));
            p.push(st(2, 2));
            p.batch_end();
            // No start announced: parked until the end.
            std::thread::sleep(Duration::from_millis(5));
            p.push(st(3, 3));
            p.batch_end();
            // A batch that brought nothing, then the producer goes.
            p.batch_start();
            p.batch_end();
        });
        for want in 1..=3 {
            let s = c
                .pop_batch(spin, Duration::from_secs(30))
                .unwrap_or_else(|| panic!("batch {want} not delivered"));
            assert_eq!(s.raw[0], want);
        }
        h.join().unwrap();
        // Nothing more comes: None once the timeout has passed.
        assert!(c.pop_batch(spin, Duration::from_millis(5)).is_none());
        assert!(c.pop_timeout(Duration::from_millis(5)).is_none());
    }

    #[test]
    fn no_wake_up_is_lost_between_the_threads() {
        // Every batch must arrive by its wake-up: a lost one would leave
        // the consumer parked until the 30 s timeout and fail the test.
        for spin_ns in [0, 50_000] {
            // Room for every sample: the consumer may be descheduled a while.
            let (mut p, mut c) = ring(8192);
            p.set_early_wake(spin_ns > 0);
            let batches = 2_000u64;
            let h = std::thread::spawn(move || {
                for i in 0..batches {
                    p.batch_start();
                    if i % 3 == 0 {
                        std::thread::yield_now();
                    }
                    p.push(st(i, 0));
                    p.push(st(i, 1));
                    p.batch_end();
                    if i % 7 == 0 {
                        std::thread::sleep(Duration::from_micros(50));
                    }
                }
            });
            let mut got = 0u64;
            while got < 2 * batches {
                let s = c
                    .pop_batch(Handover { spin_ns }, Duration::from_secs(30))
                    .unwrap_or_else(|| panic!("spin {spin_ns}: stuck after {got} samples"));
                assert_eq!(s.t_ns, got / 2);
                got += 1;
                while let Some(s) = c.pop() {
                    assert_eq!(s.t_ns, got / 2);
                    got += 1;
                }
            }
            h.join().unwrap();
            assert_eq!(c.dropped(), 0);
        }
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
                if i % 8 == 7 {
                    p.batch_end();
                }
            }
            p.batch_end();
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
