#!/usr/bin/env bash
# Builds l3gd20d for 64-bit ARM (Raspberry Pi 3/4/5 with a 64-bit OS) and
# smoke-tests it under qemu-user:
#
#   packaging/build-aarch64.sh [--output DIR]
#
# 1. the release binary and the arm64 .deb (packaging/build-deb.sh --target
#    aarch64-unknown-linux-gnu: rustup target, Debian's gcc-aarch64-linux-gnu
#    as the linker, set in the environment of this build only);
# 2. the binary from the .deb replays tests/data/*.csv under qemu-aarch64
#    (-L /usr/aarch64-linux-gnu) and its heading CSV must be byte-identical
#    to the x86-64 build's (the pipeline is deterministic f64 code and rustc
#    does not contract a*b+c into FMA, so both must round alike);
# 3. prints the newest GLIBC_ symbol version the binary needs: the minimum
#    glibc on the robot.
# Installs qemu-user with apt (as root) when qemu-aarch64 is missing.
set -euo pipefail
cd "$(dirname "$0")/.."
die() { echo "build-aarch64: $*" >&2; exit 1; }
target=aarch64-unknown-linux-gnu

start=$(date +%s)
deb=$(packaging/build-deb.sh --target "$target" "$@" | tail -n 1)
[ -f "$deb" ] || die "build-deb.sh gave no .deb"
echo "build-aarch64: cross build and package took $(( $(date +%s) - start )) s" >&2

if ! command -v qemu-aarch64 >/dev/null 2>&1; then
    [ "$(id -u)" -eq 0 ] || die "qemu-aarch64 is missing: apt-get install qemu-user"
    echo "build-aarch64: installing qemu-user (apt)" >&2
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq >/dev/null
    apt-get install -y -qq --no-install-recommends qemu-user >/dev/null
fi

target_dir=$(cargo metadata --no-deps --format-version 1 --locked |
    sed -n 's/.*"target_directory":"\([^"]*\)".*/\1/p')
cargo build --release --locked --bin l3gd20d
host_bin=$target_dir/release/l3gd20d

tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
dpkg -x "$deb" "$tmp/root"
arm_bin=$tmp/root/usr/bin/l3gd20d
file "$arm_bin" | grep -q 'ARM aarch64' || die "$arm_bin is not an aarch64 executable: $(file -b "$arm_bin")"

fail=0
for rec in tests/data/static_15s.csv tests/data/spin_1turn.csv tests/data/seed_test_2cycles.csv; do
    name=$(basename "$rec" .csv)
    "$host_bin" replay "$rec" --output "$tmp/$name.x86_64.csv"
    qemu-aarch64 -L /usr/aarch64-linux-gnu "$arm_bin" replay "$rec" --output "$tmp/$name.aarch64.csv"
    rows=$(($(grep -vc "^#" "$tmp/$name.x86_64.csv") - 1))   # `#` lines are comments
    if cmp -s "$tmp/$name.x86_64.csv" "$tmp/$name.aarch64.csv"; then
        echo "build-aarch64: replay $rec: aarch64 (qemu) output byte-identical to x86-64 ($rows rows)"
    else
        echo "build-aarch64: replay $rec: aarch64 output DIFFERS from x86-64:" >&2
        diff "$tmp/$name.x86_64.csv" "$tmp/$name.aarch64.csv" | head -n 10 >&2
        fail=1
    fi
done

glibc=$(aarch64-linux-gnu-objdump -T "$arm_bin" | grep -o 'GLIBC_[0-9.]*' | sort -u -V | tail -n 1)
echo "build-aarch64: minimum glibc: ${glibc#GLIBC_} (newest GLIBC_ symbol version in the binary)"
[ "$fail" -eq 0 ] || die "aarch64 and x86-64 replays differ"
echo "$deb"
