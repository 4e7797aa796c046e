#!/usr/bin/env bash
# Creates .venv at the repository root with the iceoryx2 Python package pinned
# to the same release as the Rust crate (Cargo.toml: iceoryx2 = "=0.10.0").
# Idempotent: when .venv already holds that version it returns at once.
set -euo pipefail
cd "$(dirname "$0")/.."

ICEORYX2_VERSION="0.10.0"
VENV=".venv"
PY="${PYTHON:-python3}"

installed_version() {
    "$VENV/bin/python" -c 'import importlib.metadata as m; print(m.version("iceoryx2"))' 2>/dev/null || true
}

if [[ -x "$VENV/bin/python" && "$(installed_version)" == "$ICEORYX2_VERSION" ]]; then
    exit 0
fi

if ! command -v "$PY" >/dev/null 2>&1; then
    echo "python-venv.sh: $PY not found; install Python 3.8 or later" >&2
    exit 1
fi

# Debian and Ubuntu ship venv's pip bootstrap (ensurepip) in a separate
# package, python3-venv: install it when missing and we can (root with apt),
# else say exactly what to run.
if [[ ! -x "$VENV/bin/python" ]] && ! "$PY" -c 'import ensurepip, venv' >/dev/null 2>&1; then
    pkg="python3-venv"
    if [[ "$(id -u)" == 0 ]] && command -v apt-get >/dev/null 2>&1; then
        echo "python-venv.sh: $PY has no venv/ensurepip; installing $pkg with apt-get" >&2
        apt-get install -y --no-install-recommends "$pkg" >&2 ||
            { apt-get update >&2 && apt-get install -y --no-install-recommends "$pkg" >&2; }
    else
        echo "python-venv.sh: $PY has no venv/ensurepip module; install it with:" >&2
        echo "    sudo apt-get install $pkg" >&2
        exit 1
    fi
fi

if [[ ! -x "$VENV/bin/python" ]]; then
    "$PY" -m venv "$VENV"
fi
"$VENV/bin/python" -m pip install --quiet --disable-pip-version-check "iceoryx2==$ICEORYX2_VERSION"

got="$(installed_version)"
if [[ "$got" != "$ICEORYX2_VERSION" ]]; then
    echo "python-venv.sh: $VENV has iceoryx2 '$got', expected $ICEORYX2_VERSION" >&2
    exit 1
fi
echo "python-venv.sh: $VENV ready with iceoryx2 $ICEORYX2_VERSION" >&2
