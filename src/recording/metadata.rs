//! The metadata lines of a recording: their syntax and the typed keys every
//! recording must carry.

use super::{ErrorKind, Metadata};

/// The typed metadata every recording must carry.
/// The plausible range of `odr_hz`, Hz.
pub const ODR_MIN_HZ: f64 = 10.0;
pub const ODR_MAX_HZ: f64 = 10_000.0;

impl Metadata {
    /// `odr_hz`: the nominal output data rate, a positive finite number.
    ///
    /// A plausible gyro rate: the L3GD20's are 95..=760 Hz, other sources'
    /// recordings may differ, but a rate far outside 10..=10000 Hz is a
    /// wrong value (`odr_hz=0.001` would take a 95 Hz file for one sample
    /// every 1000 s).
    pub fn odr_hz(&self) -> Result<f64, ErrorKind> {
        let v = self
            .get("odr_hz")
            .ok_or(ErrorKind::MissingMetadata { key: "odr_hz" })?;
        match v.trim().parse::<f64>() {
            Ok(x) if (ODR_MIN_HZ..=ODR_MAX_HZ).contains(&x) => Ok(x),
            _ => Err(ErrorKind::BadMetadata {
                key: "odr_hz",
                expected: "a rate in 10..=10000 Hz",
                found: v.to_string(),
            }),
        }
    }

    /// `fs_dps`: the full scale, 250, 500 or 2000.
    pub fn fs_dps(&self) -> Result<u32, ErrorKind> {
        let v = self
            .get("fs_dps")
            .ok_or(ErrorKind::MissingMetadata { key: "fs_dps" })?;
        match v.trim().parse::<u32>() {
            Ok(x @ (250 | 500 | 2000)) => Ok(x),
            _ => Err(ErrorKind::BadMetadata {
                key: "fs_dps",
                expected: "250, 500 or 2000",
                found: v.to_string(),
            }),
        }
    }
}

/// The sensitivity of a recording's `fs_dps`, deg/s per count: the
/// driver's table ([`l3gd20::FullScale`]), for exactly the full scales a
/// recording may name (250, 500, 2000; the driver's config alias 245 is not
/// a recording value).
pub fn sensitivity_dps(fs_dps: u32) -> Option<f64> {
    l3gd20::FullScale::ALL
        .into_iter()
        .find(|f| f.dps() == fs_dps)
        .map(l3gd20::FullScale::sensitivity_dps)
}

/// Parses the text of a `#` line (after the `#`) into metadata pairs, or
/// `None` when it is a comment.
pub fn parse_metadata_line(text: &str) -> Option<Vec<(String, String)>> {
    let valid_key = |k: &str| !k.is_empty() && !k.contains(char::is_whitespace);
    let words: Vec<&str> = text.split_whitespace().collect();
    if words.is_empty() {
        return None;
    }
    if words.iter().all(|w| w.contains('=')) {
        let pairs: Option<Vec<_>> = words
            .iter()
            .map(|w| {
                let (k, v) = w.split_once('=')?;
                valid_key(k).then(|| (k.to_string(), v.to_string()))
            })
            .collect();
        if pairs.is_some() {
            return pairs;
        }
    }
    let (k, v) = text.split_once('=')?;
    let k = k.trim();
    valid_key(k).then(|| vec![(k.to_string(), v.trim().to_string())])
}
