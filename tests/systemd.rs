//! The systemd unit: systemd's own checks (scripts/check-systemd.sh) and the
//! agreements between the unit and the config's defaults.

use std::path::PathBuf;
use std::process::Command;

use l3gd20d::config::Config;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn unit() -> String {
    std::fs::read_to_string(root().join("systemd/l3gd20d.service")).unwrap()
}

/// The active `Key=value` settings of the unit (comments skipped), in order.
fn settings(text: &str) -> Vec<(String, String)> {
    text.lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#') && !l.starts_with('['))
        .filter_map(|l| l.split_once('='))
        .map(|(k, v)| (k.trim().to_string(), v.trim().to_string()))
        .collect()
}

fn values(key: &str) -> Vec<String> {
    settings(&unit())
        .into_iter()
        .filter(|(k, _)| k == key)
        .map(|(_, v)| v)
        .collect()
}

#[test]
fn systemd_analyze_verify_and_security_pass() {
    let in_ci = std::env::var("CI").is_ok_and(|v| v == "true");
    let have_tool = Command::new("systemd-analyze")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    if !have_tool && !in_ci {
        eprintln!(
            "note: systemd-analyze is not installed; skipping (scripts/check-systemd.sh installs it, CI runs it)"
        );
        return;
    }
    let out = Command::new(root().join("scripts/check-systemd.sh"))
        .env("L3GD20D_BIN", env!("CARGO_BIN_EXE_l3gd20d"))
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "check-systemd.sh failed:\n{stdout}\n{stderr}"
    );
    assert!(stdout.contains("verify: no warnings"), "{stdout}");
    assert!(stdout.contains("security: overall exposure"), "{stdout}");
}

#[test]
fn the_unit_is_a_notify_service_with_a_watchdog() {
    assert_eq!(values("Type"), ["notify"]);
    assert_eq!(values("NotifyAccess"), ["main"]);
    assert_eq!(values("Restart"), ["on-failure"]);
    assert_eq!(values("WatchdogSec").len(), 1);
}

#[test]
fn the_unit_keeps_iceoryx2_resources_visible_to_clients_of_the_same_user() {
    assert_eq!(values("User"), ["l3gd20d"]);
    assert_eq!(values("Group"), ["l3gd20d"]);
    // PrivateTmp would hide /tmp/iceoryx2, DynamicUser changes the uid and
    // implies PrivateTmp and RemoveIPC, RemoveIPC deletes clients' segments.
    assert!(values("PrivateTmp").iter().all(|v| v == "no"));
    assert!(values("DynamicUser").is_empty());
    assert_eq!(values("RemoveIPC"), ["no"]);
    let rw = values("ReadWritePaths").join(" ");
    assert!(
        rw.split_whitespace()
            .any(|p| p == "/tmp" || p == "/tmp/iceoryx2"),
        "{rw}"
    );
}

#[test]
fn the_unit_agrees_with_the_config_defaults() {
    let c = Config::default();
    let device = c.device.effective_path().unwrap();
    assert_eq!(values("DeviceAllow"), [format!("{} rw", device.display())]);
    assert_eq!(values("StateDirectory"), ["l3gd20d"]);
    assert_eq!(c.state.directory, PathBuf::from("/var/lib/l3gd20d"));
    assert_eq!(values("ConfigurationDirectory"), ["l3gd20d"]);
    assert_eq!(
        values("ExecStart"),
        ["/usr/bin/l3gd20d run --config /etc/l3gd20d/l3gd20d.toml"]
    );
    // Real-time is off in the shipped config, so no capability is granted.
    assert_eq!(c.acquire.rt_priority, 0);
    assert_eq!(values("CapabilityBoundingSet"), [""]);
    assert_eq!(values("AmbientCapabilities"), [""]);
    assert_eq!(values("RestrictRealtime"), ["yes"]);
}

#[test]
fn the_tmpfiles_entry_gives_iceoryx2_s_directories_to_the_unit_s_user() {
    // A subscriber started as root before the daemon would create these
    // owner-only (0750) as root and lock the service out (tests/boot.rs,
    // "cross-user"); the package creates them at boot for the unit's user.
    let text = std::fs::read_to_string(root().join("systemd/l3gd20d.tmpfile")).unwrap();
    let lines: Vec<Vec<&str>> = text
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#'))
        .map(|l| l.split_whitespace().collect())
        .collect();
    // The directories of the iceoryx2 configuration the daemon uses by default.
    let iox = l3gd20d::config::PublishConfig::default()
        .settings(None)
        .iceoryx2_config()
        .unwrap();
    let strip = |p: String| p.trim_end_matches('/').to_string();
    let want = [
        strip(iox.global.root_path().to_string()),
        strip(iox.global.node_dir().to_string()),
        strip(iox.global.service_dir().to_string()),
    ];
    let paths: Vec<&str> = lines.iter().map(|f| f[1]).collect();
    assert_eq!(paths, want, "systemd/l3gd20d.tmpfile");
    let user = values("User");
    let group = values("Group");
    for f in &lines {
        assert_eq!(f.len(), 6, "{f:?}: type path mode user group age");
        assert_eq!(f[0], "d", "{f:?}");
        assert_eq!(f[2], "0750", "{f:?}: iceoryx2's own directory mode");
        assert_eq!([f[3]], user.as_slice(), "{f:?}");
        assert_eq!([f[4]], group.as_slice(), "{f:?}");
        assert_eq!(f[5], "-", "{f:?}: never aged out under a running daemon");
    }
}
