"""Input errors shared by every drumrheo layer.

``InputError`` names the field, its value and the valid range, so that bad input is
refused with a message a physicist can act on, before any solver or engine starts.
It lives in ``continuum`` because ``continuum`` must never import ``harness``; the
harness imports it from here.
"""
from __future__ import annotations

import math
from typing import Any


class InputError(ValueError):
    """A parameter outside its valid range.

    Attributes
    ----------
    field : str     dotted name of the parameter (e.g. ``grains.diameter``)
    value : Any     the offending value
    valid : str     human-readable valid range (e.g. ``0 < d <= 0.05 m``)
    """

    def __init__(self, field: str, value: Any, valid: str, why: str = ""):
        self.field, self.value, self.valid, self.why = field, value, valid, why
        msg = f"{field} = {value!r} is invalid; valid: {valid}"
        if why:
            msg += f" ({why})"
        super().__init__(msg)


def check_range(field: str, value: Any, lo: float | None = None, hi: float | None = None,
                lo_open: bool = True, hi_open: bool = False, unit: str = "") -> float:
    """Return ``float(value)`` if lo <(=) value <(=) hi and finite, else raise InputError."""
    lo_s = "" if lo is None else f"{lo:g} {'<' if lo_open else '<='} "
    hi_s = "" if hi is None else f" {'<' if hi_open else '<='} {hi:g}"
    valid = f"{lo_s}{field.split('.')[-1]}{hi_s}" + (f" [{unit}]" if unit else "")
    if lo is None and hi is None:
        valid = "a finite number" + (f" [{unit}]" if unit else "")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(field, value, valid, "not a number") from None
    if not math.isfinite(v):
        raise InputError(field, value, valid, "not finite")
    if lo is not None and (v < lo or (lo_open and v == lo)):
        raise InputError(field, value, valid)
    if hi is not None and (v > hi or (hi_open and v == hi)):
        raise InputError(field, value, valid)
    return v


class ComputationFailed(RuntimeError):
    """A computation that started on valid input and could not finish (an engine run that
    failed, a disk that filled up): the CLI prints it on one line and exits 3."""


def one_line(text: str, limit: int = 400) -> str:
    """``text`` on one line (library messages such as HDF5's span several), shortened."""
    s = " ".join(str(text).split())
    return s if len(s) <= limit else s[:limit - 3] + "..."
