"""``drumrheo bench dem --profile``: where a DEM step's time goes, per scene, beside the
engine's own granular benchmark, and what each deck feature costs when changed alone.

Scenes (each prepared once with ``drumrheo run``: fill, settle, a short spin-up; cached by
digest under ``<out>/profile/prep/``; every measurement then runs ``--steps`` record steps
from the record-start checkpoint with the bare engine on one rank, dumps on):

* ``drum``: the calibrated drum of the Fig. 2 design (``drum-dphi-fig2.toml``: R = 5 cm,
  2 mm beads, mu_p 0.181, 0.18 Hz, six axial sinusoids) in an 8 mm periodic slab;
* ``layer``: the oscillated inclined layer (``layer-dphi-precise.toml``: 10 d deep, 10 d x
  10 d, random frozen base, 26 deg).

The chute reference (``dem_inputs/templates/chute.in``) is LAMMPS' ``bench/in.chute`` rebuilt
for the same engine in the same run: Hooke springs with history, skin 0.1 d, frozen base
excluded from the neighbour list, 26 deg, from an fcc start.

Figures per case, from the engine's own log (:func:`parse_log`): the loop time of the timed
steps, its split (Pair, Neigh, Comm, Output, Other; LIGGGHTS 3.8 counts the fixes and the
mesh wall under Other), the neighbours per grain of the last list, and (from the first
unchanged deck's last dump, :func:`coordination`) the contacts per grain. Grain-steps/s = grains x
steps / loop time. Variants change one feature each (:data:`VARIANTS`); they run interleaved
with the unchanged deck (base, v1, v2, ..., base, v1, ...) ``--repeats`` times, and a
variant's speed-up is the median over repeats of base loop time / variant loop time.
"""
from __future__ import annotations

import os
import re
import shutil
import statistics
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from continuum.tools.io import atomic_write_text, json_safe, save_png, write_json
from continuum.params import G

REPO = Path(__file__).resolve().parents[2]
SECTIONS = ("Pair", "Neigh", "Comm", "Output", "Modify", "Other")
_LOOP_RE = re.compile(r"^Loop time of ([\d.eE+-]+) on (\d+) procs for (\d+) steps with "
                      r"(\d+) atoms", re.M)
# LIGGGHTS 3.8: "Pair  time (%) = 1.83 (77.5)"; LAMMPS: "Pair    | min | avg | max |%varavg| %total"
_SEC_LIG = re.compile(r"^(Pair|Neigh|Comm|Outpt|Output|Modify|Other)\s+time \(%\) = "
                      r"([\d.eE+-]+)", re.M)
_SEC_LMP = re.compile(r"^(Pair|Neigh|Comm|Output|Modify|Other)\s+\|\s*[\d.eE+-]*\s*\|\s*"
                      r"([\d.eE+-]+)", re.M)
_NEIGH_RE = re.compile(r"^Ave neighs/atom = ([\d.eE+-]+)", re.M)
_BUILDS_RE = re.compile(r"^Neighbor list builds = (\d+)", re.M)
_DANGER_RE = re.compile(r"^Dangerous builds = (\d+)", re.M)


@dataclass
class LoopBlock:
    """One ``run`` of an engine log: its loop time, the split, the neighbour statistics."""
    loop_s: float
    procs: int
    steps: int
    atoms: int
    sections_s: dict = field(default_factory=dict)
    neighbors_per_atom: float | None = None
    builds: int | None = None
    dangerous: int | None = None


def parse_log(text: str) -> list[LoopBlock]:
    """Every timed ``run`` block of a LIGGGHTS or LAMMPS log, in order."""
    heads = list(_LOOP_RE.finditer(text))
    out = []
    for i, m in enumerate(heads):
        body = text[m.end(): heads[i + 1].start() if i + 1 < len(heads) else len(text)]
        secs = {}
        for rx in (_SEC_LIG, _SEC_LMP):
            for name, val in rx.findall(body):
                secs["Output" if name == "Outpt" else name] = float(val)
        nb, bl, dg = (_NEIGH_RE.search(body), _BUILDS_RE.search(body), _DANGER_RE.search(body))
        out.append(LoopBlock(float(m.group(1)), int(m.group(2)), int(m.group(3)),
                             int(m.group(4)), secs, float(nb.group(1)) if nb else None,
                             int(bl.group(1)) if bl else None, int(dg.group(1)) if dg else None))
    return out


def timed_figures(blocks: list[LoopBlock]) -> dict:
    """Grain-steps/s, us per grain-step and the time split over the blocks that took steps."""
    timed = [b for b in blocks if b.steps > 0]
    if not timed:
        raise RuntimeError("the engine log has no timed run")
    loop = sum(b.loop_s for b in timed)
    gsteps = sum(b.steps * b.atoms for b in timed)
    secs = {k: sum(b.sections_s.get(k, 0.0) for b in timed) for k in SECTIONS}
    last = timed[-1]
    return {"loop_s": loop, "steps": sum(b.steps for b in timed), "grains": last.atoms,
            "grain_steps_per_s": gsteps / loop, "us_per_grain_step": 1e6 * loop / gsteps,
            "fractions": {k.lower(): v / loop for k, v in secs.items()},
            "pair_fraction": secs["Pair"] / loop,
            "neighbors_per_grain": last.neighbors_per_atom,
            "neighbor_builds": sum(b.builds or 0 for b in timed),
            "dangerous_builds": sum(b.dangerous or 0 for b in timed)}


# --- the chute reference ------------------------------------------------------------------
def chute_header(d: float = 0.002, rho: float = 2500.0, g: float = G, theta_deg: float = 26.0,
                 cells=(14, 7, 11), settle: int = 60000, steps: int = 2000, phase: int = 0,
                 restart: str = "chute.restart") -> dict:
    """in.chute's LJ settings (d = m = g = 1) in SI units for grains of diameter ``d``."""
    import math
    m = rho * math.pi * d ** 3 / 6.0
    t0 = math.sqrt(d / g)
    kn = 2e5 * m * g / d
    gn = 50.0 / t0
    nx, ny, nz = (int(c) for c in cells)
    th = math.radians(theta_deg)
    return {"phase": int(phase), "restart": str(restart), "d": d, "rho": rho,
            "a": d * math.sqrt(2.0), "nx": nx, "ny": ny, "nz": nz, "ztop": nz + 6,
            "zfill": nz + 0.5, "skin": 0.1 * d, "dt": 1e-4 * t0, "kn": kn, "kt": 2.0 / 7.0 * kn,
            "gn": gn, "gt": 0.5 * gn, "mu": 0.5, "g": g, "gx": math.sin(th), "gz": -math.cos(th),
            "vr": 0.2 * math.sqrt(g * d), "settle": int(settle), "steps": int(steps),
            "thermo_every": max(int(steps) // 2, 1)}


def render_chute(out_dir: Path, name: str = "in.chute", **kw) -> Path:
    h = chute_header(**kw)
    head = "".join(f"variable {k} string {v}\n" if isinstance(v, str) else
                   f"variable {k} equal {v!r}\n" for k, v in h.items())
    p = Path(out_dir) / name
    atomic_write_text(p, head + (REPO / "dem_inputs" / "templates" / "chute.in").read_text())
    return p


def prepare_chute(engine, out_dir: Path, **kw) -> Path:
    """Phase 0 (build, melt, settle) once, cached by its header: the restart file."""
    import hashlib
    import json
    h = chute_header(**{k: v for k, v in kw.items() if k != "steps"})
    key = hashlib.sha256(json.dumps({k: v for k, v in h.items() if k not in
                                     ("steps", "thermo_every")}, sort_keys=True).encode())
    d = Path(out_dir).absolute() / f"prep-{key.hexdigest()[:8]}"
    done = d / "chute.restart"
    if done.exists():
        return done
    if d.exists():
        shutil.rmtree(d)
    d.mkdir(parents=True)
    inp = render_chute(d, "in.chute.settle", phase=0, restart="chute.restart.tmp",
                       **{k: v for k, v in kw.items() if k != "steps"})
    if engine.run_bare(inp, d, 1, log_file="log.settle") != 0:
        raise RuntimeError(f"the chute reference's settling failed in {d}: see screen.bare.txt")
    (d / "chute.restart.tmp").rename(done)              # complete only when written whole
    return done


def run_chute(engine, out_dir: Path, prep_dir: Path | None = None, **kw) -> dict:
    """The chute reference: settled once (:func:`prepare_chute`), then ``steps`` timed steps
    from that state; figures of the timed steps, the neighbours of a fresh list at the final
    positions (``run 0``) and the contacts there."""
    out_dir = Path(out_dir).absolute()
    state = prepare_chute(engine, prep_dir or out_dir.parent / "chute-prep", **kw)
    if out_dir.exists():
        shutil.rmtree(out_dir)
    out_dir.mkdir(parents=True)
    inp = render_chute(out_dir, phase=1, restart=str(state), **kw)
    rc = engine.run_bare(inp, out_dir, 1, log_file="log.chute")
    if rc != 0:
        raise RuntimeError(f"the chute reference failed in {out_dir} (rc {rc})")
    blocks = parse_log((out_dir / "log.chute").read_text())
    fig = timed_figures(blocks[:1])                  # timed, run 0
    fig["final_neighbors_per_grain"] = blocks[-1].neighbors_per_atom
    box, a = read_text_dump(out_dir / "final.dump")
    fig["coordination"] = coordination(a[:, 3:6], a[:, 2], a[:, 1], box, (True, True, False),
                                       exclude_type=2)
    return fig


def read_text_dump(path: Path):
    """(box (3, 2), rows id type radius x y z) of a one-snapshot text ``dump custom``."""
    lines = Path(path).read_text().splitlines()
    i = next(k for k, x in enumerate(lines) if x.startswith("ITEM: BOX BOUNDS"))
    box = np.array([[float(v) for v in lines[i + k].split()[:2]] for k in (1, 2, 3)])
    j = next(k for k, x in enumerate(lines) if x.startswith("ITEM: ATOMS"))
    return box, np.array([[float(v) for v in x.split()] for x in lines[j + 1:] if x.strip()])


def coordination(x, radius, types, box, periodic, exclude_type=None) -> float:
    """Mean contacts per grain (pairs with r < r_i + r_j, counted at both ends; minimum image
    along the periodic axes; pairs of ``exclude_type`` with itself left out, as the engine's
    neighbour exclusion does)."""
    from scipy.spatial import cKDTree
    x = np.asarray(x, float).copy()
    box = np.asarray(box, float)
    size = np.empty(3)
    for k in range(3):
        if periodic[k]:
            size[k] = box[k, 1] - box[k, 0]
            x[:, k] = np.mod(x[:, k] - box[k, 0], size[k])
        else:
            x[:, k] -= x[:, k].min()
            size[k] = 4.0 * (x[:, k].max() + 1.0)            # never wraps
    pairs = cKDTree(x, boxsize=size).query_pairs(2.0 * float(np.max(radius)), output_type="ndarray")
    if len(pairs) == 0:
        return 0.0
    i, j = pairs[:, 0], pairs[:, 1]
    d = x[i] - x[j]
    for k in range(3):
        if periodic[k]:
            d[:, k] -= size[k] * np.round(d[:, k] / size[k])
    touch = np.sqrt((d ** 2).sum(1)) < radius[i] + radius[j]
    if exclude_type is not None:
        touch &= ~((types[i] == exclude_type) & (types[j] == exclude_type))
    return 2.0 * float(touch.sum()) / len(x)


# --- scenes and variants --------------------------------------------------------------------
SCENES = {
    "drum": ("drum-dphi-fig2.toml", {"name": "profile-drum", "scene.length": 0.008,
                                     "schedule.spinup_min_chunks": 2,
                                     "schedule.spinup_max_chunks": 2}),
    "layer": ("layer-dphi-precise.toml", {"name": "profile-layer", "schedule.spinup_chunk": 0.5,
                                          "schedule.spinup_min_chunks": 2,
                                          "schedule.spinup_max_chunks": 2}),
}

# the oscillation law as the decks wrote it before it moved into the header with its numbers
# (every slot, every number a variable lookup): harness.dem.deck.forcing_formulas
_S8 = range(1, 9)
LOOKUP_FORMULAS = {
    "xd": "+".join(f"v_A{k}*(cos(v_w{k}*(step-v_n0)+v_p{k})-cos(v_p{k}))" for k in _S8),
    "vd": "-2.0*(" + "+".join(f"v_A{k}*sin(v_w{k}*(step-v_n0-0.5)+v_p{k})*sin(0.5*v_w{k})"
                             for k in _S8) + ")/v_dt",
    "ud": "-(" + "+".join(f"v_A{k}*v_w{k}*sin(v_w{k}*(step-v_n0)+v_p{k})" for k in _S8) + ")/v_dt",
}
_LOOKUPS = tuple(("re", rf'^variable {k} equal ".*"$', f'variable {k} equal "{f}"')
                 for k, f in LOOKUP_FORMULAS.items())
_NO_SORT = (("atom_modify     map array sort 1000 0.0", "atom_modify     map array sort 0 0"),)

# name -> (scenes, spec changes (skin in d), deck edits, physics). An edit is (old, new) text,
# ("@name", value) a header variable, or ("re", pattern, replacement) a line.
VARIANTS = {
    "decks before (skin 0.5 d, no sort, lookup formulas)": (
        ("drum", "layer"), {"numerics.skin": 0.5}, _NO_SORT + _LOOKUPS,
        "none (round-off; the formulas bitwise)"),
    "skin 0.5 d (before)": (("drum", "layer"), {"numerics.skin": 0.5}, (), "none (round-off)"),
    "skin 0.1 d": (("drum", "layer"), {"numerics.skin": 0.1}, (), "none (round-off)"),
    "no atom sort (before)": (("drum", "layer"), {}, _NO_SORT, "none (round-off)"),
    "lookup formulas (before)": (("drum", "layer"), {}, _LOOKUPS, "none (bitwise)"),
    "no rolling friction": (("drum", "layer"), {"numerics.rolling_model": "off"}, (),
                            "removes the rolling resistance: another material"),
    "no dumps": (("drum", "layer"), {}, (("@dump_every", 100000000),), "none (no output)"),
    "no time-step check, no thermo": (("drum", "layer"), {}, (("@check_every", 100000000),
                                                              ("@thermo_every", 100000000)),
                                      "none (no check, no output)"),
    "smooth rotating cylinder": (("drum",), {}, (
        ("mesh n_meshes 1 meshes cyl", "primitive type 3 xcylinder ${R} 0. 0. shear y "
                                       "${omega_R}"),
        ("fix osc all move/mesh mesh cyl linear/variable v_vd v_vzero v_vzero", ""),
        ("fix rot all move/mesh mesh cyl rotate origin 0. 0. 0. axis 1. 0. 0. period "
         "${rot_period}", "")),
        "the 120-gon becomes a smooth cylinder; the axial forcing would have to move to the "
        "drum's frame (cost measured without it)"),
    "Hooke springs at the Hertz stiffness of a 0.5 % d overlap": (("drum", "layer"), {}, (
        ("pair_style      gran", "@hooke"),),
        "another contact law: linear springs (the classic mu(I) studies' model)"),
    "base excluded from the neighbour list": (("layer",), {}, (
        ("neigh_modify    delay 0", "neigh_modify    delay 0 exclude type 3 3"),),
        "none for the motion (the frozen base's own forces are unused); base-base contacts "
        "leave the contact dumps"),
}


def expand_edits(spec, edits) -> tuple:
    """The variant's edits with the spec-dependent ones (``"@hooke"``) written out."""
    out = tuple(e for e in edits if e[-1] != "@hooke")
    return out + (hooke_edits(spec) if len(out) < len(edits) else ())


def hooke_edits(spec, overlap_d: float = 0.005):
    """Deck edits for ``hooke/stiffness`` springs equal to the Hertz contact's tangent stiffness
    k_n = 2 E* sqrt(R* delta) at delta = ``overlap_d`` d (grain-grain: E* = E / (2 (1 - nu^2)),
    R* = d / 4), k_t = 2/7 k_n, and the damping of the spec's restitution for a linear spring
    (gamma_n = -2 ln e sqrt(k_n / m*) / sqrt(pi^2 + ln^2 e) per unit effective mass)."""
    import math
    g = spec.grains
    d = g.d_max
    Es = g.youngs_modulus / (2.0 * (1.0 - g.poisson ** 2))
    kn = 2.0 * Es * math.sqrt(0.25 * d * overlap_d * d)
    m = g.density * math.pi * d ** 3 / 6.0
    ln_e = math.log(g.restitution)
    gn = -2.0 * ln_e * math.sqrt(kn / (0.5 * m)) / math.sqrt(math.pi ** 2 + ln_e ** 2)
    vals = {"kn": kn, "kt": 2.0 / 7.0 * kn, "gamman": gn, "gammat": 0.5 * gn}
    props = "".join(f"fix mh_{k} all property/global {k} peratomtypepair 3 "
                    + " ".join([repr(v)] * 9) + "\n" for k, v in vals.items())
    return (("pair_style      gran", props + "pair_style      gran"),
            ("re", r"^variable contact string .*$", "variable contact string hooke/stiffness"))


def _variant_spec(spec, changes: dict):
    ch = {k: (v * spec.grains.d_max if k == "numerics.skin" else v) for k, v in changes.items()}
    return spec.replace(**ch) if ch else spec


def _edit(text: str, edits, extra_vars: dict) -> str:
    """Replace lines of the rendered deck; ("@name", value) sets a header variable (after the
    header, before the body, which a reload re-enters at ``label body_start``); ("re",
    pattern, replacement) replaces the one line the pattern matches."""
    extra = dict(extra_vars)
    for e in edits:
        if e[0] == "re":
            text, k = re.subn(e[1], lambda m, r=e[2]: r, text, flags=re.M)
            if k != 1:
                raise RuntimeError(f"deck edit: {e[1]!r} matched {k} lines, not one")
            continue
        old, new = e
        if old.startswith("@"):
            extra[old[1:]] = new
            continue
        if old not in text:
            raise RuntimeError(f"deck edit: {old!r} is not in the deck (template changed?)")
        text = text.replace(old, new)
    if extra:
        mark = "label body_start"
        if mark not in text:
            raise RuntimeError("deck edit: no 'label body_start' in the deck")
        head = "".join(f"variable {k} equal {v!r}\n" for k, v in extra.items())
        text = text.replace(mark, head + mark, 1)
    return text


def prepare_scene(scene: str, steps: int, out: Path, say=print) -> dict:
    from harness.dem.runner import run_spec
    from harness.dem.spec import load_spec
    from harness.dem.store import RunDir
    fname, changes = SCENES[scene]
    spec = load_spec(REPO / "dem_inputs" / "examples" / fname).replace(**changes)
    per = spec.dump_every
    steps = max(per, int(round(steps / per)) * per)
    spec = spec.replace(**{"schedule.record": steps * spec.dt,
                           "output.checkpoint_interval": 10.0 * max(steps * spec.dt, 1.0)})
    name = f"{scene}-{spec.digest()[:8]}"
    say(f"bench dem --profile: preparing {scene} (cached in {out / 'prep' / name}) ...")
    st = run_spec(spec, out / "prep", name=name, progress=False)
    if st.get("state") != "done":
        raise RuntimeError(f"profile preparation of {scene} failed: {st.get('error')}")
    prep = out / "prep" / name
    n0 = int(st["markers"]["oscillation_start_step"])
    ck = next(p for s, p in RunDir(prep).checkpoints() if s == n0 and "record" in p.name)
    return {"spec": spec, "prep": prep, "n0": n0, "checkpoint": ck, "steps": steps,
            "engine_version": st.get("engine_version")}


def run_case(info: dict, dst: Path, engine, spec_changes=None, edits=(), count_contacts=False):
    """``count_contacts``: also the coordination of the last dump (:func:`coordination`)."""
    """The record phase from the prepared checkpoint with one variant; the log's figures."""
    from harness.dem import deck as deckmod
    spec = _variant_spec(info["spec"], spec_changes or {})
    dst = Path(dst).absolute()
    if dst.exists():
        shutil.rmtree(dst)
    (dst / "restart").mkdir(parents=True)
    shutil.copytree(info["prep"] / "deck", dst / "deck")
    shutil.copy2(info["checkpoint"], dst / "restart" / info["checkpoint"].name)
    rdk = deckmod.render_resume(spec, dst / "deck", dst / "restart" / info["checkpoint"].name,
                                info["n0"], run_dir=dst)
    inp = Path(rdk.input).resolve()
    extra = {}
    edits = expand_edits(spec, edits)
    if any("${omega_R}" in str(e[-1]) for e in edits):
        extra["omega_R"] = spec.scene.omega * spec.scene.radius
    inp.write_text(_edit(inp.read_text(), edits, extra))
    rc = engine.run_bare(inp, dst, 1, log_file="log.profile")
    if rc != 0:
        raise RuntimeError(f"profile case failed in {dst} (rc {rc}): see screen.bare.txt")
    log = (dst / "log.profile").read_text()
    fig = timed_figures(parse_log(log))
    if count_contacts:
        from harness.dem import dump as dumpmod
        step, path = dumpmod.dump_files(dst, "dump/dump.*.bin")[-1]
        snap = dumpmod.read_dump(path)[0]
        per = (True, spec.scene.kind == "layer", False)
        fig["coordination"] = coordination(
            np.column_stack([snap.data[c] for c in ("x", "y", "z")]), snap.data["radius"],
            snap.data["type"], snap.box, per, exclude_type=None)
    return fig


BUILD_VARIANT = "another build of the engine"


def profile_scene(scene: str, info: dict, engine, out: Path, repeats: int, chute: dict,
                  say=print, other=None) -> dict:
    """``other``: a second Engine (another build of LIGGGHTS): the unchanged decks on it are
    one more variant (physics: the same source and inputs, the compiler's round-off)."""
    names = [n for n, v in VARIANTS.items() if scene in v[0]]
    names += [BUILD_VARIANT] if other is not None else []
    runs = {n: [] for n in ["base"] + names}
    run_case(info, out / "cases" / f"{scene}-warmup", engine)       # caches warm, not counted
    if other is not None:
        run_case(info, out / "cases" / f"{scene}-warmup-build", other)
    for rep in range(int(repeats)):
        for n in ["base"] + names:
            _, ch, ed, _ = VARIANTS.get(n, ((), {}, (), ""))
            f = run_case(info, out / "cases" / f"{scene}-{_slug(n)}",
                         other if n == BUILD_VARIANT else engine, ch, ed,
                         count_contacts=(n == "base" and rep == 0))
            if n == "base" and rep == 0:
                coord = f["coordination"]
            runs[n].append(f)
            say(f"  {scene}, repeat {rep + 1}, {n}: {f['grain_steps_per_s'] / 1e6:.3f} M "
                f"grain-steps/s")
    base = _median_figures(runs["base"])
    base_loops = [f["loop_s"] for f in runs["base"]]
    variants = []
    for n in names:
        _, ch, ed, phys = VARIANTS.get(n, ((), {}, (), ""))
        if n == BUILD_VARIANT:
            phys = (f"none (the same decks on {other.executable}, {other_version(other)}: "
                    "the compiler's round-off)")
        m = _median_figures(runs[n])
        ratios = [b / f["loop_s"] for b, f in zip(base_loops, runs[n])]
        variants.append({"name": n, "physics": phys, "spec_changes": ch,
                         "deck_edits": [list(e) for e in ed],
                         "grain_steps_per_s": m["grain_steps_per_s"],
                         "pair_fraction": m["pair_fraction"],
                         "neighbors_per_grain": m["neighbors_per_grain"],
                         "neighbor_builds": m["neighbor_builds"],
                         "speedup": statistics.median(ratios), "speedup_all": ratios})
    return {"scene": scene, "engine": "liggghts", "engine_version": info["engine_version"],
            "spec": SCENES[scene][0], "grains": base["grains"], "steps": base["steps"],
            "dt": info["spec"].dt, "skin_m": info["spec"].skin,
            "grain_steps_per_s": base["grain_steps_per_s"],
            "us_per_grain_step": base["us_per_grain_step"],
            "pair_fraction": base["pair_fraction"], "fractions": base["fractions"],
            "neighbors_per_grain": base["neighbors_per_grain"],
            "neighbor_builds": base["neighbor_builds"],
            "coordination": coord,
            "us_per_contact_step": base["us_per_grain_step"] / (0.5 * coord),
            "reference_chute_grain_steps_per_s": chute["grain_steps_per_s"],
            "reference_chute_us_per_contact_step": chute["us_per_contact_step"],
            "reference_chute_coordination": chute["coordination"],
            "reference_chute_neighbors_per_grain": chute["neighbors_per_grain"],
            "chute_over_scene_grain_steps": chute["grain_steps_per_s"]
            / base["grain_steps_per_s"],
            "variants": variants, "repeats": int(repeats)}


def _median_figures(figs: list[dict]) -> dict:
    i = int(np.argsort([f["loop_s"] for f in figs])[len(figs) // 2])
    return figs[i]                                  # the median repeat as a whole


def _slug(name: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", name.lower()).strip("-")


def other_version(engine) -> str:
    """The banner of a LIGGGHTS binary (its first line naming LIGGGHTS)."""
    import subprocess
    import tempfile
    try:
        with tempfile.TemporaryDirectory() as tmp:       # the engine writes log.liggghts here
            r = subprocess.run([str(engine.executable), "-h"], capture_output=True, text=True,
                               timeout=20, stdin=subprocess.DEVNULL, check=False, cwd=tmp)
    except (OSError, subprocess.TimeoutExpired):
        return "version unknown"
    return next((ln.strip() for ln in (r.stdout + r.stderr).splitlines() if "LIGGGHTS" in ln),
                "version unknown")


def run_profile(out, steps: int = 2000, repeats: int = 3, scenes=("drum", "layer"),
                say=print, binary=None) -> dict:
    """The profile of every scene beside the chute reference; writes
    ``<out>/profile/bench_dem_profile.{json,md,png}`` and returns the summary. ``binary``:
    another LIGGGHTS build, run on the unchanged decks as one more variant per scene."""
    from harness.dem.engine import Engine
    out = Path(out).absolute() / "profile"
    out.mkdir(parents=True, exist_ok=True)
    engine = Engine.find()
    other = Engine.find(str(binary)) if binary else None
    chutes = []
    run_chute(engine, out / "cases" / "chute", steps=int(steps))     # warm-up, not counted
    for rep in range(int(repeats)):
        c = run_chute(engine, out / "cases" / "chute", steps=int(steps))
        c["us_per_contact_step"] = c["us_per_grain_step"] / (0.5 * c["coordination"])
        chutes.append(c)
        say(f"  chute reference, repeat {rep + 1}: {c['grain_steps_per_s'] / 1e6:.3f} M "
            f"grain-steps/s")
    chute = _median_figures(chutes)
    rows = []
    for sc in scenes:
        info = prepare_scene(sc, int(steps), out, say)
        rows.append(profile_scene(sc, info, engine, out, int(repeats), chute, say, other=other))
    summary = {"bench": "dem-profile", "engine": "liggghts", "steps": int(steps),
               "repeats": int(repeats), "reference_chute": chute,
               "load_average": list(os.getloadavg()), "cpus": os.cpu_count(),
               "note": "one rank; loop times from the engine's log; medians of interleaved "
                       "repeats; speed-up = median of per-repeat base / variant loop time",
               "scenes": rows}
    write_json(out / "bench_dem_profile.json", summary)
    write_markdown(out / "BENCH_DEM_PROFILE.md", summary)
    plot(out / "bench_dem_profile.png", summary)
    return json_safe(summary)


def write_markdown(path: Path, s: dict) -> None:
    c = s["reference_chute"]
    lines = ["# drumrheo bench dem --profile\n",
             f"LIGGGHTS on one rank, {s['steps']} timed steps per case, medians of "
             f"{s['repeats']} interleaved repeats; load average "
             f"{', '.join(f'{x:.1f}' for x in s['load_average'])} on {s['cpus']} CPUs.\n",
             "| scene | grains | M grain-steps/s | us / grain-step | Pair | Neigh | Other "
             "| neighbours / grain | contacts / grain | us / contact-step |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
             f"| chute reference | {c['grains']} | {c['grain_steps_per_s'] / 1e6:.2f} | "
             f"{c['us_per_grain_step']:.3f} | {c['fractions']['pair']:.0%} | "
             f"{c['fractions']['neigh']:.0%} | {c['fractions']['other']:.0%} | "
             f"{c['neighbors_per_grain']:.2f} | {c['coordination']:.2f} | "
             f"{c['us_per_contact_step']:.3f} |"]
    for r in s["scenes"]:
        f = r["fractions"]
        lines.append(f"| {r['scene']} | {r['grains']} | {r['grain_steps_per_s'] / 1e6:.2f} | "
                     f"{r['us_per_grain_step']:.3f} | {f['pair']:.0%} | {f['neigh']:.0%} | "
                     f"{f['other']:.0%} | {r['neighbors_per_grain']:.2f} | "
                     f"{r['coordination']:.2f} | {r['us_per_contact_step']:.3f} |")
    lines.append("\ncontacts / grain: the mean coordination (contacts per grain counted at both "
                 "ends); us / contact-step divides the cost per grain-step by the contacts per "
                 "grain (coordination / 2).\n")
    for r in s["scenes"]:
        lines += [f"## {r['scene']}: each feature changed alone\n",
                  "| variant | speed-up (median of pairs) | M grain-steps/s | neighbours / grain "
                  "| neighbour builds | physics |", "|---|---:|---:|---:|---:|---|"]
        for v in r["variants"]:
            lines.append(f"| {v['name']} | {v['speedup']:.3f} | "
                         f"{v['grain_steps_per_s'] / 1e6:.2f} | {v['neighbors_per_grain']:.2f} | "
                         f"{v['neighbor_builds']} | {v['physics']} |")
        lines.append("")
    atomic_write_text(path, "\n".join(lines) + "\n")


def plot(path: Path, s: dict) -> None:
    from continuum.tools.figures import pyplot
    plt = pyplot()
    scenes = s["scenes"]
    heights = [2.6] + [0.32 * len(r["variants"]) + 0.9 for r in scenes]
    fig, axes = plt.subplots(len(heights), 1, figsize=(8.5, sum(heights)),
                             gridspec_kw={"height_ratios": heights}, constrained_layout=True)
    ax = axes[0]
    labels = ["chute reference"] + [r["scene"] for r in scenes]
    gs = [s["reference_chute"]["grain_steps_per_s"] / 1e6] + [r["grain_steps_per_s"] / 1e6
                                                              for r in scenes]
    pc = [s["reference_chute"]["us_per_contact_step"]] + [r["us_per_contact_step"]
                                                         for r in scenes]
    x = np.arange(len(labels))
    ax.bar(x - 0.2, gs, 0.4, color="tab:blue")
    ax2 = ax.twinx()
    ax2.bar(x + 0.2, pc, 0.4, color="tab:orange")
    ax.set_xticks(x, labels)
    ax.set_ylabel("M grain-steps / s", color="tab:blue")
    ax2.set_ylabel("µs per contact-step", color="tab:orange")
    ax.set_title("LIGGGHTS, one rank: speed (blue) and cost per contact (orange)", fontsize=10)
    for ax, r in zip(axes[1:], scenes):
        v = r["variants"]
        y = np.arange(len(v))
        ax.barh(y, [q["speedup"] for q in v],
                color=["tab:green" if q["physics"].startswith("none") else "tab:gray" for q in v])
        for yy, q in zip(y, v):
            ax.text(q["speedup"] + 0.01, yy, f"{q['speedup']:.2f}", va="center", fontsize=7)
        ax.axvline(1.0, color="k", lw=0.8)
        ax.set_xlim(0.0, 1.3)
        ax.set_yticks(y, [q["name"] for q in v], fontsize=8)
        ax.set_xlabel("speed-up over the deck as it is (median of interleaved pairs)")
        ax.set_title(f"{r['scene']}: one feature changed (green: same physics, grey: another "
                     f"model)", fontsize=9)
    save_png(fig, path)
