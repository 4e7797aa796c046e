#!/usr/bin/env bash
# Runs every ```sh block of README.md, so that the README cannot drift from
# the tools (tests/readme.rs runs this under `cargo test`).
#
# Each block runs in a fresh `bash -e -o pipefail` in one scratch directory
# (blocks see the files earlier blocks left, as a reader following the
# README would), with the `l3gd20d` under test first on PATH
# ($L3GD20D_BIN, else target/debug/l3gd20d). `run` and `echo` get a private
# --service-prefix, so that a daemon already running on this machine (or
# another test) is neither disturbed nor heard. `../shared` is the one
# next to the repository, when there is one.
#
# One line (a whole HTML comment) right before a block's opening fence may
# say how to run it:
#   <!-- readme-test: skip REASON -->   not run (hardware, root, systemd,
#                                        the suite itself); reported by name
#   <!-- readme-test: timeout S -->     a command that runs until Ctrl-C:
#                                        SIGINT after S seconds, and it must
#                                        then exit 0
#   <!-- readme-test: daemon -->        needs a daemon: one runs on the mock
#                                        device (same private prefix) while
#                                        the block runs
# A block that uses ../shared/data/real is skipped when that is missing.
# Prints one line per block (ran / skipped, with the reason) and exits 1
# when any block failed, after showing its output.
set -euo pipefail
repo="$(cd "$(dirname "$0")/.." && pwd)"
readme="${1:-$repo/README.md}"
bin="${L3GD20D_BIN:-$repo/target/debug/l3gd20d}"
[ -x "$bin" ] || { echo "readme-test: $bin: not built (cargo build, or set L3GD20D_BIN)" >&2; exit 2; }

scratch="$(mktemp -d "${TMPDIR:-/tmp}/l3gd20d-readme.XXXXXX")"
daemon_pid=""
cleanup() {
    if [ -n "$daemon_pid" ]; then kill -INT "$daemon_pid" 2>/dev/null || true; wait "$daemon_pid" 2>/dev/null || true; fi
    rm -rf "$scratch"
}
trap cleanup EXIT
mkdir -p "$scratch/bin" "$scratch/clone"
ln -s "$bin" "$scratch/bin/l3gd20d"
[ -d "$repo/../shared" ] && ln -s "$(cd "$repo/../shared" && pwd)" "$scratch/shared"
prefix="l3gd20d-readme-$$"

# The wrapper every block sees as `l3gd20d`: the private prefix for the
# commands that publish or subscribe.
cat >"$scratch/prelude.sh" <<EOF
l3gd20d() {
    case "\${1:-}" in
        run|echo) local c="\$1"; shift; command l3gd20d "\$c" --service-prefix "$prefix" "\$@" ;;
        *) command l3gd20d "\$@" ;;
    esac
}
export PATH="$scratch/bin:\$PATH"
cd "$scratch/clone"
EOF

start_daemon() {
    [ -n "$daemon_pid" ] && kill -0 "$daemon_pid" 2>/dev/null && return 0
    "$bin" run --mock --service-prefix "$prefix" --duration 120 >"$scratch/daemon.log" 2>&1 &
    daemon_pid=$!
}

# Split the README into blocks: block_N.sh with its line and mode.
awk -v dir="$scratch" '
    /^[ \t]*<!-- readme-test:/ { mode = $0; sub(/^[ \t]*<!-- readme-test:[ \t]*/, "", mode); sub(/[ \t]*-->.*$/, "", mode); pending = NR; next }
    /^[ \t]*```sh[ \t]*$/ {
        n++; inblock = 1
        file = dir "/block_" n ".sh"
        printf "" > file
        m = (pending == NR - 1) ? mode : "run"
        print n "\t" NR "\t" m >> (dir "/index")
        next
    }
    inblock && /^[ \t]*```[ \t]*$/ { inblock = 0; close(file); next }
    inblock { line = $0; sub(/^   /, "", line); print line >> file }
' "$readme"

ran=0 skipped=0 failed=0
while IFS=$'\t' read -r n line mode; do
    block="$scratch/block_$n.sh"
    first="$(grep -v '^[[:space:]]*#' "$block" | head -n1 | sed 's/[[:space:]]\{2,\}#.*$//' | cut -c1-70)"
    name="$(basename "$readme"):$line ($first)"
    case "$mode" in
        skip*)
            echo "readme-test: skipped: $name: ${mode#skip }"
            skipped=$((skipped + 1))
            continue
            ;;
    esac
    if grep -q '\.\./shared/data/real' "$block" && [ ! -d "$scratch/shared/data/real" ]; then
        echo "readme-test: skipped: $name: no ../shared/data/real next to the repository"
        skipped=$((skipped + 1))
        continue
    fi
    [ "$mode" = daemon ] && start_daemon
    t0=$(date +%s.%N)
    set +e
    case "$mode" in
        timeout*)
            secs="${mode#timeout }"
            timeout --preserve-status -s INT "$secs" \
                bash -e -o pipefail -c "source '$scratch/prelude.sh'; source '$block'" >"$scratch/out_$n" 2>&1
            ;;
        *)
            timeout 300 bash -e -o pipefail -c "source '$scratch/prelude.sh'; source '$block'" >"$scratch/out_$n" 2>&1
            ;;
    esac
    rc=$?
    set -e
    secs_taken=$(awk -v a="$t0" -v b="$(date +%s.%N)" 'BEGIN { printf "%.1f", b - a }')
    if [ "$rc" -eq 0 ]; then
        echo "readme-test: ok: $name (${secs_taken} s)"
        ran=$((ran + 1))
    else
        echo "readme-test: FAILED (exit $rc): $name (${secs_taken} s); the block:"
        sed 's/^/    /' "$block"
        echo "  its output:"
        tail -n 40 "$scratch/out_$n" | sed 's/^/    /'
        failed=$((failed + 1))
    fi
done <"$scratch/index"

echo "readme-test: $ran blocks ran, $skipped skipped, $failed failed"
[ "$failed" -eq 0 ]
