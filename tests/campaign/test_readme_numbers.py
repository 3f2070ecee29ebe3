"""A tripwire under the generated blocks: every number of three or more significant digits in
a campaign README's prose (outside the generated blocks and code) is one of the numbers of
that campaign's own files (its JSON and TOML, at the printed precision; also as a percentage
or in mm), or of the files it names as its sources below, or is listed with its reason.

It cannot tell which number a sentence means (a number may match another one by chance); it
catches a number that appears in none of its sources: a stale or hand-made figure (it found
the drum's θ 22.9° and u_top 0.17 m/s in rheology-cal, from an estimator since replaced:
22.84°, 0.182 m/s; and u_top 0.705 where the JSON has 0.7045)."""
from __future__ import annotations

import json
import re
import tomllib
from pathlib import Path

import pytest

DEM = Path(__file__).resolve().parents[2] / "dem_inputs"
CAMPAIGNS = DEM / "campaigns"
NUM = re.compile(r"(?<![\w.])[-+−]?\d+\.\d+(?![\w.])")

# files outside the campaign folder a README quotes from
SOURCES = {"rheology-cal": ["campaigns/drum-dphi/calibration.toml",
                            "campaigns/drum-dphi/summary.json"],
           "layer-dphi": ["campaigns/rheology/summary.json", "materials/glass-2mm.toml"],
           "mixtures": ["examples/mixture-50.toml", "examples/mixtures.sweep.toml",
                        "examples/mixture-segregation-pilot.sweep.toml",
                        "examples/mixture-response-pilot.sweep.toml",
                        "materials/glass-2mm-cal.toml", "campaigns/drum-dphi/levers/summary.json"]}
# numbers no committed file holds, each with why
EXEMPT = {
    "engine-crosscheck": {"1.40": "402/286 steps/s, the two engines' step rates in the prose"},
    "layer-dphi": {"2.842": "the superposed continuum at 25 deg, 5 Hz under the reference law: "
                            "a continuum solve of the table, not stored"},
    "rheology-cal": {"0.364": "tan 20 deg"},
    "rheology": dict.fromkeys(
        ("0.216", "0.213", "0.210", "0.252", "0.398", "0.323", "0.280", "0.267", "0.360",
         "0.475", "0.2271"),
        "the I(z) and mu(z) profiles at fixed heights and the 10 d default bulk of the "
        "second pass (the profiles are drawn in profiles.png, not stored)") | dict.fromkeys(
        ("0.373", "0.388", "1.27", "1.80", "0.446", "0.279", "36.0", "52.3"),
        "the second pass's law and the law's values at I = 0.16 and the GDR-MiDi crossing "
        "(history: the material file of that pass is not kept)") | {
        "2.30": "the first pass's weight balance at 27 deg on 10 d (history)",
        "-10.8": "E x 16's shift of I as a percentage of I (-0.0337 / 0.3116)",
        "12.5": "CPU-minutes of the 28 deg run, in the generated block's table"},
}


def _leaves(o):
    if isinstance(o, dict):
        for v in o.values():
            yield from _leaves(v)
    elif isinstance(o, list):
        for v in o:
            yield from _leaves(v)
    elif isinstance(o, (int, float)) and not isinstance(o, bool):
        yield float(o)


def _values(folder: Path, extra) -> list[float]:
    vals = set()
    files = list(folder.rglob("*.json")) + list(folder.rglob("*.toml")) + [DEM / e for e in extra]
    for p in files:
        text = p.read_text(encoding="utf-8")
        vals |= set(_leaves(json.loads(text) if p.suffix == ".json" else tomllib.loads(text)))
    return sorted(vals)


def prose_numbers(text: str):
    code = gen = False
    for i, ln in enumerate(text.splitlines(), 1):
        if ln.startswith("```"):
            code = not code
            continue
        if "<!-- generated" in ln:
            gen = True
        if "<!-- end of generated" in ln:
            gen = False
            continue
        if code or gen or ln.startswith("    "):
            continue
        for m in NUM.finditer(ln):
            tok = m.group().replace("−", "-").replace("+", "")
            if len(tok.lstrip("-").replace(".", "").lstrip("0")) >= 3:
                yield i, tok


def _matches(tok: str, vals) -> bool:
    import bisect
    x = float(tok)
    tol = 0.5 * 10 ** -len(tok.split(".")[1]) * (1 + 1e-9)
    for t in {x, -x, x / 100, -x / 100, x / 1e3, -x / 1e3}:
        s = tol * (abs(t) / abs(x) if x else 1.0)
        k = bisect.bisect_left(vals, t - s)
        if k < len(vals) and vals[k] <= t + s:
            return True
    return False


FOLDERS = sorted(p.name for p in CAMPAIGNS.iterdir() if (p / "README.md").is_file())


@pytest.mark.parametrize("folder", FOLDERS)
def test_prose_numbers_come_from_the_campaigns_files(folder):
    vals = _values(CAMPAIGNS / folder, SOURCES.get(folder, []))
    exempt = EXEMPT.get(folder, {})
    text = (CAMPAIGNS / folder / "README.md").read_text(encoding="utf-8")
    stray = [(i, t) for i, t in prose_numbers(text) if t not in exempt and not _matches(t, vals)]
    assert not stray, f"{folder}/README.md: numbers in none of its files (line, number): {stray}"
    used = {t for _, t in prose_numbers(text)}
    assert set(exempt) <= used, f"exemptions no longer used: {set(exempt) - used}"


def test_the_tripwire_catches_a_stale_number(tmp_path):
    vals = sorted({0.7044599, 22.838215, 0.18176289})
    assert _matches("0.704", vals) and _matches("22.84", vals) and _matches("18.2", vals)
    assert not _matches("0.705", vals) and not _matches("22.9", vals[:1])
    assert [t for _, t in prose_numbers("θ = 22.91°\n    22.95 code\n<!-- generated x -->\n"
                                        "0.123\n<!-- end of generated block -->\n")] == ["22.91"]
