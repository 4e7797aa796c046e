//! libl3gd20d from C and C++ (crates/l3gd20d-c), as a user of the package
//! would have it: the built library, the checked-in header and the .pc file
//! laid out in a scratch prefix like the .deb installs them, the examples
//! compiled there with the system's cc and c++ through pkg-config, then run
//! against `l3gd20d run --mock`. Each example checks what it receives (sequence
//! continuity, fields, set-heading taking effect, ...) and says so by its exit
//! status.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};

const BIN: &str = env!("CARGO_BIN_EXE_l3gd20d");

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn c_crate() -> PathBuf {
    root().join("crates/l3gd20d-c")
}

fn run(cmd: &mut Command) -> Output {
    let out = cmd
        .output()
        .unwrap_or_else(|e| panic!("running {cmd:?}: {e}"));
    assert!(
        out.status.success(),
        "{cmd:?} failed ({}):\n{}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// Builds libl3gd20d and the Rust example with the cargo running this test
/// (a no-op when they are up to date) and returns the profile directory.
/// `cargo test` itself does not build a cdylib-only crate's library. The
/// two packages alone resolve other dependency features than the whole
/// workspace, so in a fresh target directory this builds iceoryx2 once more.
fn build_library_and_rust_example() -> PathBuf {
    // target/<profile>/deps/c_client-<hash> -> target/<profile>
    let exe = std::env::current_exe().unwrap();
    let profile_dir = exe.parent().unwrap().parent().unwrap().to_path_buf();
    let mut cmd = Command::new(env!("CARGO"));
    let packages = ["-p", "l3gd20d-c", "-p", "l3gd20d-client"];
    cmd.args(["build", "--locked"])
        .args(packages)
        .args(["--lib", "--examples"])
        .current_dir(root())
        .env("CARGO_TARGET_DIR", profile_dir.parent().unwrap());
    if profile_dir.file_name().is_some_and(|n| n == "release") {
        cmd.arg("--release");
    }
    run(&mut cmd);
    profile_dir
}

/// The installed layout: PREFIX/lib/libl3gd20d.{so,a}, PREFIX/include/
/// l3gd20d.{h,hpp}, PREFIX/lib/pkgconfig/l3gd20d.pc.
fn install(profile_dir: &Path, prefix: &Path) {
    let lib = prefix.join("lib");
    std::fs::create_dir_all(lib.join("pkgconfig")).unwrap();
    std::fs::create_dir_all(prefix.join("include")).unwrap();
    for (from, to) in [
        (
            profile_dir.join("libl3gd20d_c.so"),
            lib.join("libl3gd20d.so"),
        ),
        (profile_dir.join("libl3gd20d_c.a"), lib.join("libl3gd20d.a")),
        (
            c_crate().join("include/l3gd20d.h"),
            prefix.join("include/l3gd20d.h"),
        ),
        (
            c_crate().join("include/l3gd20d.hpp"),
            prefix.join("include/l3gd20d.hpp"),
        ),
        (
            c_crate().join("l3gd20d.pc"),
            lib.join("pkgconfig/l3gd20d.pc"),
        ),
    ] {
        std::fs::copy(&from, &to)
            .unwrap_or_else(|e| panic!("copying {} to {}: {e}", from.display(), to.display()));
    }
}

/// `pkg-config FLAGS l3gd20d` against the scratch prefix, split into words.
fn pkg_config(prefix: &Path, flags: &[&str]) -> Vec<String> {
    let out = run(Command::new("pkg-config")
        .args(flags)
        .arg(format!("--define-variable=prefix={}", prefix.display()))
        .arg("l3gd20d")
        .env("PKG_CONFIG_PATH", prefix.join("lib/pkgconfig"))
        .env_remove("PKG_CONFIG_LIBDIR"));
    String::from_utf8(out.stdout)
        .unwrap()
        .split_whitespace()
        .map(str::to_string)
        .collect()
}

fn compile(compiler: &str, std: &str, source: &str, out: &Path, flags: &[String], extra: &[&str]) {
    run(Command::new(compiler)
        .arg(std)
        .args(["-Wall", "-Wextra", "-Werror", "-o"])
        .arg(out)
        .arg(c_crate().join("examples").join(source))
        .args(flags)
        .args(extra));
}

struct Daemon(Child);

impl Drop for Daemon {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Runs a subscriber example against the daemon; on failure the message
/// holds the daemon's log too (a sequence gap the example reports is a
/// publish the daemon logged as failed, or the example not reading).
fn run_example(exe: &Path, prefix: &str, lib: &Path, daemon_log: &Path) {
    let out = Command::new(exe)
        .args([prefix, "200"])
        .env("LD_LIBRARY_PATH", lib)
        .stdin(Stdio::null())
        .output()
        .unwrap_or_else(|e| panic!("running {}: {e}", exe.display()));
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    eprintln!("{}: {}\n{text}", exe.display(), out.status);
    let log = || {
        std::fs::read_to_string(daemon_log)
            .unwrap_or_else(|e| format!("(no daemon log {}: {e})", daemon_log.display()))
    };
    assert!(
        out.status.success(),
        "{} failed ({}):\n{text}\ndaemon log:\n{}",
        exe.display(),
        out.status,
        log()
    );
    assert!(text.contains("PASS"), "{text}\ndaemon log:\n{}", log());
}

#[test]
fn c_and_cpp_examples_build_against_the_installed_layout_and_pass_against_the_daemon() {
    let profile_dir = build_library_and_rust_example();
    let scratch = tempfile::tempdir().unwrap();
    let prefix = scratch.path().join("usr");
    install(&profile_dir, &prefix);

    let cflags = pkg_config(&prefix, &["--cflags", "--libs"]);
    assert!(cflags.iter().any(|f| f == "-ll3gd20d"), "{cflags:?}");
    let c_exe = scratch.path().join("subscribe");
    let cpp_exe = scratch.path().join("subscribe-cpp");
    let static_exe = scratch.path().join("subscribe-static");
    compile(
        "cc",
        "-std=c11",
        "subscribe.c",
        &c_exe,
        &cflags,
        &["-lm", "-lpthread"],
    );
    compile("c++", "-std=c++17", "subscribe.cpp", &cpp_exe, &cflags, &[]);
    // The static library through `pkg-config --static` (Libs.private).
    let mut static_flags = pkg_config(&prefix, &["--cflags"]);
    static_flags.push(prefix.join("lib/libl3gd20d.a").display().to_string());
    static_flags.extend(
        pkg_config(&prefix, &["--static", "--libs"])
            .into_iter()
            .filter(|f| f != "-ll3gd20d" && !f.starts_with("-L")),
    );
    compile(
        "cc",
        "-std=c11",
        "subscribe.c",
        &static_exe,
        &static_flags,
        &["-lm"],
    );
    let needed = run(Command::new("objdump").arg("-p").arg(&c_exe));
    assert!(
        String::from_utf8_lossy(&needed.stdout).contains("NEEDED               libl3gd20d.so"),
        "the C example links libl3gd20d.so by its SONAME"
    );

    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("l3gd20d.toml");
    std::fs::write(&config, "[pipeline]\nstartup_s = 1.0\n").unwrap();
    let service_prefix = format!("l3gd20d-test-{}-c-client", std::process::id());
    let log_path = dir.path().join("daemon.log");
    let log = std::fs::File::create(&log_path).unwrap();
    let _daemon = Daemon(
        Command::new(BIN)
            // A robot standing still: the start-up calibration and the
            // re-calibration the C example asks for end within seconds.
            .args(["run", "--mock=static", "--service-prefix", &service_prefix])
            .arg("--config")
            .arg(&config)
            .stdout(Stdio::null())
            .stderr(log)
            .spawn()
            .unwrap(),
    );
    let lib = prefix.join("lib");
    // C++ and Rust first: the C example ends with a re-calibration.
    run_example(&cpp_exe, &service_prefix, &lib, &log_path);
    run_example(
        &profile_dir.join("examples/subscribe"),
        &service_prefix,
        &lib,
        &log_path,
    );
    run_example(&c_exe, &service_prefix, &lib, &log_path);
    run_example(
        &static_exe,
        &service_prefix,
        Path::new("/nonexistent"),
        &log_path,
    );
}

/// The README's Subscribing section shows C, C++ and Rust as lines of the
/// examples the test above runs: every line of its c, cpp and rust blocks is
/// a line (indentation aside) of the matching example.
#[test]
fn readme_subscribing_snippets_are_lines_of_the_tested_examples() {
    let readme = std::fs::read_to_string(root().join("README.md")).unwrap();
    let section = readme
        .split("\n## Subscribing\n")
        .nth(1)
        .expect("README has a Subscribing section");
    let section = section.split("\n## ").next().unwrap();
    let mut seen = Vec::new();
    let mut blocks = section.split("```").skip(1).step_by(2);
    for block in blocks.by_ref() {
        let (lang, body) = block.split_once('\n').unwrap();
        let example = match lang.trim() {
            "c" => c_crate().join("examples/subscribe.c"),
            "cpp" => c_crate().join("examples/subscribe.cpp"),
            "rust" => root().join("crates/l3gd20d-client/examples/subscribe.rs"),
            _ => continue,
        };
        let source = std::fs::read_to_string(&example).unwrap();
        let lines: Vec<&str> = source.lines().map(str::trim).collect();
        for line in body.lines().map(str::trim).filter(|l| !l.is_empty()) {
            assert!(
                lines.contains(&line),
                "README's {lang} snippet has `{line}`, which is not a line of {}",
                example.display()
            );
        }
        seen.push(lang.trim().to_string());
    }
    assert_eq!(
        seen,
        ["c", "cpp", "rust"],
        "one snippet per language, in order"
    );
}
