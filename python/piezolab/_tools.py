"""Identification, analysis and the specs: core's answers shaped for Python
(numpy arrays, python-control objects)."""

from __future__ import annotations

import json
from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np

from . import _native
from ._experiment import Experiment

__all__ = [
    "ArxModel",
    "Identification",
    "identify",
    "Analysis",
    "analyze",
    "laws",
    "law",
    "param_specs",
    "metric_specs",
    "field_specs",
    "presets",
    "objectives",
]


class ArxModel:
    """The ARX model (2.1): ``A(z⁻¹) y = B(z⁻¹) u`` with
    ``A = 1 + a1 z⁻¹ + … + an z⁻ⁿ`` (2.23) and ``B = b1 z⁻¹ + … + bm z⁻ᵐ``
    (2.22), at the sample time ``ts`` (s); y in µm, u in V. The signs are the
    experiment format's: ``a`` are A's coefficients, as ``[stage.model]`` and
    a law's ``model`` table take them (:meth:`to_dict`)."""

    __slots__ = ("a", "b", "ts")

    def __init__(self, a: Sequence[float], b: Sequence[float], ts: float) -> None:
        """The model of coefficients ``a`` (of A), ``b`` (of B) at ``ts`` s."""
        #: [a1, …, an], µm/µm.
        self.a = [float(x) for x in a]
        #: [b1, …, bm], µm/V.
        self.b = [float(x) for x in b]
        #: The sample time, s.
        self.ts = float(ts)

    def to_dict(self) -> Dict[str, List[float]]:
        """``{"a": [...], "b": [...]}``: the ``model`` table of the
        experiment format (``exp.replace({"controller.model": m.to_dict()})``)."""
        return {"a": list(self.a), "b": list(self.b)}

    def polynomials(self) -> Tuple[np.ndarray, np.ndarray]:
        """(numerator, denominator) of the transfer function in z, descending
        powers: ``B(z⁻¹)·zᴸ`` and ``A(z⁻¹)·zᴸ`` with L = max(n, m)."""
        order = max(len(self.a), len(self.b))
        num = np.zeros(order + 1)
        den = np.zeros(order + 1)
        den[0] = 1.0
        den[1 : 1 + len(self.a)] = self.a
        num[1 : 1 + len(self.b)] = self.b
        return num, den

    def to_control(self):
        """The model as a discrete ``control.TransferFunction`` (python-control,
        dt = Ts), from y's µm per u's V. Needs python-control (``pip install control``)."""
        import control

        num, den = self.polynomials()
        return control.tf(num, den, self.ts)

    def __repr__(self) -> str:
        return f"ArxModel(a={self.a}, b={self.b}, ts={self.ts})"


def _poles(report: Dict[str, Any]) -> np.ndarray:
    return np.array([complex(p["re"], p["im"]) for p in report.get("poles", [])])


class Identification:
    """An identified ARX model with its fit (core's identification report,
    what ``hw-bridge identify --json`` prints), and the data it came from.

    ``report``: the ``--json`` object (``source``, ``order``,
    ``sample_time_s``, ``samples``, ``model``, ``fit_pct``,
    ``one_step_fit_pct``, ``residual_rms_um``, ``static_gain_um_per_v``,
    ``poles``, ``stable``); ``u``, ``y``, ``y_model``: the input, the
    measured output and the model's simulated output (Fig. 2.4), as arrays.
    """

    __slots__ = ("report", "u", "y", "y_model")

    def __init__(self, report: Dict[str, Any], u: np.ndarray, y: np.ndarray, y_model: np.ndarray) -> None:
        """Wraps an identification's report and data (made by :func:`identify`)."""
        #: The ``hw-bridge identify --json`` object.
        self.report = report
        #: Input u_k, V.
        self.u = u
        #: Output y_k, µm.
        self.y = y
        #: The model run on u alone from the first outputs, µm.
        self.y_model = y_model

    @property
    def model(self) -> ArxModel:
        """The least-squares model (2.1)."""
        m = self.report["model"]
        return ArxModel(m["a"], m["b"], self.report["sample_time_s"])

    @property
    def fit_pct(self) -> float:
        """Fit of the simulated output, ``100·(1 − ‖y − ŷ‖/‖y − ȳ‖)``, %."""
        return self.report["fit_pct"]

    @property
    def one_step_fit_pct(self) -> float:
        """Fit of the one-step-ahead prediction, %."""
        return self.report["one_step_fit_pct"]

    @property
    def poles(self) -> np.ndarray:
        """Roots of zⁿ A(z⁻¹) (2.23), complex."""
        return _poles(self.report)

    @property
    def stable(self) -> bool:
        """Every pole strictly inside the unit circle."""
        return self.report["stable"]

    def to_control(self):
        """The model as a discrete ``control.TransferFunction`` (dt = Ts)."""
        return self.model.to_control()

    def __repr__(self) -> str:
        n, m = self.report["order"]
        return f"<piezolab.Identification ARX({n}, {m}) from {self.report['source']}, fit {self.fit_pct:.2f} %>"


def identify(
    source: Union[Experiment, str, None] = None,
    *,
    u: Optional[Sequence[float]] = None,
    y: Optional[Sequence[float]] = None,
    ts: Optional[float] = None,
    order: Tuple[int, int] = (2, 2),
    seed: int = 1,
    duration_s: float = 5.0,
    low_v: float = 0.0,
    high_v: float = 5.0,
    hold_s: Tuple[float, float] = (0.01, 0.05),
) -> Identification:
    """Least-squares ARX identification (Sec. 2.3.2), as ``hw-bridge identify``.

    - Of a simulated stage: ``source`` an :class:`Experiment` (its
      ``[stage]`` and Ts) or a preset name (``"ps1h80"``, ``"nominal"``; the
      default), excited by the thesis's random steps: levels uniform in
      ``[low_v, high_v]``, each held ``hold_s`` (min, max) seconds, for
      ``duration_s``, drawn from ``seed``.
    - Of measured data: ``u`` (V) and ``y`` (µm) arrays at ``ts`` seconds.

    ``order`` = (n, m), the orders of A and B. Returns an
    :class:`Identification` (``.model``, ``.fit_pct``, ``.to_control()``).
    The GIL is released while it computes."""
    n, m = (int(order[0]), int(order[1]))
    if u is not None or y is not None:
        if u is None or y is None or ts is None:
            raise TypeError("identify from data needs u, y and ts")
        if source is not None:
            raise TypeError("give either a source (a simulated stage) or u, y and ts")
        ua = np.ascontiguousarray(u, dtype=np.float64)
        ya = np.ascontiguousarray(y, dtype=np.float64)
        rep, uu, yy, ym = _native.identify_data(ua, ya, float(ts), n, m)
    else:
        exp = source._native if isinstance(source, Experiment) else None
        preset = source if isinstance(source, str) else None
        if source is not None and exp is None and preset is None:
            raise TypeError("source: an Experiment or a preset name")
        rep, uu, yy, ym = _native.identify_sim(
            exp, preset, int(seed), None if ts is None else float(ts), n, m,
            float(duration_s), float(low_v), float(high_v), float(hold_s[0]), float(hold_s[1]),
        )
    return Identification(json.loads(rep), uu, yy, ym)


class Analysis:
    """The closed-loop analysis of an experiment's controller on its nominal
    model (core's analysis report, what ``hw-bridge analyze --json``
    prints): plant poles and zeros, the closed loop's polynomials, poles,
    stability and frequency responses W_c, W_pin, W_pout, the error
    dynamics, and Theorems 3.1 and 3.3's numbers.

    ``report`` is the whole ``--json`` object; the properties give its
    parts as numpy arrays and python-control objects."""

    __slots__ = ("report", "_numerators")

    def __init__(self, report: Dict[str, Any], numerators: Optional[Dict[str, Any]] = None) -> None:
        """Wraps an analysis report (made by :func:`analyze`)."""
        #: The ``hw-bridge analyze --json`` object.
        self.report = report
        self._numerators = numerators

    def transfer_function(self, name: str = "wc"):
        """A closed-loop transfer function as a discrete
        ``control.TransferFunction`` (dt = Ts): ``"wc"`` = y/y_d (2.49),
        ``"wpin"`` = y/p_in (2.50), ``"wpout"`` = y/p_out (2.51), core's
        numerators over the characteristic polynomial P = A R + B S. None
        for a nonlinear law. Needs python-control."""
        if self._numerators is None:
            return None
        import control

        num, den = _z_polynomials(self._numerators[name], self.report["closed_loop"]["characteristic"])
        return control.tf(num, den, self.report["sample_time_s"])

    @property
    def model(self) -> ArxModel:
        """The nominal model the analysis used."""
        m = self.report["model"]
        return ArxModel(m["a"], m["b"], self.report["sample_time_s"])

    @property
    def plant(self):
        """The nominal plant as a discrete ``control.TransferFunction`` (dt = Ts)."""
        return self.model.to_control()

    @property
    def plant_poles(self) -> np.ndarray:
        """The plant's poles, complex."""
        return np.array([complex(p["re"], p["im"]) for p in self.report["plant_poles"]])

    @property
    def linear(self) -> bool:
        """True when the law has a linear closed loop on the model (an
        R-S-T form); a nonlinear law's report says so in ``notes``."""
        return self.report.get("closed_loop") is not None

    @property
    def closed_loop_poles(self) -> Optional[np.ndarray]:
        """The closed loop's poles (None for a nonlinear law)."""
        cl = self.report.get("closed_loop")
        if cl is None:
            return None
        return np.array([complex(p["re"], p["im"]) for p in cl["poles"]])

    @property
    def stable(self) -> Optional[bool]:
        """The closed loop is stable (None for a nonlinear law)."""
        cl = self.report.get("closed_loop")
        return None if cl is None else cl["stable"]

    @property
    def frequency(self) -> Optional[Dict[str, np.ndarray]]:
        """The frequency responses as arrays: ``hz``, and for each of ``wc``
        (reference to output), ``wpin`` (input disturbance to output) and
        ``wpout`` (output disturbance to output) ``<name>_db`` and
        ``<name>_deg``. None for a nonlinear law."""
        cl = self.report.get("closed_loop")
        if cl is None:
            return None
        f = cl["frequency"]
        out = {"hz": np.asarray(f["hz"], dtype=float)}
        for k in ("wc", "wpin", "wpout"):
            out[f"{k}_db"] = np.asarray(f[k]["magnitude_db"], dtype=float)
            out[f"{k}_deg"] = np.asarray(f[k]["phase_deg"], dtype=float)
        return out

    @property
    def notes(self) -> List[str]:
        """What the analysis could not do, and why."""
        return list(self.report.get("notes", []))

    def __repr__(self) -> str:
        st = {None: "nonlinear", True: "stable", False: "UNSTABLE"}[self.stable]
        return f"<piezolab.Analysis {self.report['controller']}: {st}>"


def _z_polynomials(num: Dict[str, Any], den: Dict[str, Any]) -> Tuple[np.ndarray, np.ndarray]:
    """Two polynomials of core's form ``Σ c[i] q^(lo + i)`` (q = z⁻¹) as
    numerator and denominator in z, descending powers: both multiplied by
    zᴷ, K their highest power of q."""
    top = max(p["lo"] + len(p["c"]) - 1 for p in (num, den))
    low = min(p["lo"] for p in (num, den))
    out = []
    for p in (num, den):
        z = np.zeros(top - low + 1)
        for i, c in enumerate(p["c"]):
            # q^(lo+i) zᴷ = z^(K-lo-i): index from the highest power of z.
            z[p["lo"] + i - low] = c
        out.append(z)
    return out[0], out[1]


def analyze(
    exp: Experiment,
    *,
    epsilon_um: float = 0.0,
    points: int = 200,
    f_min_hz: float = 1.0,
    impulse_samples: int = 200,
    adapted: bool = False,
) -> Analysis:
    """Closed-loop analysis of ``exp``'s controller on its nominal model, as
    ``hw-bridge analyze``: ``epsilon_um`` is ε (3.6), the bound on the
    disturbance-estimate error used by the DSMC and PPF-DSMC numbers;
    ``points`` log-spaced frequencies from ``f_min_hz`` to Nyquist;
    ``impulse_samples`` samples of the impulse responses; ``adapted``: the
    pseudo MPC analysed with the RLS estimate reached at the end of a run."""
    rep, nums = _native.analyze(exp._native, float(epsilon_um), int(points), float(f_min_hz), int(impulse_samples), bool(adapted))
    return Analysis(json.loads(rep), json.loads(nums))


def laws() -> List[Dict[str, Any]]:
    """Every control law of core's registry: ``kind``, ``title``,
    ``equations`` (where in the thesis), ``params`` (each parameter's spec:
    name, symbol, kind, default, range, unit, equation, doc) and
    ``signals`` (each signal's spec: name, symbol, unit, equation, doc)."""
    return json.loads(_native.laws_json())


def law(kind: str) -> Dict[str, Any]:
    """The law ``kind`` of :func:`laws` (KeyError when there is none)."""
    for x in laws():
        if x["kind"] == kind:
            return x
    raise KeyError(f"unknown controller {kind!r} (expected one of: {', '.join(l['kind'] for l in laws())})")


def param_specs(kind: Optional[str] = None) -> Dict[str, List[Dict[str, Any]]]:
    """Every ``ParamSpec`` of core: each law's parameters by kind (or only
    ``kind``'s), plus the fixed tables' fields under ``"run"``, ``"stage"``,
    ``"disturbance"``, ``"component"``, ``"reference.<kind>"``,
    ``"stage.<model table>"`` and ``"stage.creep_model"``."""
    if kind is not None:
        return {kind: law(kind)["params"]}
    out: Dict[str, List[Dict[str, Any]]] = {x["kind"]: x["params"] for x in laws()}
    fs = field_specs()
    for k in ("run", "stage", "disturbance", "component"):
        out[k] = fs[k]
    for ref_kind, specs in fs["reference"]:
        out[f"reference.{ref_kind}"] = specs
    for _model, table, specs in fs["hysteresis"]:
        out[f"stage.{table}"] = specs
    out["stage.creep_model"] = fs["creep"]
    return out


def field_specs() -> Dict[str, Any]:
    """The specs of the experiment file's fixed tables, as core declares
    them: ``run``, ``stage``, ``disturbance``, ``reference`` (``[kind,
    specs]`` pairs), ``component``, ``hysteresis`` (``[model, table,
    specs]``) and ``creep``."""
    return json.loads(_native.field_specs_json())


def metric_specs() -> List[Dict[str, Any]]:
    """The run's figures (the keys of ``RunResult.metrics``): ``key``,
    ``label``, ``unit``, ``equation``, ``doc``, in the lab's order."""
    return json.loads(_native.metric_specs_json())


def presets() -> List[str]:
    """The simulated stage's presets (``stage.preset``), in core's order."""
    return list(_native.presets())


def objectives() -> List[str]:
    """The tuning objectives (``itae``, ``rmste``, ``maxte``), in core's order."""
    return list(_native.objectives())
