//! iceoryx2 services (docs/architecture.md section 4): `{prefix}/heading` pub/sub of
//! [`HeadingV1`] plus an event service of the same name that wakes
//! subscribers, `{prefix}/status` pub/sub of [`StatusV2`] (1 Hz), and
//! `{prefix}/control` request-response ([`ControlRequestV1`] ->
//! [`ControlResponseV2`]).
//!
//! The daemon creates the services with [`Publisher`]; clients only open them
//! ([`Subscriber`], [`ControlClient`], `l3gd20d echo`, the C library, the
//! Python client). The payloads, the settings, the subscriber and the control
//! client are the client crate's ([`l3gd20d_client`], crates/l3gd20d-client),
//! re-exported here: the wire contract has one definition.
//! Both build their iceoryx2 configuration from [`PublishSettings`] in code.
//! Quality of service ([`services`]): heading history 1 (a late joiner gets
//! the last sample at once), 128 samples per subscriber (a 100 ms stall at
//! 760 Hz is 76), safe overflow (a slow subscriber loses its oldest samples,
//! the daemon never waits), 16 subscribers.
//!
//! The daemon's correction thread, in outline (ports are not `Send`: build
//! the publisher in the thread that uses it):
//!
//! ```no_run
//! use l3gd20d::publish::{ControlRequest, ControlResponse, PublishSettings, Publisher, StatusV2};
//! # fn batches() -> Vec<Vec<(l3gd20d::HeadingOutput, u64)>> { vec![] }
//! # fn main() -> anyhow::Result<()> {
//! let settings = PublishSettings::with_prefix("l3gd20d");
//! let mut publisher = Publisher::new(&settings)?;
//! let mut status = StatusV2::default();
//! for batch in batches() {
//!     for (out, timestamp_ns) in &batch {
//!         publisher.publish(out, *timestamp_ns)?;
//!     }
//!     publisher.notify()?; // one wake-up per batch
//!     publisher.poll_control(|request| match request {
//!         ControlRequest::SetHeading { heading_rad: _ } => ControlResponse::ok(status),
//!         ControlRequest::Recalibrate => ControlResponse::ok(status),
//!         ControlRequest::GetStatus => ControlResponse::ok(status),
//!     })?;
//!     status.heading_sequence = publisher.next_sequence().saturating_sub(1);
//!     publisher.publish_status(&status)?; // at 1 Hz in the daemon
//! }
//! # Ok(()) }
//! ```

pub mod publisher;
pub mod status_text;
pub mod text;

pub use l3gd20d_client::{control, error, message, services, subscriber};

pub use l3gd20d_client::Error as PublishError;
pub use l3gd20d_client::{
    CalibrationState, ControlClient, ControlCode, ControlRequest, ControlRequestV1,
    ControlResponse, ControlResponseV2, DaemonState, DegradedReasons, HeadingV1, PublishSettings,
    Received, SequenceEvent, SequenceTracker, StatusV2, Subscriber,
};
pub use publisher::{Publisher, heading_v1};
