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
//!
//! One `#` line comes before the header ([`heading_csv_metadata`]): it names
//! the format and the meaning of the `motion_state` numbers and `flags`
//! bits, so the file explains itself. As in the recording format, a line
//! starting with `#` is a comment: every reader skips it.

use std::io::{self, Write};

use crate::sample::{FLAG_NAMES, HeadingOutput, MOTION_STATES};

/// The header line of the heading output CSV (without the newline).
pub const HEADING_CSV_HEADER: &str = "t_s,heading_deg,yaw_rate_dps,bias_dps,heading_std_deg,temperature_c,vibration,motion_state,flags";

/// The first words of the heading CSV's metadata line.
pub const HEADING_CSV_MAGIC: &str = "# l3gd20d heading v1";

/// The metadata line before the header (without the newline):
/// `# l3gd20d heading v1 motion_state=0:calibrating,1:still,2:straight,3:turning
/// flags=bit0:calibrating,bit1:degraded,...`.
pub fn heading_csv_metadata() -> String {
    let states: Vec<String> = MOTION_STATES
        .iter()
        .map(|m| format!("{}:{}", *m as u32, m.as_str()))
        .collect();
    let flags: Vec<String> = FLAG_NAMES
        .iter()
        .map(|(f, name)| format!("bit{}:{name}", f.bits().trailing_zeros()))
        .collect();
    format!(
        "{HEADING_CSV_MAGIC} motion_state={} flags={}",
        states.join(","),
        flags.join(",")
    )
}

/// Appends one row (with its newline) for `h` to `line`.
pub fn write_heading_row(line: &mut Vec<u8>, h: &HeadingOutput) {
    let mut row = Row::new();
    match fast_row(&mut row, h) {
        Some(()) => line.extend_from_slice(row.bytes()),
        None => slow_row(line, h),
    }
}

/// Formats the row into `row` when every number takes the fast path (all
/// rows of a normal run); `None` sends it to [`slow_row`].
fn fast_row(row: &mut Row, h: &HeadingOutput) -> Option<()> {
    row.n = 0;
    row.stamp(stamp_ns(h.t_s)?);
    for v in [
        h.heading_deg,
        h.yaw_rate_dps,
        h.bias_dps,
        h.heading_std_deg,
        h.temperature_c,
        h.vibration,
    ] {
        row.push(b',');
        row.fixed6(v.is_sign_negative(), micro_units(v)?);
    }
    row.push(b',');
    row.int(h.motion_state as u64);
    row.push(b',');
    row.int(u64::from(h.flags.bits()));
    row.push(b'\n');
    Some(())
}

/// The row number by number, each with its own fall-back to std.
fn slow_row(line: &mut Vec<u8>, h: &HeadingOutput) {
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

/// The longest fast row: a stamp of 17 bytes, six numbers of at most 15
/// (sign, 7 digits, point, 6 decimals), two integers of at most 20 and 10,
/// 8 commas and the newline: 146.
const ROW_MAX: usize = 160;

/// A row being formatted, on the stack.
struct Row {
    b: [u8; ROW_MAX],
    n: usize,
}

impl Row {
    fn new() -> Self {
        Row {
            b: [0; ROW_MAX],
            n: 0,
        }
    }

    fn bytes(&self) -> &[u8] {
        &self.b[..self.n]
    }

    fn push(&mut self, c: u8) {
        self.b[self.n] = c;
        self.n += 1;
    }

    fn extend(&mut self, s: &[u8]) {
        self.b[self.n..self.n + s.len()].copy_from_slice(s);
        self.n += s.len();
    }

    /// `v` in decimal: up to 999 by table (the whole part of almost every
    /// number of a row), larger by `itoa`.
    fn int(&mut self, v: u64) {
        if v < 10 {
            self.push(b'0' + v as u8);
        } else if v < 100 {
            self.extend(&pair(v as u32));
        } else if v < 1000 {
            self.push(b'0' + (v / 100) as u8);
            self.extend(&pair((v % 100) as u32));
        } else {
            self.extend(itoa::Buffer::new().format(v).as_bytes());
        }
    }

    /// `units` millionths as `{:.6}` writes them.
    fn fixed6(&mut self, negative: bool, units: u64) {
        if negative {
            self.push(b'-');
        }
        self.int(units / 1_000_000);
        self.push(b'.');
        self.extend(&six_digits((units % 1_000_000) as u32));
    }

    /// A stamp of `ns` nanoseconds as its shortest text.
    fn stamp(&mut self, ns: u64) {
        self.int(ns / 1_000_000_000);
        let frac = (ns % 1_000_000_000) as u32;
        if frac != 0 {
            self.push(b'.');
            self.extend(&nine_digits(frac)[..9 - trailing_decimal_zeros(frac)]);
        }
    }
}

/// `|x| * 1e6` rounded to the integer that `format!("{x:.6}")` prints, when
/// that can be told from the f64 product; `None` otherwise.
fn micro_units(x: f64) -> Option<u64> {
    // Below 2^42 the product x * 1e6 is within 2^-11 of its exact value, so
    // unless it lies within 1e-3 of a half-integer it rounds to the same
    // integer as the exact decimal expansion that std rounds.
    const LIMIT: f64 = (1u64 << 42) as f64;
    let scaled = x.abs() * 1e6;
    if scaled < LIMIT {
        // Below 2^42 the signed conversion is exact and one instruction.
        let whole = scaled as i64 as u64;
        let frac = scaled - whole as f64;
        if (frac - 0.5).abs() > 1e-3 {
            return Some(whole + u64::from(frac > 0.5));
        }
    }
    None
}

/// `x` in integer nanoseconds when the shortest text of `x` is that of
/// `n * 10^-9`; `None` otherwise.
fn stamp_ns(x: f64) -> Option<u64> {
    // Timestamps have at most 9 decimals. When n / 1e9 gives back x, the
    // text of n * 10^-9 parses to x (both the division and the parse round
    // the same exact quotient), and below 4e6 s the f64 spacing is under
    // 1e-9, so no shorter decimal reaches x: stripping the trailing zeros
    // gives std's shortest form.
    if (0.0..4e6).contains(&x) && x.is_sign_positive() {
        // x * 1e9 < 2^52, where adding 0.5 is exact: the truncation is
        // `round()` (half away from zero) without the libm call.
        let n = (x * 1e9 + 0.5) as i64 as u64;
        if n as f64 / 1e9 == x {
            return Some(n);
        }
    }
    None
}

/// Appends `x` formatted exactly as `format!("{x:.6}")`.
pub fn push_fixed6(line: &mut Vec<u8>, x: f64) {
    match micro_units(x) {
        Some(n) => {
            if x.is_sign_negative() {
                line.push(b'-');
            }
            push_u64(line, n / 1_000_000);
            line.push(b'.');
            line.extend_from_slice(&six_digits((n % 1_000_000) as u32));
        }
        None => {
            let _ = write!(line, "{x:.6}");
        }
    }
}

/// Appends `x` formatted exactly as `format!("{x}")` (the shortest text
/// that parses back to `x`).
pub fn push_shortest(line: &mut Vec<u8>, x: f64) {
    match stamp_ns(x) {
        Some(n) => {
            push_u64(line, n / 1_000_000_000);
            let frac = (n % 1_000_000_000) as u32;
            if frac != 0 {
                line.push(b'.');
                line.extend_from_slice(&nine_digits(frac)[..9 - trailing_decimal_zeros(frac)]);
            }
        }
        None => {
            let _ = write!(line, "{x}");
        }
    }
}

/// The number of trailing decimal zeros of `n` > 0.
fn trailing_decimal_zeros(mut n: u32) -> usize {
    let mut z = 0;
    while n.is_multiple_of(10) {
        n /= 10;
        z += 1;
    }
    z
}

/// "00".."99": two digits per table look-up.
const PAIRS: &[u8; 200] = b"0001020304050607080910111213141516171819\
2021222324252627282930313233343536373839\
4041424344454647484950515253545556575859\
6061626364656667686970717273747576777879\
8081828384858687888990919293949596979899";

/// The two decimal digits of `n` < 100.
fn pair(n: u32) -> [u8; 2] {
    let i = n as usize * 2;
    [PAIRS[i], PAIRS[i + 1]]
}

/// The six decimal digits of `n` < 10^6, zero-padded.
fn six_digits(n: u32) -> [u8; 6] {
    let [a, b] = pair(n / 10_000);
    let [c, d] = pair(n / 100 % 100);
    let [e, f] = pair(n % 100);
    [a, b, c, d, e, f]
}

/// The nine decimal digits of `n` < 10^9, zero-padded.
fn nine_digits(n: u32) -> [u8; 9] {
    let [a, b, c, d, e, f] = six_digits(n % 1_000_000);
    let high = n / 1_000_000;
    let [g, h] = pair(high % 100);
    [b'0' + (high / 100) as u8, g, h, a, b, c, d, e, f]
}

fn push_u64(line: &mut Vec<u8>, n: u64) {
    line.extend_from_slice(itoa::Buffer::new().format(n).as_bytes());
}

/// Writes the heading output CSV: the metadata line and the header on
/// creation, then one row per [`HeadingOutput`]. Wrap a file or stdout in a
/// `BufWriter` first.
pub struct HeadingCsvWriter<W: Write> {
    out: W,
    row: Row,
    line: Vec<u8>,
}

impl<W: Write> HeadingCsvWriter<W> {
    /// Writes the metadata line and the header line.
    pub fn new(mut out: W) -> io::Result<Self> {
        out.write_all(heading_csv_metadata().as_bytes())?;
        out.write_all(b"\n")?;
        out.write_all(HEADING_CSV_HEADER.as_bytes())?;
        out.write_all(b"\n")?;
        Ok(HeadingCsvWriter {
            out,
            row: Row::new(),
            line: Vec::with_capacity(128),
        })
    }

    /// Writes one row.
    pub fn write(&mut self, h: &HeadingOutput) -> io::Result<()> {
        // What write_heading_row does, without the copy through a Vec.
        if fast_row(&mut self.row, h).is_some() {
            return self.out.write_all(self.row.bytes());
        }
        self.line.clear();
        slow_row(&mut self.line, h);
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
    fn writer_starts_with_the_metadata_line_then_the_header() {
        let mut w = HeadingCsvWriter::new(Vec::new()).unwrap();
        w.write(&HeadingOutput::default()).unwrap();
        let text = String::from_utf8(w.finish().unwrap()).unwrap();
        assert_eq!(
            text,
            format!(
                "{}\n{HEADING_CSV_HEADER}\n0,0.000000,0.000000,0.000000,0.000000,0.000000,0.000000,0,0\n",
                heading_csv_metadata()
            )
        );
    }

    #[test]
    fn metadata_line_names_every_motion_state_and_flag_bit() {
        assert_eq!(
            heading_csv_metadata(),
            "# l3gd20d heading v1 motion_state=0:calibrating,1:still,2:straight,3:turning \
             flags=bit0:calibrating,bit1:degraded,bit2:saturated,bit3:gap,bit4:hde,bit5:sensor-fault"
        );
    }
}
