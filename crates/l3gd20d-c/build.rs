//! The shared library's SONAME is the installed name, libl3gd20d.so (the
//! target directory's file is libl3gd20d_c.so: see Cargo.toml).
fn main() {
    let os = std::env::var("CARGO_CFG_TARGET_OS").unwrap_or_default();
    if os == "linux" {
        println!("cargo:rustc-cdylib-link-arg=-Wl,-soname,libl3gd20d.so");
    }
}
