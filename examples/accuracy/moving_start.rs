//! Boot while moving (docs/architecture.md section 6: "a robot that moves
//! during start-up gets a provisional heading (flagged) from the first
//! sample, within 5 % of the truth 10 s in"): the heading 10 s into a run
//! that is in motion at its first sample, simulated (the paper's test on the
//! robot, `--moving-start`: turning at 90 dps from the first sample) without
//! and with the state file of an earlier run of the same unit, and the real
//! car logs that drive off at once (f1tenth DS3, DS4: 1-2 s still, then
//! driving; no state file).

use std::path::Path;

use super::{Case, UNIT_SEEDS, median, par_map, real_cases, records, replay};
use l3gd20d::daemon::BiasTableState;
use l3gd20d::pipeline::{Calibration, DeviceInfo, Pipeline, PipelineConfig};
use l3gd20d::recording::Record;
use l3gd20d::sample::{Flags, HeadingOutput};

/// When the heading is judged, seconds after the first sample.
const AT_S: f64 = 10.0;
/// Seed offset of the earlier run whose bias table is the state file.
const STATE_SEED_OFFSET: u64 = 50_000;

/// The heading `AT_S` into one run.
#[derive(Clone, Copy, Debug)]
struct At10 {
    /// Heading minus truth (truth relative to its first value), deg.
    error_deg: f64,
    /// The truth's turn from the first sample, deg.
    turned_deg: f64,
    std_deg: f64,
    /// CALIBRATING | DEGRADED on that sample.
    flagged: bool,
    /// The first sample flagged DEGRADED, s (NaN if none before `AT_S`).
    flagged_from_s: f64,
}

fn at_10s(recs: &[Record], outs: &[HeadingOutput]) -> Option<At10> {
    let t0 = recs.first()?.t_s;
    let truth0 = recs.first()?.truth_heading_deg?;
    let i = recs.iter().position(|r| r.t_s - t0 >= AT_S)?;
    let truth = recs[i].truth_heading_deg? - truth0;
    let o = &outs[i];
    let flagged_from_s = recs[..=i]
        .iter()
        .zip(outs)
        .find(|(_, o)| o.flags.contains(Flags::DEGRADED))
        .map_or(f64::NAN, |(r, _)| r.t_s - t0);
    Some(At10 {
        error_deg: o.heading_deg - truth,
        turned_deg: truth.abs(),
        std_deg: o.heading_std_deg,
        flagged: o.flags.contains(Flags::CALIBRATING | Flags::DEGRADED),
        flagged_from_s,
    })
}

fn full(device: &DeviceInfo, state: &BiasTableState) -> Pipeline {
    Pipeline::new(
        PipelineConfig::default(),
        device.clone(),
        state.init(Calibration::default()),
    )
}

/// The state file the daemon would have persisted after an earlier run of
/// the unit (the paper's test on the robot with its still start): the bias
/// table and the bias in motion the pipeline learnt online
/// ([`BiasTableState::of`], as the correction thread copies it), through
/// the file's text and back (as the next start reads it).
fn earlier_state(platform: Case, seed: u64, unit_seed: u64) -> BiasTableState {
    let spec = platform.spec(seed + STATE_SEED_OFFSET, unit_seed, 0.0);
    let (recs, device, _) = records(&spec);
    let mut p = full(&device, &BiasTableState::default());
    replay(&mut p, &recs);
    let state = BiasTableState::of(&p);
    let text = toml::to_string(&state).expect("the state serialises");
    toml::from_str(&text).expect("the state parses back")
}

fn simulated(platform: Case, seed: u64, unit_seed: u64, with_state: bool) -> Option<At10> {
    let mut spec = platform.spec(seed, unit_seed, 0.0);
    spec.options.moving_start = true;
    let (recs, device, _) = records(&spec);
    let state = if with_state {
        earlier_state(platform, seed, unit_seed)
    } else {
        BiasTableState::default()
    };
    let mut p = full(&device, &state);
    at_10s(&recs, &replay(&mut p, &recs))
}

fn row(label: &str, runs: &[At10]) {
    let mut abs: Vec<f64> = runs.iter().map(|r| r.error_deg.abs()).collect();
    let mut rel: Vec<f64> = runs
        .iter()
        .map(|r| 100.0 * r.error_deg.abs() / r.turned_deg.max(1e-9))
        .collect();
    let mut std: Vec<f64> = runs.iter().map(|r| r.std_deg).collect();
    let mut from: Vec<f64> = runs.iter().map(|r| r.flagged_from_s).collect();
    let worst = |v: &[f64]| v.iter().copied().fold(f64::NAN, f64::max);
    let (wa, wr) = (worst(&abs), worst(&rel));
    let flagged = runs.iter().filter(|r| r.flagged).count();
    let covered = runs
        .iter()
        .filter(|r| r.error_deg.abs() <= 3.0 * r.std_deg)
        .count();
    let within = runs
        .iter()
        .filter(|r| r.error_deg.abs() <= 0.05 * r.turned_deg)
        .count();
    println!(
        "| {label} | {} | {:.2} / {:.2} | {:.1} / {:.1} | {within} / {} | {flagged} / {} | {:.2} | {covered} / {} | {:.3} |",
        runs.len(),
        median(&mut abs),
        wa,
        median(&mut rel),
        wr,
        runs.len(),
        runs.len(),
        median(&mut std),
        runs.len(),
        median(&mut from),
    );
}

/// The bumped start (a jolt 4 s into a 20 s still start): |error| at the end
/// of the still start, before the paper's test begins, and at the end, deg.
fn bumped(seed: u64, unit_seed: u64) -> (f64, f64) {
    let spec = Case::BumpedStartup.spec(seed, unit_seed, 0.0);
    let (recs, device, _) = records(&spec);
    let outs = replay(&mut full(&device, &BiasTableState::default()), &recs);
    let err = |i: usize| outs[i].heading_deg - recs[i].truth_heading_deg.unwrap_or(f64::NAN);
    let start = recs
        .iter()
        .position(|r| r.t_s >= super::BUMPED_STILL_S - 0.1)
        .unwrap_or(0);
    (err(start).abs(), err(recs.len() - 1).abs())
}

/// Prints the boot-while-moving table (after the main one).
pub(super) fn table(real_dir: &Path, seeds: u64, threads: usize) {
    let mut bump_jobs = Vec::new();
    for &unit in &UNIT_SEEDS {
        for seed in 1..=seeds {
            bump_jobs.push((seed, unit));
        }
    }
    let bumps = par_map(&bump_jobs, threads, |&(seed, unit)| bumped(seed, unit));
    let (mut at_start, mut at_end): (Vec<f64>, Vec<f64>) = bumps.into_iter().unzip();
    let worst = |v: &[f64]| v.iter().copied().fold(f64::NAN, f64::max);
    let (ws, we) = (worst(&at_start), worst(&at_end));
    println!(
        "\nBumped start (full pipeline, {} runs): |error| at the end of the 20 s still start \
         (the bump's share) {:.3} / {:.3} deg, at the end of the test {:.2} / {:.2} deg \
         (median / worst).",
        at_start.len(),
        median(&mut at_start),
        ws,
        median(&mut at_end),
        we
    );

    let mut jobs = Vec::new();
    for platform in [Case::PaperTurntable, Case::PaperRobot] {
        for with_state in [false, true] {
            for &unit in &UNIT_SEEDS {
                for seed in 1..=seeds {
                    jobs.push((platform, seed, unit, with_state));
                }
            }
        }
    }
    let results = par_map(&jobs, threads, |&(platform, seed, unit, with_state)| {
        (
            (platform, with_state),
            simulated(platform, seed, unit, with_state),
        )
    });
    println!(
        "\nBoot while moving: the heading {AT_S:.0} s after the first sample (full pipeline), \
         error against the truth's turn from the first sample; `median / worst` over seeds and \
         units. `within 5 %`: runs with |error| <= 5 % of the truth's turn; `flagged`: runs whose \
         sample at {AT_S:.0} s is CALIBRATING | DEGRADED (the provisional heading); `covered`: \
         |error| <= 3 std there; `flagged from`: the first DEGRADED sample, s (median).\n"
    );
    println!(
        "| case | runs | abs error, deg | of the truth's turn, % | within 5 % | flagged | std, deg (median) | covered | flagged from, s |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    for (key, label) in [
        (
            (Case::PaperTurntable, false),
            "simulated: paper test, turntable, turning from the first sample, no state file",
        ),
        (
            (Case::PaperTurntable, true),
            "simulated: the same, with the state file (bias table) of an earlier run",
        ),
        (
            (Case::PaperRobot, false),
            "simulated: paper test, robot (motion bias), turning from the first sample, no state file",
        ),
        (
            (Case::PaperRobot, true),
            "simulated: the same, with the state file (bias table, bias in motion) of an earlier run",
        ),
    ] {
        let runs: Vec<At10> = results
            .iter()
            .filter(|(k, _)| *k == key)
            .filter_map(|(_, r)| *r)
            .collect();
        row(label, &runs);
    }
    for (path, recs, device, _, _) in real_cases(real_dir) {
        let name = path
            .file_name()
            .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
        if !name.starts_with("f1tenth") {
            continue;
        }
        let mut p = full(&device, &BiasTableState::default());
        if let Some(r) = at_10s(&recs, &replay(&mut p, &recs)) {
            row(&format!("real: {name} (no state file)"), &[r]);
        }
    }
}
