"""Sweeps on local threads and on a LocalCluster; tuning on the cluster."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

import piezolab

SHORT = """
[run]
duration_s = 0.2
steady_state_from_s = 0.1
"""

SHORT_NOMINAL = """
[run]
duration_s = 0.1
steady_state_from_s = 0.05
[stage]
preset = "nominal"
"""

GRID = {"controller.kp": [0.05, 0.1, -1.0], "stage.seed": range(4)}


def test_points_of_a_grid_and_of_a_list():
    keys, pts = piezolab.points({"a": [1, 2], "b": [3, 4, 5]})
    assert keys == ["a", "b"] and len(pts) == 6 and pts[1] == {"a": 1, "b": 4}
    keys, pts = piezolab.points([{"a": 1}, {"b": 2, "a": 0}])
    assert keys == ["a", "b"] and pts[1] == {"b": 2, "a": 0}


def test_local_sweep_rows_are_the_runs_and_refusals_are_rows():
    exp = piezolab.Experiment.from_toml(SHORT)
    df = piezolab.sweep(exp, GRID, threads=2)
    assert isinstance(df, pd.DataFrame) and len(df) == 12
    metric_keys = [m["key"] for m in piezolab.metric_specs()]
    assert list(df.columns[:2]) == ["controller.kp", "stage.seed"]
    assert set(metric_keys) <= set(df.columns)
    assert list(df.columns[-4:]) == ["digest", "warnings", "error_path", "error"]
    for _, row in df.iterrows():
        changes = {"controller.kp": row["controller.kp"], "stage.seed": row["stage.seed"]}
        if row["controller.kp"] < 0:
            assert row["error_path"] == "controller.kp" and "out of range" in row["error"]
            assert pd.isna(row["digest"]) and math.isnan(row["rmste_um"])
            continue
        r = exp.replace(changes).run(trace=False)
        assert row["digest"] == r.digest and pd.isna(row["error"])
        for k in metric_keys:
            v = r.metrics[k]
            assert (math.isnan(row[k]) and v is None) or row[k] == v, k


def test_local_sweep_is_the_same_on_one_thread_and_on_many():
    exp = piezolab.Experiment.from_toml(SHORT)
    pts = [{"controller.kp": kp} for kp in np.linspace(0.02, 0.2, 9)]
    a = piezolab.sweep(exp, pts, threads=1)
    b = piezolab.sweep(exp, pts, threads=3, chunks_per_thread=2)
    pd.testing.assert_frame_equal(a, b)


def test_sweep_on_a_local_cluster_gives_the_local_rows(cluster_client):
    exp = piezolab.Experiment.from_toml(SHORT)
    local = piezolab.sweep(exp, GRID, threads=1)
    remote = piezolab.sweep(exp, GRID, client=cluster_client)
    pd.testing.assert_frame_equal(local, remote)


def test_tune_on_a_local_cluster_is_the_sequential_result(cluster_client):
    exp = piezolab.Experiment.from_toml(SHORT_NOMINAL)
    for seed in (1, 7):
        seq = piezolab.tune(exp, population=5, iterations=4, seed=seed, threads=1)
        dist = piezolab.tune(exp, population=5, iterations=4, seed=seed, client=cluster_client)
        assert dist.report == seq.report, seed
        assert dist.experiment == seq.experiment
        # bit for bit: the best cost and every history entry
        assert np.array_equal(dist.history.view(np.uint64), seq.history.view(np.uint64))
        assert dist.speculation["runs"] > 0


def test_tune_on_a_cluster_of_another_law(cluster_client):
    exp = piezolab.Experiment.from_toml(SHORT_NOMINAL).replace(
        {"controller": {"kind": "fopid", "memory": 20}}
    )
    seq = piezolab.tune(exp, population=4, iterations=3, seed=3, objective="maxte", threads=1)
    dist = piezolab.tune(exp, population=4, iterations=3, seed=3, objective="maxte", client=cluster_client)
    assert dist.report == seq.report and dist.experiment == seq.experiment
