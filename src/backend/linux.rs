//! Linux backends via linux-embedded-hal: `SpidevDevice` (mode 3, 8 bits,
//! default 8 MHz, at most 10 MHz, the L3GD20's limit) and `I2cdev`, plus the
//! data-ready GPIO line (gpio-cdev) that acquisition can wait on.
//!
//! Every failure names the device path and the OS error, in the form
//! `/dev/spidev0.0: No such file or directory (os error 2)`; the daemon
//! reports a [`DeviceError`] as a usage error (exit 2), since it almost always
//! means a wrong path, missing permissions or a wrong device in the config.

use std::io;
use std::os::fd::AsRawFd;
use std::path::{Path, PathBuf};

use gpio_cdev::{EventRequestFlags, LineEventHandle, LineRequestFlags};
use linux_embedded_hal::spidev::{SpiModeFlags, SpidevOptions};
use linux_embedded_hal::{I2cdev, SpidevDevice};

/// The SPI clock the daemon uses unless configured otherwise.
pub const DEFAULT_SPI_SPEED_HZ: u32 = 8_000_000;
/// The L3GD20's maximum SPI clock (datasheet table 7, f_c(SPC)).
pub const MAX_SPI_SPEED_HZ: u32 = 10_000_000;

/// A device that could not be opened or set up.
#[derive(Debug, thiserror::Error)]
pub enum DeviceError {
    /// `open` failed (missing device, permission denied, ...).
    #[error("{}: {err}", path.display())]
    Open { path: PathBuf, err: io::Error },
    /// The device opened but refused its settings (for example, the path is
    /// not a spidev or i2c-dev node).
    #[error("{}: cannot set {what}: {err}", path.display())]
    Configure {
        path: PathBuf,
        what: String,
        err: io::Error,
    },
    /// A parameter we refuse before touching the device.
    #[error("{}: {reason}", path.display())]
    Invalid { path: PathBuf, reason: String },
}

impl DeviceError {
    pub fn path(&self) -> &Path {
        match self {
            DeviceError::Open { path, .. }
            | DeviceError::Configure { path, .. }
            | DeviceError::Invalid { path, .. } => path,
        }
    }

    /// The OS error, when there is one.
    pub fn os_error(&self) -> Option<&io::Error> {
        match self {
            DeviceError::Open { err, .. } | DeviceError::Configure { err, .. } => Some(err),
            DeviceError::Invalid { .. } => None,
        }
    }
}

/// Opens a spidev node and sets SPI mode 3 (CPOL = CPHA = 1, as the L3GD20
/// requires), 8 bits per word, MSB first and `speed_hz` (1 Hz..=10 MHz).
pub fn open_spi(path: &Path, speed_hz: u32) -> Result<SpidevDevice, DeviceError> {
    if speed_hz == 0 || speed_hz > MAX_SPI_SPEED_HZ {
        return Err(DeviceError::Invalid {
            path: path.to_owned(),
            reason: format!(
                "spi speed {speed_hz} Hz out of range 1..={MAX_SPI_SPEED_HZ} Hz (the L3GD20's limit)"
            ),
        });
    }
    let mut dev = SpidevDevice::open(path).map_err(|e| DeviceError::Open {
        path: path.to_owned(),
        err: clone_io(e.inner()),
    })?;
    let opts = SpidevOptions::new()
        .bits_per_word(8)
        .max_speed_hz(speed_hz)
        .lsb_first(false)
        .mode(SpiModeFlags::SPI_MODE_3)
        .build();
    dev.configure(&opts).map_err(|err| DeviceError::Configure {
        path: path.to_owned(),
        what: format!("spi mode 3, 8 bits, {speed_hz} Hz"),
        err,
    })?;
    Ok(dev)
}

/// Opens an i2c-dev bus for a 7-bit address (0x6B or 0x6A for the L3GD20).
/// The address itself is selected per transfer; opening checks that the path
/// is an i2c-dev node.
pub fn open_i2c(path: &Path, addr: u8) -> Result<I2cdev, DeviceError> {
    if addr > 0x7F {
        return Err(DeviceError::Invalid {
            path: path.to_owned(),
            reason: format!("i2c address 0x{addr:02x} is not a 7-bit address"),
        });
    }
    // I2cdev::new opens the file and issues I2C_SLAVE, so both a missing
    // file and a file that is not an i2c-dev node fail here. Tell them apart
    // by trying the plain open first.
    if let Err(err) = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .open(path)
    {
        return Err(DeviceError::Open {
            path: path.to_owned(),
            err,
        });
    }
    I2cdev::new(path).map_err(|e| DeviceError::Configure {
        path: path.to_owned(),
        what: "i2c slave address".to_owned(),
        err: e.into(),
    })
}

/// The data-ready / watermark interrupt line (INT2 wired to a GPIO), as a
/// rising-edge event stream with a timeout.
pub struct DrdyLine {
    handle: LineEventHandle,
    path: PathBuf,
    line: u32,
}

impl std::fmt::Debug for DrdyLine {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DrdyLine")
            .field("path", &self.path)
            .field("line", &self.line)
            .finish()
    }
}

/// Requests `line` of the GPIO chip at `chip_path` (e.g. `/dev/gpiochip0`)
/// as an input with rising-edge events.
pub fn open_drdy_line(chip_path: &Path, line: u32) -> Result<DrdyLine, DeviceError> {
    let gpio_err = |what: &str, e: gpio_cdev::Error| DeviceError::Configure {
        path: chip_path.to_owned(),
        what: what.to_owned(),
        err: io::Error::other(e.to_string()),
    };
    if let Err(err) = std::fs::File::open(chip_path) {
        return Err(DeviceError::Open {
            path: chip_path.to_owned(),
            err,
        });
    }
    let mut chip = gpio_cdev::Chip::new(chip_path).map_err(|e| gpio_err("gpio chip", e))?;
    let l = chip
        .get_line(line)
        .map_err(|e| gpio_err(&format!("gpio line {line}"), e))?;
    let handle = l
        .events(
            LineRequestFlags::INPUT,
            EventRequestFlags::RISING_EDGE,
            "l3gd20d-drdy",
        )
        .map_err(|e| gpio_err(&format!("rising-edge events on gpio line {line}"), e))?;
    Ok(DrdyLine {
        handle,
        path: chip_path.to_owned(),
        line,
    })
}

impl DrdyLine {
    /// Waits up to `timeout_ms` for a rising edge. `Ok(true)`: an edge came
    /// (and was consumed); `Ok(false)`: the timeout passed.
    pub fn wait(&mut self, timeout_ms: i32) -> io::Result<bool> {
        let mut pfd = libc::pollfd {
            fd: self.handle.as_raw_fd(),
            events: libc::POLLIN,
            revents: 0,
        };
        // SAFETY: one pollfd we own, nfds = 1.
        let rc = unsafe { libc::poll(&mut pfd, 1, timeout_ms) };
        if rc < 0 {
            let e = io::Error::last_os_error();
            return if e.kind() == io::ErrorKind::Interrupted {
                Ok(false)
            } else {
                Err(e)
            };
        }
        if rc == 0 {
            return Ok(false);
        }
        self.handle
            .get_event()
            .map(|_| true)
            .map_err(|e| io::Error::other(e.to_string()))
    }
}

/// io::Error is not Clone; keep the OS code when there is one.
fn clone_io(e: &io::Error) -> io::Error {
    match e.raw_os_error() {
        Some(code) => io::Error::from_raw_os_error(code),
        None => io::Error::new(e.kind(), e.to_string()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn err<T>(r: Result<T, DeviceError>) -> DeviceError {
        match r {
            Ok(_) => panic!("expected an error"),
            Err(e) => e,
        }
    }

    #[test]
    fn missing_spidev_names_path_and_os_error() {
        let e = err(open_spi(Path::new("/dev/spidev9.9"), DEFAULT_SPI_SPEED_HZ));
        assert_eq!(
            e.to_string(),
            "/dev/spidev9.9: No such file or directory (os error 2)"
        );
    }

    #[test]
    fn missing_i2c_bus_names_path_and_os_error() {
        let e = err(open_i2c(Path::new("/dev/i2c-99"), 0x6B));
        assert_eq!(
            e.to_string(),
            "/dev/i2c-99: No such file or directory (os error 2)"
        );
    }

    #[test]
    fn regular_file_is_not_a_spidev() {
        let f = tempfile::NamedTempFile::new().unwrap();
        let e = err(open_spi(f.path(), DEFAULT_SPI_SPEED_HZ));
        let msg = e.to_string();
        assert!(
            msg.starts_with(&format!("{}: cannot set spi mode 3", f.path().display())),
            "{msg}"
        );
        assert!(msg.contains("Inappropriate ioctl for device"), "{msg}");
    }

    #[test]
    fn regular_file_is_not_an_i2c_bus() {
        let f = tempfile::NamedTempFile::new().unwrap();
        let e = err(open_i2c(f.path(), 0x6A));
        let msg = e.to_string();
        assert!(msg.starts_with(&f.path().display().to_string()), "{msg}");
        assert!(msg.contains("Inappropriate ioctl for device"), "{msg}");
    }

    #[test]
    fn spi_speed_above_ten_megahertz_is_refused() {
        let e = err(open_spi(Path::new("/dev/spidev0.0"), 12_000_000));
        assert!(e.to_string().contains("12000000 Hz out of range"), "{e}");
        assert!(e.os_error().is_none());
    }

    #[test]
    fn eight_bit_i2c_address_is_refused() {
        let e = err(open_i2c(Path::new("/dev/i2c-1"), 0xD6));
        assert!(e.to_string().contains("0xd6"), "{e}");
    }

    #[test]
    fn missing_gpio_chip_names_path() {
        let e = err(open_drdy_line(Path::new("/dev/gpiochip99"), 4));
        assert_eq!(
            e.to_string(),
            "/dev/gpiochip99: No such file or directory (os error 2)"
        );
    }
}
