//! A `no_std` driver for the ST L3GD20 three-axis gyroscope (and the
//! register-compatible L3GD20H and L3G4200D) over embedded-hal 1.0
//! `SpiDevice` or `I2c`.
//!
//! It knows the chip and nothing of the platform: [`L3gd20`] is generic over
//! an [`Interface`] ([`SpiInterface`] or [`I2cInterface`]). Control registers
//! are shadowed, so changing a setting is a read-modify-write of the shadow
//! and one bus write, never a bus read.
//!
//! ```no_run
//! # fn demo<SPI: embedded_hal::spi::SpiDevice>(spi: SPI) -> Result<(), l3gd20::Error<SPI::Error>> {
//! use l3gd20::{FIFO_DEPTH, L3gd20, Settings};
//!
//! let mut gyro = L3gd20::new_with_spi(spi);
//! let chip = gyro.probe()?;
//! gyro.configure(&Settings::default())?;
//! let mut samples = [[0i16; 3]; FIFO_DEPTH];
//! let batch = gyro.read_fifo(&mut samples)?;
//! let dps = gyro.settings().unwrap().full_scale.sensitivity_dps();
//! for raw in &samples[..batch.count] {
//!     let _z_dps = f64::from(raw[2]) * dps;
//! }
//! # let _ = chip;
//! # Ok(())
//! # }
//! ```
//!
//! The layout: [`types`] holds the value types (chips, settings, decoded
//! status, the error), [`interface`] the bus, [`register`] the register map
//! with the datasheet's names, and the driver's methods are on [`L3gd20`].
//!
//! FIFO facts the driver depends on (datasheet section 4.2 / 7.15-7.16, and
//! application note AN4505 section 5):
//! - the FIFO is enabled with CTRL_REG5.FIFO_EN and its mode set in
//!   FIFO_CTRL_REG.FM; switching to bypass mode empties it, which is how it is
//!   reset before entering stream mode;
//! - FIFO_SRC_REG.FSS counts unread samples; EMPTY means none. FSS has only
//!   five bits, so a full FIFO (32 samples, OVRN set) cannot be told apart by
//!   FSS alone: the driver takes OVRN as "32 stored" (see [`FifoStatus`]);
//! - with the FIFO enabled, a burst read from OUT_X_L auto-increments to
//!   OUT_Z_H and wraps back to OUT_X_L, each wrap popping the next sample, so
//!   `level` samples are one read of `6 * level` bytes.

#![no_std]

mod device_impl;
pub mod interface;
pub mod register;
pub mod types;

pub use device_impl::L3gd20;
pub use interface::{I2cInterface, Interface, SlaveAddr, SpiInterface};
pub use register::FIFO_DEPTH;
pub use types::{
    Chip, Error, FifoBatch, FifoMode, FifoStatus, FullScale, OdrCode, Settings, Status,
    decode_fifo, decode_sample,
};
