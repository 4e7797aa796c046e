//! `l3gd20d calibrate`: written by the calibration rework; until it lands,
//! the command as it is today.

pub use crate::pipeline::calibrate::{CalibrateArgs, cmd_calibrate as run};
