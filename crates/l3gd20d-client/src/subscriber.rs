//! The client's side: opens the daemon's services (never creates them),
//! receives headings and counts what it missed.

use std::time::{Duration, Instant};

use super::error::{Error, IpcContext};
use iceoryx2::identifiers::UniquePublisherId;
use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::prelude::*;
use iceoryx2::service::builder::event::EventOpenError;
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenError;

use super::message::{HeadingV1, StatusV2};
use super::services::{HEADING_SUBSCRIBER_BUFFER, PublishSettings, ServiceNames};

/// What one received sequence number says about the stream.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SequenceEvent {
    /// The first sample this subscriber saw.
    First,
    /// The expected next one.
    Next,
    /// `missed` samples were lost before this one (a slow subscriber whose
    /// buffer overflowed, or a failed publish).
    Gap { missed: u64 },
    /// A new publisher (the daemon restarted) or the sequence went backwards.
    Restart,
}

/// Follows sequence numbers and counts gaps; pure, so it is tested alone.
#[derive(Clone, Debug, Default)]
pub struct SequenceTracker {
    last: Option<u64>,
    gaps: u64,
    missed: u64,
    restarts: u64,
}

impl SequenceTracker {
    /// `new_origin` is true when the sample comes from another publisher than
    /// the previous one.
    pub fn observe(&mut self, sequence: u64, new_origin: bool) -> SequenceEvent {
        let event = match self.last {
            None => SequenceEvent::First,
            Some(last) if new_origin || sequence <= last => SequenceEvent::Restart,
            Some(last) if sequence == last + 1 => SequenceEvent::Next,
            Some(last) => SequenceEvent::Gap {
                missed: sequence - last - 1,
            },
        };
        match event {
            SequenceEvent::Gap { missed } => {
                self.gaps += 1;
                self.missed += missed;
            }
            SequenceEvent::Restart => self.restarts += 1,
            SequenceEvent::First | SequenceEvent::Next => {}
        }
        self.last = Some(sequence);
        event
    }

    /// Number of gaps seen.
    pub fn gaps(&self) -> u64 {
        self.gaps
    }

    /// Samples lost in all gaps together.
    pub fn missed(&self) -> u64 {
        self.missed
    }

    /// Publisher restarts seen.
    pub fn restarts(&self) -> u64 {
        self.restarts
    }
}

/// One received heading and what its sequence number says.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Received {
    pub heading: HeadingV1,
    pub event: SequenceEvent,
}

type PubSubService<T> =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>;
type EventService = iceoryx2::service::port_factory::event::PortFactory<ipc::Service>;

/// A heading (and status) subscriber. Like the publisher, create it in the
/// thread that uses it.
pub struct Subscriber {
    names: ServiceNames,
    heading_service: PubSubService<HeadingV1>,
    heading: iceoryx2::port::subscriber::Subscriber<ipc::Service, HeadingV1, ()>,
    _event_service: EventService,
    listener: Listener<ipc::Service>,
    status: Option<(
        PubSubService<StatusV2>,
        iceoryx2::port::subscriber::Subscriber<ipc::Service, StatusV2, ()>,
    )>,
    origin: Option<UniquePublisherId>,
    tracker: SequenceTracker,
    // Declared last: the ports and services above are dropped before it.
    node: Node<ipc::Service>,
}

impl Subscriber {
    /// Opens the services; `Ok(None)` while they do not exist (no daemon yet).
    pub fn try_open(settings: &PublishSettings) -> Result<Option<Subscriber>, Error> {
        let names = settings.names()?;
        let node = settings.node("l3gd20d-subscriber")?;
        let heading_service = match node
            .service_builder(&names.heading)
            .publish_subscribe::<HeadingV1>()
            .open()
        {
            Ok(s) => s,
            Err(
                PublishSubscribeOpenError::DoesNotExist
                | PublishSubscribeOpenError::IsMarkedForDestruction,
            ) => return Ok(None),
            Err(e) => {
                return Err(e).ipc(|| format!("cannot open {}", names.heading.as_str()));
            }
        };
        // The daemon creates the event service just after the pub/sub one.
        let event_service = match node.service_builder(&names.heading).event().open() {
            Ok(s) => s,
            Err(EventOpenError::DoesNotExist | EventOpenError::IsMarkedForDestruction) => {
                return Ok(None);
            }
            Err(e) => {
                return Err(e).ipc(|| format!("cannot open the event {}", names.heading.as_str()));
            }
        };
        let heading = heading_service
            .subscriber_builder()
            .buffer_size(HEADING_SUBSCRIBER_BUFFER)
            .create()
            .ipc(|| format!("cannot subscribe to {}", names.heading.as_str()))?;
        let listener = event_service
            .listener_builder()
            .create()
            .ipc(|| format!("cannot listen on {}", names.heading.as_str()))?;
        Ok(Some(Subscriber {
            names,
            heading_service,
            heading,
            _event_service: event_service,
            listener,
            status: None,
            origin: None,
            tracker: SequenceTracker::default(),
            node,
        }))
    }

    /// Opens the services; an error when they do not exist.
    pub fn open(settings: &PublishSettings) -> Result<Subscriber, Error> {
        Self::try_open(settings)?.ok_or_else(|| Error::NoDaemon(settings.service_prefix.clone()))
    }

    /// The next received heading, without waiting.
    pub fn try_receive(&mut self) -> Result<Option<Received>, Error> {
        let Some(sample) = self
            .heading
            .receive()
            .ipc(|| format!("cannot receive from {}", self.names.heading.as_str()))?
        else {
            return Ok(None);
        };
        let heading = *sample.payload();
        let origin = sample.origin();
        drop(sample);
        let new_origin = self.origin.is_some_and(|o| o != origin);
        self.origin = Some(origin);
        let event = self.tracker.observe(heading.sequence, new_origin);
        Ok(Some(Received { heading, event }))
    }

    /// Waits until the publisher notifies or `timeout` passes (a signal also
    /// ends the wait early). Samples may be there without a notification.
    pub fn wait(&self, timeout: Duration) -> Result<(), Error> {
        match self.listener.timed_wait(|_| {}, timeout) {
            Ok(_) | Err(ListenerWaitError::InterruptSignal) => Ok(()),
            Err(e) => {
                Err(e).ipc(|| format!("cannot wait on the event {}", self.names.heading.as_str()))
            }
        }
    }

    /// The next heading, waiting for it up to `timeout`; `None` on timeout.
    pub fn receive_timeout(&mut self, timeout: Duration) -> Result<Option<Received>, Error> {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(r) = self.try_receive()? {
                return Ok(Some(r));
            }
            let now = Instant::now();
            if now >= deadline {
                return Ok(None);
            }
            // Bounded slices: a notification sent before we listened is not
            // replayed, so poll the buffer again now and then.
            self.wait((deadline - now).min(Duration::from_millis(50)))?;
        }
    }

    /// Heading publishers connected now (0: the daemon is gone).
    pub fn publisher_count(&self) -> usize {
        self.heading_service.dynamic_config().number_of_publishers()
    }

    /// Removes what dead nodes (a daemon killed with SIGKILL) left behind, so
    /// that [`Subscriber::publisher_count`] no longer counts them. Returns the
    /// number of dead nodes removed.
    pub fn cleanup_dead_nodes(&self) -> u64 {
        self.node.try_cleanup_dead_nodes().cleanups
    }

    /// The sequence bookkeeping so far.
    pub fn tracker(&self) -> &SequenceTracker {
        &self.tracker
    }

    /// The newest status, waiting up to `timeout` for one (opens
    /// `{prefix}/status` on first use; history 1 gives the last one at once).
    pub fn latest_status(&mut self, timeout: Duration) -> Result<Option<StatusV2>, Error> {
        if self.status.is_none() {
            let service = self
                .node
                .service_builder(&self.names.status)
                .publish_subscribe::<StatusV2>()
                .open()
                .ipc(|| format!("cannot open {}", self.names.status.as_str()))?;
            let sub = service
                .subscriber_builder()
                .create()
                .ipc(|| format!("cannot subscribe to {}", self.names.status.as_str()))?;
            self.status = Some((service, sub));
        }
        let (_, sub) = self.status.as_ref().expect("opened above");
        let deadline = Instant::now() + timeout;
        loop {
            let mut latest = None;
            while let Some(s) = sub
                .receive()
                .ipc(|| format!("cannot receive from {}", self.names.status.as_str()))?
            {
                latest = Some(*s.payload());
            }
            if latest.is_some() || Instant::now() >= deadline {
                return Ok(latest);
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn consecutive_sequences_are_not_gaps() {
        let mut t = SequenceTracker::default();
        assert_eq!(t.observe(5, false), SequenceEvent::First);
        assert_eq!(t.observe(6, false), SequenceEvent::Next);
        assert_eq!(t.observe(7, false), SequenceEvent::Next);
        assert_eq!((t.gaps(), t.missed(), t.restarts()), (0, 0, 0));
    }

    #[test]
    fn gaps_are_counted_with_the_samples_they_lost() {
        let mut t = SequenceTracker::default();
        t.observe(0, false);
        assert_eq!(t.observe(4, false), SequenceEvent::Gap { missed: 3 });
        assert_eq!(t.observe(5, false), SequenceEvent::Next);
        assert_eq!(t.observe(7, false), SequenceEvent::Gap { missed: 1 });
        assert_eq!((t.gaps(), t.missed()), (2, 4));
    }

    #[test]
    fn backwards_sequence_or_new_publisher_is_a_restart() {
        let mut t = SequenceTracker::default();
        t.observe(100, false);
        assert_eq!(t.observe(0, false), SequenceEvent::Restart);
        assert_eq!(t.observe(1, false), SequenceEvent::Next);
        assert_eq!(t.observe(2, true), SequenceEvent::Restart);
        assert_eq!(t.observe(2, false), SequenceEvent::Restart);
        assert_eq!((t.restarts(), t.gaps()), (3, 0));
    }
}
