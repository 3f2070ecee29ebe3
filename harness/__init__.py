"""drumrheo.harness: DEM decks and runs (LIGGGHTS), tracks, video tracking, phase-lag analysis.

The public API, re-exported here as trackpy's ``api`` does (imported lazily, so that
``import harness`` stays cheap and the CLI starts fast). The data path reads one way:

    spec -> deck -> run -> dump -> tracks -> phase -> compare      (the continuum beside it)

Subpackages, each importing only those before it (and ``continuum``):
``dem`` (spec, deck, engine profile, runner, run store, dumps, sweeps), ``run`` (the one reader
of a run folder), ``tracks`` (the tracks format, virtual camera, DEM -> tracks, flow state),
``measure`` (phase lags, the top layer's series and fit, coarse-graining, the ensemble term),
``rheology`` (the material's mu(I) fit, the drum's calibration), ``report`` (one run -> figures
and JSON: compare, the layer against the continuum, drum flow and profiles, cross-check, demo),
``campaign`` (roll-ups over many runs: drum campaign, slab length, levers, verdicts),
``video`` (readers, detector, linking, drum stripe, video -> tracks, rendered test movies,
scores), ``bench`` (speed against error), ``cli`` (parsing and printing).
"""
from __future__ import annotations

import importlib

_API = {
    # dem: spec -> deck -> run
    "Spec": "harness.dem.spec", "load_spec": "harness.dem.spec",
    "render_deck": "harness.dem.deck", "run_spec": "harness.dem.runner",
    "load_sweep": "harness.dem.sweep", "run_sweep": "harness.dem.sweep",
    "executor_options": "harness.dem.executors", "make_executor": "harness.dem.executors",
    "RunDir": "harness.dem.store", "load_results": "harness.dem.store", "Run": "harness.run",
    "Engine": "harness.dem.engine",
    # tracks
    "Tracks": "harness.tracks.format", "read_tracks": "harness.tracks.format",
    "write_tracks": "harness.tracks.format", "Camera": "harness.tracks.camera",
    "dem_to_tracks": "harness.tracks.from_dem", "run_to_tracks": "harness.tracks.from_dem",
    # measure, report
    "analyse": "harness.measure.phase", "phase_table": "harness.measure.phase",
    "run_compare": "harness.report.compare", "fit_mu": "harness.report.compare",
    "run_demo": "harness.report.demo",
    # video
    "open_video": "harness.video.readers", "Locator": "harness.video.detect",
    "link": "harness.video.link", "track_video": "harness.video.pipeline",
}

__all__ = sorted(_API)


def __getattr__(name):
    if name in _API:
        return getattr(importlib.import_module(_API[name]), name)
    raise AttributeError(f"module 'harness' has no attribute {name!r}")


def __dir__():
    return __all__
