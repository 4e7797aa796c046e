#!/usr/bin/env bash
# Installs what the boot test (scripts/boot-test.sh, tests/boot.rs) needs on
# the host: debootstrap (builds the Debian 12 root) and systemd-container
# (systemd-nspawn boots it). Debian/Ubuntu, as root, through apt; a no-op
# when both are there. Exits non-zero with the reason when it cannot.
set -euo pipefail

missing=()
command -v debootstrap >/dev/null 2>&1 || missing+=(debootstrap)
command -v systemd-nspawn >/dev/null 2>&1 || missing+=(systemd-container)
[ ${#missing[@]} -eq 0 ] && exit 0

if [ "$(id -u)" -ne 0 ]; then
    echo "boot-test-deps: missing ${missing[*]}: install them (apt-get install ${missing[*]}) or run as root" >&2
    exit 1
fi
command -v apt-get >/dev/null 2>&1 || {
    echo "boot-test-deps: missing ${missing[*]} and no apt-get to install them" >&2
    exit 1
}
echo "boot-test-deps: installing ${missing[*]} (apt)" >&2
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq >/dev/null
apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
