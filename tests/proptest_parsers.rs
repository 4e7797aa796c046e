//! Every parser of outside input under random input: arbitrary bytes and
//! mutated valid files never panic and always give a value or an error of
//! the right kind; structurally valid input round-trips exactly.
//!
//! Covered: the recording reader (beyond the two arbitrary-bytes properties
//! in `tests/recording.rs`: writer -> reader round trips, mutated valid
//! files), `Config::parse`, `calib::file::parse`, `StateStore::load` of the
//! bias table, and the driver's register decoding (FIFO_SRC, STATUS, sample
//! bytes, the FIFO drain through a scripted bus).
//!
//! 256 cases per property by default (the suite stays fast in debug);
//! `PROPTEST_CASES=10000 cargo test --release --test proptest_parsers` for a
//! long run.

use std::path::Path;

use l3gd20::register::{FIFO_DEPTH, FifoSrcReg, OutXL, StatusReg};
use l3gd20::{
    Chip, FifoMode, FifoStatus, FullScale, Interface, L3gd20, OdrCode, Status, decode_fifo,
    decode_sample,
};
use l3gd20d::calib::{self, file::CalibFileError};
use l3gd20d::config::{Config, ConfigError};
use l3gd20d::pipeline::{BiasBin, BiasTable, Calibration, MotionBiasPoint};
use l3gd20d::recording::{Metadata, Record, RecordingError, RecordingReader, RecordingWriter};
use l3gd20d::state::{LoadOutcome, StateStore};
use proptest::prelude::*;

const SHIPPED_CONFIG: &str = include_str!("../config/l3gd20d.toml");

/// 256 unless `PROPTEST_CASES` says otherwise.
fn cases() -> ProptestConfig {
    let n = std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(256);
    ProptestConfig::with_cases(n)
}

// ------------------------------------------------------------ mutations

/// One edit of a valid text: what a careless editor, a truncated copy or a
/// flipped bit does to a file.
#[derive(Clone, Debug)]
enum Mutation {
    /// Replace the byte at (position % len) with this one.
    Flip(usize, u8),
    /// Insert these bytes at (position % (len + 1)).
    Insert(usize, Vec<u8>),
    /// Delete up to `n` bytes from (position % len).
    Delete(usize, usize),
    /// Cut the text at (position % (len + 1)).
    Truncate(usize),
    /// Replace line (index % lines) with this text.
    ReplaceLine(usize, String),
    /// Swap two lines.
    SwapLines(usize, usize),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        (any::<usize>(), any::<u8>()).prop_map(|(p, b)| Mutation::Flip(p, b)),
        (
            any::<usize>(),
            proptest::collection::vec(any::<u8>(), 1..12)
        )
            .prop_map(|(p, b)| Mutation::Insert(p, b)),
        (any::<usize>(), 1usize..40).prop_map(|(p, n)| Mutation::Delete(p, n)),
        any::<usize>().prop_map(Mutation::Truncate),
        (any::<usize>(), token_line()).prop_map(|(i, s)| Mutation::ReplaceLine(i, s)),
        (any::<usize>(), any::<usize>()).prop_map(|(a, b)| Mutation::SwapLines(a, b)),
    ]
}

/// Lines that look like what the parsers expect, half right: TOML keys with
/// odd values, CSV-ish rows, headers, comments.
fn token_line() -> impl Strategy<Value = String> {
    let value = prop_oneof![
        Just("nan".to_string()),
        Just("inf".to_string()),
        Just("-inf".to_string()),
        Just("1e308".to_string()),
        Just("-1".to_string()),
        Just("0".to_string()),
        Just("18446744073709551616".to_string()),
        Just("\"\"".to_string()),
        Just("[]".to_string()),
        Just("{}".to_string()),
        Just("true".to_string()),
        Just("\"mock\"".to_string()),
        any::<i64>().prop_map(|v| v.to_string()),
        any::<f64>().prop_map(|v| format!("{v:?}")),
        "[ -~]{0,12}",
    ];
    let key = prop_oneof![
        Just("odr_hz".to_string()),
        Just("bus".to_string()),
        Just("scale".to_string()),
        Just("tilt".to_string()),
        Just("enabled".to_string()),
        Just("fifo_watermark".to_string()),
        Just("startup_s".to_string()),
        "[a-z_]{1,12}",
    ];
    prop_oneof![
        (key, value).prop_map(|(k, v)| format!("{k} = {v}")),
        "\\[[a-z_.]{0,20}\\]?",
        "\\[\\[[a-z_]{0,12}\\]\\]",
        "[-0-9.,eE+naif# ]{0,40}",
        "# [a-z_]{1,8}=[ -~]{0,10}",
        "[ -~\u{e9}\u{feff}]{0,30}",
    ]
}

fn apply(text: &[u8], m: &Mutation) -> Vec<u8> {
    let mut t = text.to_vec();
    let len = t.len();
    match m {
        Mutation::Flip(p, b) if len > 0 => t[p % len] = *b,
        Mutation::Insert(p, b) => {
            let at = p % (len + 1);
            t.splice(at..at, b.iter().copied());
        }
        Mutation::Delete(p, n) if len > 0 => {
            let at = p % len;
            t.drain(at..(at + n).min(len));
        }
        Mutation::Truncate(p) => t.truncate(p % (len + 1)),
        Mutation::ReplaceLine(i, s) => {
            let mut lines: Vec<Vec<u8>> = t.split(|&c| c == b'\n').map(<[u8]>::to_vec).collect();
            let i = i % lines.len();
            lines[i] = s.as_bytes().to_vec();
            t = lines.join(&b'\n');
        }
        Mutation::SwapLines(a, b) => {
            let mut lines: Vec<Vec<u8>> = t.split(|&c| c == b'\n').map(<[u8]>::to_vec).collect();
            let n = lines.len();
            lines.swap(a % n, b % n);
            t = lines.join(&b'\n');
        }
        _ => {}
    }
    t
}

fn mutated(text: &str, ms: &[Mutation]) -> Vec<u8> {
    ms.iter()
        .fold(text.as_bytes().to_vec(), |t, m| apply(&t, m))
}

// ------------------------------------------------------------ recordings

fn read_all(bytes: &[u8]) -> Result<(Metadata, Vec<Record>), RecordingError> {
    let r = RecordingReader::new(bytes, "rec.csv")?;
    let meta = r.metadata().clone();
    let rows = r.collect::<Result<Vec<_>, _>>()?;
    Ok((meta, rows))
}

/// A metadata value the writer can represent: the format has no quoting, so
/// a value with whitespace goes on a line of its own and is trimmed, and a
/// value whose every word contains `=` would read back as several pairs
/// (`# k=a b=c`). So values are a single word, or several words of which at
/// least one has no `=`, without surrounding whitespace.
fn meta_value() -> impl Strategy<Value = String> {
    prop_oneof![
        "[!-~]{1,16}".prop_filter("a word without = on its own", |v| !v.contains('=')),
        "[a-z0-9.]{1,8}=[a-z0-9.=]{0,8}",
        (
            "[a-zA-Z0-9,.!?]{1,8}",
            "[ -~]{0,24}",
            "[a-zA-Z0-9,.!?]{1,8}"
        )
            .prop_map(|(a, mid, b)| format!("{a} {mid} {b}")),
    ]
}

fn metadata() -> impl Strategy<Value = Metadata> {
    let odr = prop_oneof![
        Just("95".to_string()),
        Just("760".to_string()),
        // Within the reader's plausible range, 10..=10000 Hz.
        (1_000u32..1_000_000).prop_map(|v| format!("{}", f64::from(v) / 100.0)),
    ];
    let fs = prop_oneof![Just(250u32), Just(500), Just(2000)];
    let extra = proptest::collection::vec(("[a-z_][a-z0-9_]{0,10}", meta_value()), 0..5);
    (odr, fs, extra).prop_map(|(odr, fs, extra)| {
        let mut m = Metadata::default();
        m.set("odr_hz", odr);
        m.set("fs_dps", fs);
        for (k, v) in extra {
            if m.get(&k).is_none() {
                m.set(&k, v);
            }
        }
        m
    })
}

/// Rows with nondecreasing time: (step ns, x, y, z, temp, truth in micro-degrees).
fn rows() -> impl Strategy<Value = Vec<(u64, [i16; 3], i8, Option<i64>)>> {
    proptest::collection::vec(
        (
            prop_oneof![
                Just(0u64),
                0u64..20_000_000,
                any::<u32>().prop_map(u64::from)
            ],
            any::<[i16; 3]>(),
            any::<i8>(),
            proptest::option::of(-1_000_000_000_000i64..1_000_000_000_000),
        ),
        0..60,
    )
}

proptest! {
    #![proptest_config(cases())]

    #[test]
    fn written_recordings_read_back_exactly(
        meta in metadata(),
        rows in rows(),
        with_truth in any::<bool>(),
        start_ns in 0u64..1_000_000_000_000_000,
    ) {
        let mut w = RecordingWriter::new(Vec::new(), &meta, with_truth).unwrap();
        let mut expected = Vec::new();
        let mut t_ns = start_ns;
        for (i, (step, raw, temp, truth_ud)) in rows.iter().enumerate() {
            t_ns += step;
            let truth = truth_ud.map(|u| u as f64 / 1e6);
            // Both writing paths: integer nanoseconds and shortest f64.
            if i % 2 == 0 {
                w.write_ns(t_ns, *raw, *temp, truth).unwrap();
            } else {
                let r = Record { t_s: t_ns as f64 / 1e9, raw: *raw, temp_raw: *temp, truth_heading_deg: truth };
                w.write(&r).unwrap();
            }
            expected.push(Record {
                t_s: t_ns as f64 / 1e9,
                raw: *raw,
                temp_raw: *temp,
                truth_heading_deg: if with_truth { truth } else { None },
            });
        }
        let bytes = w.finish().unwrap();
        let (back_meta, back) = read_all(&bytes).map_err(|e| {
            TestCaseError::fail(format!("{e}\n{}", String::from_utf8_lossy(&bytes)))
        })?;
        // Same pairs; the writer puts one-word values first (documented).
        let sorted = |m: Metadata| { let mut p = m.pairs; p.sort(); p };
        prop_assert_eq!(sorted(back_meta), sorted(meta));
        prop_assert_eq!(back, expected);
    }

    #[test]
    fn mutated_recordings_give_rows_or_a_located_error(
        meta in metadata(),
        rows in rows(),
        muts in proptest::collection::vec(mutation(), 1..4),
    ) {
        let mut w = RecordingWriter::new(Vec::new(), &meta, true).unwrap();
        let mut t_ns = 0;
        for (step, raw, temp, truth_ud) in &rows {
            t_ns += step;
            w.write_ns(t_ns, *raw, *temp, truth_ud.map(|u| u as f64 / 1e6)).unwrap();
        }
        let text = String::from_utf8(w.finish().unwrap()).unwrap();
        let bytes = mutated(&text, &muts);
        match read_all(&bytes) {
            Ok((_, rows)) => {
                for pair in rows.windows(2) {
                    prop_assert!(pair[1].t_s >= pair[0].t_s, "t_s went backwards: {pair:?}");
                }
                for r in &rows {
                    prop_assert!(r.t_s.is_finite());
                }
            }
            Err(e) => {
                prop_assert!(e.is_bad_input(), "{e}");
                let msg = e.to_string();
                prop_assert!(msg.starts_with("rec.csv"), "{msg}");
                if let Some(line) = e.line {
                    let lines = bytes.split(|&c| c == b'\n').count() as u64;
                    prop_assert!(line >= 1 && line <= lines + 1, "line {line} of {lines}: {msg}");
                }
            }
        }
    }
}

// ------------------------------------------------------------ config

fn parse_config(bytes: &[u8]) -> Option<Result<Config, ConfigError>> {
    let text = std::str::from_utf8(bytes).ok()?;
    Some(Config::parse(text, Path::new("l3gd20d.toml")))
}

/// Ok: valid, and its own serialisation parses back to it. Err: a usage
/// error (exit 2) naming the file.
fn check_config(result: Result<Config, ConfigError>) -> Result<(), TestCaseError> {
    match result {
        Ok(c) => {
            prop_assert!(c.validate().is_ok(), "parsed but invalid: {c:?}");
            let again = toml::to_string(&c).unwrap();
            let back = Config::parse(&again, Path::new("again.toml"))
                .map_err(|e| TestCaseError::fail(format!("{e:#}\n{again}")))?;
            prop_assert_eq!(back, c);
        }
        Err(e) => {
            prop_assert!(e.is_bad_input(), "not a usage error: {e:#}");
            let msg = format!("{e:#}");
            prop_assert!(msg.starts_with("l3gd20d.toml:"), "{msg}");
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(cases())]

    #[test]
    fn arbitrary_text_is_a_config_or_a_located_usage_error(text in "[ -~\n\t\u{e9}]{0,300}") {
        check_config(Config::parse(&text, Path::new("l3gd20d.toml")))?;
    }

    #[test]
    fn arbitrary_toml_lines_are_a_config_or_a_located_usage_error(
        lines in proptest::collection::vec(token_line(), 0..12)
    ) {
        check_config(Config::parse(&lines.join("\n"), Path::new("l3gd20d.toml")))?;
    }

    #[test]
    fn mutated_shipped_configs_are_a_config_or_a_located_usage_error(
        muts in proptest::collection::vec(mutation(), 1..4)
    ) {
        if let Some(r) = parse_config(&mutated(SHIPPED_CONFIG, &muts)) {
            check_config(r)?;
        }
    }
}

// ------------------------------------------------------------ calibration

const VALID_CALIBRATION: &str = "scale = [1.0, 0.99, 1.01]\nscale_tempco_per_c = 0.0001\n\
    tilt = [0.012, -0.03]\nbias_tempco_dps_per_c = 0.03\n\n\
    [[motion_bias]]\nvibration = 0.5\ntemperature_c = 0.0\noffset_dps = -0.63\n\n\
    [[motion_bias]]\nvibration = 2.0\ntemperature_c = 5.0\noffset_dps = -0.4\n";

fn check_calibration(result: Result<Calibration, CalibFileError>) -> Result<(), TestCaseError> {
    match result {
        Ok(c) => {
            prop_assert!(c.validate().is_ok(), "parsed but invalid: {c:?}");
            let again = toml::to_string(&c).unwrap();
            let back = calib::file::parse(&again, Path::new("again.toml"))
                .map_err(|e| TestCaseError::fail(format!("{e:#}\n{again}")))?;
            prop_assert_eq!(back, c);
        }
        Err(e) => {
            prop_assert!(e.is_bad_input(), "not a usage error: {e:#}");
            let msg = format!("{e:#}");
            // `unit.toml: why` or `unit.toml:LINE[:COL]: key: why`.
            prop_assert!(msg.starts_with("unit.toml:"), "{msg}");
        }
    }
    Ok(())
}

fn finite_or_odd_f64() -> impl Strategy<Value = f64> {
    prop_oneof![
        -2.0f64..2.0,
        Just(0.0),
        Just(-0.0),
        Just(f64::NAN),
        Just(f64::INFINITY),
        Just(f64::NEG_INFINITY),
        Just(f64::MAX),
        Just(f64::MIN_POSITIVE),
        any::<f64>(),
    ]
}

proptest! {
    #![proptest_config(cases())]

    #[test]
    fn arbitrary_text_is_a_calibration_or_a_usage_error(text in "[ -~\n\u{e9}]{0,200}") {
        check_calibration(calib::file::parse(&text, Path::new("unit.toml")))?;
    }

    #[test]
    fn mutated_calibrations_are_a_calibration_or_a_usage_error(
        muts in proptest::collection::vec(mutation(), 1..4)
    ) {
        let bytes = mutated(VALID_CALIBRATION, &muts);
        if let Ok(text) = std::str::from_utf8(&bytes) {
            check_calibration(calib::file::parse(text, Path::new("unit.toml")))?;
        }
    }

    #[test]
    fn calibrations_with_any_numbers_parse_exactly_when_valid(
        scale in [finite_or_odd_f64(), finite_or_odd_f64(), finite_or_odd_f64()],
        tilt in proptest::option::of([finite_or_odd_f64(), finite_or_odd_f64()]),
        tempco in proptest::option::of(finite_or_odd_f64()),
        points in proptest::collection::vec(
            (finite_or_odd_f64(), finite_or_odd_f64(), finite_or_odd_f64()), 0..4),
    ) {
        let c = Calibration {
            scale,
            scale_tempco_per_c: 0.0,
            tilt,
            bias_tempco_dps_per_c: tempco,
            motion_bias: points
                .into_iter()
                .map(|(vibration, temperature_c, offset_dps)| MotionBiasPoint {
                    vibration,
                    temperature_c,
                    offset_dps,
                })
                .collect(),
            ..Calibration::default()
        };
        let text = toml::to_string(&c).unwrap();
        let parsed = calib::file::parse(&text, Path::new("unit.toml"));
        prop_assert_eq!(parsed.is_ok(), c.validate().is_ok(), "{}", text);
        check_calibration(parsed)?;
    }
}

// ------------------------------------------------------------ state files

const STATE: &str = "bias-table";

fn envelope(table: &BiasTable) -> String {
    #[derive(serde::Serialize)]
    struct E<'a> {
        format: &'a str,
        version: u32,
        name: &'a str,
        saved_unix_s: u64,
        data: &'a BiasTable,
    }
    toml::to_string(&E {
        format: l3gd20d::state::FORMAT,
        version: l3gd20d::state::VERSION,
        name: STATE,
        saved_unix_s: 1,
        data: table,
    })
    .unwrap()
}

fn table() -> impl Strategy<Value = BiasTable> {
    proptest::collection::vec(
        (
            -60i32..100,
            [-20.0f64..20.0, -20.0f64..20.0, -20.0f64..20.0],
            0.0f64..3600.0,
        ),
        0..8,
    )
    .prop_map(|bins| {
        let mut bins: Vec<BiasBin> = bins
            .into_iter()
            .map(|(t, bias_dps, weight_s)| BiasBin {
                temp_c: f64::from(t),
                bias_dps,
                weight_s,
            })
            .collect();
        bins.sort_by(|a, b| a.temp_c.total_cmp(&b.temp_c));
        bins.dedup_by(|a, b| a.temp_c == b.temp_c);
        BiasTable { bins }
    })
}

/// Writes `bytes` as the state file, loads it, and checks the outcome: a
/// table, or the file moved aside whole (and the slot free again).
fn load_bytes(bytes: &[u8]) -> Result<Option<BiasTable>, TestCaseError> {
    let dir = tempfile::tempdir().unwrap();
    let store = StateStore::new(dir.path());
    std::fs::write(store.path_of(STATE), bytes).unwrap();
    match store.load::<BiasTable>(STATE) {
        LoadOutcome::Loaded(t) => Ok(Some(t)),
        LoadOutcome::Corrupt { moved_to, reason } => {
            prop_assert!(!reason.is_empty());
            let to = moved_to.ok_or_else(|| TestCaseError::fail("corrupt file not moved aside"))?;
            prop_assert!(!store.path_of(STATE).exists(), "corrupt file left in place");
            prop_assert_eq!(std::fs::read(&to).unwrap(), bytes);
            prop_assert!(matches!(
                store.load::<BiasTable>(STATE),
                LoadOutcome::Missing
            ));
            Ok(None)
        }
        other => Err(TestCaseError::fail(format!("unexpected outcome {other:?}"))),
    }
}

proptest! {
    #![proptest_config(cases())]

    #[test]
    fn arbitrary_bytes_in_the_state_file_load_or_are_moved_aside(
        bytes in proptest::collection::vec(any::<u8>(), 0..300)
    ) {
        load_bytes(&bytes)?;
    }

    #[test]
    fn valid_state_files_load_back_exactly(t in table()) {
        prop_assert_eq!(load_bytes(envelope(&t).as_bytes())?, Some(t));
    }

    #[test]
    fn mutated_state_files_load_or_are_moved_aside(
        t in table(),
        muts in proptest::collection::vec(mutation(), 1..4),
    ) {
        load_bytes(&mutated(&envelope(&t), &muts))?;
    }
}

// ------------------------------------------------------------ driver

#[test]
fn every_fifo_src_byte_decodes_consistently() {
    for v in 0..=255u8 {
        let s = FifoStatus::from_bits(v);
        let empty = v & FifoSrcReg::EMPTY != 0;
        let overrun = v & FifoSrcReg::OVRN != 0;
        let expected_level = if empty {
            0
        } else if overrun {
            FIFO_DEPTH as u8
        } else {
            v & FifoSrcReg::FSS_MASK
        };
        assert_eq!(s.level, expected_level, "FIFO_SRC {v:#010b}");
        assert!(usize::from(s.level) <= FIFO_DEPTH);
        assert_eq!(s.empty, empty, "FIFO_SRC {v:#010b}");
        assert_eq!(s.overrun, overrun, "FIFO_SRC {v:#010b}");
        assert_eq!(s.watermark, v & FifoSrcReg::WTM != 0, "FIFO_SRC {v:#010b}");
    }
}

#[test]
fn every_register_byte_decodes_into_its_fields() {
    for v in 0..=255u8 {
        let st = Status::from_bits(v);
        assert_eq!(st.raw, v);
        assert_eq!(st.xyz_overrun, v & StatusReg::ZYXOR != 0);
        assert_eq!(st.xyz_data_available, v & StatusReg::ZYXDA != 0);

        let fs = FullScale::from_bits(v);
        assert_eq!(FullScale::from_bits(fs.bits()), fs);
        assert_eq!(FullScale::from_dps(fs.dps()), Some(fs));

        if let Some(m) = FifoMode::from_bits(v) {
            assert_eq!(m.bits(), v & 0b111);
        } else {
            assert!(v & 0b111 >= 0b101, "FM {v:#05b} refused");
        }

        let odr = OdrCode::from_ctrl_reg1(v);
        assert_eq!(odr.bits(), v >> 6);
        assert_eq!(OdrCode::new(odr.bits()), Some(odr));

        match Chip::from_who_am_i(v) {
            Some(c) => assert_eq!(c.who_am_i(), v),
            None => assert!(![0xD4, 0xD7, 0xD3].contains(&v)),
        }
    }
}

/// A bus that answers FIFO_SRC with one byte and a burst with given bytes,
/// recording what the driver asked for.
struct ScriptedBus {
    fifo_src: u8,
    burst: Vec<u8>,
    burst_len_asked: Option<usize>,
}

impl Interface for ScriptedBus {
    type Error = std::convert::Infallible;

    fn write_register(&mut self, _reg: u8, _value: u8) -> Result<(), Self::Error> {
        Ok(())
    }

    fn read_register(&mut self, reg: u8) -> Result<u8, Self::Error> {
        Ok(if reg == FifoSrcReg::ADDR {
            self.fifo_src
        } else {
            0
        })
    }

    fn read_registers(&mut self, start: u8, buf: &mut [u8]) -> Result<(), Self::Error> {
        assert_eq!(start, OutXL::ADDR, "burst from the wrong register");
        self.burst_len_asked = Some(buf.len());
        for (i, b) in buf.iter_mut().enumerate() {
            *b = self.burst.get(i).copied().unwrap_or(0);
        }
        Ok(())
    }
}

proptest! {
    #![proptest_config(cases())]

    #[test]
    fn decode_fifo_agrees_with_decode_sample_on_any_bytes(
        bytes in proptest::collection::vec(any::<u8>(), 0..220),
        count in 0usize..40,
        out_len in 0usize..40,
    ) {
        let sentinel = [0x5A5Ai16, -7, 7];
        let mut out = vec![sentinel; out_len];
        let n = decode_fifo(&bytes, count, &mut out);
        prop_assert_eq!(n, count.min(bytes.len() / 6).min(out_len));
        for (i, o) in out.iter().enumerate() {
            if i < n {
                let chunk: [u8; 6] = bytes[6 * i..6 * i + 6].try_into().unwrap();
                prop_assert_eq!(*o, decode_sample(&chunk));
            } else {
                prop_assert_eq!(*o, sentinel, "wrote past the decoded count");
            }
        }
    }

    #[test]
    fn a_fifo_drain_reads_exactly_the_level_fifo_src_reports(
        fifo_src in any::<u8>(),
        burst in proptest::collection::vec(any::<u8>(), 6 * FIFO_DEPTH),
    ) {
        let bus = ScriptedBus { fifo_src, burst: burst.clone(), burst_len_asked: None };
        let mut drv = L3gd20::new(bus);
        let mut out = [[0i16; 3]; FIFO_DEPTH];
        let batch = drv.read_fifo(&mut out).unwrap();
        let st = FifoStatus::from_bits(fifo_src);
        prop_assert_eq!(batch.count, usize::from(st.level));
        prop_assert_eq!(batch.overrun, st.overrun);
        let asked = drv.release().burst_len_asked;
        prop_assert_eq!(asked, (batch.count > 0).then_some(6 * batch.count));
        for i in 0..batch.count {
            let chunk: [u8; 6] = burst[6 * i..6 * i + 6].try_into().unwrap();
            prop_assert_eq!(out[i], decode_sample(&chunk));
        }
    }
}
