#!/usr/bin/env python3
"""hw-bridge run against a plain CPython loop doing the same arithmetic.

The experiment: the thesis's PID (3.109), KP = 0.1, KI = 0.75, KD = 1, on
the standard sine 4 sin(2 pi 10 t - pi/2) + 6 um, on the `nominal` stage
(the linear model (2.2), y_{k+1} = -a1 y_k - a2 y_{k-1} + b1 u_k + b2 u_{k-1},
no noise), Ts = 0.5 ms, for DURATION_S seconds. The Python loop does what
core does a sample: the reference, the PID's increment on the applied
u_{k-1}, the clamp to the stage's range, the stage's difference equation
and the streaming metrics (RMSTE, MAXTE over the whole run and from the
steady-state start, ITAE, the range of u). It does not compute core's
digest, keep the law's signals or check the guard's travel: core does
more work a sample than this loop, never less.

Both are timed as a user waits for them: the whole `hw-bridge run FILE
--json` process (best and median of RUNS), and the whole Python loop
(best of PY_RUNS), the runs of the two interleaved so that both see the
same load. The script also checks that both computed the same
run: RMSTE, MAXTE, ITAE and the range of u agree to 1e-9 relative
(Python's math.sin is the C library's and core's is libm's: they may
differ in the last bit).

    python3 core/benches/vs_cpython.py [--duration 1000] [--bin target/release/hw-bridge]

Build hw-bridge first: cargo build --release -p piezolab-hw-bridge.
"""

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time

KP, KI, KD = 0.1, 0.75, 1.0
TS = 0.0005
AMP, FREQ, PHASE, OFFSET = 4.0, 10.0, -math.pi / 2, 6.0
A1, A2 = 0.1993, 0.3411  # core's ArxModel::thesis, model (2.2)
B1, B2 = 0.4283, 0.2873
U_MIN, U_MAX = -10.0, 100.0  # core's NOMINAL_U_RANGE
SS_FROM_S = 1.0


def experiment(duration_s):
    return f"""[run]
sample_time_s = {TS}
duration_s = {duration_s}
steady_state_from_s = {SS_FROM_S}

[stage]
preset = "nominal"

[reference]
kind = "sine"
amplitude_um = {AMP}
frequency_hz = {FREQ}
phase_rad = {PHASE!r}
offset_um = {OFFSET}

[controller]
kind = "pid"
kp = {KP}
ki = {KI}
kd = {KD}
"""


def python_run(n, k_ss):
    """The closed loop in plain CPython: one iteration a sample."""
    sin = math.sin
    two_pi_f = 2.0 * math.pi * FREQ
    y0 = y1 = 0.0  # y_k, y_{k-1}
    u1 = 0.0  # u_{k-1} as applied
    e1 = e2 = 0.0
    sum_e2 = sum_e2_ss = 0.0
    max_e = max_e_ss = 0.0
    itae = 0.0
    u_lo, u_hi = math.inf, -math.inf
    for k in range(n):
        t = k * TS
        y_d = AMP * sin(two_pi_f * t + PHASE) + OFFSET
        y = y0
        e = y_d - y
        p = KP * (e - e1)
        i = KI * e1
        d = KD * (e - 2.0 * e1 + e2)
        e2, e1 = e1, e
        u = u1 + p + i + d
        u = U_MIN if u < U_MIN else U_MAX if u > U_MAX else u
        y_next = -A1 * y0 - A2 * y1 + B1 * u + B2 * u1
        y1, y0 = y0, y_next
        u1 = u
        ea = abs(e)
        sum_e2 += e * e
        if ea > max_e:
            max_e = ea
        if k >= k_ss:
            sum_e2_ss += e * e
            if ea > max_e_ss:
                max_e_ss = ea
        itae += t * ea
        if u < u_lo:
            u_lo = u
        if u > u_hi:
            u_hi = u
    return {
        "rmste_um": math.sqrt(sum_e2 / n),
        "maxte_um": max_e,
        "rmste_ss_um": math.sqrt(sum_e2_ss / (n - k_ss)),
        "maxte_ss_um": max_e_ss,
        # Returned, so that a compiler of this loop (numba) cannot drop
        # their arithmetic as unused: core computes them every run.
        "itae": TS * itae,
        "u_min_v": u_lo,
        "u_max_v": u_hi,
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=1000.0, help="run length, s (1000: 2M samples)")
    here = os.path.dirname(os.path.abspath(__file__))
    ap.add_argument("--bin", default=os.path.join(here, "..", "..", "target", "release", "hw-bridge"))
    ap.add_argument("--runs", type=int, default=7, help="hw-bridge runs")
    ap.add_argument("--py-runs", type=int, default=3, help="Python runs")
    args = ap.parse_args()
    if not os.path.exists(args.bin):
        sys.exit(f"{args.bin} missing: cargo build --release -p piezolab-hw-bridge")
    n = round(args.duration / TS)
    k_ss = round(SS_FROM_S / TS)

    with tempfile.NamedTemporaryFile("w", suffix=".toml", delete=False) as f:
        f.write(experiment(args.duration))
        path = f.name
    # Interleaved, so that both see the same load on a shared machine: a
    # hw-bridge run, a Python run, and so on, the remaining runs of the
    # longer list at the end.
    times, py_times = [], []
    out = py = None
    try:
        for r in range(max(args.runs, args.py_runs)):
            if r < args.runs:
                t0 = time.perf_counter()
                out = subprocess.run([args.bin, "run", path, "--json"], check=True, capture_output=True, text=True).stdout
                times.append(time.perf_counter() - t0)
            if r < args.py_runs:
                t0 = time.perf_counter()
                py = python_run(n, k_ss)
                py_times.append(time.perf_counter() - t0)
        rust = json.loads(out)
    finally:
        os.unlink(path)
    assert rust["samples"] == n, rust

    for key, v in py.items():
        r = rust["metrics"][key]
        assert abs(r - v) <= 1e-9 * max(abs(v), 1e-300), f"{key}: hw-bridge {r} vs Python {v}: not the same run"

    best, med, py_best = min(times), statistics.median(times), min(py_times)
    print(f"samples: {n} ({args.duration:g} s at Ts = {TS * 1e3:g} ms), nominal stage, PID on the standard sine")
    print(f"hw-bridge run --json (whole process): best {best * 1e3:.1f} ms, median {med * 1e3:.1f} ms "
          f"({n * TS / best:,.0f}x real time, {best / n * 1e9:.1f} ns a sample)")
    print(f"CPython loop ({sys.version.split()[0]}): best {py_best * 1e3:.1f} ms ({py_best / n * 1e9:.1f} ns a sample)")
    print(f"same run: RMSTE {rust['metrics']['rmste_um']:.12g} um (hw-bridge) vs {py['rmste_um']:.12g} um (Python)")
    print(f"hw-bridge is {py_best / best:.1f}x faster than the CPython loop (best against best)")


if __name__ == "__main__":
    main()
