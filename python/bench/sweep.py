#!/usr/bin/env python3
"""A 1,000-point sweep of the default 2 s run: sequential, local threads,
and a Dask LocalCluster of two single-threaded worker processes.

The points: `stage.seed` 0..999 (the PS1H80 chain's noise), each an
untraced 2 s run (4000 samples). Parallel efficiency = T(sequential) /
(2 × T(parallel)) on the machine's two cores. The three ways run in
interleaved rounds (sequential, threads, cluster, again), the cluster
started once before them; every way gives the same rows (checked).

    python python/bench/sweep.py [--rounds 3] [--points 1000]
"""

import argparse
import os
import statistics
import sys
import time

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
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
            Client(cluster) as client:
        piezolab.sweep(exp, {"stage.seed": range(8)}, client=client)  # workers import piezolab
        times = {"sequential": [], "threads (2)": [], "LocalCluster(2)": []}
        ref = None
        for _ in range(args.rounds):
            for name, kw in [("sequential", {"threads": 1}), ("threads (2)", {"threads": 2}),
                             ("LocalCluster(2)", {"client": client})]:
                t0 = time.perf_counter()
                df = piezolab.sweep(exp, grid, **kw)
                times[name].append(time.perf_counter() - t0)
                if ref is None:
                    ref = df
                else:
                    pd.testing.assert_frame_equal(ref, df)
    print(f"{args.points} points x {exp.samples} samples; {os.cpu_count()} cores, shared with other builds; "
          f"{args.rounds} interleaved rounds")
    seq = min(times["sequential"])
    for name, t in times.items():
        b, m = min(t), statistics.median(t)
        eff = "" if name == "sequential" else f", parallel efficiency {100 * seq / (2 * b):.0f} % (best vs best)"
        print(f"  {name:16s} best {b:.3f} s, median {m:.3f} s, {b / args.points * 1e3:.3f} ms a point{eff}")


if __name__ == "__main__":
    main()
