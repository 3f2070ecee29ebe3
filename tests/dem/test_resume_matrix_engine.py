"""Resume matrix with the real LIGGGHTS, 1 rank: 3 specs x 4 checkpoints, bitwise.

For each spec an uninterrupted run (``run_spec``) writes its checkpoints (settle, record
start n0, two mid-record ones); each checkpoint is then resumed in a fresh folder with the
deck's resume form (``render_resume``) and every dump the resumed engine writes must be
byte-for-byte the uninterrupted run's dump of the same step.

The first spec is the case that diverged before the decks reloaded their checkpoints: the
tiny drum at Omega = 2.5 rad/s (resumed from record step 16800 it differed at 20244, from
21000 at 21378, ending up to 8.9 mm apart: a grain touching the wall at the periodic seam
got another wall force). The reference is independent of the resume path only in that it
never stopped; an uninterrupted run and a resumed one share the deck text.
"""
from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from harness.dem import deck as deckmod
from harness.dem.dump import dump_files
from harness.dem.engine import Engine
from harness.dem.runner import run_spec
from harness.dem.spec import load_spec

pytestmark = pytest.mark.engine
EX = Path(__file__).resolve().parents[2] / "dem_inputs" / "examples"

SPECS = {
    "drum-omega2.5": ("tiny-drum.toml", {"scene.omega": 2.5}),
    "drum-rolling-off": ("tiny-drum.toml", {"numerics.rolling_model": "off",
                                            "scene.omega": 2.5}),
    "layer": ("tiny-layer.toml", {}),
}


def _resume_and_compare(spec, ref: Path, ck: Path, work: Path) -> tuple[int, int]:
    """Resume ``ck`` in ``work``; return (dumps compared, dumps that differ)."""
    step = int(ck.name.split(".")[1])
    (work / "dump").mkdir(parents=True)
    (work / "restart").mkdir()
    shutil.copytree(ref / "deck", work / "deck")
    shutil.copy(ck, work / "restart" / ck.name)
    r = deckmod.render_resume(spec, work / "deck", (work / "restart" / ck.name).resolve(),
                              step, run_dir=work)
    proc = Engine.find().launch(r.input, work, work / "screen.txt", work / "log.txt", 1)
    assert proc.wait() == 0, (work / "screen.txt").read_text()[-2000:]
    mine = dump_files(work, "dump/dump.*.bin")
    theirs = dict(dump_files(ref, "dump/dump.*.bin"))
    assert mine and all(s in theirs for s, _ in mine)
    differ = [s for s, p in mine if p.read_bytes() != theirs[s].read_bytes()]
    return len(mine), len(differ)


@pytest.mark.parametrize("case", list(SPECS))
def test_resume_from_every_checkpoint_is_bitwise(tmp_path, case):
    name, over = SPECS[case]
    spec = load_spec(EX / name).replace(**over)
    st = run_spec(spec, tmp_path / "runs", name="ref", progress=False)
    assert st["state"] == "done", st.get("error")
    ref = tmp_path / "runs" / "ref"
    cks = sorted(ref.glob("restart/*.restart"), key=lambda p: int(p.name.split(".")[1]))
    kinds = [c.name.split("-")[0].split(".")[0] for c in cks]
    assert kinds.count("settle") == 1 and kinds.count("record") >= 3, kinds
    rows = []
    for ck in cks:
        n, bad = _resume_and_compare(spec, ref, ck, tmp_path / f"resume-{ck.stem}")
        rows.append((ck.name, n, bad))
    print(case, rows)
    assert all(bad == 0 for _, _, bad in rows), rows
    assert sum(n for _, n, _ in rows) >= 400
