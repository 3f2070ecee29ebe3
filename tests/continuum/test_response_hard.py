"""Hard cases of the time-domain solver and the ``drumrheo continuum response`` contract.

Each case converges (and is checked against an independent reference where one exists) or raises
a clear error: never a NaN, never a silent non-convergence."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from continuum import linear
from continuum.tools.errors import InputError
from continuum.params import BaseOscillation, LayerParams
from continuum.response import solve_response
from harness.cli import main

LAYER = LayerParams()


def _finite(r):
    vals = [r.phase_lag_rad, r.amplitude_ratio, r.delta_u_top_rel, *r.harmonics.values()]
    return all(math.isfinite(v) for v in vals) and np.all(np.isfinite(r.lag_profile))


def test_near_static_theta_within_0p1_deg_of_atan_mu_s():
    th = math.degrees(math.atan(0.38)) + 0.1
    layer = LayerParams(theta_deg=th, mu_s=0.38, mu_2=0.60)
    assert layer.i_star < 0.005
    # linear regime: the scaled linear problem does not depend on the rheology -> closed form
    for tau in (0.05, 1.0):
        r = solve_response(layer, BaseOscillation(layer.freq(tau), ratio=1e-3))
        assert r.converged and _finite(r)
        assert abs(r.phase_lag_rad - linear.phase_lag(tau)) < 5e-4
    # finite amplitude: the mean flow relaxes very slowly (hundreds of periods) but converges
    r = solve_response(layer, BaseOscillation(layer.freq(1.0), ratio=0.1), cells=60)
    assert r.converged and _finite(r) and r.periods > 100
    assert r.delta_u_top_rel > 0.1                    # near the static limit the oscillation speeds the flow a lot
    assert r.phase_lag_rad > linear.phase_lag(1.0)


@pytest.mark.parametrize("tau", [0.3, 2.0])
def test_amplitude_two_u_top(tau):
    r = solve_response(LAYER, BaseOscillation(LAYER.freq(tau), ratio=2.0), cells=60)
    assert r.converged and _finite(r)
    assert r.phase_lag_rad > linear.phase_lag(tau)    # the sped-up mean flow lengthens t_eta
    assert r.delta_u_top_rel > 0.5
    assert 0 < r.harmonics["x3_over_x1"] < 0.1


def test_tau_ten_thin_layer_at_the_base():
    """tau = 10: penetration depth ~ sqrt(2/omega) ~ 0.18 h; the auto grid (297 cells) resolves it."""
    r = solve_response(LAYER, BaseOscillation(LAYER.freq(10.0), ratio=1e-3))
    assert r.converged and _finite(r) and r.cells >= 250
    assert abs(r.phase_lag_rad - linear.phase_lag(10.0)) < 5e-4      # unwrapped: ~7.3 rad > 2 pi
    assert linear.phase_lag(10.0) > 2 * math.pi
    assert abs(r.amplitude_ratio / linear.amplitude_ratio(10.0) - 1) < 2e-3


def test_640_cells():
    r = solve_response(LAYER, BaseOscillation(LAYER.freq(1.0), ratio=1e-3), cells=640, steps_per_period=100)
    assert r.converged and _finite(r)
    assert abs(r.phase_lag_rad - linear.phase_lag(1.0)) < 2e-5


def test_zero_amplitude_is_a_clear_input_error():
    with pytest.raises(InputError, match="amplitude.*phase lag is undefined"):
        solve_response(LAYER, BaseOscillation(1.0, ratio=0.0))


@pytest.mark.parametrize("kw,field", [({"theta_deg": 18.0}, "theta"), ({"d": -1e-3}, "d"),
                                      ({"h": 0.0}, "h"), ({"mu_2": 0.38}, "mu_2"),
                                      ({"mu_2": 0.30}, "mu_2")])
def test_non_physical_layers_raise_naming_the_field(kw, field):
    with pytest.raises(InputError) as ei:
        LayerParams(**kw)
    assert ei.value.field == field


def test_bad_solver_options_raise_before_work():
    f = BaseOscillation(1.0, ratio=1e-3)
    for kw, field in (({"cells": 3}, "cells"), ({"steps_per_period": 2}, "steps_per_period"),
                      ({"method": "rk4"}, "method"), ({"eps_phys": -1.0}, "epsilon")):
        with pytest.raises(InputError) as ei:
            solve_response(LAYER, f, **kw)
        assert ei.value.field == field


# ---- the CLI contract ---------------------------------------------------------------------------
MUST = ["continuum", "response", "--d", "2e-3", "--theta", "23", "--h", "10e-3", "--mu-s", "0.38",
        "--mu-2", "0.6", "--i0", "0.279", "--freq", "1", "2", "4", "8", "16", "32",
        "--amplitude-ratio", "1e-3"]


def test_cli_response_json_contract(capsys):
    assert main(MUST + ["--json"]) == 0
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [r["f"] for r in rows] == [1, 2, 4, 8, 16, 32]
    for r in rows:
        for k in ("f", "tau", "phase_lag_rad", "amplitude_ratio", "t_eta", "u_top", "wall_s"):
            assert k in r
        assert abs(r["phase_lag_rad"] - linear.phase_lag(r["tau"])) <= 5e-4
        assert abs(r["tau"] - LAYER.t_eta * r["f"]) < 1e-12 and r["converged"]


def test_cli_response_table_and_amplitude_options(capsys):
    assert main(MUST[:14] + ["--freq", "4", "--amplitude-velocity", "5e-5", "--phi", "1.0"]) == 0
    out = capsys.readouterr().out
    assert "phi = 1" in out and "closed form" in out
    assert main(MUST[:14] + ["--freq", "4", "--amplitude-displacement", "2e-6", "--json",
                             "--cells", "80", "--steps-per-period", "60", "--method", "bdf4"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert math.isclose(r["velocity_amplitude"], 2 * math.pi * 4 * 2e-6, rel_tol=1e-12)
    assert r["cells"] == 80 and r["steps_per_period"] == 60


def test_cli_inadmissible_theta_exits_2_naming_theta_and_range(capsys):
    argv = [a if a != "23" else "18" for a in MUST]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "theta" in err and "20.807" in err and "30.964" in err


def test_cli_zero_amplitude_exits_2(capsys):
    assert main(MUST[:14] + ["--freq", "4", "--amplitude-ratio", "0"]) == 2
    assert "amplitude" in capsys.readouterr().err


def test_cli_non_convergence_is_loud(capsys):
    rc = main(MUST[:14] + ["--freq", "40", "--amplitude-ratio", "0.3", "--max-periods", "3",
                           "--cells", "40", "--json"])
    cap = capsys.readouterr()
    assert rc == 3
    assert json.loads(cap.out)["converged"] is False
    assert "no converged periodic state" in cap.err


def test_cli_plot_writes_png(tmp_path, capsys):
    png = tmp_path / "profiles.png"
    assert main(MUST[:14] + ["--freq", "4", "16", "--cells", "40", "--plot", str(png)]) == 0
    assert png.stat().st_size > 10_000 and png.read_bytes()[:4] == b"\x89PNG"
    assert not list(tmp_path.glob("*.tmp.png"))
