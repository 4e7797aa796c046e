//! Opening the configured device (spidev, i2c-dev or the mock robot) and
//! turning it into a running acquisition loop, behind one object-safe trait so
//! the daemon does not care which bus it drives.

use std::fmt::Debug;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use crate::acquire::{Acquirer, AcquirerSettings, Counters, Producer, WakeupSource};
use crate::backend::linux;
use crate::backend::mock::{Faults, MockConfig, MockHandle, MockL3gd20};
use crate::clock::MonotonicClock;
use crate::config::{Bus, Config};
use crate::pipeline::DeviceInfo;
use crate::sim::{ProfileKind, SimSource, SimSpec};
use l3gd20::{Chip, FullScale, Interface, L3gd20, OdrCode, SlaveAddr};

/// Why the gyro could not be opened, probed or kept running.
#[derive(Debug, thiserror::Error)]
pub enum GyroError {
    /// A `[device]` setting the chip cannot take; the text names the key.
    #[error("{0}")]
    Setting(String),
    /// The device node could not be opened or set up.
    #[error(transparent)]
    Open(#[from] linux::DeviceError),
    /// WHO_AM_I names no supported chip.
    #[error("WHO_AM_I read {0:#04x}: not an L3GD20 (0xd4), L3GD20H (0xd7) or L3G4200D (0xd3)")]
    WrongDeviceId(u8),
    /// The bus did not answer the probe.
    #[error("cannot probe the gyro: {0}")]
    Probe(String),
    /// The data-ready line could not be opened.
    #[error("{0}")]
    Wakeup(linux::DeviceError),
    /// The acquisition loop ended on a fatal error.
    #[error("acquisition stopped: {0}")]
    Stopped(String),
}

impl GyroError {
    /// True when the configuration or the hardware found is wrong (a bad
    /// setting, a missing device, a chip that is not an L3GD20), not a
    /// failure that a restart may cure.
    pub fn is_bad_input(&self) -> bool {
        matches!(
            self,
            GyroError::Setting(_) | GyroError::Open(_) | GyroError::WrongDeviceId(_)
        )
    }
}

/// An acquisition loop over some bus, ready to move into its thread.
pub trait AcquireLoop: Send {
    /// Probes and configures the chip.
    fn init(&mut self) -> Result<Chip, GyroError>;
    /// Runs until `stop` is set (retrying bus errors itself).
    fn run(
        &mut self,
        stop: &AtomicBool,
        sink: &mut Producer,
        wakeup: WakeupSource,
    ) -> Result<(), GyroError>;
    fn counters(&self) -> Arc<Counters>;
}

impl<IFACE> AcquireLoop for Acquirer<IFACE, MonotonicClock>
where
    IFACE: Interface + Send,
    IFACE::Error: Debug,
{
    fn init(&mut self) -> Result<Chip, GyroError> {
        Acquirer::init(self).map_err(probe_error)
    }

    fn run(
        &mut self,
        stop: &AtomicBool,
        sink: &mut Producer,
        wakeup: WakeupSource,
    ) -> Result<(), GyroError> {
        let mut wakeup = wakeup.open().map_err(GyroError::Wakeup)?;
        Acquirer::run(self, stop, sink, &mut wakeup).map_err(|e| GyroError::Stopped(e.to_string()))
    }

    fn counters(&self) -> Arc<Counters> {
        Acquirer::counters(self).clone()
    }
}

/// A wrong WHO_AM_I at start is bad input (naming the value); a bus that
/// does not answer is a failure (systemd restarts us).
fn probe_error<E: Debug>(e: l3gd20::Error<E>) -> GyroError {
    match e {
        l3gd20::Error::WrongDeviceId(v) => GyroError::WrongDeviceId(v),
        other => GyroError::Probe(other.to_string()),
    }
}

/// What the daemon opened.
pub struct OpenedDevice {
    pub acquire: Box<dyn AcquireLoop>,
    /// Where it is, for messages ("/dev/spidev0.0", "mock:room").
    pub name: String,
    pub device_info: DeviceInfo,
    pub wakeup: WakeupSource,
    /// Fault injection into the mock device, when it is one.
    pub mock: Option<MockHandle>,
}

/// The chip settings the config asks for. The ODR table is the L3GD20's for
/// 95/190/380/760 and the L3GD20H's for 100/200/400/800.
pub fn chip_settings(cfg: &Config) -> Result<l3gd20::Settings, GyroError> {
    let d = &cfg.device;
    let odr = odr_code(d.odr_hz).ok_or_else(|| {
        GyroError::Setting(format!(
            "device.odr_hz: {} is not an ODR of the L3GD20 or L3GD20H",
            d.odr_hz
        ))
    })?;
    let full_scale = FullScale::from_dps(d.full_scale_dps).ok_or_else(|| {
        GyroError::Setting(format!(
            "device.full_scale_dps: {} is not 250, 500 or 2000",
            d.full_scale_dps
        ))
    })?;
    Ok(l3gd20::Settings {
        odr,
        bandwidth: d.bandwidth,
        full_scale,
        fifo_watermark: d.fifo_watermark,
        int2_data_ready: false,
        int2_watermark: d.drdy_gpio.is_some(),
        ..l3gd20::Settings::default()
    })
}

fn nominal_odr(settings: &l3gd20::Settings, cfg: &Config) -> f64 {
    // The table the configured rate came from decides the nominal rate.
    let l3gd20 = Chip::L3gd20.odr_hz(settings.odr);
    if (l3gd20 - f64::from(cfg.device.odr_hz)).abs() < 0.5 {
        l3gd20
    } else {
        Chip::L3gd20h.odr_hz(settings.odr)
    }
}

/// Opens the configured device. `mock_seed` seeds the simulated robot.
pub fn open(cfg: &Config, mock_seed: u64) -> Result<OpenedDevice, GyroError> {
    let settings = chip_settings(cfg)?;
    let acfg = AcquirerSettings {
        chip: settings,
        ..AcquirerSettings::default()
    };
    let device_info = DeviceInfo {
        sensitivity_dps: settings.full_scale.sensitivity_dps(),
        odr_hz: nominal_odr(&settings, cfg),
    };
    let wakeup = match &cfg.device.drdy_gpio {
        Some(g) => WakeupSource::Gpio {
            chip: g.chip.clone(),
            line: g.line,
        },
        None => WakeupSource::Poll,
    };
    if cfg.device.bus != Bus::Mock && !cfg.device.mock_faults.is_empty() {
        tracing::warn!("device.mock_faults: ignored, the device is not the mock");
    }
    let path = || -> PathBuf { cfg.device.effective_path().unwrap_or_default() };
    let (acquire, name, mock): (Box<dyn AcquireLoop>, String, Option<MockHandle>) =
        match cfg.device.bus {
            Bus::Spi => {
                let p = path();
                let spi = linux::open_spi(&p, cfg.device.spi_speed_hz)?;
                let drv = L3gd20::new_with_spi(spi);
                (
                    Box::new(Acquirer::new(drv, MonotonicClock, acfg)),
                    p.display().to_string(),
                    None,
                )
            }
            Bus::I2c => {
                let p = path();
                let i2c = linux::open_i2c(&p, cfg.device.i2c_address)?;
                let drv = L3gd20::new_with_i2c(i2c, SlaveAddr::from(cfg.device.i2c_address));
                (
                    Box::new(Acquirer::new(drv, MonotonicClock, acfg)),
                    p.display().to_string(),
                    None,
                )
            }
            Bus::Mock => {
                let kind: ProfileKind =
                    cfg.device.mock_profile.parse().map_err(|e: String| {
                        GyroError::Setting(format!("device.mock_profile: {e}"))
                    })?;
                let mut spec = SimSpec::new(kind, mock_seed);
                spec.odr_hz = device_info.odr_hz;
                spec.fs_dps = settings.full_scale.dps();
                let source = SimSource::new(&spec);
                let faults = &cfg.device.mock_faults;
                let mcfg = MockConfig {
                    who_am_i: faults.who_am_i,
                    seed: mock_seed,
                    faults: Faults {
                        bus_error_rate: faults.bus_error_rate,
                        ..Faults::default()
                    },
                    ..MockConfig::default()
                };
                let dev = MockL3gd20::new(mcfg, MonotonicClock, source);
                let handle = dev.handle();
                let drv = L3gd20::new_with_spi(dev);
                let name = format!("mock:{}", cfg.device.mock_profile);
                (
                    Box::new(Acquirer::new(drv, MonotonicClock, acfg)),
                    name,
                    Some(handle),
                )
            }
        };
    Ok(OpenedDevice {
        acquire,
        name,
        device_info,
        wakeup,
        mock,
    })
}

/// The ODR code a nominal rate maps to (for messages and tests).
/// The configured rate must be one of the chip's own (case: `odr_hz = 100`,
/// an L3GD20H rate, on an L3GD20 would run at 95 Hz while the status says
/// 100): checked once WHO_AM_I says which chip it is.
pub fn check_odr_for_chip(chip: Chip, odr_hz: u32) -> Result<(), GyroError> {
    if chip.odr_code_for_hz(f64::from(odr_hz)).is_some() {
        return Ok(());
    }
    let rates: Vec<String> = chip.odr_table_hz().iter().map(|r| r.to_string()).collect();
    Err(GyroError::Setting(format!(
        "device.odr_hz: {odr_hz} Hz is not a rate of the {} found (WHO_AM_I); it runs at {} Hz",
        chip.name(),
        rates.join(", ")
    )))
}

pub fn odr_code(hz: u32) -> Option<OdrCode> {
    Chip::L3gd20
        .odr_code_for_hz(f64::from(hz))
        .or_else(|| Chip::L3gd20h.odr_code_for_hz(f64::from(hz)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_l3gd20h_rate_on_an_l3gd20_is_a_setting_error() {
        let e = check_odr_for_chip(Chip::L3gd20, 100).unwrap_err();
        assert!(e.is_bad_input());
        assert_eq!(
            e.to_string(),
            "device.odr_hz: 100 Hz is not a rate of the L3GD20 found (WHO_AM_I); it runs at 95, 190, 380, 760 Hz"
        );
        check_odr_for_chip(Chip::L3gd20, 760).unwrap();
        check_odr_for_chip(Chip::L3gd20h, 100).unwrap();
    }

    #[test]
    fn a_missing_spidev_is_a_usage_error_naming_the_path() {
        let mut cfg = Config::default();
        cfg.device.bus = Bus::Spi;
        cfg.device.path = Some("/dev/spidev9.9".into());
        let err = open(&cfg, 1).err().expect("no such device here");
        assert!(err.is_bad_input());
        assert_eq!(
            format!("{err:#}"),
            "/dev/spidev9.9: No such file or directory (os error 2)"
        );
    }

    #[test]
    fn the_mock_device_probes_as_an_l3gd20() {
        let mut cfg = Config::default();
        cfg.device.bus = Bus::Mock;
        let mut dev = open(&cfg, 1).unwrap();
        assert_eq!(dev.acquire.init().unwrap(), Chip::L3gd20);
        assert_eq!(dev.device_info.odr_hz, 95.0);
    }

    #[test]
    fn mock_faults_who_am_i_is_what_the_probe_reads() {
        let mut cfg = Config::default();
        cfg.device.bus = Bus::Mock;
        cfg.device.mock_faults.who_am_i = Some(0x42);
        let mut dev = open(&cfg, 1).unwrap();
        let err = dev.acquire.init().unwrap_err();
        assert!(format!("{err:#}").contains("0x42"), "{err:#}");
    }

    #[test]
    fn a_wrong_who_am_i_at_start_is_a_usage_error_with_the_value() {
        let mut cfg = Config::default();
        cfg.device.bus = Bus::Mock;
        let mut dev = open(&cfg, 1).unwrap();
        dev.mock.as_ref().unwrap().set_who_am_i(0x33);
        let err = dev.acquire.init().unwrap_err();
        assert!(err.is_bad_input());
        assert!(format!("{err:#}").contains("0x33"), "{err:#}");
    }
}
