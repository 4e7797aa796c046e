//! The pipeline under random settings and random input: with every
//! `[pipeline]` number anywhere in its documented range
//! (`config::pipeline_ranges`, the "Range" lines of config/l3gd20d.toml),
//! every stage switched on or off at random, a random calibration within the
//! calibration file's limits, and a random sample stream (still stretches,
//! turns, full-scale bursts, repeats, jittered and gapped stamps, equal
//! stamps, temperature steps), every output is finite and in range, and the
//! output guard never had to replace one (`rejected_outputs() == 0`): the
//! ranges are what keeps the pipeline finite, not the guard.
//!
//! 48 cases by default (each some thousand samples, debug build; drawn from
//! a fixed seed under scripts/test.sh: `PROPTEST_RNG_SEED` draws others);
//! `PROPTEST_CASES=2000 cargo test --release --test proptest_pipeline` for a
//! long run.

use l3gd20d::config::pipeline_ranges;
use l3gd20d::pipeline::guard::is_sane;
use l3gd20d::pipeline::{
    Calibration, DeviceInfo, MotionBiasPoint, Pipeline, PipelineConfig, PipelineInit,
};
use l3gd20d::sample::{Flags, Sample};
use proptest::prelude::*;

fn cases() -> ProptestConfig {
    let n = std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(48);
    ProptestConfig::with_cases(n)
}

/// A `[pipeline]` table with each number at fraction `u[i]` of its range
/// (log-uniform where the range spans decades) and each stage's `enabled`
/// from `on`.
fn config_from(u: &[f64], on: &[bool], reference: Option<f64>) -> PipelineConfig {
    let mut c = PipelineConfig::default();
    c.hde.reference_deg = reference;
    let ranges = pipeline_ranges(&c);
    let mut tables: std::collections::BTreeMap<String, Vec<String>> = Default::default();
    for (i, (key, _, min, max, _)) in ranges.iter().enumerate() {
        let f = u[i % u.len()];
        let v = if *min > 0.0 && max / min > 100.0 {
            (min.ln() + f * (max.ln() - min.ln())).exp()
        } else {
            min + f * (max - min)
        };
        let v = v.clamp(*min, *max);
        let (table, name) = match key.rsplit_once('.') {
            Some((t, n)) => (format!("pipeline.{t}"), n.to_string()),
            None => ("pipeline".to_string(), key.to_string()),
        };
        let value = if name == "stuck_samples" {
            format!("{}", v.round() as u64)
        } else {
            format!("{v:?}")
        };
        tables
            .entry(table)
            .or_default()
            .push(format!("{name} = {value}"));
    }
    let stages = [
        "timebase",
        "stillness",
        "inclination",
        "vibration",
        "motion_bias",
        "temperature",
        "kalman",
        "hde",
        "fault",
    ];
    for (i, s) in stages.iter().enumerate() {
        tables
            .entry(format!("pipeline.{s}"))
            .or_default()
            .push(format!("enabled = {}", on[i % on.len()]));
    }
    let mut text = String::new();
    for (t, lines) in &tables {
        text.push_str(&format!("[{t}]\n{}\n", lines.join("\n")));
    }
    #[derive(serde::Deserialize)]
    struct Doc {
        pipeline: PipelineConfig,
    }
    let doc: Doc = toml::from_str(&text).unwrap_or_else(|e| panic!("{e}\n{text}"));
    doc.pipeline
}

#[derive(Clone, Debug)]
enum Segment {
    /// Noise around a bias, counts.
    Still { n: usize, bias: i16, noise: i16 },
    /// A constant rate plus noise, counts.
    Turn { n: usize, rate: i16, noise: i16 },
    /// Full scale on a random axis.
    Saturated { n: usize, axis: usize, sign: bool },
    /// The same sample repeated (a stuck sensor).
    Stuck { n: usize, raw: [i16; 3] },
    /// Anything.
    Random { raws: Vec<[i16; 3]> },
}

fn segment() -> impl Strategy<Value = Segment> {
    prop_oneof![
        (1usize..600, -3000i16..3000, 0i16..200).prop_map(|(n, bias, noise)| Segment::Still {
            n,
            bias,
            noise
        }),
        (1usize..600, any::<i16>(), 0i16..500).prop_map(|(n, rate, noise)| Segment::Turn {
            n,
            rate,
            noise
        }),
        (1usize..200, 0usize..3, any::<bool>()).prop_map(|(n, axis, sign)| Segment::Saturated {
            n,
            axis,
            sign
        }),
        (1usize..400, any::<[i16; 3]>()).prop_map(|(n, raw)| Segment::Stuck { n, raw }),
        prop::collection::vec(any::<[i16; 3]>(), 1..200).prop_map(|raws| Segment::Random { raws }),
    ]
}

/// Time steps: mostly the period with jitter, sometimes equal stamps or a gap.
#[derive(Clone, Debug)]
struct Stamps {
    period_s: f64,
    jitter: f64,
    gap_every: usize,
    gap_s: f64,
    equal_every: usize,
}

fn stamps() -> impl Strategy<Value = Stamps> {
    (
        prop_oneof![Just(1.0 / 95.0), Just(1.0 / 760.0), 1e-4f64..0.1],
        0.0f64..0.9,
        1usize..3000,
        0.0f64..600.0,
        1usize..500,
    )
        .prop_map(|(period_s, jitter, gap_every, gap_s, equal_every)| Stamps {
            period_s,
            jitter,
            gap_every,
            gap_s,
            equal_every,
        })
}

fn calibration() -> impl Strategy<Value = Calibration> {
    (
        prop::array::uniform3(0.5f64..=2.0),
        -0.002f64..=0.002,
        prop::option::of(prop::array::uniform2(-0.5f64..=0.5)),
        prop::option::of(-1.0f64..=1.0),
        prop::collection::vec((0.0f64..1e4, -200.0f64..200.0, -10.0f64..10.0), 0..6),
    )
        .prop_map(|(scale, st, tilt, bt, pts)| Calibration {
            scale,
            scale_tempco_per_c: st,
            tilt,
            bias_tempco_dps_per_c: bt,
            motion_bias: pts
                .into_iter()
                .map(|(vibration, temperature_c, offset_dps)| MotionBiasPoint {
                    vibration,
                    temperature_c,
                    offset_dps,
                })
                .collect(),
            ..Calibration::default()
        })
}

/// A small deterministic generator for the noise inside segments.
struct Lcg(u64);
impl Lcg {
    fn next(&mut self, amp: i16) -> i32 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        if amp == 0 {
            return 0;
        }
        let a = i32::from(amp);
        ((self.0 >> 33) as i32).rem_euclid(2 * a + 1) - a
    }
}

fn clamp16(v: i32) -> i16 {
    v.clamp(i16::MIN as i32, i16::MAX as i32) as i16
}

fn samples(segs: &[Segment], st: &Stamps, seed: u64, temp_steps: &[i8]) -> Vec<Sample> {
    let mut rng = Lcg(seed);
    let mut raws = Vec::new();
    for s in segs {
        match s {
            Segment::Still { n, bias, noise } => {
                for _ in 0..*n {
                    raws.push([0, 1, 2].map(|_| clamp16(i32::from(*bias) + rng.next(*noise))));
                }
            }
            Segment::Turn { n, rate, noise } => {
                for _ in 0..*n {
                    let z = clamp16(i32::from(*rate) + rng.next(*noise));
                    raws.push([clamp16(rng.next(*noise)), clamp16(rng.next(*noise)), z]);
                }
            }
            Segment::Saturated { n, axis, sign } => {
                for _ in 0..*n {
                    let mut r = [0i16; 3];
                    r[*axis] = if *sign { i16::MAX } else { i16::MIN };
                    raws.push(r);
                }
            }
            Segment::Stuck { n, raw } => raws.extend(std::iter::repeat_n(*raw, *n)),
            Segment::Random { raws: r } => raws.extend_from_slice(r),
        }
    }
    let mut t = 0.0;
    raws.iter()
        .enumerate()
        .map(|(i, &raw)| {
            if i > 0 {
                if i % st.equal_every != 0 {
                    let j = f64::from(rng.next(1000)) / 1000.0 * st.jitter;
                    t += st.period_s * (1.0 + j);
                }
                if i % st.gap_every == 0 {
                    t += st.gap_s;
                }
            }
            let temp_raw = temp_steps[(i / 500) % temp_steps.len()];
            Sample {
                t_s: t,
                raw,
                temp_raw,
                flags: Flags::empty(),
            }
        })
        .collect()
}

proptest! {
    #![proptest_config(cases())]

    #[test]
    fn within_the_documented_ranges_every_output_is_finite(
        u in prop::collection::vec(0.0f64..=1.0, 61),
        on in prop::collection::vec(any::<bool>(), 9),
        reference in prop::option::of(-360.0f64..=360.0),
        cal in calibration(),
        segs in prop::collection::vec(segment(), 1..12),
        st in stamps(),
        seed in any::<u64>(),
        temps in prop::collection::vec(any::<i8>(), 1..5),
        sensitivity in prop_oneof![Just(8.75e-3), Just(17.5e-3), Just(70e-3)],
        odr in prop_oneof![Just(95.0), Just(190.0), Just(380.0), Just(760.0), Just(100.0), Just(800.0)],
    ) {
        let cfg = config_from(&u, &on, reference);
        let device = DeviceInfo { sensitivity_dps: sensitivity, odr_hz: odr };
        let init = PipelineInit { calibration: cal, ..PipelineInit::default() };
        let mut p = Pipeline::new(cfg.clone(), device, init);
        let input = samples(&segs, &st, seed, &temps);
        for (i, s) in input.iter().enumerate() {
            let o = p.push(s);
            prop_assert!(is_sane(&o), "sample {i}: {o:?}\nconfig {cfg:?}");
            prop_assert_eq!(p.rejected_outputs(), 0, "sample {}: {:?} replaced", i, s);
            if i == input.len() / 2 {
                p.recalibrate();
                prop_assert!(p.set_heading_deg(123.0));
                prop_assert!(!p.set_heading_deg(f64::NAN));
            }
        }
        prop_assert_eq!(p.rejected_outputs(), 0, "the guard replaced outputs; config {:?}", cfg);
    }
}
