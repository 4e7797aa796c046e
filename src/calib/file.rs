//! The calibration file: the TOML that `calibrate` writes.

use std::fmt::Write as _;

use super::Fitted;

/// The calibration file for a fit: the calibration as TOML, with the fit's
/// report (and so the uncertainties) as comments above it.
pub fn to_toml(fitted: &Fitted) -> Result<String, toml::ser::Error> {
    let body = toml::to_string(&fitted.calibration())?;
    let mut s = String::from("# written by l3gd20d calibrate\n");
    for line in fitted.report().to_string().lines() {
        let _ = writeln!(s, "# {line}");
    }
    s.push_str(&body);
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::super::fit;
    use super::super::testing::{paper_opts, paper_test, record, unit};
    use super::*;
    use crate::pipeline::Calibration;
    use std::path::Path;

    #[test]
    fn written_toml_round_trips_through_calibration_parse() {
        let input = record(&unit(), &paper_test(3, 2.0), 10, true);
        let f = fit(&[input], &paper_opts()).unwrap();
        let text = to_toml(&f).unwrap();
        let back = Calibration::parse(&text, Path::new("cal.toml")).unwrap();
        assert_eq!(back, f.calibration());
        assert!(text.contains("+-"), "{text}");
    }
}
