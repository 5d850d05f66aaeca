#!/usr/bin/env python3
"""The Python call's cost over the same run made natively.

Three cases: the default experiment (PID on the thesis's sine, the PS1H80
chain, 2 s = 4000 samples) traced and untraced, and the same experiment
1000 s long untraced (2 M samples). Natively: `bench/native_run.rs`, the
same core with the same profile, calling `runner::run` / `run_untraced`
on a built `Experiment`; from Python: `Experiment.run(trace=...)` on a
built `Experiment` (the copy, the GIL release, the summary's JSON, the
numpy columns, the wrapper). Each call is timed inside its own process;
rounds of the two are interleaved, so both see the same load.

    cargo build --release --locked --example native_run --manifest-path python/Cargo.toml
    python python/bench/overhead.py [--rounds 7]
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

import piezolab

HERE = os.path.dirname(os.path.abspath(__file__))


def native_bin():
    target = os.environ.get("CARGO_TARGET_DIR", os.path.join(HERE, "..", "target"))
    return os.path.join(target, "release", "examples", "native_run")


def python_calls(exp, reps, trace):
    secs, digest = [], None
    for _ in range(reps):
        t0 = time.perf_counter()
        r = exp.run(trace=trace)
        secs.append(time.perf_counter() - t0)
        digest = r.digest
    return secs, digest


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--bin", default=native_bin())
    args = ap.parse_args()
    if not os.path.exists(args.bin):
        sys.exit(f"{args.bin} missing: cargo build --release --locked --example native_run --manifest-path python/Cargo.toml")
    base = piezolab.Experiment.default()
    cases = [
        ("default 2 s run, traced", base, True, 200),
        ("default 2 s run, untraced", base, False, 200),
        ("1000 s run, untraced", base.replace({"run.duration_s": 1000.0}), False, 1),
    ]
    print(f"piezolab {piezolab.__version__}, Python {sys.version.split()[0]}; {os.cpu_count()} cores, shared with other builds")
    for name, exp, trace, reps in cases:
        with tempfile.NamedTemporaryFile("w", suffix=".toml", delete=False) as f:
            f.write(exp.to_toml())
            path = f.name
        nat, py = [], []
        try:
            for _ in range(args.rounds):
                out = subprocess.run([args.bin, path, str(reps), "trace" if trace else "untraced"],
                                     check=True, capture_output=True, text=True).stdout
                o = json.loads(out)
                nat += o["secs"]
                s, d = python_calls(exp, reps, trace)
                py += s
                assert d == o["digest"], f"{name}: digest {d} (Python) vs {o['digest']} (native)"
        finally:
            os.unlink(path)
        nb, nm = min(nat), statistics.median(nat)
        pb, pm = min(py), statistics.median(py)
        print(f"{name} ({exp.samples} samples): native best {nb * 1e3:.3f} ms median {nm * 1e3:.3f} ms; "
              f"Python best {pb * 1e3:.3f} ms median {pm * 1e3:.3f} ms; "
              f"overhead {100 * (pb / nb - 1):+.1f} % best, {100 * (pm / nm - 1):+.1f} % median "
              f"({len(nat)} calls each)")


if __name__ == "__main__":
    main()
