"""Sweeps and tuning, on local threads or on a Dask cluster's workers."""

from __future__ import annotations

import itertools
import json
import math
import uuid
import weakref
from concurrent.futures import ThreadPoolExecutor
from typing import Any, Dict, Iterable, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np

from . import _dask, _json, _native
from ._experiment import Experiment

__all__ = ["sweep", "points", "tune", "TuneResult"]

Grid = Union[Mapping[str, Iterable[Any]], Sequence[Mapping[str, Any]]]


def points(grid: Grid) -> Tuple[List[str], List[Dict[str, Any]]]:
    """The points of a sweep and their keys: a dict of value lists is the
    cartesian product in its keys' order (the last key varies fastest); a
    list of change dicts is taken as it is (keys in order of first use)."""
    if isinstance(grid, Mapping):
        keys = list(grid)
        values = [list(v) for v in grid.values()]
        return keys, [dict(zip(keys, combo)) for combo in itertools.product(*values)]
    pts = [dict(p) for p in grid]
    keys: List[str] = []
    for p in pts:
        for k in p:
            if k not in keys:
                keys.append(k)
    return keys, pts


def _threads(threads: Optional[int]) -> int:
    if threads is not None:
        if threads < 1:
            raise ValueError(f"threads = {threads}: give at least 1")
        return int(threads)
    return _native.available_threads()


def _chunks(items: Sequence[Any], n_chunks: int) -> List[Sequence[Any]]:
    size = max(1, math.ceil(len(items) / max(1, n_chunks)))
    return [items[i : i + size] for i in range(0, len(items), size)]


def _cluster_threads(nthreads: Mapping[str, int]) -> int:
    return max(1, sum(nthreads.values()))


def _submit_spread(client, fn, first, chunks, nthreads: Mapping[str, int]):
    """One task per chunk, the chunks dealt to the workers' threads in turn
    (a worker may still take another's task when it is idle): equal chunks
    keep every worker busy from the start. ``nthreads``: the client's
    ``nthreads()``, asked once by the caller."""
    slots = [w for w, n in sorted(nthreads.items()) for _ in range(n)]
    return [
        client.submit(fn, first, list(c), pure=False, workers=[slots[i % len(slots)]], allow_other_workers=True)
        for i, c in enumerate(chunks)
    ]


def sweep(
    exp: Experiment,
    grid: Grid,
    *,
    client=None,
    threads: Optional[int] = None,
    chunks_per_thread: Optional[int] = None,
):
    """Runs ``exp`` at every point of ``grid``, untraced, and returns a
    pandas DataFrame with one row per point, in the grid's order.

    ``grid``: a dict of value lists, whose cartesian product is swept
    (``{"controller.lambda": [0.1, 0.5, 0.9], "stage.seed": range(100)}``),
    or a list of change dicts (``[{"controller.kp": 0.2}, …]``); the keys
    are :meth:`Experiment.replace`'s dotted keys.

    Columns: the grid's keys, every metric of ``run --json`` (the keys of
    :func:`piezolab.metric_specs`, then any other core reports), ``digest``,
    ``warnings`` (``"; "``-joined), ``error_path`` and ``error``. A point
    core refuses is a row with its ``error`` (the ``hw-bridge`` message) and
    ``error_path``, its metrics NaN: the sweep goes on.

    Without ``client`` the points run on ``threads`` local threads (the
    machine's parallelism by default; the GIL is released while they run).
    With a ``dask.distributed.Client`` they run on its workers. Either way
    the points go in ``chunks_per_thread`` chunks per thread (default 4 on
    local threads, 2 on a cluster, whose every task costs a few ms of
    scheduling), each chunk run by core in one call that answers columns;
    the experiment goes to a cluster's workers once per client (scattered,
    and kept while it is the one swept). The rows are the same whichever
    way it ran."""
    import pandas as pd

    keys, pts = points(grid)
    texts = [_json.dumps(p) for p in pts]
    if client is None:
        n = _threads(threads)
        chunks = _chunks(texts, n * (4 if chunks_per_thread is None else int(chunks_per_thread)))
        if n == 1 or len(chunks) == 1:
            answers = [exp._native.run_points(list(c)) for c in chunks]
        else:
            with ThreadPoolExecutor(max_workers=n) as pool:
                answers = list(pool.map(lambda c: exp._native.run_points(list(c)), chunks))
    else:
        nthreads = client.nthreads()
        per = 2 if chunks_per_thread is None else int(chunks_per_thread)
        chunks = _chunks(texts, _cluster_threads(nthreads) * per)
        futures = _submit_spread(client, _dask.run_chunk, _scattered(client, exp.to_json()), chunks, nthreads)
        answers = client.gather(futures)
    return _frame(keys, pts, answers)


# The experiment last swept on each client, scattered to its workers:
# (its JSON, the future). A sweep of the same experiment again (another
# grid) sends nothing but the points.
_BASES: "weakref.WeakKeyDictionary[Any, Tuple[str, Any]]" = weakref.WeakKeyDictionary()


def _scattered(client, exp_json: str):
    """The future of ``exp_json`` on every worker of ``client``: the kept one
    when it is that experiment and still held, else a new scatter."""
    kept = _BASES.get(client)
    if kept is not None and kept[0] == exp_json and kept[1].status == "finished":
        return kept[1]
    # hash=False: a key of its own, which no other caller can release.
    (base,) = client.scatter([exp_json], broadcast=True, hash=False)
    _BASES[client] = (exp_json, base)
    return base


def _frame(keys: List[str], pts: List[Dict[str, Any]], answers) -> "Any":
    """The sweep's DataFrame from the chunks' columns (core's
    ``run_points``), built once, column by column."""
    import pandas as pd

    # The figures of metric_specs, then any other core reports (only when
    # a point ran: a sweep of refusals has the specs' columns alone).
    metric_keys = [m["key"] for m in json.loads(_native.metric_specs_json())]
    if any(a[0] for a in answers):
        metric_keys += [k for k, _ in answers[0][1] if k not in metric_keys]
    cols: Dict[str, List[Any]] = {k: [p.get(k) for p in pts] for k in keys}
    for k in metric_keys:
        cols[k] = [v for a in answers for v in dict(a[1])[k]]
    for name, i in [("digest", 2), ("warnings", 3), ("error_path", 4), ("error", 5)]:
        cols[name] = [v for a in answers for v in a[i]]
    return pd.DataFrame(cols, columns=keys + metric_keys + ["digest", "warnings", "error_path", "error"])


class TuneResult:
    """A finished PSO tuning (Sec. 4.4.3), as ``hw-bridge tune --json``
    reports it: the tuned experiment, the best values and cost, and the
    swarm's record."""

    __slots__ = ("experiment", "report", "speculation")

    def __init__(self, experiment: Experiment, report: Dict[str, Any], speculation: Dict[str, int]) -> None:
        """Wraps a tuning's answer (made by :func:`tune`)."""
        #: The experiment with the best values written into its controller.
        self.experiment = experiment
        #: Core's record: ``controller``, ``objective``, ``ranges``, ``best``, ``best_cost``, ``pso``.
        self.report = report
        #: What the batched swarm's speculation cost: batches, runs, wasted, known.
        self.speculation = speculation

    @property
    def best(self) -> Dict[str, Any]:
        """The best values, by controller key."""
        return self.report["best"]

    @property
    def best_cost(self) -> float:
        """Their cost (the objective's value)."""
        return self.report["best_cost"]

    @property
    def objective(self) -> str:
        """The cost minimised: ``itae``, ``rmste`` or ``maxte``."""
        return self.report["objective"]

    @property
    def ranges(self) -> List[Dict[str, Any]]:
        """The ranges searched, as core checked them."""
        return self.report["ranges"]

    @property
    def history(self) -> np.ndarray:
        """The global best cost after the initial evaluation and after each
        iteration (Fig. 4.7); never increases."""
        return np.asarray(self.report["pso"]["history"], dtype=float)

    @property
    def best_history(self) -> np.ndarray:
        """The global best position at the same moments, one row each
        (columns in the order of :attr:`ranges`)."""
        return np.asarray(self.report["pso"]["best_history"], dtype=float)

    @property
    def evaluations(self) -> int:
        """Particle evaluations made."""
        return self.report["pso"]["evaluations"]

    def __repr__(self) -> str:
        return f"<piezolab.TuneResult {self.report['controller']}: {self.objective} {self.best_cost:.6g} at {self.best}>"


def _ranges(ranges) -> Optional[List[Tuple[str, float, float]]]:
    if ranges is None:
        return None
    if isinstance(ranges, Mapping):
        return [(str(k), float(v[0]), float(v[1])) for k, v in ranges.items()]
    return [(str(n), float(lo), float(hi)) for n, lo, hi in ranges]


def tune(
    exp: Experiment,
    ranges=None,
    objective: str = "itae",
    population: Optional[int] = None,
    iterations: Optional[int] = None,
    seed: Optional[int] = None,
    *,
    start_from_file: bool = False,
    threads: Optional[int] = None,
    client=None,
    progress=None,
) -> TuneResult:
    """Tunes ``exp``'s controller by PSO (Sec. 4.4.3) on its simulated stage,
    as ``hw-bridge tune``.

    ``ranges``: ``{"kp": (0, 0.5), …}`` or ``[("kp", 0, 0.5), …]``; None for
    core's default ranges of the law (the safe zone (4.33)–(4.37) for PID and
    fractional PID). ``objective``: ``"itae"`` (the thesis's), ``"rmste"``
    or ``"maxte"``. ``population`` (5), ``iterations`` (15) and ``seed``
    default to the thesis's swarm. ``start_from_file``: particle 0 starts at
    the file's values.

    Without ``client`` the runs use ``threads`` threads (core's, the GIL
    released; the machine's parallelism by default). With a
    ``dask.distributed.Client`` each iteration's batch — core's exact
    speculative batches — is evaluated on the cluster's workers. Either way
    the result is the sequential swarm's, bit for bit.

    ``progress``: called after the initial evaluation and after each
    iteration with core's progress dict (``iteration``, ``iterations``,
    ``evaluations``, ``best_cost``, ``best``); returning ``False`` stops the
    swarm with the best found so far (``report["pso"]["stopped"]``)."""
    rs = _ranges(ranges)
    pop = None if population is None else int(population)
    its = None if iterations is None else int(iterations)
    sd = None if seed is None else int(seed)
    cb = None
    if progress is not None:

        def cb(text):
            return progress(json.loads(text)) is not False

    if client is None:
        rep, file_json, spec = _native.tune_run(
            exp._native, rs, str(objective), pop, its, sd, bool(start_from_file), threads, progress=cb
        )
    else:
        nthreads = client.nthreads()
        width = _cluster_threads(nthreads)
        # One future for the whole tuple (a scattered list or tuple is
        # scattered element by element), under a key of its own (hash=False:
        # a key shared by two tunings could be released by the first).
        (payload,) = client.scatter([(uuid.uuid4().hex, exp.to_json(), rs, str(objective))], broadcast=True, hash=False)

        def batch(jobs):
            # One chunk per worker thread, in particle order.
            work = [(p, b) for _, p, b in jobs]
            futures = _submit_spread(client, _dask.evaluate_chunk, payload, _chunks(work, width), nthreads)
            return [a for chunk in client.gather(futures) for a in chunk]

        rep, file_json, spec = _native.tune_run(
            exp._native, rs, str(objective), pop, its, sd, bool(start_from_file), None, batch, width, cb
        )
    return TuneResult(Experiment.from_json(file_json), json.loads(rep), json.loads(spec))

