#!/usr/bin/env bash
# The boot test: the .deb under a real systemd, in a Debian 12 container.
#
#   scripts/boot-test.sh            run it (root); exit 0 when every check passed
#   scripts/boot-test.sh --probe    can this host run it? exit 0, or exit 1 with
#                                   the reason on stdout (installs the host's
#                                   tools first when root: boot-test-deps.sh)
#
# Steps: build the .deb (packaging/build-deb.sh; or take $L3GD20D_DEB); a
# Debian 12 root (debootstrap --variant=minbase with systemd, dbus, adduser
# and python3; built once, kept as a tarball in the cache); the iceoryx2
# Python wheels (pip download once, unpacked into the root: the container
# has no network to fetch them); unpack a fresh copy of the root, put the
# .deb, scripts/boot-test-check.sh and a oneshot unit that runs it at boot
# into it, and boot it with `systemd-nspawn -b --private-network` (a network
# namespace of its own with only lo; the container may configure it, so the
# unit's PrivateNetwork= works as on a robot). The check installs the
# package, exercises it (see that script) and writes one line per check to
# results, then powers the container off. Everything is torn down on exit,
# on failure or interrupt too: the container (by the pid of the nspawn we
# started, then any process left whose root directory is our copy), the
# copy itself.
#
# Environment:
#   L3GD20D_DEB          the .deb to test (default: build it)
#   L3GD20D_BOOT_PROFILE the build it packages: release (default: the .deb as
#                        shipped) or dev (build-deb.sh --profile dev: the
#                        same package around the debug binary that cargo test
#                        has built already; scripts/test.sh uses it to spare
#                        CI a release build)
#   L3GD20D_BOOT_CACHE   cache directory (default: $CARGO_TARGET_DIR or
#                        target/, then boot-test/): the root tarball, the
#                        wheel, and last/ with the results, the container's
#                        journal and the nspawn log of the last run
#   L3GD20D_BOOT_TIMEOUT seconds the container may run (default 600)
#
# The last line printed is the results file: lines "ok NAME: detail" or
# "FAIL NAME: detail", then "done" when the check ran to its end.
set -euo pipefail
cd "$(dirname "$0")/.."
repo=$(pwd)

SUITE=bookworm
INCLUDE=systemd,systemd-sysv,dbus,adduser,python3
# Bump to rebuild cached roots when the recipe below changes.
RECIPE=1
ICEORYX2_VERSION=$(sed -n 's/^ICEORYX2_VERSION="\(.*\)"$/\1/p' scripts/python-venv.sh)

say() { echo "boot-test: $*" >&2; }
die() { say "$*"; exit 2; }

target_dir=${CARGO_TARGET_DIR:-$repo/target}
cache=${L3GD20D_BOOT_CACHE:-$target_dir/boot-test}

# --- can this host run it? ---------------------------------------------------

# Prints why not, or nothing.
why_not() {
    [ "$(uname -s)" = Linux ] || { echo "not Linux"; return; }
    [ "$(id -u)" -eq 0 ] || { echo "not root (debootstrap and systemd-nspawn need root)"; return; }
    local deps
    if ! deps=$(scripts/boot-test-deps.sh 2>&1); then
        echo "cannot install debootstrap and systemd-nspawn: ${deps//$'\n'/ }"
        return
    fi
    # systemd-nspawn needs mount and pid namespaces.
    if ! unshare --mount --pid --fork true 2>/dev/null; then
        echo "no mount/pid namespaces here (unshare --mount --pid fails): systemd-nspawn cannot run"
        return
    fi
    if ! ls "$cache"/rootfs-*.tar >/dev/null 2>&1; then
        # debootstrap's own default mirror: is it reachable?
        local mirror
        mirror=$(sed -n 's/^DEF_MIRROR="\(.*\)"$/\1/p' "$(command -v debootstrap)")
        [ -n "$mirror" ] || { echo "cannot find debootstrap's default mirror"; return; }
        if ! curl -fsS -o /dev/null --max-time 20 "$mirror/dists/$SUITE/Release" 2>/dev/null &&
            ! wget -q -O /dev/null --timeout=20 "$mirror/dists/$SUITE/Release" 2>/dev/null; then
            echo "debootstrap's mirror ($mirror) is not reachable and no root is cached in $cache"
            return
        fi
    fi
}

if [ "${1:-}" = "--probe" ]; then
    reason=$(why_not)
    if [ -n "$reason" ]; then
        echo "$reason"
        exit 1
    fi
    exit 0
elif [ $# -gt 0 ]; then
    die "unknown argument '$1' (--probe or none)"
fi

reason=$(why_not)
[ -z "$reason" ] || die "cannot run here: $reason"

# --- teardown, whatever happens -------------------------------------------------

run_dir=""
nspawn_pid=""
rootfs_tmp=""
teardown() {
    local rc=$?
    set +e
    if [ -n "$nspawn_pid" ] && kill -0 "$nspawn_pid" 2>/dev/null; then
        say "stopping the container (nspawn pid $nspawn_pid)"
        kill -TERM "$nspawn_pid" 2>/dev/null
        for _ in $(seq 1 100); do kill -0 "$nspawn_pid" 2>/dev/null || break; sleep 0.1; done
        kill -KILL "$nspawn_pid" 2>/dev/null
    fi
    if [ -n "$run_dir" ] && [ -d "$run_dir/root" ]; then
        # Anything still running inside our copy: its root directory is the
        # copy (same device and inode; the path reads "/" from outside once
        # the container has pivoted). Ours, started by this run's container.
        local p left=0 key
        key=$(stat -c %d:%i "$run_dir/root")
        for p in /proc/[0-9]*; do
            if [ "$(stat -L -c %d:%i "$p/root" 2>/dev/null)" = "$key" ]; then
                kill -KILL "${p#/proc/}" 2>/dev/null && left=$((left + 1))
            fi
        done
        [ "$left" -eq 0 ] || say "killed $left process(es) left in the container"
        # nspawn's mounts live in its own namespace; none should be on the host.
        if grep -q " $run_dir/root" /proc/self/mountinfo; then
            grep " $run_dir/root" /proc/self/mountinfo | awk '{print $5}' | sort -r |
                while read -r m; do umount -l "$m"; done
        fi
        rm -rf "$run_dir"
    fi
    [ -z "$rootfs_tmp" ] || rm -rf "$rootfs_tmp"
    exit "$rc"
}
trap teardown EXIT
trap 'exit 130' INT
trap 'exit 143' TERM

mkdir -p "$cache" "$cache/last"
start=$(date +%s)

# --- the package ---------------------------------------------------------------

deb=${L3GD20D_DEB:-}
if [ -z "$deb" ]; then
    profile=${L3GD20D_BOOT_PROFILE:-release}
    say "building the .deb (packaging/build-deb.sh --profile $profile)"
    deb=$(packaging/build-deb.sh --profile "$profile" --output "$cache/deb-$profile" | tail -n 1)
fi
[ -f "$deb" ] || die "no .deb at '$deb'"
deb=$(cd "$(dirname "$deb")" && pwd)/$(basename "$deb")
say "package: $deb"

# --- the Debian 12 root, once ------------------------------------------------------

key=$(echo "$SUITE minbase $INCLUDE $RECIPE" | sha256sum | cut -c1-12)
tarball=$cache/rootfs-$SUITE-$key.tar
if [ ! -f "$tarball" ]; then
    say "building the $SUITE root (debootstrap --variant=minbase --include=$INCLUDE; about a minute, once)"
    t0=$(date +%s)
    rootfs_tmp=$(mktemp -d "$cache/rootfs.XXXXXX")
    if ! debootstrap --variant=minbase --include="$INCLUDE" "$SUITE" "$rootfs_tmp/root" \
        >"$cache/last/debootstrap.log" 2>&1; then
        tail -n 20 "$cache/last/debootstrap.log" >&2
        die "debootstrap failed (log: $cache/last/debootstrap.log)"
    fi
    # The downloaded packages and lists are not needed to boot.
    rm -rf "$rootfs_tmp/root/var/cache/apt/archives/"*.deb "$rootfs_tmp/root/var/lib/apt/lists/"*
    tar -C "$rootfs_tmp/root" --numeric-owner -cf "$rootfs_tmp/rootfs.tar" .
    rm -f "$cache"/rootfs-*.tar
    mv "$rootfs_tmp/rootfs.tar" "$tarball"
    rm -rf "$rootfs_tmp"
    rootfs_tmp=""
    say "root built in $(($(date +%s) - t0)) s: $tarball"
fi

# --- the iceoryx2 Python package and its dependencies, once ----------------------------

# Wheels for the host's Python; the root is Debian 12 with its python3 (3.11),
# and iceoryx2's wheel is abi3 (any CPython >= 3.8): a Debian 12 host fits.
wheels=$cache/pywheels-$ICEORYX2_VERSION
if [ ! -f "$wheels/complete" ]; then
    py=python3
    [ -x .venv/bin/python ] && py=.venv/bin/python
    rm -rf "$cache"/pywheels-* "$cache"/wheels-*
    "$py" -m pip download --quiet --disable-pip-version-check --only-binary=:all: \
        -d "$wheels.tmp" "iceoryx2==$ICEORYX2_VERSION" ||
        die "cannot download the iceoryx2 $ICEORYX2_VERSION wheels (pip download)"
    touch "$wheels.tmp/complete"
    mv "$wheels.tmp" "$wheels"
fi

# --- a fresh copy, with the check in it --------------------------------------------------

run_dir=$(mktemp -d "$cache/run.XXXXXX")
root=$run_dir/root
mkdir "$root"
tar -C "$root" --numeric-owner -xpf "$tarball"
t=$root/opt/l3gd20d-boot-test
mkdir -p "$t/out" "$t/py"
cp "$deb" "$t/l3gd20d.deb"
install -m 0755 scripts/boot-test-check.sh "$t/check.sh"
for w in "$wheels"/*.whl; do python3 -m zipfile -e "$w" "$t/py"; done
cat >"$root/etc/systemd/system/l3gd20d-boot-check.service" <<'EOF'
[Unit]
Description=l3gd20d boot test: install the package, check it, power off
After=multi-user.target

[Service]
Type=oneshot
ExecStart=/opt/l3gd20d-boot-test/check.sh
# The check asks for a second boot by leaving out/rebooting.
ExecStopPost=/bin/sh -c 'if [ -e /opt/l3gd20d-boot-test/out/rebooting ]; then exec systemctl --no-block reboot; fi; exec systemctl --no-block poweroff'
TimeoutStartSec=480
StandardOutput=journal+console

[Install]
WantedBy=multi-user.target
EOF
ln -s ../l3gd20d-boot-check.service \
    "$root/etc/systemd/system/multi-user.target.wants/l3gd20d-boot-check.service"

# --- boot -------------------------------------------------------------------------------

say "booting $SUITE with the package (systemd-nspawn -b)"
t0=$(date +%s)
: >"$cache/last/nspawn.log"
# The check reboots once; nspawn exits 133 when the container reboots.
for boot in 1 2 3; do
    timeout --kill-after=20 "${L3GD20D_BOOT_TIMEOUT:-600}" \
        systemd-nspawn --quiet --directory="$root" --boot --register=no --keep-unit --private-network \
        --machine="l3gd20d-boot-$$" --console=pipe </dev/null >>"$cache/last/nspawn.log" 2>&1 &
    nspawn_pid=$!
    set +e
    wait "$nspawn_pid"
    nspawn_rc=$?
    set -e
    nspawn_pid=""
    say "boot $boot: the container has run $(($(date +%s) - t0)) s (systemd-nspawn exit $nspawn_rc)"
    [ "$nspawn_rc" -eq 133 ] || break
done

rm -f "$cache/last/results" "$cache/last/"*.txt
cp -r "$t/out/." "$cache/last/"
journalctl --directory="$root/var/log/journal" --no-pager -o short-monotonic \
    >"$cache/last/journal.txt" 2>&1 || true
results=$cache/last/results
[ -f "$results" ] || {
    tail -n 30 "$cache/last/nspawn.log" >&2
    die "the check wrote no results (nspawn exit $nspawn_rc; logs in $cache/last/)"
}
say "done in $(($(date +%s) - start)) s; logs in $cache/last/"
cat "$results" >&2
echo "$results"
if grep -q '^FAIL ' "$results" || ! grep -qx done "$results"; then
    exit 1
fi
