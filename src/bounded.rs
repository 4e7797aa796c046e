//! Every file the daemon or a tool reads goes through here: it must be a
//! regular file, it is opened without blocking (`O_NONBLOCK`, so a FIFO in
//! its place cannot hang the caller before the check), and the small files
//! (config, calibration, state) are read up to a size cap. A FIFO, a device
//! (`/dev/zero` behind a symlink), a socket or a directory is refused with
//! what it is, before a byte is read.
//!
//! The errors are `io::Error`s whose text does not repeat the path (the
//! callers name it) nor the OS error twice.

use std::fs::{File, Metadata};
use std::io::{self, Read};
use std::os::unix::fs::{FileTypeExt, OpenOptionsExt};
use std::path::Path;

/// The cap on a config, calibration or state file: 1 MiB. The largest real
/// one (a state file with a bias bin per degC over 200 degC) is under 40 KiB.
pub const SMALL_FILE_MAX_BYTES: u64 = 1 << 20;

/// What a path that is not a regular file is, in words.
fn kind_of(m: &Metadata) -> &'static str {
    let t = m.file_type();
    if t.is_dir() {
        "a directory"
    } else if t.is_fifo() {
        "a FIFO (named pipe)"
    } else if t.is_char_device() {
        "a character device"
    } else if t.is_block_device() {
        "a block device"
    } else if t.is_socket() {
        "a socket"
    } else {
        "not a regular file"
    }
}

/// The OS error without Rust's " (os error N)" suffix doubled by callers
/// that print the error and its source.
fn plain(e: io::Error) -> io::Error {
    let kind = e.kind();
    let text = e.to_string();
    let text = match text.find(" (os error") {
        Some(i) => text[..i].to_string(),
        None => text,
    };
    io::Error::new(kind, text)
}

/// Opens `path` for reading without blocking and checks that it is a
/// regular file (after following symlinks). The descriptor keeps
/// `O_NONBLOCK`, which regular files ignore.
pub fn open_regular(path: &Path) -> io::Result<File> {
    let f = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NONBLOCK | libc::O_CLOEXEC)
        .open(path)
        .map_err(plain)?;
    let m = f.metadata().map_err(plain)?;
    if !m.is_file() {
        return Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            format!("is {}, not a regular file", kind_of(&m)),
        ));
    }
    Ok(f)
}

/// Reads a regular file of at most `max_bytes`; a larger one is refused
/// without reading more than `max_bytes + 1` bytes (the size can change
/// between the check and the read).
pub fn read_capped(path: &Path, max_bytes: u64) -> io::Result<Vec<u8>> {
    let f = open_regular(path)?;
    let len = f.metadata().map_err(plain)?.len();
    let too_big = |n: u64| {
        io::Error::new(
            io::ErrorKind::InvalidData,
            format!(
                "{n} bytes is larger than the {} KiB limit for this file",
                max_bytes / 1024
            ),
        )
    };
    if len > max_bytes {
        return Err(too_big(len));
    }
    let mut buf = Vec::with_capacity(len as usize);
    f.take(max_bytes + 1).read_to_end(&mut buf).map_err(plain)?;
    if buf.len() as u64 > max_bytes {
        return Err(too_big(buf.len() as u64));
    }
    Ok(buf)
}

/// [`read_capped`] with [`SMALL_FILE_MAX_BYTES`], as UTF-8 text.
pub fn read_small_text(path: &Path) -> io::Result<String> {
    let bytes = read_capped(path, SMALL_FILE_MAX_BYTES)?;
    String::from_utf8(bytes).map_err(|e| {
        io::Error::new(
            io::ErrorKind::InvalidData,
            format!(
                "not UTF-8 text (invalid byte at offset {})",
                e.utf8_error().valid_up_to()
            ),
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_regular_file_is_read() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.toml");
        std::fs::write(&p, "x = 1\n").unwrap();
        assert_eq!(read_small_text(&p).unwrap(), "x = 1\n");
    }

    #[test]
    fn a_fifo_is_refused_without_blocking() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("fifo");
        let c = std::ffi::CString::new(p.as_os_str().as_encoded_bytes()).unwrap();
        // SAFETY: a valid NUL-terminated path.
        assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
        let e = read_small_text(&p).unwrap_err();
        assert_eq!(e.to_string(), "is a FIFO (named pipe), not a regular file");
    }

    #[test]
    fn a_symlink_to_dev_zero_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("zero");
        std::os::unix::fs::symlink("/dev/zero", &p).unwrap();
        let e = read_small_text(&p).unwrap_err();
        assert_eq!(e.to_string(), "is a character device, not a regular file");
    }

    #[test]
    fn a_directory_is_named_once() {
        let dir = tempfile::tempdir().unwrap();
        let e = read_small_text(dir.path()).unwrap_err();
        assert_eq!(e.to_string(), "is a directory, not a regular file");
        let e = read_small_text(&dir.path().join("missing")).unwrap_err();
        assert_eq!(e.kind(), io::ErrorKind::NotFound);
        assert_eq!(e.to_string(), "No such file or directory");
    }

    #[test]
    fn a_file_over_the_cap_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("big");
        std::fs::write(&p, vec![b'#'; 2049]).unwrap();
        assert_eq!(
            read_capped(&p, 2048).unwrap_err().to_string(),
            "2049 bytes is larger than the 2 KiB limit for this file"
        );
        assert_eq!(read_capped(&p, 4096).unwrap().len(), 2049);
    }
}
