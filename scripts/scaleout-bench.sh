#!/usr/bin/env bash
# Throughput of worker nodes on a shared PostgreSQL store: the same batch of
# single-thread jobs with 1 worker, then with 2 (fresh database and data
# directory each time, one API node with --jobs 0), wall time from the first
# submission to the last job's end (its `finished_s` in the store, so the
# script's own polling, every 0.5 s, neither rounds it up nor takes CPU
# from the workers). Prints both times, the ratio (2 workers / 1 worker;
# ideal 0.5 on 2 free cores), the machine's load, and per batch where time
# went besides running: submit -> claim of the jobs claimed at once, the
# end of one job -> the next claim (jobs that waited for a worker), and each
# job's run time (claim -> end).
#
#   scripts/scaleout-bench.sh [JOBS] [DURATION_S]     (defaults 6, 0.004)
#
# Needs a built server (cargo build -p rockcut-server; ROCKCUT_SERVER_BIN to
# use another), PostgreSQL (tests/pg.sh starts a throw-away cluster), curl, jq.
set -euo pipefail
cd "$(dirname "$0")/.."
JOBS=${1:-6}
DURATION_S=${2:-0.004}
BIN=${ROCKCUT_SERVER_BIN:-target/debug/rockcut-server}
[ -x "$BIN" ] || { echo "no $BIN: cargo build -p rockcut-server" >&2; exit 1; }

eval "$(sh tests/pg.sh start)"
WORK=$(mktemp -d)
cleanup() {
    sh tests/pg.sh stop
    rm -rf "$WORK"
}
trap cleanup EXIT

jq ".run.duration_s = $DURATION_S" scenarios/tiny-cut.json >"$WORK/scenario.json"

stop_nodes() {
    for p in "${PIDS[@]}"; do kill -9 "$p" 2>/dev/null || true; done
}

# batch WORKERS: seconds from the first POST to the last job's end. Runs
# in a subshell ($(batch N)), so it stops the nodes it started itself: at
# its end, and by its own EXIT trap when it fails (a trap of the script
# would not see PIDS filled in here; and bash may exec the last command of
# the subshell, skipping the trap, hence the explicit stop).
batch() {
    local n=$1 db="bench_$1" data="$WORK/data-$1" took
    PIDS=()
    trap stop_nodes EXIT
    psql -q "$ROCKCUT_TEST_PG_URL" -c "CREATE DATABASE $db" >/dev/null
    local store="${ROCKCUT_TEST_PG_URL%/*}/$db"
    mkdir -p "$data"
    "$BIN" serve --store "$store" --data "$data" --jobs 0 --auth off --bind 127.0.0.1:0 \
        >"$WORK/api-$n.out" 2>"$WORK/api-$n.log" &
    PIDS+=($!)
    local url=""
    for _ in $(seq 200); do
        url=$(grep -o 'http://[0-9.:]*' "$WORK/api-$n.out" || true)
        [ -n "$url" ] && break
        sleep 0.1
    done
    [ -n "$url" ] || { cat "$WORK/api-$n.log" >&2; exit 1; }
    for k in $(seq "$n"); do
        "$BIN" worker --store "$store" --data "$data" --node-name "w$k" --jobs 1 \
            --threads-per-job 1 >/dev/null 2>"$WORK/w$n-$k.log" &
        PIDS+=($!)
    done
    sleep 1 # the workers connect
    local t0 ids=() id
    t0=$(date +%s.%N)
    for _ in $(seq "$JOBS"); do
        id=$(curl -sf -X POST --data-binary @"$WORK/scenario.json" "$url/v1/jobs" | jq -r .id)
        ids+=("$id")
    done
    for id in "${ids[@]}"; do
        while :; do
            state=$(curl -sf "$url/v1/jobs/$id" | jq -r .state)
            case $state in
            succeeded) break ;;
            failed | cancelled) echo "job $id $state" >&2; exit 1 ;;
            esac
            sleep 0.5
        done
    done
    latencies "$store" "$n" >&2
    took=$(psql -qtA "$store" -c "SELECT MAX(finished_s) - $t0 FROM jobs")
    stop_nodes
    echo "$took"
}

# Where a batch's time went, from the store's times (Unix s): min / mean /
# max of each latency, in ms.
latencies() {
    psql -qtA -F' ' "$1" <<SQL | awk -v n="$2" '
        { printf "%d worker(s) %-26s n=%d min %6.0f  mean %6.0f  max %6.0f ms\n", n, $1, $2, $3, $4, $5 }'
WITH j AS (
    SELECT created_s, started_s, finished_s,
           (SELECT MAX(i.finished_s) FROM jobs i WHERE i.finished_s <= j.started_s) AS freed_s
    FROM jobs j),
l AS (
    SELECT 'submit->claim(free-worker)' AS what, started_s - created_s AS s FROM j
        WHERE freed_s IS NULL OR freed_s < created_s
    UNION ALL
    SELECT 'job-end->next-claim', started_s - freed_s FROM j WHERE freed_s >= created_s
    UNION ALL
    SELECT 'claim->end(run)', finished_s - started_s FROM j)
SELECT what, COUNT(*), 1000 * MIN(s), 1000 * AVG(s), 1000 * MAX(s) FROM l GROUP BY what ORDER BY what;
SQL
}

load_before=$(cut -d' ' -f1-3 /proc/loadavg)
one=$(batch 1)
two=$(batch 2)
load_after=$(cut -d' ' -f1-3 /proc/loadavg)
printf 'jobs %s of %s s simulated (tiny-cut, 1 thread each), %s cores\n' "$JOBS" "$DURATION_S" "$(nproc)"
printf '1 worker:  %.2f s\n2 workers: %.2f s\n' "$one" "$two"
printf 'ratio 2/1: %.3f (target <= 0.55)\n' "$(awk -v a="$two" -v b="$one" 'BEGIN { print a / b }')"
printf 'load average before: %s, after: %s\n' "$load_before" "$load_after"
