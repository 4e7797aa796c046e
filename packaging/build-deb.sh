#!/usr/bin/env bash
# Builds the Debian package of l3gd20d with cargo-deb.
#
#   packaging/build-deb.sh [--target aarch64-unknown-linux-gnu] [--output DIR] [--profile dev]
#
# Steps: install cargo-deb when missing (pinned, from crates.io, ~2 min once;
# later runs find it in ~/.cargo/bin); for --target aarch64-unknown-linux-gnu
# set up the cross toolchain (rustup target, Debian's gcc-aarch64-linux-gnu
# via apt when root); build the release binary and libl3gd20d (the C library
# of subscribers); generate the man pages with the host's l3gd20d-mangen
# and gzip them (-9n: reproducible); package with
# `cargo deb --no-build`, stripping the binary (the release profile keeps
# line tables for backtraces; the robot's SD card does not need them).
#
# The .deb goes to DIR (default: $CARGO_TARGET_DIR/debian, or target/debian);
# its path is the last line printed. The package's contents are described in
# Cargo.toml's [package.metadata.deb]; maintainer scripts: packaging/debian/.
# --profile dev packages the debug build instead (same files and scripts, the
# binary unoptimised): for tests that need a package fast, never to ship.
set -euo pipefail
cd "$(dirname "$0")/.."

CARGO_DEB_VERSION=3.8.0
target=""
out=""
profile=release
die() { echo "build-deb: $*" >&2; exit 1; }
while [ $# -gt 0 ]; do
    case "$1" in
        --target) [ $# -ge 2 ] || die "--target needs a value"; target=$2; shift 2 ;;
        --target=*) target=${1#--target=}; shift ;;
        --output) [ $# -ge 2 ] || die "--output needs a value"; out=$2; shift 2 ;;
        --output=*) out=${1#--output=}; shift ;;
        --profile) [ $# -ge 2 ] || die "--profile needs a value"; profile=$2; shift 2 ;;
        --profile=*) profile=${1#--profile=}; shift ;;
 -h|--help) sed -n '2,18p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
        *) die "unknown argument '$1' (see --help)" ;;
    esac
done

target_dir=$(cargo metadata --no-deps --format-version 1 --locked |
    sed -n 's/.*"target_directory":"\([^"]*\)".*/\1/p')
[ -n "$target_dir" ] || die "cannot find cargo's target directory (cargo metadata)"
out=${out:-$target_dir/debian}

apt_install() {
    [ "$(id -u)" -eq 0 ] || die "missing $*: install it (apt-get install $*) or run as root"
    echo "build-deb: installing $* (apt)" >&2
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq >/dev/null
    apt-get install -y -qq --no-install-recommends "$@" >/dev/null
}

if ! cargo deb --version >/dev/null 2>&1; then
    echo "build-deb: installing cargo-deb $CARGO_DEB_VERSION (cargo install, once)" >&2
    cargo install cargo-deb --locked --version "$CARGO_DEB_VERSION"
fi
command -v dpkg-shlibdeps >/dev/null 2>&1 || apt_install dpkg-dev

case "$profile" in
    release) cargo_profile=(--release); dir_name=release ;;
    dev) cargo_profile=(); dir_name=debug ;;
    *) die "unsupported --profile '$profile' (release or dev)" ;;
esac
deb_env=()
target_args=()
profile_dir=$target_dir/$dir_name
if [ -n "$target" ]; then
    case "$target" in
        aarch64-unknown-linux-gnu) gnu=aarch64-linux-gnu; debarch=arm64 ;;
        *) die "unsupported --target '$target' (supported: aarch64-unknown-linux-gnu)" ;;
    esac
    if ! rustup target list --installed | grep -qx "$target"; then
        rustup target add "$target"
    fi
    command -v "$gnu-gcc" >/dev/null 2>&1 || apt_install "gcc-$gnu" "libc6-dev-$debarch-cross"
    # Only this script's cargo sees the linker: no .cargo/config for everyone.
    export CARGO_TARGET_AARCH64_UNKNOWN_LINUX_GNU_LINKER=${CARGO_TARGET_AARCH64_UNKNOWN_LINUX_GNU_LINKER:-$gnu-gcc}
    # cargo-deb strips with STRIP_<debian triple> (a name with dashes: env(1)).
    deb_env=("STRIP_$gnu=$gnu-strip" "OBJCOPY_$gnu=$gnu-objcopy")
    target_args=(--target "$target")
    profile_dir=$target_dir/$target/$dir_name
fi

start=$(date +%s)
cargo build "${cargo_profile[@]}" --locked "${target_args[@]}" --bin l3gd20d
# libl3gd20d, the C library of subscribers (crates/l3gd20d-c).
cargo build "${cargo_profile[@]}" --locked "${target_args[@]}" -p l3gd20d-c
# The man pages come from the host's build of the same CLI definition.
cargo build "${cargo_profile[@]}" --locked --bin l3gd20d-mangen

mandir=$profile_dir/man
rm -rf "$mandir"
"$target_dir/$dir_name/l3gd20d-mangen" "$mandir" >/dev/null
gzip -9n "$mandir"/*.1

mkdir -p "$out"
log=$(mktemp)
trap 'rm -f "$log"' EXIT
env "${deb_env[@]}" cargo deb --no-build --strip --profile "$profile" "${target_args[@]}" --output "$out" | tee "$log"
deb=$(grep '\.deb$' "$log" | tail -n 1)
[ -f "$deb" ] || die "cargo deb printed no .deb path"
echo "build-deb: built in $(( $(date +%s) - start )) s" >&2
echo "$deb"
