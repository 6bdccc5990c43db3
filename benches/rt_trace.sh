#!/bin/bash
# Ties every late sample of a paced --rt run to its cause: `sinscal latency --rt --trace` (each
# late sample's stamps) under `perf record -a` of the scheduler and interrupt tracepoints (on
# CLOCK_MONOTONIC, the stamps' clock) while benches/rt_trace.py samples each CPU's steal counter
# every ~1 ms; then benches/rt_trace.py prints the late samples by cause, and the 10 worst.
#
#   benches/rt_trace.sh [SECONDS] [extra sinscal latency options, e.g. --cpu-affinity 1,1,0,0]
#
# Needs root (or perf_event_paranoid <= -1 and CAP_SYS_NICE) and perf. Binaries from
# $CARGO_TARGET_DIR/release (default target/release); output in $OUT (default
# /tmp/rt_trace-<pid>): late.tsv, perf.data, sched.txt, steal.txt, latency.txt, report.txt.
set -eu
SECONDS_RUN=${1:-20}
shift || true
RATE=${RATE:-1000}
B=${CARGO_TARGET_DIR:-$(dirname "$0")/../target}/release
OUT=${OUT:-/tmp/rt_trace-$$}
HERE=$(cd "$(dirname "$0")" && pwd)
mkdir -p "$OUT"
export IOX2_LOG_LEVEL=${IOX2_LOG_LEVEL:-Error}
cd "$HERE/.."
echo "kernel: $(uname -r); preemption: $(cat /sys/kernel/debug/sched/preempt 2>/dev/null || (zcat /proc/config.gz 2>/dev/null | grep -E '^CONFIG_PREEMPT(_NONE|_VOLUNTARY)?=y' | tr '\n' ' ') || echo unknown)"
echo "load before: $(cut -d' ' -f1-3 /proc/loadavg)"
python3 "$HERE/rt_trace.py" steal "$OUT/steal.txt" & STEAL=$!
trap 'kill $STEAL 2>/dev/null || true' EXIT
perf record -q -k CLOCK_MONOTONIC -a -o "$OUT/perf.data" \
  -e sched:sched_switch -e sched:sched_wakeup -e sched:sched_waking -e sched:sched_migrate_task \
  -e irq:irq_handler_entry -e irq:irq_handler_exit -e irq:softirq_entry -e irq:softirq_exit -- \
  "$B/sinscal" latency --rate-hz "$RATE" --seconds "$SECONDS_RUN" --config config/short.toml --rt \
  --pipeline "rt-trace-$$" --trace "$OUT/late.tsv" --json "$OUT/latency.json" "$@" > "$OUT/latency.txt"
kill $STEAL; wait $STEAL 2>/dev/null || true
head -1 "$OUT/latency.txt"
perf script -i "$OUT/perf.data" -F tid,cpu,time,event,trace --ns > "$OUT/sched.txt" 2>/dev/null
THRESHOLD_US=$(python3 -c "print(1e6 / $RATE)")
python3 "$HERE/rt_trace.py" analyze "$OUT/late.tsv" "$OUT/sched.txt" "$OUT/steal.txt" --threshold-us "$THRESHOLD_US" | tee "$OUT/report.txt"
echo "(files in $OUT)"
