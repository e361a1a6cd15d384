#!/usr/bin/env bash
# Load test of one server on loopback, bounded in count and time:
#   while 2 jobs run, 50 clients poll job status (every 100 ms each) and 20
#   follow force streams for DURATION seconds (default 60), after an unloaded
#   window of the same length with the same 2 jobs (the throughput baseline).
# Prints the client's JSON report (status p50/p99, errors, particle-steps/s
# loaded vs unloaded, the server's CPU cores in use per window, in all and in
# its HTTP threads) and the load client's own CPU time.
#   DURATION=60 POLLERS=50 STREAMERS=20 ./scripts/load.sh
set -euo pipefail
cd "$(dirname "$0")/.."
DURATION=${DURATION:-60}
POLLERS=${POLLERS:-50}
STREAMERS=${STREAMERS:-20}
OUT=${OUT:-target/load}
# BIN=target/debug uses binaries built already (e.g. by the tests) instead of a release build.
BIN=${BIN:-target/release}
if [ "$BIN" = target/release ]; then cargo build --release -q -p rockcut-server -p rockcut; fi
rm -rf "$OUT"
mkdir -p "$OUT"
# The tiny scenario, long enough to outlast a window (each phase cancels its jobs).
python3 - "$OUT/scenario.json" <<'PY'
import json, sys
s = json.load(open("scenarios/tiny-cut.json"))
s["name"] = "load test"
s["run"]["duration_s"] = 5.0
# Slower than the example (2 m/s) so that the tool is still in the block when a window ends
# (at 0.5 m/s it reaches the fixed far end within a window and the run fails its energy check).
s["scene"]["tools"][0]["velocity_m_s"] = [0.2, 0.0, 0.0]
s["run"]["snapshot_interval_s"] = 0.0
json.dump(s, open(sys.argv[1], "w"))
PY
"$BIN"/rockcut-server serve --auth off --bind 127.0.0.1:0 --data "$OUT/data" --max-streams-per-user 64 \
    --jobs 2 --threads-per-job 1 --max-jobs-per-user 4 >"$OUT/server.out" 2>"$OUT/server.log" &
PID=$!
trap 'kill $PID 2>/dev/null || true' EXIT
URL=""
for _ in $(seq 1 100); do
    URL=$(grep -o 'http://[0-9.:]*' "$OUT/server.out" | head -n1 || true)
    [ -n "$URL" ] && break
    sleep 0.1
done
[ -n "$URL" ] || { echo "the server did not start" >&2; cat "$OUT/server.log" >&2; exit 1; }

TIMEFORMAT='{"load_client_wall_s": %R, "load_client_user_s": %U, "load_client_sys_s": %S}'
{ time "$BIN"/rockcut --server "$URL" load "$OUT/scenario.json" \
    --pollers "$POLLERS" --streamers "$STREAMERS" --duration-s "$DURATION" \
    --server-pid "$PID" >"$OUT/report.json"; } 2>"$OUT/client-time.json"
cat "$OUT/report.json"
tail -n1 "$OUT/client-time.json"
