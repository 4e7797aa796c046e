//! The heading output CSV (docs/architecture.md section 4): what `replay --output`
//! writes, and the daemon's optional CSV output. One formatting function,
//! [`write_heading_row`], so that every writer of this format agrees byte
//! for byte.
//!
//! `t_s` is written as the shortest text that parses back to the same f64
//! (`{}`), so it matches the input recording's value; the angles, rates,
//! temperature and vibration with 6 decimals (`{:.6}`, byte-identical to
//! std's formatting, but with a fast path: this is the hot loop of replay);
//! `motion_state` as its number.

use std::io::{self, Write};

use crate::sample::HeadingOutput;

/// The header line of the heading output CSV (without the newline).
pub const HEADING_CSV_HEADER: &str = "t_s,heading_deg,yaw_rate_dps,bias_dps,heading_std_deg,temperature_c,vibration,motion_state,flags";

/// Appends one row (with its newline) for `h` to `line`.
pub fn write_heading_row(line: &mut Vec<u8>, h: &HeadingOutput) {
    // Writing into a Vec cannot fail.
    push_shortest(line, h.t_s);
    for v in [
        h.heading_deg,
        h.yaw_rate_dps,
        h.bias_dps,
        h.heading_std_deg,
        h.temperature_c,
        h.vibration,
    ] {
        line.push(b',');
        push_fixed6(line, v);
    }
    line.push(b',');
    push_u64(line, h.motion_state as u64);
    line.push(b',');
    push_u64(line, u64::from(h.flags.bits()));
    line.push(b'\n');
}

/// Appends `x` formatted exactly as `format!("{x:.6}")`.
pub fn push_fixed6(line: &mut Vec<u8>, x: f64) {
    // Below 2^42 the product x * 1e6 is within 2^-11 of its exact value, so
    // unless it lies within 1e-3 of a half-integer it rounds to the same
    // integer as the exact decimal expansion that std rounds.
    const LIMIT: f64 = (1u64 << 42) as f64;
    let scaled = x.abs() * 1e6;
    if scaled < LIMIT {
        let whole = scaled as u64;
        let frac = scaled - whole as f64;
        if (frac - 0.5).abs() > 1e-3 {
            let n = whole + u64::from(frac > 0.5);
            if x.is_sign_negative() {
                line.push(b'-');
            }
            push_u64(line, n / 1_000_000);
            line.push(b'.');
            push_digits(line, n % 1_000_000, 6);
            return;
        }
    }
    let _ = write!(line, "{x:.6}");
}

/// Appends `x` formatted exactly as `format!("{x}")` (the shortest text
/// that parses back to `x`).
pub fn push_shortest(line: &mut Vec<u8>, x: f64) {
    // Timestamps have at most 9 decimals. When n / 1e9 gives back x, the
    // text of n * 10^-9 parses to x (both the division and the parse round
    // the same exact quotient), and below 4e6 s the f64 spacing is under
    // 1e-9, so no shorter decimal reaches x: stripping the trailing zeros
    // gives std's shortest form.
    if (0.0..4e6).contains(&x) && x.is_sign_positive() {
        let n = (x * 1e9).round() as u64;
        if n as f64 / 1e9 == x {
            push_u64(line, n / 1_000_000_000);
            let mut frac = n % 1_000_000_000;
            if frac != 0 {
                let mut width = 9;
                while frac.is_multiple_of(10) {
                    frac /= 10;
                    width -= 1;
                }
                line.push(b'.');
                push_digits(line, frac, width);
            }
            return;
        }
    }
    let _ = write!(line, "{x}");
}

/// Appends the `width` lowest decimal digits of `n`, zero-padded.
fn push_digits(line: &mut Vec<u8>, mut n: u64, width: usize) {
    let mut digits = [b'0'; 20];
    for d in digits[..width].iter_mut().rev() {
        *d = b'0' + (n % 10) as u8;
        n /= 10;
    }
    line.extend_from_slice(&digits[..width]);
}

fn push_u64(line: &mut Vec<u8>, n: u64) {
    line.extend_from_slice(itoa::Buffer::new().format(n).as_bytes());
}

/// Writes the heading output CSV: the header on creation, then one row per
/// [`HeadingOutput`]. Wrap a file or stdout in a `BufWriter` first.
pub struct HeadingCsvWriter<W: Write> {
    out: W,
    line: Vec<u8>,
}

impl<W: Write> HeadingCsvWriter<W> {
    /// Writes the header line.
    pub fn new(mut out: W) -> io::Result<Self> {
        out.write_all(HEADING_CSV_HEADER.as_bytes())?;
        out.write_all(b"\n")?;
        Ok(HeadingCsvWriter {
            out,
            line: Vec::with_capacity(128),
        })
    }

    /// Writes one row.
    pub fn write(&mut self, h: &HeadingOutput) -> io::Result<()> {
        self.line.clear();
        write_heading_row(&mut self.line, h);
        self.out.write_all(&self.line)
    }

    pub fn flush(&mut self) -> io::Result<()> {
        self.out.flush()
    }

    /// Flushes and returns the inner writer.
    pub fn finish(mut self) -> io::Result<W> {
        self.out.flush()?;
        Ok(self.out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sample::{Flags, MotionState};
    use proptest::prelude::*;

    fn fixed6(x: f64) -> String {
        let mut v = Vec::new();
        push_fixed6(&mut v, x);
        String::from_utf8(v).unwrap()
    }

    #[test]
    fn fixed6_matches_std_on_edge_values() {
        for x in [
            0.0,
            -0.0,
            1e-7,
            -1e-7,
            5e-7,
            -5e-7,
            0.0000005000001,
            0.1234565,
            1.0000005,
            2.5e-6,
            123.456789,
            -179.999_999_5,
            4.0e6,
            4.5e6,
            1e300,
            f64::MIN_POSITIVE,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::MAX,
        ] {
            assert_eq!(fixed6(x), format!("{x:.6}"), "{x:e}");
        }
    }

    fn shortest(x: f64) -> String {
        let mut v = Vec::new();
        push_shortest(&mut v, x);
        String::from_utf8(v).unwrap()
    }

    #[test]
    fn shortest_matches_std_on_edge_values() {
        for x in [
            0.0,
            -0.0,
            1.0,
            5e-10,
            1e-9,
            0.1,
            0.1 + 0.2,
            0.010526315,
            1.5,
            123.456789012,
            3_999_999.999_999_999,
            4e6,
            1e300,
            -1.5,
            f64::NAN,
            f64::INFINITY,
            f64::MIN_POSITIVE,
        ] {
            assert_eq!(shortest(x), format!("{x}"), "{x:e}");
        }
    }

    proptest! {
        #[test]
        fn shortest_matches_std(x in proptest::num::f64::ANY) {
            prop_assert_eq!(shortest(x), format!("{x}"));
        }

        #[test]
        fn shortest_matches_std_on_recorded_stamps(ns in 0u64..4_000_000_000_000_000, k in 0u32..10) {
            // Stamps as `record` writes them (9 decimals) and shorter ones.
            let t = (ns / 10u64.pow(k) * 10u64.pow(k)) as f64 / 1e9;
            prop_assert_eq!(shortest(t), format!("{t}"));
        }

        #[test]
        fn fixed6_matches_std(x in proptest::num::f64::ANY) {
            prop_assert_eq!(fixed6(x), format!("{x:.6}"));
        }

        #[test]
        fn fixed6_matches_std_on_degrees(x in -1e5f64..1e5) {
            prop_assert_eq!(fixed6(x), format!("{x:.6}"));
        }

        #[test]
        fn fixed6_matches_std_near_ties(n in -10_000_000_000i64..10_000_000_000, k in -3i64..=3) {
            let x = (n as f64 + 0.5) / 1e6 + k as f64 * 1e-13;
            prop_assert_eq!(fixed6(x), format!("{x:.6}"));
        }
    }

    #[test]
    fn row_has_the_header_columns_in_order() {
        let h = HeadingOutput {
            t_s: 0.010526315,
            heading_deg: -1.5,
            yaw_rate_dps: 90.0,
            bias_dps: 0.1234567,
            heading_std_deg: 0.5,
            temperature_c: -2.0,
            vibration: 1e-3,
            motion_state: MotionState::Turning,
            flags: Flags::from_bits_retain(9),
        };
        let mut line = Vec::new();
        write_heading_row(&mut line, &h);
        assert_eq!(
            String::from_utf8(line).unwrap(),
            "0.010526315,-1.500000,90.000000,0.123457,0.500000,-2.000000,0.001000,3,9\n"
        );
        assert_eq!(HEADING_CSV_HEADER.split(',').count(), 9);
    }

    #[test]
    fn writer_starts_with_the_header() {
        let mut w = HeadingCsvWriter::new(Vec::new()).unwrap();
        w.write(&HeadingOutput::default()).unwrap();
        let text = String::from_utf8(w.finish().unwrap()).unwrap();
        assert_eq!(
            text,
            format!(
                "{HEADING_CSV_HEADER}\n0,0.000000,0.000000,0.000000,0.000000,0.000000,0.000000,0,0\n"
            )
        );
    }
}
