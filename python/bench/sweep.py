#!/usr/bin/env python3
"""A 1,000-point sweep of the default 2 s run: sequential, local threads,
and a Dask LocalCluster of two single-threaded worker processes.

The points: `stage.seed` 0..999 (the PS1H80 chain's noise), each an
untraced 2 s run (4000 samples). Parallel efficiency = T(sequential) /
(2 × T(parallel)) on the machine's two cores. The three ways run in
interleaved rounds (sequential, threads, cluster, again) on a warm
cluster: started once before them, its workers having imported piezolab
and received the experiment (scattered once per client, as `sweep` keeps
it) in a first sweep of the same grid, whose time, with the cluster's
start, is reported apart as the cold start. Every way gives the same rows
(checked).

Besides the wall-clock times it reports the CPU seconds each way spent
(this process's threads, plus the workers' processes for the cluster):
CPU(sequential) / CPU(parallel) is the work efficiency, what the
parallel ways cost over the one-thread sweep whatever the machine's load.
On a machine shared with other sessions under the kernel's autogroup
scheduling (`/proc/sys/kernel/sched_autogroup_enabled` = 1), one session's
threads and processes share one group's CPU time, so the wall-clock
speed-up of two threads is bounded by the group's share, not by the cores.

    python python/bench/sweep.py [--rounds 3] [--points 1000]
"""

import argparse
import os
import statistics
import sys
import time


def worker_cpu(client):
    """CPU seconds the cluster's worker processes have used, in total."""
    return sum(client.run(time.process_time).values())

import pandas as pd

import piezolab


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--points", type=int, default=1000)
    args = ap.parse_args()
    from distributed import Client, LocalCluster

    exp = piezolab.Experiment.default()
    grid = {"stage.seed": range(args.points)}
    t0 = time.perf_counter()
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
            Client(cluster) as client:
        started = time.perf_counter() - t0
        t0 = time.perf_counter()
        ref = piezolab.sweep(exp, grid, client=client)  # workers import piezolab, get the experiment
        first = time.perf_counter() - t0
        times = {"sequential": [], "threads (2)": [], "LocalCluster(2)": []}
        cpu = {k: [] for k in times}
        for _ in range(args.rounds):
            for name, kw in [("sequential", {"threads": 1}), ("threads (2)", {"threads": 2}),
                             ("LocalCluster(2)", {"client": client})]:
                c0, w0 = time.process_time(), worker_cpu(client)
                t0 = time.perf_counter()
                df = piezolab.sweep(exp, grid, **kw)
                times[name].append(time.perf_counter() - t0)
                cpu[name].append(time.process_time() - c0 + worker_cpu(client) - w0)
                pd.testing.assert_frame_equal(ref, df)
    try:
        autogroup = open("/proc/sys/kernel/sched_autogroup_enabled").read().strip()
    except OSError:
        autogroup = "?"
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"{args.points} points x {exp.samples} samples; {os.cpu_count()} cores, shared with other builds "
          f"(load average {load:.1f}, autogroup {autogroup}); {args.rounds} interleaved rounds")
    seq, seq_cpu = min(times["sequential"]), statistics.median(cpu["sequential"])
    for name, t in times.items():
        b, m, c = min(t), statistics.median(t), statistics.median(cpu[name])
        eff = "" if name == "sequential" else (
            f"; parallel efficiency {100 * seq / (2 * b):.0f} % (wall, best vs best), "
            f"work efficiency {100 * seq_cpu / c:.0f} % (CPU, median)")
        print(f"  {name:16s} wall best {b:.3f} s, median {m:.3f} s; CPU median {c:.3f} s{eff}")
    print(f"  cold start of LocalCluster(2): the cluster up in {started:.2f} s, then its first sweep {first:.3f} s")


if __name__ == "__main__":
    main()
