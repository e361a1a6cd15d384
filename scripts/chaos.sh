#!/usr/bin/env bash
# Crash anywhere: 3 jobs of small scenes in flight on a 2-worker server, 20
# `kill -9` of the server at random moments, a restart after each. A random
# kill rarely lands in the short windows, so every 4th restart instead has the
# server abort itself after finishing step 1, 2 or 3 of a job
# (ROCKCUT_CRASH_AT_FINISH_STEP), and every 4th + 2 in the middle of its K-th
# checkpoint, K random in 1..6 (ROCKCUT_CRASH_AT_CHECKPOINT); then every job must end `succeeded` exactly once, with
# forces.csv byte-identical to an uninterrupted `rockcut-server run` and its
# MCAP holding as many snapshots. Loopback only, bounded (a few minutes).
#
#   scripts/chaos.sh [KILLS] [SEED]     (needs curl, jq, python3 with `mcap`)
#
# The server runs with --max-job-crashes 1000: these kills are deliberate, and
# the poison-job guard (2 by default) would rightly fail a job killed twice
# before its first checkpoint. Last line: the counts.
set -euo pipefail
cd "$(dirname "$0")/.."
KILLS=${1:-20}
RANDOM=${2:-13}
BIN=${ROCKCUT_SERVER:-target/debug/rockcut-server}
[ -x "$BIN" ] || cargo build -q -p rockcut-server
WORK=$(mktemp -d /tmp/rockcut-chaos.XXXXXX)
DATA=$WORK/data
LOG=$WORK/server.log
PID=
cleanup() { [ -n "$PID" ] && kill -9 "$PID" 2>/dev/null; wait 2>/dev/null || true; }
trap cleanup EXIT

# Three small variants of the tiny cut (durations and seeds differ).
for k in 0 1 2; do
  jq --argjson k $k '.name = "chaos \($k)" | .seed = 7 + $k
      | .run.duration_s = [0.003, 0.0035, 0.004][$k]' \
    scenarios/tiny-cut.json > "$WORK/s$k.json"
  "$BIN" run --quiet --threads 1 --out "$WORK/ref$k" "$WORK/s$k.json"
done

snapshots() { python3 tests/check_mcap.py "$1" | jq '.topics["/particles"] // 0'; }

start() { # start [ENV=VALUE]: the server in the background, URL set once it listens
  : > "$WORK/out"
  env ${1:-} "$BIN" serve --bind 127.0.0.1:0 --data "$DATA" --auth off --jobs 2 \
    --threads-per-job 1 --checkpoint-every-samples 5 --max-job-crashes 1000 \
    > "$WORK/out" 2>> "$LOG" &
  PID=$!
  for _ in $(seq 200); do
    URL=$(grep -o 'http://[0-9.:]*' "$WORK/out" || true)
    [ -n "$URL" ] && return 0
    sleep 0.05
  done
  echo "chaos: the server did not start" >&2; exit 1
}

# What the jobs are doing now: one word per job (queued, building, running, or the final state).
phase() {
  curl -s -m 2 "$URL/v1/jobs" | jq -r '.jobs[] |
    if .state == "running" then (if .progress.step == (.resumed_from_step // 0) then "building" else "running" end)
    else .state end' 2>/dev/null | sort | uniq -c | awk '{printf "%s%s=%s", (NR>1?",":""), $2, $1}' || true
}

start
IDS=()
for k in 0 1 2; do
  IDS+=("$(curl -s -m 5 -X POST --data-binary @"$WORK/s$k.json" "$URL/v1/jobs" | jq -r .id)")
done
declare -A SEEN
for i in $(seq "$KILLS"); do
  if (( i % 4 == 0 )); then
    step=$(( (i / 4 - 1) % 3 + 1 ))
    kill -9 "$PID" 2>/dev/null || true; wait "$PID" 2>/dev/null || true
    start "ROCKCUT_CRASH_AT_FINISH_STEP=$step"
    # It aborts itself when a job finishes; else (no job left to finish) kill it.
    for _ in $(seq 60); do kill -0 "$PID" 2>/dev/null || break; sleep 0.1; done
    if kill -0 "$PID" 2>/dev/null; then what="no-finish"; else what="finishing-$step"; fi
  elif (( i % 4 == 2 )); then
    kill -9 "$PID" 2>/dev/null || true; wait "$PID" 2>/dev/null || true
    start "ROCKCUT_CRASH_AT_CHECKPOINT=$(( RANDOM % 6 + 1 ))"
    for _ in $(seq 60); do kill -0 "$PID" 2>/dev/null || break; sleep 0.1; done
    if kill -0 "$PID" 2>/dev/null; then what="no-checkpoint"; else what="checkpointing"; fi
  else
    sleep "0.$(( RANDOM % 9 + 1 ))$(( RANDOM % 10 ))"
    what="$(phase)"
  fi
  kill -9 "$PID" 2>/dev/null || true; wait "$PID" 2>/dev/null || true
  SEEN[$what]=$(( ${SEEN[$what]:-0} + 1 ))
  echo "kill $i: $what" >&2
  if (( i < KILLS )); then start; fi
done

start
for id in "${IDS[@]}"; do
  for _ in $(seq 600); do
    st=$(curl -s -m 2 "$URL/v1/jobs/$id" | jq -r .state)
    case $st in succeeded|failed|cancelled) break ;; esac
    sleep 0.5
  done
done

lost=0 twice=0 same_forces=0 same_snaps=0
for k in 0 1 2; do
  id=${IDS[$k]}
  st=$(curl -s -m 2 "$URL/v1/jobs/$id" | jq -r .state)
  [ "$st" = succeeded ] || { lost=$((lost + 1)); echo "job $id: $st" >&2; continue; }
  n=$(grep -c "job $id succeeded" "$LOG" || true)
  (( n == 1 )) || { twice=$((twice + 1)); echo "job $id: succeeded $n times" >&2; }
  dir=$DATA/jobs/$id
  cmp -s "$dir/forces.csv" "$WORK/ref$k/forces.csv" && same_forces=$((same_forces + 1))
  a=$(snapshots "$dir/snapshots.mcap"); b=$(snapshots "$WORK/ref$k/snapshots.mcap")
  [ "$a" = "$b" ] && same_snaps=$((same_snaps + 1)) || echo "job $id: $a snapshots, want $b" >&2
done
phases=$(for p in "${!SEEN[@]}"; do echo "$p:${SEEN[$p]}"; done | sort | paste -sd' ')
echo "chaos: phases at the kills: $phases" >&2
rm -rf "$WORK"
echo "chaos: kills=$KILLS jobs=3 lost=$lost run_twice=$twice forces_identical=$same_forces/3 snapshots_equal=$same_snaps/3"
