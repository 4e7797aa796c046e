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
    fn a_report_names_the_operation_then_iceoryx2_s_reason() {
        let e: Result<(), _> = Err(std::io::Error::other("no space"));
        let e = e
            .ipc(|| "cannot send on l3gd20d/heading".into())
            .unwrap_err();
        assert_eq!(e.to_string(), "cannot send on l3gd20d/heading");
        assert_eq!(e.report(), "cannot send on l3gd20d/heading: no space");
    }
}
