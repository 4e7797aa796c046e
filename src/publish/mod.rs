//! iceoryx2 services (DESIGN.md section 4): `{prefix}/heading` pub/sub of
//! [`HeadingV1`] plus an event service of the same name that wakes
//! subscribers, `{prefix}/status` pub/sub of [`StatusV1`] (1 Hz), and
//! `{prefix}/control` request-response ([`ControlRequestV1`] ->
//! [`ControlResponseV1`]).
//!
//! The daemon creates the services with [`Publisher`]; clients only open them
//! ([`Subscriber`], [`ControlClient`], `l3gd20d echo`, the Python client).
//! Both build their iceoryx2 configuration from [`PublishSettings`] in code.
//! Quality of service ([`services`]): heading history 1 (a late joiner gets
//! the last sample at once), 128 samples per subscriber (a 100 ms stall at
//! 760 Hz is 76), safe overflow (a slow subscriber loses its oldest samples,
//! the daemon never waits), 16 subscribers.

pub mod control;
pub mod echo;
pub mod message;
pub mod publisher;
pub mod services;
pub mod subscriber;

pub use control::{ControlClient, ControlRequest, ControlResponse};
pub use message::{
    CalibrationState, ControlCode, ControlRequestV1, ControlResponseV1, DaemonState, HeadingV1,
    StatusV1,
};
pub use publisher::Publisher;
pub use services::PublishSettings;
pub use subscriber::{Received, SequenceEvent, SequenceTracker, Subscriber};
