//! The errors of the publishing side and its clients.

use std::time::Duration;

/// Why a service could not be set up or used.
#[derive(Debug, thiserror::Error)]
pub enum PublishError {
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

impl PublishError {
    /// True when a setting was at fault, not iceoryx2 or the daemon.
    pub fn is_bad_input(&self) -> bool {
        matches!(self, PublishError::Setting(_))
    }
}

/// `with_context` for iceoryx2 results: the failed operation, described
/// lazily, with iceoryx2's error as the source.
pub(crate) trait IpcContext<T> {
    fn ipc(self, what: impl FnOnce() -> String) -> Result<T, PublishError>;
}

impl<T, E> IpcContext<T> for Result<T, E>
where
    E: std::error::Error + Send + Sync + 'static,
{
    fn ipc(self, what: impl FnOnce() -> String) -> Result<T, PublishError> {
        self.map_err(|e| PublishError::Ipc {
            what: what(),
            source: Box::new(e),
        })
    }
}
