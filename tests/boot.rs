//! The boot test: the .deb under a real systemd, in a Debian 12 container
//! (scripts/boot-test.sh boots it, scripts/boot-test-check.sh checks from
//! inside).
//!
//! It needs root, debootstrap's mirror (or a cached root), systemd-nspawn
//! and minutes, so it is `#[ignore]`d: scripts/test.sh runs it with
//! `--ignored` when `scripts/boot-test.sh --probe` says the host can, and
//! prints the reason when it cannot (`L3GD20D_BOOT_TEST=0` turns it off,
//! `=1` makes a host that cannot run it a failure). By hand:
//! `cargo test --test boot -- --ignored --nocapture`.

use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Every check the container must report, in its order.
const CHECKS: &[&str] = &[
    "install",
    "configure",
    "start",
    "status",
    "echo",
    "python-client",
    "security",
    "reload",
    "reload-broken",
    "watchdog",
    "journal",
    "upgrade-running",
    "upgrade-disabled",
    "reboot",
    "boot-start",
    "cross-user",
    "purge",
];

/// One line of the results file.
#[derive(Debug, PartialEq)]
struct Outcome {
    name: String,
    ok: bool,
    detail: String,
}

/// The results file: "ok NAME: detail" / "FAIL NAME: detail" lines, then
/// "done" when the check script reached its end.
fn parse_results(text: &str) -> (Vec<Outcome>, bool) {
    let mut outcomes = Vec::new();
    let mut done = false;
    for line in text.lines() {
        if line == "done" {
            done = true;
            continue;
        }
        let (ok, rest) = if let Some(r) = line.strip_prefix("ok ") {
            (true, r)
        } else if let Some(r) = line.strip_prefix("FAIL ") {
            (false, r)
        } else {
            panic!("results: unexpected line {line:?}");
        };
        let (name, detail) = rest.split_once(": ").unwrap_or((rest, ""));
        outcomes.push(Outcome {
            name: name.to_string(),
            ok,
            detail: detail.to_string(),
        });
    }
    (outcomes, done)
}

#[test]
fn results_are_parsed_by_name_with_their_detail() {
    let (o, done) =
        parse_results("ok install: user l3gd20d uid=999\nFAIL start: timeout: x\ndone\n");
    assert!(done);
    assert_eq!(
        o,
        [
            Outcome {
                name: "install".into(),
                ok: true,
                detail: "user l3gd20d uid=999".into()
            },
            Outcome {
                name: "start".into(),
                ok: false,
                detail: "timeout: x".into()
            },
        ]
    );
    assert!(!parse_results("ok install: x\n").1, "no done line");
}

#[test]
fn the_check_script_runs_every_named_check() {
    // The list above and the script's `check NAME ...` calls must agree, or a
    // check could silently drop out of the script.
    let script = std::fs::read_to_string(root().join("scripts/boot-test-check.sh")).unwrap();
    let named: Vec<&str> = script
        .lines()
        .filter(|l| !l.trim_start().starts_with('#'))
        .flat_map(|l| {
            let words: Vec<&str> = l.split_whitespace().collect();
            let mut calls = Vec::new();
            for w in words.windows(2) {
                if w[0] == "check" {
                    calls.push(w[1]);
                }
            }
            calls
        })
        .collect();
    // (purge is called on both paths: after a failed reboot step and at the
    // end of the second boot.)
    let named: std::collections::BTreeSet<&str> = named.into_iter().collect();
    let listed: std::collections::BTreeSet<&str> = CHECKS.iter().copied().collect();
    assert_eq!(named, listed, "scripts/boot-test-check.sh");
}

#[test]
fn the_boot_scripts_parse() {
    for s in [
        "scripts/boot-test.sh",
        "scripts/boot-test-check.sh",
        "scripts/boot-test-deps.sh",
    ] {
        let out = Command::new("bash")
            .arg("-n")
            .arg(root().join(s))
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{s}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
}

#[test]
#[ignore = "boots the .deb in a Debian 12 container: needs root, debootstrap, systemd-nspawn and minutes; scripts/test.sh runs it when the host allows"]
fn the_deb_boots_and_behaves_under_systemd_in_debian_12() {
    let out = Command::new(root().join("scripts/boot-test.sh"))
        .output()
        .expect("running scripts/boot-test.sh");
    let stderr = String::from_utf8_lossy(&out.stderr);
    eprintln!("{stderr}");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let results = stdout.lines().last().map(Path::new);
    let text = match results {
        Some(p) if p.is_file() => std::fs::read_to_string(p).unwrap(),
        _ => panic!(
            "scripts/boot-test.sh gave no results ({}):\n{stdout}\n{stderr}",
            out.status
        ),
    };
    let (outcomes, done) = parse_results(&text);
    let names: Vec<&str> = outcomes.iter().map(|o| o.name.as_str()).collect();
    let failed: Vec<String> = outcomes
        .iter()
        .filter(|o| !o.ok)
        .map(|o| format!("{}: {}", o.name, o.detail))
        .collect();
    assert!(failed.is_empty(), "failed checks:\n{}", failed.join("\n"));
    assert!(done, "the check did not reach its end:\n{text}");
    assert_eq!(names, CHECKS, "checks run in the container");
    assert!(out.status.success(), "boot-test.sh: {}", out.status);
}
