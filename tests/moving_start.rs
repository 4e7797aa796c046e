//! Boot while moving, through the built binary: a simulated unit that turns
//! from its first sample and then stands still is replayed with the state
//! file an earlier (still) run of the same unit would have left
//! (`l3gd20d replay --state FILE`). The provisional heading must be flagged
//! CALIBRATING | DEGRADED from the first sample, state a finite std that
//! covers its error, and not jump when the final bias refines it.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn bin() -> PathBuf {
    std::env::var_os("L3GD20D_TEST_BIN").map_or_else(
        || PathBuf::from(env!("CARGO_BIN_EXE_l3gd20d")),
        PathBuf::from,
    )
}

fn run(args: &[&str]) -> Output {
    Command::new(bin())
        .args(args)
        .output()
        .expect("running l3gd20d")
}

fn run_ok(args: &[&str]) -> Output {
    let o = run(args);
    assert!(
        o.status.success(),
        "l3gd20d {args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

/// CSV rows (no `#` lines) as maps of column to value.
fn rows(text: &str) -> Vec<std::collections::HashMap<String, f64>> {
    let mut lines = text.lines().filter(|l| !l.starts_with('#'));
    let header: Vec<String> = lines
        .next()
        .expect("a header")
        .split(',')
        .map(str::to_string)
        .collect();
    lines
        .map(|l| {
            header
                .iter()
                .cloned()
                .zip(l.split(',').map(|v| v.parse().unwrap_or(f64::NAN)))
                .collect()
        })
        .collect()
}

fn simulate(dir: &Path, name: &str, args: &[&str]) -> PathBuf {
    let out = dir.join(name);
    let mut a = vec!["simulate"];
    a.extend_from_slice(args);
    a.extend_from_slice(&["--unit-seed", "7", "--output", out.to_str().unwrap()]);
    run_ok(&a);
    out
}

/// The state file the daemon would have saved after `still`: one bin at its
/// mean temperature holding its mean rates.
fn state_from_still_run(still: &Path, state: &Path) {
    let text = std::fs::read_to_string(still).unwrap();
    let rs = rows(&text);
    let n = rs.len() as f64;
    let mean = |k: &str| rs.iter().map(|r| r[k]).sum::<f64>() / n;
    let sens = 8.75e-3;
    let bias = [
        mean("gx_raw") * sens,
        mean("gy_raw") * sens,
        mean("gz_raw") * sens,
    ];
    let temp = (-mean("temp_raw")).round();
    let body = format!(
        "format = \"l3gd20d-state\"\nversion = 1\nname = \"bias-table\"\nsaved_unix_s = 0\n\n\
         [[data.bins]]\ntemp_c = {temp:?}\nbias_dps = [{:?}, {:?}, {:?}]\nweight_s = 30.0\n",
        bias[0], bias[1], bias[2]
    );
    std::fs::write(state, body).unwrap();
}

const CALIBRATING: u32 = 1;
const DEGRADED: u32 = 2;

/// Checks a replay of the moving start; returns the first running row's index.
#[allow(clippy::needless_range_loop)] // rows of input and output side by side
fn check_moving_start(recording: &Path, out: &str, covered_tol_deg: f64) -> usize {
    let input = rows(&std::fs::read_to_string(recording).unwrap());
    let output = rows(out);
    assert_eq!(input.len(), output.len(), "one row per input row");
    let flags = |i: usize| output[i]["flags"] as u32;
    assert_eq!(
        flags(0) & (CALIBRATING | DEGRADED),
        CALIBRATING | DEGRADED,
        "the first sample is flagged provisional"
    );
    let truth0 = input[0]["truth_heading_deg"];
    let err = |i: usize| output[i]["heading_deg"] - (input[i]["truth_heading_deg"] - truth0);
    let handover = (0..output.len())
        .find(|&i| flags(i) & CALIBRATING == 0)
        .expect("start-up completes in the still part");
    for i in 0..handover {
        assert_eq!(
            flags(i) & (CALIBRATING | DEGRADED),
            CALIBRATING | DEGRADED,
            "row {i}"
        );
        let std = output[i]["heading_std_deg"];
        // The first sample has no dt yet: heading 0, std 0, exactly right.
        assert!(
            std.is_finite() && (i == 0 || std > 0.0),
            "row {i}: std {std}"
        );
        // The truth lags the chip's low-pass by a sample or two in turns.
        assert!(
            err(i).abs() <= 3.0 * std + covered_tol_deg,
            "row {i}: error {} outside 3 x std {std}",
            err(i)
        );
    }
    // Still from the end of the turn (8 s, plus the chip's ring-down) on:
    // the heading may move only by the spread correction, never jump.
    let still_from = input.iter().position(|r| r["t_s"] >= 8.3).unwrap();
    assert!(still_from < handover);
    for i in still_from + 1..output.len() {
        let step = output[i]["heading_deg"] - output[i - 1]["heading_deg"];
        assert!(step.abs() < 0.02, "row {i}: the heading stepped by {step}");
    }
    // Refined: after the hand-over the error is within 3 std.
    let last = output.len() - 1;
    assert!(err(last).abs() <= 3.0 * output[last]["heading_std_deg"]);
    handover
}

#[test]
fn a_moving_start_replayed_with_a_state_file_is_provisional_then_refined_without_a_jump() {
    let dir = tempfile::tempdir().unwrap();
    // Two full turns at 90 deg/s from the first sample, then 15 s still.
    let moving = simulate(
        dir.path(),
        "moving.csv",
        &[
            "spin",
            "--moving-start",
            "--turns",
            "2",
            "--end-still-s",
            "15",
            "--seed",
            "3",
        ],
    );
    let still = simulate(
        dir.path(),
        "still.csv",
        &["static", "--minutes", "0.5", "--seed", "4"],
    );
    let state = dir.path().join("bias-table.toml");
    state_from_still_run(&still, &state);
    let m = moving.to_str().unwrap();
    let with_state = run_ok(&["replay", m, "--state", state.to_str().unwrap()]);
    let out = String::from_utf8(with_state.stdout).unwrap();
    let handover = check_moving_start(&moving, &out, 1.0);
    // With the table the provisional heading is good: within 5 % of the
    // 720 deg turned (the unit's scale and rate errors are up to 3 % each).
    let output = rows(&out);
    let input = rows(&std::fs::read_to_string(&moving).unwrap());
    let end = input.iter().position(|r| r["t_s"] >= 8.5).unwrap();
    assert!(end < handover);
    let e = output[end]["heading_deg"] - input[end]["truth_heading_deg"];
    assert!(e.abs() < 0.05 * 720.0, "error {e} at the end of the turn");
    let wide = output[end]["heading_std_deg"];

    // Without a state file: the same flags, and while the robot turns a
    // std as large as the datasheet's zero-rate level makes it; once it has
    // stood still for a pause (0.2 s, at 8.5 s) the pause's bias narrows it.
    let without = run_ok(&["replay", m]);
    let out = String::from_utf8(without.stdout).unwrap();
    check_moving_start(&moving, &out, 1.0);
    let output = rows(&out);
    let turning = input.iter().position(|r| r["t_s"] >= 7.9).unwrap();
    let std = |i: usize| output[i]["heading_std_deg"];
    assert!(std(turning) > 20.0, "{}", std(turning));
    assert!(
        std(end) < 0.5 * std(turning),
        "{} vs {}",
        std(end),
        std(turning)
    );

    // evaluate takes the state file too.
    run_ok(&["evaluate", m, "--state", state.to_str().unwrap()]);

    // The same state file with the bias in motion an earlier run learnt
    // (`[data.motion_bias]`; the turntable has none, known to 0.05 deg/s):
    // the provisional std no longer carries the motion-bias prior (0.86
    // deg/s x 8.5 s in quadrature with the scale's 2 % of 720 deg), and it
    // still covers the error, after the hand-over too.
    let text = std::fs::read_to_string(&state).unwrap();
    let learnt = dir.path().join("bias-table-learnt.toml");
    std::fs::write(
        &learnt,
        format!("{text}\n[data.motion_bias]\noffset_dps = 0.0\nstd_dps = 0.05\n"),
    )
    .unwrap();
    let out = run_ok(&["replay", m, "--state", learnt.to_str().unwrap()]);
    let out = String::from_utf8(out.stdout).unwrap();
    check_moving_start(&moving, &out, 1.0);
    let narrow = rows(&out)[end]["heading_std_deg"];
    assert!(wide - narrow > 1.0, "{narrow} vs {wide}");
}

#[test]
fn a_bad_state_file_exits_2_naming_the_file_and_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("r.csv");
    std::fs::write(
        &rec,
        "# l3gd20 recording v1\n# odr_hz=100 fs_dps=250\nt_s,gx_raw,gy_raw,gz_raw,temp_raw\n0,0,0,0,0\n",
    )
    .unwrap();
    let header = "format = \"l3gd20d-state\"\nversion = 1\n";
    for (body, key) in [
        (
            format!("{header}name = \"calibration\"\n[data]\n"),
            "key name",
        ),
        (
            format!(
                "{header}name = \"bias-table\"\n[[data.bins]]\ntemp_c = 0.0\nbias_dps = [0.0, 0.0, 1e3]\nweight_s = 1.0\n"
            ),
            "bins[0].bias_dps[2]",
        ),
        (
            "format = \"other\"\nversion = 1\nname = \"bias-table\"\n".to_string(),
            "key format",
        ),
        (
            format!(
                "{header}name = \"bias-table\"\n[data.motion_bias]\noffset_dps = 0.5\nstd_dps = -1.0\n"
            ),
            "motion_bias.std_dps",
        ),
        (
            format!(
                "{header}name = \"bias-table\"\n[data.motion_bias]\noffset_dps = 0.5\nstd_dps = 0.1\nvibration = 2.0\n"
            ),
            "vibration",
        ),
    ] {
        let state = dir.path().join("state.toml");
        std::fs::write(&state, body).unwrap();
        for cmd in ["replay", "evaluate"] {
            let o = run(&[
                cmd,
                rec.to_str().unwrap(),
                "--state",
                state.to_str().unwrap(),
            ]);
            let err = String::from_utf8_lossy(&o.stderr);
            assert_eq!(o.status.code(), Some(2), "{cmd}: {err}");
            assert!(
                err.contains(state.to_str().unwrap()) && err.contains(key),
                "{cmd}: {err}"
            );
        }
    }
}
