"""The same file gives the same digest in Python as `hw-bridge run`."""

from __future__ import annotations

import subprocess
import sys

import numpy as np

import piezolab

from conftest import EXAMPLES, GOLDEN, example_digests, golden_digest


def test_golden_digest_from_file():
    exp = piezolab.Experiment.from_file(GOLDEN / "experiment.toml")
    assert exp.run().digest == golden_digest()


def test_every_example_gives_hw_bridges_digest():
    """Every file of examples/ (a `samples` reference read from its CSV
    too) gives the digest examples/digests.txt records for `hw-bridge run`."""
    digests = example_digests()
    files = sorted(p.name for p in EXAMPLES.glob("*.toml"))
    assert files and set(files) == set(digests)
    for name in files:
        assert piezolab.Experiment.from_file(EXAMPLES / name).run(trace=False).digest == digests[name], name


def test_golden_digest_untraced_and_from_every_spelling():
    exp = piezolab.Experiment.from_file(GOLDEN / "experiment.toml")
    d = golden_digest()
    untraced = exp.run(trace=False)
    assert untraced.digest == d
    assert untraced.trace is None
    assert piezolab.Experiment.from_toml(exp.to_toml()).run(trace=False).digest == d
    assert piezolab.Experiment.from_json(exp.to_json()).run(trace=False).digest == d
    assert piezolab.Experiment.from_dict(exp.to_dict()).run(trace=False).digest == d


def test_traced_and_untraced_runs_report_the_same():
    exp = piezolab.Experiment.from_file(GOLDEN / "experiment.toml")
    a, b = exp.run(trace=True), exp.run(trace=False)
    assert a.summary == b.summary


def test_trace_columns_are_run_csv_columns():
    exp = piezolab.Experiment.from_file(GOLDEN / "experiment.toml")
    r = exp.run()
    signals = [s["name"] for s in piezolab.law("pid")["signals"]]
    assert list(r.trace) == ["t_s", "y_d_um", "y_um", "u_v", "e_um"] + signals
    n = exp.samples
    for name, col in r.trace.items():
        assert isinstance(col, np.ndarray) and col.dtype == np.float64 and col.shape == (n,), name
    # t = k Ts, as the CSV writes it; e = y_d - y.
    assert np.array_equal(r.trace["t_s"], np.arange(n) * exp.ts)
    assert np.array_equal(r.trace["e_um"], r.trace["y_d_um"] - r.trace["y_um"])
    df = r.to_pandas()
    assert list(df.columns) == list(r.trace) and len(df) == n


def test_metrics_are_run_json_metrics():
    r = piezolab.Experiment.from_file(GOLDEN / "experiment.toml").run(trace=False)
    assert set(r.summary) >= {"controller", "samples", "metrics", "warnings", "stage", "digest"}
    spec_keys = [m["key"] for m in piezolab.metric_specs()]
    assert set(spec_keys) <= set(r.metrics)
    assert r.metrics["rmste_um"] > 0 and r.controller == "pid" and r.stage == "sim:ps1h80"


def test_matplotlib_imported_only_by_plot():
    code = (
        "import sys, piezolab\n"
        "r = piezolab.Experiment.default().run()\n"
        "r.to_pandas()\n"
        "assert 'matplotlib' not in sys.modules, 'imported before plot()'\n"
        "import matplotlib; matplotlib.use('Agg')\n"
        "fig = r.plot()\n"
        "assert len(fig.axes) == 2\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_an_untraced_run_keeps_constant_memory():
    """4 M samples untraced in a fresh process: its peak memory grows by
    far less than the 224 MB the seven columns of a trace would take."""
    code = (
        "import resource, piezolab\n"
        "exp = piezolab.Experiment.default()\n"
        "exp.run(trace=False)\n"
        "long = exp.replace({'run.duration_s': 2000.0})\n"
        "before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss\n"
        "r = long.run(trace=False)\n"
        "after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss\n"
        "assert r.samples == 4_000_000 and r.trace is None\n"
        "print(after - before)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True).stdout
    grown_kib = int(out.strip())
    assert grown_kib < 16 * 1024, f"peak memory grew {grown_kib} KiB"
