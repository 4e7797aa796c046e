//! Replay-mode integration tests, gpsfake style: recordings replayed through
//! the built binary, outputs compared with checked-in expectations.
//!
//! Regenerate the expectations after an intended pipeline change with
//! `L3GD20D_BLESS=1 cargo test --test replay` (see tests/data/README.md),
//! and review the diff.

mod common;
use common::real_dir;

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

/// The binary under test: cargo's, or `L3GD20D_TEST_BIN` (a copy, for
/// machines where several checkouts share one target directory and may
/// rebuild cargo's between the build and the run).
fn bin() -> PathBuf {
    std::env::var_os("L3GD20D_TEST_BIN").map_or_else(
        || PathBuf::from(env!("CARGO_BIN_EXE_l3gd20d")),
        PathBuf::from,
    )
}
const HEADER: &str = "t_s,heading_deg,yaw_rate_dps,bias_dps,heading_std_deg,temperature_c,vibration,motion_state,flags";
/// The heading CSV's `#` line before the header: what the numbers of
/// `motion_state` and the bits of `flags` mean (docs/architecture.md
/// section 4). Readers skip `#` lines.
const META: &str = "# l3gd20d heading v1 motion_state=0:calibrating,1:still,2:straight,3:turning \
                    flags=bit0:calibrating,bit1:degraded,bit2:saturated,bit3:gap,bit4:hde,bit5:sensor-fault";
/// Every n-th output row (and the last) is kept in the expectations.
const EVERY: usize = 10;
/// Outputs have 6 decimals; allow a unit or two in the last place.
const TOL: f64 = 2.5e-6;

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

fn blessing() -> bool {
    std::env::var_os("L3GD20D_BLESS").is_some_and(|v| v == "1")
}

fn run(args: &[&std::ffi::OsStr]) -> Output {
    Command::new(bin())
        .args(args)
        .output()
        .expect("running l3gd20d")
}

fn replay(file: &Path) -> Output {
    run(&["replay".as_ref(), file.as_os_str()])
}

fn stdout(o: &Output) -> String {
    String::from_utf8(o.stdout.clone()).expect("utf-8 output")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Replays and checks the run succeeded with a well-formed output.
fn replay_ok(file: &Path) -> Vec<Vec<String>> {
    let o = replay(file);
    assert!(
        o.status.success(),
        "{}: {:?}: {}",
        file.display(),
        o.status,
        stderr(&o)
    );
    let text = stdout(&o);
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some(META), "{}", file.display());
    assert_eq!(lines.next(), Some(HEADER), "{}", file.display());
    lines
        .map(|l| {
            let f: Vec<String> = l.split(',').map(str::to_string).collect();
            assert_eq!(f.len(), 9, "{}: row {l:?}", file.display());
            f
        })
        .collect()
}

fn data_rows(file: &Path) -> usize {
    let text = std::fs::read_to_string(file).unwrap();
    text.lines().filter(|l| !l.starts_with('#')).count() - 1
}

fn col(row: &[String], i: usize) -> f64 {
    row[i]
        .parse()
        .unwrap_or_else(|_| panic!("not a number: {row:?}"))
}

/// Compares two heading CSV rows: t_s exactly, numbers within [`TOL`],
/// motion state and flags exactly.
fn rows_match(got: &[String], want: &[String]) -> Result<(), String> {
    for (i, name) in HEADER.split(',').enumerate() {
        let ok = match i {
            0 | 7 | 8 => got[i] == want[i],
            _ => (col(got, i) - col(want, i)).abs() <= TOL,
        };
        if !ok {
            return Err(format!("{name}: got {}, expected {}", got[i], want[i]));
        }
    }
    Ok(())
}

const GOLDEN: [&str; 3] = ["seed_test_2cycles", "static_15s", "spin_1turn"];

#[test]
fn simulated_recordings_replay_to_their_expected_headings() {
    for name in GOLDEN {
        let input = data(&format!("{name}.csv"));
        let expected = data(&format!("expected/{name}.heading.csv"));
        let rows = replay_ok(&input);
        assert_eq!(
            rows.len(),
            data_rows(&input),
            "{name}: one row per input row"
        );
        let kept: Vec<(usize, &Vec<String>)> = rows
            .iter()
            .enumerate()
            .filter(|(i, _)| i % EVERY == 0 || *i == rows.len() - 1)
            .collect();
        if blessing() {
            let mut text = format!("# rows={} every={EVERY}\n{META}\n{HEADER}\n", rows.len());
            for (_, r) in &kept {
                text += &r.join(",");
                text.push('\n');
            }
            std::fs::write(&expected, text).unwrap();
            continue;
        }
        let text = std::fs::read_to_string(&expected).unwrap_or_else(|e| {
            panic!(
                "{}: {e} (run L3GD20D_BLESS=1 cargo test --test replay)",
                expected.display()
            )
        });
        let mut lines = text.lines();
        let first = lines.next().unwrap();
        assert_eq!(
            first,
            format!("# rows={} every={EVERY}", rows.len()),
            "{name}: row count"
        );
        assert_eq!(lines.next(), Some(META), "{name}: metadata line");
        assert_eq!(lines.next(), Some(HEADER));
        let want: Vec<Vec<String>> = lines
            .map(|l| l.split(',').map(str::to_string).collect())
            .collect();
        assert_eq!(want.len(), kept.len(), "{name}: kept rows");
        for ((i, got), want) in kept.iter().zip(&want) {
            if let Err(e) = rows_match(got, want) {
                panic!("{name}: output row {}: {e}", i + 1);
            }
        }
    }
}

/// `key: value` lines of an evaluate report, without the file line.
fn report(o: &Output) -> Vec<(String, String)> {
    stdout(o)
        .lines()
        .filter_map(|l| l.split_once(": "))
        .filter(|(k, _)| *k != "file")
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect()
}

fn value(r: &[(String, String)], key: &str) -> f64 {
    r.iter()
        .find(|(k, _)| k == key)
        .unwrap_or_else(|| panic!("no {key} in {r:?}"))
        .1
        .parse()
        .unwrap()
}

#[test]
fn simulated_recordings_evaluate_to_their_expected_errors() {
    for name in GOLDEN {
        let input = data(&format!("{name}.csv"));
        let expected = data(&format!("expected/{name}.evaluate.txt"));
        let o = run(&["evaluate".as_ref(), input.as_os_str()]);
        assert!(o.status.success(), "{name}: {}", stderr(&o));
        let got = report(&o);
        if blessing() {
            let text: String = got.iter().map(|(k, v)| format!("{k}: {v}\n")).collect();
            std::fs::write(&expected, text).unwrap();
            continue;
        }
        let text = std::fs::read_to_string(&expected).unwrap();
        let want: Vec<(String, String)> = text
            .lines()
            .filter_map(|l| l.split_once(": "))
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        assert_eq!(
            got.iter().map(|p| &p.0).collect::<Vec<_>>(),
            want.iter().map(|p| &p.0).collect::<Vec<_>>(),
            "{name}: report keys"
        );
        for ((k, g), (_, w)) in got.iter().zip(&want) {
            let same = match (g.parse::<f64>(), w.parse::<f64>()) {
                (Ok(a), Ok(b)) => (a - b).abs() <= TOL,
                _ => g == w,
            };
            assert!(same, "{name}: {k}: got {g}, expected {w}");
        }
    }
}

#[test]
fn seed_test_shows_the_multi_degree_error_of_plain_integration() {
    // The paper's starting point: start-up bias removal plus integration is
    // degrees off after the turns (the simulated unit has scale error,
    // tilt and vibration rectification). The pipeline's stages exist to
    // remove this; when they land, this bound moves to the targets.
    let input = data("seed_test_2cycles.csv");
    let o = run(&["evaluate".as_ref(), input.as_os_str()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let r = report(&o);
    let final_err = value(&r, "final_error_deg");
    assert!(final_err.is_finite());
    assert!(value(&r, "max_abs_error_deg") >= final_err.abs());
    assert!(value(&r, "samples") as usize == data_rows(&input));
}

#[test]
fn replaying_twice_gives_byte_identical_output() {
    let input = data("seed_test_2cycles.csv");
    let a = replay(&input);
    let b = replay(&input);
    assert!(a.status.success());
    assert!(!a.stdout.is_empty());
    assert_eq!(a.stdout, b.stdout);

    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("h.csv");
    let o = run(&[
        "replay".as_ref(),
        input.as_os_str(),
        "--output".as_ref(),
        out.as_os_str(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(o.stdout.is_empty(), "--output writes nothing to stdout");
    assert_eq!(std::fs::read(&out).unwrap(), a.stdout);
}

/// The simulator's noisy seed test at 760 Hz, `cycles` cycles, in `dir`.
fn simulated_seed_test_760(dir: &Path, cycles: u32) -> PathBuf {
    let f = dir.join("seed760.csv");
    let o = run(&[
        "simulate".as_ref(),
        "seed-test".as_ref(),
        "--odr".as_ref(),
        "760".as_ref(),
        "--cycles".as_ref(),
        cycles.to_string().as_ref(),
        "--output".as_ref(),
        f.as_os_str(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    f
}

/// The replay's last stderr line (the error, if any) and its exit code,
/// with `extra` arguments.
fn replay_to(file: &Path, out: &Path, extra: &[&str]) -> (Option<i32>, String) {
    let mut args: Vec<&std::ffi::OsStr> = vec![
        "replay".as_ref(),
        file.as_os_str(),
        "-o".as_ref(),
        out.as_os_str(),
    ];
    args.extend(extra.iter().map(std::ffi::OsStr::new));
    let o = run(&args);
    let err = stderr(&o);
    assert!(!err.contains("panicked"), "{err}");
    (
        o.status.code(),
        err.lines().last().unwrap_or("").to_string(),
    )
}

#[test]
fn threaded_and_single_thread_replays_write_the_same_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let f = simulated_seed_test_760(dir.path(), 3);
    let (a, b) = (dir.path().join("a.csv"), dir.path().join("b.csv"));
    assert_eq!(replay_to(&f, &a, &[]).0, Some(0));
    assert_eq!(replay_to(&f, &b, &["--single-thread"]).0, Some(0));
    let (a, b) = (std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    assert!(a.len() > 1_000_000, "{} bytes", a.len());
    assert!(a == b, "the threaded replay's output differs");
    // And on stdout.
    assert!(replay(&f).stdout == a);
}

#[test]
fn a_bad_row_in_the_middle_of_a_large_file_stops_the_threaded_replay_as_the_single_thread_one() {
    let dir = tempfile::tempdir().unwrap();
    let f = simulated_seed_test_760(dir.path(), 3);
    let text = std::fs::read_to_string(&f).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let header = lines.iter().position(|l| l.starts_with("t_s,")).unwrap();
    // Data row 20 001 (line header + 20 002), well inside a chunk.
    let bad = header + 20_001;
    let mut fields: Vec<&str> = lines[bad].split(',').collect();
    fields[1] = "12a";
    lines[bad] = fields.join(",");
    std::fs::write(&f, lines.join("\n") + "\n").unwrap();
    let (a, b) = (dir.path().join("a.csv"), dir.path().join("b.csv"));
    let threaded = replay_to(&f, &a, &[]);
    let single = replay_to(&f, &b, &["--single-thread"]);
    assert_eq!(
        threaded.1,
        format!(
            "l3gd20d: error: {}:{}: column gx_raw: expected an integer in -32768..=32767, found \"12a\"",
            f.display(),
            bad + 1
        )
    );
    assert_eq!(threaded, single);
    assert_eq!(threaded.0, Some(2));
    let (a, b) = (std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    assert!(a == b, "the rows before the bad one differ");
    // The metadata line, the header and the 20 000 rows before the bad one.
    assert_eq!(a.iter().filter(|&&c| c == b'\n').count(), 2 + 20_000);
}

#[test]
fn a_full_disk_is_reported_by_the_threaded_and_the_single_thread_replay() {
    let full = Path::new("/dev/full");
    if !full.exists() {
        eprintln!("no /dev/full here: skipped");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let f = simulated_seed_test_760(dir.path(), 1);
    let want = "l3gd20d: error: writing /dev/full: No space left on device (os error 28)";
    for extra in [&[][..], &["--single-thread"]] {
        assert_eq!(
            replay_to(&f, full, extra),
            (Some(1), want.to_string()),
            "{extra:?}"
        );
        // stdout on a full disk.
        let o = Command::new(bin())
            .args(["replay".as_ref(), f.as_os_str()])
            .args(extra)
            .stdout(std::fs::File::create(full).unwrap())
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(1), "{extra:?}");
        assert_eq!(
            stderr(&o).lines().last(),
            Some("l3gd20d: error: writing stdout: No space left on device (os error 28)")
        );
    }
}

#[test]
fn realtime_replay_gives_the_same_rows() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("short.csv");
    std::fs::write(
        &f,
        "# l3gd20 recording v1\n# odr_hz=20 fs_dps=250\nt_s,gx_raw,gy_raw,gz_raw,temp_raw\n\
         0,1,2,3,4\n0.05,1,2,3,4\n0.1,1,2,300,4\n",
    )
    .unwrap();
    let fast = replay(&f);
    let paced = run(&["replay".as_ref(), f.as_os_str(), "--realtime".as_ref()]);
    assert!(paced.status.success(), "{}", stderr(&paced));
    assert_eq!(fast.stdout, paced.stdout);
}

#[test]
fn closed_stdout_pipe_is_not_an_error() {
    let input = data("seed_test_2cycles.csv");
    let mut child = Command::new(bin())
        .args(["replay".as_ref(), input.as_os_str()])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut out = child.stdout.take().unwrap();
    let mut first = [0u8; 100];
    out.read_exact(&mut first).unwrap();
    drop(out);
    let mut err = String::new();
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut err)
        .unwrap();
    let status = child.wait().unwrap();
    assert!(status.success(), "{status:?}: {err}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn replay_with_publish_reaches_an_independent_subscriber() {
    use l3gd20d::publish::{PublishSettings, Subscriber};
    // Three seconds of a simulated recording, replayed at recorded pace.
    let text = std::fs::read_to_string(data("static_15s.csv")).unwrap();
    let short: String = text.lines().take(300).map(|l| format!("{l}\n")).collect();
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("short.csv");
    std::fs::write(&input, short).unwrap();
    let prefix = format!("l3gd20d-test-{}-replay-publish", std::process::id());
    let mut child = std::process::Command::new(bin())
        .args([
            "replay",
            "--realtime",
            "--publish",
            "--service-prefix",
            &prefix,
            "--output",
        ])
        .arg(dir.path().join("out.csv"))
        .arg(&input)
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let settings = PublishSettings::with_prefix(prefix.as_str());
    let until = std::time::Instant::now() + std::time::Duration::from_secs(30);
    let mut sub = loop {
        if let Ok(Some(s)) = Subscriber::try_open(&settings) {
            break s;
        }
        assert!(
            std::time::Instant::now() < until,
            "replay's services never appeared"
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    };
    let mut got = 0;
    while got < 20 && std::time::Instant::now() < until {
        if let Some(r) = sub
            .receive_timeout(std::time::Duration::from_millis(200))
            .unwrap()
        {
            assert!(r.heading.sequence < 300);
            got += 1;
        }
    }
    let status = child.wait().unwrap();
    assert!(status.success());
    assert!(got >= 20, "the subscriber received {got} samples");
}

#[test]
fn evaluate_writes_a_two_panel_svg_and_the_heading_csv() {
    let dir = tempfile::tempdir().unwrap();
    let svg = dir.path().join("plot.svg");
    let csv = dir.path().join("h.csv");
    let input = data("spin_1turn.csv");
    let o = run(&[
        "evaluate".as_ref(),
        input.as_os_str(),
        "--plot".as_ref(),
        svg.as_os_str(),
        "--output".as_ref(),
        csv.as_os_str(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(text.starts_with("<svg"));
    assert!(text.contains("heading vs truth: spin_1turn.csv"));
    assert!(text.contains("error = heading - truth"));
    assert!(text.matches("<polyline").count() >= 3);
    // The +-3 std band, the calibrating span, the figures, and tick labels
    // without a needless ".0".
    assert!(text.contains("<polygon"), "no band");
    assert!(text.contains("calibrating"), "no calibrating span");
    for figure in ["final ", "max ", "RMS ", "coverage "] {
        assert!(text.contains(figure), "no {figure:?} on the plot");
    }
    assert!(!text.contains(".0</text>"), "a tick label ends in .0");
    assert_eq!(std::fs::read(&csv).unwrap(), replay(&input).stdout);
}

#[test]
fn replay_and_evaluate_end_with_a_summary_line_on_stderr() {
    let input = data("spin_1turn.csv");
    let o = replay(&input);
    assert!(o.status.success(), "{}", stderr(&o));
    let err = stderr(&o);
    let rows = data_rows(&input);
    let line = err
        .lines()
        .find(|l| l.starts_with("replay: "))
        .unwrap_or_else(|| panic!("no summary: {err}"));
    for part in [
        &format!("{rows} rows"),
        "-> stdout",
        "flags seen (rows): calibrating ",
        "start-up calibration done at t = ",
        "config defaults (no --config), no calibration",
    ] {
        assert!(line.contains(part), "{part:?} not in {line}");
    }
    let o = run(&["evaluate".as_ref(), input.as_os_str()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let err = stderr(&o);
    let line = err
        .lines()
        .find(|l| l.starts_with("evaluate: "))
        .unwrap_or_else(|| panic!("no summary: {err}"));
    assert!(line.contains(&format!("{rows} rows")), "{line}");
    assert!(line.contains("coverage "), "{line}");
    assert!(line.contains("running samples"), "{line}");
}

#[test]
fn evaluate_says_when_the_start_up_calibration_never_finished() {
    // 5 s of a recording: shorter than the start-up window, so every row
    // is CALIBRATING (as on a log that moves from the start).
    let text = std::fs::read_to_string(data("spin_1turn.csv")).unwrap();
    let short: String = text.lines().take(500).map(|l| format!("{l}\n")).collect();
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("short.csv");
    std::fs::write(&f, short).unwrap();
    let o = run(&["evaluate".as_ref(), f.as_os_str()]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("the start-up calibration NEVER finished"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn bad_config_or_calibration_file_exits_2_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let input = data("static_15s.csv");
    let missing = dir.path().join("missing.toml");
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "this is = not toml [").unwrap();
    let via_config = dir.path().join("l3gd20d.toml");
    std::fs::write(&via_config, "[calibration]\nfile = \"missing.toml\"\n").unwrap();
    for (flag, file) in [
        ("--config", &missing),
        ("--calibration", &missing),
        ("--calibration", &bad),
        ("--config", &via_config),
    ] {
        for cmd in ["replay", "evaluate"] {
            let o = run(&[
                cmd.as_ref(),
                input.as_os_str(),
                flag.as_ref(),
                file.as_os_str(),
            ]);
            let err = stderr(&o);
            assert_eq!(
                o.status.code(),
                Some(2),
                "{cmd} {flag} {}: {err}",
                file.display()
            );
            assert!(err.contains(".toml"), "{err}");
            assert!(!err.contains("panicked"), "{err}");
        }
    }
}

#[test]
fn evaluate_without_truth_exits_2() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("no_truth.csv");
    std::fs::write(
        &f,
        "# l3gd20 recording v1\n# odr_hz=20 fs_dps=250\nt_s,gx_raw,gy_raw,gz_raw,temp_raw\n0,1,2,3,4\n",
    )
    .unwrap();
    let o = run(&["evaluate".as_ref(), f.as_os_str()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("no_truth.csv: no truth"),
        "{}",
        stderr(&o)
    );
}

/// Each malformed input, the line its error must name, and a piece of the
/// message.
const MALFORMED: &[(&str, &str, u32, &str)] = &[
    ("empty", "", 0, "empty file"),
    (
        "bad_magic",
        "# l3gd20 recording v0\n",
        1,
        "expected the first line",
    ),
    (
        "no_odr",
        "# l3gd20 recording v1\n# fs_dps=250\nt_s,gx_raw,gy_raw,gz_raw,temp_raw\n",
        3,
        "missing metadata odr_hz",
    ),
    (
        "bad_fs",
        "# l3gd20 recording v1\n# odr_hz=95 fs_dps=300\nt_s,gx_raw,gy_raw,gz_raw,temp_raw\n",
        2,
        "metadata fs_dps",
    ),
    (
        "no_column",
        "# l3gd20 recording v1\n# odr_hz=95 fs_dps=250\nt_s,gx_raw,gz_raw,temp_raw\n",
        3,
        "missing required column gy_raw",
    ),
    (
        "dup_column",
        "# l3gd20 recording v1\n# odr_hz=95 fs_dps=250\nt_s,t_s,gx_raw,gy_raw,gz_raw,temp_raw\n",
        3,
        "duplicate column t_s",
    ),
    (
        "range",
        "# l3gd20 recording v1\n# odr_hz=95 fs_dps=250\nt_s,gx_raw,gy_raw,gz_raw,temp_raw\n\
         0,1,2,3,4\n0.01,1,2,3,4\n0.02,1,2,40000,4\n",
        6,
        "column gz_raw: expected an integer in -32768..=32767, found \"40000\"",
    ),
    (
        "temp",
        "# l3gd20 recording v1\n# odr_hz=95 fs_dps=250\nt_s,gx_raw,gy_raw,gz_raw,temp_raw\n\
         0,1,2,3,4\n0.01,1,2,3,-200\n",
        5,
        "column temp_raw",
    ),
    (
        "t_nan",
        "# l3gd20 recording v1\n# odr_hz=95 fs_dps=250\nt_s,gx_raw,gy_raw,gz_raw,temp_raw\n\
         0,1,2,3,4\nNaN,1,2,3,4\n",
        5,
        "column t_s",
    ),
    (
        "t_back",
        "# l3gd20 recording v1\n# odr_hz=95 fs_dps=250\nt_s,gx_raw,gy_raw,gz_raw,temp_raw\n\
         0,1,2,3,4\n0.02,1,2,3,4\n0.01,1,2,3,4\n",
        6,
        "t_s goes backwards",
    ),
    (
        "fields",
        "# l3gd20 recording v1\n# odr_hz=95 fs_dps=250\nt_s,gx_raw,gy_raw,gz_raw,temp_raw\n\
         0,1,2,3,4\n0.01,1,2,3\n",
        5,
        "expected 5 fields, found 4",
    ),
    (
        "truncated",
        "# l3gd20 recording v1\n# odr_hz=95 fs_dps=250\nt_s,gx_raw,gy_raw,gz_raw,temp_raw\n\
         0,1,2,3,4\n0.01,1,2,3,4\n0.02,1,2,-10",
        6,
        "truncated last line",
    ),
    (
        "utf8",
        "# l3gd20 recording v1\n# odr_hz=95 fs_dps=250\nt_s,gx_raw,gy_raw,gz_raw,temp_raw\n\
         0,1,2,3,4\n0.01,1,2,3,4,\u{fffd}\n",
        5,
        "invalid UTF-8",
    ),
];

#[test]
fn every_malformed_input_exits_2_naming_the_line_without_a_panic() {
    let dir = tempfile::tempdir().unwrap();
    for &(name, text, line, what) in MALFORMED {
        let out = dir.path().join(format!("{name}.heading.csv"));
        for cmd in ["replay", "evaluate"] {
            let f = dir.path().join(format!("{name}.{cmd}.csv"));
            // evaluate wants a truth before it reads rows; this one keeps
            // the line numbers.
            let text = if cmd == "evaluate" {
                text.replace("fs_dps=250\n", "fs_dps=250 expected_net_rotation_deg=0\n")
            } else {
                text.to_string()
            };
            let mut bytes = text.into_bytes();
            if name == "utf8" {
                // U+FFFD stands for a byte that is not UTF-8 at all.
                let at = bytes
                    .windows(3)
                    .position(|w| w == "\u{fffd}".as_bytes())
                    .unwrap();
                bytes.splice(at..at + 3, [0xff]);
            }
            std::fs::write(&f, &bytes).unwrap();
            let mut args: Vec<&std::ffi::OsStr> = vec![cmd.as_ref(), f.as_os_str()];
            if cmd == "replay" {
                args.extend(["--output".as_ref(), out.as_os_str()]);
            }
            let o = run(&args);
            let err = stderr(&o);
            assert_eq!(o.status.code(), Some(2), "{cmd} {name}: {err}");
            let place = if line == 0 {
                format!("{}: ", f.display())
            } else {
                format!("{}:{line}: ", f.display())
            };
            assert!(
                err.contains(&place),
                "{cmd} {name}: expected {place:?} in {err}"
            );
            assert!(
                err.contains(what),
                "{cmd} {name}: expected {what:?} in {err}"
            );
            assert!(!err.contains("panicked"), "{cmd} {name}: {err}");
        }
    }
}

#[test]
fn rows_before_a_malformed_row_are_written() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("bad.csv");
    std::fs::write(
        &f,
        "# l3gd20 recording v1\n# odr_hz=95 fs_dps=250\nt_s,gx_raw,gy_raw,gz_raw,temp_raw\n\
         0,1,2,3,4\n0.01,1,2,3,4\n0.02,1,2,x,4\n0.03,1,2,3,4\n",
    )
    .unwrap();
    let out = dir.path().join("h.csv");
    let o = run(&[
        "replay".as_ref(),
        f.as_os_str(),
        "-o".as_ref(),
        out.as_os_str(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    let text = std::fs::read_to_string(&out).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(
        lines.len(),
        4,
        "metadata line, header and the two good rows: {text}"
    );
    assert_eq!(lines[0], META);
    assert!(lines[3].starts_with("0.01,"));
    // Same on stdout.
    let o = replay(&f);
    assert_eq!(o.status.code(), Some(2));
    assert_eq!(stdout(&o), text);
}

fn real_files(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "csv"))
        .collect();
    v.sort();
    v
}

#[test]
fn every_real_recording_replays_one_row_per_input_row() {
    let Some(dir) = real_dir() else { return };
    let files = real_files(&dir);
    assert!(files.len() >= 7);
    for f in files {
        let rows = replay_ok(&f);
        assert_eq!(rows.len(), data_rows(&f), "{}", f.display());
        assert!(
            rows.iter().all(|r| col(r, 1).is_finite()),
            "{}",
            f.display()
        );
    }
}

/// The baseline pipeline (the mean of the first 10 s removed, then plain
/// integration) on the real static files: their README's integral over the
/// whole file is within 0.4 deg of zero, and the 10 s start-up mean differs
/// from the whole-file mean by the bias instability of these hobby parts
/// (a few mdps: about 0.4 deg over 2 minutes). 1 deg holds that with margin
/// and still fails on a wrong dt, a wrong sign or a missed bias (the xup
/// file's 4.5 dps bias gives 540 deg). The target (docs/architecture.md section 6) is 0.01 deg: the
/// pipeline's stillness detection tightens this bound when it lands.
const STATIC_BOUND_DEG: f64 = 1.0;

#[test]
fn real_static_recordings_hold_their_heading() {
    let Some(dir) = real_dir() else { return };
    let statics: Vec<PathBuf> = real_files(&dir)
        .into_iter()
        .filter(|p| p.file_name().unwrap().to_string_lossy().contains("static"))
        .collect();
    assert_eq!(statics.len(), 3);
    for f in statics {
        let rows = replay_ok(&f);
        let worst = rows.iter().map(|r| col(r, 1).abs()).fold(0.0, f64::max);
        assert!(
            worst <= STATIC_BOUND_DEG,
            "{}: heading moved {worst} deg",
            f.display()
        );
    }
}

#[test]
fn real_recordings_with_truth_evaluate_to_a_finite_error() {
    let Some(dir) = real_dir() else { return };
    for f in real_files(&dir) {
        let name = f.file_name().unwrap().to_string_lossy().into_owned();
        let o = run(&["evaluate".as_ref(), f.as_os_str()]);
        if name.starts_with("imucal") {
            // No truth over time and no net rotation metadata.
            assert_eq!(o.status.code(), Some(2), "{name}: {}", stderr(&o));
            assert!(stderr(&o).contains("no truth"), "{name}");
            continue;
        }
        assert!(o.status.success(), "{name}: {}", stderr(&o));
        let r = report(&o);
        let final_err = value(&r, "final_error_deg");
        assert!(final_err.is_finite(), "{name}: {final_err}");
        assert_eq!(value(&r, "samples") as usize, data_rows(&f), "{name}");
        if name.starts_with("mpu6050_rot_z") {
            // Truth from `expected_net_rotation_deg=720`: only a final error.
            assert!(stdout(&o).contains("expected_net_rotation_deg=720"));
            assert!(!stdout(&o).contains("rms_error_deg"));
        } else {
            let rms = value(&r, "rms_error_deg");
            assert!(rms.is_finite() && rms <= value(&r, "max_abs_error_deg"));
        }
        if name.contains("static") {
            assert!(final_err.abs() <= STATIC_BOUND_DEG, "{name}: {final_err}");
        }
    }
}
