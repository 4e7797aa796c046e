//! The TOML configuration (`config/l3gd20d.toml` documents every key).
//!
//! Parsing (`&str -> Config`, [`Config::parse`]) is separate from reading
//! files ([`Config::load`]). Every table denies unknown keys; defaults live in
//! the `Default` impls; `validate` checks ranges and combinations and
//! `locate` turns a key path into the line of the file that set it, so every
//! error reads `FILE:LINE: table.key: what is wrong` (a [`ConfigError`]).

mod live;
pub(crate) mod locate;
mod validate;

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

pub use crate::pipeline::PipelineConfig;
pub use validate::{Problem, pipeline_ranges, validate_service_prefix};

/// Why a configuration was refused.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{}: {error}", path.display())]
    Read {
        path: PathBuf,
        error: std::io::Error,
    },
    /// The text or the values are wrong: one problem per line, each naming
    /// the file and line (or, for overrides, the key or flag) at fault.
    #[error("{0}")]
    Invalid(String),
    /// The settings could not be written out as TOML.
    #[error(transparent)]
    Render(#[from] toml::ser::Error),
}

impl ConfigError {
    /// True when what the user gave was wrong, not the machine.
    pub fn is_bad_input(&self) -> bool {
        !matches!(self, ConfigError::Render(_))
    }
}

/// The whole configuration: one field per TOML table.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    pub device: DeviceConfig,
    pub acquire: AcquireThreadConfig,
    pub pipeline: PipelineConfig,
    pub publish: PublishConfig,
    pub state: StateConfig,
    pub calibration: CalibrationConfig,
    pub log: LogConfig,
}

/// How the gyro is reached.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Bus {
    /// Linux spidev (`/dev/spidevB.C`), SPI mode 3.
    #[default]
    Spi,
    /// Linux i2c-dev (`/dev/i2c-N`).
    I2c,
    /// The register-level mock device fed by a simulated robot.
    Mock,
}

impl Bus {
    /// The device node used when `[device] path` is not set (none for the mock).
    pub fn default_path(self) -> Option<&'static Path> {
        match self {
            Bus::Spi => Some(Path::new(DEFAULT_SPI_PATH)),
            Bus::I2c => Some(Path::new(DEFAULT_I2C_PATH)),
            Bus::Mock => None,
        }
    }
}

pub const DEFAULT_SPI_PATH: &str = "/dev/spidev0.0";
pub const DEFAULT_I2C_PATH: &str = "/dev/i2c-1";
/// Default of `acquire.handover_spin_us` (docs/performance.md, "The hand-over").
pub const DEFAULT_HANDOVER_SPIN_US: u32 = 100;

/// `[device]`: the chip, its bus and its settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DeviceConfig {
    pub bus: Bus,
    /// Device node; `None` means [`Bus::default_path`]. Use [`Self::effective_path`].
    pub path: Option<PathBuf>,
    /// SPI clock, Hz (the L3GD20 allows up to 10 MHz).
    pub spi_speed_hz: u32,
    /// 7-bit I2C address: 0x6B (SDO/SA0 high) or 0x6A (low).
    pub i2c_address: u8,
    /// Nominal output data rate, Hz: 95/190/380/760 (L3GD20) or
    /// 100/200/400/800 (L3GD20H, L3G4200D). Checked against the chip found at
    /// probe time by the daemon, not here.
    pub odr_hz: u32,
    /// Full scale, deg/s: 250, 500 or 2000.
    pub full_scale_dps: u32,
    /// Bandwidth selection BW1:BW0 of CTRL_REG1, 0..=3 (cut-off depends on the ODR).
    pub bandwidth: u8,
    /// FIFO watermark, samples, 1..=31: the FIFO is drained each time it holds this many.
    pub fifo_watermark: u8,
    /// GPIO line wired to DRDY/INT2 (data-ready / watermark); `None` polls.
    pub drdy_gpio: Option<GpioLine>,
    /// The `simulate` profile that drives the mock device (bus = "mock").
    pub mock_profile: String,
    /// Faults the mock device injects on a schedule (bus = "mock" only).
    pub mock_faults: MockFaultsConfig,
}

/// `[device.mock_faults]`: faults the mock device injects, for fault tests and
/// soaks of the built daemon (docs/faults.md). Times are seconds since the
/// daemon opened the device; each list holds `[at_s, value]` pairs. Ignored
/// (with a warning) on a real bus.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MockFaultsConfig {
    /// WHO_AM_I reads this value (a wrong part at start: exit 2).
    pub who_am_i: Option<u8>,
    /// Probability that any one bus transfer fails, 0..1, from the start.
    pub bus_error_rate: f64,
    /// `[at_s, transfers]`: that many transfers in a row fail.
    pub bursts: Vec<[f64; 2]>,
    /// `[at_s, for_s]`: the device is gone, then comes back power-cycled.
    pub disconnects: Vec<[f64; 2]>,
    /// `[at_s, for_s]`: the next transfer blocks this long (FIFO overrun).
    pub stalls: Vec<[f64; 2]>,
    /// `[at_s, for_s]`: the output is frozen at one value.
    pub stuck: Vec<[f64; 2]>,
    /// `[at_s, for_s]`: the Z axis reads full scale.
    pub saturated: Vec<[f64; 2]>,
}

impl MockFaultsConfig {
    pub fn is_empty(&self) -> bool {
        *self == MockFaultsConfig::default()
    }
}

impl Default for DeviceConfig {
    fn default() -> Self {
        DeviceConfig {
            bus: Bus::Spi,
            path: None,
            spi_speed_hz: 8_000_000,
            i2c_address: 0x6B,
            odr_hz: 95,
            full_scale_dps: 250,
            bandwidth: 0,
            fifo_watermark: 8,
            drdy_gpio: None,
            mock_profile: "room".to_string(),
            mock_faults: MockFaultsConfig::default(),
        }
    }
}

impl DeviceConfig {
    /// The device node to open: `path` if set, else the bus's default; `None` for the mock.
    pub fn effective_path(&self) -> Option<PathBuf> {
        match self.bus {
            Bus::Mock => None,
            bus => Some(
                self.path
                    .clone()
                    .unwrap_or_else(|| bus.default_path().unwrap_or(Path::new("")).to_path_buf()),
            ),
        }
    }
}

/// A GPIO line through the character device (`/dev/gpiochipN`, line offset).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GpioLine {
    pub chip: PathBuf,
    pub line: u32,
}

/// `[acquire]`: the acquisition thread.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AcquireThreadConfig {
    /// Capacity of the SPSC ring between the acquisition and correction threads, samples.
    pub ring_capacity: usize,
    /// SCHED_FIFO priority of the acquisition thread, 1..=99; 0 leaves it SCHED_OTHER.
    pub rt_priority: u32,
    /// CPU cores the acquisition thread may run on; empty = no pinning.
    pub cpu_affinity: Vec<usize>,
    /// Lock all current and future memory (`mlockall`) so page faults cannot stall sampling.
    pub mlockall: bool,
    /// The correction thread's spin window, microseconds, 0..=2000: woken
    /// when a batch's transfer starts, it polls the ring this long at most;
    /// 0 parks it until the batch is pushed.
    pub handover_spin_us: u32,
}

impl Default for AcquireThreadConfig {
    fn default() -> Self {
        AcquireThreadConfig {
            ring_capacity: 4096,
            rt_priority: 0,
            cpu_affinity: Vec::new(),
            mlockall: false,
            handover_spin_us: DEFAULT_HANDOVER_SPIN_US,
        }
    }
}

/// `[publish]`: the iceoryx2 services.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PublishConfig {
    /// Services are `{service_prefix}/heading`, `/status`, `/control`.
    pub service_prefix: String,
    /// iceoryx2 root path (its `global.root-path`); `None` keeps iceoryx2's
    /// built-in default (`/tmp/iceoryx2/` on Linux). Clients need the same.
    pub iceoryx2_root_path: Option<PathBuf>,
    /// iceoryx2 file prefix (its `global.prefix`); `None` keeps `iox2_`.
    pub iceoryx2_prefix: Option<String>,
    /// Period of the `{prefix}/status` messages, seconds.
    pub status_interval_s: f64,
}

impl Default for PublishConfig {
    fn default() -> Self {
        PublishConfig {
            service_prefix: "l3gd20d".to_string(),
            iceoryx2_root_path: None,
            iceoryx2_prefix: None,
            status_interval_s: 1.0,
        }
    }
}

impl PublishConfig {
    /// The publisher's and clients' settings from this table, with the
    /// service prefix replaced by `prefix_override` (a `--service-prefix`
    /// flag) when given.
    pub fn settings(&self, prefix_override: Option<&str>) -> crate::publish::PublishSettings {
        crate::publish::PublishSettings {
            service_prefix: prefix_override.unwrap_or(&self.service_prefix).to_string(),
            root_path: self.iceoryx2_root_path.clone(),
            iceoryx2_prefix: self.iceoryx2_prefix.clone(),
        }
    }
}

/// `[state]`: the persisted bias/temperature table and learned calibration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StateConfig {
    /// Where state files live (systemd's `StateDirectory=` creates it).
    pub directory: PathBuf,
    /// Period of the state saves while running, seconds (state is also saved at stop).
    pub save_interval_s: f64,
}

impl Default for StateConfig {
    fn default() -> Self {
        StateConfig {
            directory: PathBuf::from("/var/lib/l3gd20d"),
            save_interval_s: 300.0,
        }
    }
}

/// `[calibration]`: the unit's calibration written by `l3gd20d calibrate`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CalibrationConfig {
    /// Calibration file (TOML); `None` runs without one.
    pub file: Option<PathBuf>,
}

/// `[log]`: what is logged and where.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LogConfig {
    /// A `RUST_LOG`-style filter (`info`, `l3gd20d=debug,iceoryx2=warn`).
    /// The `RUST_LOG` environment variable, when set, wins.
    pub level: String,
    pub format: LogFormat,
}

impl Default for LogConfig {
    fn default() -> Self {
        LogConfig {
            level: "info".to_string(),
            format: LogFormat::Auto,
        }
    }
}

/// Where log records go.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LogFormat {
    /// journald when stderr is connected to the journal (`JOURNAL_STREAM`), else stderr.
    #[default]
    Auto,
    /// Native journald records with structured fields.
    Journald,
    /// Plain text on stderr.
    Stderr,
}

impl Config {
    /// Parses and validates a config file's text; `origin` names it in errors.
    /// Relative paths are kept as written (see [`Config::load`]).
    pub fn parse(text: &str, origin: &Path) -> Result<Self, ConfigError> {
        let located = |problems: &[Problem], doc: Option<&locate::Document>| {
            let lines: Vec<String> = problems
                .iter()
                .map(|p| locate::format_problem(origin, text, doc, p))
                .collect();
            ConfigError::Invalid(lines.join("\n"))
        };
        let doc = locate::Document::parse(text).map_err(|p| located(&[p], None))?;
        let config: Config = toml::from_str(text).map_err(|e| {
            let p = doc.problem_from_toml(&e);
            located(&[p], Some(&doc))
        })?;
        let problems = validate::validate(&config);
        if !problems.is_empty() {
            return Err(located(&problems, Some(&doc)));
        }
        Ok(config)
    }

    /// Checks ranges and combinations again, e.g. after command-line
    /// overrides (`--mock`, `--service-prefix`); the errors name the keys
    /// (no lines: the values may not come from a file).
    pub fn validate(&self) -> Result<(), ConfigError> {
        let problems = validate::validate(self);
        if problems.is_empty() {
            return Ok(());
        }
        let lines: Vec<String> = problems
            .iter()
            .map(|p| format!("{}: {}", p.key, p.message))
            .collect();
        Err(ConfigError::Invalid(lines.join("\n")))
    }

    /// Reads, parses and validates a config file (errors name the file). Relative paths in it (`[state] directory`, `[calibration] file`,
    /// `[device] path`, `drdy_gpio.chip`) are taken relative to the file's directory.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = crate::bounded::read_small_text(path).map_err(|error| ConfigError::Read {
            path: path.to_path_buf(),
            error,
        })?;
        let mut config = Self::parse(&text, path)?;
        if let Some(base) = path.parent() {
            config.rebase_paths(base);
        }
        Ok(config)
    }

    /// `load` when a path is given, the defaults otherwise.
    pub fn load_or_default(path: Option<&Path>) -> Result<Self, ConfigError> {
        path.map_or_else(|| Ok(Config::default()), Self::load)
    }

    fn rebase_paths(&mut self, base: &Path) {
        let rebase = |p: &mut PathBuf| {
            if p.is_relative() {
                *p = base.join(&*p);
            }
        };
        rebase(&mut self.state.directory);
        if let Some(f) = self.calibration.file.as_mut() {
            rebase(f);
        }
        if let Some(p) = self.device.path.as_mut() {
            rebase(p);
        }
        if let Some(g) = self.device.drdy_gpio.as_mut() {
            rebase(&mut g.chip);
        }
    }

    /// The settings with every implicit default written out (`[device] path`),
    /// as `check-config` prints them.
    pub fn effective(&self) -> Config {
        let mut c = self.clone();
        c.device.path = c.device.effective_path();
        c
    }

    /// The effective settings as TOML text, with a comment for each optional
    /// key left unset (what applies instead) and the I2C address in hex.
    pub fn to_toml(&self) -> Result<String, ConfigError> {
        let eff = self.effective();
        let iox = iceoryx2::config::Config::default();
        let mut notes: Vec<(&str, String)> = Vec::new();
        if eff.device.path.is_none() {
            notes.push(("[device]", "# path: not used with bus = \"mock\"".into()));
        }
        if eff.device.drdy_gpio.is_none() {
            notes.push((
                "[device]",
                "# drdy_gpio: not set (the FIFO is polled)".into(),
            ));
        }
        if eff.publish.iceoryx2_root_path.is_none() {
            notes.push((
                "[publish]",
                format!(
                    "# iceoryx2_root_path: not set (iceoryx2's default, {})",
                    iox.global.root_path()
                ),
            ));
        }
        if eff.publish.iceoryx2_prefix.is_none() {
            notes.push((
                "[publish]",
                format!(
                    "# iceoryx2_prefix: not set (iceoryx2's default, {})",
                    iox.global.prefix
                ),
            ));
        }
        if eff.calibration.file.is_none() {
            notes.push((
                "[calibration]",
                "# file: not set (no calibration file)".into(),
            ));
        }
        let mut out = String::new();
        for line in toml::to_string_pretty(&eff)?.lines() {
            if line.starts_with("i2c_address = ") {
                out.push_str(&format!("i2c_address = 0x{:02X}\n", eff.device.i2c_address));
                continue;
            }
            out.push_str(line);
            out.push('\n');
            for (_, note) in notes.iter().filter(|(header, _)| *header == line) {
                out.push_str(note);
                out.push('\n');
            }
        }
        Ok(out)
    }

    /// What a SIGHUP reload from `old` to `new` changes: the dotted keys that
    /// apply live (pipeline parameters, `log.level`, `publish.status_interval_s`,
    /// `calibration.file`) and those that need a restart (everything about the
    /// device, acquisition, the iceoryx2 services, the state table and the log
    /// format). Each list is sorted.
    pub fn live_changes(old: &Config, new: &Config) -> (Vec<String>, Vec<String>) {
        live::live_changes(old, new)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Config, ConfigError> {
        Config::parse(text, Path::new("t.toml"))
    }

    #[test]
    fn empty_text_gives_the_defaults() {
        assert_eq!(parse("").unwrap(), Config::default());
    }

    #[test]
    fn effective_path_follows_the_bus() {
        let mut d = DeviceConfig::default();
        assert_eq!(d.effective_path(), Some(PathBuf::from("/dev/spidev0.0")));
        d.bus = Bus::I2c;
        assert_eq!(d.effective_path(), Some(PathBuf::from("/dev/i2c-1")));
        d.path = Some(PathBuf::from("/dev/i2c-3"));
        assert_eq!(d.effective_path(), Some(PathBuf::from("/dev/i2c-3")));
        d.bus = Bus::Mock;
        assert_eq!(d.effective_path(), None);
    }

    #[test]
    fn effective_settings_round_trip_through_toml() {
        let mut c = Config::default();
        c.device.drdy_gpio = Some(GpioLine {
            chip: "/dev/gpiochip0".into(),
            line: 25,
        });
        c.acquire.cpu_affinity = vec![2, 3];
        c.publish.iceoryx2_root_path = Some("/run/l3gd20d/iox2/".into());
        let text = c.to_toml().unwrap();
        assert_eq!(parse(&text).unwrap(), c.effective());
    }

    #[test]
    fn relative_paths_are_rebased_on_the_config_directory() {
        let mut c = parse("[state]\ndirectory = \"st\"\n[calibration]\nfile = \"/abs/cal.toml\"\n")
            .unwrap();
        c.rebase_paths(Path::new("/etc/l3gd20d"));
        assert_eq!(c.state.directory, PathBuf::from("/etc/l3gd20d/st"));
        assert_eq!(c.calibration.file, Some(PathBuf::from("/abs/cal.toml")));
    }

    #[test]
    fn iceoryx2_settings_default_to_iceoryx2_s_own() {
        let own = iceoryx2::config::Config::default();
        let ours = PublishConfig::default()
            .settings(None)
            .iceoryx2_config()
            .unwrap();
        assert_eq!(ours, own);
        assert_eq!(ours.global.root_path().to_string(), "/tmp/iceoryx2/");
        let set = PublishConfig {
            iceoryx2_root_path: Some("/run/robot/iox/".into()),
            iceoryx2_prefix: Some("robot_".into()),
            ..PublishConfig::default()
        }
        .settings(None)
        .iceoryx2_config()
        .unwrap();
        assert_eq!(set.global.root_path().to_string(), "/run/robot/iox/");
        assert_eq!(set.global.prefix.to_string(), "robot_");
    }

    #[test]
    fn settings_come_from_the_publish_table_and_the_flag_wins() {
        let publish = PublishConfig {
            service_prefix: "robot".into(),
            iceoryx2_root_path: Some("/run/l3/iox2".into()),
            iceoryx2_prefix: Some("l3_".into()),
            ..Default::default()
        };
        let s = publish.settings(None);
        assert_eq!(
            s,
            crate::publish::PublishSettings {
                service_prefix: "robot".into(),
                root_path: Some("/run/l3/iox2".into()),
                iceoryx2_prefix: Some("l3_".into()),
            }
        );
        let s = publish.settings(Some("other"));
        assert_eq!(s.service_prefix, "other");
        assert_eq!(
            PublishConfig::default().settings(None),
            crate::publish::PublishSettings::default()
        );
    }

    #[test]
    fn validate_names_the_key_of_an_override() {
        let mut c = Config::default();
        c.publish.service_prefix = "bad prefix".into();
        let e = format!("{:#}", c.validate().unwrap_err());
        assert!(e.starts_with("publish.service_prefix: "), "{e}");
        c.publish.service_prefix = "test-1".into();
        c.validate().unwrap();
    }

    #[test]
    fn config_errors_are_usage_errors() {
        let e = parse("[device]\nbus = \"can\"\n").unwrap_err();
        assert!(e.is_bad_input());
    }
}
