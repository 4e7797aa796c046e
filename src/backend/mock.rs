//! A register-level L3GD20 emulator implementing embedded-hal `SpiDevice` and `I2c`.
