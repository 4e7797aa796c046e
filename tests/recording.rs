//! Recording format v1 (docs/architecture.md section 4): the reader against every
//! malformed case, the writer round trip, and the real recordings.

mod common;
use common::real_dir;

use std::path::{Path, PathBuf};

use l3gd20d::recording::{
    ErrorKind, Metadata, Record, RecordingError, RecordingReader, RecordingWriter,
};
use proptest::prelude::*;

const HEAD: &str =
    "# l3gd20 recording v1\n# odr_hz=95 fs_dps=250\nt_s,gx_raw,gy_raw,gz_raw,temp_raw\n";

fn open(text: &[u8]) -> Result<RecordingReader<&[u8]>, RecordingError> {
    RecordingReader::new(text, "data.csv")
}

/// Reads every row; the error if any.
fn read_all(text: &[u8]) -> Result<Vec<Record>, RecordingError> {
    open(text)?.collect()
}

fn err(text: &str) -> RecordingError {
    read_all(text.as_bytes()).expect_err("the input must be rejected")
}

fn rows(body: &str) -> String {
    format!("{HEAD}{body}")
}

#[test]
fn good_file_gives_metadata_and_rows() {
    let text = "# l3gd20 recording v1\n# odr_hz=95 fs_dps=250\n\
                # note=two hand turns, start not still\n# a plain comment\n\
                t_s,gx_raw,gy_raw,gz_raw,temp_raw\n0.000000,79,-11,69,16\n0.010526,-32768,32767,0,-128\n";
    let mut r = open(text.as_bytes()).unwrap();
    assert_eq!(r.odr_hz(), 95.0);
    assert_eq!(r.fs_dps(), 250);
    assert_eq!(r.sensitivity_dps(), 8.75e-3);
    assert_eq!(
        r.metadata().get("note"),
        Some("two hand turns, start not still")
    );
    assert_eq!(r.metadata().pairs.len(), 3);
    assert!(!r.has_truth());
    let a = r.next_record().unwrap().unwrap();
    assert_eq!(
        a,
        Record {
            t_s: 0.0,
            raw: [79, -11, 69],
            temp_raw: 16,
            truth_heading_deg: None
        }
    );
    let b = r.next_record().unwrap().unwrap();
    assert_eq!(b.raw, [-32768, 32767, 0]);
    assert_eq!(b.temp_raw, -128);
    assert_eq!(b.t_s, 0.010526);
    assert!(r.next_record().unwrap().is_none());
    assert!(r.next_record().unwrap().is_none());
}

#[test]
fn columns_come_in_any_order_and_unknown_ones_are_ignored() {
    let text = "# l3gd20 recording v1\n# fs_dps=2000\n# odr_hz=760\n\
                temp_raw,extra,gz_raw,truth_heading_deg,gy_raw,t_s,gx_raw\n\
                -3,hello,300,12.5,200,1.5,100\n4,,1,NaN,2,1.5,3\n";
    let mut r = open(text.as_bytes()).unwrap();
    assert!(r.has_truth());
    assert_eq!(r.sensitivity_dps(), 70e-3);
    let a = r.next_record().unwrap().unwrap();
    assert_eq!(
        a,
        Record {
            t_s: 1.5,
            raw: [100, 200, 300],
            temp_raw: -3,
            truth_heading_deg: Some(12.5)
        }
    );
    let b = r.next_record().unwrap().unwrap();
    assert_eq!(b.truth_heading_deg, None, "NaN truth is no truth");
}

#[test]
fn writer_output_reads_back_identically() {
    let mut m = Metadata::default();
    m.set("odr_hz", 95);
    m.set("fs_dps", 500);
    m.set("note", "a value with spaces = and an equals sign");
    let mut w = RecordingWriter::new(Vec::new(), &m, true).unwrap();
    let mut written = Vec::new();
    for i in 0..200u64 {
        let t_ns = i * 10_526_315;
        let raw = [i as i16 - 100, (i * 7) as i16, -(i as i16) * 3];
        let truth = if i == 5 { None } else { Some(i as f64 * 0.25) };
        w.write_ns(t_ns, raw, (i % 50) as i8 - 25, truth).unwrap();
        written.push(Record {
            t_s: t_ns as f64 / 1e9,
            raw,
            temp_raw: (i % 50) as i8 - 25,
            truth_heading_deg: truth,
        });
    }
    let r = Record {
        t_s: 2.5,
        raw: [1, 2, 3],
        temp_raw: 4,
        truth_heading_deg: Some(-1.5),
    };
    w.write(&r).unwrap();
    written.push(r);
    let bytes = w.finish().unwrap();
    let reader = open(&bytes).unwrap();
    assert_eq!(reader.metadata(), &m);
    assert_eq!(reader.fs_dps(), 500);
    let back: Vec<Record> = reader.collect::<Result<_, _>>().unwrap();
    assert_eq!(back, written);
}

#[test]
fn empty_file_is_rejected() {
    let e = err("");
    assert!(matches!(e.kind, ErrorKind::Empty));
    assert!(e.to_string().starts_with("data.csv: empty file"), "{e}");
}

#[test]
fn wrong_first_line_is_rejected() {
    let e =
        err("# l3gd20 recording v2\n# odr_hz=95 fs_dps=250\nt_s,gx_raw,gy_raw,gz_raw,temp_raw\n");
    assert!(matches!(e.kind, ErrorKind::BadMagic { .. }));
    assert_eq!(
        e.to_string(),
        "data.csv:1: expected the first line \"# l3gd20 recording v1\", found \"# l3gd20 recording v2\""
    );
}

#[test]
fn missing_first_line_is_rejected() {
    let e = err("# odr_hz=95 fs_dps=250\nt_s,gx_raw,gy_raw,gz_raw,temp_raw\n0,1,2,3,4\n");
    assert!(matches!(e.kind, ErrorKind::BadMagic { .. }));
    assert_eq!(e.line, Some(1));
}

#[test]
fn missing_odr_hz_is_rejected_at_the_header() {
    let e = err("# l3gd20 recording v1\n# fs_dps=250\nt_s,gx_raw,gy_raw,gz_raw,temp_raw\n");
    assert!(matches!(
        e.kind,
        ErrorKind::MissingMetadata { key: "odr_hz" }
    ));
    assert_eq!(e.line, Some(3));
    assert!(e.to_string().contains("missing metadata odr_hz"), "{e}");
}

#[test]
fn missing_fs_dps_is_rejected() {
    let e = err("# l3gd20 recording v1\n# odr_hz=95\nt_s,gx_raw,gy_raw,gz_raw,temp_raw\n");
    assert!(matches!(
        e.kind,
        ErrorKind::MissingMetadata { key: "fs_dps" }
    ));
}

#[test]
fn non_numeric_odr_hz_is_rejected_at_its_line() {
    let e = err(
        "# l3gd20 recording v1\n# source=x\n# odr_hz=fast fs_dps=250\nt_s,gx_raw,gy_raw,gz_raw,temp_raw\n",
    );
    assert!(matches!(
        e.kind,
        ErrorKind::BadMetadata { key: "odr_hz", .. }
    ));
    assert_eq!(
        e.to_string(),
        "data.csv:3: metadata odr_hz: expected a rate in 10..=10000 Hz, found \"fast\""
    );
}

#[test]
fn unsupported_fs_dps_is_rejected() {
    let e =
        err("# l3gd20 recording v1\n# odr_hz=95 fs_dps=245\nt_s,gx_raw,gy_raw,gz_raw,temp_raw\n");
    assert_eq!(
        e.to_string(),
        "data.csv:2: metadata fs_dps: expected 250, 500 or 2000, found \"245\""
    );
}

#[test]
fn missing_header_is_rejected() {
    let e = err("# l3gd20 recording v1\n# odr_hz=95 fs_dps=250\n");
    assert!(matches!(e.kind, ErrorKind::NoHeader));
    assert_eq!(e.line, Some(3));
}

#[test]
fn missing_required_column_is_rejected() {
    let e = err("# l3gd20 recording v1\n# odr_hz=95 fs_dps=250\nt_s,gx_raw,gy_raw,temp_raw\n");
    assert_eq!(
        e.to_string(),
        "data.csv:3: header: missing required column gz_raw"
    );
}

#[test]
fn duplicate_column_is_rejected() {
    let e = err(
        "# l3gd20 recording v1\n# odr_hz=95 fs_dps=250\nt_s,gx_raw,gy_raw,gz_raw,gx_raw,temp_raw\n",
    );
    assert!(matches!(e.kind, ErrorKind::DuplicateColumn { ref name } if name == "gx_raw"));
    assert_eq!(e.line, Some(3));
}

#[test]
fn duplicate_unknown_columns_are_ignored() {
    let text = "# l3gd20 recording v1\n# odr_hz=95 fs_dps=250\nt_s,x,gx_raw,gy_raw,gz_raw,x,temp_raw\n0,a,1,2,3,b,4\n";
    assert_eq!(read_all(text.as_bytes()).unwrap()[0].raw, [1, 2, 3]);
}

#[test]
fn non_integer_count_is_rejected_naming_the_column() {
    let e = err(&rows("0,1,2,3,4\n0.01,1,2.5,3,4\n"));
    assert_eq!(
        e.to_string(),
        "data.csv:5: column gy_raw: expected an integer in -32768..=32767, found \"2.5\""
    );
}

#[test]
fn out_of_range_count_is_rejected() {
    let e = err(&rows("0,1,2,40000,4\n"));
    assert_eq!(
        e.to_string(),
        "data.csv:4: column gz_raw: expected an integer in -32768..=32767, found \"40000\""
    );
    let e = err(&rows("0,-32769,2,3,4\n"));
    assert_eq!(e.column.as_deref(), Some("gx_raw"));
}

#[test]
fn out_of_range_temperature_is_rejected() {
    let e = err(&rows("0,1,2,3,128\n"));
    assert_eq!(
        e.to_string(),
        "data.csv:4: column temp_raw: expected an integer in -128..=127, found \"128\""
    );
}

#[test]
fn non_numeric_t_s_is_rejected() {
    let e = err(&rows("zero,1,2,3,4\n"));
    assert_eq!(
        e.to_string(),
        "data.csv:4: column t_s: expected a finite number of seconds within 1e9, found \"zero\""
    );
}

#[test]
fn nan_and_infinite_t_s_are_rejected() {
    for t in ["NaN", "inf", "-inf", "1e999"] {
        let e = err(&rows(&format!("{t},1,2,3,4\n")));
        assert_eq!(e.column.as_deref(), Some("t_s"), "{t}");
        assert!(matches!(e.kind, ErrorKind::BadValue { .. }), "{t}");
    }
}

#[test]
fn decreasing_t_s_is_rejected() {
    let e = err(&rows("0.5,1,2,3,4\n0.4,1,2,3,4\n"));
    assert!(matches!(e.kind, ErrorKind::Decreasing { .. }));
    assert_eq!(
        e.to_string(),
        "data.csv:5: column t_s: t_s goes backwards: expected at least 0.5 (the previous row), found 0.4"
    );
}

#[test]
fn equal_t_s_are_accepted() {
    let r = read_all(rows("0.5,1,2,3,4\n0.5,1,2,3,4\n0.6,1,2,3,4\n").as_bytes()).unwrap();
    assert_eq!(r.len(), 3);
}

#[test]
fn wrong_number_of_fields_is_rejected() {
    let e = err(&rows("0,1,2,3,4\n0.1,1,2,3\n"));
    assert_eq!(e.to_string(), "data.csv:5: expected 5 fields, found 4");
    let e = err(&rows("0,1,2,3,4,5\n"));
    assert!(matches!(
        e.kind,
        ErrorKind::FieldCount {
            expected: 5,
            found: 6
        }
    ));
}

#[test]
fn truncated_last_line_is_rejected_after_the_rows_before_it() {
    // A cut number, a missing field and a row that merely lacks its newline:
    // all look alike at the end of a file, so all are a truncated write.
    for tail in ["0.02,1,2,3", "0.02,1,2,3,", "0.02,1,2,3,4"] {
        let text = rows(&format!("0,1,2,3,4\n0.01,1,2,3,4\n{tail}"));
        let mut r = open(text.as_bytes()).unwrap();
        assert!(r.next_record().unwrap().is_some());
        assert!(r.next_record().unwrap().is_some());
        let e = r.next_record().unwrap_err();
        assert!(matches!(e.kind, ErrorKind::Truncated), "{tail}");
        assert_eq!(e.line, Some(6));
        assert!(e.to_string().starts_with("data.csv:6: truncated last line"));
    }
}

#[test]
fn last_comment_without_newline_is_fine() {
    let r = read_all(rows("0,1,2,3,4\n# end").as_bytes()).unwrap();
    assert_eq!(r.len(), 1);
}

#[test]
fn truncated_header_is_rejected() {
    let e = err("# l3gd20 recording v1\n# odr_hz=95 fs_dps=250\nt_s,gx_raw,gy_raw,gz_raw,temp_raw");
    assert!(matches!(e.kind, ErrorKind::Truncated));
}

#[test]
fn crlf_line_endings_are_accepted() {
    let text = rows("0,1,2,3,4\n0.01,5,6,7,8\n").replace('\n', "\r\n");
    let r = read_all(text.as_bytes()).unwrap();
    assert_eq!(r[1].raw, [5, 6, 7]);
    assert_eq!(r[1].temp_raw, 8);
}

#[test]
fn invalid_utf8_is_rejected_naming_the_line() {
    let mut text = rows("0,1,2,3,4\n").into_bytes();
    text.extend_from_slice(b"0.1,1,2,3,4,\xff\n");
    let e = read_all(&text).unwrap_err();
    assert!(matches!(e.kind, ErrorKind::InvalidUtf8 { byte: 13 }));
    assert_eq!(
        e.to_string(),
        "data.csv:5: invalid UTF-8 at byte 13 of the line"
    );

    let e = read_all(b"# l3gd20 recording v1\n# note=\xc3\x28\n").unwrap_err();
    assert!(matches!(e.kind, ErrorKind::InvalidUtf8 { .. }));
    assert_eq!(e.line, Some(2));
}

#[test]
fn comments_and_blank_lines_between_rows_are_skipped() {
    let r =
        read_all(rows("0,1,2,3,4\n\n# odr_hz=1000 is a comment here\n0.1,5,6,7,8\n").as_bytes())
            .unwrap();
    assert_eq!(r.len(), 2);
    let header_only = rows("");
    let mut reader = open(header_only.as_bytes()).unwrap();
    assert_eq!(reader.odr_hz(), 95.0);
    assert!(reader.next_record().unwrap().is_none());
}

#[test]
fn missing_file_is_a_bad_input_naming_it() {
    let e = RecordingReader::open(Path::new("/nonexistent/rec.csv"))
        .err()
        .unwrap();
    assert!(e.is_bad_input());
    assert!(
        e.to_string()
            .starts_with("/nonexistent/rec.csv: cannot open"),
        "{e}"
    );
}

#[test]
fn reader_stops_after_an_error() {
    let text = rows("0,1,2,3,4\nx,1,2,3,4\n0.2,1,2,3,4\n");
    let mut r = open(text.as_bytes()).unwrap();
    assert!(r.next().unwrap().is_ok());
    assert!(r.next().unwrap().is_err());
    assert!(r.next().is_none());
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..400)) {
        let _ = read_all(&bytes);
    }

    #[test]
    fn arbitrary_rows_after_a_good_header_never_panic(body in "[-0-9.,eE+naif#\r\n \u{e9}]{0,200}") {
        let text = rows(&body);
        let _ = read_all(text.as_bytes());
    }
}

#[test]
fn every_real_recording_parses() {
    let Some(dir) = real_dir() else { return };
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "csv"))
        .collect();
    files.sort();
    assert!(
        files.len() >= 7,
        "expected the 7 real recordings in {}",
        dir.display()
    );
    for f in files {
        let r = RecordingReader::open(&f).unwrap_or_else(|e| panic!("{e}"));
        assert!(r.metadata().get("source").is_some(), "{}", f.display());
        assert!(r.metadata().get("license").is_some(), "{}", f.display());
        let mut n = 0;
        for rec in r {
            rec.unwrap_or_else(|e| panic!("{e}"));
            n += 1;
        }
        assert!(n > 1000, "{}: {n} rows", f.display());
    }
}

#[test]
fn real_recording_metadata_lines_are_read_as_documented() {
    let Some(dir) = real_dir() else { return };
    let r = RecordingReader::open(&dir.join("f1tenth_DS3.csv")).unwrap();
    let m = r.metadata();
    assert_eq!(r.odr_hz(), 22.0);
    assert_eq!(r.fs_dps(), 250);
    assert!(r.has_truth());
    assert_eq!(m.get("temp_source"), Some("none; temp_raw is a constant 0"));
    assert_eq!(m.get("truth_net_change_deg"), Some("187.9"));
    let r = RecordingReader::open(&dir.join("mpu6050_rot_z_2x360ccw.csv")).unwrap();
    assert_eq!(r.metadata().get("expected_net_rotation_deg"), Some("720"));
    assert!(!r.has_truth());
}
