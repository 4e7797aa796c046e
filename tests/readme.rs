//! The README's shell blocks, run as written (scripts/readme-test.sh): on
//! the mock device and on simulated data, in a scratch directory, with the
//! `l3gd20d` built for this test first on PATH. Blocks that cannot run here
//! (hardware, root, systemd, the test suite itself) carry a
//! `<!-- readme-test: skip REASON -->` line and are reported by name.

use std::path::Path;
use std::process::Command;

#[test]
fn every_readme_shell_block_runs_as_written() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let bin = std::env::var_os("L3GD20D_TEST_BIN")
        .unwrap_or_else(|| env!("CARGO_BIN_EXE_l3gd20d").into());
    let out = Command::new(root.join("scripts/readme-test.sh"))
        .env("L3GD20D_BIN", &bin)
        .output()
        .expect("running scripts/readme-test.sh");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    // What ran and what was skipped, shown with --nocapture.
    println!("{stdout}");
    assert!(
        out.status.success(),
        "scripts/readme-test.sh: {:?}\n{stdout}\n{stderr}",
        out.status
    );
    assert!(
        stdout.contains(" blocks ran, "),
        "no summary line: {stdout}"
    );
    assert!(!stdout.contains("FAILED"), "{stdout}");
}
