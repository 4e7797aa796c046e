//! The calibration file: the TOML that `calibrate` writes and `run`,
//! `replay`, `evaluate` and `check-config` read. The one calib file that
//! touches the file system, since the file is its job.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::Fitted;
use crate::pipeline::Calibration;
use crate::pipeline::calibration::CalibrationValueError;

/// A calibration file that cannot be read or used; each names the file
/// (and, for a value, its line and key).
#[derive(Debug, thiserror::Error)]
pub enum CalibFileError {
    #[error("{}: {error}", path.display())]
    Read {
        path: PathBuf,
        error: std::io::Error,
    },
    /// Not TOML, an unknown key, a wrong type or length: `FILE:LINE[:COL]: key: what`.
    #[error("{message}")]
    Parse { path: PathBuf, message: String },
    /// A value outside its range ([`crate::pipeline::calibration::limits`]):
    /// `FILE:LINE: key: value is outside min..=max`.
    #[error("{message}")]
    Invalid {
        path: PathBuf,
        message: String,
        error: CalibrationValueError,
    },
    /// A calibration that TOML cannot represent (not expected: every field
    /// is a number or a table of numbers).
    #[error(transparent)]
    Write(#[from] toml::ser::Error),
}

impl CalibFileError {
    /// True when the file given is at fault (exit 2): any file that cannot be
    /// read, parsed or used, as the daemon has always treated it.
    pub fn is_bad_input(&self) -> bool {
        !matches!(self, CalibFileError::Write(_))
    }
}

/// Reads and parses a calibration file (a regular file of at most
/// [`crate::bounded::SMALL_FILE_MAX_BYTES`]).
pub fn load(path: &Path) -> Result<Calibration, CalibFileError> {
    let text = crate::bounded::read_small_text(path).map_err(|error| CalibFileError::Read {
        path: path.to_path_buf(),
        error,
    })?;
    parse(&text, path)
}

/// The arrays of fixed length and their lengths: serde would take the first
/// elements of a longer one and ignore the rest.
const FIXED_ARRAYS: [(&str, usize); 2] = [("scale", 3), ("tilt", 2)];

/// Parses a calibration file's text and checks its values; `origin` names
/// it in errors, with the line of the key at fault.
pub fn parse(text: &str, origin: &Path) -> Result<Calibration, CalibFileError> {
    use crate::config::Problem;
    use crate::config::locate::{Document, format_problem};
    let parse_error = |doc: Option<&Document>, p: Problem| CalibFileError::Parse {
        path: origin.to_path_buf(),
        message: format_problem(origin, text, doc, &p),
    };
    let doc = Document::parse(text).map_err(|p| parse_error(None, p))?;
    for (key, len) in FIXED_ARRAYS {
        let Some(items) = doc.top_array(key) else {
            continue;
        };
        let problem = if items.len() != len {
            Some((
                format!(
                    "has {} elements, expected exactly {len} numbers",
                    items.len()
                ),
                items.get(len).map(|(_, span)| span.clone()),
            ))
        } else {
            items
                .iter()
                .enumerate()
                .find(|(_, (number, _))| !number)
                .map(|(i, (_, span))| (format!("element {i} is not a number"), Some(span.clone())))
        };
        if let Some((message, span)) = problem {
            let p = Problem {
                key: key.to_string(),
                message,
                span,
            };
            return Err(parse_error(Some(&doc), p));
        }
    }
    let cal: Calibration =
        toml::from_str(text).map_err(|e| parse_error(Some(&doc), doc.problem_from_toml(&e)))?;
    cal.validate().map_err(|error| {
        let p = Problem {
            key: error.key.clone(),
            message: error.message.clone(),
            span: None,
        };
        CalibFileError::Invalid {
            path: origin.to_path_buf(),
            message: format_problem(origin, text, Some(&doc), &p),
            error,
        }
    })?;
    Ok(cal)
}

/// The calibration file for a fit: the calibration as TOML, with the fit's
/// report (and so the uncertainties) as comments above it.
pub fn to_toml(fitted: &Fitted) -> Result<String, CalibFileError> {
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
    use crate::pipeline::MotionBiasPoint;

    #[test]
    fn written_toml_round_trips_through_calibration_parse() {
        let input = record(&unit(), &paper_test(3, 2.0), 10, true);
        let f = fit(&[input], &paper_opts()).unwrap();
        let text = to_toml(&f).unwrap();
        let back = parse(&text, Path::new("cal.toml")).unwrap();
        assert_eq!(back, f.calibration());
        assert!(text.contains("+-"), "{text}");
    }

    #[test]
    fn an_empty_file_is_the_identity_calibration() {
        let c = parse("", Path::new("cal.toml")).unwrap();
        assert_eq!(c, Calibration::default());
        assert_eq!(c.scale, [1.0; 3]);
    }

    #[test]
    fn a_full_file_round_trips() {
        let c = Calibration {
            scale: [1.0, 0.99, 1.01],
            scale_tempco_per_c: 1e-4,
            tilt: Some([0.01, -0.02]),
            bias_tempco_dps_per_c: Some(0.03),
            motion_bias: vec![MotionBiasPoint {
                vibration: 0.5,
                temperature_c: 1.0,
                offset_dps: -0.6,
            }],
            motion_bias_std_dps: Some(0.02),
            scale_std: Some(0.001),
            motion_bias_stop_deg: Some(0.26),
            motion_bias_stop_std_deg: Some(0.01),
        };
        let text = toml::to_string(&c).unwrap();
        assert_eq!(parse(&text, Path::new("x")).unwrap(), c);
    }

    #[test]
    fn an_unknown_key_is_an_error_naming_the_file_and_key() {
        let e = parse("scael = [1.0, 1.0, 1.0]", Path::new("unit7.toml")).unwrap_err();
        assert!(e.is_bad_input());
        let msg = e.to_string();
        assert!(msg.contains("unit7.toml") && msg.contains("scael"), "{msg}");
    }

    #[test]
    fn a_negative_scale_is_refused() {
        let e = parse("scale = [1.0, -1.0, 1.0]", Path::new("c.toml")).unwrap_err();
        assert!(e.is_bad_input());
        assert_eq!(e.to_string(), "c.toml:1: scale[1]: -1 is outside 0.5..=2");
    }

    #[test]
    fn huge_values_are_refused_with_their_line() {
        let e = parse(
            "# unit 7\n[[motion_bias]]\nvibration = 0.5\noffset_dps = 1e300\n",
            Path::new("c.toml"),
        )
        .unwrap_err();
        assert_eq!(
            e.to_string(),
            "c.toml:4: motion_bias[0].offset_dps: 1e300 is outside -10..=10"
        );
        let e = parse("scale = [1.0, 1.0, 1e300]\n", Path::new("c.toml")).unwrap_err();
        assert_eq!(
            e.to_string(),
            "c.toml:1: scale[2]: 1e300 is outside 0.5..=2"
        );
    }

    #[test]
    fn arrays_of_the_wrong_length_or_with_non_numbers_are_refused() {
        let e = parse("\nscale = [1, 1, 1, \"x\", {a = 1}]\n", Path::new("c.toml")).unwrap_err();
        assert!(e.is_bad_input());
        assert_eq!(
            e.to_string(),
            "c.toml:2:19: scale: has 5 elements, expected exactly 3 numbers"
        );
        let e = parse("tilt = [0.1]\n", Path::new("c.toml")).unwrap_err();
        assert_eq!(
            e.to_string(),
            "c.toml:1: tilt: has 1 elements, expected exactly 2 numbers"
        );
        let e = parse("scale = [1, \"1\", 1]\n", Path::new("c.toml")).unwrap_err();
        assert_eq!(
            e.to_string(),
            "c.toml:1:13: scale: element 1 is not a number"
        );
        // Integers are numbers.
        assert_eq!(
            parse("scale = [1, 1, 2]\n", Path::new("c.toml"))
                .unwrap()
                .scale,
            [1.0, 1.0, 2.0]
        );
    }

    #[test]
    fn a_missing_file_is_bad_input_naming_it() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("nowhere.toml");
        let e = load(&path).unwrap_err();
        assert!(e.is_bad_input());
        assert!(
            e.to_string().starts_with(&format!("{}: ", path.display())),
            "{e}"
        );
    }

    #[test]
    fn a_file_on_disk_loads() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("unit.toml");
        std::fs::write(&path, "tilt = [0.01, 0.02]\n").unwrap();
        assert_eq!(load(&path).unwrap().tilt, Some([0.01, 0.02]));
    }
}
