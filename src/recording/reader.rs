//! The streaming reader of recording format v1 (docs/architecture.md section 4).
//!
//! The reader holds one line in memory at a time, so a file of any size is
//! read in constant memory. What it accepts, beyond the letter of the format:
//!
//! - Line endings `\n` or `\r\n`. A UTF-8 byte-order mark before the magic
//!   line is skipped (Windows editors write one).
//! - Before the header, a `#` line is metadata when it holds `key=value`
//!   pairs (a key is non-empty and has no whitespace); a `#` line without
//!   such a pair is a comment. After the header every `#` line is a comment:
//!   metadata must precede the data so that [`RecordingReader::metadata`] is
//!   complete before the first row.
//! - Empty lines are skipped anywhere.
//! - Equal consecutive `t_s` are allowed (hosts that stamp on receipt give
//!   bursts of equal stamps); only a decrease is an error.
//! - The header and every row must end with a newline: a last line without
//!   one is a truncated write (a cut number can still look like a number,
//!   `-1001` cut to `-10`), so it is an error naming that line, after all
//!   the rows before it have been read. A comment without a newline is fine.
//! - An empty or `NaN` `truth_heading_deg` is "no truth for this row"
//!   (`None`), which is what [`super::RecordingWriter`] writes for it.
//!
//! Speed: a row is normally read in place from the input's buffer
//! ([`BufRead::fill_buf`], the newline found with `memchr`) and parsed in
//! one pass over its bytes (`parse_row_fast`), which accepts only the
//! plain form the writers produce (no spaces, no `+`, no exponent) and
//! gives exactly the values the full parser gives. Any other line (a
//! comment, a blank line, a line split across the buffer's end, anything
//! unusual or wrong) goes through the line-at-a-time path, which checks
//! everything and names file, line and column in its errors; the two paths
//! accept the same files and give the same rows.

use std::fs::File;
use std::io::{BufRead, BufReader, Read};
use std::path::Path;

use super::metadata::{parse_metadata_line, sensitivity_dps};
use super::{ErrorKind, MAGIC, Metadata, Record, RecordingError};

/// The longest line accepted (a guard against reading a whole binary file
/// without newlines into memory).
pub const MAX_LINE_BYTES: usize = 1 << 20;

/// The most metadata accepted before the header: pairs, and bytes of
/// metadata and comment lines (the reader keeps the pairs in memory).
pub const MAX_METADATA_PAIRS: usize = 1024;
pub const MAX_METADATA_BYTES: u64 = 256 << 10;
/// Largest |t_s| accepted, seconds (31 years): beyond it a stamp is a
/// wrong value, not a time (a step of 1e290 s integrates to nonsense).
pub const MAX_T_S: f64 = 1e9;
/// Largest step between consecutive rows' `t_s`, seconds (11.6 days): a
/// longer hole is not a gap in a recording but a wrong stamp.
pub const MAX_T_STEP_S: f64 = 1e6;

/// Buffer size of [`RecordingReader::open`]: large reads keep replay fast.
const OPEN_BUFFER_BYTES: usize = 1 << 18;

/// The columns the reader knows; all others are ignored.
pub const REQUIRED_COLUMNS: [&str; 5] = ["t_s", "gx_raw", "gy_raw", "gz_raw", "temp_raw"];
/// The optional truth column.
pub const TRUTH_COLUMN: &str = "truth_heading_deg";

/// What a column of the file is to the reader.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Role {
    T,
    Gyro(usize),
    Temp,
    Truth,
    Ignored,
}

/// A streaming reader of recording format v1. [`RecordingReader::new`]
/// reads and checks everything up to the header; rows then come one at a
/// time from [`RecordingReader::next_record`] or the iterator.
pub struct RecordingReader<R: BufRead> {
    input: R,
    file: String,
    meta: Metadata,
    odr_hz: f64,
    fs_dps: u32,
    roles: Vec<Role>,
    names: Vec<String>,
    has_truth: bool,
    line: Vec<u8>,
    line_no: u64,
    bytes_read: u64,
    prev_t: f64,
    done: bool,
    /// The line of each metadata pair.
    meta_lines: Vec<u64>,
}

impl RecordingReader<BufReader<File>> {
    /// Opens a file with a large read buffer.
    pub fn open(path: &Path) -> Result<Self, RecordingError> {
        let name = path.display().to_string();
        // A regular file, opened without blocking (a FIFO or a directory is
        // refused by name, not waited on or read as an error).
        let f = crate::bounded::open_regular(path).map_err(|e| RecordingError {
            file: name.clone(),
            line: None,
            column: None,
            kind: ErrorKind::Open(e),
        })?;
        Self::new(BufReader::with_capacity(OPEN_BUFFER_BYTES, f), name)
    }
}

impl<R: BufRead> RecordingReader<R> {
    /// Reads the magic line, the metadata and the header; `file` names the
    /// input in errors.
    pub fn new(input: R, file: impl Into<String>) -> Result<Self, RecordingError> {
        let mut r = RecordingReader {
            input,
            file: file.into(),
            meta: Metadata::default(),
            odr_hz: 0.0,
            fs_dps: 0,
            roles: Vec::new(),
            names: Vec::new(),
            has_truth: false,
            line: Vec::with_capacity(256),
            line_no: 0,
            bytes_read: 0,
            prev_t: f64::NEG_INFINITY,
            done: false,
            meta_lines: Vec::new(),
        };
        r.read_preamble()?;
        Ok(r)
    }

    fn err(&self, column: Option<&str>, kind: ErrorKind) -> RecordingError {
        RecordingError {
            file: self.file.clone(),
            line: (self.line_no > 0).then_some(self.line_no),
            column: column.map(str::to_string),
            kind,
        }
    }

    /// Reads the next line into `self.line` without its line ending.
    /// Returns `Ok(None)` at the end of the file, `Ok(Some(true))` for a line
    /// that ended with a newline, `Ok(Some(false))` for a last line without.
    fn read_line(&mut self) -> Result<Option<bool>, RecordingError> {
        self.line.clear();
        let limit = MAX_LINE_BYTES as u64 + 1;
        let n = match (&mut self.input)
            .take(limit)
            .read_until(b'\n', &mut self.line)
        {
            Ok(n) => n,
            Err(e) => {
                self.line_no += 1;
                return Err(self.err(None, ErrorKind::Read(e)));
            }
        };
        if n == 0 {
            return Ok(None);
        }
        self.line_no += 1;
        self.bytes_read += n as u64;
        let newline = self.line.last() == Some(&b'\n');
        if newline {
            self.line.pop();
            if self.line.last() == Some(&b'\r') {
                self.line.pop();
            }
        } else if n as u64 == limit {
            return Err(self.err(None, ErrorKind::LineTooLong));
        }
        Ok(Some(newline))
    }

    fn line_str(&self) -> Result<&str, RecordingError> {
        std::str::from_utf8(&self.line).map_err(|e| {
            self.err(
                None,
                ErrorKind::InvalidUtf8 {
                    byte: e.valid_up_to() + 1,
                },
            )
        })
    }

    fn read_preamble(&mut self) -> Result<(), RecordingError> {
        if self.read_line()?.is_none() {
            return Err(self.err(None, ErrorKind::Empty));
        }
        let first = self.line_str()?;
        let first = first.strip_prefix('\u{feff}').unwrap_or(first);
        if first != MAGIC {
            let found = first.chars().take(80).collect();
            return Err(self.err(None, ErrorKind::BadMagic { found }));
        }
        let mut meta_lines: Vec<u64> = Vec::new();
        loop {
            let Some(newline) = self.read_line()? else {
                self.line_no += 1;
                return Err(self.err(None, ErrorKind::NoHeader));
            };
            let text = self.line_str()?;
            if self.bytes_read > MAX_METADATA_BYTES {
                return Err(self.err(None, ErrorKind::MetadataTooLarge));
            }
            if let Some(comment) = text.strip_prefix('#') {
                if let Some(pairs) = parse_metadata_line(comment) {
                    if self.meta.pairs.len() + pairs.len() > MAX_METADATA_PAIRS {
                        return Err(self.err(None, ErrorKind::MetadataTooLarge));
                    }
                    meta_lines.extend(std::iter::repeat_n(self.line_no, pairs.len()));
                    self.meta.pairs.extend(pairs);
                }
                continue;
            }
            if text.trim().is_empty() {
                continue;
            }
            if !newline {
                return Err(self.err(None, ErrorKind::Truncated));
            }
            self.parse_header()?;
            break;
        }
        let header_line = self.line_no;
        self.meta_lines = meta_lines.clone();
        // A metadata error names the line of the bad pair, or the header
        // when the key is missing.
        let at = |r: &mut Self, key: &str, kind: ErrorKind| {
            let idx = r.meta.pairs.iter().position(|(k, _)| k == key);
            r.line_no = idx.map_or(header_line, |i| meta_lines[i]);
            let e = r.err(None, kind);
            r.line_no = header_line;
            e
        };
        self.odr_hz = match self.meta.odr_hz() {
            Ok(v) => v,
            Err(k) => return Err(at(self, "odr_hz", k)),
        };
        self.fs_dps = match self.meta.fs_dps() {
            Ok(v) => v,
            Err(k) => return Err(at(self, "fs_dps", k)),
        };
        Ok(())
    }

    fn parse_header(&mut self) -> Result<(), RecordingError> {
        let text = std::str::from_utf8(&self.line).expect("checked by line_str");
        let mut roles = Vec::new();
        let mut names = Vec::new();
        for name in text.split(',') {
            let name = name.trim();
            let role = match name {
                "t_s" => Role::T,
                "gx_raw" => Role::Gyro(0),
                "gy_raw" => Role::Gyro(1),
                "gz_raw" => Role::Gyro(2),
                "temp_raw" => Role::Temp,
                TRUTH_COLUMN => Role::Truth,
                _ => Role::Ignored,
            };
            if role != Role::Ignored && roles.contains(&role) {
                let e = ErrorKind::DuplicateColumn {
                    name: name.to_string(),
                };
                return Err(self.err(None, e));
            }
            roles.push(role);
            names.push(name.to_string());
        }
        for name in REQUIRED_COLUMNS {
            if !names.iter().any(|n| n == name) {
                return Err(self.err(None, ErrorKind::MissingColumn { name }));
            }
        }
        self.has_truth = roles.contains(&Role::Truth);
        self.roles = roles;
        self.names = names;
        Ok(())
    }

    /// The metadata pairs, in file order.
    pub fn metadata(&self) -> &Metadata {
        &self.meta
    }

    /// The line of the first metadata pair with this key.
    pub fn metadata_line(&self, key: &str) -> Option<u64> {
        let i = self.meta.pairs.iter().position(|(k, _)| k == key)?;
        self.meta_lines.get(i).copied()
    }

    /// The nominal output data rate (`odr_hz`), checked at open.
    pub fn odr_hz(&self) -> f64 {
        self.odr_hz
    }

    /// The full scale (`fs_dps`), checked at open: 250, 500 or 2000.
    pub fn fs_dps(&self) -> u32 {
        self.fs_dps
    }

    /// The L3GD20 sensitivity of the file's full scale, deg/s per count.
    pub fn sensitivity_dps(&self) -> f64 {
        sensitivity_dps(self.fs_dps).expect("fs_dps checked at open")
    }

    /// True when the file has a `truth_heading_deg` column.
    pub fn has_truth(&self) -> bool {
        self.has_truth
    }

    /// The column names of the header, in file order.
    pub fn columns(&self) -> &[String] {
        &self.names
    }

    /// The file's name as given.
    pub fn file(&self) -> &str {
        &self.file
    }

    /// Bytes consumed so far (for progress against the file's length).
    pub fn bytes_read(&self) -> u64 {
        self.bytes_read
    }

    /// The next row, `Ok(None)` at the end of the file. After an error the
    /// reader is finished and returns `Ok(None)`.
    pub fn next_record(&mut self) -> Result<Option<Record>, RecordingError> {
        if self.done {
            return Ok(None);
        }
        let r = self.next_record_inner();
        if !matches!(r, Ok(Some(_))) {
            self.done = true;
        }
        r
    }

    /// The fast path: the next row, when it is a plain data row that lies
    /// whole in the input's buffer; `None` leaves the input untouched for
    /// the full path (which also reports any read error).
    fn fast_row(&mut self) -> Option<Record> {
        let buf = self.input.fill_buf().ok()?;
        let end = memchr::memchr(b'\n', buf)?;
        if end > MAX_LINE_BYTES {
            return None;
        }
        let line = &buf[..end];
        let line = line.strip_suffix(b"\r").unwrap_or(line);
        if matches!(line.first(), None | Some(b'#')) {
            return None;
        }
        let rec = parse_row_fast(line, &self.roles)?;
        // A decrease, a time beyond MAX_T_S or a step beyond MAX_T_STEP_S
        // is the full path's error to report (the fast parse gives no NaN,
        // and `prev_t` starts at minus infinity).
        if rec.t_s < self.prev_t
            || rec.t_s.abs() > MAX_T_S
            || (self.prev_t.is_finite() && rec.t_s - self.prev_t > MAX_T_STEP_S)
        {
            return None;
        }
        self.input.consume(end + 1);
        self.line_no += 1;
        self.bytes_read += end as u64 + 1;
        self.prev_t = rec.t_s;
        Some(rec)
    }

    fn next_record_inner(&mut self) -> Result<Option<Record>, RecordingError> {
        if let Some(rec) = self.fast_row() {
            return Ok(Some(rec));
        }
        loop {
            let Some(newline) = self.read_line()? else {
                return Ok(None);
            };
            match self.line.first() {
                Some(b'#') => {
                    self.line_str()?;
                    continue;
                }
                None => continue,
                Some(_) => {}
            }
            if self.line.iter().all(u8::is_ascii_whitespace) {
                continue;
            }
            if !newline {
                return Err(self.err(None, ErrorKind::Truncated));
            }
            return self.parse_row().map(Some);
        }
    }

    fn parse_row(&mut self) -> Result<Record, RecordingError> {
        let text = self.line_str()?;
        let mut rec = Record::default();
        let mut t_s = f64::NAN;
        let mut n = 0;
        for field in text.split(',') {
            let Some(&role) = self.roles.get(n) else {
                n += 1;
                continue;
            };
            let col = n;
            n += 1;
            let bad = |expected: &'static str| {
                let found = field.chars().take(40).collect();
                self.err(
                    Some(&self.names[col]),
                    ErrorKind::BadValue { expected, found },
                )
            };
            match role {
                Role::T => {
                    t_s = match parse_f64(field.trim()) {
                        Ok(x) if x.is_finite() && x.abs() <= MAX_T_S => x,
                        _ => return Err(bad("a finite number of seconds within 1e9")),
                    }
                }
                Role::Gyro(i) => {
                    rec.raw[i] = parse_int(field, i16::MIN as i32, i16::MAX as i32)
                        .ok_or_else(|| bad("an integer in -32768..=32767"))?
                        as i16
                }
                Role::Temp => {
                    rec.temp_raw = parse_int(field, i8::MIN as i32, i8::MAX as i32)
                        .ok_or_else(|| bad("an integer in -128..=127"))?
                        as i8
                }
                Role::Truth => {
                    let f = field.trim();
                    rec.truth_heading_deg = if f.is_empty() {
                        None
                    } else {
                        match parse_f64(f) {
                            Ok(x) if x.is_nan() => None,
                            Ok(x) if x.is_finite() => Some(x),
                            _ => return Err(bad("a finite number of degrees, empty or NaN")),
                        }
                    }
                }
                Role::Ignored => {}
            }
        }
        if n != self.roles.len() {
            let e = ErrorKind::FieldCount {
                expected: self.roles.len(),
                found: n,
            };
            return Err(self.err(None, e));
        }
        if t_s < self.prev_t {
            let e = ErrorKind::Decreasing {
                previous: self.prev_t,
                found: t_s,
            };
            return Err(self.err(Some("t_s"), e));
        }
        if self.prev_t.is_finite() && t_s - self.prev_t > MAX_T_STEP_S {
            let found = field_text(t_s);
            return Err(self.err(
                Some("t_s"),
                ErrorKind::BadValue {
                    expected: "a step of at most 1e6 s from the previous row",
                    found,
                },
            ));
        }
        self.prev_t = t_s;
        rec.t_s = t_s;
        Ok(rec)
    }
}

impl<R: BufRead> Iterator for RecordingReader<R> {
    type Item = Result<Record, RecordingError>;

    fn next(&mut self) -> Option<Self::Item> {
        self.next_record().transpose()
    }
}

fn field_text(v: f64) -> String {
    crate::pipeline::calibration::show(v)
}

/// Parses a row of the plain form (`0.123456789,-12,3,40,25,-1.500000`)
/// in one pass over its bytes: every field of `roles` in order and nothing
/// after the last, numbers without spaces or exponent; a truth that is
/// empty or `NaN`; ignored columns ASCII. `None` for anything else, which
/// the full path then reads (where both accept a field they give the same
/// value, so which path read a row never shows).
fn parse_row_fast(line: &[u8], roles: &[Role]) -> Option<Record> {
    let mut rec = Record::default();
    let mut t_s = None;
    let mut c = Cursor { b: line, i: 0 };
    for (k, &role) in roles.iter().enumerate() {
        match role {
            Role::T => t_s = Some(c.decimal()?),
            Role::Gyro(i) => rec.raw[i] = c.int(i16::MIN.into(), i16::MAX.into())? as i16,
            Role::Temp => rec.temp_raw = c.int(i8::MIN.into(), i8::MAX.into())? as i8,
            Role::Truth => {
                rec.truth_heading_deg = match c.peek() {
                    None | Some(b',') => None,
                    Some(b'N') => {
                        c.literal(b"NaN")?;
                        None
                    }
                    Some(_) => Some(c.decimal()?),
                }
            }
            Role::Ignored => c.skip_ascii(),
        }
        // After the last column the line must end; before it, a comma.
        if k + 1 == roles.len() {
            if c.i != line.len() {
                return None;
            }
        } else {
            c.literal(b",")?;
        }
    }
    rec.t_s = t_s?;
    Some(rec)
}

/// A position in a line, for [`parse_row_fast`]. Each parser stops at the
/// first byte that is not part of its field (the comma, normally).
struct Cursor<'a> {
    b: &'a [u8],
    i: usize,
}

impl Cursor<'_> {
    fn peek(&self) -> Option<u8> {
        self.b.get(self.i).copied()
    }

    fn literal(&mut self, s: &[u8]) -> Option<()> {
        let end = self.i + s.len();
        (self.b.get(self.i..end)? == s).then(|| self.i = end)
    }

    /// Digits from here as an integer (wrapping: the caller bounds the
    /// count) and their count.
    fn digits(&mut self) -> (u64, usize) {
        let start = self.i;
        let mut n: u64 = 0;
        while let Some(d) = self.b.get(self.i).map(|c| c.wrapping_sub(b'0'))
            && d <= 9
        {
            n = n.wrapping_mul(10).wrapping_add(u64::from(d));
            self.i += 1;
        }
        (n, self.i - start)
    }

    /// An optional `-`, then 1-6 digits, in `min..=max` (what `parse_int`
    /// gives for the same text).
    fn int(&mut self, min: i32, max: i32) -> Option<i32> {
        let neg = self.peek() == Some(b'-');
        self.i += usize::from(neg);
        let (n, count) = self.digits();
        if count == 0 || count > 6 {
            return None;
        }
        let v = if neg { -(n as i32) } else { n as i32 };
        (min..=max).contains(&v).then_some(v)
    }

    /// An optional sign, digits with at most one `.`, 1-15 digits in all:
    /// the value [`parse_plain_decimal`] (and so `str::parse`) gives.
    fn decimal(&mut self) -> Option<f64> {
        let neg = self.peek() == Some(b'-');
        self.i += usize::from(matches!(self.peek(), Some(b'-' | b'+')));
        let (whole, whole_digits) = self.digits();
        let (frac, frac_digits) = if self.peek() == Some(b'.') {
            self.i += 1;
            // A stamp has 9 decimals: 8 of them in one step.
            let start = self.i;
            let mut n = 0;
            if let Some(v) = self.b.get(start..start + 8).and_then(eight_digits) {
                n = v;
                self.i += 8;
            }
            let (tail, tail_digits) = self.digits();
            let count = self.i - start;
            if count > 15 {
                return None;
            }
            (n * POW10_U64[tail_digits] + tail, count)
        } else {
            (0, 0)
        };
        let digits = whole_digits + frac_digits;
        if digits == 0 || digits > 15 {
            return None;
        }
        let n = whole * POW10_U64[frac_digits] + frac;
        let v = n as f64 / POW10[frac_digits];
        Some(if neg { -v } else { v })
    }

    /// An ignored field: up to the next comma, which must be ASCII (the
    /// full path checks UTF-8; anything else is its to read).
    fn skip_ascii(&mut self) {
        while let Some(&c) = self.b.get(self.i)
            && c != b','
            && c.is_ascii()
        {
            self.i += 1;
        }
    }
}

/// The value of 8 ASCII digits, `None` if any byte is not a digit (the
/// usual SWAR conversion: pairs, then quads, then the eight).
fn eight_digits(b: &[u8]) -> Option<u64> {
    let v = u64::from_le_bytes(b.try_into().ok()?);
    let x = v.wrapping_sub(0x3030_3030_3030_3030);
    // A byte below '0' borrows (high nibble set), one above '9' reaches
    // 0x10 when 6 is added: either way a high nibble is set.
    if (x | x.wrapping_add(0x0606_0606_0606_0606)) & 0xF0F0_F0F0_F0F0_F0F0 != 0 {
        return None;
    }
    let x = (x.wrapping_mul(10) + (x >> 8)) & 0x00FF_00FF_00FF_00FF;
    let x = (x.wrapping_mul(100) + (x >> 16)) & 0x0000_FFFF_0000_FFFF;
    Some((x.wrapping_mul(10_000) + (x >> 32)) & 0xFFFF_FFFF)
}

/// Exact powers of ten up to 10^15, as f64 and as integers.
const POW10: [f64; 16] = [
    1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15,
];
const POW10_U64: [u64; 16] = {
    let mut t = [1u64; 16];
    let mut k = 1;
    while k < 16 {
        t[k] = t[k - 1] * 10;
        k += 1;
    }
    t
};

/// Parses a decimal integer (optional sign, surrounding spaces allowed) in
/// `min..=max`, by hand (the full path).
fn parse_int(field: &str, min: i32, max: i32) -> Option<i32> {
    let b = field.trim_ascii().as_bytes();
    let (neg, digits) = match b.first()? {
        b'-' => (true, &b[1..]),
        b'+' => (false, &b[1..]),
        _ => (false, b),
    };
    // Six digits already exceed any i16 unless they are leading zeros;
    // the cap keeps the accumulator from overflowing.
    if digits.is_empty() || digits.len() > 9 {
        return None;
    }
    let mut v: i32 = 0;
    for &d in digits {
        let d = d.wrapping_sub(b'0');
        if d > 9 {
            return None;
        }
        v = v * 10 + i32::from(d);
    }
    let v = if neg { -v } else { v };
    (min..=max).contains(&v).then_some(v)
}

/// Parses a number exactly as `str::parse::<f64>` does, with a fast path
/// for plain decimals of at most 15 digits (the rows of a recording): the
/// digits as an exact integer divided by an exact power of ten is one
/// correctly rounded operation, the same value the full parser finds.
fn parse_f64(s: &str) -> Result<f64, std::num::ParseFloatError> {
    match parse_plain_decimal(s.as_bytes()) {
        Some(v) => Ok(v),
        None => s.parse::<f64>(),
    }
}

/// The fast path of [`parse_f64`]: an optional sign, then digits with at
/// most one `.`, at most 15 digits in all; `None` for any other text.
fn parse_plain_decimal(b: &[u8]) -> Option<f64> {
    let (neg, body) = match b.first() {
        Some(b'-') => (true, &b[1..]),
        Some(b'+') => (false, &b[1..]),
        _ => (false, b),
    };
    let mut n: u64 = 0;
    let mut digits = 0usize;
    let mut frac_digits = 0usize;
    let mut dot = false;
    let mut plain = !body.is_empty() && body.len() <= 16;
    if plain {
        for &c in body {
            match c {
                b'0'..=b'9' => {
                    n = n * 10 + u64::from(c - b'0');
                    digits += 1;
                    frac_digits += usize::from(dot);
                }
                b'.' if !dot => dot = true,
                _ => {
                    plain = false;
                    break;
                }
            }
        }
    }
    if plain && digits > 0 && digits <= 15 {
        let v = n as f64 / POW10[frac_digits];
        return Some(if neg { -v } else { v });
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn same_as_std(s: &str) -> bool {
        match (parse_f64(s), s.parse::<f64>()) {
            (Ok(a), Ok(b)) => a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan()),
            (Err(_), Err(_)) => true,
            _ => false,
        }
    }

    #[test]
    fn parse_f64_agrees_with_std_on_edge_cases() {
        for s in [
            "0",
            "-0",
            "+0",
            "0.",
            ".5",
            "-.5",
            ".",
            "-",
            "",
            "1.2.3",
            "0.010526315",
            "123456789012345",
            "1234567890123456",
            "0.000000000000001",
            "1e5",
            "NaN",
            "inf",
            "-infinity",
            "0x10",
            "1_0",
            "99999.9999999999",
            "0.30000000000000004",
            "12.5 ",
            " 1",
        ] {
            assert!(same_as_std(s), "{s:?}");
        }
    }

    proptest! {
        #[test]
        fn parse_f64_agrees_with_std_on_decimals(s in "[-+]?[0-9]{0,9}(\\.[0-9]{0,9})?") {
            prop_assert!(same_as_std(&s), "{:?}", s);
        }

        #[test]
        fn parse_f64_agrees_with_std_on_any_text(s in "[-+.0-9eE]{0,20}") {
            prop_assert!(same_as_std(&s), "{:?}", s);
        }

        #[test]
        fn parse_f64_agrees_with_std_on_printed_floats(x in proptest::num::f64::ANY) {
            let s = format!("{x}");
            prop_assert!(same_as_std(&s), "{:?}", s);
        }
    }

    /// Every row of `text` read with a 1-byte buffer (no line is ever whole
    /// in it: the full path only) and with a large one (the fast path where
    /// it applies): the same rows, or the same error.
    fn both_paths(text: &[u8]) -> (String, String) {
        let read = |cap: usize| {
            let input = std::io::BufReader::with_capacity(cap, text);
            match RecordingReader::new(input, "t.csv") {
                Err(e) => format!("open: {e}"),
                Ok(r) => {
                    let mut out = String::new();
                    for row in r {
                        match row {
                            Ok(rec) => out.push_str(&format!(
                                "{:?} {:?} {} {:?}\n",
                                rec.t_s.to_bits(),
                                rec.raw,
                                rec.temp_raw,
                                rec.truth_heading_deg.map(f64::to_bits)
                            )),
                            Err(e) => out.push_str(&format!("error: {e}\n")),
                        }
                    }
                    out
                }
            }
        };
        (read(1), read(1 << 16))
    }

    const HEAD: &str = "# l3gd20 recording v1\n# odr_hz=95 fs_dps=250\n";

    #[test]
    fn fast_and_full_paths_agree_on_odd_rows() {
        let rows = [
            "0.5,1,2,3,4,1.5",
            "0.5, 1,2,3,4,1.5",
            "+0.6,+1,2,3,4,",
            "0.7,1,2,3,4,NaN",
            "0.8,1,2,3,4,nan",
            "0.9,-32768,32767,0,-128,-0.000001",
            "1.000000001,0,0,0,127,123456789.012345",
            "1.0000000012345678,0,0,0,0,1",
            "1.1,000001,0,0,0,1",
            "1.2,1,2,3,4,1e3",
            "1.3,1,2,3,4,1.5,",
            "1.4,1,2,3,4",
            "1.5,32768,0,0,0,1",
            "1.6,1,2,3,128,1",
            "1.55,1,2,3,4,1",
            "2.,1,2,3,4,.5",
            ".,1,2,3,4,1",
            "3,1,2,3,4,1\r",
            "# comment",
            "",
            "4,-,2,3,4,1",
            "5,1,2,3,4,-",
            "6,1,2,3,4,NaNx",
        ];
        for (k, row) in rows.iter().enumerate() {
            let text = format!(
                "{HEAD}t_s,gx_raw,gy_raw,gz_raw,temp_raw,truth_heading_deg\n0,0,0,0,0,0\n{row}\n9,0,0,0,0,0\n"
            );
            let (full, fast) = both_paths(text.as_bytes());
            assert_eq!(full, fast, "row {k}: {row:?}");
        }
        let mut text = format!(
            "{HEAD}t_s,note,gx_raw,gy_raw,gz_raw,temp_raw\n0,caf\u{e9},1,2,3,4\n1,x,1,2,3,4\n2,"
        )
        .into_bytes();
        text.extend_from_slice(b"\xff,1,2,3,4\n");
        let (full, fast) = both_paths(&text);
        assert_eq!(full, fast);
    }

    proptest! {
        #[test]
        fn fast_and_full_paths_agree_on_random_rows(
            rows in proptest::collection::vec(
                ("[-+]?[0-9]{0,10}(\\.[0-9]{0,17})?", "[-+ ]?[0-9]{0,7}", "-?[0-9]{1,3}", "[-+]?[0-9.]{0,12}|NaN|"),
                1..20,
            ),
        ) {
            let mut text = format!("{HEAD}t_s,gx_raw,gy_raw,gz_raw,temp_raw,truth_heading_deg\n");
            for (t, g, temp, truth) in &rows {
                text.push_str(&format!("{t},{g},-5,{g},{temp},{truth}\n"));
            }
            let (full, fast) = both_paths(text.as_bytes());
            prop_assert_eq!(full, fast);
        }

        #[test]
        fn eight_digits_is_the_integer_of_eight_digits(n in 0u64..100_000_000) {
            let s = format!("{n:08}");
            prop_assert_eq!(eight_digits(s.as_bytes()), Some(n));
        }

        #[test]
        fn eight_digits_refuses_any_other_byte(s in proptest::collection::vec(any::<u8>(), 8)) {
            let digits = s.iter().all(u8::is_ascii_digit);
            prop_assert_eq!(eight_digits(&s).is_some(), digits);
        }
    }

    #[test]
    fn parse_int_accepts_the_full_range_and_nothing_else() {
        assert_eq!(parse_int("-32768", -32768, 32767), Some(-32768));
        assert_eq!(parse_int("32767", -32768, 32767), Some(32767));
        assert_eq!(parse_int(" +7 ", -32768, 32767), Some(7));
        assert_eq!(parse_int("000000012", -128, 127), Some(12));
        assert_eq!(parse_int("32768", -32768, 32767), None);
        assert_eq!(parse_int("-129", -128, 127), None);
        assert_eq!(parse_int("1.0", -128, 127), None);
        assert_eq!(parse_int("", -128, 127), None);
        assert_eq!(parse_int("-", -128, 127), None);
        assert_eq!(parse_int("9999999999", -128, 127), None);
        assert_eq!(parse_int("1e3", -32768, 32767), None);
    }

    #[test]
    fn metadata_line_with_all_words_paired_holds_several_pairs() {
        let p = parse_metadata_line(" odr_hz=95 fs_dps=250").unwrap();
        assert_eq!(
            p,
            vec![
                ("odr_hz".to_string(), "95".to_string()),
                ("fs_dps".to_string(), "250".to_string())
            ]
        );
    }

    #[test]
    fn metadata_line_with_a_plain_word_holds_one_pair_to_the_end() {
        let p = parse_metadata_line(" note=two hand turns, a=b").unwrap();
        assert_eq!(
            p,
            vec![("note".to_string(), "two hand turns, a=b".to_string())]
        );
        let p = parse_metadata_line(" temp_source=none; temp_raw is 0").unwrap();
        assert_eq!(p[0].1, "none; temp_raw is 0");
    }

    #[test]
    fn hash_line_without_a_key_is_a_comment() {
        assert_eq!(parse_metadata_line(" just words"), None);
        assert_eq!(parse_metadata_line(""), None);
        assert_eq!(parse_metadata_line(" a comment, x=1"), None);
        assert_eq!(parse_metadata_line(" =5"), None);
    }

    #[test]
    fn typed_metadata_checks_values() {
        let mut m = Metadata::default();
        assert!(matches!(
            m.odr_hz(),
            Err(ErrorKind::MissingMetadata { key: "odr_hz" })
        ));
        m.set("odr_hz", "0");
        assert!(matches!(m.odr_hz(), Err(ErrorKind::BadMetadata { .. })));
        m.set("odr_hz", "94.7");
        assert_eq!(m.odr_hz().unwrap(), 94.7);
        m.set("fs_dps", "245");
        assert!(matches!(m.fs_dps(), Err(ErrorKind::BadMetadata { .. })));
        m.set("fs_dps", "2000");
        assert_eq!(m.fs_dps().unwrap(), 2000);
    }
}
