#!/usr/bin/env bash
# Checks systemd/l3gd20d.service with systemd's own tools:
#   1. `systemd-analyze verify` must print nothing about the unit (it exits 0
#      on warnings, so its output is what counts);
#   2. `systemd-analyze security --offline=true` must rate the unit's overall
#      exposure at 2.0 or less.
# Installs systemd's tools (Debian/Ubuntu) when systemd-analyze is missing
# and we are root. Needs systemd >= 250 for --offline.
#
# Environment: L3GD20D_BIN = the l3gd20d binary to put in ExecStart= for
# verify (default: the first of $CARGO_TARGET_DIR or target/, debug or
# release). verify insists that ExecStart='s program exists, and
# /usr/bin/l3gd20d does not in a checkout or CI, so it checks a temporary
# copy of the unit whose ExecStart= points to the built binary; nothing else
# in the copy differs. It also runs with --man=no: the man page named in
# Documentation= is installed by the .deb, not present in a checkout.
set -euo pipefail
cd "$(dirname "$0")/.."
unit=systemd/l3gd20d.service
fail() { echo "check-systemd: FAIL: $*" >&2; exit 1; }

if ! command -v systemd-analyze >/dev/null 2>&1; then
    if [ "$(id -u)" -ne 0 ]; then
        fail "systemd-analyze is missing; install systemd (apt-get install systemd) or run as root"
    fi
    echo "check-systemd: installing systemd (for systemd-analyze)" >&2
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq >/dev/null
    apt-get install -y -qq --no-install-recommends systemd >/dev/null
fi

version=$(systemd-analyze --version | awk 'NR==1 {print $2}')
if [ "${version%%[^0-9]*}" -lt 250 ]; then
    fail "systemd $version is too old: security --offline needs systemd 250 or newer"
fi

bin=${L3GD20D_BIN:-}
if [ -z "$bin" ]; then
    for d in "${CARGO_TARGET_DIR:-target}/debug" "${CARGO_TARGET_DIR:-target}/release"; do
        if [ -x "$d/l3gd20d" ]; then bin=$(cd "$d" && pwd)/l3gd20d; break; fi
    done
fi
[ -n "$bin" ] && [ -x "$bin" ] || fail "no built l3gd20d binary (run cargo build or set L3GD20D_BIN)"

tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
# Same file name: verify derives the unit name from it.
sed "s|^ExecStart=/usr/bin/l3gd20d |ExecStart=$bin |" "$unit" >"$tmp/l3gd20d.service"
grep -q "^ExecStart=$bin " "$tmp/l3gd20d.service" || fail "$unit: no ExecStart=/usr/bin/l3gd20d line to check"

# verify also loads the units ours refers to (local-fs.target, ...); a
# complaint about one of the host's own unit files is reported but is not
# ours to fix. Everything else it prints fails the check.
out=$(cd "$tmp" && systemd-analyze verify --man=no ./l3gd20d.service 2>&1) || {
    echo "$out" >&2
    fail "systemd-analyze verify exited non-zero"
}
bad=0
while IFS= read -r line; do
    [ -z "$line" ] && continue
    if [[ "$line" =~ ^(/[^:]*/)?([A-Za-z0-9@._-]+\.(service|socket|target|mount|path|timer|slice|device|swap|automount|scope)) ]] &&
        [ "${BASH_REMATCH[2]}" != "l3gd20d.service" ]; then
        echo "check-systemd: note (host unit, not ours): $line" >&2
    else
        echo "check-systemd: verify: $line" >&2
        bad=1
    fi
done <<<"$out"
[ "$bad" -eq 0 ] || fail "systemd-analyze verify printed warnings for $unit"
echo "check-systemd: verify: no warnings (systemd $version)"

sec=$(systemd-analyze security --offline=true "$unit" 2>&1) || {
    echo "$sec" >&2
    fail "systemd-analyze security failed"
}
exposure=$(sed -n 's/.*Overall exposure level for [^:]*: \([0-9.]*\).*/\1/p' <<<"$sec")
[ -n "$exposure" ] || { echo "$sec" >&2; fail "no overall exposure level in systemd-analyze security output"; }
if awk -v e="$exposure" 'BEGIN { exit !(e <= 2.0) }'; then
    echo "check-systemd: security: overall exposure $exposure (<= 2.0)"
else
    grep -v '^✓' <<<"$sec" >&2
    fail "overall exposure $exposure is above 2.0"
fi
