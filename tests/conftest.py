"""Shared test fixtures.

Engine tests (marker ``engine``) run the real LIGGGHTS that ``make test`` installs; they are
never skipped silently: if the binary is missing the test fails.
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
DATA = REPO / "tests" / "data"

# tests/<package>/ mirror the packages; a few test modules share fixtures by plain import
for _d in sorted(p for p in (REPO / "tests").iterdir() if p.is_dir() and p.name != "data"):
    sys.path.insert(0, str(_d))

# mpirun as root (CI runs as root)
os.environ.setdefault("OMPI_ALLOW_RUN_AS_ROOT", "1")
os.environ.setdefault("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture(scope="session")
def data_dir() -> Path:
    """Real recordings kept in the repository (tests/data/*/LICENSE): Photron MRAW/CIHX files
    from pyMRAW's tests (MIT) and 24 colloid frames from trackpy-examples (BSD / CC-BY)."""
    return DATA


@pytest.fixture(scope="session")
def repo_dir() -> Path:
    return REPO


@pytest.fixture(scope="session")
def slurm(tmp_path_factory):
    """A real single-node Slurm (munged, slurmctld, slurmd; harness.dem.localslurm) in a
    temp folder, started as root for the ``slurm`` tests and stopped after them; SLURM_CONF
    points at it meanwhile. If it cannot start the test fails with the reason."""
    import subprocess
    import time
    from harness.dem.localslurm import LocalSlurm
    ls = LocalSlurm(tmp_path_factory.mktemp("slurm"))
    try:
        ls.start()
    except RuntimeError as exc:
        pytest.fail(f"could not start the test's Slurm: {exc}")
    old = os.environ.get("SLURM_CONF")
    os.environ["SLURM_CONF"] = str(ls.conf)
    yield ls
    subprocess.run(["scancel", "--user=root"], capture_output=True)   # only this cluster's
    time.sleep(0.5)
    ls.stop()
    if old is None:
        os.environ.pop("SLURM_CONF", None)
    else:
        os.environ["SLURM_CONF"] = old


def pytest_collection_modifyitems(config, items):
    """``soak`` tests (minutes of sustained faults) run only when asked for: ``-m soak``."""
    if "soak" in (config.getoption("-m") or ""):
        return
    skip = pytest.mark.skip(reason="a soak: run with -m soak")
    for item in items:
        if item.get_closest_marker("soak") is not None:     # the marker, not any keyword
            item.add_marker(skip)
