"""Experiments and runs: the experiment format (``docs/experiment-format.md``)
read, validated and run by piezolab's core."""

from __future__ import annotations

import json
import os
from typing import Any, Dict, List, Mapping, Optional

from . import _json
from ._native import NativeExperiment

__all__ = ["Experiment", "RunResult", "ExperimentWarning"]


class ExperimentWarning(tuple):
    """A condition a theorem's guarantee needs but the experiment does not
    meet (the run goes on): ``(code, path, message)``, as ``run --json``
    reports it in ``warnings``."""

    __slots__ = ()

    def __new__(cls, code: str, path: str, message: str) -> "ExperimentWarning":
        return tuple.__new__(cls, (code, path, message))

    @property
    def code(self) -> str:
        """A stable short name, e.g. ``"ksw-window-empty"``."""
        return self[0]

    @property
    def path(self) -> str:
        """The dotted key or table the warning is about, e.g. ``"controller.k_sw"``."""
        return self[1]

    @property
    def message(self) -> str:
        """The full message, with the numbers and the equation."""
        return self[2]

    def __repr__(self) -> str:
        return f"ExperimentWarning(code={self.code!r}, path={self.path!r}, message={self.message!r})"


class Experiment:
    """A validated experiment: one stage, one reference, one controller and
    the run settings, every value checked once by piezolab's core.

    Make one with :meth:`from_file`, :meth:`from_toml`, :meth:`from_json`,
    :meth:`from_dict` or :meth:`default`; it never changes (:meth:`replace`
    gives a new one). A refused input raises :class:`piezolab.ConfigError`
    with the key's ``path`` and the message ``hw-bridge`` prints.

    >>> import piezolab
    >>> exp = piezolab.Experiment.default()          # PID on the thesis's sine
    >>> r = exp.replace({"controller.kp": 0.3}).run()
    >>> r.metrics["rmste_um"], r.digest               # doctest: +SKIP
    """

    __slots__ = ("_native",)

    def __init__(self, native: NativeExperiment) -> None:
        """Wraps a native experiment (use the ``from_*`` constructors)."""
        if not isinstance(native, NativeExperiment):
            raise TypeError(
                "Experiment(...) takes no file: use Experiment.from_file, from_toml, "
                "from_json, from_dict or default"
            )
        self._native = native

    # -- constructors -----------------------------------------------------

    @classmethod
    def from_file(cls, path: "os.PathLike[str] | str") -> "Experiment":
        """Reads an experiment file (TOML, or JSON when its text starts with
        ``{``), as ``hw-bridge run FILE`` does: a ``reference.file`` CSV is
        read relative to the file's folder. The same file gives the same
        digest as ``hw-bridge run``."""
        path = os.fspath(path)
        with open(path, encoding="utf-8") as f:
            text = f.read()
        base = os.path.dirname(os.path.abspath(path))
        return cls(NativeExperiment.parse(text, None, base))

    @classmethod
    def from_toml(cls, text: str, *, base: "os.PathLike[str] | str | None" = None) -> "Experiment":
        """Parses TOML text (``base``: the folder a ``reference.file`` is read from)."""
        return cls(NativeExperiment.parse(text, "toml", _base(base)))

    @classmethod
    def from_json(cls, text: str, *, base: "os.PathLike[str] | str | None" = None) -> "Experiment":
        """Parses JSON text (the keys and tables of the TOML spelling)."""
        return cls(NativeExperiment.parse(text, "json", _base(base)))

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], *, base: "os.PathLike[str] | str | None" = None) -> "Experiment":
        """Reads a dict of the experiment format's tables (``{"run": {...},
        "stage": {...}, "reference": {...}, "controller": {"kind": "pid",
        ...}}``; absent keys take their defaults), as :meth:`to_dict` gives.
        A refusal's message places a key by its line in the dict's JSON
        spelling (``json.dumps(d, indent=2)``)."""
        return cls(NativeExperiment.parse(_json.dumps(d, indent=2), "json", _base(base)))

    @classmethod
    def default(cls) -> "Experiment":
        """The default experiment: PID on the thesis's standard sine, the
        simulated PS1H80 stage, Ts = 0.5 ms, 2 s."""
        from ._native import default_json

        return cls.from_json(default_json())

    # -- the file ---------------------------------------------------------

    def to_dict(self) -> Dict[str, Any]:
        """The file as a dict, every absent key at its default (what
        :meth:`from_dict` reads back to the same experiment)."""
        return json.loads(self._native.to_json())

    def to_json(self) -> str:
        """The file as JSON text."""
        return self._native.to_json()

    def to_toml(self) -> str:
        """The file as TOML text (what ``hw-bridge run`` reads)."""
        return self._native.to_toml()

    def replace(self, changes: Optional[Mapping[str, Any]] = None, **kwargs: Any) -> "Experiment":
        """A new experiment with some keys changed, validated again; this one
        is untouched.

        ``changes`` maps dotted keys to values:
        ``exp.replace({"controller.lambda": 0.5, "stage.seed": 3})``; a list
        element by its index (``"stage.disturbance.0.at_s"``); a whole table
        too (``{"controller": {"kind": "dsmc"}}``). Keyword arguments add
        changes whose key has no dot (rarely useful). Raises
        :class:`piezolab.ConfigError` naming the key at fault."""
        all_changes: Dict[str, Any] = dict(changes or {})
        all_changes.update(kwargs)
        return Experiment(self._native.replace(_json.dumps(all_changes)))

    # -- facts ------------------------------------------------------------

    @property
    def samples(self) -> int:
        """Samples of the run, N = round(D/Ts)."""
        return self._native.samples

    @property
    def ts(self) -> float:
        """The sample time Ts, s."""
        return self._native.ts

    @property
    def controller(self) -> str:
        """The controller's kind, e.g. ``"pid"``."""
        return self._native.controller_kind

    @property
    def warnings(self) -> List[ExperimentWarning]:
        """The validation's warnings (the run goes on): reference, law design, model mismatch."""
        return [ExperimentWarning(*w) for w in self._native.warnings]

    # -- running ----------------------------------------------------------

    def run(self, trace: bool = True) -> "RunResult":
        """Runs the experiment on its simulated stage, to the end.

        Returns a :class:`RunResult`: ``.metrics`` (the ``run --json``
        metrics), ``.digest``, ``.warnings`` and, with ``trace=True``,
        ``.trace``: numpy arrays named as the columns of ``run --csv``
        (``t_s``, ``y_d_um``, ``y_um``, ``u_v``, ``e_um``, then the law's
        signals). ``trace=False`` keeps no trace: constant memory, for long
        runs (up to 72 M samples) and sweeps. The GIL is released while the
        run computes, so Python threads run experiments in parallel."""
        summary, stopped, cols = self._native.run(bool(trace))
        return RunResult(json.loads(summary), stopped, None if cols is None else dict(cols))

    # -- Python's habits ----------------------------------------------------

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Experiment):
            return NotImplemented
        return self.to_json() == other.to_json()

    def __hash__(self) -> int:
        return hash(self.to_json())

    def __reduce__(self):
        # Pickled as its JSON text (a Dask task's argument, say).
        return (Experiment.from_json, (self.to_json(),))

    def __repr__(self) -> str:
        d = self.to_dict()
        ref = d.get("reference", {}).get("kind", "?")
        stage = d.get("stage", {}).get("preset", "?")
        return (
            f"<piezolab.Experiment {self.controller} on {stage}, {ref} reference, "
            f"{self.samples} samples at Ts = {self.ts * 1e3:g} ms>"
        )


def _base(base: "os.PathLike[str] | str | None") -> Optional[str]:
    return None if base is None else os.fspath(base)


class RunResult:
    """A finished run: what ``hw-bridge run --json`` prints, and the trace.

    Attributes: ``summary`` (the whole ``run --json`` object), ``metrics``,
    ``digest``, ``warnings``, ``samples``, ``controller``, ``stage``,
    ``stopped`` (why the run stopped early, or None) and ``trace`` (a dict
    of numpy arrays named as ``run --csv``'s columns, or None for a run
    without trace).
    """

    __slots__ = ("summary", "stopped", "trace")

    def __init__(self, summary: Dict[str, Any], stopped: Optional[str], trace: Optional[Dict[str, Any]]) -> None:
        """Wraps a run's summary and trace (made by :meth:`Experiment.run`)."""
        #: The ``run --json`` object: controller, samples, metrics, warnings, stage, digest, trips.
        self.summary = summary
        #: Why the run stopped before its last sample (a safety trip), or None.
        self.stopped = stopped
        #: The trace: column name -> numpy array, in ``run --csv``'s order; None without trace.
        self.trace = trace

    @property
    def metrics(self) -> Dict[str, Optional[float]]:
        """The run's figures, the keys of ``run --json``'s ``metrics``
        (``rmste_um``, ``maxte_um``, ``itae``, …; None where a figure does not
        apply, e.g. ``overshoot_pct`` of a sine). Their specs: :func:`piezolab.metric_specs`."""
        return self.summary["metrics"]

    @property
    def digest(self) -> str:
        """The trace digest, 16 hex digits: the same as ``hw-bridge run``,
        the lab and the Cortex-M7 give for the same file."""
        return self.summary["digest"]

    @property
    def warnings(self) -> List[str]:
        """The run's warnings, as ``run --json`` lists them."""
        return list(self.summary["warnings"])

    @property
    def samples(self) -> int:
        """Samples the run made."""
        return self.summary["samples"]

    @property
    def controller(self) -> str:
        """The controller's kind."""
        return self.summary["controller"]

    @property
    def stage(self) -> str:
        """The stage it ran on, e.g. ``"sim:ps1h80"``."""
        return self.summary["stage"]

    def _need_trace(self) -> Dict[str, Any]:
        if self.trace is None:
            raise ValueError("this run kept no trace: run it with trace=True")
        return self.trace

    def to_pandas(self):
        """The trace as a pandas DataFrame, one column per ``run --csv``
        column, indexed by sample. Needs pandas."""
        import pandas as pd

        return pd.DataFrame(self._need_trace())

    def plot(self, ax=None):
        """Plots y_d and y over time, and the error below (matplotlib,
        imported only now). Returns the figure."""
        import matplotlib.pyplot as plt

        tr = self._need_trace()
        if ax is None:
            fig, (ax, ax_e) = plt.subplots(2, 1, sharex=True, figsize=(8, 5))
        else:
            fig, ax_e = ax.figure, None
        ax.plot(tr["t_s"], tr["y_d_um"], label="y_d")
        ax.plot(tr["t_s"], tr["y_um"], label="y")
        ax.set_ylabel("µm")
        ax.legend()
        ax.set_title(f"{self.controller} on {self.stage}: RMSTE {self.metrics['rmste_um']:.4g} µm")
        if ax_e is not None:
            ax_e.plot(tr["t_s"], tr["e_um"], color="C3")
            ax_e.set_ylabel("e (µm)")
            ax_e.set_xlabel("t (s)")
        return fig

    def __repr__(self) -> str:
        m = self.metrics
        traced = "traced" if self.trace is not None else "untraced"
        return (
            f"<piezolab.RunResult {self.controller} on {self.stage}, {self.samples} samples "
            f"({traced}), RMSTE {m['rmste_um']:.4g} µm, digest {self.digest}>"
        )
