//! What `replay`, `evaluate` and `record` tell the user on stderr: a
//! progress line while they work (on a terminal only) and one summary line
//! at the end (always), so that a run is never silent about what it did.

use std::fmt::Write as _;
use std::io::{self, IsTerminal};
use std::path::Path;
use std::time::{Duration, Instant};

use crate::sample::{FLAG_NAMES, Flags, HeadingOutput};

/// A progress line on stderr, at most twice a second, only when stderr is a
/// terminal; [`ProgressLine::finish`] erases it.
pub(crate) struct ProgressLine {
    label: &'static str,
    total_bytes: Option<u64>,
    last: Instant,
    shown: bool,
}

impl ProgressLine {
    /// `None` when stderr is not a terminal. With `path`, the line shows the
    /// share of the file read.
    pub(crate) fn new(label: &'static str, path: Option<&Path>) -> Option<Self> {
        if !io::stderr().is_terminal() {
            return None;
        }
        Some(ProgressLine {
            label,
            total_bytes: path
                .and_then(|p| std::fs::metadata(p).ok())
                .map(|m| m.len()),
            last: Instant::now(),
            shown: false,
        })
    }

    /// Shows `rows` done up to sample time `t_s` (and `bytes` of the file).
    pub(crate) fn update(&mut self, rows: u64, t_s: f64, bytes: Option<u64>) {
        if self.last.elapsed() < Duration::from_millis(500) {
            return;
        }
        self.last = Instant::now();
        self.shown = true;
        let pct = match (bytes, self.total_bytes) {
            (Some(b), Some(total)) => {
                format!("{:5.1} %, ", 100.0 * b as f64 / total.max(1) as f64)
            }
            _ => String::new(),
        };
        eprint!("\r{}: {pct}{rows} rows, t = {t_s:.0} s   ", self.label);
    }

    pub(crate) fn finish(&self) {
        if self.shown {
            eprint!("\r{:60}\r", "");
        }
    }
}

/// Rows between two updates of the progress line.
pub(crate) const PROGRESS_ROWS: u64 = 4096;

/// What a run's heading rows showed: how many, over what time, which flags
/// and when the start-up calibration ended (the first row without
/// CALIBRATING).
#[derive(Clone, Debug, Default, PartialEq)]
pub(crate) struct RowSummary {
    pub rows: u64,
    first_t: Option<f64>,
    last_t: f64,
    /// Rows carrying each flag of [`FLAG_NAMES`], in its order.
    flag_rows: [u64; FLAG_NAMES.len()],
    /// Sample time of the first row without CALIBRATING, and whether that
    /// row was DEGRADED (the start-up window timed out to a fallback).
    calibrated_at: Option<(f64, bool)>,
}

impl RowSummary {
    pub(crate) fn push(&mut self, h: &HeadingOutput) {
        self.rows += 1;
        self.first_t.get_or_insert(h.t_s);
        self.last_t = h.t_s;
        for (n, (flag, _)) in self.flag_rows.iter_mut().zip(FLAG_NAMES) {
            *n += u64::from(h.flags.contains(flag));
        }
        if self.calibrated_at.is_none() && !h.flags.contains(Flags::CALIBRATING) {
            self.calibrated_at = Some((h.t_s, h.flags.contains(Flags::DEGRADED)));
        }
    }

    /// [`Self::push`], and the progress line brought up to date every
    /// [`PROGRESS_ROWS`] rows (every row with `each_row`: at recorded pace);
    /// `bytes`: the input read so far, when known.
    pub(crate) fn push_with_progress(
        &mut self,
        h: &HeadingOutput,
        progress: Option<&mut ProgressLine>,
        each_row: bool,
        bytes: Option<u64>,
    ) {
        self.push(h);
        if let Some(p) = progress
            && (each_row || self.rows.is_multiple_of(PROGRESS_ROWS))
        {
            p.update(self.rows, h.t_s, bytes);
        }
    }

    /// Seconds from the first row to the last.
    pub(crate) fn duration_s(&self) -> f64 {
        self.first_t.map_or(0.0, |t0| self.last_t - t0)
    }

    /// `calibrating 950, hde 12` (rows per flag seen), or `none`.
    pub(crate) fn flags_seen(&self) -> String {
        let seen: Vec<String> = FLAG_NAMES
            .iter()
            .zip(self.flag_rows)
            .filter(|(_, n)| *n > 0)
            .map(|((_, name), n)| format!("{name} {n}"))
            .collect();
        if seen.is_empty() {
            "none".to_string()
        } else {
            seen.join(", ")
        }
    }

    /// When the start-up calibration ended, relative to the first row; says
    /// so plainly when it never did (the heading was held for the whole
    /// run: the robot moved during the start-up window).
    pub(crate) fn calibration_end(&self) -> String {
        match (self.calibrated_at, self.first_t) {
            (Some((t, false)), Some(t0)) => {
                format!("start-up calibration done at t = {:.1} s", t - t0)
            }
            (Some((t, true)), Some(t0)) => format!(
                "the start-up calibration did NOT complete: CALIBRATING until t = {:.1} s, then \
                 DEGRADED (a fallback bias: the robot moved during the start-up window)",
                t - t0
            ),
            _ if self.rows == 0 => "no rows".to_string(),
            _ => "the start-up calibration NEVER finished (every row CALIBRATING: \
                  the robot moved during the start-up window, or the file is shorter than it)"
                .to_string(),
        }
    }
}

/// `config FILE` or `config defaults (no --config)`, and where the
/// calibration came from: the words of the summary line.
pub(crate) fn settings_used(
    config: Option<&Path>,
    calibration_arg: Option<&Path>,
    config_calibration: Option<&Path>,
) -> String {
    let mut s = String::new();
    match config {
        Some(p) => {
            let _ = write!(s, "config {}", p.display());
        }
        None => s.push_str("config defaults (no --config)"),
    }
    match (calibration_arg, config_calibration) {
        (Some(p), _) => {
            let _ = write!(s, ", calibration {}", p.display());
        }
        (None, Some(p)) => {
            let _ = write!(
                s,
                ", calibration {} (the config's [calibration] file)",
                p.display()
            );
        }
        (None, None) => s.push_str(", no calibration"),
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(t_s: f64, flags: Flags) -> HeadingOutput {
        HeadingOutput {
            t_s,
            flags,
            ..HeadingOutput::default()
        }
    }

    #[test]
    fn summary_counts_rows_flags_and_the_end_of_calibration() {
        let mut s = RowSummary::default();
        for i in 0..10 {
            s.push(&row(5.0 + i as f64, Flags::CALIBRATING));
        }
        s.push(&row(15.0, Flags::HDE_APPLIED | Flags::GAP));
        s.push(&row(16.0, Flags::empty()));
        assert_eq!(s.rows, 12);
        assert_eq!(s.duration_s(), 11.0);
        assert_eq!(s.flags_seen(), "calibrating 10, gap 1, hde 1");
        assert_eq!(
            s.calibration_end(),
            "start-up calibration done at t = 10.0 s"
        );
    }

    #[test]
    fn summary_says_when_calibration_timed_out_to_a_fallback() {
        let mut s = RowSummary::default();
        s.push(&row(0.0, Flags::CALIBRATING));
        s.push(&row(20.0, Flags::DEGRADED));
        s.push(&row(21.0, Flags::empty()));
        assert!(
            s.calibration_end().starts_with(
                "the start-up calibration did NOT complete: CALIBRATING until t = 20.0 s"
            ),
            "{}",
            s.calibration_end()
        );
    }

    #[test]
    fn summary_says_when_calibration_never_finished() {
        let mut s = RowSummary::default();
        assert_eq!(s.flags_seen(), "none");
        s.push(&row(0.0, Flags::CALIBRATING));
        assert!(
            s.calibration_end().contains("NEVER finished"),
            "{}",
            s.calibration_end()
        );
    }

    #[test]
    fn settings_name_the_files_used() {
        assert_eq!(
            settings_used(None, None, None),
            "config defaults (no --config), no calibration"
        );
        assert_eq!(
            settings_used(Some(Path::new("a.toml")), None, Some(Path::new("cal.toml"))),
            "config a.toml, calibration cal.toml (the config's [calibration] file)"
        );
        assert_eq!(
            settings_used(None, Some(Path::new("c.toml")), Some(Path::new("x.toml"))),
            "config defaults (no --config), calibration c.toml"
        );
    }
}
