//! The L3GD20 / L3GD20H / L3G4200D driver over embedded-hal 1.0 `SpiDevice` or `I2c`.
