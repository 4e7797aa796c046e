#!/bin/bash
# The boot test's checks, run INSIDE the booted Debian 12 container by
# l3gd20d-boot-check.service (scripts/boot-test.sh puts it there; do not run
# it on your own machine: it installs, reconfigures and purges l3gd20d).
#
# Writes one line per check to $OUT/results, "ok NAME: detail" or
# "FAIL NAME: detail", then "done"; tests/boot.rs reads them. The checks
# follow one another as an operator would: install, configure, enable,
# subscribe, reload, stall, upgrade; reboot; the unit at boot, the
# cross-user case, purge. A check whose precondition failed says so instead
# of passing.
set -u
T=/opt/l3gd20d-boot-test
OUT=$T/out
RES=$OUT/results
CONF=/etc/l3gd20d/l3gd20d.toml
STATE_DIR=/var/lib/l3gd20d/boot-test
STATE_FILE=$STATE_DIR/bias-table.toml
CLIENT=/usr/share/doc/l3gd20d/examples/python/l3gd20d_client.py
mkdir -p "$OUT"

one_line() { tr '\n' ' ' | sed 's/  */ /g; s/ $//' | cut -c1-600; }
# check NAME FUNCTION: runs FUNCTION, its stdout (one line) is the detail.
check() {
    local name=$1 detail rc
    shift
    detail=$("$@" 2>&1)
    rc=$?
    detail=$(one_line <<<"$detail")
    if [ "$rc" -eq 0 ]; then
        echo "ok $name: $detail" >>"$RES"
    else
        echo "FAIL $name: $detail" >>"$RES"
    fi
    echo "boot-check: $(tail -n 1 "$RES")"
    return "$rc"
}
prop() { systemctl show -p "$1" --value l3gd20d; }
# wait_for SECONDS COMMAND...: until COMMAND succeeds (0.2 s steps).
wait_for() {
    local n=$(($1 * 5))
    shift
    while [ "$n" -gt 0 ]; do
        "$@" >/dev/null 2>&1 && return 0
        sleep 0.2
        n=$((n - 1))
    done
    return 1
}
# The unit's journal after CURSOR (message text only).
cursor() { journalctl -u l3gd20d -n 0 --show-cursor -q | sed -n 's/^-- cursor: //p'; }
log_since() { journalctl -u l3gd20d --after-cursor="$1" -o cat --no-pager; }
log_has() { log_since "$1" | grep -qF -- "$2"; }
as_l3gd20d() { runuser -u l3gd20d -- "$@"; }
is_active() { [ "$(prop ActiveState)/$(prop SubState)" = active/running ]; }
unit_state() { echo "$(prop ActiveState)/$(prop SubState) result=$(prop Result) pid=$(prop MainPID)"; }

# --- install ----------------------------------------------------------------------------

install_package() {
    if ! dpkg -i "$T/l3gd20d.deb" >"$OUT/dpkg-install.log" 2>&1; then
        echo "dpkg -i failed: $(tail -n 5 "$OUT/dpkg-install.log")"
        return 1
    fi
    local pw uid gid home shell grp
    pw=$(getent passwd l3gd20d) || { echo "no user l3gd20d"; return 1; }
    IFS=: read -r _ _ uid gid _ home shell <<<"$pw"
    grp=$(getent group l3gd20d | cut -d: -f3)
    [ "$uid" -lt 1000 ] || { echo "l3gd20d is not a system user: $pw"; return 1; }
    [ "$gid" = "$grp" ] || { echo "primary group $gid is not l3gd20d ($grp)"; return 1; }
    [ "$home" = /var/lib/l3gd20d ] || { echo "home $home"; return 1; }
    case "$shell" in */nologin | */false) ;; *) echo "login shell $shell"; return 1 ;; esac
    local st
    st=$(stat -c '%U:%G %a' /var/lib/l3gd20d) || return 1
    [ "$st" = "l3gd20d:l3gd20d 700" ] || { echo "/var/lib/l3gd20d is $st, not l3gd20d:l3gd20d 700"; return 1; }
    local en act
    en=$(systemctl is-enabled l3gd20d)
    act=$(systemctl is-active l3gd20d)
    [ "$en" = disabled ] && [ "$act" = inactive ] || { echo "after install the unit is $en, $act (want disabled, inactive)"; return 1; }
    echo "user l3gd20d uid=$uid gid=$gid home=$home shell=$shell; /var/lib/l3gd20d $st; unit $en, $act"
}

configure() {
    # The mock device; a state directory of its own under StateDirectory=
    # (with the mock and the default directory the daemon keeps its state in
    # /tmp); saves every 2 s, so the watchdog check has a state file.
    sed -i -e 's/^bus = "spi"$/bus = "mock"/' \
        -e 's|^directory = "/var/lib/l3gd20d"$|directory = "'"$STATE_DIR"'"|' \
        -e 's/^save_interval_s = 300.0$/save_interval_s = 2.0/' "$CONF"
    local n
    n=$(grep -cE '^(bus = "mock"|directory = "'"$STATE_DIR"'"|save_interval_s = 2.0)$' "$CONF")
    [ "$n" -eq 3 ] || { echo "could not edit $CONF (the shipped file changed?): $n of 3 keys set"; return 1; }
    cp "$CONF" "$OUT/l3gd20d.toml.base"
    l3gd20d check-config "$CONF" >"$OUT/check-config.txt" 2>&1 ||
        { echo "check-config: $(tail -n 3 "$OUT/check-config.txt")"; return 1; }
    echo "bus = mock, [state] directory = $STATE_DIR, save_interval_s = 2; check-config accepts it"
}

start_unit() {
    local t0 t1 to
    to=$(prop TimeoutStartUSec)
    t0=$(date +%s.%N)
    if ! systemctl enable --now l3gd20d >"$OUT/enable.log" 2>&1; then
        echo "systemctl enable --now failed: $(cat "$OUT/enable.log"); $(unit_state)"
        return 1
    fi
    t1=$(date +%s.%N)
    is_active || { echo "not running after start: $(unit_state)"; return 1; }
    [ "$(systemctl is-enabled l3gd20d)" = enabled ] || { echo "not enabled"; return 1; }
    # Type=notify: the start job ends with READY=1, or fails at TimeoutStartSec.
    echo "READY=1 after $(awk -v a="$t0" -v b="$t1" 'BEGIN { printf "%.1f", b - a }') s (TimeoutStartSec $to); $(unit_state)"
}

status_lines() {
    # STATUS= lines: every tick that changes the line sends one; collect the
    # distinct ones until the start-up calibration is over.
    local seen="" line n=0 running=""
    for _ in $(seq 1 150); do
        line=$(prop StatusText)
        if [ -n "$line" ] && ! grep -qxF -- "$line" <<<"$seen"; then
            seen+="$line"$'\n'
            n=$((n + 1))
        fi
        case "$line" in running:*) running=$line ;; esac
        [ -n "$running" ] && [ "$n" -ge 3 ] && break
        sleep 0.2
    done
    printf '%s' "$seen" >"$OUT/status-lines.txt"
    [ -n "$running" ] || { echo "no 'running:' STATUS within 30 s; seen: $seen"; return 1; }
    [ "$n" -ge 2 ] || { echo "one STATUS line only: $seen"; return 1; }
    grep -qE '^running: [0-9]+\.[0-9] Hz, [0-9]+ samples, [0-9]+ overruns, [0-9]+ dropped, [0-9]+ bus errors, [0-9]+ lost$' <<<"$running" ||
        { echo "unexpected STATUS format: $running"; return 1; }
    awk '{ if ($2 + 0 <= 0) exit 1 }' <<<"$running" || { echo "rate not positive: $running"; return 1; }
    echo "$n distinct STATUS lines, e.g. '$(head -n 1 <<<"$seen")' ... '$running'"
}

echo_as_l3gd20d() {
    local out
    out=$(as_l3gd20d timeout 20 l3gd20d echo --count 5 2>"$OUT/echo.err") ||
        { echo "l3gd20d echo failed ($?): $(cat "$OUT/echo.err")"; return 1; }
    printf '%s\n' "$out" >"$OUT/echo.txt"
    local n
    n=$(grep -cE '^t=[0-9]+\.[0-9]{9} seq=[0-9]+ heading=-?[0-9.]+deg ' <<<"$out")
    [ "$n" -eq 5 ] || { echo "$n of 5 heading lines: $out"; return 1; }
    echo "5 headings as user l3gd20d, first: $(head -n 1 <<<"$out")"
}

python_client() {
    local out
    out=$(as_l3gd20d env PYTHONPATH="$T/py" timeout 30 python3 "$CLIENT" --count 5 --json 2>"$OUT/python.err") ||
        { echo "python client failed: $(tail -n 5 "$OUT/python.err")"; return 1; }
    printf '%s\n' "$out" >"$OUT/python.txt"
    python3 - "$OUT/python.txt" <<'EOF' || return 1
import json, sys
rows = [json.loads(l) for l in open(sys.argv[1]) if l.strip()]
if len(rows) != 5:
    sys.exit(f"{len(rows)} of 5 JSON headings")
seqs = [r["sequence"] for r in rows]
if seqs != sorted(seqs) or len(set(seqs)) != 5:
    sys.exit(f"sequences not increasing: {seqs}")
print(f"5 headings as user l3gd20d (Python client, iceoryx2 Python package), sequences {seqs[0]}..{seqs[-1]}, last heading {rows[-1]['heading_rad']:.4f} rad")
EOF
}

security() {
    local out e
    out=$(systemd-analyze security --no-pager l3gd20d.service 2>&1) || { echo "systemd-analyze security failed: $out"; return 1; }
    printf '%s\n' "$out" >"$OUT/security.txt"
    e=$(sed -n 's/.*Overall exposure level for l3gd20d.service: \([0-9.]*\).*/\1/p' <<<"$out")
    [ -n "$e" ] || { echo "no exposure level in: $(tail -n 3 <<<"$out")"; return 1; }
    awk -v e="$e" 'BEGIN { exit !(e <= 2.0) }' || { echo "exposure $e > 2.0"; return 1; }
    echo "systemd-analyze security (live, systemd $(systemctl --version | awk 'NR==1{print $2}')): exposure $e"
}

reload_applies() {
    local pid c
    pid=$(prop MainPID)
    c=$(cursor)
    sed -i 's/^xy_bias_tau_s = 20.0$/xy_bias_tau_s = 30.0/' "$CONF"
    grep -q '^xy_bias_tau_s = 30.0$' "$CONF" || { echo "could not edit xy_bias_tau_s in $CONF"; return 1; }
    systemctl reload l3gd20d || { echo "systemctl reload failed: $(unit_state)"; return 1; }
    wait_for 10 log_has "$c" "pipeline reconfigured" ||
        { echo "no 'pipeline reconfigured' after reload: $(log_since "$c")"; return 1; }
    log_has "$c" "SIGHUP: applied pipeline.xy_bias_tau_s" ||
        { echo "reload log does not name pipeline.xy_bias_tau_s: $(log_since "$c")"; return 1; }
    is_active && [ "$(prop MainPID)" = "$pid" ] || { echo "not the same running process: $(unit_state), was $pid"; return 1; }
    echo "$(log_since "$c" | grep -F 'SIGHUP: applied'); same pid $pid"
}

reload_refuses_broken() {
    local pid c msg
    pid=$(prop MainPID)
    cp "$CONF" "$OUT/l3gd20d.toml.good"
    c=$(cursor)
    sed -i 's/^xy_bias_tau_s = 30.0$/xy_bias_tau_s = "thirty"/' "$CONF"
    local reloaded=0 refused=0
    systemctl reload l3gd20d && reloaded=1
    [ "$reloaded" -eq 1 ] && wait_for 10 log_has "$c" "keeping the running configuration" && refused=1
    # The good file back whatever happened: the later checks need it.
    cp "$OUT/l3gd20d.toml.good" "$CONF"
    [ "$reloaded" -eq 1 ] || { echo "systemctl reload failed: $(unit_state)"; return 1; }
    [ "$refused" -eq 1 ] || { echo "broken config not refused: $(log_since "$c")"; return 1; }
    msg=$(log_since "$c" | grep -F 'keeping the running configuration')
    grep -qF "$CONF" <<<"$msg" && grep -q 'xy_bias_tau_s' <<<"$msg" ||
        { echo "the error does not name the file and key: $msg"; return 1; }
    is_active && [ "$(prop MainPID)" = "$pid" ] || { echo "unit not running on: $(unit_state), was $pid"; return 1; }
    # The good file again: nothing to change means the running config is
    # still the one with xy_bias_tau_s = 30 (not the default, not the broken).
    c=$(cursor)
    systemctl reload l3gd20d
    wait_for 10 log_has "$c" "SIGHUP: nothing to change" ||
        { echo "after restoring the good file: $(log_since "$c")"; return 1; }
    echo "refused: '$msg'; still pid $pid; the good file again: 'nothing to change'"
}

watchdog() {
    local rc
    watchdog_stall
    rc=$?
    # The stall off again, whatever happened: the later checks need a daemon.
    if [ -f "$OUT/l3gd20d.toml.prestall" ]; then
        cp "$OUT/l3gd20d.toml.prestall" "$CONF"
        systemctl reset-failed l3gd20d 2>/dev/null
        systemctl restart l3gd20d || { echo "restart without the stall failed: $(unit_state)"; return 1; }
    fi
    return "$rc"
}

watchdog_stall() {
    local n0 pid0 c st
    wait_for 40 test -s "$STATE_FILE" || { echo "no state file $STATE_FILE after 40 s: $(ls -la "$STATE_DIR" 2>&1)"; return 1; }
    st=$(stat -c '%U:%G %a' "$STATE_FILE")
    cp "$STATE_FILE" "$OUT/state-before-stall.toml"
    cp "$CONF" "$OUT/l3gd20d.toml.prestall"
    printf '\n[device.mock_faults]\nstalls = [[15.0, 1e9]]\n' >>"$CONF"
    c=$(cursor)
    systemctl restart l3gd20d || { echo "restart with the stall failed: $(unit_state)"; return 1; }
    pid0=$(prop MainPID)
    # Automatic restarts since this manual one.
    n0=$(prop NRestarts)
    # 15 s to the stall, WatchdogSec=5s, RestartSec=2s.
    restarted() { [ "$(prop NRestarts)" -gt "$n0" ]; }
    wait_for 60 restarted ||
        { echo "no restart within 60 s: NRestarts $(prop NRestarts), $(unit_state)"; return 1; }
    wait_for 30 is_active || { echo "not running again after the watchdog restart: $(unit_state)"; return 1; }
    local log
    log=$(journalctl -u l3gd20d --after-cursor="$c" -o cat --no-pager)
    grep -q 'Watchdog timeout' <<<"$log" || { echo "no watchdog timeout in the journal: $log"; return 1; }
    grep -q 'SIGABRT' <<<"$log" || { echo "not killed with SIGABRT: $log"; return 1; }
    [ "$(prop MainPID)" != "$pid0" ] || { echo "same pid $pid0 after restart"; return 1; }
    # The restarted daemon read the table the killed one had saved.
    wait_for 10 log_has "$c" "bias table loaded" || { echo "the restarted daemon did not load the bias table: $log"; return 1; }
    [ -s "$STATE_FILE" ] && grep -q '^format = "l3gd20d-state"' "$STATE_FILE" ||
        { echo "state file gone or foreign after the kill: $(ls -la "$STATE_DIR")"; return 1; }
    local restarts
    restarts=$(prop NRestarts)
    echo "stalled at 15 s, $(grep -m1 -o 'Watchdog timeout[^!]*' <<<"$log"), killed with SIGABRT, NRestarts $n0 -> $restarts, running again; $STATE_FILE ($st) kept and loaded after the restart"
}

journal_clean() {
    local bad
    # Everything the unit logged so far, and systemd's lines about it.
    bad=$(journalctl -u l3gd20d -o cat --no-pager |
        grep -Ei 'EPERM|EACCES|permission denied|operation not permitted|os error (1|13)\b|status=2[0-9][0-9]/')
    [ -z "$bad" ] || { echo "denials in the journal: $bad"; return 1; }
    echo "no EPERM/EACCES/permission denied/operation not permitted in $(journalctl -u l3gd20d -o cat --no-pager | wc -l) journal lines of l3gd20d"
}

# mkdeb VERSION: the package again, with a higher version.
mkdeb() {
    local v=$1 d
    d=$(mktemp -d)
    dpkg-deb -R "$T/l3gd20d.deb" "$d/pkg" && sed -i "s/^Version: .*/Version: $v/" "$d/pkg/DEBIAN/control" &&
        dpkg-deb -b "$d/pkg" "$T/l3gd20d_$v.deb" >/dev/null && rm -rf "$d"
}

upgrade_running() {
    local v0 v1 pid0 pid1
    v0=$(dpkg-query -W -f '${Version}' l3gd20d)
    v1="$v0+boot1"
    dpkg --compare-versions "$v1" gt "$v0" || { echo "$v1 is not higher than $v0"; return 1; }
    mkdeb "$v1" || { echo "cannot build $v1"; return 1; }
    is_active || { echo "not running before the upgrade: $(unit_state)"; return 1; }
    pid0=$(prop MainPID)
    dpkg -i "$T/l3gd20d_$v1.deb" >"$OUT/dpkg-upgrade1.log" 2>&1 || { echo "dpkg -i $v1: $(tail -n 5 "$OUT/dpkg-upgrade1.log")"; return 1; }
    [ "$(dpkg-query -W -f '${Version}' l3gd20d)" = "$v1" ] || { echo "version after upgrade: $(dpkg-query -W -f '${Version}' l3gd20d)"; return 1; }
    wait_for 30 is_active || { echo "not running after the upgrade: $(unit_state)"; return 1; }
    pid1=$(prop MainPID)
    [ "$pid1" != "$pid0" ] || { echo "not restarted by the upgrade (pid $pid0)"; return 1; }
    [ "$(systemctl is-enabled l3gd20d)" = enabled ] || { echo "no longer enabled"; return 1; }
    grep -q '^bus = "mock"$' "$CONF" || { echo "the upgrade replaced the edited conffile"; return 1; }
    echo "$v0 -> $v1 while running: restarted (pid $pid0 -> $pid1), still enabled, edited conffile kept"
}

upgrade_disabled() {
    local v0 v2
    v0=$(dpkg-query -W -f '${Version}' l3gd20d)
    v2="${v0%+boot1}+boot2"
    dpkg --compare-versions "$v2" gt "$v0" || { echo "$v2 is not higher than $v0"; return 1; }
    mkdeb "$v2" || { echo "cannot build $v2"; return 1; }
    systemctl disable --now l3gd20d >/dev/null 2>&1 || { echo "disable --now failed"; return 1; }
    dpkg -i "$T/l3gd20d_$v2.deb" >"$OUT/dpkg-upgrade2.log" 2>&1 || { echo "dpkg -i $v2: $(tail -n 5 "$OUT/dpkg-upgrade2.log")"; return 1; }
    local en act
    en=$(systemctl is-enabled l3gd20d)
    act=$(systemctl is-active l3gd20d)
    [ "$en" = disabled ] && [ "$act" = inactive ] || { echo "after upgrading a disabled unit: $en, $act"; return 1; }
    echo "$v0 -> $v2 while disabled and stopped: still $en, $act"
}

# Before the reboot: the unit enabled (it must come up at boot), and a root
# `l3gd20d echo` that starts before it at boot (the cross-user case, as
# after any boot: /tmp is new, only tmpfiles.d has run).
prepare_reboot() {
    systemctl enable l3gd20d >/dev/null 2>&1 || { echo "systemctl enable failed"; return 1; }
    cat >/etc/systemd/system/l3gd20d-boot-root-echo.service <<EOF
[Unit]
Description=l3gd20d boot test: a root subscriber that starts before the daemon
Before=l3gd20d.service

[Service]
ExecStart=/usr/bin/l3gd20d echo
StandardOutput=file:$OUT/root-echo.txt
StandardError=file:$OUT/root-echo.err
# Started means it has tried to open the service once (it says it waits).
ExecStartPost=/bin/sh -c 'for i in \$(seq 100); do grep -q waiting $OUT/root-echo.err && exit 0; sleep 0.1; done; exit 1'

[Install]
WantedBy=multi-user.target
EOF
    systemctl enable l3gd20d-boot-root-echo.service >/dev/null 2>&1 || { echo "cannot enable the root echo unit"; return 1; }
    echo "l3gd20d enabled; a root l3gd20d echo ordered before it; rebooting"
}

boot_start() {
    # tmpfiles.d made iceoryx2's directories for l3gd20d at boot.
    local d st bad=""
    for d in /tmp/iceoryx2 /tmp/iceoryx2/nodes /tmp/iceoryx2/services; do
        st=$(stat -c '%U:%G %a' "$d" 2>&1)
        [ "$st" = "l3gd20d:l3gd20d 750" ] || bad+=" $d: $st;"
    done
    is_active || bad+=" the enabled unit is not running: $(unit_state); $(journalctl -b -u l3gd20d -o cat --no-pager | grep -v '^l3gd20d.service: ' | tail -n 3)"
    [ -z "$bad" ] || { echo "after boot:$bad"; return 1; }
    local n
    n=$(prop NRestarts)
    [ "$n" = 0 ] || { echo "came up only after $n restarts: $(journalctl -b -u l3gd20d -o cat --no-pager | grep -i error | head -n 3)"; return 1; }
    echo "after the reboot: /tmp/iceoryx2, nodes/, services/ l3gd20d:l3gd20d 750 (tmpfiles.d); the enabled unit came up at boot: $(unit_state), 0 restarts"
}

cross_user() {
    local rc
    cross_user_at_boot
    rc=$?
    systemctl stop l3gd20d-boot-root-echo.service
    return "$rc"
}

cross_user_at_boot() {
    local st
    st=$(systemctl show -p ActiveState --value l3gd20d-boot-root-echo.service)
    [ "$st" = active ] && grep -q waiting "$OUT/root-echo.err" ||
        { echo "the root echo did not run before the daemon: $st, $(cat "$OUT/root-echo.err" 2>&1)"; return 1; }
    is_active || { echo "a root echo started first at boot, and the daemon is not running: $(unit_state); it said: $(journalctl -b -u l3gd20d -o cat --no-pager | grep -v '^l3gd20d.service: ' | tail -n 3)"; return 1; }
    local order
    order=$(journalctl -b -o cat --no-pager | grep -E '^Started l3gd20d(-boot-root-echo)?\.service' | sed 's/ - .*//' | tr '\n' ' ')
    case "$order" in "Started l3gd20d-boot-root-echo.service Started l3gd20d.service"*) ;;
        *) echo "boot order: $order"; return 1 ;; esac
    local sub
    sub=$(as_l3gd20d timeout 20 l3gd20d echo --count 2 2>&1)
    [ "$(grep -c '^t=' <<<"$sub")" -eq 2 ] || { echo "an l3gd20d subscriber got: $sub"; return 1; }
    # The root echo gone, its files left behind: a restart still works.
    systemctl stop l3gd20d-boot-root-echo.service
    local c
    c=$(cursor)
    systemctl restart l3gd20d >/dev/null 2>&1 && is_active ||
        { echo "restart after the root echo ended failed: $(unit_state); $(log_since "$c" | tail -n 8)"; return 1; }
    local warned
    warned=$(journalctl -b -u l3gd20d -o cat --no-pager | grep -c 'Unable to establish connection')
    echo "root echo started first at boot ($order), then the daemon: running; an l3gd20d subscriber receives; the root echo got $(grep -c '^t=' "$OUT/root-echo.txt") headings (iceoryx2 warned $warned times that it cannot connect to it); restart after it ended: $(unit_state)"
}

purge() {
    local before
    is_active || systemctl start l3gd20d >/dev/null 2>&1
    before=$(unit_state)
    dpkg --purge l3gd20d >"$OUT/dpkg-purge.log" 2>&1 || { echo "dpkg --purge: $(tail -n 5 "$OUT/dpkg-purge.log")"; return 1; }
    local left=""
    for p in /var/lib/l3gd20d /etc/l3gd20d /usr/bin/l3gd20d /usr/lib/systemd/system/l3gd20d.service; do
        [ -e "$p" ] && left+=" $p"
    done
    [ -z "$left" ] || { echo "left after purge:$left"; return 1; }
    # No daemon left (a process named l3gd20d of user l3gd20d).
    local p running=""
    for p in $(grep -lx l3gd20d /proc/[0-9]*/comm 2>/dev/null); do
        p=${p%/comm}
        [ "$(stat -c %U "$p" 2>/dev/null)" = l3gd20d ] && running+=" ${p#/proc/}"
    done
    [ -z "$running" ] || { echo "l3gd20d still running: pid$running"; return 1; }
    echo "purged (before: $before): no l3gd20d process; state, config, binary and unit gone"
}

# --- in order; a step whose precondition failed is not pretended -------------------------
# Two boots: the first installs and exercises the package and reboots; the
# second checks what a boot does (tmpfiles.d, the enabled unit, a root
# subscriber started before the daemon) and purges. The check unit reboots
# when $OUT/rebooting exists, else powers off.

if [ ! -e "$OUT/second-boot" ]; then
    : >"$RES"
    if check install install_package; then
        if check configure configure && check start start_unit; then
            check status status_lines
            check echo echo_as_l3gd20d
            check python-client python_client
            check security security
            check reload reload_applies
            check reload-broken reload_refuses_broken
            check watchdog watchdog
            check journal journal_clean
            check upgrade-running upgrade_running
            check upgrade-disabled upgrade_disabled
        fi
        if check reboot prepare_reboot; then
            journalctl -u l3gd20d -o short-monotonic --no-pager >"$OUT/journal-l3gd20d-boot1.txt" 2>&1
            touch "$OUT/second-boot" "$OUT/rebooting"
            exit 0
        fi
        check purge purge
    fi
else
    rm -f "$OUT/rebooting"
    check boot-start boot_start
    check cross-user cross_user
    check purge purge
fi

journalctl -u l3gd20d -o short-monotonic --no-pager >"$OUT/journal-l3gd20d.txt" 2>&1
echo done >>"$RES"
