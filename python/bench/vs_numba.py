#!/usr/bin/env python3
"""piezolab from Python against a numba-jitted loop of the same run.

The run and the arithmetic are those of `core/benches/vs_cpython.py`
(imported from there, not restated): the thesis's PID on the standard sine
on the `nominal` stage, Ts = 0.5 ms; the jitted loop does what core does a
sample (reference, PID increment, clamp, the stage's difference equation,
the streaming metrics) and less (no digest, no law signals, no guard).
piezolab is timed end to end as a user calls it: `Experiment.from_toml`
of the file's text and `run(trace=False)`; numba warm (its compile time,
paid once per process, printed apart). Interleaved rounds; both must
compute the same figures (RMSTE, MAXTE, ITAE, the range of u; to 1e-9:
libm's sin and the C library's may differ in the last bit). The loop
returns every figure it computes, so that numba cannot drop the
arithmetic of one as unused. When `bench/native_run.rs` is built, the
same file run natively (core called from Rust, the same profile) is timed
in the same rounds: what the binding costs, apart from what core costs.

    cargo build --release --locked --example native_run --manifest-path python/Cargo.toml
    python python/bench/vs_numba.py [--duration 1000] [--rounds 7]
"""

import argparse
import importlib.util
import json
import os
import subprocess
import tempfile
import statistics
import sys
import time

import numba

import piezolab

HERE = os.path.dirname(os.path.abspath(__file__))
spec = importlib.util.spec_from_file_location("vs_cpython", os.path.join(HERE, "..", "..", "core", "benches", "vs_cpython.py"))
vs = importlib.util.module_from_spec(spec)
spec.loader.exec_module(vs)

# vs_cpython's python_run, jitted as it is: numba compiles the same source.
jitted = numba.njit(vs.python_run)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=1000.0)
    ap.add_argument("--rounds", type=int, default=7)
    args = ap.parse_args()
    n = round(args.duration / vs.TS)
    k_ss = round(vs.SS_FROM_S / vs.TS)
    text = vs.experiment(args.duration)
    t0 = time.perf_counter()
    jitted(10, 1)
    compile_s = time.perf_counter() - t0
    target = os.environ.get("CARGO_TARGET_DIR", os.path.join(HERE, "..", "target"))
    native = os.path.join(target, "release", "examples", "native_run")
    path = None
    if os.path.exists(native):
        with tempfile.NamedTemporaryFile("w", suffix=".toml", delete=False) as f:
            f.write(text)
            path = f.name
    pl, nb, nat = [], [], []
    pl_cpu, nb_cpu = [], []
    for _ in range(args.rounds):
        if path:
            out = subprocess.run([native, path, "1", "untraced"], check=True, capture_output=True, text=True).stdout
            nat += json.loads(out)["secs"]
        t0, c0 = time.perf_counter(), time.process_time()
        r = piezolab.Experiment.from_toml(text).run(trace=False)
        pl.append(time.perf_counter() - t0)
        pl_cpu.append(time.process_time() - c0)
        t0, c0 = time.perf_counter(), time.process_time()
        m = jitted(n, k_ss)
        nb.append(time.perf_counter() - t0)
        nb_cpu.append(time.process_time() - c0)
    for key, v in m.items():
        got = r.metrics[key]
        assert abs(got - v) <= 1e-9 * max(abs(v), 1e-300), f"{key}: piezolab {got} vs numba {v}"
    print(f"{n} samples ({args.duration:g} s), nominal PID on the sine; numba {numba.__version__}, "
          f"Python {sys.version.split()[0]}; {os.cpu_count()} cores, shared with other builds; {args.rounds} interleaved rounds")
    if path:
        os.unlink(path)
    rows = [("piezolab (from_toml + run)", pl), ("numba loop (warm)", nb)]
    if nat:
        rows.append(("core natively (Rust call)", nat))
    for name, t in rows:
        print(f"  {name:28s} best {min(t) * 1e3:.1f} ms, median {statistics.median(t) * 1e3:.1f} ms, "
              f"{min(t) / n * 1e9:.1f} ns a sample")
    # CPU time (the process's, both on this thread): on a machine shared
    # with other jobs it counts what each computed, not the time it waited.
    print(f"  CPU time, best: piezolab {min(pl_cpu) * 1e3:.1f} ms, numba {min(nb_cpu) * 1e3:.1f} ms "
          f"(ratio {min(pl_cpu) / min(nb_cpu):.2f})")
    print(f"  numba's compile (first call): {compile_s:.2f} s")
    print(f"  piezolab / numba: {min(pl) / min(nb):.2f} (best vs best), "
          f"{statistics.median(pl) / statistics.median(nb):.2f} (median vs median)")


if __name__ == "__main__":
    main()
