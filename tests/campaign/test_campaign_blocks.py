"""Campaign READMEs whose numbers are generated: the committed block equals the one made
anew from the committed summary.json (prose cannot drift from results)."""
from __future__ import annotations

import json
from pathlib import Path

from harness.campaign import length as dl

CAMPAIGNS = Path(__file__).resolve().parents[2] / "dem_inputs" / "campaigns"


def test_drum_length_readme_block_is_its_summary():
    d = CAMPAIGNS / "drum-length"
    s = json.loads((d / "summary.json").read_text(encoding="utf-8"))
    text = (d / "README.md").read_text(encoding="utf-8")
    a, b = text.index(dl.BLOCK_START), text.index(dl.BLOCK_END) + len(dl.BLOCK_END)
    assert text[a:b] == dl.readme_block(s)


def test_axial_modes_readme_block_is_its_json():
    from harness.campaign import axial_modes as am
    d = CAMPAIGNS / "drum-length"
    s = json.loads((d / "axial_modes.json").read_text(encoding="utf-8"))
    text = (d / "README.md").read_text(encoding="utf-8")
    a, b = text.index(am.BLOCK_START), text.index(am.BLOCK_END) + len(am.BLOCK_END)
    assert text[a:b] == am.readme_block(s)


def test_levers_readme_block_is_its_json():
    from harness.campaign import levers as lv
    d = CAMPAIGNS / "drum-dphi"
    doc = json.loads((d / "levers_all.json").read_text(encoding="utf-8"))
    text = (d / "README.md").read_text(encoding="utf-8")
    a, b = text.index(lv.BLOCK_START), text.index(lv.BLOCK_END) + len(lv.BLOCK_END)
    assert text[a:b] == lv.readme_block(doc)
