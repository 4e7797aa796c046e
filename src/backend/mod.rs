//! Device backends: the Linux buses (spidev, i2c-dev) and the register-level
//! mock device. All of them implement embedded-hal 1.0 `SpiDevice` / `I2c`, so
//! the driver runs on them unchanged.

pub mod linux;
pub mod mock;
