#!/bin/bash
# The pipeline's latency at 1 kHz for 30 s: (a) no bridge, (b) a bridge whose remote Zenoh
# subscriber is stopped (SIGSTOP), (c) the bridge itself stopped (SIGSTOP).
set -u
B=/work/tgt/zenoh/release; export IOX2_LOG_LEVEL=Error; cd /work/wt/zenoh
R="--rate-hz 1000 --seconds 30"
uptime
$B/sinscal latency $R --pipeline zlat-a-$$ --json /tmp/zbench/a.json > /tmp/zbench/a.txt; head -1 /tmp/zbench/a.txt
PORT=17941
$B/sinscal-bridge --pipeline zlat-b-$$ --zenoh-listen tcp/127.0.0.1:$PORT 2>/tmp/zbench/bridge-b.txt & BR=$!
sleep 0.5
$B/sinscal monitor --plain --pipeline zlat-b-$$ --zenoh tcp/127.0.0.1:$PORT > /tmp/zbench/mon-b.txt & MON=$!
sleep 1; kill -STOP $MON
uptime
$B/sinscal latency $R --pipeline zlat-b-$$ --json /tmp/zbench/b.json > /tmp/zbench/b.txt; head -1 /tmp/zbench/b.txt
kill -CONT $MON; kill $MON; kill $BR; wait $MON $BR 2>/dev/null
$B/sinscal-bridge --pipeline zlat-c-$$ --zenoh-listen tcp/127.0.0.1:$((PORT+1)) 2>/tmp/zbench/bridge-c.txt & BR=$!
( sleep 3; kill -STOP $BR ) &
uptime
$B/sinscal latency $R --pipeline zlat-c-$$ --json /tmp/zbench/c.json > /tmp/zbench/c.txt; head -1 /tmp/zbench/c.txt
kill -CONT $BR; kill $BR; wait $BR 2>/dev/null
uptime
