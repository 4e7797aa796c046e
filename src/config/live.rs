//! What a SIGHUP reload can apply without a restart. The diff works on the
//! serialised TOML tree, so keys added to `[pipeline]` by its owner are
//! covered without a list here.

use std::collections::BTreeSet;

use toml::Value;

use super::Config;

/// Keys (or whole tables, ending in `.`) that the daemon applies live: the
/// pipeline's parameters, the log filter, the status period and the
/// calibration file (re-read on reload). Everything else — the device and its
/// bus, acquisition threads, iceoryx2 services, the state directory and save
/// period, the log sink — is set up once at start and needs a restart.
pub const LIVE_KEYS: [&str; 4] = [
    "pipeline.",
    "log.level",
    "publish.status_interval_s",
    "calibration.file",
];

fn is_live(key: &str) -> bool {
    LIVE_KEYS.iter().any(|l| match l.strip_suffix('.') {
        Some(table) => key == table || key.starts_with(l),
        None => key == *l,
    })
}

fn diff(path: &str, a: Option<&Value>, b: Option<&Value>, out: &mut Vec<String>) {
    match (a, b) {
        (Some(Value::Table(ta)), Some(Value::Table(tb))) => {
            let keys: BTreeSet<&String> = ta.keys().chain(tb.keys()).collect();
            for k in keys {
                let sub = if path.is_empty() {
                    k.clone()
                } else {
                    format!("{path}.{k}")
                };
                diff(&sub, ta.get(k), tb.get(k), out);
            }
        }
        (a, b) if a != b => out.push(path.to_string()),
        _ => {}
    }
}

pub(super) fn live_changes(old: &Config, new: &Config) -> (Vec<String>, Vec<String>) {
    // A Config always serialises (plain data, no NaN in a validated one).
    let tree = |c: &Config| Value::try_from(c).ok();
    let mut changed = Vec::new();
    diff("", tree(old).as_ref(), tree(new).as_ref(), &mut changed);
    let (live, restart): (Vec<String>, Vec<String>) = changed.into_iter().partition(|k| is_live(k));
    (live, restart)
}

#[cfg(test)]
mod tests {
    use super::super::{Bus, LogFormat};
    use super::*;

    #[test]
    fn no_change_is_reported_for_equal_configs() {
        let c = Config::default();
        assert_eq!(live_changes(&c, &c.clone()), (vec![], vec![]));
    }

    #[test]
    fn changes_are_split_into_live_and_restart() {
        let old = Config::default();
        let mut new = old.clone();
        new.pipeline.startup_s = 5.0;
        new.log.level = "debug".into();
        new.log.format = LogFormat::Stderr;
        new.calibration.file = Some("/etc/l3gd20d/unit.toml".into());
        new.device.bus = Bus::I2c;
        new.publish.service_prefix = "robot2".into();
        new.acquire.cpu_affinity = vec![3];
        new.state.save_interval_s = 60.0;
        let (live, restart) = live_changes(&old, &new);
        assert_eq!(
            live,
            ["calibration.file", "log.level", "pipeline.startup_s"]
        );
        assert_eq!(
            restart,
            [
                "acquire.cpu_affinity",
                "device.bus",
                "log.format",
                "publish.service_prefix",
                "state.save_interval_s"
            ]
        );
    }

    #[test]
    fn a_table_prefix_does_not_match_a_longer_name() {
        assert!(is_live("pipeline.startup_s"));
        assert!(!is_live("pipelines.x"));
        assert!(!is_live("log.format"));
    }
}
