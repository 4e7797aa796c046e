//! The checked-in C header is what cbindgen makes of src/lib.rs (and the
//! client crate's wire structs). After changing the C API, regenerate it:
//!
//!     L3GD20D_BLESS=1 cargo test -p l3gd20d-c --test header

use std::path::PathBuf;

#[test]
fn checked_in_header_is_cbindgen_s_output() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let config = cbindgen::Config::from_file(dir.join("cbindgen.toml"))
        .unwrap_or_else(|e| panic!("{}: {e}", dir.join("cbindgen.toml").display()));
    let bindings = cbindgen::Builder::new()
        .with_crate(&dir)
        .with_config(config)
        .generate()
        .unwrap_or_else(|e| panic!("cbindgen on {}: {e}", dir.display()));
    let mut generated = Vec::new();
    bindings.write(&mut generated);
    let path = dir.join("include/l3gd20d.h");
    if std::env::var("L3GD20D_BLESS").as_deref() == Ok("1") {
        std::fs::write(&path, &generated).unwrap();
        return;
    }
    let checked_in = std::fs::read(&path).unwrap_or_default();
    if checked_in != generated {
        let (a, b) = (
            String::from_utf8_lossy(&checked_in),
            String::from_utf8_lossy(&generated),
        );
        let line = a
            .lines()
            .zip(b.lines())
            .position(|(x, y)| x != y)
            .unwrap_or_else(|| a.lines().count().min(b.lines().count()));
        panic!(
            "{} differs from cbindgen's output from line {} on (checked in: {:?}, generated: {:?}); \
             regenerate it: L3GD20D_BLESS=1 cargo test -p l3gd20d-c --test header",
            path.display(),
            line + 1,
            a.lines().nth(line),
            b.lines().nth(line)
        );
    }
}

#[test]
fn pc_file_has_this_version_and_links_the_installed_name() {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("l3gd20d.pc");
    let pc = std::fs::read_to_string(&path).unwrap();
    let version = format!("Version: {}", env!("CARGO_PKG_VERSION"));
    assert!(
        pc.lines().any(|l| l == version),
        "{}: no {version:?}",
        path.display()
    );
    assert!(
        pc.lines().any(|l| l == "Libs: -L${libdir} -ll3gd20d"),
        "{}: Libs",
        path.display()
    );
}
