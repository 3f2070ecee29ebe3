"""Calibrate one grain or wall parameter of a drum spec to a target dynamic angle.

Each evaluation is a drum run in the run store (``harness.dem.runner.run_spec``): a run is
named by its spec's digest, so an evaluation already done is read back, a killed one resumes,
and a killed calibration run again repeats exactly the same sequence of evaluations (the
root finder is deterministic given the values, and the parameter is rounded to ``step``
before the spec is built, so the digests repeat).

Optimiser: ``scipy.optimize.brentq`` on theta(x) - target over a bracket. Why Brent rather than
a Bayesian optimiser (scikit-optimize, optuna): the target is one number (the dynamic angle)
set mainly by one parameter, the angle is monotone in grain sliding friction over the range
of interest, and each evaluation costs minutes of CPU; a bracketing root finder with inverse
quadratic steps converges in a handful of evaluations and cannot leave the bracket, where a
Bayesian optimiser spends 10-20 evaluations mapping a 1-D function. The search stops as soon
as |theta - target| <= ``stop_deg`` (half the tolerance by default, leaving room for the
measured angle's own standard error, which is recorded for every evaluation).

The dynamic angle is ``harness.tracks.flowstate.dynamic_angle`` (the free-surface line fitted
over the central 60 % of the chord in every 5th frame, averaged over the record; error from
block means), the same estimator as the flow state's theta (``flowstate.surface_of_fits``).
"""
from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from continuum.tools.errors import ComputationFailed, InputError
from continuum.tools.io import atomic_write_text


@dataclass
class Evaluation:
    value: float
    name: str
    digest: str
    theta_deg: float
    theta_se_deg: float
    n_frames: int
    cpu_min: float
    state: str = "done"

    def to_dict(self) -> dict:
        return {k: getattr(self, k) for k in ("value", "name", "digest", "theta_deg",
                                               "theta_se_deg", "n_frames", "cpu_min", "state")}


class _Converged(Exception):
    def __init__(self, x):
        self.x = x


@dataclass
class Calibration:
    base_name: str
    param: str
    target_deg: float
    tol_deg: float
    stop_deg: float
    bracket: tuple
    step: float
    runs_dir: str
    evaluations: list = field(default_factory=list)
    value: float | None = None
    theta_deg: float | None = None
    converged: bool = False
    method: str = "scipy.optimize.brentq on theta(x) - target"

    def to_dict(self) -> dict:
        return {"param": self.param, "target_deg": self.target_deg, "tol_deg": self.tol_deg,
                "stop_deg": self.stop_deg, "bracket": list(self.bracket), "step": self.step,
                "method": self.method, "base_spec": self.base_name, "runs_dir": self.runs_dir,
                "value": self.value, "theta_deg": self.theta_deg, "converged": self.converged,
                "runs": [e.to_dict() for e in self.evaluations]}

    def to_toml(self) -> str:
        import tomli_w
        d = self.to_dict()
        runs = d.pop("runs")
        top = {k: v for k, v in d.items() if v is not None}
        return ("# drumrheo calibration: one parameter fitted to a target dynamic angle.\n"
                "# Reproduce: drumrheo calibrate (see the command in `command`).\n"
                + tomli_w.dumps({"calibration": top, "runs": runs}))


def _cpu_min(status: dict) -> float:
    return float(sum(s.get("cpu_time_s", 0.0) or 0.0 for s in status.get("segments", []))) / 60


def evaluate(spec, runs_dir, nprocs: int = 1, progress: bool = False, stride: int = 5):
    """Run ``spec`` (or read it back from the run store) and measure its dynamic angle."""
    from harness.dem.runner import run_spec, default_name
    from harness.run import Run
    from harness.tracks.flowstate import dynamic_angle
    st = run_spec(spec, runs_dir, nprocs=nprocs, progress=progress)
    name = st.get("name") or default_name(spec, spec.digest())
    if st.get("state") != "done":
        raise ComputationFailed(f"calibration run {name} {st.get('state')}: {st.get('error')}")
    res = Run(Path(runs_dir) / name).results
    th, se, n = dynamic_angle(res, stride=stride)
    return Evaluation(float("nan"), name, spec.digest(), math.degrees(th), math.degrees(se), n,
                      _cpu_min(st))


def calibrate(base, param: str, target_deg: float, bracket=(0.15, 0.45), tol_deg: float = 0.5,
              stop_deg: float | None = None, step: float = 1e-3, runs_dir="runs",
              nprocs: int = 1, out: str | Path | None = None, progress: bool = True,
              max_evals: int = 10, name_suffix: str = "cal", command: str = "") -> Calibration:
    """Fit ``param`` (a dotted spec field) of the drum spec ``base`` so that its dynamic angle
    is ``target_deg`` within ``tol_deg``. Writes ``out`` (TOML) after every evaluation."""
    from scipy.optimize import brentq
    if getattr(base.scene, "kind", None) != "drum":
        raise InputError("spec.scene.kind", getattr(base.scene, "kind", None),
                         "drum (the dynamic angle is a drum's)")
    lo, hi = sorted(float(b) for b in bracket)
    if not (0 < lo < hi):
        raise InputError("--bracket", list(bracket), "0 < lo < hi")
    base.replace(**{param: lo})                 # an unknown field is refused before any run
    stop = 0.5 * tol_deg if stop_deg is None else float(stop_deg)
    cal = Calibration(base.name, param, float(target_deg), float(tol_deg), stop, (lo, hi),
                      float(step), str(runs_dir))
    memo: dict = {}

    def snap(x):                # the parameter on its grid: the digest of a value repeats
        return round(round(float(x) / step) * step, 12)

    def write():
        if out is not None:
            text = cal.to_toml()
            if command:
                text = text.replace("[calibration]\n", f"[calibration]\ncommand = {command!r}\n", 1)
            atomic_write_text(out, text)

    def f(x):
        x = snap(x)
        if x not in memo:
            if len(memo) >= max_evals:
                raise ComputationFailed(f"calibration: no convergence in {max_evals} runs "
                                        f"(last theta {cal.evaluations[-1].theta_deg:.2f} deg)")
            sp = base.replace(**{param: x, "name": f"{base.name}-{name_suffix}"})
            if progress:
                print(f"[calibrate] run {len(memo) + 1}: {param} = {x:g}", file=sys.stderr,
                      flush=True)
            ev = evaluate(sp, runs_dir, nprocs=nprocs, progress=progress)
            ev.value = x
            memo[x] = ev
            cal.evaluations.append(ev)
            if progress:
                print(f"[calibrate] {param} = {x:g}: theta = {ev.theta_deg:.2f} "
                      f"+- {ev.theta_se_deg:.2f} deg ({ev.cpu_min:.1f} CPU-min)",
                      file=sys.stderr, flush=True)
            write()
        g = memo[x].theta_deg - cal.target_deg
        if abs(g) <= stop:
            raise _Converged(x)
        return g

    try:
        flo, fhi = f(lo), f(hi)
        if flo * fhi > 0:
            raise ComputationFailed(
                f"calibration: {param} in [{lo:g}, {hi:g}] gives theta "
                f"{memo[snap(lo)].theta_deg:.2f} .. {memo[snap(hi)].theta_deg:.2f} deg, which does not "
                f"bracket {target_deg} deg: widen --bracket")
        brentq(f, lo, hi, xtol=step, maxiter=max_evals)
    except _Converged as c:
        cal.value, cal.theta_deg, cal.converged = c.x, memo[c.x].theta_deg, True
    if not cal.converged:
        best = min(cal.evaluations, key=lambda e: abs(e.theta_deg - cal.target_deg))
        cal.value, cal.theta_deg = best.value, best.theta_deg
        cal.converged = abs(best.theta_deg - cal.target_deg) <= cal.tol_deg
    write()
    return cal


def calibrated_spec(base, cal: Calibration, name: str | None = None):
    """``base`` with the calibrated value (and a new name)."""
    return base.replace(**{cal.param: cal.value, "name": name or f"{base.name}-calibrated"})
