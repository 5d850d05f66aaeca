"""What a Dask worker runs for :func:`piezolab.sweep` and
:func:`piezolab.tune` (an importable module: the workers of a
``LocalCluster`` are spawned processes, and a real cluster's workers import
the installed package by name)."""

from __future__ import annotations

from collections import OrderedDict
from typing import List, Optional, Sequence, Tuple

from ._native import NativeEvaluator, NativeExperiment

# The evaluators of the tunings this worker took part in, by token: a
# tuning's every batch reuses its evaluator (and the evaluator's memo).
_EVALUATORS: "OrderedDict[str, NativeEvaluator]" = OrderedDict()
_KEEP = 4


def run_chunk(exp_json: str, points: Sequence[str]):
    """Runs a chunk of sweep points (JSON objects of dotted-key changes) of
    the experiment ``exp_json``, untraced: core's answers as columns, in
    order (see ``NativeExperiment.run_points``)."""
    exp = NativeExperiment.parse(exp_json, "json", None)
    return exp.run_points(list(points))


def evaluate_chunk(payload: Tuple[str, str, Optional[list], str], jobs: Sequence[Tuple[Sequence[float], float]]):
    """Answers a chunk of a tuning's jobs ``[(params, bound)]`` with core's
    simulated evaluator of ``payload`` = (token, experiment JSON, ranges,
    objective): ``[(kind, value, message)]``."""
    token, exp_json, ranges, objective = payload
    ev = _EVALUATORS.get(token)
    if ev is None:
        exp = NativeExperiment.parse(exp_json, "json", None)
        ev = NativeEvaluator(exp, ranges, objective)
        _EVALUATORS[token] = ev
        while len(_EVALUATORS) > _KEEP:
            _EVALUATORS.popitem(last=False)
    else:
        _EVALUATORS.move_to_end(token)
    return ev.evaluate([(list(p), float(b)) for p, b in jobs])
