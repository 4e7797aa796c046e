//! The configuration: the shipped example, whole-struct parses, located
//! errors, and `l3gd20d check-config` exit codes.

use std::path::{Path, PathBuf};
use std::process::Command;

use l3gd20d::config::{
    AcquireThreadConfig, Bus, CalibrationConfig, Config, ConfigError, DeviceConfig, GpioLine,
    LogConfig, LogFormat, PublishConfig, StateConfig,
};

const SHIPPED: &str = include_str!("../config/l3gd20d.toml");

fn parse(text: &str) -> Result<Config, ConfigError> {
    Config::parse(text, Path::new("l3gd20d.toml"))
}

fn error_of(text: &str) -> String {
    let e = parse(text).expect_err("config should be refused");
    assert!(e.is_bad_input(), "not a usage error: {e:#}");
    format!("{e:#}")
}

#[test]
fn the_shipped_config_is_the_defaults() {
    assert_eq!(parse(SHIPPED).unwrap(), Config::default());
}

/// The shipped file cut into tables: header (`device`, `pipeline.startup`;
/// commented-out headers count) -> its lines.
fn shipped_sections() -> std::collections::BTreeMap<String, Vec<&'static str>> {
    let mut sections = std::collections::BTreeMap::new();
    let mut current = String::new();
    for line in SHIPPED.lines() {
        let bare = line.trim_start_matches('#').trim();
        if let Some(name) = bare.strip_prefix('[').and_then(|b| b.strip_suffix(']'))
            && name
                .chars()
                .all(|c| c.is_ascii_lowercase() || c == '_' || c == '.')
        {
            current = name.to_string();
            sections.entry(current.clone()).or_insert_with(Vec::new);
            continue;
        }
        sections
            .entry(current.clone())
            .or_insert_with(Vec::new)
            .push(line);
    }
    sections
}

fn has_key_line(lines: &[&str], key: &str) -> bool {
    lines.iter().any(|l| {
        let l = l.trim_start_matches('#').trim_start();
        l.strip_prefix(key)
            .is_some_and(|rest| rest.trim_start().starts_with('='))
    })
}

fn undocumented(
    sections: &std::collections::BTreeMap<String, Vec<&'static str>>,
    path: &str,
    table: &toml::Table,
    missing: &mut Vec<String>,
) {
    let here = sections.get(path).map(Vec::as_slice).unwrap_or(&[]);
    for (key, value) in table {
        let full = if path.is_empty() {
            key.clone()
        } else {
            format!("{path}.{key}")
        };
        match value {
            // A table is documented inline (`drdy_gpio = { ... }`) or as its own section.
            toml::Value::Table(sub) if !has_key_line(here, key) => {
                if sections.contains_key(&full) {
                    undocumented(sections, &full, sub, missing);
                } else {
                    missing.push(format!("[{full}]"));
                }
            }
            toml::Value::Table(_) => {}
            _ if has_key_line(here, key) => {}
            _ => missing.push(full),
        }
    }
}

/// Every key the config can hold appears in the shipped file (set, or
/// commented out with its default) under its table.
#[test]
fn the_shipped_config_documents_every_key() {
    let mut full = Config::default();
    full.device.path = Some("/dev/spidev0.0".into());
    full.device.drdy_gpio = Some(GpioLine {
        chip: "/dev/gpiochip0".into(),
        line: 1,
    });
    full.publish.iceoryx2_root_path = Some("/tmp/iceoryx2/".into());
    full.publish.iceoryx2_prefix = Some("iox2_".into());
    full.calibration.file = Some("c.toml".into());
    let tree = toml::Table::try_from(&full).unwrap();
    let mut missing = Vec::new();
    undocumented(&shipped_sections(), "", &tree, &mut missing);
    assert!(missing.is_empty(), "undocumented keys: {missing:?}");
}

#[test]
fn a_full_i2c_config_parses_to_the_expected_struct() {
    let text = r#"
[device]
bus = "i2c"
path = "/dev/i2c-3"
i2c_address = 0x6A
odr_hz = 190
full_scale_dps = 500
bandwidth = 2
fifo_watermark = 16
drdy_gpio = { chip = "/dev/gpiochip1", line = 17 }

[acquire]
ring_capacity = 1024
rt_priority = 40
cpu_affinity = [2, 3]
mlockall = true

[pipeline]
startup_s = 5

[publish]
service_prefix = "robot7/gyro"
iceoryx2_root_path = "/run/l3gd20d/iceoryx2/"
iceoryx2_prefix = "robot7_"
status_interval_s = 0.5

[state]
directory = "/srv/l3gd20d"
save_interval_s = 60

[calibration]
file = "/etc/l3gd20d/unit-42.toml"

[log]
level = "warn,l3gd20d=debug"
format = "journald"
"#;
    let expected = Config {
        device: DeviceConfig {
            bus: Bus::I2c,
            path: Some("/dev/i2c-3".into()),
            spi_speed_hz: 8_000_000,
            i2c_address: 0x6A,
            odr_hz: 190,
            full_scale_dps: 500,
            bandwidth: 2,
            fifo_watermark: 16,
            drdy_gpio: Some(GpioLine {
                chip: "/dev/gpiochip1".into(),
                line: 17,
            }),
            mock_profile: "room".into(),
            mock_faults: Default::default(),
        },
        acquire: AcquireThreadConfig {
            ring_capacity: 1024,
            rt_priority: 40,
            cpu_affinity: vec![2, 3],
            mlockall: true,
            handover_spin_us: l3gd20d::config::DEFAULT_HANDOVER_SPIN_US,
        },
        // More keys join [pipeline] as the pipeline grows; only startup_s is set here.
        #[allow(clippy::needless_update)]
        pipeline: l3gd20d::config::PipelineConfig {
            startup_s: 5.0,
            ..Default::default()
        },
        publish: PublishConfig {
            service_prefix: "robot7/gyro".into(),
            iceoryx2_root_path: Some("/run/l3gd20d/iceoryx2/".into()),
            iceoryx2_prefix: Some("robot7_".into()),
            status_interval_s: 0.5,
        },
        state: StateConfig {
            directory: "/srv/l3gd20d".into(),
            save_interval_s: 60.0,
        },
        calibration: CalibrationConfig {
            file: Some("/etc/l3gd20d/unit-42.toml".into()),
        },
        log: LogConfig {
            level: "warn,l3gd20d=debug".into(),
            format: LogFormat::Journald,
        },
    };
    assert_eq!(parse(text).unwrap(), expected);
}

#[test]
fn a_mock_config_with_dotted_keys_parses_to_the_expected_struct() {
    let text = "device.bus = \"mock\"\ndevice.mock_profile = \"spin\"\nlog.format = \"stderr\"\n";
    let mut expected = Config::default();
    expected.device.bus = Bus::Mock;
    expected.device.mock_profile = "spin".into();
    expected.log.format = LogFormat::Stderr;
    assert_eq!(parse(text).unwrap(), expected);
}

#[test]
fn each_range_error_names_the_key_and_its_line() {
    let cases = [
        (
            "[device]\n\nspi_speed_hz = 20000000\n",
            "l3gd20d.toml:3: device.spi_speed_hz: 20000000 is above the L3GD20's 10 MHz maximum",
        ),
        (
            "[device]\ni2c_address = 0x68\n",
            "l3gd20d.toml:2: device.i2c_address: 0x68",
        ),
        (
            "[device]\nodr_hz = 100\nodr_hz_x = 1\n",
            "l3gd20d.toml:3:1: device.odr_hz_x: unknown field",
        ),
        (
            "[device]\nodr_hz = 105\n",
            "l3gd20d.toml:2: device.odr_hz: 105 Hz",
        ),
        (
            "[device]\nfull_scale_dps = 1000\n",
            "l3gd20d.toml:2: device.full_scale_dps: 1000",
        ),
        (
            "[device]\nbandwidth = 4\n",
            "l3gd20d.toml:2: device.bandwidth: 4",
        ),
        (
            "[device]\nfifo_watermark = 0\n",
            "l3gd20d.toml:2: device.fifo_watermark: 0",
        ),
        (
            "[device]\nfifo_watermark = 32\n",
            "l3gd20d.toml:2: device.fifo_watermark: 32",
        ),
        (
            "[device]\nbus = \"spi\"\npath = \"/dev/i2c-1\"\n",
            "l3gd20d.toml:3: device.path: /dev/i2c-1 is an i2c-dev node",
        ),
        (
            "[device]\nmock_profile = \"corridor\"\n",
            "l3gd20d.toml:2: device.mock_profile: unknown profile \"corridor\"",
        ),
        (
            "[acquire]\nring_capacity = 8\n",
            "l3gd20d.toml:2: acquire.ring_capacity: 8",
        ),
        (
            "[acquire]\nrt_priority = 100\n",
            "l3gd20d.toml:2: acquire.rt_priority: 100",
        ),
        (
            "[acquire]\ncpu_affinity = [0,\n 0]\n",
            "l3gd20d.toml:3: acquire.cpu_affinity[1]: core 0 is listed twice",
        ),
        (
            "[publish]\nservice_prefix = \"a b\"\n",
            "l3gd20d.toml:2: publish.service_prefix:",
        ),
        (
            "[publish]\niceoryx2_root_path = \"tmp/x\"\n",
            "l3gd20d.toml:2: publish.iceoryx2_root_path: tmp/x is not an absolute path",
        ),
        (
            "[publish]\niceoryx2_prefix = \"a/b\"\n",
            "l3gd20d.toml:2: publish.iceoryx2_prefix:",
        ),
        (
            "[publish]\nstatus_interval_s = 0\n",
            "l3gd20d.toml:2: publish.status_interval_s: 0 s",
        ),
        (
            "[state]\nsave_interval_s = 0.5\n",
            "l3gd20d.toml:2: state.save_interval_s: 0.5 s",
        ),
        (
            "[state]\ndirectory = \"\"\n",
            "l3gd20d.toml:2: state.directory: must not be empty",
        ),
        (
            "[calibration]\nfile = \"\"\n",
            "l3gd20d.toml:2: calibration.file: must not be empty",
        ),
        (
            "[log]\nlevel = \"l3gd20d=shout\"\n",
            "l3gd20d.toml:2: log.level:",
        ),
    ];
    for (text, expected) in cases {
        let e = error_of(text);
        assert!(
            e.starts_with(expected),
            "for {text:?}\n got: {e}\nwant: {expected}..."
        );
    }
}

#[test]
fn a_combination_error_names_the_key_and_its_line() {
    let text =
        "[device]\nbus = \"mock\"\n# polled\ndrdy_gpio = { chip = \"/dev/gpiochip0\", line = 5 }\n";
    let e = error_of(text);
    assert!(
        e.starts_with("l3gd20d.toml:4: device.drdy_gpio: the mock device has no interrupt line"),
        "{e}"
    );
}

#[test]
fn all_problems_are_reported_at_once() {
    let e = error_of("[device]\nodr_hz = 1\nbandwidth = 9\n[acquire]\nrt_priority = 200\n");
    let lines: Vec<&str> = e.lines().collect();
    assert_eq!(lines.len(), 3, "{e}");
    assert!(
        lines[0].starts_with("l3gd20d.toml:2: device.odr_hz:"),
        "{e}"
    );
    assert!(
        lines[1].starts_with("l3gd20d.toml:3: device.bandwidth:"),
        "{e}"
    );
    assert!(
        lines[2].starts_with("l3gd20d.toml:5: acquire.rt_priority:"),
        "{e}"
    );
}

#[test]
fn an_unknown_table_or_key_is_named_with_its_line() {
    let e = error_of("[log]\nlevel = \"info\"\n\n[logging]\nlevel = \"debug\"\n");
    assert!(
        e.starts_with("l3gd20d.toml:4:2: logging: unknown field `logging`"),
        "{e}"
    );
    let e = error_of("[device]\ndrdy_gpio = { chip = \"/dev/gpiochip0\", pin = 5 }\n");
    assert!(e.starts_with("l3gd20d.toml:2:"), "{e}");
    assert!(
        e.contains("device.drdy_gpio.pin: unknown field `pin`"),
        "{e}"
    );
}

#[test]
fn a_wrong_type_is_named_with_its_line() {
    let e = error_of("[acquire]\nmlockall = \"yes\"\n");
    assert!(
        e.starts_with(
            "l3gd20d.toml:2:12: acquire.mlockall: invalid type: string \"yes\", expected a boolean"
        ),
        "{e}"
    );
    let e = error_of("[device]\nbus = \"usb\"\n");
    assert!(
        e.starts_with("l3gd20d.toml:2:7: device.bus: unknown variant `usb`"),
        "{e}"
    );
}

#[test]
fn a_syntax_error_is_named_with_its_line_and_column() {
    let e = error_of("[device]\nbus = \"spi\n");
    assert!(e.starts_with("l3gd20d.toml:2:"), "{e}");
}

#[test]
fn load_rebases_relative_paths_on_the_config_directory() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("robot.toml");
    std::fs::write(
        &file,
        "[state]\ndirectory = \"state\"\n[calibration]\nfile = \"unit.toml\"\n",
    )
    .unwrap();
    let c = Config::load(&file).unwrap();
    assert_eq!(c.state.directory, dir.path().join("state"));
    assert_eq!(c.calibration.file, Some(dir.path().join("unit.toml")));
    assert_eq!(Config::load_or_default(None).unwrap(), Config::default());
}

#[test]
fn a_missing_file_is_a_usage_error_naming_it() {
    let e = Config::load(Path::new("/nonexistent/l3gd20d.toml")).unwrap_err();
    assert!(e.is_bad_input());
    assert!(
        format!("{e:#}").starts_with("/nonexistent/l3gd20d.toml:"),
        "{e:#}"
    );
}

fn check_config(file: &Path) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_l3gd20d"))
        .arg("check-config")
        .arg(file)
        .output()
        .unwrap()
}

#[test]
fn check_config_prints_the_effective_settings_and_exits_0() {
    let shipped = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("config/l3gd20d.toml");
    let out = check_config(&shipped);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let printed = String::from_utf8(out.stdout).unwrap();
    assert!(printed.contains("path = \"/dev/spidev0.0\""), "{printed}");
    // What it prints is itself a valid config giving the same settings.
    assert_eq!(parse(&printed).unwrap(), Config::default().effective());
}

#[test]
fn check_config_exits_2_with_the_error() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("bad.toml");
    std::fs::write(&file, "[device]\nspi_speed_hz = 12000000\n").unwrap();
    let out = check_config(&file);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("bad.toml:2: device.spi_speed_hz: 12000000 is above"),
        "{err}"
    );
    assert!(out.stdout.is_empty());
}

#[test]
fn check_config_loads_the_calibration_file_it_names() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("robot.toml");
    std::fs::write(&file, "[calibration]\nfile = \"missing-unit.toml\"\n").unwrap();
    let out = check_config(&file);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("robot.toml: calibration.file: "), "{err}");
    assert!(err.contains("missing-unit.toml"), "{err}");
    std::fs::write(dir.path().join("missing-unit.toml"), "").unwrap();
    let out = check_config(&file);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}
