//! Writing a final file atomically: into a temporary file beside it, fsync,
//! rename over the old file, fsync the directory. A crash or an error at any
//! point leaves the old file or the new one under the name, never a part.
//!
//! The temporary file is `.{file name}.tmp-XXXXXX` in the same directory
//! (a rename does not cross file systems), created with the final file's
//! mode (less the umask, as `File::create`).

use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};

/// The steps of an atomic write, in order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Step {
    CreateTemp,
    Write,
    SyncFile,
    Rename,
    SyncDirectory,
}

impl std::fmt::Display for Step {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Step::CreateTemp => "creating the temporary file",
            Step::Write => "writing",
            Step::SyncFile => "syncing the file",
            Step::Rename => "renaming into place",
            Step::SyncDirectory => "syncing the directory",
        })
    }
}

/// A step that failed, with the file it was about.
#[derive(Debug, thiserror::Error)]
#[error("{}: {step}", path.display())]
pub struct WriteError {
    pub path: PathBuf,
    pub step: Step,
    #[source]
    pub source: io::Error,
}

/// The mode `File::create` gives a new file (before the umask).
pub const DEFAULT_MODE: u32 = 0o666;

/// Writes `path` atomically with what `body` writes (buffered), and returns
/// what `body` returns. The file gets [`DEFAULT_MODE`] less the umask.
pub fn write_file<T>(
    path: &Path,
    body: impl FnOnce(&mut dyn Write) -> io::Result<T>,
) -> Result<T, WriteError> {
    let v = write_file_until(path, DEFAULT_MODE, Step::SyncDirectory, body)?;
    Ok(v.expect("a write that runs to its last step returns the value"))
}

/// [`write_file`] with the file's `mode` (less the umask), stopping after
/// `last` as a crash would: the temporary file stays behind and the result
/// is `None` unless it ran to the end (for crash-consistency tests).
pub fn write_file_until<T>(
    path: &Path,
    mode: u32,
    last: Step,
    body: impl FnOnce(&mut dyn Write) -> io::Result<T>,
) -> Result<Option<T>, WriteError> {
    let err = |path: &Path, step, source| WriteError {
        path: path.to_path_buf(),
        step,
        source,
    };
    let dir = directory_of(path);
    let mut tmp = tempfile::Builder::new()
        .prefix(&temp_prefix(path))
        .permissions(std::fs::Permissions::from_mode(mode))
        .tempfile_in(dir)
        .map_err(|e| err(path, Step::CreateTemp, without_temp_name(e)))?;
    let tmp_path = tmp.path().to_path_buf();
    let crash = |tmp: tempfile::NamedTempFile| {
        // Kept on disk, as a process killed at this point would leave it.
        let _ = tmp.into_temp_path().keep();
    };
    if last == Step::CreateTemp {
        crash(tmp);
        return Ok(None);
    }
    let value = {
        let mut w = BufWriter::with_capacity(1 << 16, tmp.as_file_mut());
        let v = body(&mut w).and_then(|v| w.flush().map(|()| v));
        v.map_err(|e| err(&tmp_path, Step::Write, e))?
    };
    if last == Step::Write {
        crash(tmp);
        return Ok(None);
    }
    tmp.as_file()
        .sync_all()
        .map_err(|e| err(&tmp_path, Step::SyncFile, e))?;
    if last == Step::SyncFile {
        crash(tmp);
        return Ok(None);
    }
    tmp.persist(path)
        .map_err(|e| err(path, Step::Rename, e.error))?;
    if last == Step::Rename {
        return Ok(None);
    }
    // The rename is durable only once the directory entry is on disk.
    File::open(dir)
        .and_then(|d| d.sync_all())
        .map_err(|e| err(dir, Step::SyncDirectory, e))?;
    Ok(Some(value))
}

/// Removes the temporary files that writes of `path` stopped by a crash
/// left behind. Only for a directory whose files this process alone writes.
pub fn remove_stale_temps(path: &Path) {
    let prefix = temp_prefix(path);
    let Ok(entries) = std::fs::read_dir(directory_of(path)) else {
        return;
    };
    for entry in entries.flatten() {
        if entry.file_name().to_string_lossy().starts_with(&prefix) {
            let _ = std::fs::remove_file(entry.path());
        }
    }
}

/// tempfile appends ` at path "{random name}"` to its errors; the target's
/// name, which the caller reports, says more.
fn without_temp_name(e: io::Error) -> io::Error {
    let text = e.to_string();
    match text.rfind(" at path \"") {
        Some(at) => io::Error::new(e.kind(), &text[..at]),
        None => e,
    }
}

fn directory_of(path: &Path) -> &Path {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    }
}

fn temp_prefix(path: &Path) -> String {
    let name = path.file_name().unwrap_or_default().to_string_lossy();
    format!(".{name}.tmp-")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_written_file_replaces_the_old_one_and_leaves_no_temp() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out.csv");
        std::fs::write(&path, "old").unwrap();
        let n = write_file(&path, |w| w.write_all(b"new").map(|()| 3)).unwrap();
        assert_eq!(n, 3);
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "new");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn a_file_gets_its_mode_less_the_umask_as_file_create_gives() {
        let dir = tempfile::tempdir().unwrap();
        let created = dir.path().join("created");
        std::fs::File::create(&created).unwrap();
        let written = dir.path().join("written");
        write_file(&written, |_| Ok(())).unwrap();
        let mode = |p: &Path| std::fs::metadata(p).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode(&written), mode(&created));
        let private = dir.path().join("private");
        write_file_until(&private, 0o600, Step::SyncDirectory, |_| Ok(())).unwrap();
        assert_eq!(mode(&private), 0o600);
    }

    #[test]
    fn a_failed_body_keeps_the_old_file_and_removes_the_temp() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out.csv");
        std::fs::write(&path, "old").unwrap();
        let e = write_file(&path, |w| {
            w.write_all(b"part")?;
            Err::<(), _>(io::Error::other("disk full"))
        })
        .unwrap_err();
        assert_eq!(e.step, Step::Write);
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "old");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn a_crash_leaves_a_temp_that_the_next_writer_clears() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out.csv");
        assert!(
            write_file_until(&path, 0o600, Step::SyncFile, |w| w.write_all(b"x"))
                .unwrap()
                .is_none()
        );
        assert!(!path.exists());
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
        remove_stale_temps(&path);
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    }

    #[test]
    fn a_missing_directory_fails_at_the_temp_file_naming_the_target() {
        let e = write_file(Path::new("/nonexistent/dir/out.csv"), |_| Ok(())).unwrap_err();
        assert_eq!(e.step, Step::CreateTemp);
        assert!(
            e.to_string()
                .starts_with("/nonexistent/dir/out.csv: creating")
        );
    }
}
