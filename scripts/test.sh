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
cargo test --locked
