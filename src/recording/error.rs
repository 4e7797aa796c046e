//! The reader's errors: what went wrong ([`ErrorKind`]) and where
//! ([`RecordingError`]: file, line, column).

use std::fmt;
use std::io;

use super::MAGIC;
use super::reader::MAX_LINE_BYTES;

/// What went wrong, without the place (that is in [`RecordingError`]).
#[derive(Debug)]
pub enum ErrorKind {
    /// The file could not be opened.
    Open(io::Error),
    /// Reading failed part-way (not the file's fault).
    Read(io::Error),
    Empty,
    BadMagic {
        found: String,
    },
    MissingMetadata {
        key: &'static str,
    },
    BadMetadata {
        key: &'static str,
        expected: &'static str,
        found: String,
    },
    NoHeader,
    MissingColumn {
        name: &'static str,
    },
    DuplicateColumn {
        name: String,
    },
    FieldCount {
        expected: usize,
        found: usize,
    },
    BadValue {
        expected: &'static str,
        found: String,
    },
    Decreasing {
        previous: f64,
        found: f64,
    },
    /// The last line has no newline.
    Truncated,
    InvalidUtf8 {
        byte: usize,
    },
    LineTooLong,
    /// More metadata than [`super::reader::MAX_METADATA_BYTES`] or
    /// [`super::reader::MAX_METADATA_PAIRS`].
    MetadataTooLarge,
}

/// An error in a recording, naming the file, line and column at fault.
#[derive(Debug)]
pub struct RecordingError {
    /// The file as the user named it.
    pub file: String,
    /// 1-based line number, when the error is at a line.
    pub line: Option<u64>,
    /// The column's name, when the error is in one field.
    pub column: Option<String>,
    pub kind: ErrorKind,
}

impl RecordingError {
    /// True when the input is at fault, false for a read failure.
    pub fn is_bad_input(&self) -> bool {
        !matches!(self.kind, ErrorKind::Read(_))
    }
}

impl fmt::Display for RecordingError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file)?;
        if let Some(l) = self.line {
            write!(f, ":{l}")?;
        }
        write!(f, ": ")?;
        if let Some(c) = &self.column {
            write!(f, "column {c}: ")?;
        }
        match &self.kind {
            ErrorKind::Open(e) => write!(f, "cannot open: {e}"),
            ErrorKind::Read(e) => write!(f, "read failed: {e}"),
            ErrorKind::Empty => write!(f, "empty file, expected the first line {MAGIC:?}"),
            ErrorKind::BadMagic { found } => {
                write!(f, "expected the first line {MAGIC:?}, found {found:?}")
            }
            ErrorKind::MissingMetadata { key } => write!(
                f,
                "missing metadata {key}: expected a line \"# {key}=...\" before the header"
            ),
            ErrorKind::BadMetadata {
                key,
                expected,
                found,
            } => write!(f, "metadata {key}: expected {expected}, found {found:?}"),
            ErrorKind::NoHeader => write!(
                f,
                "expected the header line (t_s,gx_raw,...), found the end of the file"
            ),
            ErrorKind::MissingColumn { name } => {
                write!(f, "header: missing required column {name}")
            }
            ErrorKind::DuplicateColumn { name } => write!(f, "header: duplicate column {name}"),
            ErrorKind::FieldCount { expected, found } => {
                write!(f, "expected {expected} fields, found {found}")
            }
            ErrorKind::BadValue { expected, found } => {
                write!(f, "expected {expected}, found {found:?}")
            }
            ErrorKind::Decreasing { previous, found } => write!(
                f,
                "t_s goes backwards: expected at least {previous} (the previous row), found {found}"
            ),
            ErrorKind::Truncated => write!(
                f,
                "truncated last line: no newline at the end of the file (an interrupted write?)"
            ),
            ErrorKind::InvalidUtf8 { byte } => {
                write!(f, "invalid UTF-8 at byte {byte} of the line")
            }
            ErrorKind::LineTooLong => write!(f, "line longer than {MAX_LINE_BYTES} bytes"),
            ErrorKind::MetadataTooLarge => write!(
                f,
                "more metadata than {} pairs or {} KiB before the header",
                super::reader::MAX_METADATA_PAIRS,
                super::reader::MAX_METADATA_BYTES / 1024
            ),
        }
    }
}

/// No `source`: the message already holds the I/O error's text, and a
/// chain printed with `{:#}` would say it twice.
impl std::error::Error for RecordingError {}
