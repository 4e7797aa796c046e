//! A unit's calibration: the TOML file that `calibrate` writes and `run`,
//! `replay` and `evaluate` take with `--calibration`.

use std::path::Path;

use serde::{Deserialize, Serialize};

/// A unit's calibration (the TOML that `calibrate` writes).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Calibration {}

impl Calibration {
    /// Parses a calibration file's text; `origin` names it in errors.
    pub fn parse(text: &str, origin: &Path) -> anyhow::Result<Self> {
        toml::from_str(text)
            .map_err(|e| crate::cli::usage(anyhow::anyhow!("{}: {e}", origin.display())))
    }

    /// Reads and parses a calibration file (errors exit 2 and name the file).
    pub fn load(path: &Path) -> anyhow::Result<Self> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| crate::cli::usage(anyhow::anyhow!("{}: {e}", path.display())))?;
        Self::parse(&text, path)
    }
}
