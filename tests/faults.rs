//! The fault table of docs/faults.md: each test runs the built daemon on the
//! mock device with faults injected through `[device.mock_faults]` and
//! asserts what a subscriber sees (headings, flags, sequence numbers, the
//! status), never log lines alone. Every test has its own service prefix,
//! iceoryx2 prefix and root path, and state directory; waits are bounded and
//! nothing asserts timing.

mod common;

use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use common::*;
use l3gd20d::publish::DaemonState;
use l3gd20d::sample::Flags;

// ------------------------------------------------------------------ rows

#[test]
fn bus_error_bursts_are_retried_and_no_sample_is_invented_or_lost_unflagged() {
    let env = Env::new(
        "bursts",
        "[device.mock_faults]\nbus_error_rate = 0.01\n\
         bursts = [[2.0, 2.0], [2.5, 5.0], [3.0, 8.0], [3.5, 3.0], [4.0, 12.0], [5.0, 4.0]]\n",
    );
    let mut d = env.start("static", "daemon");
    let mut sub = open_subscriber(&env.settings());
    let seen = collect(&mut sub, "7 s of headings", |s| s.span_s() > 7.0);
    d.assert_running();
    let status = seen.statuses.last().expect("a status").to_owned();
    assert!(
        status.bus_errors >= 10,
        "the bursts were not retried: {} bus errors",
        status.bus_errors
    );
    assert_no_sequence_loss(&sub);
    assert_stamps_increase(&seen);
    assert_stamps_no_denser_than_the_odr(&seen);
    // Never more samples than the chip made in that time (no duplicate of
    // a sample re-read after an error, none invented).
    let n = seen.headings.len() as f64;
    let made = seen.span_s() * ODR_HZ;
    assert!(
        n <= made * 1.02 + 2.0,
        "{n} headings for {made:.0} samples made"
    );
    // Where samples are missing, the first one after the hole says so.
    let period = 1.0 / ODR_HZ;
    for w in seen.headings.windows(2) {
        let dt = (w[1].timestamp_ns - w[0].timestamp_ns) as f64 * 1e-9;
        if dt > 3.0 * period {
            assert_ne!(
                w[1].flags & Flags::GAP.bits(),
                0,
                "a {:.0} ms hole before sequence {} is not flagged GAP",
                dt * 1e3,
                w[1].sequence
            );
        }
    }
    d.stop_cleanly();
}

#[test]
fn a_device_gone_and_back_is_a_sensor_fault_then_resumes_flagged_gap_and_degraded() {
    let env = Env::new(
        "disconnect",
        "[device.mock_faults]\ndisconnects = [[5.0, 2.0]]\n",
    );
    let mut d = env.start("static", "daemon");
    let mut sub = open_subscriber(&env.settings());
    let mut resumed_at = None;
    let seen = collect(
        &mut sub,
        "the disconnect, the re-probe and the recovery",
        |s| {
            let (i, jump) = s.largest_jump();
            if jump > 1.0 && resumed_at.is_none() {
                resumed_at = Some(i);
            }
            // Done once the output after the gap has been clean for a while.
            resumed_at.is_some_and(|i| {
                s.headings[i..]
                    .iter()
                    .rev()
                    .take(50)
                    .filter(|h| h.flags & Flags::DEGRADED.bits() == 0)
                    .count()
                    == 50
            })
        },
    );
    d.assert_running();
    let (i, jump) = seen.largest_jump();
    assert!(
        jump > 1.0,
        "headings did not stop: largest hole {jump:.3} s"
    );
    assert!(
        seen.states().any(|s| s == Some(DaemonState::SensorFault)),
        "the status never said sensor fault: {:?}",
        seen.states().collect::<Vec<_>>()
    );
    let before = &seen.headings[..i];
    assert!(
        before
            .iter()
            .any(|h| h.flags & (Flags::CALIBRATING.bits() | Flags::DEGRADED.bits()) == 0),
        "the daemon was not running cleanly before the disconnect"
    );
    let first_after = seen.headings[i];
    assert_ne!(
        first_after.flags & Flags::GAP.bits(),
        0,
        "no GAP after the disconnect"
    );
    assert_ne!(
        first_after.flags & Flags::DEGRADED.bits(),
        0,
        "the heading after a 2 s gap must be degraded"
    );
    // Re-probed and resumed in the same process, same publisher.
    assert_no_sequence_loss(&sub);
    assert_stamps_increase(&seen);
    let last = seen.statuses.last().unwrap();
    assert_eq!(last.daemon_state(), Some(DaemonState::Running), "{last:?}");
    d.stop_cleanly();
}

#[test]
fn a_stalled_acquisition_overruns_the_fifo_and_the_loss_is_counted_and_flagged() {
    let env = Env::new("stall", "[device.mock_faults]\nstalls = [[3.0, 1.0]]\n");
    let mut d = env.start("static", "daemon");
    let mut sub = open_subscriber(&env.settings());
    let seen = collect(&mut sub, "an overrun in the status", |s| {
        s.statuses.last().is_some_and(|st| st.overruns >= 1) && s.largest_jump().1 > 0.5
    });
    d.assert_running();
    let (i, jump) = seen.largest_jump();
    // 1 s stalled, 32 levels kept: about 0.66 s of samples lost, and the
    // stamps say so (the batch is stamped after the stall, not before).
    assert!(
        jump > 0.5,
        "the lost samples are hidden: largest hole {jump:.3} s"
    );
    let h = seen.headings[i];
    assert_ne!(
        h.flags & Flags::GAP.bits(),
        0,
        "the overrun is not flagged GAP"
    );
    assert_ne!(
        h.flags & Flags::DEGRADED.bits(),
        0,
        "a long gap must degrade the output"
    );
    assert_no_sequence_loss(&sub);
    assert_stamps_increase(&seen);
    assert_stamps_no_denser_than_the_odr(&seen);
    d.stop_cleanly();
}

#[test]
fn a_stuck_sensor_is_flagged_sensor_fault_until_it_moves_again() {
    let env = Env::new("stuck", "[device.mock_faults]\nstuck = [[3.0, 5.0]]\n");
    let mut d = env.start("static", "daemon");
    let mut sub = open_subscriber(&env.settings());
    let mut faulted = false;
    let seen = collect(&mut sub, "a stuck sensor flagged, then cleared", |s| {
        faulted |= s.any_flag(Flags::SENSOR_FAULT.bits());
        faulted
            && s.headings
                .last()
                .is_some_and(|h| h.flags & Flags::SENSOR_FAULT.bits() == 0)
    });
    d.assert_running();
    let first_fault = seen
        .headings
        .iter()
        .position(|h| h.flags & Flags::SENSOR_FAULT.bits() != 0)
        .unwrap();
    assert!(
        seen.headings[..first_fault]
            .iter()
            .any(|h| h.flags & Flags::CALIBRATING.bits() == 0),
        "flagged before the output froze"
    );
    assert!(
        seen.states().any(|s| s == Some(DaemonState::SensorFault)),
        "the status never said sensor fault: {:?}",
        seen.states().collect::<Vec<_>>()
    );
    assert_no_sequence_loss(&sub);
    d.stop_cleanly();
}

#[test]
fn full_scale_output_is_flagged_saturated_while_it_lasts() {
    let env = Env::new("satur", "[device.mock_faults]\nsaturated = [[3.0, 1.0]]\n");
    let mut d = env.start("static", "daemon");
    let mut sub = open_subscriber(&env.settings());
    let mut saturated = false;
    let seen = collect(&mut sub, "saturation flagged, then cleared", |s| {
        saturated |= s.any_flag(Flags::SATURATED.bits());
        saturated
            && s.headings
                .iter()
                .rev()
                .take(20)
                .all(|h| h.flags & Flags::SATURATED.bits() == 0)
    });
    d.assert_running();
    let first = seen
        .headings
        .iter()
        .position(|h| h.flags & Flags::SATURATED.bits() != 0)
        .unwrap();
    assert!(first > 0, "saturated from the first heading");
    let n = seen
        .headings
        .iter()
        .filter(|h| h.flags & Flags::SATURATED.bits() != 0)
        .count() as f64;
    // One second at full scale: about 95 samples flagged, not a handful.
    assert!(n > 0.5 * ODR_HZ, "only {n} samples flagged saturated");
    d.stop_cleanly();
}

#[test]
fn a_wrong_who_am_i_at_start_exits_2_naming_the_value_read() {
    let env = Env::new("whoami", "[device.mock_faults]\nwho_am_i = 0x33\n");
    let out = Command::new(BIN)
        .args([
            "run",
            "--mock=static",
            "--service-prefix",
            &env.prefix,
            "--config",
        ])
        .arg(&env.config)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("WHO_AM_I read 0x33"), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
}

#[test]
fn a_bad_mock_fault_table_exits_2_naming_the_key_and_line() {
    let env = Env::new("badcfg", "[device.mock_faults]\nbus_error_rate = 1.5\n");
    let out = Command::new(BIN)
        .args([
            "run",
            "--mock=static",
            "--service-prefix",
            &env.prefix,
            "--config",
        ])
        .arg(&env.config)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    let text = std::fs::read_to_string(&env.config).unwrap();
    let line = 1 + text
        .lines()
        .position(|l| l.starts_with("bus_error_rate"))
        .unwrap();
    let place = format!("{}:{line}:", env.config.display());
    assert!(
        stderr.contains(&place) && stderr.contains("device.mock_faults.bus_error_rate"),
        "the file, line {line} and key must be named: {stderr}"
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
}

#[test]
fn a_killed_or_stalled_subscriber_does_not_disturb_the_daemon_or_the_others() {
    let env = Env::new("subs", "");
    let mut d = env.start("static", "daemon");
    let settings = env.settings();
    let mut sub = open_subscriber(&settings);
    let mut stalled = open_subscriber(&settings);
    let mut echo = spawn_echo(&env, "echo");
    let echo_out = env.log("echo.out");
    wait_for("echo to print", || lines_of(&echo_out) >= 20);
    // The stalled one takes one sample, then stops reading.
    let first = collect(&mut stalled, "a sample for the stalled subscriber", |s| {
        !s.headings.is_empty()
    });
    let stalled_seq = first.headings[0].sequence;

    echo.kill().unwrap(); // SIGKILL
    echo.wait().unwrap();
    // Long enough to overflow the stalled subscriber's 128-sample buffer.
    let seen = collect(&mut sub, "4 s of headings after the kill", |s| {
        s.span_s() > 4.0
    });
    d.assert_running();
    assert_no_sequence_loss(&sub);
    assert!(seen.headings.len() as f64 > 3.0 * ODR_HZ);
    let st = seen.statuses.last().unwrap();
    assert_eq!(st.dropped, 0, "the daemon fell behind: {st:?}");

    // The stalled subscriber sees the loss as a gap, and resumes.
    let later = collect(&mut stalled, "the stalled subscriber to resume", |s| {
        s.headings.len() >= 200
    });
    assert!(later.headings[0].sequence > stalled_seq + 128);
    assert!(
        stalled.tracker().missed() > 0,
        "the stalled subscriber's loss was not counted"
    );
    drop(stalled);
    drop(sub);
    d.stop_cleanly();
}

fn python() -> Option<PathBuf> {
    let py = Path::new(env!("CARGO_MANIFEST_DIR")).join(".venv/bin/python");
    py.exists().then_some(py)
}

#[test]
fn after_sigkill_a_restarted_daemon_cleans_up_and_subscribers_see_the_restart() {
    let env = Env::new("restart", "");
    let mut a = env.start("static", "daemon-a");
    let settings = env.settings();
    let mut sub = open_subscriber(&settings);
    let mut echo = spawn_echo(&env, "echo");
    let py_client = python().map(|py| {
        Command::new(py)
            .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("clients/python/l3gd20d_client.py"))
            .args(["--service-prefix", &env.prefix, "--iceoryx2-root"])
            .arg(env.dir.path().join("iox/"))
            .args(["--iceoryx2-prefix", &env.iox_prefix])
            .stdout(Stdio::from(File::create(env.log("py.out")).unwrap()))
            .stderr(Stdio::from(File::create(env.log("py.err")).unwrap()))
            .spawn()
            .unwrap()
    });
    if py_client.is_none() {
        eprintln!("no .venv/bin/python: the Python client part is skipped");
    }
    let state_file = env.dir.path().join("state/bias-table.toml");
    let before = collect(&mut sub, "a saved state and 3 s of headings", |s| {
        s.span_s() > 3.0 && state_file.exists()
    });
    wait_for("echo to print", || lines_of(&env.log("echo.out")) >= 10);
    a.assert_running();
    a.child.kill().unwrap(); // SIGKILL: no clean-up at all
    a.child.wait().unwrap();
    let saved = std::fs::read_to_string(&state_file).unwrap();
    let echo_lines = lines_of(&env.log("echo.out"));

    let b = env.start("static", "daemon-b");
    let after = collect(&mut sub, "headings from the restarted daemon", |s| {
        s.headings.len() >= 100
    });
    assert_eq!(sub.tracker().restarts(), 1, "the restart was not seen");
    assert!(
        after.headings[0].sequence < before.headings.last().unwrap().sequence,
        "the sequence did not restart"
    );
    assert_eq!(
        sub.publisher_count(),
        1,
        "the dead daemon's publisher is still counted"
    );
    wait_for("echo to resume", || {
        lines_of(&env.log("echo.out")) > echo_lines + 50
    });
    let echo_err = std::fs::read_to_string(env.log("echo.err")).unwrap();
    assert!(echo_err.contains("daemon restarted"), "{echo_err}");
    if let Some(mut py) = py_client {
        wait_for("the Python client to see the restart", || {
            std::fs::read_to_string(env.log("py.err")).is_ok_and(|t| t.contains("daemon restarted"))
        });
        let n = lines_of(&env.log("py.out"));
        wait_for("the Python client to resume", || {
            lines_of(&env.log("py.out")) > n + 20
        });
        py.kill().unwrap();
        py.wait().unwrap();
    }
    echo.kill().unwrap();
    echo.wait().unwrap();
    drop(sub);
    let log = b.stop_cleanly();
    assert!(
        log.contains("bias table loaded"),
        "the state of the last good write was not used:\n{log}"
    );
    assert!(saved.contains("l3gd20d-state"), "{saved}");
    // Everything the SIGKILLed daemon left was cleaned: nothing remains.
    assert_eq!(
        env.root_files(),
        Vec::<PathBuf>::new(),
        "iceoryx2 files left"
    );
    assert_eq!(env.shm_files(), Vec::<String>::new(), "shared memory left");
}

/// Runs the daemon with `state` as its state directory and checks it keeps
/// publishing through several failed saves.
fn publishes_through_failed_saves(env: &Env, expect_in_log: &str) {
    let mut d = env.start("static", "daemon");
    let mut sub = open_subscriber(&env.settings());
    // Saves every second: 4 s covers several failures.
    let seen = collect(&mut sub, "4 s of headings", |s| s.span_s() > 4.0);
    d.assert_running();
    assert_no_sequence_loss(&sub);
    assert!(seen.headings.len() as f64 > 3.0 * ODR_HZ);
    drop(sub);
    let log = d.stop_cleanly();
    assert!(log.contains(expect_in_log), "{log}");
}

#[test]
fn an_unwritable_state_directory_is_logged_and_the_daemon_keeps_publishing() {
    let env = Env::new("unwrit", "");
    // A regular file where the directory should be: no save can succeed
    // (root ignores permission bits, so chmod would prove nothing).
    std::fs::write(env.dir.path().join("state"), "not a directory\n").unwrap();
    publishes_through_failed_saves(&env, "cannot save the bias table");
}

#[test]
fn a_corrupt_state_file_is_ignored_and_the_daemon_keeps_publishing() {
    let env = Env::new("corrupt", "");
    std::fs::create_dir_all(env.dir.path().join("state")).unwrap();
    std::fs::write(
        env.dir.path().join("state/bias-table.toml"),
        "\u{0}\u{1} garbage = = [\n",
    )
    .unwrap();
    publishes_through_failed_saves(&env, "ignoring the bias table");
}

/// A tmpfs of a few pages, filled up; unmounted on drop.
struct FullDisk(PathBuf);

impl FullDisk {
    fn mount(at: &Path) -> Option<FullDisk> {
        std::fs::create_dir_all(at).unwrap();
        let ok = Command::new("mount")
            .args(["-t", "tmpfs", "-o", "size=16k", "tmpfs"])
            .arg(at)
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
        if !ok {
            return None;
        }
        let disk = FullDisk(at.to_path_buf());
        std::fs::create_dir_all(at.join("state")).unwrap();
        let mut f = File::create(at.join("filler")).unwrap();
        let block = [0u8; 4096];
        while std::io::Write::write_all(&mut f, &block).is_ok() {}
        let _ = std::io::Write::flush(&mut f);
        Some(disk)
    }
}

impl Drop for FullDisk {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
    }
}

#[test]
fn a_full_disk_on_state_write_is_logged_and_the_daemon_keeps_publishing() {
    let probe = tempfile::tempdir().unwrap();
    let mnt = probe.path().join("full");
    let Some(disk) = FullDisk::mount(&mnt) else {
        // Needs root (CAP_SYS_ADMIN) for the tmpfs; the CI runner has it.
        eprintln!("cannot mount a tmpfs here: the disk-full case is skipped");
        return;
    };
    let env = Env::with_state("full", "", Some(&disk.0.join("state")));
    publishes_through_failed_saves(&env, "No space left on device");
    drop(disk);
}
