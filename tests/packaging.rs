//! The Debian package (packaging/).
//!
//! The maintainer scripts run here against stub commands (adduser, getent,
//! install, rm, ...) that log their arguments, so their logic is tested on
//! every `cargo test` without touching the machine.
//!
//! Building the .deb takes minutes (a release build), so the package test is
//! `#[ignore]`d (counted as ignored, not passed): `cargo test --test packaging
//! -- --ignored`, or `L3GD20D_PACKAGING_TEST=1 ./scripts/test.sh`, which runs
//! it after the suite. It runs
//! `packaging/build-deb.sh` (or takes the .deb named by `L3GD20D_DEB`),
//! extracts it with `dpkg -x` into a scratch root and `dpkg -e` for the
//! control files, and checks the file list, the conffiles, the control
//! fields and the maintainer scripts (`sh -n`, user creation before the
//! systemd snippet, no start on install); then builds the packaged C and C++
//! examples against the packaged header, library and .pc file and runs them
//! against the packaged daemon on the mock device.

use std::collections::BTreeSet;
use std::fs;
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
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

/// A directory of stub commands for the maintainer scripts. Each logs its
/// name and arguments to `log`; `getent` answers from marker files in
/// `state` (`passwd.NAME`, `group.NAME`) and `adduser`/`addgroup` create
/// them, so the second of two runs sees what the first created.
struct Stubs {
    dir: tempfile::TempDir,
}

impl Stubs {
    fn new() -> Stubs {
        let dir = tempfile::tempdir().unwrap();
        fs::create_dir(dir.path().join("bin")).unwrap();
        fs::create_dir(dir.path().join("state")).unwrap();
        let s = Stubs { dir };
        let log = s.log_path();
        let state = s.dir.path().join("state");
        let logger = format!("echo \"$(basename \"$0\") $*\" >>'{}'\n", log.display());
        s.stub(
            "getent",
            &format!("{logger}[ -e '{st}'/\"$1.$2\" ]\n", st = state.display()),
        );
        // adduser --system ... NAME | adduser NAME GROUP
        s.stub(
            "adduser",
            &format!(
                "{logger}case \" $* \" in\n  *' --system '*) for a; do n=$a; done; touch '{st}'/passwd.$n ;;\nesac\n",
                st = state.display()
            ),
        );
        s.stub(
            "addgroup",
            &format!(
                "{logger}for a; do n=$a; done; touch '{st}'/group.$n\n",
                st = state.display()
            ),
        );
        for name in [
            "install",
            "rm",
            "deb-systemd-helper",
            "deb-systemd-invoke",
            "systemctl",
        ] {
            s.stub(name, &logger);
        }
        s
    }

    fn stub(&self, name: &str, body: &str) {
        let p = self.dir.path().join("bin").join(name);
        fs::write(&p, format!("#!/bin/sh\n{body}")).unwrap();
        fs::set_permissions(&p, fs::Permissions::from_mode(0o755)).unwrap();
    }

    fn log_path(&self) -> PathBuf {
        self.dir.path().join("log")
    }

    /// Marks a user or group as existing (`kind` is "passwd" or "group").
    fn exists(&self, kind: &str, name: &str) {
        fs::write(
            self.dir.path().join("state").join(format!("{kind}.{name}")),
            "",
        )
        .unwrap();
    }

    /// Runs `script` with `args` under /bin/sh with only the stubs on PATH;
    /// returns the log of the stub calls made by this run.
    fn run(&self, script: &Path, args: &[&str]) -> Vec<String> {
        let _ = fs::remove_file(self.log_path());
        let stub_bin = self.dir.path().join("bin");
        // The stubs themselves need echo/basename/touch: give them the system's
        // through a second PATH entry after the stubs.
        run(Command::new("/bin/sh")
            .arg(script)
            .args(args)
            .env_clear()
            .env("PATH", format!("{}:/usr/bin:/bin", stub_bin.display())));
        fs::read_to_string(self.log_path())
            .unwrap_or_default()
            .lines()
            .map(str::to_string)
            .collect()
    }
}

fn calls<'a>(log: &'a [String], cmd: &str) -> Vec<&'a String> {
    log.iter()
        .filter(|l| l.split(' ').next() == Some(cmd))
        .collect()
}

#[test]
fn postinst_creates_the_system_user_once() {
    let stubs = Stubs::new();
    let postinst = root().join("packaging/debian/postinst");

    let first = stubs.run(&postinst, &["configure", ""]);
    let adds = calls(&first, "adduser");
    assert_eq!(adds.len(), 1, "first install: {first:#?}");
    assert!(
        adds[0].contains("--system") && adds[0].contains("--ingroup l3gd20d"),
        "{first:#?}"
    );
    assert!(adds[0].ends_with(" l3gd20d"), "{first:#?}");
    assert_eq!(
        calls(&first, "addgroup"),
        ["addgroup --system --quiet l3gd20d"]
    );
    assert!(
        first
            .iter()
            .any(|l| l == "install -d -o l3gd20d -g l3gd20d -m 0700 /var/lib/l3gd20d"),
        "no state directory: {first:#?}"
    );

    // An upgrade (configure with the old version) finds the account.
    let again = stubs.run(&postinst, &["configure", "0.1.0-1"]);
    assert!(calls(&again, "adduser").is_empty(), "{again:#?}");
    assert!(calls(&again, "addgroup").is_empty(), "{again:#?}");
}

#[test]
fn postinst_joins_only_the_device_groups_that_exist() {
    let stubs = Stubs::new();
    stubs.exists("group", "spi");
    stubs.exists("group", "gpio");
    let log = stubs.run(
        &root().join("packaging/debian/postinst"),
        &["configure", ""],
    );
    let joins: Vec<_> = calls(&log, "adduser")
        .into_iter()
        .filter(|l| !l.contains("--system"))
        .collect();
    assert_eq!(
        joins,
        [
            "adduser --quiet l3gd20d spi",
            "adduser --quiet l3gd20d gpio"
        ]
    );
}

#[test]
fn postinst_does_nothing_outside_configure() {
    let stubs = Stubs::new();
    let log = stubs.run(
        &root().join("packaging/debian/postinst"),
        &["abort-upgrade", "0.1.0-1"],
    );
    assert!(log.is_empty(), "{log:#?}");
}

#[test]
fn postrm_removes_the_state_directory_only_on_purge() {
    let stubs = Stubs::new();
    let postrm = root().join("packaging/debian/postrm");
    let removed = stubs.run(&postrm, &["remove"]);
    assert!(calls(&removed, "rm").is_empty(), "{removed:#?}");
    let purged = stubs.run(&postrm, &["purge"]);
    assert_eq!(calls(&purged, "rm"), ["rm -rf /var/lib/l3gd20d"]);
    assert!(calls(&purged, "deluser").is_empty());
}

#[test]
fn maintainer_scripts_name_the_debhelper_token_once() {
    // cargo-deb replaces the token wherever it stands, comments included: a
    // second one would paste the systemd snippet into a comment.
    for name in ["postinst", "postrm"] {
        let text = fs::read_to_string(root().join("packaging/debian").join(name)).unwrap();
        assert_eq!(text.matches("#DEBHELPER#").count(), 1, "{name}");
        let token_line = text.lines().find(|l| l.contains("#DEBHELPER#")).unwrap();
        assert_eq!(token_line, "#DEBHELPER#", "{name}: the token stands alone");
    }
}

// --- the package itself (L3GD20D_PACKAGING_TEST=1) ---

const EXPECTED_FILES: &[&str] = &[
    "/etc/l3gd20d/l3gd20d.toml",
    "/usr/bin/l3gd20d",
    "/usr/include/l3gd20d.h",
    "/usr/include/l3gd20d.hpp",
    "/usr/lib/libl3gd20d.so",
    "/usr/lib/pkgconfig/l3gd20d.pc",
    "/usr/lib/systemd/system/l3gd20d.service",
    "/usr/lib/tmpfiles.d/l3gd20d.conf",
    "/usr/share/doc/l3gd20d/CHANGELOG.md",
    "/usr/share/doc/l3gd20d/LICENSE-APACHE",
    "/usr/share/doc/l3gd20d/LICENSE-MIT",
    "/usr/share/doc/l3gd20d/README.md",
    "/usr/share/doc/l3gd20d/copyright",
    "/usr/share/doc/l3gd20d/examples/c/subscribe.c",
    "/usr/share/doc/l3gd20d/examples/cpp/subscribe.cpp",
    "/usr/share/doc/l3gd20d/examples/python/README.md",
    "/usr/share/doc/l3gd20d/examples/python/l3gd20d_client.py",
    "/usr/share/doc/l3gd20d/examples/rust/subscribe.rs",
    "/usr/share/man/man1/l3gd20d-calibrate.1.gz",
    "/usr/share/man/man1/l3gd20d-check-config.1.gz",
    "/usr/share/man/man1/l3gd20d-echo.1.gz",
    "/usr/share/man/man1/l3gd20d-evaluate.1.gz",
    "/usr/share/man/man1/l3gd20d-record.1.gz",
    "/usr/share/man/man1/l3gd20d-replay.1.gz",
    "/usr/share/man/man1/l3gd20d-run.1.gz",
    "/usr/share/man/man1/l3gd20d-simulate.1.gz",
    "/usr/share/man/man1/l3gd20d.1.gz",
];

/// Every file (not directory) under `dir`, as absolute paths in the package.
fn files_under(dir: &Path, base: &Path, into: &mut BTreeSet<String>) {
    for e in fs::read_dir(dir).unwrap() {
        let e = e.unwrap();
        let p = e.path();
        if e.file_type().unwrap().is_dir() {
            files_under(&p, base, into);
        } else {
            into.insert(format!("/{}", p.strip_prefix(base).unwrap().display()));
        }
    }
}

/// The newest `GLIBC_x.y` version named in `objdump -T` output.
fn newest_glibc(objdump: &str) -> Option<(u32, u32)> {
    objdump
        .split("GLIBC_")
        .skip(1)
        .filter_map(|rest| {
            let v: String = rest
                .chars()
                .take_while(|c| c.is_ascii_digit() || *c == '.')
                .collect();
            let mut parts = v.split('.').map(|p| p.parse::<u32>().ok());
            Some((parts.next()??, parts.next().flatten().unwrap_or(0)))
        })
        .max()
}

#[test]
fn newest_glibc_compares_versions_numerically() {
    let dump =
        "0 DF *UND* 0 (GLIBC_2.9) a\n0 DF *UND* 0 (GLIBC_2.34) b\n0 DF *UND* 0 (GLIBC_2.17) c\n";
    assert_eq!(newest_glibc(dump), Some((2, 34)));
    assert_eq!(newest_glibc("no versions"), None);
}

#[test]
#[ignore = "builds the .deb (a release build, minutes): cargo test --test packaging -- --ignored, \
            or L3GD20D_PACKAGING_TEST=1 ./scripts/test.sh"]
fn deb_installs_the_files_conffiles_and_maintainer_scripts() {
    let scratch = tempfile::tempdir().unwrap();
    let deb = match std::env::var_os("L3GD20D_DEB") {
        Some(p) => PathBuf::from(p),
        None => {
            let out = run(Command::new(root().join("packaging/build-deb.sh"))
                .arg("--output")
                .arg(scratch.path().join("out")));
            let stdout = String::from_utf8_lossy(&out.stdout);
            PathBuf::from(
                stdout
                    .lines()
                    .last()
                    .expect("build-deb.sh printed the .deb path"),
            )
        }
    };
    let fsroot = scratch.path().join("root");
    let control = scratch.path().join("control");
    run(Command::new("dpkg").arg("-x").arg(&deb).arg(&fsroot));
    run(Command::new("dpkg").arg("-e").arg(&deb).arg(&control));

    let mut files = BTreeSet::new();
    files_under(&fsroot, &fsroot, &mut files);
    let expected: BTreeSet<String> = EXPECTED_FILES.iter().map(|s| s.to_string()).collect();
    assert_eq!(files, expected, "file list of {}", deb.display());

    let mode = |p: &str| {
        fs::metadata(fsroot.join(p.trim_start_matches('/')))
            .unwrap()
            .permissions()
            .mode()
            & 0o7777
    };
    assert_eq!(mode("/usr/bin/l3gd20d"), 0o755);
    assert_eq!(mode("/etc/l3gd20d/l3gd20d.toml"), 0o644);
    assert_eq!(mode("/usr/lib/libl3gd20d.so"), 0o644);

    // The packaged files are the checkout's.
    for (packaged, source) in [
        ("etc/l3gd20d/l3gd20d.toml", "config/l3gd20d.toml"),
        (
            "usr/lib/systemd/system/l3gd20d.service",
            "systemd/l3gd20d.service",
        ),
        ("usr/lib/tmpfiles.d/l3gd20d.conf", "systemd/l3gd20d.tmpfile"),
        (
            "usr/share/doc/l3gd20d/examples/python/l3gd20d_client.py",
            "clients/python/l3gd20d_client.py",
        ),
        (
            "usr/include/l3gd20d.h",
            "crates/l3gd20d-c/include/l3gd20d.h",
        ),
        (
            "usr/include/l3gd20d.hpp",
            "crates/l3gd20d-c/include/l3gd20d.hpp",
        ),
        (
            "usr/lib/pkgconfig/l3gd20d.pc",
            "crates/l3gd20d-c/l3gd20d.pc",
        ),
        (
            "usr/share/doc/l3gd20d/examples/c/subscribe.c",
            "crates/l3gd20d-c/examples/subscribe.c",
        ),
        (
            "usr/share/doc/l3gd20d/examples/cpp/subscribe.cpp",
            "crates/l3gd20d-c/examples/subscribe.cpp",
        ),
        (
            "usr/share/doc/l3gd20d/examples/rust/subscribe.rs",
            "crates/l3gd20d-client/examples/subscribe.rs",
        ),
    ] {
        assert_eq!(
            fs::read(fsroot.join(packaged)).unwrap(),
            fs::read(root().join(source)).unwrap(),
            "{packaged}"
        );
    }
    // Man pages are gzip files with a roff title line inside.
    let man = run(Command::new("gzip")
        .arg("-dc")
        .arg(fsroot.join("usr/share/man/man1/l3gd20d.1.gz")));
    let man = String::from_utf8_lossy(&man.stdout);
    assert!(
        man.contains(".TH l3gd20d 1"),
        "{}",
        &man[..man.len().min(200)]
    );
    assert!(man.contains("check\\-config"), "subcommands listed");

    let conffiles = fs::read_to_string(control.join("conffiles")).unwrap();
    assert_eq!(
        conffiles.lines().collect::<Vec<_>>(),
        ["/etc/l3gd20d/l3gd20d.toml"]
    );

    let fields = fs::read_to_string(control.join("control")).unwrap();
    let field = |name: &str| {
        fields
            .lines()
            .find_map(|l| l.strip_prefix(&format!("{name}: ")))
            .unwrap_or_else(|| panic!("no {name} in control:\n{fields}"))
            .to_string()
    };
    assert_eq!(field("Package"), "l3gd20d");
    assert!(field("Depends").contains("adduser"), "{fields}");
    // The libc6 version in Depends is the newest GLIBC_ symbol version the
    // binary needs (the script-chosen value must follow the code).
    let objdump = match field("Architecture").as_str() {
        "arm64" => "aarch64-linux-gnu-objdump",
        _ => "objdump",
    };
    let symbols = run(Command::new(objdump)
        .arg("-T")
        .arg(fsroot.join("usr/bin/l3gd20d")));
    let newest = newest_glibc(&String::from_utf8_lossy(&symbols.stdout))
        .expect("the binary has GLIBC_ symbols");
    let wanted = format!("libc6 (>= {}.{})", newest.0, newest.1);
    assert!(
        field("Depends").split(", ").any(|d| d == wanted),
        "Depends should hold {wanted}:\n{fields}"
    );

    for name in ["postinst", "prerm", "postrm"] {
        let script = control.join(name);
        assert!(script.exists(), "no {name} in {}", deb.display());
        run(Command::new("sh").arg("-n").arg(&script));
    }
    let postinst = fs::read_to_string(control.join("postinst")).unwrap();
    let user = postinst
        .find("adduser --system")
        .expect("postinst creates the system user");
    let systemd = postinst
        .find("deb-systemd-helper")
        .expect("postinst has cargo-deb's systemd snippet");
    assert!(user < systemd, "the user exists before the unit is touched");
    // iceoryx2's directories for the user (systemd/l3gd20d.tmpfile), once
    // the user exists.
    let tmpfiles = postinst
        .find("systemd-tmpfiles --create l3gd20d.conf")
        .expect("postinst creates the tmpfiles.d directories");
    assert!(user < tmpfiles, "the user exists before its directories");
    assert!(
        !postinst.contains("deb-systemd-invoke start"),
        "not started on install"
    );
    assert!(postinst.contains("try-restart l3gd20d.service"));
    let postrm = fs::read_to_string(control.join("postrm")).unwrap();
    assert!(postrm.contains("rm -rf /var/lib/l3gd20d"));

    let arch = field("Architecture");
    check_c_subscribers_of_the_package(&fsroot, scratch.path(), &arch);
}

/// A package user's C and C++ subscribers: the packaged examples built with
/// the system's compilers against the packaged header, library and .pc file
/// (the extracted root standing in for /), then run against the packaged
/// daemon on the mock device.
fn check_c_subscribers_of_the_package(fsroot: &Path, scratch: &Path, arch: &str) {
    let lib = fsroot.join("usr/lib");
    let dynamic = run(Command::new("objdump")
        .arg("-p")
        .arg(lib.join("libl3gd20d.so")));
    assert!(
        String::from_utf8_lossy(&dynamic.stdout).contains("SONAME               libl3gd20d.so"),
        "the library's SONAME is its installed name"
    );
    if arch != "amd64" && arch != "x86_64" {
        eprintln!("note: {arch} package: the C subscribers are not run on this machine");
        return;
    }
    let prefix = fsroot.join("usr");
    let flags = run(Command::new("pkg-config")
        .args(["--cflags", "--libs"])
        .arg(format!("--define-variable=prefix={}", prefix.display()))
        .arg("l3gd20d")
        .env("PKG_CONFIG_PATH", lib.join("pkgconfig"))
        .env_remove("PKG_CONFIG_LIBDIR"));
    let flags: Vec<String> = String::from_utf8_lossy(&flags.stdout)
        .split_whitespace()
        .map(str::to_string)
        .collect();
    let examples = fsroot.join("usr/share/doc/l3gd20d/examples");
    let c_exe = scratch.join("subscribe");
    let cpp_exe = scratch.join("subscribe-cpp");
    run(Command::new("cc")
        .args(["-std=c11", "-Wall", "-Werror", "-o"])
        .arg(&c_exe)
        .arg(examples.join("c/subscribe.c"))
        .args(&flags)
        .args(["-lm", "-lpthread"]));
    run(Command::new("c++")
        .args(["-std=c++17", "-Wall", "-Werror", "-o"])
        .arg(&cpp_exe)
        .arg(examples.join("cpp/subscribe.cpp"))
        .args(&flags));

    let config = scratch.join("subscribers.toml");
    fs::write(&config, "[pipeline]\nstartup_s = 1.0\n").unwrap();
    let prefix = format!("l3gd20d-pkg-{}", std::process::id());
    let mut daemon = Command::new(fsroot.join("usr/bin/l3gd20d"))
        .args(["run", "--mock=static", "--service-prefix", &prefix])
        .arg("--config")
        .arg(&config)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let results: Vec<_> = [&cpp_exe, &c_exe]
        .iter()
        .map(|exe| {
            Command::new(exe)
                .args([prefix.as_str(), "200"])
                .env("LD_LIBRARY_PATH", &lib)
                .output()
                .unwrap()
        })
        .collect();
    let _ = daemon.kill();
    let _ = daemon.wait();
    for (exe, out) in [&cpp_exe, &c_exe].iter().zip(results) {
        assert!(
            out.status.success(),
            "{} against the packaged daemon: {}\n{}{}",
            exe.display(),
            out.status,
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
    }
}

// --- the man pages' source: the CLI's help, and the README that quotes it ---

#[test]
fn every_option_and_subcommand_has_help_text() {
    use clap::CommandFactory;
    let cli = l3gd20d::cmd::Cli::command();
    for sub in cli.get_subcommands() {
        assert!(sub.get_about().is_some(), "{} has no about", sub.get_name());
        for arg in sub.get_arguments() {
            if arg.is_hide_set() || matches!(arg.get_id().as_str(), "help" | "version") {
                continue;
            }
            assert!(
                arg.get_help()
                    .is_some_and(|h| !h.to_string().trim().is_empty()),
                "l3gd20d {} {}: no help text (it would be blank in --help and the man page)",
                sub.get_name(),
                arg.get_long()
                    .map_or(arg.get_id().to_string(), |l| format!("--{l}"))
            );
        }
    }
}

#[test]
fn readme_command_lines_match_the_cli() {
    use clap::CommandFactory;
    let readme = fs::read_to_string(root().join("README.md")).unwrap();
    let section = readme
        .split("\n## Command line\n")
        .nth(1)
        .expect("README has a Command line section");
    let block = section
        .split("```")
        .nth(1)
        .expect("a code block in the Command line section");
    // Built: with the generated --help/--version, as a user sees them.
    let mut cli = l3gd20d::cmd::Cli::command();
    cli.build();
    let mut seen = BTreeSet::new();
    for line in block.lines().filter(|l| l.starts_with("l3gd20d ")) {
        let name = line.split_whitespace().nth(1).unwrap();
        let sub = cli
            .find_subcommand(name)
            .unwrap_or_else(|| panic!("README names `l3gd20d {name}`, which the CLI lacks"));
        seen.insert(name.to_string());
        // And the other way: every option is in the README's line, unless the
        // line sends the reader to --help (simulate has dozens of flags).
        if !line.contains("see --help") {
            for arg in sub.get_arguments() {
                let Some(long) = arg.get_long() else { continue };
                if matches!(long, "help" | "version") {
                    continue;
                }
                assert!(
                    line.contains(&format!("--{long}")),
                    "README's `l3gd20d {name}` line lacks --{long}"
                );
            }
        }
        for flag in line
            .split(|c: char| !(c.is_ascii_alphanumeric() || c == '-'))
            .filter(|w| w.starts_with("--") && w.len() > 2)
        {
            let long = &flag[2..];
            assert!(
                sub.get_arguments().any(|a| a.get_long() == Some(long)),
                "README: `l3gd20d {name}` has no {flag} in the CLI"
            );
        }
    }
    let all: BTreeSet<String> = cli
        .get_subcommands()
        .map(|s| s.get_name().to_string())
        .filter(|n| n != "help")
        .collect();
    assert_eq!(seen, all, "README's Command line lists every subcommand");
}
