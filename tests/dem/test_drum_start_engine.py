"""The layered start of a two-size drum (``scene.start = "layered"``), with real LIGGGHTS.

A 3 cm drum of 3 mm and 5 mm grains (50/50 by volume, ~360 grains, 10 mm slab) is filled
mixed and layered, settled and turned slowly for a moment; the first dump is measured. The
reference is the same grains sorted by height: the largest separation of the two sizes'
mean heights these positions allow (the n_large lowest positions large, the rest small).
The stratification S = (z_small - z_large) / (that largest separation) is then ~1 for a
perfectly layered bed and ~0 for a mixed one."""
from __future__ import annotations

import os
import shutil
import subprocess
import tomllib
from pathlib import Path

import numpy as np
import pytest

from harness.dem import deck as deckmod
from harness.dem.dump import dump_files, read_dump
from harness.dem.spec import Spec
from continuum.tools.errors import InputError

REPO = Path(__file__).resolve().parents[2]
LIGGGHTS = shutil.which("liggghts") or "/usr/bin/liggghts"


def _spec(start: str | None) -> Spec:
    d = tomllib.loads((REPO / "dem_inputs/examples/tiny-drum.toml").read_text())
    d["name"] = f"tiny-two-size-{start}"
    d["grains"].update(diameters=[0.003, 0.005], volume_fractions=[0.5, 0.5])
    d["scene"].update(length=0.01, omega=0.5)
    if start is not None:
        d["scene"]["start"] = start
    d["schedule"].update(settle=0.15, spinup_chunk=0.05, spinup_min_chunks=1,
                         spinup_max_chunks=1, record=0.01, fill_max_chunks=40)
    return Spec.from_dict(d)


def two_start_runs(root: Path, prefix: str, **overrides) -> dict:
    """The tiny two-size drum run to done from the mixed and the layered start (other tests'
    fixtures): {"mixed": folder, "layered": folder}."""
    from harness.dem.runner import run_spec
    os.environ.setdefault("OMPI_ALLOW_RUN_AS_ROOT", "1")
    os.environ.setdefault("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
    out = {}
    for start in (None, "layered"):
        name = f"{prefix}-{start or 'mixed'}"
        st = run_spec(_spec(start).replace(**overrides), root, name=name, progress=False)
        assert st["state"] == "done", st.get("error")
        out[start or "mixed"] = root / name
    return out


def _first_dump(spec: Spec, root: Path) -> tuple[np.ndarray, np.ndarray]:
    run = root / spec.name
    rd = deckmod.render_deck(spec, run / "deck")
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
    with open(run / "screen.txt", "w") as fh:     # stdout to a file: -screen none segfaults
        subprocess.run([LIGGGHTS, "-in", "deck/in.liggghts", "-log", "log.liggghts"], cwd=run,
                       stdout=fh, stderr=subprocess.STDOUT, timeout=120, env=env, check=True)
    step, path = sorted(dump_files(run, rd.dump_pattern))[0]
    snap = read_dump(path)[0]
    return snap.data["z"], snap.data["radius"]


def stratification(z, radius) -> float:
    z = np.asarray(z, float)
    small = np.asarray(radius) == np.min(radius)
    measured = z[small].mean() - z[~small].mean()
    zs = np.sort(z)
    n_large = int((~small).sum())
    largest = zs[n_large:].mean() - zs[:n_large].mean()
    return float(measured / largest)


@pytest.mark.engine
def test_layered_start_puts_the_small_grains_on_top_and_mixed_does_not(tmp_path):
    s_mixed = stratification(*_first_dump(_spec(None), tmp_path))
    s_layer = stratification(*_first_dump(_spec("layered"), tmp_path))
    assert s_layer > 0.6, s_layer
    assert abs(s_mixed) < 0.35, s_mixed
    assert s_layer - s_mixed > 0.4


def test_stratification_of_constructed_beds():
    rng = np.random.default_rng(3)
    z = rng.uniform(-1, 0, 400)
    r = np.where(np.argsort(np.argsort(z)) < 100, 2.0, 1.0)     # the 100 lowest large
    assert stratification(z, r) == pytest.approx(1.0, abs=1e-12)
    assert stratification(z, r[::-1][np.argsort(np.argsort(-z))]) < 0
    mixed = rng.permutation(r)
    assert abs(stratification(z, mixed)) < 0.2


def test_start_is_checked():
    with pytest.raises(InputError, match="scene.start"):
        Spec.from_dict({**_spec(None).to_dict(), "scene": {**_spec(None).to_dict()["scene"],
                                                           "start": "sorted"}}).validate()
    one = _spec(None).to_dict()
    one["grains"].update(diameters=[0.004], volume_fractions=[1.0])
    one["scene"]["start"] = "layered"
    with pytest.raises(InputError, match="two diameters"):
        Spec.from_dict(one).validate()
    assert "start" not in Spec.from_dict(_spec(None).to_dict()).to_dict()["scene"]  # digest kept
