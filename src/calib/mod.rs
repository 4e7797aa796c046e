//! Calibration: fit a unit's calibration from recordings with a known
//! heading (`truth_heading_deg`) or a known net rotation
//! (`# expected_net_rotation_deg=`). No command line and no I/O here but the
//! calibration file's own ([`file`](mod@file)); `l3gd20d calibrate` is
//! `crate::cmd::calibrate`.
//!
//! Each recording is segmented (`segment`): its start-up window (the still
//! start, at most `startup_s`) gives the zero-rate offsets, and motion is
//! told from stillness the way the heading will be computed: by default by
//! the pipeline itself, replayed with calibration off (its motion state and
//! vibration); [`Classifier::Paper`] uses the paper's test (|w| <
//! 0.15/sqrt(Ts) on all axes) instead. Then ([`fit()`]):
//!
//! - tilt (a_xz, a_yz): least-squares slope of each silent axis on w_z over
//!   the motion samples;
//! - z scale and motion bias: the motion time is cut into chunks (`chunk`:
//!   about 1 s, ended at every still period); each chunk's heading error
//!   `sum(yaw dt) - (truth change)` (trapezoid sum; yaw the projection of the
//!   rates onto the vertical that the tilt gives, as the pipeline takes it)
//!   is one row of the weighted least-squares model (`lsq`)
//!   `(scale_z - 1) * truth_change + k0 * T + k_vibration * sum(vibr dt) +
//!   k_temperature * sum(temp dt)`, weight 1/T (angle random walk grows
//!   with T). A file with only a net rotation gives one row for its whole
//!   motion.
//!
//! The still samples after start-up give the zero-rate change with
//! temperature (`bias_tempco`), which is taken out of the motion rows first.
//!
//! The motion bias is relative to the start-up mean, the way the paper's `k`
//! is: in motion the pipeline subtracts `k0 + k_vibration*vibr +
//! k_temperature*temp` on top of the start-up offset. Standard errors count
//! what the plain residual formula misses: the rows of one recording are
//! correlated (a Newey-West sandwich within each recording) and each
//! recording's start-up mean has its own error, common to all its rows.
//! k0 is refined by replaying the pipeline (`refine`). Nothing is shrunk
//! towards 0: a parameter the recordings cannot determine is refused
//! ([`CalibError`]) naming it, unless it is optional (vibration,
//! temperature terms), which is then left at 0 and said.

mod chunk;
mod error;
pub mod file;
mod fit;
mod input;
mod lsq;
mod refine;
mod report;
mod segment;
#[cfg(test)]
mod testing;

pub use error::CalibError;
pub use fit::fit;
pub use input::{Classifier, FitInput, FitOptions, Fixed};
pub use report::{Estimate, Fitted, Report};
