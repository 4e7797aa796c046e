//! A [`StatusV2`] as `key: value` lines or one JSON object: what
//! `l3gd20d echo --status` prints. (The heading's text is [`super::text`].)

use std::fmt::Write as _;

use super::message::{CalibrationState, DaemonState, StatusV2};

/// JSON string contents: quotes, backslashes and control characters escaped.
fn escape(s: &str, out: &mut String) {
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            c if (c as u32) < 0x20 => {
                let _ = write!(out, "\\u{:04x}", c as u32);
            }
            c => out.push(c),
        }
    }
}

fn names(s: &StatusV2) -> (&'static str, &'static str) {
    (
        s.daemon_state().map_or("unknown", DaemonState::as_str),
        s.calibration_state()
            .map_or("unknown", CalibrationState::as_str),
    )
}

/// The status as `key: value` lines (no trailing newline): state, rates,
/// the account of every sample (published, lost by cause), the degraded
/// reasons and the last error.
pub fn format_status(s: &StatusV2, out: &mut String) {
    let (state, cal) = names(s);
    let _ = write!(
        out,
        "state: {state} (calibration {cal}, {} restarts)\n\
         uptime: {:.1} s\n\
         rate: {:.3} Hz measured, {:.3} Hz nominal\n\
         samples: {} read, {} published, last sequence {}\n\
         lost: {} (overrun {}, bus {}, stall {}, dropped {}, publish_failed {})\n\
         faults: {} overruns, {} bus errors, {} stalled transfers, {} input gaps, {} rejected outputs\n\
         flags: 0x{:02x}\n\
         degraded: 0x{:02x}{}\n\
         last_error: {}",
        s.calibration_restarts,
        s.uptime_ns as f64 * 1e-9,
        s.sample_rate_hz,
        s.nominal_rate_hz,
        s.samples,
        s.published,
        s.heading_sequence,
        s.lost(),
        s.lost_overrun,
        s.lost_bus,
        s.lost_stall,
        s.dropped,
        s.publish_failed,
        s.overruns,
        s.bus_errors,
        s.stalled_transfers,
        s.sequence_gaps,
        s.rejected_outputs,
        s.flags,
        s.degraded_reasons,
        if s.degraded_text().is_empty() {
            String::new()
        } else {
            format!(" ({})", s.degraded_text())
        },
        s.last_error(),
    );
}

/// One JSON object: every `StatusV2` field under its own name (the texts
/// decoded, `reserved` left out), plus `state_name`, `calibration_name` and
/// `lost` (by cause, summed). Non-finite rates are `null`.
pub fn format_status_json(s: &StatusV2, out: &mut String) {
    let (state, cal) = names(s);
    let num = |v: f64| {
        if v.is_finite() {
            v.to_string()
        } else {
            "null".to_string()
        }
    };
    let _ = write!(
        out,
        "{{\"state\":{},\"calibration\":{},\"timestamp_ns\":{},\"uptime_ns\":{},\
         \"sample_rate_hz\":{},\"nominal_rate_hz\":{},\"samples\":{},\"heading_sequence\":{},\
         \"overruns\":{},\"bus_errors\":{},\"dropped\":{},\"sequence_gaps\":{},\
         \"calibration_restarts\":{},\"flags\":{},\"published\":{},\"lost_overrun\":{},\
         \"lost_bus\":{},\"lost_stall\":{},\"publish_failed\":{},\"rejected_outputs\":{},\
         \"stalled_transfers\":{},\"degraded_reasons\":{},\"lost\":{},\
         \"state_name\":\"{state}\",\"calibration_name\":\"{cal}\",\"last_error\":\"",
        s.state,
        s.calibration,
        s.timestamp_ns,
        s.uptime_ns,
        num(s.sample_rate_hz),
        num(s.nominal_rate_hz),
        s.samples,
        s.heading_sequence,
        s.overruns,
        s.bus_errors,
        s.dropped,
        s.sequence_gaps,
        s.calibration_restarts,
        s.flags,
        s.published,
        s.lost_overrun,
        s.lost_bus,
        s.lost_stall,
        s.publish_failed,
        s.rejected_outputs,
        s.stalled_transfers,
        s.degraded_reasons,
        s.lost(),
    );
    escape(s.last_error(), out);
    out.push_str("\",\"degraded_text\":\"");
    escape(s.degraded_text(), out);
    out.push_str("\"}");
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::publish::DegradedReasons;

    fn status() -> StatusV2 {
        let mut s = StatusV2 {
            state: DaemonState::SensorFault as u32,
            calibration: CalibrationState::Fallback as u32,
            sample_rate_hz: 759.9,
            samples: 1000,
            published: 990,
            lost_overrun: 1,
            lost_bus: 20,
            lost_stall: 300,
            dropped: 10,
            ..StatusV2::default()
        };
        s.set_degraded(DegradedReasons::FALLBACK_START | DegradedReasons::SENSOR_FAULT);
        s.set_last_error("mock:room: bus \"transfer\" blocked\n");
        s
    }

    #[test]
    fn the_text_names_the_lost_counts_by_cause_and_the_reasons() {
        let mut out = String::new();
        format_status(&status(), &mut out);
        assert!(
            out.starts_with("state: sensor-fault (calibration fallback"),
            "{out}"
        );
        assert!(
            out.contains("lost: 331 (overrun 1, bus 20, stall 300, dropped 10, publish_failed 0)"),
            "{out}"
        );
        assert!(
            out.contains("degraded: 0x21 (start-up window never completed, bias from the table; sensor fault)"),
            "{out}"
        );
    }

    #[test]
    fn the_json_has_the_counts_and_escapes_the_texts() {
        let mut out = String::new();
        format_status_json(&status(), &mut out);
        assert!(
            out.starts_with("{\"state\":4,") && out.ends_with("\"}"),
            "{out}"
        );
        for part in [
            "\"lost\":331,",
            "\"lost_stall\":300,",
            "\"degraded_reasons\":33,",
            "\"state_name\":\"sensor-fault\"",
            r#""last_error":"mock:room: bus \"transfer\" blocked\u000a""#,
            "; sensor fault\"}",
        ] {
            assert!(out.contains(part), "{part} not in {out}");
        }
    }
}
