"""The oscillation law written with its numbers in the header (deck.forcing_formulas) runs
bitwise as the eight-slot formulas of variable lookups the decks carried before, on the real
engine, for the drum (mesh moved by v_vd) and the layer (base moved by v_xd, v_ud)."""
from __future__ import annotations

import re
import shutil
from pathlib import Path

import pytest

from harness.bench.dem_profile import LOOKUP_FORMULAS
from harness.dem import deck
from harness.dem.engine import Engine
from harness.dem.spec import load_spec

EX = Path(__file__).resolve().parents[2] / "dem_inputs" / "examples"
# the formulas as the templates' bodies wrote them (every slot, every number a lookup)
OLD = LOOKUP_FORMULAS


def test_formulas_hold_only_the_active_components_as_numbers():
    s = load_spec(EX / "tiny-layer.toml")
    v = deck.deck_variables(s, {})
    n = len(s.forcing.table())
    assert 0 < n < 8
    for name in ("xd", "vd", "ud"):
        f = v[name]
        assert isinstance(f, deck.Formula) and "v_A" not in f and "v_w" not in f
        assert f.count("sin(" if name != "xd" else "cos(") >= n
    assert v["xd"].count("-cos(") == n


def _old_style(text: str) -> str:
    for name, formula in OLD.items():
        text, k = re.subn(rf'^variable {name} equal ".*"$', f'variable {name} equal "{formula}"',
                          text, flags=re.M)
        assert k == 1, name
    return text


@pytest.mark.engine
@pytest.mark.parametrize("example", ["tiny-layer.toml", "tiny-drum.toml"])
def test_header_formulas_run_bitwise_as_the_lookup_formulas(tmp_path, example):
    spec = load_spec(EX / example).replace(**{"schedule.record": 0.1})
    eng = Engine.find()
    dumps = {}
    for kind in ("new", "old"):
        run = tmp_path / kind
        (run / "dump").mkdir(parents=True)
        (run / "restart").mkdir()
        r = deck.render_deck(spec, run / "deck", run_dir=run)
        if kind == "old":
            r.input.write_text(_old_style(r.input.read_text()))
        assert eng.run_bare(r.input.resolve(), run, 1) == 0, (run / "screen.bare.txt").read_text()[-2000:]
        dumps[kind] = {p.name: p.read_bytes() for p in sorted((run / "dump").glob("dump.*.bin"))}
    assert len(dumps["new"]) >= 40 and dumps["new"].keys() == dumps["old"].keys()
    assert all(dumps["new"][k] == dumps["old"][k] for k in dumps["new"])
    shutil.rmtree(tmp_path, ignore_errors=True)
