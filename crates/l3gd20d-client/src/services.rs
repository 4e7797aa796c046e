//! Service names, quality of service, and the iceoryx2 configuration, shared by
//! the daemon (which creates the services) and the clients (which only open
//! them).

use std::path::PathBuf;

use iceoryx2::config::Config;
use iceoryx2::prelude::*;

use super::error::{Error, IpcContext};

fn bad(text: String) -> Error {
    Error::Setting(text)
}

/// The default `[publish] service_prefix`.
pub const DEFAULT_SERVICE_PREFIX: &str = "l3gd20d";

/// Samples a late joiner gets on connecting: the last one.
pub const HEADING_HISTORY: usize = 1;
/// Buffer per heading subscriber: 100 ms of a stalled subscriber at 760 Hz is
/// 76 samples; beyond that the oldest is overwritten (the subscriber sees a
/// sequence gap), the daemon is never held up.
pub const HEADING_SUBSCRIBER_BUFFER: usize = 128;
/// Subscribers per pub/sub service and listeners on the event service.
pub const MAX_SUBSCRIBERS: usize = 16;
/// Processes that may have one service open at the same time.
pub const MAX_NODES: usize = 32;
/// Status samples kept per subscriber (1 Hz: a few are plenty).
pub const STATUS_SUBSCRIBER_BUFFER: usize = 4;
/// Control clients connected at the same time.
pub const MAX_CONTROL_CLIENTS: usize = 8;

/// Where the services live: the names' prefix and iceoryx2's own settings.
/// The daemon and every client must agree on all three.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PublishSettings {
    /// Services are `{service_prefix}/heading`, `/status`, `/control`.
    pub service_prefix: String,
    /// iceoryx2's root path (its default, `/tmp/iceoryx2/`, when `None`).
    pub root_path: Option<PathBuf>,
    /// iceoryx2's prefix of the files it creates (its default, `iox2_`, when `None`).
    pub iceoryx2_prefix: Option<String>,
}

impl Default for PublishSettings {
    fn default() -> Self {
        PublishSettings {
            service_prefix: DEFAULT_SERVICE_PREFIX.to_string(),
            root_path: None,
            iceoryx2_prefix: None,
        }
    }
}

impl PublishSettings {
    /// The default settings with another service prefix.
    pub fn with_prefix(prefix: impl Into<String>) -> Self {
        PublishSettings {
            service_prefix: prefix.into(),
            ..Default::default()
        }
    }

    /// Checks every setting; the message names the one at fault.
    pub fn validate(&self) -> Result<(), Error> {
        self.names()?;
        self.iceoryx2_config()?;
        Ok(())
    }

    /// The three service names.
    pub fn names(&self) -> Result<ServiceNames, Error> {
        let p = &self.service_prefix;
        if p.is_empty() {
            return Err(bad("service prefix is empty".into()));
        }
        if p.starts_with('/') || p.ends_with('/') || p.contains("//") {
            return Err(bad(format!(
                "service prefix {p:?}: must not start or end with '/' nor contain '//'"
            )));
        }
        if p.chars().any(|c| c.is_control()) {
            return Err(bad(format!(
                "service prefix {p:?}: contains a control character"
            )));
        }
        let name = |suffix: &str| {
            let full = format!("{p}/{suffix}");
            ServiceName::new(&full).map_err(|e| bad(format!("service name {full:?}: {e:?}")))
        };
        Ok(ServiceNames {
            heading: name("heading")?,
            status: name("status")?,
            control: name("control")?,
        })
    }

    /// iceoryx2's configuration, built in code from its defaults plus ours:
    /// never from an `iceoryx2.toml` looked up in the working directory or
    /// the user's home, so the daemon's behaviour depends on our config only.
    pub fn iceoryx2_config(&self) -> Result<Config, Error> {
        let mut config = Config::default();
        if let Some(root) = &self.root_path {
            let text = root
                .to_str()
                .ok_or_else(|| bad(format!("iceoryx2 root path {}: not UTF-8", root.display())))?;
            if !root.is_absolute() {
                return Err(bad(format!(
                    "iceoryx2 root path {text:?}: must be absolute"
                )));
            }
            let path = iceoryx2::prelude::Path::new(text.as_bytes())
                .map_err(|e| bad(format!("iceoryx2 root path {text:?}: {e:?}")))?;
            config.global.set_root_path(&path);
        }
        if let Some(prefix) = &self.iceoryx2_prefix {
            config.global.prefix = FileName::new(prefix.as_bytes())
                .map_err(|e| bad(format!("iceoryx2 prefix {prefix:?}: {e:?}")))?;
        }
        Ok(config)
    }

    /// A node with this configuration that installs no signal handlers: the
    /// daemon's control plane (tokio) and echo handle signals themselves.
    pub fn node(&self, name: &str) -> Result<Node<ipc::Service>, Error> {
        let config = self.iceoryx2_config()?;
        let node_name =
            NodeName::new(name).map_err(|e| bad(format!("node name {name:?}: {e:?}")))?;
        NodeBuilder::new()
            .name(&node_name)
            .config(&config)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .ipc(|| {
                let root = config.global.root_path().to_string();
                let hint = super::error::ownership_hint(&root, &config.global.prefix.to_string())
                    .map_or(String::new(), |h| format!("; {h}"));
                format!("cannot create iceoryx2 node {name:?} (root path {root}){hint}")
            })
    }
}

/// `{prefix}/heading`, `{prefix}/status`, `{prefix}/control`.
#[derive(Clone, Debug)]
pub struct ServiceNames {
    /// Publish-subscribe of `HeadingV1` and the event service that wakes subscribers.
    pub heading: ServiceName,
    /// Publish-subscribe of `StatusV2`.
    pub status: ServiceName,
    /// Request-response `ControlRequestV1` -> `ControlResponseV2`.
    pub control: ServiceName,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn service_names_follow_the_prefix() {
        let n = PublishSettings::with_prefix("robot1/gyro").names().unwrap();
        assert_eq!(n.heading.as_str(), "robot1/gyro/heading");
        assert_eq!(n.status.as_str(), "robot1/gyro/status");
        assert_eq!(n.control.as_str(), "robot1/gyro/control");
        let d = PublishSettings::default().names().unwrap();
        assert_eq!(d.heading.as_str(), "l3gd20d/heading");
    }

    #[test]
    fn bad_prefixes_are_rejected_by_name() {
        for bad in ["", "/l3gd20d", "l3gd20d/", "a//b", "a\nb"] {
            let e = PublishSettings::with_prefix(bad).validate().unwrap_err();
            assert!(
                format!("{e:#}").contains("service prefix"),
                "{bad:?}: {e:#}"
            );
        }
    }

    #[test]
    fn iceoryx2_config_takes_our_root_path_and_prefix() {
        let s = PublishSettings {
            root_path: Some("/run/l3gd20d/iox2".into()),
            iceoryx2_prefix: Some("l3_".into()),
            ..Default::default()
        };
        let c = s.iceoryx2_config().unwrap();
        assert_eq!(c.global.root_path().to_string(), "/run/l3gd20d/iox2");
        assert_eq!(c.global.prefix.to_string(), "l3_");
        // Everything else stays at iceoryx2's defaults.
        let d = PublishSettings::default().iceoryx2_config().unwrap();
        assert_eq!(d, Config::default());
    }

    #[test]
    fn relative_root_path_is_an_error_naming_it() {
        let s = PublishSettings {
            root_path: Some("iox2".into()),
            ..Default::default()
        };
        let e = format!("{:#}", s.iceoryx2_config().unwrap_err());
        assert!(e.contains("root path") && e.contains("iox2"), "{e}");
    }

    #[test]
    fn bad_iceoryx2_prefix_is_an_error_naming_it() {
        let s = PublishSettings {
            iceoryx2_prefix: Some("a/b".into()),
            ..Default::default()
        };
        let e = format!("{:#}", s.iceoryx2_config().unwrap_err());
        assert!(e.contains("iceoryx2 prefix"), "{e}");
    }
}
