"""piezolab: discrete-time tracking control of piezo-actuated stages, from Python.

The same Rust core as ``hw-bridge`` and the browser lab (the same file gives
the same digest everywhere): the simulated stage with hysteresis, creep and
external forces; every control law of the thesis (PID, MPC, pseudo MPC,
DSMC, DISMC, PPF-DSMC, fractional PI^λD^μ, DFISMC); least-squares
identification, closed-loop analysis and PSO tuning.

Start here::

    import piezolab
    exp = piezolab.Experiment.from_file("examples/sine-pid.toml")
    r = exp.run()                      # r.metrics, r.digest, r.trace (numpy)
    exp2 = exp.replace({"controller.kp": 0.3})
    df = piezolab.sweep(exp, {"controller.kp": [0.1, 0.2, 0.3], "stage.seed": range(10)})
    t = piezolab.tune(exp, population=5, iterations=15, seed=1)

- :class:`Experiment`, :class:`RunResult`: the experiment format and runs.
- :func:`identify`, :func:`analyze`: ARX identification, closed-loop analysis
  (python-control objects through ``.to_control()`` / ``.plant``).
- :func:`tune`, :func:`sweep`: PSO tuning and parameter sweeps, on local
  threads or on a ``dask.distributed.Client``'s workers.
- :func:`laws`, :func:`param_specs`, :func:`metric_specs`,
  :func:`field_specs`, :func:`presets`, :func:`objectives`: core's specs.
- :class:`ConfigError` (a ``ValueError``, with ``.path``): a refused input.
"""

from ._errors import ConfigError, InternalError, TuneError
from ._experiment import Experiment, ExperimentWarning, RunResult
from ._native import __version__
from ._parallel import TuneResult, points, sweep, tune
from ._tools import (
    Analysis,
    ArxModel,
    Identification,
    analyze,
    field_specs,
    identify,
    law,
    laws,
    metric_specs,
    objectives,
    param_specs,
    presets,
)

__all__ = [
    "Analysis",
    "ArxModel",
    "ConfigError",
    "Experiment",
    "ExperimentWarning",
    "Identification",
    "InternalError",
    "RunResult",
    "TuneError",
    "TuneResult",
    "__version__",
    "analyze",
    "field_specs",
    "identify",
    "law",
    "laws",
    "metric_specs",
    "objectives",
    "param_specs",
    "points",
    "presets",
    "sweep",
    "tune",
]
