#!/usr/bin/env bash
# The whole test suite: format, lints, unit and integration tests.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo fmt --check
cargo clippy --all-targets --locked -- -D warnings
# Broken intra-doc links fail the suite too.
RUSTDOCFLAGS="-D warnings" cargo doc --no-deps --workspace --locked --quiet
# The Python client's end-to-end test needs the venv (tests/python_client.rs).
./scripts/python-venv.sh
# The property tests (tests/proptest_*.rs and a few unit tests) draw their
# cases from a fixed seed here: a run is reproducible, and the gate does not
# turn red on a case no change made. PROPTEST_RNG_SEED=N draws other cases,
# PROPTEST_CASES=N more of them; a failure found so is saved in
# tests/*.proptest-regressions (commit it with the fix) and replayed first.
export PROPTEST_RNG_SEED="${PROPTEST_RNG_SEED:-20261217}"
# Includes tests/readme.rs: every shell block of README.md, run as written
# (scripts/readme-test.sh).
cargo test --locked

# The package test (tests/packaging.rs, #[ignore]d: a release build and
# cargo-deb, minutes) when asked for.
if [ "${L3GD20D_PACKAGING_TEST:-0}" = 1 ]; then
    cargo test --locked --test packaging -- --ignored --nocapture
else
    echo "packaging test: skipped: set L3GD20D_PACKAGING_TEST=1 to build the .deb and check it"
fi

# The boot test (tests/boot.rs, #[ignore]d): the .deb booted under systemd in
# a Debian 12 container. Run when the host can (root, debootstrap's mirror or
# a cached root, systemd-nspawn); otherwise skipped with the reason, and not
# counted as passed. L3GD20D_BOOT_TEST=0 skips it, =1 fails when it cannot run.
# It packages the debug build cargo test made (the same .deb around an
# unoptimised binary; L3GD20D_BOOT_PROFILE=release for the shipped build).
case "${L3GD20D_BOOT_TEST:-auto}" in
    0) echo "boot test: skipped: L3GD20D_BOOT_TEST=0" ;;
    *)
        if reason=$(./scripts/boot-test.sh --probe); then
            L3GD20D_BOOT_PROFILE=${L3GD20D_BOOT_PROFILE:-dev} \
                cargo test --locked --test boot -- --ignored --nocapture
        elif [ "${L3GD20D_BOOT_TEST:-auto}" = 1 ]; then
            echo "boot test: cannot run (L3GD20D_BOOT_TEST=1): $reason" >&2
            exit 1
        else
            echo "boot test: skipped: $reason"
        fi
        ;;
esac
