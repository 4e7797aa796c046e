#!/usr/bin/env bash
# Replays simulated recordings beyond the accuracy example's sweep (other
# units, other rates, turn rates past the full scale, rougher vibration) and
# prints, per run, the final and largest heading error, the coverage (share
# of the running samples with |error| <= 3 x heading_std_deg) and the
# DEGRADED share, as `l3gd20d evaluate` reports them. Runs covered below 99 %
# are marked `LOW`: the std did not hold there.
#
#   scripts/honesty-scan.sh [JOBS]     (default 2 parallel runs)
#
# A report, not a test: it exits 0 whatever it finds (timing-free, about a
# minute on 2 cores after the release build).
set -euo pipefail
cd "$(dirname "$0")/.."
jobs="${1:-2}"
cargo build --release --locked --quiet --bin l3gd20d
bin="$PWD/target/release/l3gd20d"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT

# name | profile | options (the unit and noise seeds are part of the name's line)
cases() {
    for u in 11 12 13; do
        for r in -1.5 0.6; do
            echo "seed-test u$u rect $r|seed-test|--unit-seed $u --seed 7 --rectification-dps $r"
            echo "seed-test u$u rect $r 760 Hz|seed-test|--unit-seed $u --seed 7 --rectification-dps $r --odr 760"
        done
        echo "room u$u offset -1.0|room|--unit-seed $u --seed 3 --minutes 15 --rectification-offset-dps -1.0"
        echo "room u$u rect 0.8 vibration 7|room|--unit-seed $u --seed 3 --minutes 15 --rectification-dps 0.8 --vibration 7"
        echo "room u$u 190 Hz 0.5 m/s|room|--unit-seed $u --seed 3 --minutes 15 --odr 190 --speed-mps 0.5"
    done
    for u in 21 22 33; do
        echo "seed-test u$u 300 deg/s (250 full scale)|seed-test|--unit-seed $u --seed 5 --turn-rate-dps 300"
        echo "seed-test u$u 500 deg/s (250 full scale)|seed-test|--unit-seed $u --seed 5 --turn-rate-dps 500"
        echo "seed-test u$u 800 deg/s (500 full scale)|seed-test|--unit-seed $u --seed 5 --fs 500 --turn-rate-dps 800"
        echo "room u$u 400 deg/s turns|room|--unit-seed $u --seed 5 --minutes 15 --turn-rate-dps 400"
        echo "seed-test u$u moving start|seed-test|--unit-seed $u --seed 5 --moving-start"
        echo "seed-test u$u warm-up 12 degC|seed-test|--unit-seed $u --seed 5 --warmup-degc 12 --warmup-tau-s 200"
        echo "seed-test u$u z noise 0.2|seed-test|--unit-seed $u --seed 5 --vibration-z-noise 0.2"
    done
    # A robot whose motors rock the sensor little (a turntable's level)
    # with a bias in motion while they run.
    for u in 11 12; do
        for v in 0.3 0.5; do
            echo "seed-test u$u vibration $v offset 0.8|seed-test|--unit-seed $u --seed 4 --vibration $v --rectification-offset-dps 0.8"
        done
    done
    for u in 41 44 46; do
        for v in 8 10; do
            echo "seed-test u$u vibration $v|seed-test|--unit-seed $u --seed 9 --vibration $v"
            echo "room u$u vibration $v|room|--unit-seed $u --seed 9 --minutes 20 --vibration $v"
        done
    done
}

run_one() {
    local line="$1" bin="$2" work="$3"
    local name profile opts f out
    IFS='|' read -r name profile opts <<<"$line"
    f="$work/$(echo "$name" | tr -c 'A-Za-z0-9' '_').csv"
    # shellcheck disable=SC2086 # the options are words
    if ! "$bin" simulate "$profile" $opts -o "$f" >/dev/null 2>"$f.err"; then
        echo "| $name | simulate failed: $(tail -1 "$f.err") | | | | |"
        return
    fi
    out="$("$bin" evaluate "$f" 2>&1)"
    rm -f "$f"
    local fin max cov deg mark=""
    fin="$(awk '/^final_error_deg/{printf "%.2f", $2}' <<<"$out")"
    max="$(awk '/^max_abs_error_deg/{printf "%.2f", $2}' <<<"$out")"
    cov="$(grep -o 'coverage [0-9.]* %' <<<"$out" | awk '{print $2}')"
    deg="$(grep -o 'samples, [0-9.]* % degraded' <<<"$out" | awk '{print $2}')"
    if awk -v c="$cov" 'BEGIN { exit !(c < 99) }'; then
        mark="LOW"
    fi
    echo "| $name | $fin | $max | $cov | $deg | $mark |"
}
export -f run_one

echo "| run | final error deg | largest error deg | coverage % | DEGRADED % | |"
echo "|---|---|---|---|---|---|"
cases | xargs -P "$jobs" -I{} bash -c 'run_one "$1" "$2" "$3"' _ {} "$bin" "$work" | sort
