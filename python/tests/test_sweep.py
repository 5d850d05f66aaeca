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


def test_cluster_keeps_the_scattered_experiment_only_while_it_is_swept(cluster_client):
    # The experiment is sent to the workers once per client: a second sweep
    # of it reuses the scattered copy; another experiment is sent anew, and
    # its rows are its own (a kept copy of the first would give the first's).
    from piezolab import _parallel

    a = piezolab.Experiment.from_toml(SHORT)
    b = piezolab.Experiment.from_toml(SHORT_NOMINAL)
    grid = {"stage.seed": range(3)}
    piezolab.sweep(a, grid, client=cluster_client)
    kept = _parallel._BASES[cluster_client][1]
    piezolab.sweep(a, {"controller.kp": [0.1]}, client=cluster_client)
    assert _parallel._BASES[cluster_client][1] is kept
    rows_b = piezolab.sweep(b, grid, client=cluster_client)
    assert _parallel._BASES[cluster_client][1] is not kept
    pd.testing.assert_frame_equal(rows_b, piezolab.sweep(b, grid, threads=1))
    assert (rows_b["digest"] != piezolab.sweep(a, grid, threads=1)["digest"]).all()


def test_sweep_columns_are_the_summaries(cluster_client):
    # Core answers a chunk as columns: each row's figures are the ones of
    # the same point run alone (its run --json summary), bit for bit, and
    # a refusal's row is its error with NaN figures.
    exp = piezolab.Experiment.from_toml(SHORT)
    pts = [{"controller.kp": 0.07}, {"controller.kp": -1.0}, {"stage.seed": 5}]
    df = piezolab.sweep(exp, pts, client=cluster_client)
    for i, p in enumerate(pts):
        row = df.iloc[i]
        try:
            r = exp.replace(p).run(trace=False)
        except piezolab.ConfigError as e:
            assert row["error_path"] == e.path and row["error"] == str(e)
            assert all(math.isnan(row[m["key"]]) for m in piezolab.metric_specs())
            continue
        assert row["digest"] == r.digest and pd.isna(row["error"])
        for k, v in r.metrics.items():
            if v is None:
                assert math.isnan(row[k])
            else:
                assert row[k] == v and type(v)(row[k]) == v, k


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
