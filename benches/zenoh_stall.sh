#!/bin/bash
# The pipeline's latency at 1 kHz for $SECONDS_RUN s (default 30): (a) no bridge; (b) a bridge
# putting every live sample again at $HZ Hz (default 2000: about 4 MB/s, sealed) to a remote
# monitor that is SIGSTOPped 1 s in, so its TCP buffers and Zenoh's queues fill within seconds
# and congestion control Drop must discard; (c) the bridge itself SIGSTOPped 3 s in.
# The bridge says at the end how many puts it made and how long the longest took (with Drop it
# never waits for the stalled remote); the monitor, resumed at the end, says how many it got.
#   benches/zenoh_stall.sh [SECONDS_RUN]      (release binaries in $CARGO_TARGET_DIR or target/)
set -u
SECONDS_RUN=${1:-30}
HZ=${HZ:-2000}
B=${CARGO_TARGET_DIR:-$(dirname "$0")/../target}/release
OUT=${OUT:-/tmp/zenoh_stall-$$}
mkdir -p "$OUT"; cd "$(dirname "$0")/.."
export IOX2_LOG_LEVEL=Error
R="--rate-hz 1000 --seconds $SECONDS_RUN --config config/short.toml"
PORT=$((17000 + $$ % 1000))
KEY="$OUT/bridge.key"
[ -e "$KEY" ] || $B/sinscal zenoh-key new "$KEY" 2> /dev/null
summary() { python3 -c "
import json,sys; r=json.load(open('$1')); l=r['latency_ns']
print('  late', r['late_samples'], 'of', r['samples'], ' '.join('%s p50/p99/max %.1f/%.1f/%.1f us' % (k, l[k]['p50']/1e3, l[k]['p99']/1e3, l[k]['max']/1e3) for k in ('end_to_end','stage:estimator','baseline_hop')))"; }
echo "(a) no bridge; load $(cut -d' ' -f1 /proc/loadavg)"
$B/sinscal latency $R --pipeline zlat-a-$$ --json "$OUT/a.json" > "$OUT/a.txt"; summary "$OUT/a.json"
echo "(b) remote monitor SIGSTOPped, bridge republishing at $HZ Hz; load $(cut -d' ' -f1 /proc/loadavg)"
$B/sinscal-bridge --pipeline zlat-b-$$ --zenoh-key "$KEY" --zenoh-listen tcp/127.0.0.1:$PORT --once --republish-hz "$HZ" 2> "$OUT/bridge-b.txt" & BR=$!
sleep 0.5
$B/sinscal monitor --plain --pipeline zlat-b-$$ --zenoh tcp/127.0.0.1:$PORT --zenoh-key "$KEY" > "$OUT/mon-b.txt" 2>&1 & MON=$!
( sleep 1; kill -STOP $MON ) &
( sleep $((SECONDS_RUN - 2)); ss -tn 2>/dev/null | grep ":$PORT" > "$OUT/ss-b.txt" ) &
$B/sinscal latency $R --pipeline zlat-b-$$ --json "$OUT/b.json" > "$OUT/b.txt"; summary "$OUT/b.json"
wait $BR; tail -1 "$OUT/bridge-b.txt"
echo "  monitor while stopped: $(grep -c . "$OUT/mon-b.txt") lines; 2 s before the end, loopback TCP queues (bytes): $(awk '{print "Recv-Q " $2 " Send-Q " $3}' "$OUT/ss-b.txt" | tr '\n' ';')"
kill -CONT $MON; sleep 2; kill $MON 2>/dev/null; wait $MON 2>/dev/null
echo "  monitor after resuming: $(grep -c . "$OUT/mon-b.txt") lines"
echo "(c) bridge SIGSTOPped 3 s in; load $(cut -d' ' -f1 /proc/loadavg)"
$B/sinscal-bridge --pipeline zlat-c-$$ --zenoh-key "$KEY" --zenoh-listen tcp/127.0.0.1:$((PORT+1)) 2> "$OUT/bridge-c.txt" & BR=$!
( sleep 3; kill -STOP $BR ) &
$B/sinscal latency $R --pipeline zlat-c-$$ --json "$OUT/c.json" > "$OUT/c.txt"; summary "$OUT/c.json"
kill -CONT $BR; kill $BR; wait $BR 2>/dev/null
echo "(files in $OUT)"
