//! l3gd20d: an ST L3GD20 gyroscope heading daemon for indoor wheeled robots.
//!
//! Data flow (docs/architecture.md section 1):
//!
//! ```text
//! device (spidev | i2c-dev | mock) -> driver -> acquire thread -> SPSC ring
//!     -> correction thread (pipeline, pure) -> publish (iceoryx2)
//! recording (replay) ----------------------------^
//! ```
//!
//! Module rooms follow that flow: the driver, a `no_std` crate of its own
//! ([`l3gd20`], in `crates/l3gd20`), knows the chip and nothing of Linux;
//! [`backend`] provides the buses (Linux and the register-level mock
//! device); [`acquire`] drains the FIFO and stamps samples; [`pipeline`] turns
//! samples into a corrected heading with no I/O and no clock; [`publish`]
//! carries it over iceoryx2; [`daemon`] wires the threads; [`replay`] and
//! [`evaluate`] drive the pipeline from a [`recording`], [`calib`] fits a
//! unit's calibration from recordings; [`config`], [`sim`]
//! and [`logging`] are the edges; [`cmd`] is the command line, the only
//! module that knows flags, exit codes and the terminal, and nothing below
//! it imports it. The rooms and the arrows between them are
//! docs/architecture.md section 7.

pub mod acquire;
pub mod atomic;
pub mod backend;
pub mod bounded;
pub mod calib;
pub mod clock;
pub mod cmd;
pub mod config;
pub mod daemon;
pub mod evaluate;
pub mod logging;
pub mod pipeline;
pub mod publish;
pub mod recording;
pub mod replay;
pub mod sample;
pub mod shutdown;
pub mod signal;
pub mod sim;
pub mod state;

pub use sample::{HeadingOutput, MotionState, Sample};
