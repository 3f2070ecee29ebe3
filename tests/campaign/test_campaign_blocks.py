"""Campaign READMEs whose numbers are generated: the committed block equals the one made
anew from the committed JSON (prose cannot drift from results)."""
from __future__ import annotations

import importlib
import json
from pathlib import Path

import pytest

CAMPAIGNS = Path(__file__).resolve().parents[2] / "dem_inputs" / "campaigns"


def _docs(folder: str, pattern: str):
    paths = sorted((CAMPAIGNS / folder).glob(pattern))
    assert paths, f"{folder}/{pattern}"
    docs = [json.loads(p.read_text(encoding="utf-8")) for p in paths]
    return docs[0] if len(docs) == 1 else docs


@pytest.mark.parametrize("module, folder, pattern", [
    ("harness.campaign.length", "drum-length", "summary.json"),
    ("harness.campaign.axial_modes", "drum-length", "axial_modes.json"),
    ("harness.campaign.levers", "drum-dphi", "levers_all.json"),
    ("harness.campaign.drum_closures", "drum-continuum", "summary.json"),
    ("harness.campaign.layer_verdict", "layer-dphi", "verdict_all.json"),
    ("harness.dem.soak", "soak", "summary.json"),
    ("harness.campaign.drum", "drum-dphi", "summary.json"),
    ("harness.campaign.drum", "drum-speed", "summary.json"),
    ("harness.rheology.material_fit", "rheology-cal", "summary.json"),
    ("harness.rheology.material_fit", "rheology", "summary.json"),
    ("harness.report.crosscheck", "engine-crosscheck", "summary.json"),
    ("harness.report.segregation", "mixtures", "segregation.json"),
    ("harness.campaign.mixtures", "mixtures", "summary.json"),
])
def test_readme_block_is_its_json(module, folder, pattern):
    m = importlib.import_module(module)
    text = (CAMPAIGNS / folder / "README.md").read_text(encoding="utf-8")
    a = text.index(m.BLOCK_START)
    b = text.index(m.BLOCK_END, a) + len(m.BLOCK_END)
    assert text[a:b] == m.readme_block(_docs(folder, pattern))


def test_the_main_readme_soak_table_is_the_campaigns_json():
    from harness.dem.soak import BLOCK_END, BLOCK_START, readme_block
    text = (CAMPAIGNS.parents[1] / "README.md").read_text(encoding="utf-8")
    a, b = text.index(BLOCK_START), text.index(BLOCK_END) + len(BLOCK_END)
    doc = _docs("soak", "summary.json")
    assert text[a:b] == readme_block(doc)
    assert all(r["ok"] and r["points"] >= 30 and r["minutes_under_faults"] >= 10
               for r in doc["soaks"].values())


def test_two_blocks_sharing_an_end_marker_are_replaced_apart(tmp_path):
    from continuum.tools.io import replace_block
    end = "<!-- end -->"
    p = tmp_path / "README.md"
    p.write_text(f"a\n<!-- one -->\nold 1\n{end}\nmiddle\n<!-- two -->\nold 2\n{end}\nz\n")
    replace_block(p, f"<!-- two -->\nnew 2\n{end}", "<!-- two -->", end)
    replace_block(p, f"<!-- one -->\nnew 1\n{end}", "<!-- one -->", end)
    assert p.read_text() == (f"a\n<!-- one -->\nnew 1\n{end}\nmiddle\n<!-- two -->\nnew 2\n"
                             f"{end}\nz\n")
