"""Render deterministic LIGGGHTS decks from a Spec: a variable header + a fixed body.

``render_deck(spec, out_dir)`` writes ``out_dir/in.liggghts`` (header of ``variable`` lines
computed from the spec, then ``dem_inputs/templates/<scene>.in`` verbatim) and the geometry
file (drum STL or layer base data file). ``render_resume(spec, out_dir, restart_file)``
writes ``out_dir/in.resume.liggghts``: the same body, a header that says where to resume.

Paths inside the deck are relative to the run folder (``run_dir``, default the parent of
``out_dir`` when it is called ``deck``, else ``out_dir``): LIGGGHTS is started there,
dumps go to ``dump/`` and restarts to ``restart/`` (both created here).

Phase reference (see harness/dem/DEM.md): the oscillation starts at step n0, the first step of
the record phase, decided inside the run (spin-up ends when the flow is steady). n0 is
printed in the log (``DRUMRHEO record_start step n0``) and is part of every record-phase
restart name (``record-<n0>.<step>.restart``). With t0 = n0 dt the drum/base obeys
x_D(t) = sum_k A_k cos(2 pi f_k (t - t0) + phi_k); the engine object sits at its written
position at n0, so its x offset is x_D(t) - x_D(t0).
"""
from __future__ import annotations

import json
import math
import os
import re
from dataclasses import dataclass, field, fields
from pathlib import Path

from continuum.tools.errors import InputError
from continuum.tools.io import atomic_write_text
from continuum.params import G
from harness.dem import mesh as meshmod
from harness.dem import oscillation
from harness.dem import rayleigh as ts
from harness.dem.spec import MAX_COMPONENTS, SEED_MAX, Spec, is_prime

TEMPLATES = Path(__file__).resolve().parents[2] / "dem_inputs" / "templates"
HEADER_MARK = "# ---- end of variable header ----"
RECORD_START_RE = re.compile(r"^DRUMRHEO record_start step (\d+)", re.M)
RESTART_RE = re.compile(r"^(settle|record-(\d+))\.(\d+)\.restart$")
THIN_SLAB_DIAMETERS = 6.0


@dataclass(frozen=True)
class RenderedDeck:
    input: Path                     # the LIGGGHTS input file
    geometry: Path                  # drum STL or layer base data file
    variables: dict                 # the header, name -> value
    phase_reference: dict           # JSON-able, see phase_reference()
    run_dir: Path                   # start LIGGGHTS here (paths in the deck are relative)
    scene: str                      # "drum" | "layer"
    max_steps: int                  # upper bound of the steps the deck can run
    nominal_steps: int              # steps if the spin-up stops at its minimum
    extra: dict = field(default_factory=dict)
    dump_pattern: str = "dump/dump.*.bin"         # relative to run_dir (binary dump custom)
    mesh_dump_pattern: str | None = "dump/mesh.*.stl"   # drum only (engine's mesh)
    contact_dump_pattern: str | None = None   # "dump/contacts.*.txt" with output.contact_rate
    scene_attrs: dict = field(default_factory=dict)

    @property
    def mesh(self) -> Path:
        return self.geometry


# ----------------------------------------------------------------------------- helpers
def _next_prime(n: int) -> int:
    """The next prime after n, wrapping to the first one above 10000 past 2**31 - 1 (the
    engine's seeds are C ints: a derived seed must not overflow)."""
    n += 1
    while not is_prime(n):
        n += 1
    return n if n <= SEED_MAX else _next_prime(10000)


def _seeds(seed: int, k: int = 4) -> list[int]:
    out, s = [], seed
    for _ in range(k):
        s = _next_prime(s)
        out.append(s)
    return out


def _num(v) -> str:
    if isinstance(v, bool):
        return "1" if v else "0"
    if isinstance(v, int):
        return str(v)
    return repr(float(v))


def _steps(seconds: float, dt: float, unit: int = 1) -> int:
    """seconds -> steps, rounded to a multiple of ``unit`` (at least one unit)."""
    n = max(1, int(round(seconds / (dt * unit))))
    return n * unit


def bed_surface_height(radius: float, fill: float) -> float:
    """z of the flat bed surface when a fraction ``fill`` of the disc is filled."""
    lo, hi = -radius, radius
    target = fill * math.pi * radius ** 2
    for _ in range(200):
        z = 0.5 * (lo + hi)
        hh = z + radius
        area = radius ** 2 * math.acos((radius - hh) / radius) - (radius - hh) * math.sqrt(
            max(0.0, 2 * radius * hh - hh * hh))
        lo, hi = (z, hi) if area < target else (lo, z)
    return 0.5 * (lo + hi)


def grain_counts(spec: Spec, volume: float) -> tuple[int, int]:
    """Grains of each species (types 1, 2) filling ``volume`` [m^3] at the scene's packing
    fraction: N_i = x_i V_solid / V_i by volume fractions x_i (species 2: 0 if single)."""
    g = spec.grains
    vs = volume * spec.scene.packing_fraction
    n = [int(round(x * vs / (math.pi * d ** 3 / 6)))
         for d, x in zip(g.diameters, g.volume_fractions)]
    n[0] = max(1, n[0])
    return (n[0], n[1] if len(n) == 2 else 0)


def species_counts(spec: Spec) -> tuple[int, int]:
    sc = spec.scene
    if sc.kind == "drum":
        return grain_counts(spec, sc.fill * math.pi * sc.radius ** 2 * spec.slab_length)
    return grain_counts(spec, sc.depth * spec.slab_length * spec.layer_ly)


def n_grains(spec: Spec) -> int:
    return sum(species_counts(spec))


# ----------------------------------------------------------------------------- variables
def deck_variables(spec: Spec, paths: dict, resume: dict | None = None) -> dict:
    """The ordered header {name: value} (str values become ``string`` variables)."""
    v: dict = {}
    v["resume_phase"] = int((resume or {}).get("phase", 0))
    v["restart_file"] = str((resume or {}).get("file", "none"))
    n0 = (resume or {}).get("osc_start_step")
    v["osc_start_step"] = -1 if n0 is None else int(n0)
    v.update(paths)
    v["dt"] = spec.dt
    v["skin"] = spec.skin
    # MPI split: along the periodic axis x (balanced bed), unless the slab is thinner than
    # THIN_SLAB_DIAMETERS d_max: then insert/pack finds no place far enough from the
    # sub-domain borders, so split across (y) instead; the layer splits x and y
    thin = spec.slab_length < THIN_SLAB_DIAMETERS * spec.grains.d_max
    v["px"], v["py"] = ("1", "*") if thin else ("*", "1" if spec.scene.kind == "drum" else "*")
    v.update(_material_variables(spec))
    v.update(_scene_variables(spec))
    v.update(_forcing_variables(spec))
    v.update(_schedule_variables(spec))
    return v


def _material_variables(spec: Spec) -> dict:
    """Contact law, grains and their species, seeds."""
    g = spec.grains
    d1 = g.diameters[0]
    d2 = g.diameters[1] if len(g.diameters) == 2 else d1
    roll_on = spec.numerics.rolling_model != "off"
    counts = species_counts(spec)
    v = {"g": G, "E": g.youngs_modulus, "E_real": g.youngs_modulus_real,
         "E_softening": g.softening, "nu": g.poisson, "rho": g.density,
         "e_gg": g.restitution, "e_gw": g.restitution_wall,
         "mu_gg": g.friction, "mu_gw": g.friction_wall,
         "mur_gg": g.rolling_friction if roll_on else 0.0,
         "mur_gw": g.rolling_friction_wall if roll_on else 0.0,
         "contact": spec.numerics.contact_model, "tangential": spec.numerics.tangential_model,
         "rolling": spec.numerics.rolling_model, "r1": d1 / 2, "r2": d2 / 2}
    for k, s in enumerate(_seeds(spec.numerics.seed, 6), start=1):
        v[f"seed{k}"] = s
    v["ngrains1"], v["ngrains2"] = counts
    v["ngrains"] = sum(counts)
    return v


def _scene_variables(spec: Spec) -> dict:
    """The drum (radius, insertion height, rotation) or the layer (box, tilt, frozen base)."""
    sc, g = spec.scene, spec.grains
    if sc.kind == "drum":
        zs = bed_surface_height(sc.radius, sc.fill)
        L = spec.slab_length
        if sc.end_caps:
            # closed: the box holds the caps at their largest axial excursion; grains are
            # inserted clear of the caps
            reach = sum(abs(A) for A, _, _ in spec.forcing.table()) + 2 * g.d_max
            xb = {"xbound": "f", "xlo": -reach, "xhi": L + reach,
                  "xins_lo": 0.05 * g.d_max, "xins_hi": L - 0.05 * g.d_max}   # all_in: clear
        else:
            xb = {"xbound": "p", "xlo": 0.0, "xhi": L, "xins_lo": 0.0, "xins_hi": L}
        # the species poured first (scene.start = "layered": the larger one), 0 = together
        first = (1 + g.diameters.index(max(g.diameters))) if sc.start == "layered" else 0
        return {"L": L, "R": sc.radius, "boxr": 1.1 * sc.radius, **xb, "fill_first": first,
                "rin": sc.radius - 0.1 * g.d_max,
                "zins": min(zs + max(2 * g.d_max, 0.25 * sc.radius), 0.7 * sc.radius),
                "omega": sc.omega, "rot_period": 2 * math.pi / sc.omega}
    geo = meshmod.layer_geometry(spec)
    return {"L": geo["lx"], "Ly": geo["ly"], "h": sc.depth, "theta": sc.theta,
            "gy": math.sin(sc.theta), "gz": -math.cos(sc.theta), "zins_lo": g.d_max,
            "zins_hi": geo["zhi"] - 2 * g.d_max, "zhi": geo["zhi"], "nbase": len(geo["points"])}


class Formula(str):
    """An equal-style variable's formula: the header writes ``variable NAME equal "..."``."""


def _forcing_variables(spec: Spec) -> dict:
    """A_k, w_k (rad per step), p_k for every slot of the deck's law (unused slots zero), and
    the law itself as formulas (:func:`forcing_formulas`)."""
    comps = spec.forcing.table()
    v = {}
    for k in range(MAX_COMPONENTS):
        A, f, p = comps[k] if k < len(comps) else (0.0, 0.0, 0.0)
        v[f"A{k + 1}"] = A
        v[f"w{k + 1}"] = 2 * math.pi * f * spec.dt
        v[f"p{k + 1}"] = p
    v.update(forcing_formulas(v, spec.dt))
    return v


def forcing_formulas(v: dict, dt: float) -> dict:
    """The oscillation law as the engine evaluates it every step: x offset ``xd``, the exact
    per-step increment's velocity ``vd`` (drum mesh) and the analytic velocity ``ud`` (layer
    base), with the numbers written into the formula and the zero-amplitude slots left out.

    Why: LIGGGHTS parses an equal-style formula anew at every evaluation, and every v_NAME in
    it is another variable parsed in turn; the eight-slot formulas with 24 lookups each cost
    a fifth of a layer step (bench dem --profile). The numbers are written as the engine's
    lookup of v_NAME returned them (LIGGGHTS 3.8 hands an equal-style variable over as its
    ``%.15g`` text), and a dropped slot only ever added an exact zero: the law evaluates
    bitwise as before (tests/dem/test_deck_formula_engine.py)."""
    ks = [k for k in range(1, MAX_COMPONENTS + 1) if v[f"A{k}"] != 0.0]
    n = lambda name: _g15(v[name])                      # noqa: E731
    xd = "+".join(f"{n(f'A{k}')}*(cos({n(f'w{k}')}*(step-v_n0)+{n(f'p{k}')})-cos({n(f'p{k}')}))"
                  for k in ks)
    vd = "+".join(f"{n(f'A{k}')}*sin({n(f'w{k}')}*(step-v_n0-0.5)+{n(f'p{k}')})"
                  f"*sin(0.5*{n(f'w{k}')})" for k in ks)
    ud = "+".join(f"{n(f'A{k}')}*{n(f'w{k}')}*sin({n(f'w{k}')}*(step-v_n0)+{n(f'p{k}')})"
                  for k in ks)
    if not ks:
        return {"xd": Formula("0.0"), "vd": Formula("0.0"), "ud": Formula("0.0")}
    return {"xd": Formula(xd), "vd": Formula(f"-2.0*({vd})/{_g15(dt)}"),
            "ud": Formula(f"-({ud})/{_g15(dt)}")}


def _g15(x: float) -> str:
    return f"{float(x):.15g}"


def _schedule_variables(spec: Spec) -> dict:
    """Steps of each phase, checks, dumps and checkpoints."""
    sch, out, dt, de = spec.schedule, spec.output, spec.dt, spec.dump_every
    thermo = _steps(out.thermo_interval, dt)
    fill_chunk = 2 * _steps(0.5 * sch.fill_chunk, dt, de)
    return {"thermo_every": thermo, "check_every": thermo,   # thermo prints f_tscheck[1..3]
            "frac_rayleigh": ts.RAYLEIGH_LIMIT, "frac_hertz": ts.HERTZ_LIMIT,
            "fill_chunk_steps": fill_chunk, "fill_half_steps": fill_chunk // 2,
            "fill_max_chunks": sch.fill_max_chunks,
            "settle_steps": _steps(sch.settle, dt, de) if sch.settle > 0 else 0,
            "spin_chunk_steps": _steps(sch.spinup_chunk, dt, de), "ke_every": de,
            "spin_min_chunks": sch.spinup_min_chunks, "spin_max_chunks": sch.spinup_max_chunks,
            "spin_tol": sch.spinup_tol, "spin_consecutive": sch.spinup_consecutive,
            "record_steps": _steps(sch.record, dt, de), "dump_every": de,
            "restart_every": _steps(out.checkpoint_interval, dt, de),
            "mesh_dump": 1 if (out.mesh_dump and spec.scene.kind == "drum") else 0,
            # contact snapshots (dump local) every k-th dump; 0 = none
            "contact_every": (de * int(round(out.dump_rate / out.contact_rate))
                              if out.contact_rate else 0)}


def header_text(spec: Spec, variables: dict, source: str | None = None) -> str:
    """The variable header; ``source`` names the body it precedes (default the LIGGGHTS
    template of the spec's scene)."""
    source = source or f"dem_inputs/templates/{spec.scene.kind}.in"
    lines = [f"# drumrheo deck for spec '{spec.name}' (digest {spec.digest()})",
             f"# scene {spec.scene.kind}; rendered from {source}",
             f"# Young's modulus {spec.grains.youngs_modulus:g} Pa used, softened by "
             f"{spec.grains.softening:g} from {spec.grains.youngs_modulus_real:g} Pa"]
    for k, val in variables.items():
        if isinstance(val, Formula):
            lines.append(f'variable {k} equal "{val}"')
        elif isinstance(val, str):
            lines.append(f"variable {k} string {val}")
        else:
            lines.append(f"variable {k} equal {_num(val)}")
    lines.append(HEADER_MARK)
    return "\n".join(lines) + "\n"


# ----------------------------------------------------------------------------- phase law
def phase_reference(spec: Spec, osc_start_step: int | None = None) -> dict:
    dt = spec.dt
    ref = {
        "convention": oscillation.LAW,
        "t0": None if osc_start_step is None else osc_start_step * dt,
        "osc_start_step": osc_start_step,
        "t0_rule": "t0 = n0*dt, n0 = first step of the record phase (oscillation fix issued "
                   "there); logged as 'DRUMRHEO record_start step n0'",
        "engine_offset": "the drum mesh (or frozen base) is at its written position at n0; "
                         "its x offset at step n is x_D(t_n) - x_D(t0)",
        "engine_fix": ("move/mesh linear/variable" if spec.scene.kind == "drum"
                       else "fix move variable on the frozen base")
                      + " with the exact per-step increment of x_D on the absolute step "
                        "(not wiggle: wiggle is sin-based and restarts its phase when re-issued)",
        "components": [{"amplitude": A, "frequency": f, "phase": p}
                       for A, f, p in spec.forcing.table()],
        "dt": dt,
        "time_axis": "t = step*dt (LIGGGHTS simulated time, constant dt)",
    }
    return ref


def engine_offset(spec: Spec, steps, osc_start_step: int):
    """The deck's x offset of the drum mesh / base at step n (harness.dem.oscillation)."""
    return oscillation.engine_offset(spec.forcing.table(), spec.dt, steps, osc_start_step)


def parse_record_start(log_text: str) -> int | None:
    """n0 from the LIGGGHTS log (the last 'DRUMRHEO record_start' line), or None."""
    m = RECORD_START_RE.findall(log_text)
    return int(m[-1]) if m else None


def restart_info(path: str | Path) -> dict | None:
    """{'phase': 2|3, 'step': n, 'osc_start_step': n0|None, 'file': path} from a restart
    file name written by the decks; None for other names."""
    m = RESTART_RE.match(Path(path).name)
    if not m:
        return None
    if m.group(1) == "settle":
        return {"phase": 2, "step": int(m.group(3)), "osc_start_step": None, "file": str(path)}
    return {"phase": 3, "step": int(m.group(3)), "osc_start_step": int(m.group(2)),
            "file": str(path)}


def latest_restart(restart_dir: str | Path) -> dict | None:
    """The restart with the largest step in ``restart_dir`` (or None)."""
    best = None
    d = Path(restart_dir)
    if not d.is_dir():
        return None
    for p in sorted(d.iterdir()):
        info = restart_info(p)
        if info and (best is None or info["step"] > best["step"]):
            best = info
    return best


# ----------------------------------------------------------------------------- render
def _paths(spec: Spec, out_dir: Path, run_dir: Path, geometry: Path) -> dict:
    rel = lambda p: os.path.relpath(p, run_dir)          # noqa: E731
    d = {"dumpdir": rel(run_dir / "dump"), "restartdir": rel(run_dir / "restart")}
    if spec.scene.kind == "drum":
        d["meshfile"] = rel(geometry)
    else:
        d["datafile"] = rel(geometry)
    return d


def _resolve_dirs(out_dir, run_dir):
    out_dir = Path(out_dir).resolve()
    if run_dir is None:
        run_dir = out_dir.parent if out_dir.name == "deck" else out_dir
    run_dir = Path(run_dir).resolve()
    return out_dir, run_dir


class DeckTemplate:
    """What one engine's decks are made of; :func:`write_deck` renders any of them. The
    engine *profile* (how to start the binary) is apart, in harness.dem.engine (LIGGGHTS)
    and harness.dem.lammps.LammpsEngine. This class is the LIGGGHTS template; the LAMMPS
    one (harness.dem.lammps.LammpsTemplate) overrides the hooks below."""
    engine = "liggghts"
    templates = TEMPLATES                 # <templates>/<scene>.in is the deck's body
    dump_pattern = "dump/dump.*.bin"      # relative to run_dir (binary dump custom)
    contact_dumps = True                  # the body dumps contacts when contact_every > 0

    def check(self, spec: Spec) -> None:
        """Refuse what this engine's decks cannot express (before anything is written)."""

    def prepare_resume(self, spec: Spec, run_dir: Path, resume: dict) -> None:
        """Add engine-specific entries to a resume's info (its file already relative)."""

    def add_variables(self, spec: Spec, variables: dict, resume: dict | None) -> None:
        """Header entries only this engine's bodies use, added in place."""

    def source(self, spec: Spec) -> str | None:
        return None                       # header_text's default: the LIGGGHTS template

    def phase_reference(self, spec: Spec, n0: int | None) -> dict:
        return phase_reference(spec, n0)

    def extra(self) -> dict:
        return {}

    def scene_attrs(self, spec: Spec) -> dict:
        return scene_attrs(spec)


def write_deck(tpl: DeckTemplate, spec: Spec, out_dir, run_dir, resume: dict | None,
               name: str) -> RenderedDeck:
    """Header + body of ``tpl`` for ``spec`` into ``out_dir/name``, the geometry beside it."""
    tpl.check(spec)
    out_dir, run_dir = _resolve_dirs(out_dir, run_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "dump").mkdir(parents=True, exist_ok=True)
    (run_dir / "restart").mkdir(parents=True, exist_ok=True)
    if spec.scene.kind == "drum":      # (LAMMPS' wall is a region: its STL is for the record)
        geometry = meshmod.write_drum_stl(spec, out_dir / "drum.stl")
    else:
        geometry = meshmod.write_layer_data(spec, out_dir / "base.data")
    if resume is not None:
        resume = dict(resume)
        rf = Path(resume["file"])
        rf = rf if rf.is_absolute() else run_dir / rf       # relative = to the run folder
        resume["file"] = os.path.relpath(rf.resolve(), run_dir)
        tpl.prepare_resume(spec, run_dir, resume)
    variables = deck_variables(spec, _paths(spec, out_dir, run_dir, geometry), resume)
    tpl.add_variables(spec, variables, resume)
    text = header_text(spec, variables, tpl.source(spec)) + \
        (tpl.templates / f"{spec.scene.kind}.in").read_text()
    inp = atomic_write_text(out_dir / name, text)
    v = variables
    pre = v["fill_chunk_steps"] * v["fill_max_chunks"] + v["settle_steps"]
    spin = v["spin_chunk_steps"]
    max_steps = pre + spin * v["spin_max_chunks"] + v["record_steps"]
    nominal = (v["fill_chunk_steps"] * 3 + v["settle_steps"]
               + spin * (v["spin_min_chunks"] + v["spin_consecutive"]) + v["record_steps"])
    n0 = None if resume is None else resume.get("osc_start_step")
    return RenderedDeck(input=inp, geometry=geometry, variables=variables,
                        phase_reference=tpl.phase_reference(spec, n0), run_dir=run_dir,
                        scene=spec.scene.kind, max_steps=max_steps, nominal_steps=nominal,
                        extra={"timestep": ts.report(spec), "n_grains": v["ngrains"],
                               **tpl.extra()},
                        dump_pattern=tpl.dump_pattern,
                        mesh_dump_pattern=("dump/mesh.*.stl" if v["mesh_dump"] else None),
                        contact_dump_pattern=("dump/contacts.*.txt"
                                              if tpl.contact_dumps and v["contact_every"]
                                              else None),
                        scene_attrs=tpl.scene_attrs(spec))


LIGGGHTS = DeckTemplate()


def scene_attrs(spec: Spec) -> dict:
    """Geometry, forcing, grain and wall parameters for results.h5 /scene (JSON-able)."""
    sc, g = spec.scene, spec.grains
    if sc.kind == "drum":
        d = {"kind": "drum", "radius": sc.radius, "slab_length": spec.slab_length, "axis": "x",
             "omega": sc.omega, "fill": sc.fill, "facets": sc.facets,
             "end_caps": bool(sc.end_caps)}
        if sc.start is not None:
            d["start"] = sc.start
    else:
        d = {"kind": "layer", "theta": sc.theta, "h": sc.depth, "lx": spec.slab_length,
             "ly": spec.layer_ly, "base_spacing": sc.base_spacing,
             "base_jitter": sc.base_jitter,
             "base_lateral_jitter": sc.base_lateral_jitter or 0.0}
    d["forcing"] = [list(c) for c in spec.forcing.table()]
    d["grains"] = {f.name: (list(getattr(g, f.name)) if isinstance(getattr(g, f.name), tuple)
                            else getattr(g, f.name)) for f in fields(g)}
    d["grains"]["softening"] = g.softening
    d["numerics"] = {"dt": spec.dt, "skin": spec.skin, "contact": spec.numerics.contact_model,
                     "tangential": spec.numerics.tangential_model,
                     "rolling": spec.numerics.rolling_model}
    return d


def render_deck(spec: Spec, out_dir, run_dir=None) -> RenderedDeck:
    """Write in.liggghts + geometry into out_dir; see the module doc for paths."""
    return write_deck(LIGGGHTS, spec, out_dir, run_dir, None, "in.liggghts")


def render_resume(spec: Spec, out_dir, restart_file, restart_step: int | None = None,
                  run_dir=None, osc_start_step: int | None = None) -> RenderedDeck:
    """Write in.resume.liggghts: continue from ``restart_file`` (a name written by the deck:
    settle.<step>.restart -> spin-up again; record-<n0>.<step>.restart -> the rest of the
    record, same law, same end step). ``osc_start_step`` overrides n0 for other names."""
    info = restart_info(restart_file)
    if info is None:
        if osc_start_step is None:
            raise InputError("restart_file", str(restart_file),
                             "settle.<step>.restart or record-<n0>.<step>.restart "
                             "(or pass osc_start_step)")
        info = {"phase": 3, "step": restart_step, "osc_start_step": osc_start_step}
    if restart_step is not None and info["step"] is not None and restart_step != info["step"]:
        raise InputError("restart_step", restart_step, f"{info['step']} (from the file name)")
    if osc_start_step is not None:
        info["osc_start_step"] = osc_start_step
    info["file"] = str(restart_file)
    return write_deck(LIGGGHTS, spec, out_dir, run_dir, info, "in.resume.liggghts")


def complete_phase_reference(spec: Spec, log_text: str) -> dict:
    """The phase reference with n0 and t0 filled in from the engine log."""
    return phase_reference(spec, parse_record_start(log_text))


def phase_reference_json(spec: Spec, osc_start_step: int | None) -> str:
    return json.dumps(phase_reference(spec, osc_start_step), sort_keys=True)
