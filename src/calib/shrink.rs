//! Shrinkage: a term as uncertain as its value is mostly noise, and applying
//! noise makes the heading worse than not calibrating it at all.

use super::{Estimate, Fitted};

/// The share of a fitted value to keep given its standard error: v^2 / (v^2 +
/// se^2), the least-squares shrinkage towards 0.
pub(super) fn shrinkage(e: &Estimate) -> f64 {
    match (e.fixed, e.std_err) {
        (false, Some(se)) if se > 0.0 => e.value * e.value / (e.value * e.value + se * se),
        _ => 1.0,
    }
}

/// The optional motion-bias terms (vibration, temperature) are shrunk by
/// their own uncertainty; one that keeps under half its value is dropped.
pub(super) fn shrink_optional_terms(f: &mut Fitted) {
    for (name, slot) in [
        ("k_vibration", &mut f.k_vibration),
        ("k_temperature", &mut f.k_temperature),
    ] {
        let Some(e) = slot.as_mut() else { continue };
        let keep = shrinkage(e);
        if keep < 0.5 {
            f.notes.push(format!(
                "{name} dropped: {:.4} +- {:.4} is not distinguishable from 0",
                e.value,
                e.std_err.unwrap_or(0.0)
            ));
            *slot = None;
        } else if keep < 1.0 {
            f.notes.push(format!(
                "{name} shrunk to {:.0} % of its fit ({:.4}) for its uncertainty",
                keep * 100.0,
                e.value
            ));
            e.value *= keep;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::testing::{paper_opts, paper_test, record, unit};
    use super::*;

    fn est(value: f64, se: f64) -> Estimate {
        Estimate::fitted(value, Some(se))
    }

    #[test]
    fn a_term_as_uncertain_as_its_value_keeps_half_of_it() {
        assert!((shrinkage(&est(0.1, 0.001)) - 1.0).abs() < 1e-3);
        assert!((shrinkage(&est(0.01, 0.01)) - 0.5).abs() < 1e-12);
    }

    #[test]
    fn fixed_terms_and_terms_without_an_error_are_kept_whole() {
        assert_eq!(shrinkage(&Estimate::fixed(0.3)), 1.0);
        assert_eq!(shrinkage(&Estimate::fitted(0.3, None)), 1.0);
    }

    #[test]
    fn a_term_as_uncertain_as_its_value_is_shrunk_or_dropped() {
        let mut f = super::super::fit(
            &[record(&unit(), &paper_test(6, 2.0), 1, true)],
            &paper_opts(),
        )
        .unwrap();
        f.k_vibration = Some(est(-0.3, 0.4));
        f.k_temperature = Some(est(0.02, 0.005));
        shrink_optional_terms(&mut f);
        assert!(f.k_vibration.is_none(), "noise is not applied");
        let kt = f.k_temperature.unwrap().value;
        assert!(kt < 0.02 && kt > 0.018, "{kt}");
        assert!(f.notes.iter().any(|n| n.contains("k_vibration dropped")));
        assert!(f.notes.iter().any(|n| n.contains("k_temperature shrunk")));
    }
}
