//! Linux backends via linux-embedded-hal: `SpidevDevice` (mode 3) and `I2cdev`.
