#!/usr/bin/env python3
"""Ties each late sample of a `sinscal latency --trace` run to its cause (benches/rt_trace.sh).

Two subcommands:

  rt_trace.py steal OUT            sample every CPU's steal counter (/proc/stat) about every
                                   1 ms until killed; OUT: `t_ns steal_cpu0 steal_cpu1 ...`
                                   (CLOCK_MONOTONIC ns, steal in USER_HZ ticks)
  rt_trace.py analyze LATE.tsv SCHED.txt STEAL.txt [--threshold-us T]
                                   LATE.tsv: `sinscal latency --trace`; SCHED.txt: `perf script`
                                   of a `perf record -k CLOCK_MONOTONIC -a` with the sched and irq
                                   tracepoints (one clock: the stamps are CLOCK_MONOTONIC too)

For every late sample the analysis finds the longest of its six intervals (three hops, each a
wake-up of the receiving stage, and three stages' own work), splits it into the phases the
scheduler trace shows for the task responsible (the sender before it notified; the receiver
woken but waiting for its CPU; the task running), takes the longest phase, and says what held
the CPU in it: another stage, the baseline hop, a kernel thread, an interrupt, another process,
or nothing (the guest CPU idle with a runnable task woken onto it, or the task "running" far
longer than its work: the vCPU itself was not running, i.e. the host preempted it).
"""

import bisect
import os
import re
import sys
import time
from collections import Counter, defaultdict

ROLE_OF_COMM = {
    "sinscal-imu-sim": "imu",
    "sinscal-replay": "imu",
    "sinscal-compens": "compensator",
    "sinscal-navigat": "navigator",
    "sinscal-estimat": "estimator",
    "sinscal-baselin": "baseline",
    "sinscal-record": "record",
}
STAGES = ["imu", "compensator", "navigator", "estimator"]
# A stage's own work per sample is tens of us (BENCHMARKS.md): a stage "running" much longer
# than this in the guest's view while the guest saw nothing else run lost its vCPU.
WORK_US = 100.0
# Longer than an interrupt's return: a normal task holding a CPU this long against a woken
# real-time task was inside the kernel.
KERNEL_SECTION_NS = 100_000
USER_HZ = os.sysconf("SC_CLK_TCK")
STEAL_MARGIN_NS = 20_000_000  # /proc/stat steal moves in 10 ms ticks: look +-20 ms around


def steal(out):
    with open(out, "w") as f:
        while True:
            with open("/proc/stat") as stat:
                cpus = [line.split() for line in stat if line.startswith("cpu") and line[3].isdigit()]
            f.write(f"{time.monotonic_ns()} " + " ".join(c[8] for c in cpus) + "\n")
            time.sleep(0.001)


SWITCH = re.compile(r"prev_comm=(.*?) prev_pid=(\d+) prev_prio=(\d+) prev_state=(\S+) ==> next_comm=(.*?) next_pid=(\d+) next_prio=(\d+)")
WAKE = re.compile(r"comm=(.*?) pid=(\d+) prio=(\d+) target_cpu=(\d+)")
LINE = re.compile(r"^\s*(\d+)\s+\[(\d+)\]\s+(\d+)\.(\d+):\s+(\S+):\s*(.*)$")


def kind_of(comm):
    """What a task is: one of ours (its role), idle, a kernel thread, or another process."""
    role = ROLE_OF_COMM.get(comm)
    if role:
        return role
    if comm.startswith("swapper"):
        return "idle"
    if re.match(r"^(kworker|ksoftirqd|rcu_|migration|kcompactd|khugepaged|kswapd|irq/|watchdog|cpuhp|jbd2|kthreadd|oom_reaper)", comm):
        return "kernel thread " + re.sub(r"[:/].*$", "", comm)
    return "other process " + comm


class Sched:
    """Per CPU: who ran when (segments) and interrupt spans; per task: wake-ups."""

    def __init__(self, path):
        self.segments = defaultdict(list)  # cpu -> [(start, tid, comm)] in time order
        self.irqs = defaultdict(list)  # cpu -> [(start, end, name)]
        self.wakes = defaultdict(list)  # tid -> [(t, cpu)]
        self.role_tid = {}
        self.prio = {}  # tid -> kernel prio (< 100: real-time)
        self.leaves = defaultdict(list)  # tid -> [(t, state it left the CPU in: R preempted, S sleeping, D blocked in the kernel)]
        open_irq = {}
        for line in open(path, errors="replace"):
            m = LINE.match(line)
            if not m:
                continue
            _tid, cpu, sec, frac, event, rest = m.groups()
            cpu = int(cpu)
            t = int(sec) * 1_000_000_000 + int(frac.ljust(9, "0")[:9])
            if event == "sched:sched_switch":
                s = SWITCH.search(rest)
                if s:
                    comm, tid = s.group(5), int(s.group(6))
                    self.prio[tid] = int(s.group(7))
                    self.leaves[int(s.group(2))].append((t, s.group(4)))
                    self.segments[cpu].append((t, tid, comm))
                    role = ROLE_OF_COMM.get(comm)
                    if role and role not in self.role_tid:
                        self.role_tid[role] = tid
            elif event in ("sched:sched_waking", "sched:sched_wakeup"):
                w = WAKE.search(rest)
                if w:
                    self.wakes[int(w.group(2))].append((t, int(w.group(4)), event.endswith("waking")))
            elif event in ("irq:irq_handler_entry", "irq:softirq_entry"):
                name = re.search(r"name=(\S+)", rest) or re.search(r"action=(\w+)", rest)
                open_irq[cpu] = (t, ("irq " if "handler" in event else "softirq ") + (name.group(1) if name else "?"))
            elif event in ("irq:irq_handler_exit", "irq:softirq_exit") and cpu in open_irq:
                start, name = open_irq.pop(cpu)
                self.irqs[cpu].append((start, t, name))
        self.starts = {cpu: [s[0] for s in segs] for cpu, segs in self.segments.items()}
        self.first = min((s[0][0] for s in self.segments.values() if s), default=0)
        self.last = max((s[-1][0] for s in self.segments.values() if s), default=0)

    def occupancy(self, cpu, a, b):
        """What held `cpu` in [a, b]: {kind: ns}, interrupts counted apart from the task they hit."""
        out = Counter()
        segs, starts = self.segments.get(cpu, []), self.starts.get(cpu, [])
        i = max(bisect.bisect_right(starts, a) - 1, 0)
        while i < len(segs) and segs[i][0] < b:
            start = max(segs[i][0], a)
            end = min(segs[i + 1][0] if i + 1 < len(segs) else b, b)
            if end > start:
                out[kind_of(segs[i][2])] += end - start
            i += 1
        for start, end, name in self.irqs.get(cpu, []):
            overlap = min(end, b) - max(start, a)
            if overlap > 0:
                out[name] += overlap
                # the task the interrupt hit did not run meanwhile
                biggest = max((k for k in out if not k.startswith(("irq", "softirq"))), key=lambda k: out[k], default=None)
                if biggest:
                    out[biggest] -= overlap
        return out

    def running(self, tid, a, b):
        """[(cpu, start, end)] spans in [a, b] in which `tid` held a CPU."""
        spans = []
        for cpu, segs in self.segments.items():
            starts = self.starts[cpu]
            i = max(bisect.bisect_right(starts, a) - 1, 0)
            while i < len(segs) and segs[i][0] < b:
                if segs[i][1] == tid:
                    end = segs[i + 1][0] if i + 1 < len(segs) else b
                    if min(end, b) > max(segs[i][0], a):
                        spans.append((cpu, max(segs[i][0], a), min(end, b)))
                i += 1
        return sorted(spans, key=lambda s: s[1])

    def wake_in(self, tid, a, b):
        """The first wake-up ('waking', else 'wakeup') of `tid` in [a, b]: (t, target cpu) or None."""
        for t, cpu, _waking in self.wakes.get(tid, []):
            if a <= t <= b:
                return t, cpu
        return None


class Steal:
    def __init__(self, path):
        self.t, self.ticks = [], []
        for line in open(path):
            parts = line.split()
            if len(parts) >= 2:
                self.t.append(int(parts[0]))
                self.ticks.append([int(x) for x in parts[1:]])

    def ms(self, cpu, a, b):
        """Steal on `cpu` between the samples around [a - margin, b + margin], ms (10 ms ticks)."""
        if not self.t:
            return None
        i = max(bisect.bisect_left(self.t, a - STEAL_MARGIN_NS) - 1, 0)
        j = min(bisect.bisect_right(self.t, b + STEAL_MARGIN_NS), len(self.t) - 1)
        if cpu >= len(self.ticks[i]):
            return None
        return (self.ticks[j][cpu] - self.ticks[i][cpu]) * 1000.0 / USER_HZ


def intervals(row):
    """The six intervals of a sample: (name, start, end, responsible stage, sender or None)."""
    t = row
    out = []
    for k in range(1, len(STAGES)):
        prev = f"{STAGES[k - 1]}_out"
        enter, leave = f"{STAGES[k]}_in", f"{STAGES[k]}_out"
        out.append((f"wake-up of {STAGES[k]}", t[prev], t[enter], STAGES[k], STAGES[k - 1]))
        out.append((f"{STAGES[k]}'s work", t[enter], t[leave], STAGES[k], None))
    return out


def dominant(occ):
    if not occ:
        return "no trace events", 0
    kind = max(occ, key=lambda k: occ[k])
    return kind, occ[kind]


def classify(sched, steal, row):
    worst = max(intervals(row), key=lambda iv: iv[2] - iv[1])
    name, a, b, stage, sender = worst
    tid = sched.role_tid.get(stage)
    phases = []  # (label, start, end, cpu)
    if tid is None:
        return worst, "stage not in the trace", [], None
    spans = sched.running(tid, a - 1, b + 1)
    wake = sched.wake_in(tid, a - 50_000, b) if sender else None
    if sender and wake:
        t_wake, cpu_wake = wake
        if t_wake > a:
            stid = sched.role_tid.get(sender)
            scpu = next((c for c, s, e in sched.running(stid, a - 1, a + 1)), cpu_wake) if stid else cpu_wake
            phases.append((f"{sender} had stamped but not yet notified", a, t_wake, scpu))
        first_run = next((s for c, s, e in spans if s >= t_wake), b)
        run_cpu = next((c for c, s, e in spans if s >= t_wake), cpu_wake)
        phases.append((f"{stage} woken, waiting for CPU {run_cpu}", max(t_wake, a), first_run, run_cpu))
        if first_run < b:
            phases.append((f"{stage} running until its stamp", first_run, b, run_cpu))
    else:
        # a stage's work, or a receiver already awake (busy, or preempted while runnable)
        cursor = a
        for cpu, s, e in spans:
            if s > cursor:
                phases.append((f"{stage} runnable, not running", cursor, s, cpu))
            phases.append((f"{stage} running" + (" (its work)" if not sender else ""), s, e, cpu))
            cursor = e
        if cursor < b:
            phases.append((f"{stage} runnable, not running", cursor, b, spans[-1][0] if spans else 0))
    label, pa, pb, cpu = max(phases, key=lambda p: p[2] - p[1]) if phases else (name, a, b, 0)
    occ = sched.occupancy(cpu, pa, pb)
    holder, held = dominant(occ)
    st = steal.ms(cpu, pa, pb)
    length_us = (pb - pa) / 1e3
    if "running" in label and "runnable" not in label:
        if holder == stage and length_us > WORK_US:
            cause = "vCPU stolen by the host while the stage ran" if st else "stage ran long (no other task, no steal tick)"
        elif holder.startswith(("irq", "softirq")):
            cause = f"interrupt: {holder}"
        else:
            cause = f"stage's own work" if length_us <= WORK_US else f"waited behind {holder}"
    elif "not yet notified" in label:
        stid = sched.role_tid.get(sender)
        states = Counter(state for t, state in sched.leaves.get(stid, []) if pa <= t <= pb)
        how = ", ".join(f"left its CPU {n} time(s) in state {state}" for state, n in states.most_common())
        cause = f"sender {sender} delayed between its stamp and its notify (" + (how or "never left its CPU") + ")"
        if states.get("D"):
            cause = f"sender {sender} blocked in the kernel (state D) between its stamp and its notify; meanwhile {holder}"
    else:
        if holder == "idle":
            cause = "vCPU not running: woken onto an idle CPU (host preemption / steal)"
        elif holder in STAGES or holder == "baseline":
            cause = f"waited behind {holder} on the same CPU"
        elif holder.startswith(("irq", "softirq")):
            cause = f"interrupt: {holder}"
        elif sched.prio.get(tid, 120) < 100 and held > KERNEL_SECTION_NS:
            # a SCHED_FIFO task woken onto a CPU running a normal task preempts it at once in
            # user mode; waiting longer means that task was in the kernel, not preemptible here
            cause = f"{holder} held the CPU in the kernel (no kernel preemption)"
        else:
            cause = holder
    return worst, cause, [(label, pa, pb, cpu, occ, st)], st


def fmt_occ(occ):
    total = sum(occ.values()) or 1
    return ", ".join(f"{k} {v / 1e3:.0f} us" for k, v in sorted(occ.items(), key=lambda kv: -kv[1]) if v * 20 >= total)


def analyze(late_path, sched_path, steal_path, threshold_us):
    header, rows, skipped = None, [], 0
    for line in open(late_path):
        if line.startswith("#"):
            continue
        parts = line.rstrip("\n").split("\t")
        if header is None:
            header = parts
            continue
        rows.append(dict(zip(header, map(int, parts))))
    sched = Sched(sched_path)
    steal = Steal(steal_path)
    missing = [r for r in STAGES if r not in sched.role_tid]
    print(f"late samples: {len(rows)} (threshold {threshold_us:.0f} us end to end); scheduler trace {sched.first / 1e9:.3f}-{sched.last / 1e9:.3f} s"
          + (f"; stages missing from the trace: {', '.join(missing)}" if missing else ""))
    results = []
    by_seq = {}
    for row in sorted(rows, key=lambda r: r["imu_out"]):
        if not (sched.first <= row["imu_out"] and row["estimator_out"] <= sched.last):
            skipped += 1
            continue
        worst, cause, phases, st = classify(sched, steal, row)
        lateness_us = (row["estimator_out"] - row["imu_out"]) / 1e3 - threshold_us
        # queued: the stage of the longest interval was still on the previous (late) sample
        # when this one reached it; the episode's first sample carries the cause
        prev = by_seq.get(row["seq"] - 1)
        queued = prev is not None and prev["row"][f"{worst[3]}_out"] > worst[1]
        episode = prev["episode"] if queued else len(results)
        entry = {"row": row, "lateness_us": lateness_us, "worst": worst, "cause": results[episode]["cause"] if queued else cause,
                 "phases": phases, "episode": episode, "queued": queued}
        by_seq[row["seq"]] = entry
        results.append(entry)
    if skipped:
        print(f"({skipped} outside the trace's time span, left out)")
    roots = [r for r in results if not r["queued"]]
    samples_of = Counter(r["cause"] for r in results)
    episodes_of = Counter(r["cause"] for r in roots)
    print(f"\nlate samples by cause: {len(roots)} episodes (a first late sample and those queued behind it)")
    print(f"  {'episodes':>8}  {'samples':>7}  {'share':>6}  cause (the longest phase of the first sample's longest interval)")
    for cause, n in samples_of.most_common():
        print(f"  {episodes_of[cause]:>8}  {n:>7}  {100.0 * n / max(len(results), 1):5.1f}%  {cause}")
    print("\nepisodes by interval (where the first late sample's time went):")
    for where, n in Counter(r["worst"][0] for r in roots).most_common():
        print(f"  {n:>6}  {where}")
    worst_of = defaultdict(float)
    size_of = Counter(r["episode"] for r in results)
    for r in results:
        worst_of[r["episode"]] = max(worst_of[r["episode"]], r["lateness_us"])
    print("\nthe 10 worst episodes, their first sample's timeline (ms from its publication by the source):")
    for root in sorted(roots, key=lambda r: -worst_of[results.index(r)])[:10]:
        row, worst, index = root["row"], root["worst"], results.index(root)
        t0 = row["imu_out"]
        marks = "  ".join(f"{k.replace('_', ' ')} {(row[k] - t0) / 1e6:.3f}" for k in header[3:])
        print(f"\n  seq {row['seq']} at {t0 / 1e9:.6f} s: {root['lateness_us'] / 1e3:.3f} ms late, {size_of[index]} late sample(s) in the episode, "
              f"worst {worst_of[index] / 1e3:.3f} ms late; longest interval: {worst[0]} ({(worst[2] - worst[1]) / 1e6:.3f} ms)")
        print(f"    stamps: {marks}")
        for label, pa, pb, cpu, occ, st in root["phases"]:
            steal_text = "steal n/a" if st is None else f"steal {st:.0f} ms in +-{STEAL_MARGIN_NS // 1_000_000} ms"
            print(f"    {label}: {(pa - t0) / 1e6:.3f}-{(pb - t0) / 1e6:.3f} on CPU {cpu}: {fmt_occ(occ)}; {steal_text}")
        print(f"    cause: {root['cause']}")


def main():
    if len(sys.argv) >= 3 and sys.argv[1] == "steal":
        steal(sys.argv[2])
    elif len(sys.argv) >= 5 and sys.argv[1] == "analyze":
        threshold = float(sys.argv[sys.argv.index("--threshold-us") + 1]) if "--threshold-us" in sys.argv else 1000.0
        analyze(sys.argv[2], sys.argv[3], sys.argv[4], threshold)
    else:
        sys.exit(__doc__)


if __name__ == "__main__":
    main()
