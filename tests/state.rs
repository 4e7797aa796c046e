//! Persisted state: round trips, crash consistency (a save stopped after each
//! step, a torn temp file, a writer process killed mid-save), corrupt and
//! foreign files moved aside, and an unwritable directory.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

use l3gd20d::state::{LoadOutcome, SaveStep, StateError, StateStore};
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct BiasTable {
    generation: u64,
    temperature_c: Vec<f64>,
    bias_dps: Vec<f64>,
}

fn table(generation: u64, len: usize) -> BiasTable {
    BiasTable {
        generation,
        temperature_c: (0..len).map(|i| i as f64 * 0.5 - 10.0).collect(),
        bias_dps: (0..len)
            .map(|i| generation as f64 * 1e-3 + i as f64 * 0.01)
            .collect(),
    }
}

fn loaded(outcome: LoadOutcome<BiasTable>) -> BiasTable {
    match outcome {
        LoadOutcome::Loaded(t) => t,
        other => panic!("expected a loaded table, got {other:?}"),
    }
}

fn leftovers(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n != "bias.toml")
        .collect();
    names.sort();
    names
}

#[test]
fn a_saved_table_loads_back_whole() {
    let dir = tempfile::tempdir().unwrap();
    let store = StateStore::new(dir.path().join("created/on/save"));
    assert!(matches!(
        store.load::<BiasTable>("bias"),
        LoadOutcome::Missing
    ));
    store.save("bias", &table(1, 20)).unwrap();
    assert_eq!(loaded(store.load("bias")), table(1, 20));
    store.save("bias", &table(2, 3)).unwrap();
    assert_eq!(loaded(store.load("bias")), table(2, 3));
    assert_eq!(leftovers(store.directory()), Vec::<String>::new());
}

#[test]
fn a_save_stopped_after_any_step_leaves_the_old_or_the_new_state() {
    for step in SaveStep::ALL {
        let dir = tempfile::tempdir().unwrap();
        let store = StateStore::new(dir.path());
        store.save("bias", &table(1, 50)).unwrap();
        store.save_until("bias", &table(2, 50), step).unwrap();
        let expected = if step >= SaveStep::Rename { 2 } else { 1 };
        assert_eq!(
            loaded(store.load("bias")).generation,
            expected,
            "stopped after {step:?}"
        );
        // The next (restarted) daemon's save succeeds and clears the debris.
        store.save("bias", &table(3, 50)).unwrap();
        assert_eq!(loaded(store.load("bias")), table(3, 50), "after {step:?}");
        assert_eq!(
            leftovers(dir.path()),
            Vec::<String>::new(),
            "after {step:?}"
        );
    }
}

#[test]
fn a_torn_temp_file_is_never_read() {
    let dir = tempfile::tempdir().unwrap();
    let store = StateStore::new(dir.path());
    store.save("bias", &table(1, 10)).unwrap();
    let full = std::fs::read_to_string(store.path_of("bias")).unwrap();
    std::fs::write(
        dir.path().join(".bias.toml.tmp-999999-0"),
        &full[..full.len() / 2],
    )
    .unwrap();
    assert_eq!(loaded(store.load("bias")), table(1, 10));
}

const CHILD_DIR: &str = "L3GD20D_TEST_STATE_WRITER_DIR";

/// Run by `a_writer_killed_mid_save_leaves_a_readable_state` in a child
/// process, which it kills at some point in the middle of saving.
#[test]
#[ignore = "helper process of a_writer_killed_mid_save_leaves_a_readable_state"]
fn state_writer_child() {
    let Some(dir) = std::env::var_os(CHILD_DIR) else {
        return;
    };
    let store = StateStore::new(dir);
    for generation in 2.. {
        store.save("bias", &table(generation, 2000)).unwrap();
    }
}

#[test]
fn a_writer_killed_mid_save_leaves_a_readable_state() {
    let exe = std::env::current_exe().unwrap();
    for round in 0..6u64 {
        let dir = tempfile::tempdir().unwrap();
        let store = StateStore::new(dir.path());
        store.save("bias", &table(1, 2000)).unwrap();
        let mut child = Command::new(&exe)
            .args(["--exact", "state_writer_child", "--ignored", "--nocapture"])
            .env(CHILD_DIR, dir.path())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        // Where in a save the kill lands varies from round to round; every
        // outcome must be a whole table.
        std::thread::sleep(Duration::from_millis(20 + 7 * round));
        child.kill().unwrap();
        child.wait().unwrap();
        let t = loaded(store.load("bias"));
        assert_eq!(t, table(t.generation, 2000), "round {round}");
        store.save("bias", &table(0, 1)).unwrap();
        assert_eq!(leftovers(dir.path()), Vec::<String>::new(), "round {round}");
    }
}

#[test]
fn a_corrupt_file_is_moved_aside_and_ignored() {
    let dir = tempfile::tempdir().unwrap();
    let store = StateStore::new(dir.path());
    store.save("bias", &table(1, 4)).unwrap();
    let path = store.path_of("bias");
    let text = std::fs::read_to_string(&path).unwrap();
    std::fs::write(
        &path,
        text.replace("generation = 1", "generation = \"one\""),
    )
    .unwrap();
    let moved = match store.load::<BiasTable>("bias") {
        LoadOutcome::Corrupt {
            moved_to: Some(m),
            reason,
        } => {
            assert!(reason.contains("data does not parse"), "{reason}");
            m
        }
        other => panic!("expected Corrupt, got {other:?}"),
    };
    let moved_name = moved.file_name().unwrap().to_string_lossy().into_owned();
    assert!(moved_name.starts_with("bias.toml.corrupt-"), "{moved_name}");
    assert!(moved.exists() && !path.exists());
    assert!(matches!(
        store.load::<BiasTable>("bias"),
        LoadOutcome::Missing
    ));
    // A second corrupt file in the same second does not overwrite the first.
    std::fs::write(&path, "garbage = [").unwrap();
    let second = match store.load::<BiasTable>("bias") {
        LoadOutcome::Corrupt {
            moved_to: Some(m), ..
        } => m,
        other => panic!("expected Corrupt, got {other:?}"),
    };
    assert_ne!(second, moved);
    assert!(moved.exists() && second.exists());
}

#[test]
fn a_foreign_file_is_moved_aside_and_ignored() {
    let dir = tempfile::tempdir().unwrap();
    let store = StateStore::new(dir.path());
    std::fs::write(store.path_of("bias"), "[data]\ngeneration = 3\n").unwrap();
    match store.load::<BiasTable>("bias") {
        LoadOutcome::Corrupt {
            moved_to: Some(_),
            reason,
        } => assert!(reason.contains("format"), "{reason}"),
        other => panic!("expected Corrupt, got {other:?}"),
    }
    store.save("bias", &table(4, 2)).unwrap();
    assert_eq!(loaded(store.load("bias")), table(4, 2));
}

/// Makes a directory unwritable for this process, root included (root
/// ignores modes: use the immutable attribute), and undoes it on drop.
struct ReadOnlyDir<'a>(&'a Path, bool);

impl<'a> ReadOnlyDir<'a> {
    fn new(dir: &'a Path) -> Option<Self> {
        use std::os::unix::fs::PermissionsExt;
        // SAFETY: geteuid has no preconditions.
        if unsafe { libc::geteuid() } == 0 {
            let ok = Command::new("chattr")
                .arg("+i")
                .arg(dir)
                .stderr(Stdio::null())
                .status()
                .is_ok_and(|s| s.success());
            ok.then_some(ReadOnlyDir(dir, true))
        } else {
            std::fs::set_permissions(dir, std::fs::Permissions::from_mode(0o555)).ok()?;
            Some(ReadOnlyDir(dir, false))
        }
    }
}

impl Drop for ReadOnlyDir<'_> {
    fn drop(&mut self) {
        use std::os::unix::fs::PermissionsExt;
        if self.1 {
            let _ = Command::new("chattr").arg("-i").arg(self.0).status();
        } else {
            let _ = std::fs::set_permissions(self.0, std::fs::Permissions::from_mode(0o755));
        }
    }
}

#[test]
fn an_unwritable_directory_fails_the_save_but_not_the_load() {
    let dir = tempfile::tempdir().unwrap();
    let store = StateStore::new(dir.path());
    store.save("bias", &table(1, 8)).unwrap();
    let Some(_guard) = ReadOnlyDir::new(dir.path()) else {
        eprintln!("note: cannot make a directory read-only here (no chattr +i); test skipped");
        return;
    };
    match store.save("bias", &table(2, 8)) {
        Err(e @ StateError::Io { .. }) => {
            let msg = e.to_string();
            assert!(msg.starts_with("state file "), "{msg}");
            assert!(msg.contains("creating the temporary file"), "{msg}");
        }
        other => panic!("expected an I/O error, got {other:?}"),
    }
    assert_eq!(loaded(store.load("bias")), table(1, 8));
}

#[test]
fn saves_from_several_threads_take_turns() {
    let dir = tempfile::tempdir().unwrap();
    let store = StateStore::new(dir.path());
    let handles: Vec<_> = (1..=4u64)
        .map(|t| {
            let store = store.clone();
            std::thread::spawn(move || {
                for i in 0..10 {
                    store.save("bias", &table(t * 100 + i, 200)).unwrap();
                }
            })
        })
        .collect();
    for h in handles {
        h.join().unwrap();
    }
    let t = loaded(store.load("bias"));
    assert_eq!(t, table(t.generation, 200));
    assert_eq!(
        t.generation % 100,
        9,
        "a thread's last save is the survivor"
    );
    assert_eq!(leftovers(dir.path()), Vec::<String>::new());
}
