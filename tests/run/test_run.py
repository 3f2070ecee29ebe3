"""harness.run.Run, the one reader of a run folder, on a hand-built finished run
(test_drum_campaign.write_run: the numbers written into it are the reference)."""
import json
import math

import numpy as np
import pytest

from continuum.tools.errors import InputError
from harness.run import FLOW_STATE_FILE, Run, default_seed, phase_reference_time


@pytest.fixture(scope="module")
def hand_run(tmp_path_factory):
    from test_drum_campaign import write_run
    path, pk = write_run(tmp_path_factory.mktemp("run") / "hand-drum", cpu_s=180.0)
    return path, pk


def test_spec_status_and_cost_are_what_was_written(hand_run):
    path, _ = hand_run
    run = Run(path)
    assert run.name == "hand-drum" and Run(path / "results.h5").path == run.path
    assert run.spec["scene"] == {"kind": "drum", "omega": 1.131, "length": 0.008}
    assert run.kind == "drum"
    assert run.state == "done" and run.markers["record_start.step"] == 100_000
    assert run.cpu_min == pytest.approx(3.0)
    # the hand spec names no seed: the spec default, said so
    assert not run.seed_recorded and run.seed == default_seed()
    assert run.spinup == {}


def test_results_scene_forcing_and_clock(hand_run):
    path, pk = hand_run
    run = Run(path)
    assert len(run.results) == len(pk.time)
    assert run.scene["slab_length"] == pytest.approx(pk.L)
    assert len(run.forcing) == len(pk.scene["forcing"])
    t, t_ref = run.clock
    assert t_ref == pytest.approx(phase_reference_time(run.results.attrs))
    assert t == pytest.approx(np.asarray(pk.time) - t_ref)


def test_flow_state_file_and_bad_folders(hand_run, tmp_path):
    path, _ = hand_run
    run = Run(path)
    assert run.flow is None
    (path / FLOW_STATE_FILE).write_text(json.dumps({"theta": 0.4, "h": 0.016}))
    try:
        assert Run(path).flow == {"theta": 0.4, "h": 0.016}
    finally:
        (path / FLOW_STATE_FILE).unlink()
    empty = Run(tmp_path / "nothing")
    assert empty.spec == {} and empty.status == {} and empty.state is None
    with pytest.raises(InputError) as e:
        empty.results
    assert "RUN_DIR" in str(e.value)
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "spec.toml").write_text("[scene\nkind = ")
    assert Run(tmp_path / "bad").spec == {}
    # no status: no CPU known (NaN here, never a made-up 0)
    assert math.isnan(Run(tmp_path / "nothing").cost["cpu_s"])
