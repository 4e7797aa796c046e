//! The client side of the l3gd20d heading daemon: the payloads it publishes
//! over iceoryx2 ([`HeadingV1`], [`StatusV2`], the control messages), the
//! service names and quality of service ([`PublishSettings`]), a heading and
//! status [`Subscriber`] and a [`ControlClient`] (set heading, re-calibrate).
//!
//! This crate is the one definition of the wire contract
//! (docs/architecture.md section 4): the daemon (`l3gd20d`) publishes with
//! these types, and `l3gd20d echo`, the C library `libl3gd20d`
//! (crates/l3gd20d-c) and the daemon's tests subscribe with them. Its only
//! heavy dependency is iceoryx2.
//!
//! ```no_run
//! use std::time::Duration;
//! use l3gd20d_client::{ControlClient, ControlRequest, PublishSettings, Subscriber};
//!
//! # fn main() -> Result<(), l3gd20d_client::Error> {
//! let settings = PublishSettings::with_prefix("l3gd20d");
//! let mut sub = Subscriber::open(&settings)?;
//! if let Some(r) = sub.receive_timeout(Duration::from_secs(1))? {
//!     println!("seq {} heading {:.2} rad ({:?})", r.heading.sequence, r.heading.heading_rad, r.event);
//! }
//! let control = ControlClient::open(&settings)?;
//! let answer = control.request(ControlRequest::SetHeading { heading_rad: 0.0 }, Duration::from_secs(2))?;
//! println!("{}", answer.code.as_str());
//! # Ok(()) }
//! ```
//!
//! iceoryx2's ports are not `Send`: open a [`Subscriber`] or a
//! [`ControlClient`] in the thread that uses it.

pub mod control;
pub mod error;
pub mod message;
pub mod services;
pub mod subscriber;

pub use control::{ControlClient, ControlRequest, ControlResponse};
pub use error::Error;
pub use message::{
    CalibrationState, ControlCode, ControlRequestV1, ControlResponseV2, DaemonState,
    DegradedReasons, Flags, HeadingV1, MotionState, StatusV2,
};
pub use services::PublishSettings;
pub use subscriber::{Received, SequenceEvent, SequenceTracker, Subscriber};
