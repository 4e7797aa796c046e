//! Recording format v1 (docs/architecture.md section 4): streaming reader and writer.
//!
//! ```text
//! # l3gd20 recording v1
//! # odr_hz=95 fs_dps=250
//! t_s,gx_raw,gy_raw,gz_raw,temp_raw
//! 0.000000,79,-11,69,16
//! ```
//!
//! [`RecordingReader`] streams a file row by row (its module documents what
//! it accepts beyond the letter of the format); [`RecordingWriter`] writes
//! one; [`heading_csv`] is the heading output CSV that `replay` writes.
//! Feeding a recording through the pipeline is [`crate::replay`]'s job.

mod error;
pub mod heading_csv;
mod metadata;
pub mod reader;

pub use error::{ErrorKind, RecordingError};
pub use heading_csv::{
    HEADING_CSV_HEADER, HEADING_CSV_MAGIC, HeadingCsvWriter, heading_csv_metadata,
    write_heading_row,
};
pub use metadata::{parse_metadata_line, sensitivity_dps};
pub use reader::RecordingReader;

use std::io::{self, Write};

/// The exact first line of a v1 recording.
pub const MAGIC: &str = "# l3gd20 recording v1";

/// The metadata of a recording: `key=value` pairs in file order. Unknown keys
/// are kept, never an error.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Metadata {
    pub pairs: Vec<(String, String)>,
}

impl Metadata {
    /// The value of the first pair with this key.
    pub fn get(&self, key: &str) -> Option<&str> {
        self.pairs
            .iter()
            .find(|(k, _)| k == key)
            .map(|(_, v)| v.as_str())
    }

    /// Sets a key (replacing its first occurrence, or appending).
    pub fn set(&mut self, key: &str, value: impl ToString) {
        let value = value.to_string();
        match self.pairs.iter_mut().find(|(k, _)| k == key) {
            Some(p) => p.1 = value,
            None => self.pairs.push((key.to_string(), value)),
        }
    }
}

/// One row of a recording.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Record {
    /// Seconds from the first sample.
    pub t_s: f64,
    pub raw: [i16; 3],
    pub temp_raw: i8,
    /// The simulator's (or another reference's) heading, if the file has it.
    pub truth_heading_deg: Option<f64>,
}

/// Writes a recording in format v1. Metadata goes on line 2 as
/// space-separated pairs when no value contains whitespace or `=`; a value
/// that does gets a line of its own (`# note=two hand turns`).
pub struct RecordingWriter<W: Write> {
    out: W,
    with_truth: bool,
    line: String,
}

impl<W: Write> RecordingWriter<W> {
    /// Writes the magic line, the metadata and the header. `with_truth` adds
    /// the `truth_heading_deg` column.
    pub fn new(mut out: W, meta: &Metadata, with_truth: bool) -> io::Result<Self> {
        writeln!(out, "{MAGIC}")?;
        let simple =
            |v: &str| !v.is_empty() && !v.contains(char::is_whitespace) && !v.contains('=');
        let (short, long): (Vec<_>, Vec<_>) = meta.pairs.iter().partition(|(_, v)| simple(v));
        if !short.is_empty() {
            let words: Vec<String> = short.iter().map(|(k, v)| format!("{k}={v}")).collect();
            writeln!(out, "# {}", words.join(" "))?;
        }
        for (k, v) in long {
            let v = v.replace(['\n', '\r'], " ");
            // A line whose words all contain `=` reads back as several pairs
            // (format v1), so such a value cannot be written as one pair.
            if v.split_whitespace().count() > 1 && v.split_whitespace().all(|w| w.contains('=')) {
                return Err(io::Error::new(
                    io::ErrorKind::InvalidInput,
                    format!(
                        "metadata {k}: the value {v:?} would read back as several key=value pairs"
                    ),
                ));
            }
            writeln!(out, "# {k}={v}")?;
        }
        let header = if with_truth {
            "t_s,gx_raw,gy_raw,gz_raw,temp_raw,truth_heading_deg"
        } else {
            "t_s,gx_raw,gy_raw,gz_raw,temp_raw"
        };
        writeln!(out, "{header}")?;
        Ok(RecordingWriter {
            out,
            with_truth,
            line: String::with_capacity(64),
        })
    }

    /// Writes one row with `t_s` given in integer nanoseconds, printed as an
    /// exact 9-decimal number (so parsing it back gives `ns as f64 / 1e9`).
    pub fn write_ns(
        &mut self,
        t_ns: u64,
        raw: [i16; 3],
        temp_raw: i8,
        truth: Option<f64>,
    ) -> io::Result<()> {
        use std::fmt::Write as _;
        self.line.clear();
        let _ = write!(
            self.line,
            "{}.{:09},{},{},{},{}",
            t_ns / 1_000_000_000,
            t_ns % 1_000_000_000,
            raw[0],
            raw[1],
            raw[2],
            temp_raw
        );
        self.finish_row(truth)
    }

    /// Writes one row with `t_s` in seconds (shortest representation that
    /// parses back to the same f64).
    pub fn write(&mut self, r: &Record) -> io::Result<()> {
        use std::fmt::Write as _;
        self.line.clear();
        let _ = write!(
            self.line,
            "{},{},{},{},{}",
            r.t_s, r.raw[0], r.raw[1], r.raw[2], r.temp_raw
        );
        self.finish_row(r.truth_heading_deg)
    }

    fn finish_row(&mut self, truth: Option<f64>) -> io::Result<()> {
        use std::fmt::Write as _;
        if self.with_truth {
            let _ = write!(self.line, ",{:.6}", truth.unwrap_or(f64::NAN));
        }
        self.line.push('\n');
        self.out.write_all(self.line.as_bytes())
    }

    /// Flushes and returns the inner writer.
    pub fn finish(mut self) -> io::Result<W> {
        self.out.flush()?;
        Ok(self.out)
    }

    /// Flushes buffered rows (the last row stays whole).
    pub fn flush(&mut self) -> io::Result<()> {
        self.out.flush()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_value_that_would_read_back_as_several_pairs_is_refused() {
        let mut m = Metadata::default();
        m.set("odr_hz", 95);
        m.set("note", "x=1 y=2");
        let err = RecordingWriter::new(Vec::new(), &m, false)
            .err()
            .expect("refused");
        assert!(err.to_string().contains("metadata note"), "{err}");
        // One word with `=` is fine: `# k=x=1` reads back as k -> "x=1".
        m.set("note", "x=1");
        assert!(RecordingWriter::new(Vec::new(), &m, false).is_ok());
    }

    #[test]
    fn writer_puts_simple_pairs_on_one_line_and_long_values_on_their_own() {
        let mut m = Metadata::default();
        m.set("odr_hz", 95);
        m.set("fs_dps", 250);
        m.set("note", "two hand turns, start not still");
        let mut w = RecordingWriter::new(Vec::new(), &m, true).unwrap();
        w.write_ns(1_500_000_000, [1, -2, 3], -4, Some(12.5))
            .unwrap();
        let text = String::from_utf8(w.finish().unwrap()).unwrap();
        assert_eq!(
            text,
            "# l3gd20 recording v1\n# odr_hz=95 fs_dps=250\n# note=two hand turns, start not still\n\
             t_s,gx_raw,gy_raw,gz_raw,temp_raw,truth_heading_deg\n1.500000000,1,-2,3,-4,12.500000\n"
        );
    }
}
