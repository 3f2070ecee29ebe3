"""Contact snapshots in the layer deck (output.contact_rate), and sweeps with [[cases]]."""
from __future__ import annotations

from pathlib import Path

import pytest

from continuum.tools.errors import InputError
from harness.dem import deck
from harness.dem.spec import load_spec
from harness.dem.sweep import load_sweep

REPO = Path(__file__).resolve().parents[2]
EX = REPO / "dem_inputs" / "examples"


@pytest.mark.parametrize("rate", [0.0, -5.0, 1000.0, 30.0])
def test_bad_contact_rate_is_refused_naming_the_field(rate):
    s = load_spec(EX / "tiny-layer-steady.toml")
    with pytest.raises(InputError) as e:
        s.replace(**{"output.contact_rate": rate})
    assert e.value.field == "output.contact_rate"


def test_without_contact_rate_the_spec_and_deck_are_unchanged(tmp_path):
    s = load_spec(EX / "tiny-layer.toml")
    assert "contact_rate" not in s.to_toml()     # so existing digests do not move
    r = deck.render_deck(s, tmp_path / "deck")
    assert r.variables["contact_every"] == 0 and r.contact_dump_pattern is None


def test_contact_every_is_a_multiple_of_the_dump_interval(tmp_path):
    s = load_spec(EX / "tiny-layer-steady.toml")
    r = deck.render_deck(s, tmp_path / "deck")
    k = s.output.dump_rate / s.output.contact_rate
    assert r.variables["contact_every"] == round(k) * s.dump_every
    assert r.contact_dump_pattern == "dump/contacts.*.txt"
    body = r.input.read_text()
    # the compute must exist before the first run (LIGGGHTS), the dump only in the record
    assert body.index("pair/gran/local") < body.index("\nrun ")
    assert body.index("dump dmpc") > body.index("label record")


def test_sweep_cases_run_after_the_grid_with_stable_names(tmp_path):
    p = tmp_path / "SWEEP.toml"
    base = (EX / "tiny-layer-steady.toml").resolve()
    p.write_text(f'name = "c"\nbase = "{base}"\n[grid]\n"scene.theta" = [0.42, 0.44]\n'
                 '[[cases]]\n"scene.theta" = 0.42\n"grains.youngs_modulus" = 2e7\n')
    s = load_sweep(p)
    assert [r.name for r in s.runs] == ["000-theta0.42", "001-theta0.44",
                                        "002-theta0.42-youngs_modulus2e+07"]
    assert s.runs[2].spec.grains.youngs_modulus == 2e7
    assert s.runs[2].spec.dt < s.runs[0].spec.dt      # E x 4 halves the Rayleigh time
    p.write_text(f'name = "c"\nbase = "{base}"\ncases = [1]\n')
    with pytest.raises(InputError, match="cases"):
        load_sweep(p)
    # the campaign sweep builds and validates
    camp = load_sweep(EX / "rheology-campaign.toml")
    assert len(camp.runs) == 9
    assert sum(1 for r in camp.runs if set(r.overrides) == {"scene.theta"}) == 6



def test_a_layer_may_be_steady_a_drum_must_oscillate():
    from harness.dem.spec import Spec
    text = (EX / "tiny-layer-steady.toml").read_text().replace("[forcing]\ncomponents = []", "")
    assert "[forcing]" not in text
    assert Spec.from_toml(text).forcing.components == ()
    drum = "\n".join(line for line in (EX / "tiny-drum.toml").read_text().splitlines())
    import re
    drum = re.sub(r"\[\[forcing\.components\]\][^\[]*", "", drum)
    with pytest.raises(InputError) as e:
        Spec.from_toml(drum)
    assert e.value.field == "forcing.components"
