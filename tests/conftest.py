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
