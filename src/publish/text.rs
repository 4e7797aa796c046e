//! A heading as one line of text or one JSON object: what `l3gd20d echo`
//! prints and what `run --watch` shows, in one place.

use std::fmt::Write as _;

use super::message::HeadingV1;
use crate::sample::{FLAG_NAMES, Flags};

fn motion_name(h: &HeadingV1) -> &'static str {
    h.motion().map_or("unknown", |m| m.as_str())
}

/// `t=12.345678901 seq=4 heading=40.000deg ... dtemp=+1.50C state=turning flags=0x10(hde)`
///
/// `t` is the sample's `timestamp_ns`: CLOCK_MONOTONIC seconds (since the
/// machine booted, not since the daemon started). `dtemp` is the temperature
/// change since start-up (the chip's sensor has no absolute calibration),
/// always with its sign.
pub fn format_line(h: &HeadingV1, out: &mut String) {
    let _ = write!(
        out,
        "t={}.{:09} seq={} heading={:.3}deg unwrapped={:.3}deg rate={:.3}dps std={:.3}deg \
         bias={:.4}dps dtemp={:+.2}C state={} flags=0x{:02x}",
        h.timestamp_ns / 1_000_000_000,
        h.timestamp_ns % 1_000_000_000,
        h.sequence,
        h.heading_rad.to_degrees(),
        h.heading_unwrapped_rad.to_degrees(),
        h.yaw_rate_rad_s.to_degrees(),
        h.heading_std_rad.to_degrees(),
        (h.bias_rad_s as f64).to_degrees(),
        h.temperature_c,
        motion_name(h),
        h.flags,
    );
    let names: Vec<&str> = FLAG_NAMES
        .iter()
        .filter(|(bit, _)| Flags::from_bits_retain(h.flags).contains(*bit))
        .map(|(_, n)| *n)
        .collect();
    if !names.is_empty() {
        let _ = write!(out, "({})", names.join(","));
    }
}

/// One JSON object with every `HeadingV1` field under its own name, plus
/// `motion` (the state's name). Non-finite numbers are `null`.
pub fn format_json(h: &HeadingV1, out: &mut String) {
    fn num(out: &mut String, key: &str, v: f64, first: bool) {
        let sep = if first { "" } else { "," };
        if v.is_finite() {
            let _ = write!(out, "{sep}\"{key}\":{v}");
        } else {
            let _ = write!(out, "{sep}\"{key}\":null");
        }
    }
    out.push('{');
    let _ = write!(
        out,
        "\"timestamp_ns\":{},\"sequence\":{}",
        h.timestamp_ns, h.sequence
    );
    num(out, "heading_rad", h.heading_rad, false);
    num(out, "heading_unwrapped_rad", h.heading_unwrapped_rad, false);
    num(out, "yaw_rate_rad_s", h.yaw_rate_rad_s, false);
    num(out, "heading_std_rad", h.heading_std_rad, false);
    // f32 printed as f32 (shortest form), not widened to f64 digits.
    for (key, v) in [
        ("bias_rad_s", h.bias_rad_s),
        ("temperature_c", h.temperature_c),
    ] {
        if v.is_finite() {
            let _ = write!(out, ",\"{key}\":{v}");
        } else {
            let _ = write!(out, ",\"{key}\":null");
        }
    }
    let _ = write!(
        out,
        ",\"motion_state\":{},\"motion\":\"{}\",\"flags\":{}}}",
        h.motion_state,
        motion_name(h),
        h.flags
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    fn heading() -> HeadingV1 {
        HeadingV1 {
            timestamp_ns: 12_000_000_345,
            sequence: 4,
            heading_rad: 40f64.to_radians(),
            heading_unwrapped_rad: 400f64.to_radians(),
            yaw_rate_rad_s: 5f64.to_radians(),
            heading_std_rad: 0.25f64.to_radians(),
            bias_rad_s: -0.5,
            temperature_c: 1.5,
            motion_state: 3,
            flags: (Flags::HDE_APPLIED | Flags::GAP).bits(),
        }
    }

    #[test]
    fn text_line_shows_degrees_state_and_flag_names() {
        let mut s = String::new();
        format_line(&heading(), &mut s);
        assert!(
            s.starts_with("t=12.000000345 seq=4 heading=40.000deg unwrapped=400.000deg"),
            "{s}"
        );
        assert!(s.contains("rate=5.000dps std=0.250deg"), "{s}");
        assert!(
            s.contains(" dtemp=+1.50C state=turning flags=0x18(gap,hde)"),
            "{s}"
        );
    }

    #[test]
    fn temperature_is_a_signed_change() {
        let mut s = String::new();
        format_line(&HeadingV1::default(), &mut s);
        assert!(s.contains(" dtemp=+0.00C "), "{s}");
        let h = HeadingV1 {
            temperature_c: -0.4,
            ..HeadingV1::default()
        };
        s.clear();
        format_line(&h, &mut s);
        assert!(s.contains(" dtemp=-0.40C "), "{s}");
    }

    #[test]
    fn text_line_without_flags_has_no_names() {
        let mut s = String::new();
        format_line(&HeadingV1::default(), &mut s);
        assert!(s.ends_with("state=calibrating flags=0x00"), "{s}");
    }

    #[test]
    fn json_has_every_field_and_round_trips_the_numbers() {
        let h = heading();
        let mut s = String::new();
        format_json(&h, &mut s);
        assert!(s.starts_with('{') && s.ends_with('}'), "{s}");
        let field = |key: &str| -> String {
            let start = s
                .find(&format!("\"{key}\":"))
                .unwrap_or_else(|| panic!("{key} in {s}"))
                + key.len()
                + 3;
            let rest = &s[start..];
            rest[..rest.find([',', '}']).unwrap()].to_string()
        };
        assert_eq!(field("timestamp_ns"), "12000000345");
        assert_eq!(field("sequence"), "4");
        assert_eq!(field("heading_rad").parse::<f64>().unwrap(), h.heading_rad);
        assert_eq!(
            field("heading_unwrapped_rad").parse::<f64>().unwrap(),
            h.heading_unwrapped_rad
        );
        assert_eq!(
            field("yaw_rate_rad_s").parse::<f64>().unwrap(),
            h.yaw_rate_rad_s
        );
        assert_eq!(
            field("heading_std_rad").parse::<f64>().unwrap(),
            h.heading_std_rad
        );
        assert_eq!(field("bias_rad_s"), "-0.5");
        assert_eq!(field("temperature_c"), "1.5");
        assert_eq!(field("motion_state"), "3");
        assert_eq!(field("motion"), "\"turning\"");
        assert_eq!(field("flags"), "24");
    }

    #[test]
    fn json_writes_null_for_non_finite_numbers() {
        let h = HeadingV1 {
            heading_std_rad: f64::INFINITY,
            bias_rad_s: f32::NAN,
            ..Default::default()
        };
        let mut s = String::new();
        format_json(&h, &mut s);
        assert!(s.contains("\"heading_std_rad\":null"), "{s}");
        assert!(s.contains("\"bias_rad_s\":null"), "{s}");
    }
}
