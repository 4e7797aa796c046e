//! Persisted state: the bias/temperature table and learned calibration under
//! the state directory (`[state] directory`, systemd's `StateDirectory=`).
//!
//! Each value lives in `{directory}/{name}.toml` inside a versioned envelope
//! (`format = "l3gd20d-state"`, `version = 1`, `name`, `saved_unix_s`,
//! `[data]`), so a foreign or future file is recognised. Saving is atomic
//! ([`crate::atomic`]): a crash at any point leaves either the old or the
//! new file, never a torn one. Loading never fails the daemon: a corrupt or
//! foreign file is logged, moved aside to `{name}.toml.corrupt-{UTC time}` and
//! ignored.

use std::fs;
use std::io;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::{SystemTime, UNIX_EPOCH};

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use crate::atomic::Step;

/// The `format` of every state file.
pub const FORMAT: &str = "l3gd20d-state";
/// The envelope version this build writes and reads.
pub const VERSION: u32 = 1;

/// Why a save failed (the daemon logs it and keeps running).
#[derive(Debug, thiserror::Error)]
pub enum StateError {
    #[error("state name {0:?} is not a plain file name (letters, digits, '-', '_')")]
    InvalidName(String),
    #[error("state {name}: cannot serialise: {source}")]
    Serialize {
        name: String,
        #[source]
        source: toml::ser::Error,
    },
    #[error("state file {}: {step}: {source}", path.display())]
    Io {
        path: PathBuf,
        step: SaveStep,
        #[source]
        source: io::Error,
    },
}

/// The steps of an atomic save, in order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum SaveStep {
    CreateDirectory,
    CreateTemp,
    Write,
    SyncFile,
    Rename,
    SyncDirectory,
}

impl SaveStep {
    pub const ALL: [SaveStep; 6] = [
        SaveStep::CreateDirectory,
        SaveStep::CreateTemp,
        SaveStep::Write,
        SaveStep::SyncFile,
        SaveStep::Rename,
        SaveStep::SyncDirectory,
    ];
}

impl SaveStep {
    /// The step of the atomic write this is, if any.
    fn write_step(self) -> Option<Step> {
        match self {
            SaveStep::CreateDirectory => None,
            SaveStep::CreateTemp => Some(Step::CreateTemp),
            SaveStep::Write => Some(Step::Write),
            SaveStep::SyncFile => Some(Step::SyncFile),
            SaveStep::Rename => Some(Step::Rename),
            SaveStep::SyncDirectory => Some(Step::SyncDirectory),
        }
    }
}

impl From<Step> for SaveStep {
    fn from(step: Step) -> Self {
        match step {
            Step::CreateTemp => SaveStep::CreateTemp,
            Step::Write => SaveStep::Write,
            Step::SyncFile => SaveStep::SyncFile,
            Step::Rename => SaveStep::Rename,
            Step::SyncDirectory => SaveStep::SyncDirectory,
        }
    }
}

impl std::fmt::Display for SaveStep {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.write_step() {
            Some(step) => step.fmt(f),
            None => f.write_str("creating the directory"),
        }
    }
}

/// What [`StateStore::load`] found.
#[derive(Debug)]
pub enum LoadOutcome<T> {
    /// A valid state file of this format and version.
    Loaded(T),
    /// No state file (first start).
    Missing,
    /// The file was corrupt, foreign or of another version: it was logged and
    /// moved to `moved_to` (`None` if moving it failed too; it is then left in
    /// place and will be overwritten by the next save).
    Corrupt {
        moved_to: Option<PathBuf>,
        reason: String,
    },
    /// The file exists but could not be read (permissions, I/O error); it is
    /// left alone.
    Unreadable(io::Error),
}

#[derive(Serialize)]
struct EnvelopeOut<'a, T> {
    format: &'a str,
    version: u32,
    name: &'a str,
    saved_unix_s: u64,
    data: &'a T,
}

#[derive(Deserialize)]
struct Header {
    format: Option<String>,
    version: Option<i64>,
    name: Option<String>,
}

#[derive(Deserialize)]
struct EnvelopeIn<T> {
    #[allow(dead_code)]
    format: String,
    #[allow(dead_code)]
    version: u32,
    #[allow(dead_code)]
    name: String,
    #[allow(dead_code)]
    saved_unix_s: Option<u64>,
    data: T,
}

/// Named state files in one directory. Clones share a lock, so saves from
/// several threads through one store (or its clones) take turns: a save
/// clears the temp files a crashed save left, which must not be another
/// thread's file in progress. Separate processes must not share a directory.
#[derive(Clone, Debug)]
pub struct StateStore {
    dir: PathBuf,
    saving: Arc<Mutex<()>>,
}

fn valid_name(name: &str) -> bool {
    !name.is_empty()
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
}

impl StateStore {
    /// A store in `directory` (created on the first save if missing).
    pub fn new(directory: impl Into<PathBuf>) -> Self {
        StateStore {
            dir: directory.into(),
            saving: Arc::new(Mutex::new(())),
        }
    }

    pub fn directory(&self) -> &Path {
        &self.dir
    }

    /// `{directory}/{name}.toml`
    pub fn path_of(&self, name: &str) -> PathBuf {
        self.dir.join(format!("{name}.toml"))
    }

    /// Serialises `value` into its envelope and writes it atomically.
    pub fn save<T: Serialize>(&self, name: &str, value: &T) -> Result<(), StateError> {
        let text = encode(name, value)?;
        self.write_steps(name, text.as_bytes(), SaveStep::SyncDirectory)
    }

    /// [`save`](Self::save) that stops after `last` as a crash would (no
    /// clean-up of the temporary file): for crash-consistency tests.
    #[doc(hidden)]
    pub fn save_until<T: Serialize>(
        &self,
        name: &str,
        value: &T,
        last: SaveStep,
    ) -> Result<(), StateError> {
        let text = encode(name, value)?;
        self.write_steps(name, text.as_bytes(), last)
    }

    fn write_steps(&self, name: &str, bytes: &[u8], last: SaveStep) -> Result<(), StateError> {
        if !valid_name(name) {
            return Err(StateError::InvalidName(name.to_string()));
        }
        let _turn = self.saving.lock().unwrap_or_else(|p| p.into_inner());
        fs::create_dir_all(&self.dir).map_err(|source| StateError::Io {
            path: self.dir.clone(),
            step: SaveStep::CreateDirectory,
            source,
        })?;
        let Some(last) = last.write_step() else {
            return Ok(());
        };
        let target = self.path_of(name);
        // A crash mid-save left these (any process id: the daemon restarts).
        crate::atomic::remove_stale_temps(&target);
        crate::atomic::write_file_until(&target, 0o600, last, |w| w.write_all(bytes))
            .map(drop)
            .map_err(|e| StateError::Io {
                path: e.path,
                step: e.step.into(),
                source: e.source,
            })
    }

    /// Reads `name`; never fails the caller. A corrupt or foreign file is
    /// logged (warn), moved aside and reported as [`LoadOutcome::Corrupt`].
    pub fn load<T: DeserializeOwned>(&self, name: &str) -> LoadOutcome<T> {
        self.load_valid(name, |_| Ok(()))
    }

    /// [`load`](Self::load), and a value that parses but fails `check` (a
    /// NaN, a bias of 1e300: valid TOML, not a state) is treated as corrupt:
    /// logged, moved aside, ignored. The file must be a regular file of at
    /// most [`crate::bounded::SMALL_FILE_MAX_BYTES`] (a FIFO or a symlink
    /// to a device is unreadable, never waited on or read without end).
    pub fn load_valid<T: DeserializeOwned>(
        &self,
        name: &str,
        check: impl FnOnce(&T) -> Result<(), String>,
    ) -> LoadOutcome<T> {
        if !valid_name(name) {
            return LoadOutcome::Unreadable(io::Error::new(
                io::ErrorKind::InvalidInput,
                StateError::InvalidName(name.to_string()),
            ));
        }
        let path = self.path_of(name);
        let bytes = match crate::bounded::read_capped(&path, crate::bounded::SMALL_FILE_MAX_BYTES) {
            Ok(b) => b,
            Err(e) if e.kind() == io::ErrorKind::NotFound => return LoadOutcome::Missing,
            Err(e) => {
                tracing::warn!(path = %path.display(), error = %e, "cannot read state file; ignoring it");
                return LoadOutcome::Unreadable(e);
            }
        };
        match decode(name, &bytes).and_then(|v: T| check(&v).map(|()| v)) {
            Ok(v) => LoadOutcome::Loaded(v),
            Err(reason) => {
                let moved_to = move_aside(&path);
                match &moved_to {
                    Some(to) => tracing::warn!(
                        path = %path.display(), moved_to = %to.display(), %reason,
                        "state file is corrupt or foreign; moved aside and ignored"
                    ),
                    None => tracing::warn!(
                        path = %path.display(), %reason,
                        "state file is corrupt or foreign and could not be moved aside; ignored"
                    ),
                }
                LoadOutcome::Corrupt { moved_to, reason }
            }
        }
    }
}

/// A state file given by path (`replay --state FILE`) that cannot be used:
/// unlike [`StateStore::load`], an error, naming the file and the key.
#[derive(Debug, thiserror::Error)]
#[error("state file {}: {reason}", path.display())]
pub struct StateFileError {
    pub path: PathBuf,
    pub reason: String,
}

/// Reads one state file by its path, strictly: the envelope must hold state
/// `name` of this format and version, and `check` must accept the value (its
/// message names the key at fault). The file is never moved or changed.
pub fn read_file<T: DeserializeOwned>(
    path: &Path,
    name: &str,
    check: impl FnOnce(&T) -> Result<(), String>,
) -> Result<T, StateFileError> {
    let err = |reason: String| StateFileError {
        path: path.to_path_buf(),
        reason,
    };
    let bytes = crate::bounded::read_capped(path, crate::bounded::SMALL_FILE_MAX_BYTES)
        .map_err(|e| err(e.to_string()))?;
    let value = decode(name, &bytes).map_err(err)?;
    check(&value).map_err(err)?;
    Ok(value)
}

fn encode<T: Serialize>(name: &str, value: &T) -> Result<String, StateError> {
    let saved_unix_s = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let envelope = EnvelopeOut {
        format: FORMAT,
        version: VERSION,
        name,
        saved_unix_s,
        data: value,
    };
    toml::to_string(&envelope).map_err(|source| StateError::Serialize {
        name: name.to_string(),
        source,
    })
}

/// The value inside a state file's text, or why it is not one of ours.
fn decode<T: DeserializeOwned>(name: &str, bytes: &[u8]) -> Result<T, String> {
    let text = std::str::from_utf8(bytes).map_err(|e| format!("not UTF-8: {e}"))?;
    let header: Header =
        toml::from_str(text).map_err(|e| format!("not a TOML state file: {}", e.message()))?;
    if header.format.as_deref() != Some(FORMAT) {
        return Err(format!(
            "key format is {:?}, not {FORMAT:?}",
            header.format.unwrap_or_default()
        ));
    }
    if header.version != Some(i64::from(VERSION)) {
        return Err(format!(
            "key version is {}, this build reads {VERSION}",
            header
                .version
                .map_or_else(|| "missing".to_string(), |v| v.to_string())
        ));
    }
    if header.name.as_deref() != Some(name) {
        return Err(format!(
            "key name: holds state {:?}, not {name:?}",
            header.name.unwrap_or_default()
        ));
    }
    let envelope: EnvelopeIn<T> =
        toml::from_str(text).map_err(|e| format!("data does not parse: {}", e.message().trim()))?;
    Ok(envelope.data)
}

/// Renames `path` to `path.corrupt-{UTC}` (with `-N` if taken); `None` on failure.
fn move_aside(path: &Path) -> Option<PathBuf> {
    let secs = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let base = format!("{}.corrupt-{}", path.display(), utc_stamp(secs));
    for n in 0..100 {
        let to = if n == 0 {
            PathBuf::from(&base)
        } else {
            PathBuf::from(format!("{base}-{n}"))
        };
        if to.exists() {
            continue;
        }
        return fs::rename(path, &to).ok().map(|()| to);
    }
    None
}

/// `YYYYMMDDTHHMMSSZ` for a Unix time (civil-from-days, proleptic Gregorian).
fn utc_stamp(unix_s: u64) -> String {
    let days = (unix_s / 86_400) as i64;
    let rem = unix_s % 86_400;
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}{month:02}{day:02}T{:02}{:02}{:02}Z",
        rem / 3600,
        rem / 60 % 60,
        rem % 60
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, PartialEq, Serialize, Deserialize)]
    struct Table {
        bias_dps: Vec<f64>,
        count: u32,
    }

    #[test]
    fn utc_stamps_match_known_dates() {
        assert_eq!(utc_stamp(0), "19700101T000000Z");
        assert_eq!(utc_stamp(951_782_400), "20000229T000000Z");
        assert_eq!(utc_stamp(1_765_613_199), "20251213T080639Z");
    }

    #[test]
    fn the_envelope_round_trips_exact_floats() {
        let t = Table {
            bias_dps: vec![0.1, -1.0 / 3.0, 1e-300],
            count: 7,
        };
        let text = encode("bias", &t).unwrap();
        assert!(
            text.starts_with("format = \"l3gd20d-state\"\nversion = 1\n"),
            "{text}"
        );
        assert_eq!(decode::<Table>("bias", text.as_bytes()).unwrap(), t);
    }

    #[test]
    fn foreign_and_future_files_are_recognised() {
        let t = Table {
            bias_dps: vec![],
            count: 0,
        };
        let ours = encode("bias", &t).unwrap();
        let future = ours.replace("version = 1", "version = 2");
        assert!(
            decode::<Table>("bias", future.as_bytes())
                .unwrap_err()
                .contains("version is 2")
        );
        let other = ours.replace("l3gd20d-state", "other-tool");
        assert!(
            decode::<Table>("bias", other.as_bytes())
                .unwrap_err()
                .contains("format")
        );
        assert!(
            decode::<Table>("calibration", ours.as_bytes())
                .unwrap_err()
                .contains("holds state")
        );
        assert!(
            decode::<Table>("bias", b"\xff\xfe")
                .unwrap_err()
                .contains("UTF-8")
        );
        assert!(decode::<Table>("bias", b"{not toml").is_err());
    }

    #[test]
    fn names_with_path_characters_are_refused() {
        let s = StateStore::new("/nonexistent");
        for bad in ["", "../x", "a/b", "a.toml"] {
            assert!(
                matches!(s.save(bad, &1u8), Err(StateError::InvalidName(_))),
                "{bad}"
            );
            assert!(
                matches!(s.load::<u8>(bad), LoadOutcome::Unreadable(_)),
                "{bad}"
            );
        }
    }
}
