"""A hostile user's campaign against every drumrheo command: the cases, their fixtures and
the classification of what the command did.

Used by ``test_bad_inputs.py`` (in-process, every case must be ``clear``) and runnable on its
own against any checkout, one subprocess per case, to count the outcomes::

    python tests/cli/bad_inputs.py --repo DIR [--json counts.json]

Outcomes: ``clear`` (exit 2 or 3, no traceback, one ``error:`` line naming the expected
field, file or value), ``traceback``, ``accepted`` (exit 0, or an engine started on it),
``nan`` (bare NaN/Infinity in stdout: not JSON), ``hang`` (still running after the timeout
with no engine), ``unclear`` (refused, but the message does not name what was wrong).
No case is meant to start the engine: every bad input must be refused before it.
"""
from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
TINY = "dem_inputs/examples/tiny-drum.toml"
TINY_ABS = str(REPO / TINY)


@dataclass(frozen=True)
class Case:
    id: str
    argv: tuple            # {D}: fixture folder, {R}: a fresh runs folder for the case
    expect: tuple          # every one of these must be in the error line (case-insensitive)
    code: int = 2          # 2 bad input, 3 failed computation


def C(id, argv, *expect, code=2):
    return Case(id, tuple(argv.split()) if isinstance(argv, str) else tuple(argv),
                tuple(expect), code)


CASES = [
    # ---- drumrheo run / deck / sweep: specs --------------------------------------------
    C("run-empty-spec", "run {D}/empty.toml --runs-dir {R}", "scene"),
    C("run-only-name", "run {D}/only-name.toml --runs-dir {R}", "scene"),
    C("run-missing-spec", "run {D}/nope.toml --runs-dir {R}", "nope.toml"),
    C("run-spec-is-dir", "run {D} --runs-dir {R}", "spec"),
    C("run-spec-not-utf8", "run {D}/latin1.toml --runs-dir {R}", "utf-8"),
    C("run-spec-binary", "run {D}/random.bin --runs-dir {R}", "spec"),
    C("run-spec-bad-toml", "run {D}/broken.toml --runs-dir {R}", "toml"),
    C("run-seed-huge", "run {D}/seed-huge.toml --runs-dir {R}", "seed"),
    C("run-seed-2p31", "run {D}/seed-2p31.toml --runs-dir {R}", "seed"),
    C("run-seed-composite", "run {D}/seed-composite.toml --runs-dir {R}", "seed"),
    C("run-seed-float", "run {D}/seed-float.toml --runs-dir {R}", "seed"),
    C("run-seed-negative", "run {D}/seed-negative.toml --runs-dir {R}", "seed"),
    C("run-fill-nan", "run {D}/fill-nan.toml --runs-dir {R}", "fill"),
    C("run-fill-inf", "run {D}/fill-inf.toml --runs-dir {R}", "fill"),
    C("run-fill-string", "run {D}/fill-string.toml --runs-dir {R}", "fill"),
    C("run-omega-zero", "run {D}/omega-zero.toml --runs-dir {R}", "omega"),
    C("run-omega-centrifuge", "run {D}/omega-big.toml --runs-dir {R}", "omega"),
    C("run-radius-negative", "run {D}/radius-neg.toml --runs-dir {R}", "radius"),
    C("run-density-nan", "run {D}/density-nan.toml --runs-dir {R}", "density"),
    C("run-friction-negative", "run {D}/friction-neg.toml --runs-dir {R}", "friction"),
    C("run-restitution-2", "run {D}/restitution-2.toml --runs-dir {R}", "restitution"),
    C("run-poisson-half", "run {D}/poisson-half.toml --runs-dir {R}", "poisson"),
    C("run-unknown-key", "run {D}/unknown-key.toml --runs-dir {R}", "bogus"),
    C("run-unknown-kind", "run {D}/kind-box.toml --runs-dir {R}", "kind"),
    C("run-kind-missing", "run {D}/kind-none.toml --runs-dir {R}", "kind"),
    C("run-no-forcing", "run {D}/no-forcing.toml --runs-dir {R}", "forcing"),
    C("run-freq-negative", "run {D}/freq-neg.toml --runs-dir {R}", "frequency"),
    C("run-accel-above-g", "run {D}/accel-g.toml --runs-dir {R}", "acceleration"),
    C("run-dt-huge", "run {D}/dt-huge.toml --runs-dir {R}", "dt"),
    C("run-dt-negative", "run {D}/dt-neg.toml --runs-dir {R}", "dt"),
    C("run-dump-rate-zero", "run {D}/dumprate-zero.toml --runs-dir {R}", "dump_rate"),
    C("run-record-negative", "run {D}/record-neg.toml --runs-dir {R}", "record"),
    C("run-chunks-float", "run {D}/chunks-float.toml --runs-dir {R}", "chunks"),
    C("run-layer-theta-60", "run {D}/layer-theta60.toml --runs-dir {R}", "theta"),
    C("run-diameters-empty", "run {D}/diam-empty.toml --runs-dir {R}", "diameter"),
    C("run-name-foreign", "run " + TINY_ABS + " --runs-dir {D} --name foreign", "foreign"),
    C("run-runs-dir-file", "run " + TINY_ABS + " --runs-dir {D}/good.h5", "good.h5"),
    C("run-runs-dir-proc", "run " + TINY_ABS + " --runs-dir /proc/drumrheo", "/proc"),
    C("deck-out-is-file", "deck " + TINY_ABS + " --out {D}/good.h5", "good.h5"),
    C("deck-out-proc", "deck " + TINY_ABS + " --out /proc/drumrheo-deck", "/proc"),
    C("deck-empty-spec", "deck {D}/empty.toml --out {R}/deck", "scene"),
    C("sweep-missing", "sweep {D}/nope-sweep.toml --runs-dir {R}", "nope-sweep"),
    C("sweep-not-utf8", "sweep {D}/latin1-sweep.toml --runs-dir {R}", "utf-8"),
    C("sweep-duplicate-points", "sweep {D}/dup-sweep.toml --runs-dir {R}", "grid"),
    C("sweep-duplicate-values", "sweep {D}/dup2-sweep.toml --runs-dir {R}", "grid"),
    C("sweep-name-dotdot", "sweep {D}/dotdot-sweep.toml --runs-dir {R}", "name"),
    C("sweep-point-dotdot", "sweep {D}/pointdot-sweep.toml --runs-dir {R}", "name"),
    C("sweep-empty-grid-list", "sweep {D}/emptylist-sweep.toml --runs-dir {R}", "grid"),
    C("sweep-bad-field", "sweep {D}/badfield-sweep.toml --runs-dir {R}", "bogus"),
    C("sweep-bad-value", "sweep {D}/badvalue-sweep.toml --runs-dir {R}", "fill"),
    C("sweep-base-missing", "sweep {D}/nobase-sweep.toml --runs-dir {R}", "base"),
    # ---- drumrheo tracks RUN_DIR ---------------------------------------------------------
    C("tracks-no-run", "tracks {D}/nothing --out {R}/t.h5", "nothing"),
    C("tracks-failed-run", "tracks {D}/run-failed --out {R}/t.h5", "run-failed", "failed"),
    C("tracks-running-run", "tracks {D}/run-running --out {R}/t.h5", "run-running"),
    C("tracks-nan-results", "tracks {D}/run-nan --out {R}/t.h5", "finite"),
    C("tracks-random-results", "tracks {D}/run-random --out {R}/t.h5", "results.h5"),
    C("tracks-empty-results", "tracks {D}/run-empty --out {R}/t.h5", "results.h5"),
    C("tracks-no-forcing", "tracks {D}/run-noforcing --out {R}/t.h5", "forcing"),
    C("tracks-out-proc", "tracks {D}/run-done --out /proc/drumrheo.h5", "/proc"),
    C("tracks-out-dir", "tracks {D}/run-done --out {D}", "out"),
    # ---- drumrheo phase TRACKS.h5 --------------------------------------------------------
    C("phase-missing", "phase {D}/nope.h5", "nope.h5"),
    C("phase-empty-file", "phase {D}/empty.h5", "empty.h5"),
    C("phase-truncated", "phase {D}/truncated.h5", "truncated.h5"),
    C("phase-random", "phase {D}/random.h5", "random.h5"),
    C("phase-not-tracks", "phase {D}/run-done/results.h5", "format"),
    C("phase-is-dir", "phase {D}", "tracks"),
    C("phase-nan-drum", "phase {D}/nan-drum.h5", "drum"),
    C("phase-no-drum", "phase {D}/no-drum.h5", "drum"),
    C("phase-fps-zero-meta", "phase {D}/fps0.h5", "fps"),
    C("phase-fps-nan-meta", "phase {D}/fpsnan.h5", "fps"),
    C("phase-nan-x", "phase {D}/nan-x.h5", "x"),
    C("phase-one-frame", "phase {D}/one-frame.h5", "frame"),
    # ---- drumrheo compare / demo ---------------------------------------------------------
    C("compare-failed-run", "compare {D}/run-failed --out {R}/rep", "run-failed"),
    C("compare-no-run", "compare {D}/nothing --out {R}/rep", "nothing"),
    C("compare-out-proc", "compare {D}/run-done --out /proc/drumrheo-rep", "/proc"),
    C("demo-np-99", "demo --np 99 --runs-dir {R}", "np"),
    C("demo-np-zero", "demo --np 0 --runs-dir {R}", "np"),
    C("demo-spec-missing", "demo --spec {D}/nope.toml --runs-dir {R}", "nope.toml"),
    C("demo-spec-empty", "demo --spec {D}/empty.toml --runs-dir {R}", "scene"),
    # ---- drumrheo track VIDEO ------------------------------------------------------------
    C("track-missing", "track {D}/nope.avi --out {R}/v.h5", "nope.avi"),
    C("track-corrupt-tiff", "track {D}/corrupt.tif --out {R}/v.h5", "corrupt.tif"),
    C("track-corrupt-cihx", "track {D}/corrupt.cihx --out {R}/v.h5", "corrupt.cihx"),
    C("track-corrupt-png", "track {D}/pngdir-corrupt --out {R}/v.h5", "png"),
    C("track-one-frame", "track {D}/pngdir-one --out {R}/v.h5", "frame"),
    C("track-empty-dir", "track {D}/emptydir --out {R}/v.h5", "emptydir"),
    C("track-unknown-ext", "track {D}/good.h5 --out {R}/v.h5", "good.h5"),
    C("track-out-proc", "track {D}/pngdir --out /proc/drumrheo-v.h5", "/proc"),
    # ---- drumrheo continuum ... ----------------------------------------------------------
    C("collapse-workers-negative", "continuum collapse --workers -2 --out {R}/s", "workers"),
    C("fit-csv-header", "continuum fit --csv {D}/fit-header.csv --u-top 0.1 --theta 25",
      "fit-header.csv"),
    C("fit-csv-missing", "continuum fit --csv {D}/nope.csv --u-top 0.1 --theta 25",
      "nope.csv"),
    C("fit-csv-not-utf8", "continuum fit --csv {D}/latin1.csv --u-top 0.1 --theta 25",
      "latin1.csv"),
    C("fit-csv-nan", "continuum fit --csv {D}/fit-nan.csv --u-top 0.1 --theta 25", "nan"),
    C("fit-lengths", "continuum fit --freq 1 2 3 --dphi 0.1 0.2 --dphi-err 0.01 0.01 0.01 "
      "--u-top 0.1 --theta 25", "dphi"),
    C("fit-utop-zero", "continuum fit --freq 1 2 3 --dphi 0.1 0.2 0.3 --dphi-err 0.01 0.01 "
      "0.01 --u-top 0 --theta 25", "u"),
    C("fit-err-negative", "continuum fit --freq 1 2 3 --dphi 0.1 0.2 0.3 --dphi-err -0.01 "
      "0.01 0.01 --u-top 0.1 --theta 25", "err"),
    # ---- drumrheo bench ... --------------------------------------------------------------
    C("bench-continuum-workers-0", "bench continuum --workers 0 --out {R}/b", "workers"),
]


# One good command line and one bad option added a case: (command line, id prefix, rows of
# (id, the options added, the word the error line must name)); a list of options keeps an
# argument with a newline, an escape or nothing in it whole.
FIT = ("continuum fit --freq 1 2 3 --dphi 0.1 0.2 0.3 --dphi-err 0.01 0.01 0.01 --u-top 0.1 "
       "--theta 25")
ONE_BAD_OPTION = [
    ("run " + TINY_ABS + " --runs-dir {R}", "run", [
        ("name-dotdot", "--name ../../x", "name"),
        ("name-abs", "--name /tmp/drumrheo-abs", "name"),
        ("name-dot", "--name .", "name"),
        ("name-slash", "--name a/b", "name"),
        ("name-newline", ["--name", "a\nb"], "name"),
        ("name-escape", ["--name", "a\x1b[2Jb"], "name"),
        ("name-empty", ["--name", ""], "name"),
        ("np-zero", "--np 0", "np"),
        ("np-negative", "--np -3", "np"),
        ("np-99", "--np 99", "np"),
        ("np-text", "--np two", "np"),
    ]),
    ("sweep {D}/ok-sweep.toml --runs-dir {R}", "sweep", [
        ("jobs-zero", "--jobs 0", "jobs"),
        ("np-99", "--np 99", "np"),
        ("np-zero", "--np 0", "np"),
    ]),
    ("tracks {D}/run-done --out {R}/t.h5", "tracks", [
        ("fps-zero", "--fps 0", "fps"),
        ("fps-nan", "--fps nan", "fps"),
        ("fps-negative", "--fps -500", "fps"),
        ("mmpx-zero", "--mm-per-px 0", "mm"),
        ("mmpx-inf", "--mm-per-px inf", "mm"),
        ("start-negative", "--start -1", "start"),
        ("start-nan", "--start nan", "start"),
        ("duration-zero", "--duration 0", "duration"),
        ("width-zero", "--width 0", "width"),
        ("height-negative", "--height -5", "height"),
        ("oversample-zero", "--oversample 0", "oversample"),
        ("min-visible-2", "--min-visible 2", "visible"),
        ("csv-proc", "--csv /proc/drumrheo-csv", "/proc"),
        ("csv-is-file", "--csv {D}/good.h5", "good.h5"),
    ]),
    ("phase {D}/good.h5", "phase", [
        ("ci-1.5", "--ci 1.5", "ci"),
        ("ci-0", "--ci 0", "ci"),
        ("ci-nan", "--ci nan", "ci"),
        ("nboot-negative", "--n-boot -5", "n-boot"),
        ("nboot-zero", "--n-boot 0", "n-boot"),
        ("nboot-huge", "--n-boot 100000000", "n-boot"),
        ("freq-nan", "--freq nan", "freq"),
        ("freq-negative", "--freq -1", "freq"),
        ("freq-1e9", "--freq 1e9", "freq"),
        ("freq-zero", "--freq 0", "freq"),
        ("nfreq-100", "--n-freq 100", "n-freq"),
        ("nfreq-zero", "--n-freq 0", "n-freq"),
        ("mu-negative", "--mu -1", "mu"),
        ("mu-nan", "--json --mu nan", "mu"),
        ("theta-90", "--theta 90", "theta"),
        ("theta-nan", "--theta nan", "theta"),
        ("seed-negative", "--seed -1", "seed"),
        ("plot-proc", "--plot /proc/drumrheo.png", "/proc"),
        ("plot-dir", "--plot {D}", "plot"),
        ("plot-under-file", "--plot {D}/good.h5/p.png", "good.h5"),
    ]),
    ("compare {D}/run-done --out {R}/rep", "compare", [
        ("nboot-negative", "--n-boot -1", "n-boot"),
        ("fps-zero", "--fps 0", "fps"),
    ]),
    ("track {D}/pngdir --out {R}/v.h5", "track", [
        ("diameter-999", "--diameter 999", "diameter"),
        ("diameter-even", "--diameter 10", "diameter"),
        ("diameter-negative", "--diameter -3", "diameter"),
        ("minmass-nan", "--minmass nan", "minmass"),
        ("minmass-negative", "--minmass -1", "minmass"),
        ("separation-zero", "--separation 0", "separation"),
        ("percentile-200", "--percentile 200", "percentile"),
        ("search-range-zero", "--search-range 0", "search"),
        ("memory-negative", "--memory -1", "memory"),
        ("fps-zero", "--fps 0", "fps"),
        ("fps-nan", "--fps nan", "fps"),
        ("mmpx-zero", "--mm-per-px 0", "mm"),
        ("frames-reversed", "--frames 5:2", "frames"),
        ("frames-garbage", "--frames x:y", "frames"),
        ("drift-garbage", "--drift abc", "drift"),
    ]),
    ("continuum linear", "linear", [
        ("tau-1e300", "--json --tau 1e300", "tau"),
        ("tau-negative", "--tau -1", "tau"),
        ("tau-nan", "--json --tau nan", "tau"),
        ("tau-zero", "--tau 0", "tau"),
        ("plot-proc", "--tau 0.1 --plot /proc/drumrheo.png", "/proc"),
    ]),
    ("continuum steady", "steady", [
        ("theta-10", "--theta 10", "theta"),
        ("theta-nan", "--json --theta nan", "theta"),
        ("d-zero", "--d 0", "d"),
        ("h-negative", "--h -0.01", "h"),
        ("mu-order", "--mu-s 0.7 --mu-2 0.5", "mu"),
        ("phi-2", "--phi 2", "phi"),
        ("g-zero", "--g 0", "g"),
        ("rho-inf", "--rho-p inf", "rho"),
        ("i0-zero", "--i0 0", "i0"),
    ]),
    ("continuum response --freq 1 --amplitude-ratio 0.01", "response", [
        ("cells-zero", "--cells 0", "cells"),
        ("cells-garbage", "--cells many", "cells"),
        ("steps-1", "--steps-per-period 1", "steps"),
        ("epsilon-negative", "--epsilon -1", "epsilon"),
        ("maxperiods-zero", "--max-periods 0", "periods"),
        ("plot-proc", "--plot /proc/drumrheo.png", "/proc"),
    ]),
    ("continuum response", "response", [
        ("freq-negative", "--freq -1 --amplitude-ratio 0.01", "freq"),
        ("freq-nan", "--freq nan --amplitude-ratio 0.01", "freq"),
        ("amp-negative", "--freq 1 --amplitude-ratio -0.1", "ampl"),
    ]),
    ("continuum periodic", "periodic", [
        ("nt-odd", "--freq 1 --amplitude-ratio 0.01 --nt 7", "nt"),
        ("freq-zero", "--freq 0 --amplitude-ratio 0.01", "freq"),
    ]),
    ("continuum sweep", "sweep", [
        ("workers-zero", "--workers 0 --out {R}/s", "workers"),
        ("nfreq-zero", "--n-freq 0 --out {R}/s", "n-freq"),
        ("out-proc", "--quick --out /proc/drumrheo-s", "/proc"),
    ]),
    (FIT, "fit", [
        ("nboot-negative", "--n-boot -5", "n-boot"),
        ("nboot-zero-json", "--n-boot 0 --json", "n-boot"),
        ("relcut-negative", "--rel-cut -1", "rel"),
    ]),
    ("bench dem", "bench-dem", [
        ("repeats-zero", "--repeats 0 --out {R}/b", "repeats"),
        ("steps-negative", "--steps -10 --out {R}/b", "steps"),
    ]),
    ("bench tracker", "bench-tracker", [
        ("frames-zero", "--frames 0 --out-dir {R}/b", "frames"),
        ("repeats-neg", "--repeats -1 --out-dir {R}/b", "repeats"),
    ]),
]
CASES += [C(f"{prefix}-{sfx}", base.split() + (opts.split() if isinstance(opts, str) else opts),
            word)
          for base, prefix, rows in ONE_BAD_OPTION for sfx, opts, word in rows]


# ---- fixtures ------------------------------------------------------------------------------
# ---- second pass (issue 29): bad values inside files the project wrote, names in bytes,
# control characters in a spec's name ("v2-" ids; `--only '^v2-'` counts them alone)
V2_SCENE_KEYS = ("radius", "slab_length", "omega", "length", "forcing")
V2_DAMAGE = ("str", "nan", "inf", "list", "bool", "dash")
V2_NAN_AT = (("pos", 0), ("pos", 20), ("pos", 39), ("vel", 0), ("vel", 20), ("vel", 39))
V2_CTRL = ("0001", "0007", "001b", "007f", "0085", "200b", "200e", "feff")
V2_LONG = {"e-acute-51": "\u00e9" * 51, "euro-34": "\u20ac" * 34,
           "math-x-26": "\U0001d4b3" * 26, "kanji-34": "\u65e5\u672c" * 17}
V2_RUN_NAMES = {"euro-67": "\u20ac" * 67, "e-acute-101": "\u00e9" * 101,
                "math-x-51": "\U0001d4b3" * 51}
CASES += [C(f"v2-scene-{k}-{dmg}-{cmd}", f"{cmd} {{D}}/dmg-{k}-{dmg} --out {{R}}/v2out",
            f"scene.{k}") for k in V2_SCENE_KEYS for dmg in V2_DAMAGE
          for cmd in ("tracks", "compare")]
CASES += [C(f"v2-nan-{what}-{k}-{cmd}", f"{cmd} {{D}}/nan-{what}-{k} --out {{R}}/v2out",
            "results.h5", "non-finite") for what, k in V2_NAN_AT for cmd in ("tracks", "compare")]
CASES += [C(f"v2-name-ctrl-{c}-{cmd}", f"{cmd} {{D}}/name-ctrl-{c}.toml " +
            ("--runs-dir {R}" if cmd == "run" else "--out {R}/deck"), "name")
          for c in V2_CTRL for cmd in ("run", "deck")]
CASES += [C(f"v2-name-bytes-{n}-{cmd}", f"{cmd} {{D}}/name-long-{n}.toml " +
            ("--runs-dir {R}" if cmd == "run" else "--out {R}/deck"), "name", "bytes")
          for n in V2_LONG for cmd in ("run", "deck")]
CASES += [C(f"v2-run-name-bytes-{n}", ["run", TINY_ABS, "--runs-dir", "{R}", "--name", v],
            "name", "bytes") for n, v in V2_RUN_NAMES.items()]
CASES += [C("v2-phase-no-features", "phase {D}/no-features.h5", "no features")]

# ---- the commands added after the second pass ("v3-"): soak, layer-campaign, drum-figures,
# segregation, mixtures
SOAK_SWEEP = str(REPO / "dem_inputs" / "campaigns" / "soak" / "soak.sweep.toml")
LAYER_SUMMARY = str(REPO / "dem_inputs" / "campaigns" / "layer-dphi" / "summary.json")
CASES += [C(f"v3-soak-{sfx}", ["soak", SOAK_SWEEP, "--runs-dir", "{R}/soak", *opts.split()], word)
          for sfx, opts, word in (
              ("minutes-zero", "--minutes 0", "minutes"),
              ("every-reversed", "--every 30 10", "every"),
              ("every-nan", "--every nan 10", "every"),
              ("kinds-unknown", "--kinds engine,disk", "kinds"),
              ("max-kills-zero", "--max-kills 0", "max-kills"),
              ("jobs-zero", "--jobs 0", "jobs"),
              ("requeue-negative", "--requeue -1", "requeue"),
              ("summary-is-dir", "--summary {D}", "summary"))]
CASES += [C("v3-soak-missing-sweep", "soak {D}/nope-sweep.toml --runs-dir {R}/soak", "nope-sweep"),
          C("v3-layer-verdict-missing", "layer-campaign verdict {D}/nope.json --campaigns a "
            "--law x --out {R}/v", "summary"),
          C("v3-layer-verdict-law-update", ["layer-campaign", "verdict", LAYER_SUMMARY,
            "--campaigns", "deep", "--law", "x", "--law-update", "precise", "--out", "{R}/v"],
            "law-update"),
          C("v3-layer-law-update-material", ["layer-campaign", "law-update", LAYER_SUMMARY,
            "--material", "{D}/nope.toml", "--out", "{R}/u.json"], "material"),
          C("v3-drum-figures-missing", "drum-figures {D}/nope.json --out {R}/f", "summary"),
          C("v3-drum-figures-layer-summary", ["drum-figures", LAYER_SUMMARY, "--out", "{R}/f"],
            "drum-campaign summary"),
          C("v3-segregation-one-size", "segregation {D}/run-done --out {R}/s", "two grain sizes"),
          C("v3-segregation-failed-run", "segregation {D}/run-failed --out {R}/s", "run-failed"),
          C("v3-segregation-no-run", "segregation {D}/nothing --out {R}/s", "nothing"),
          C("v3-segregation-out-proc", "segregation {D}/run-done --out /proc/drumrheo-s", "/proc")]
# mixtures (issue 28's response)
CAL_MATERIAL = str(REPO / "dem_inputs" / "materials" / "glass-2mm-cal.toml")
CASES += [C("v3-mixtures-material-missing", "mixtures {D}/run-done --out {R}/m --material "
            "{D}/nope.toml", "material"),
          C("v3-mixtures-failed-run", ["mixtures", "{D}/run-failed", "--out", "{R}/m",
            "--material", CAL_MATERIAL], "run-failed"),
          C("v3-mixtures-no-run", ["mixtures", "{D}/nothing", "--out", "{R}/m", "--material",
            CAL_MATERIAL], "nothing"),
          C("v3-mixtures-skip-negative", ["mixtures", "{D}/run-done", "--out", "{R}/m",
            "--material", CAL_MATERIAL, "--skip", "-1"], "skip"),
          C("v3-mixtures-reference-missing", ["mixtures", "{D}/run-done", "--out", "{R}/m",
            "--material", CAL_MATERIAL, "--reference", "{D}/nope.json"], "reference"),
          C("v3-mixtures-figures-missing", "mixtures-figures {D}/nope.json --out {R}/m",
            "summary"),
          C("v3-mixtures-figures-layer-summary", ["mixtures-figures", LAYER_SUMMARY, "--out",
            "{R}/m"], "mixtures summary")]


def _toml_with(base: dict, **dotted) -> str:
    import copy
    import tomli_w
    d = copy.deepcopy(base)
    for key, v in dotted.items():
        cur = d
        parts = key.split(".")
        for p in parts[:-1]:
            m = re.fullmatch(r"(\w+)\[(\d+)\]", p)
            cur = cur[m.group(1)][int(m.group(2))] if m else cur.setdefault(p, {})
        if v is _DEL:
            cur.pop(parts[-1], None)
        else:
            cur[parts[-1]] = v
    return tomli_w.dumps(d)


_DEL = object()


def _tracks(n_frames=400, fps=500.0, n_part=40, seed=0):
    import numpy as np
    import pandas as pd
    from harness.tracks import format as T
    rng = np.random.default_rng(seed)
    t = np.arange(n_frames) / fps
    xd = 5.0 + 3.0 * np.cos(2 * np.pi * 4.0 * t + 0.7)
    rows = []
    for p in range(n_part):
        L = int(rng.integers(min(100, n_frames), n_frames + 1))
        s = int(rng.integers(0, n_frames - L + 1))
        fr = np.arange(s, s + L)
        x = 100 + rng.uniform(0, 300) + 2.0 * np.cos(2 * np.pi * 4.0 * t[fr] + 0.2)
        y = rng.uniform(0, 50) + 800.0 * (t[fr] - t[fr][0])
        rows.append(pd.DataFrame(dict(frame=fr, particle=p, x=x, y=y)))
    df = pd.concat(rows, ignore_index=True)
    meta = T.make_meta(fps=fps, mm_per_px=0.1, image_width=512, image_height=512,
                       camera={"model": "synthetic"}, source={"kind": "video", "path": "syn"},
                       t0=0.0)
    return T.Tracks(df, pd.DataFrame(dict(frame=np.arange(n_frames), x_drum=xd)),
                    meta).validate()


def _run_folder(d: Path, name: str, state: str, plant=None, forcing=True, error=None):
    """A run folder written with the run store (not a simulation): 60 grains in a drum."""
    import numpy as np
    from harness.dem.store import ResultsWriter, RunDir
    rd = RunDir(d / name).create()
    w = ResultsWriter(rd)
    rng = np.random.default_rng(3)
    dt, n = 1e-5, 60
    base = np.c_[rng.uniform(0, 0.008, n), rng.uniform(-0.02, 0.02, n),
                 rng.uniform(-0.025, -0.005, n)]
    rows = []
    for k in range(40):
        step = 1000 + 200 * k
        pos = base + [0.0, 0.0, 0.0]
        pos[:, 1] += 0.01 * k * 200 * dt
        if plant:
            pos = plant(k, pos)
        parts = {"id": np.arange(1, n + 1), "type": np.ones(n, np.int32),
                 "radius": np.full(n, 0.002), "pos": pos, "vel": np.zeros((n, 3))}
        x = 1e-4 * np.cos(2 * np.pi * 5 * (step - 1000) * dt)
        rows.append((step, step * dt, parts, x, 0.0, np.nan, np.nan))
    w.append_many(rows)
    scene = {"kind": "drum", "radius": 0.03, "slab_length": 0.008, "axis": "x", "omega": 3.0,
             "forcing": [[1e-4, 5.0, 0.0]] if forcing else []}
    attrs = {"spec_digest": "d" * 64, "scene": "drum", "dt": dt, "engine_version": "test",
             "phase_reference": {"t0": 0.01, "osc_start_step": 1000}}
    if state == "done":
        w.finalize(attrs, scene, {"step": np.array([1000, 8800])})
    else:
        w.close()
    rd.write_status(state=state, spec_digest="d" * 64, name=name,
                    **({"error": error} if error else {}))
    return rd.path


def _v2_fixtures(d: Path, base: dict) -> None:
    """The second pass's files: done runs with one damaged /scene attribute or one
    non-finite dump, specs with bad names, a tracks file with no features."""
    import h5py
    import numpy as np
    bad = {"str": "{broken", "nan": float("nan"), "inf": float("inf"), "list": "[1.0, 2.0]",
           "bool": True, "dash": "-"}
    bad_forcing = {"str": "{broken", "nan": "[[NaN, 5.0, 0.0]]", "inf": "[[0.0001, Infinity, 0.0]]",
                   "list": "[[1.0]]", "bool": True, "dash": '[["a", 5.0, 0.0]]'}
    for k in V2_SCENE_KEYS:
        for dmg in V2_DAMAGE:
            p = _run_folder(d, f"dmg-{k}-{dmg}", "done")
            with h5py.File(p / "results.h5", "r+") as f:
                f["scene"].attrs[k] = (bad_forcing if k == "forcing" else bad)[dmg]
    for what, k in V2_NAN_AT:
        p = _run_folder(d, f"nan-{what}-{k}", "done")
        with h5py.File(p / "results.h5", "r+") as f:
            a = int(f["particles/offsets"][k])
            f[f"particles/{what}"][a + 2, 1] = np.nan
    for c in V2_CTRL:
        (d / f"name-ctrl-{c}.toml").write_text(
            _toml_with(base, name="PLACEHOLDER").replace('"PLACEHOLDER"', f'"a\\u{c}b"'),
            encoding="utf-8")
    for n, v in V2_LONG.items():
        (d / f"name-long-{n}.toml").write_text(_toml_with(base, name=v), encoding="utf-8")
    from harness.tracks import format as T
    tr = _tracks(n_frames=50, n_part=3)
    tr.features = tr.features.iloc[0:0]
    T.write_tracks(d / "no-features.h5", tr)


def make_fixtures(d: Path) -> Path:
    """Every file the cases read, in ``d`` (built with the checkout under test)."""
    import tomllib
    import h5py
    import numpy as np
    from harness.tracks import format as T
    d.mkdir(parents=True, exist_ok=True)
    base = tomllib.loads((REPO / TINY).read_text())
    specs = {
        "empty": "", "only-name": 'name = "x"\n',
        "broken": "[scene\nkind = drum\n",
        "seed-huge": _toml_with(base, **{"numerics.seed": 2**61 - 1}),
        "seed-2p31": _toml_with(base, **{"numerics.seed": 2**31 + 11}),
        "seed-composite": _toml_with(base, **{"numerics.seed": 10403}),
        "seed-float": _toml_with(base, **{"numerics.seed": 32452843.5}),
        "seed-negative": _toml_with(base, **{"numerics.seed": -7}),
        "fill-nan": _toml_with(base, **{"scene.fill": float("nan")}),
        "fill-inf": _toml_with(base, **{"scene.fill": float("inf")}),
        "fill-string": _toml_with(base, **{"scene.fill": "half"}),
        "omega-zero": _toml_with(base, **{"scene.omega": 0.0}),
        "omega-big": _toml_with(base, **{"scene.omega": 100.0}),
        "radius-neg": _toml_with(base, **{"scene.radius": -0.03}),
        "density-nan": _toml_with(base, **{"grains.density": float("nan")}),
        "friction-neg": _toml_with(base, **{"grains.friction": -0.5}),
        "restitution-2": _toml_with(base, **{"grains.restitution": 2.0}),
        "poisson-half": _toml_with(base, **{"grains.poisson": 0.5}),
        "unknown-key": _toml_with(base, **{"grains.bogus": 1.0}),
        "kind-box": _toml_with(base, **{"scene.kind": "box"}),
        "kind-none": _toml_with(base, **{"scene.kind": _DEL}),
        "no-forcing": _toml_with(base, **{"forcing": _DEL}),
        "freq-neg": _toml_with(base, **{"forcing.components[0].frequency": -5.0}),
        "accel-g": _toml_with(base, **{"forcing.components[0].peak_acceleration": 12.0}),
        "dt-huge": _toml_with(base, **{"numerics.dt": 1e-3}),
        "dt-neg": _toml_with(base, **{"numerics.dt": -1e-5}),
        "dumprate-zero": _toml_with(base, **{"output.dump_rate": 0.0}),
        "record-neg": _toml_with(base, **{"schedule.record": -0.4}),
        "chunks-float": _toml_with(base, **{"schedule.fill_max_chunks": 2.5}),
        "layer-theta60": _toml_with(tomllib.loads(
            (REPO / "dem_inputs/examples/tiny-layer.toml").read_text()),
            **{"scene.theta": 1.047}),
        "diam-empty": _toml_with(base, **{"grains.diameters": [],
                                          "grains.volume_fractions": []}),
    }
    for k, v in specs.items():
        (d / f"{k}.toml").write_text(v)
    (d / "latin1.toml").write_bytes('name = "caf\xe9"\n[scene]\nkind = "drum"\n'
                                    .encode("latin-1"))
    (d / "random.bin").write_bytes(bytes(np.random.default_rng(0).integers(0, 256, 3000,
                                                                          dtype=np.uint8)))
    tiny = str(REPO / TINY)
    sweeps = {
        "ok": f'name = "ok"\nbase = "{tiny}"\n[grid]\n"scene.omega" = [2.0, 2.5]\n',
        "dup": f'name = "dup"\nbase = "{tiny}"\n[grid]\n"scene.omega" = [2.0, 2.0]\n',
        "dup2": f'name = "dup2"\nbase = "{tiny}"\n[grid]\n"scene.omega" = [2.5, 2.50]\n'
                '"scene.fill" = [0.5]\n',
        "dotdot": f'name = ".."\nbase = "{tiny}"\n[grid]\n"scene.omega" = [2.0]\n',
        "pointdot": f'name = "p"\nbase = "{tiny}"\n[grid]\n"numerics.rolling_model" = '
                    '["..", "cdt"]\n',
        "emptylist": f'name = "e"\nbase = "{tiny}"\n[grid]\n"scene.omega" = []\n',
        "badfield": f'name = "b"\nbase = "{tiny}"\n[grid]\n"grains.bogus" = [1.0]\n',
        "badvalue": f'name = "v"\nbase = "{tiny}"\n[grid]\n"scene.fill" = [0.5, 1.5]\n',
        "nobase": 'name = "n"\nbase = "no/such/spec.toml"\n[grid]\n"scene.omega" = [2.0]\n',
    }
    for k, v in sweeps.items():
        (d / f"{k}-sweep.toml").write_text(v)
    (d / "latin1-sweep.toml").write_bytes('name = "s\xe9"\n'.encode("latin-1"))
    # tracks files
    good = T.write_tracks(d / "good.h5", _tracks())
    (d / "empty.h5").write_bytes(b"")
    raw = good.read_bytes()
    (d / "truncated.h5").write_bytes(raw[: len(raw) // 2])
    (d / "random.h5").write_bytes(bytes(np.random.default_rng(1).integers(
        0, 256, 5000, dtype=np.uint8)))

    def variant(name, edit):
        p = d / name
        p.write_bytes(raw)
        with h5py.File(p, "a") as h:
            edit(h)

    def nan_drum(h):
        x = h["drum/x_drum"][()]
        x[::7] = np.nan
        h["drum/x_drum"][...] = x
    variant("nan-drum.h5", nan_drum)
    variant("no-drum.h5", lambda h: h.__delitem__("drum"))
    variant("fps0.h5", lambda h: h.attrs.__setitem__("fps", 0.0))
    variant("fpsnan.h5", lambda h: h.attrs.__setitem__("fps", float("nan")))

    def nan_x(h):
        x = h["tracks/x"][()]
        x[::5] = np.nan
        del h["tracks/x"]
        h["tracks"].create_dataset("x", data=x)
    variant("nan-x.h5", nan_x)
    T.write_tracks(d / "one-frame.h5", _tracks(n_frames=1, n_part=3))
    # run folders
    _run_folder(d, "run-done", "done")
    _run_folder(d, "run-failed", "failed", error="fill: 14 of 385 grains inserted")
    _run_folder(d, "run-running", "running")

    def nanpos(k, pos):
        if k == 5:
            pos = pos.copy()
            pos[3, 0] = np.nan
        return pos
    _run_folder(d, "run-nan", "done", plant=nanpos)
    _run_folder(d, "run-noforcing", "done", forcing=False)
    for name, content in (("run-random", bytes(range(256)) * 20), ("run-empty", b"")):
        p = _run_folder(d, name, "done")
        (p / "results.h5").write_bytes(content)
    _v2_fixtures(d, base)
    (d / "foreign").mkdir(exist_ok=True)
    (d / "foreign" / "thesis.tex").write_text("not a run")
    # videos
    (d / "corrupt.tif").write_bytes(b"II*\x00" + bytes(range(200)))
    (d / "corrupt.cihx").write_bytes(b"\x00\xff<cih" + bytes(range(100)))
    from PIL import Image
    for sub, n in (("pngdir", 6), ("pngdir-one", 1), ("pngdir-corrupt", 4)):
        (d / sub).mkdir(exist_ok=True)
        for i in range(n):
            img = np.zeros((64, 64), np.uint8)
            img[20:25, 10 + 3 * i:15 + 3 * i] = 200
            Image.fromarray(img).save(d / sub / f"f{i:03d}.png")
    (d / "pngdir-corrupt" / "f002.png").write_bytes(b"\x89PNG\r\n\x1a\n" + b"garbage" * 10)
    (d / "emptydir").mkdir(exist_ok=True)
    # fit CSVs
    (d / "fit-header.csv").write_text("frequency;lag;error\n1,0.1,0.01\n2,0.2,0.01\n3,0.3,0.01\n")
    (d / "fit-nan.csv").write_text("1,0.1,0.01\n2,nan,0.01\n3,0.3,0.01\n")
    (d / "latin1.csv").write_bytes("1,0.1,0.01\n# caf\xe9\n".encode("latin-1"))
    return d


# ---- classification ------------------------------------------------------------------------
NAN_RE = re.compile(r"(?<![\w\"])(NaN|-?Infinity)(?![\w\"])")


def classify(case: Case, rc, out: str, err: str, timed_out: bool = False,
             engine_started: bool = False) -> tuple[str, str]:
    """(outcome, reason) for what the command did with a bad input."""
    if engine_started:
        return "accepted", "the engine was started"
    if timed_out:
        return "hang", "still running at the timeout"
    if "Traceback (most recent call last)" in err:
        return "traceback", err.strip().splitlines()[-1][:200] if err.strip() else ""
    if NAN_RE.search(out):
        return "nan", "bare NaN/Infinity in stdout"
    if rc == 0:
        return "accepted", "exit code 0"
    lines = [ln for ln in err.strip().splitlines() if "error:" in ln]
    if len(lines) != 1:
        return "unclear", f"{len(lines)} error lines"
    line = lines[0].lower()
    missing = [e for e in case.expect if e.lower() not in line]
    if missing:
        return "unclear", f"does not name {missing}: {lines[0][:200]}"
    if "none" in line.split("=")[-1][:8] and "valid" not in line:
        return "unclear", lines[0][:200]
    return "clear", lines[0][:200]


def expand(case: Case, fixtures: Path, runs: Path) -> list[str]:
    return [a.replace("{D}", str(fixtures)).replace("{R}", str(runs)) for a in case.argv]


def run_subprocess(case: Case, repo: Path, fixtures: Path, work: Path,
                   timeout: float = 30.0) -> tuple[str, str]:
    """Run one case as ``python -m harness.cli`` of ``repo``; classify it."""
    runs = work / case.id
    runs.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ, PYTHONPATH=str(repo), OMPI_ALLOW_RUN_AS_ROOT="1",
               OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1", MPLBACKEND="Agg")
    p = subprocess.Popen([sys.executable, "-m", "harness.cli", *expand(case, fixtures, runs)],
                         cwd=runs, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         stdin=subprocess.DEVNULL, text=True, errors="replace",
                         start_new_session=True)
    engine = False
    try:
        out, err = p.communicate(timeout=timeout)
        timed_out = False
    except subprocess.TimeoutExpired:
        engine = _engine_in_session(p.pid)
        os.killpg(p.pid, signal.SIGKILL)
        out, err = p.communicate()
        timed_out = True
    engine = engine or any((runs / x).exists() for x in ("x",)) or \
        any(q.name == "status.json" and '"running"' in q.read_text(errors="replace")
            for q in runs.rglob("status.json"))
    return classify(case, p.returncode, out, err, timed_out, engine)


def _engine_in_session(sid: int) -> bool:
    for q in Path("/proc").iterdir():
        if not q.name.isdigit():
            continue
        try:
            if os.getsid(int(q.name)) == sid and b"liggghts" in (q / "cmdline").read_bytes():
                return True
        except OSError:
            pass
    return False


def main(argv=None) -> int:
    import argparse
    import tempfile
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repo", type=Path, default=REPO, help="checkout to test")
    ap.add_argument("--json", type=Path, help="write the counts and every case's outcome")
    ap.add_argument("--timeout", type=float, default=30.0)
    ap.add_argument("--only", default=None, help="regex of case ids")
    a = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="drumrheo-bad-") as tmp:
        tmp = Path(tmp)
        # the fixtures are written with the checkout under test (its own formats)
        subprocess.run([sys.executable, "-c",
                        f"import sys; sys.path.insert(0, {str(Path(__file__).parent)!r});"
                        f"import bad_inputs; from pathlib import Path;"
                        f"bad_inputs.make_fixtures(Path({str(tmp / 'fx')!r}))"],
                       env=dict(os.environ, PYTHONPATH=str(a.repo)), check=True)
        results, counts = [], {}
        for case in CASES:
            if a.only and not re.search(a.only, case.id):
                continue
            t0 = time.monotonic()
            outcome, why = run_subprocess(case, a.repo.resolve(), tmp / "fx", tmp / "w",
                                          a.timeout)
            counts[outcome] = counts.get(outcome, 0) + 1
            results.append({"id": case.id, "outcome": outcome, "why": why,
                            "s": round(time.monotonic() - t0, 2)})
            print(f"{outcome:10s} {case.id:32s} {why[:110]}", flush=True)
    print(json.dumps({"n": len(results), **counts}))
    if a.json:
        a.json.write_text(json.dumps({"repo": str(a.repo), "n": len(results),
                                      "counts": counts, "cases": results}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
