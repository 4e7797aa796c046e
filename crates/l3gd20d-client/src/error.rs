//! The one error type of the services: the clients' here and the daemon's
//! publisher.

use std::time::Duration;

/// Why a service could not be set up or used.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A setting that cannot work (service prefix, iceoryx2 root path or
    /// prefix); the text names it.
    #[error("{0}")]
    Setting(String),
    /// iceoryx2 refused an operation; `what` says which, `source` why.
    #[error("{what}")]
    Ipc {
        what: String,
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// A client found no services under the prefix.
    #[error("no l3gd20d services under prefix {0:?} (is the daemon running?)")]
    NoDaemon(String),
    /// A control request went unanswered.
    #[error("no control response within {0:?} (is the daemon running?)")]
    NoResponse(Duration),
}

impl Error {
    /// True when a setting was at fault, not iceoryx2 or the daemon.
    pub fn is_bad_input(&self) -> bool {
        matches!(self, Error::Setting(_))
    }

    /// The message followed by its causes (`what: why: why`), for a log line.
    pub fn report(&self) -> String {
        let mut text = self.to_string();
        let mut cause = std::error::Error::source(self);
        while let Some(c) = cause {
            text.push_str(": ");
            text.push_str(&c.to_string());
            cause = c.source();
        }
        text
    }
}

/// Why iceoryx2 may refuse to create a node for this user: its root path,
/// or a shared-memory file of its prefix, belongs to another user (a root
/// `l3gd20d echo` ran first; iceoryx2 reuses its /dev/shm names across
/// users whatever the root path). `None` when everything there is ours.
pub fn ownership_hint(root_path: &str, prefix: &str) -> Option<String> {
    use std::os::unix::fs::MetadataExt;
    // SAFETY: geteuid cannot fail and has no preconditions.
    let me = unsafe { libc::geteuid() };
    let mut foreign: Vec<(String, u32)> = Vec::new();
    let root = std::path::Path::new(root_path.trim_end_matches('/'));
    let mut check = |p: &std::path::Path| {
        if let Ok(m) = std::fs::symlink_metadata(p)
            && m.uid() != me
        {
            foreign.push((p.display().to_string(), m.uid()));
        }
    };
    check(root);
    for sub in ["nodes", "services"] {
        check(&root.join(sub));
    }
    if let Ok(dir) = std::fs::read_dir("/dev/shm") {
        for e in dir.flatten().take(10_000) {
            if e.file_name().to_string_lossy().starts_with(prefix) {
                check(&e.path());
            }
        }
    }
    let (path, owner) = foreign.first()?.clone();
    let more = if foreign.len() > 1 {
        format!(" (and {} more)", foreign.len() - 1)
    } else {
        String::new()
    };
    Some(format!(
        "{path}{more} belongs to uid {owner}, this process runs as uid {me}: iceoryx2 cannot share \
         its files between users. Stop the other user's iceoryx2 processes and remove \
         {root_path} and /dev/shm/{prefix}*, or give each user its own [publish] \
         iceoryx2_root_path and iceoryx2_prefix"
    ))
}

/// `with_context` for iceoryx2 results (here and in the daemon's publisher):
/// the failed operation, described lazily, with iceoryx2's error as the source.
pub trait IpcContext<T> {
    fn ipc(self, what: impl FnOnce() -> String) -> Result<T, Error>;
}

impl<T, E> IpcContext<T> for Result<T, E>
where
    E: std::error::Error + Send + Sync + 'static,
{
    fn ipc(self, what: impl FnOnce() -> String) -> Result<T, Error> {
        self.map_err(|e| Error::Ipc {
            what: what(),
            source: Box::new(e),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn files_of_our_own_give_no_ownership_hint() {
        let dir = tempfile::tempdir().unwrap();
        let root = format!("{}/", dir.path().display());
        assert_eq!(ownership_hint(&root, "l3gd20d_test_no_such_prefix_"), None);
    }

    #[test]
    fn a_root_path_of_another_user_is_named_with_both_uids() {
        // SAFETY: no preconditions.
        if unsafe { libc::geteuid() } != 0 {
            eprintln!("skipped: needs root to chown a directory to another user");
            return;
        }
        let dir = tempfile::tempdir().unwrap();
        let c = std::ffi::CString::new(dir.path().as_os_str().as_encoded_bytes()).unwrap();
        // SAFETY: a valid NUL-terminated path.
        assert_eq!(unsafe { libc::chown(c.as_ptr(), 4242, 4242) }, 0);
        let root = format!("{}/", dir.path().display());
        let hint = ownership_hint(&root, "l3gd20d_test_no_such_prefix_").unwrap();
        assert!(
            hint.starts_with(&format!(
                "{} belongs to uid 4242, this process runs as uid 0",
                dir.path().display()
            )),
            "{hint}"
        );
    }

    #[test]
    fn a_report_names_the_operation_then_iceoryx2_s_reason() {
        let e: Result<(), _> = Err(std::io::Error::other("no space"));
        let e = e
            .ipc(|| "cannot send on l3gd20d/heading".into())
            .unwrap_err();
        assert_eq!(e.to_string(), "cannot send on l3gd20d/heading");
        assert_eq!(e.report(), "cannot send on l3gd20d/heading: no space");
    }
}
