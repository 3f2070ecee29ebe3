"""The valid range of every numeric option of every command, checked before any work starts.

One table, keyed by the command as typed (``phase``, ``continuum linear``, ``bench dem``) and
the option's dest. A value outside its range is an :class:`InputError` naming the option
(``--n-boot``), the value and the range: one line, exit 2 (``harness.cli.main``). argparse's
``type=float`` accepts ``nan`` and ``inf``: every float rule also requires a finite value.
Checks that need the data (a frequency below the Nyquist frequency of the file, a feature
diameter below the image size) are made where the data is read.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass

from continuum.tools.errors import InputError


@dataclass(frozen=True)
class Num:
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    integer: bool = False
    odd: bool = False
    even: bool = False
    auto: bool = False          # the string 'auto' is allowed too

    def describe(self, name: str) -> str:
        kind = "an odd integer" if self.odd else "an even integer" if self.even else \
            "an integer" if self.integer else "a finite number"
        lo = "" if self.lo is None else f"{self.lo:g} {'<' if self.lo_open else '<='} "
        hi = "" if self.hi is None else f" {'<' if self.hi_open else '<='} {self.hi:g}"
        rng = f"{lo}{name}{hi}" if (lo or hi) else ""
        return f"{kind}{' with ' + rng if rng else ''}{' or auto' if self.auto else ''}"

    def check(self, opt: str, v) -> None:
        if v is None or (self.auto and v == "auto"):
            return
        valid = self.describe(opt.lstrip("-"))
        try:
            x = float(v)
        except (TypeError, ValueError):
            raise InputError(opt, v, valid) from None
        if not math.isfinite(x):
            raise InputError(opt, v, valid, "not finite")
        if (self.integer or self.odd or self.even) and x != int(x):
            raise InputError(opt, v, valid)
        if self.odd and int(x) % 2 == 0 or self.even and int(x) % 2 == 1:
            raise InputError(opt, v, valid)
        if self.lo is not None and (x < self.lo or (self.lo_open and x == self.lo)):
            raise InputError(opt, v, valid)
        if self.hi is not None and (x > self.hi or (self.hi_open and x == self.hi)):
            raise InputError(opt, v, valid)


POS = Num(0, None, lo_open=True)
NONNEG = Num(0, None)
FRAC = Num(0, 1, lo_open=True, hi_open=True)
PROB = Num(0, 1, lo_open=True)
DEG = Num(0, 90, lo_open=True, hi_open=True)
BOOT = Num(10, 1_000_000, integer=True)
SEED = Num(0, 2**32 - 1, integer=True)
WORKERS = Num(1, 256, integer=True)
FREQ = Num(0, 1e4, lo_open=True)                      # Hz
CORES = None                                          # filled in: 1 .. os.cpu_count()

_CAMERA = {"fps": Num(0, 1e6, lo_open=True), "duration": POS, "mm_per_px": POS,
           "width": Num(1, 100_000, integer=True), "height": Num(1, 100_000, integer=True),
           "min_visible": PROB, "oversample": Num(1, 16, integer=True), "start": NONNEG}
_LAYER = {"d": Num(0, 0.05, lo_open=True), "theta": DEG, "h": Num(0, 10, lo_open=True),
          "mu_s": Num(0, 10, lo_open=True), "mu_2": Num(0, 10, lo_open=True),
          "i0": Num(0, 100, lo_open=True), "rho_p": Num(1, 1e5), "phi": PROB,
          "g": Num(0, 1000, lo_open=True)}
_SOLVE = {"cells": Num(4, 100_000, integer=True, auto=True),
          "steps_per_period": Num(8, 1_000_000, integer=True, auto=True),
          "epsilon": NONNEG, "max_periods": Num(1, 1e6, integer=True),
          "amplitude_ratio": POS, "amplitude_velocity": POS, "amplitude_displacement": POS,
          "phase": Num(-1e3, 1e3), "freq": FREQ, "nt": Num(4, 4096, even=True, auto=True)}
_SWEEP = {"n_freq": Num(1, 10_000, integer=True), "cells": Num(4, 100_000, integer=True,
                                                                 auto=True),
          "nt": Num(4, 4096, even=True, auto=True), "workers": WORKERS, "phi": PROB}

RULES: dict[str, dict[str, Num | str]] = {
    "run": {"np": "cores"},
    "sweep": {"jobs": Num(1, 64, integer=True),      # --np <= cores for local runs: cmd_sweep
              "np": Num(1, 100_000, integer=True)},
    "demo": {"np": "cores"},
    "calibrate": {"target_deg": Num(0, 60, lo_open=True), "tol_deg": Num(0, 10, lo_open=True),
                  "step": Num(0, 1, lo_open=True), "max_evals": Num(2, 10_000, integer=True)},
    "crosscheck": {"blocks": Num(2, 1000, integer=True), "skip": Num(0, 1e4, hi_open=True)},
    "soak": {"jobs": Num(1, 64, integer=True), "minutes": Num(0, 1440, lo_open=True),
             "seed": SEED, "requeue": Num(0, 100, integer=True),
             "every": Num(0, 3600, lo_open=True), "max_kills": Num(1, 100_000, integer=True)},
    "tracks": dict(_CAMERA),
    "compare": dict(_CAMERA, n_boot=BOOT),
    "drum-campaign": {"n_boot": BOOT, "window": POS, "top_depth": Num(0, 10, lo_open=True)},
    "phase": {"n_boot": BOOT, "ci": FRAC, "seed": SEED, "n_freq": Num(1, 8, integer=True),
              "freq": FREQ, "theta": DEG, "mu": Num(0, 100, lo_open=True)},
    "track": {"diameter": Num(3, 201, odd=True), "minmass": NONNEG, "separation": POS,
              "percentile": Num(0, 100, hi_open=True), "search_range": POS,
              "memory": Num(0, 10_000, integer=True), "fps": Num(0, 1e6, lo_open=True),
              "mm_per_px": POS, "stitch_gap": Num(0, 10_000, integer=True)},
    "continuum steady": dict(_LAYER, band_samples=Num(2, 10_000, integer=True)),
    "continuum linear": {"tau": Num(0, 1e6, lo_open=True)},
    "continuum response": dict(_LAYER, **_SOLVE, band_samples=Num(2, 10_000, integer=True)),
    "continuum periodic": dict(_LAYER, **_SOLVE, band_samples=Num(2, 10_000, integer=True)),
    "continuum drum": {"freq": Num(0, 1000, lo_open=True), "A": Num(0, 100),
                       "rigid_gd": Num(0, 1e4)},
    "continuum sweep": dict(_SWEEP),
    "continuum collapse": dict(_SWEEP),
    "continuum fit": {"freq": FREQ, "dphi": Num(-10, 10), "dphi_err": POS, "u_top": POS,
                      "theta": DEG, "g": Num(0, 1000, lo_open=True), "rel_cut": POS,
                      "n_boot": BOOT},
    "bench dem": {"repeats": Num(1, 1000, integer=True), "steps": Num(1, 10**8, integer=True)},
    "bench tracker": {"frames": Num(20, 10**6, integer=True),
                      "repeats": Num(1, 1000, integer=True),
                      "timing_frames": Num(1, 10**6, integer=True), "seed": SEED,
                      "bright_frames": Num(20, 10**6, integer=True)},
    "bench continuum": {"workers": WORKERS},
    "bench coarse": {"grains": Num(10, 10**7, integer=True), "repeats": Num(1, 1000, integer=True)},
}


# outputs: "file" (a file to write; its folder is made if needed) or "dir" (a folder)
OUTPUTS: dict[str, dict[str, str]] = {
    "run": {"runs_dir": "dir"}, "sweep": {"runs_dir": "dir"}, "demo": {"runs_dir": "dir"},
    "soak": {"runs_dir": "dir", "reference": "dir", "out": "file", "summary": "file"},
    "drum-figures": {"out": "dir"}, "layer-campaign verdict": {"out": "dir"}, "layer-campaign law-update": {"out": "file"},
    "layer-campaign figures": {"out": "dir"},
    "deck": {"out": "dir"}, "tracks": {"out": "file", "csv": "dir"}, "phase": {"plot": "file"},
    "compare": {"out": "dir"}, "segregation": {"out": "dir", "summary": "file"}, "track": {"out": "file"},
    "drum-campaign": {"out": "dir", "tracks_dir": "dir"},
    "continuum linear": {"plot": "file"}, "continuum response": {"plot": "file"},
    "continuum sweep": {"out": "dir"}, "continuum collapse": {"out": "dir", "png": "file"},
    "continuum fit": {"plot": "file"}, "bench dem": {"out": "dir"},
    "bench tracker": {"out_dir": "dir"}, "bench continuum": {"out": "dir"},
    "bench coarse": {"out": "dir"},
}


def check_output(opt: str, path, kind: str) -> None:
    """An output the command can write: not a folder where a file goes (nor a file where a
    folder goes), under a folder that exists or can be made, and writable (tried)."""
    import tempfile
    from pathlib import Path
    p = Path(path)
    if kind == "file" and p.is_dir():
        raise InputError(opt, str(path), "a file name to write (this is a folder)")
    if kind == "dir" and p.exists() and not p.is_dir():
        raise InputError(opt, str(path), "a folder (this is a file)")
    anc = p.parent if kind == "file" else p
    anc = anc.absolute()
    while not anc.exists():
        anc = anc.parent
    if not anc.is_dir():
        raise InputError(opt, str(path), "a path under a folder",
                         f"{anc} is a file, not a folder")
    try:
        with tempfile.NamedTemporaryFile(dir=anc, prefix=".drumrheo-probe-"):
            pass
    except OSError as exc:
        raise InputError(opt, str(path), "a location this user can write",
                         f"{anc}: {exc.strerror or exc}") from None


def command_of(args) -> str:
    parts = [getattr(args, "command", None)]
    for sub in ("continuum_command", "target", "layer_action"):
        if getattr(args, sub, None):
            parts.append(getattr(args, sub))
    return " ".join(p for p in parts if p)


def check_args(args) -> None:
    """Raise InputError for the first option of ``args`` outside its range."""
    cmd = command_of(args)
    for dest, kind in OUTPUTS.get(cmd, {}).items():
        v = getattr(args, dest, None)
        if v is not None:
            check_output("--" + dest.replace("_", "-") if dest != "runs_dir" else "--runs-dir",
                         v, kind)
    rules = RULES.get(cmd, {})
    for dest, rule in rules.items():
        if not hasattr(args, dest):
            continue
        v = getattr(args, dest)
        opt = "--" + dest.replace("_", "-")
        if rule == "cores":
            cores = os.cpu_count() or 1
            if v is not None and (isinstance(v, bool) or not isinstance(v, int)
                                  or not 1 <= v <= cores):
                raise InputError(opt, v, f"an integer from 1 to {cores} (the core count)")
            continue
        for x in (v if isinstance(v, (list, tuple)) else [v]):
            rule.check(opt, x)
