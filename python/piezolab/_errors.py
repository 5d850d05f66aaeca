"""piezolab's exceptions: a refused input, a failed tuning, an internal error."""

from __future__ import annotations

__all__ = ["ConfigError", "TuneError", "InternalError"]


class ConfigError(ValueError):
    """An experiment, a change or an option refused by piezolab's core.

    ``str(err)`` is the message ``hw-bridge`` prints after ``hw-bridge: ``
    for the same input (``controller.kp = -1: out of range, allowed [0, 1e12]``);
    ``err.path`` is the dotted key at fault (``"controller.kp"``), the key the
    lab highlights.
    """

    def __init__(self, message: str, path: str = "") -> None:
        super().__init__(message)
        #: The dotted path of the key at fault, e.g. ``"controller.kp"``.
        self.path = path

    def __reduce__(self):
        # Picklable with its path (a refusal raised on a Dask worker).
        return (type(self), (str(self), self.path))


class TuneError(RuntimeError):
    """A tuning stopped without a result: its evaluator failed for good."""


class InternalError(RuntimeError):
    """A defect in piezolab (a panic in its Rust core), caught at the
    boundary: the interpreter lives on. Please report it with the input."""
