"""``continuum sweep --executor slurm``: Dask workers as Slurm jobs (dask-jobqueue's
SLURMCluster) on the real single-node Slurm the ``slurm`` fixture starts; the table equals
the local pool's."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from continuum import param_sweep as S

pytestmark = pytest.mark.slurm
REPO = Path(__file__).resolve().parents[2]
LIMIT = 500      # s: seconds on a quiet machine, minutes when the cores are shared


@pytest.mark.timeout(600)
def test_cli_continuum_sweep_on_slurm_equals_local(tmp_path, slurm):
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    rows = {}
    for kind in ("local", "slurm"):
        out = subprocess.run([sys.executable, "-m", "harness.cli", "continuum", "sweep",
                              "--quick", "--n-freq", "3", "--executor", kind,
                              "--out", str(tmp_path / kind), "--json"], cwd=REPO,
                             capture_output=True, text=True, timeout=LIMIT, env=env)
        assert out.returncode == 0, out.stderr[-3000:]
        s = json.loads(out.stdout.strip().splitlines()[-1])
        assert s["executor"] == kind and s["failed_points"] == 0
        rows[kind] = S.read_table(s["csv"])[0]
    np.testing.assert_allclose(rows["slurm"], rows["local"], rtol=1e-10, atol=1e-12)
    logs = list((tmp_path / "slurm" / "dask-slurm").glob("*"))
    assert logs, "no Slurm worker job wrote its log"
