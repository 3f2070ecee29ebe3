"""The continuum sweep on Dask (a real LocalCluster of 2 workers started here): the same
table as the serial sweep, the linear curves on the closed form, chunks on disk resumed;
``continuum sweep --executor dask`` end to end."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from continuum import linear
from continuum import param_sweep as S

pytestmark = pytest.mark.dask
REPO = Path(__file__).resolve().parents[2]
LIMIT = 500      # s: seconds on a quiet machine, minutes when the cores are shared
SMALL = {"d": [1e-3, 3e-3], "theta_deg": [20.0, 24.0], "h": [7e-3, 15e-3], "mu_s": [0.36],
         "mu_2": [0.6]}


@pytest.fixture(scope="module")
def client():
    from continuum.tools.cluster import dask_client
    try:
        h = dask_client(None, n_workers=2, cluster="local",
                        worker_setup=S._limit_blas_threads)
    except Exception as exc:  # noqa: BLE001 - a scheduler that cannot start fails the test
        pytest.fail(f"could not start a Dask LocalCluster: {exc!r}")
    yield h.client
    h.close()


@pytest.mark.timeout(600)
def test_dask_sweep_equals_serial_and_closed_form(tmp_path, client):
    plan = S.plan_sweep(grid=SMALL, amplitude="linear", n_freq=3)
    serial = S.run_sweep(plan, workers=1, progress=False)
    out = str(tmp_path)
    ex = client.get_executor()
    r = S.run_sweep(plan, out_dir=out, chunk_curves=2, progress=False, executor=ex)
    np.testing.assert_allclose(r["table"], serial["table"], rtol=1e-10, atol=1e-12)
    assert r["n_failed_points"] == 0
    assert len(set(client.run(os.getpid).values())) == 2
    # the linear-regime phase lags on the closed form (an independent reference)
    cols = S.COLUMNS
    tau, dphi = r["table"][:, cols.index("tau")], r["table"][:, cols.index("phase_lag_rad")]
    np.testing.assert_allclose(dphi, linear.phase_lag(tau), atol=2e-3)
    # a killed sweep: one chunk lost -> only that one is solved again, same table
    d = os.path.join(out, "chunks", os.listdir(os.path.join(out, "chunks"))[0])
    os.remove(os.path.join(d, sorted(os.listdir(d))[0]))
    r2 = S.run_sweep(plan, out_dir=out, chunk_curves=2, progress=False, executor=ex)
    assert r2["resumed_chunks"] == len(os.listdir(d)) - 1
    np.testing.assert_allclose(r2["table"], serial["table"], rtol=1e-10, atol=1e-12)


@pytest.mark.timeout(600)
def test_cli_continuum_sweep_on_dask(tmp_path):
    out = subprocess.run([sys.executable, "-m", "harness.cli", "continuum", "sweep", "--quick",
                          "--n-freq", "3", "--executor", "dask", "--out", str(tmp_path),
                          "--json"], cwd=REPO, capture_output=True, text=True, timeout=LIMIT,
                         env={**os.environ, "PYTHONPATH": str(REPO)})
    assert out.returncode == 0, out.stderr[-3000:]
    s = json.loads(out.stdout.strip().splitlines()[-1])
    assert s["executor"] == "dask" and s["failed_points"] == 0 and s["points"] == 15
    assert (tmp_path / "amp_linear.csv").is_file()
