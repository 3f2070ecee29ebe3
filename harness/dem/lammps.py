"""LAMMPS as the second DEM engine: its profile (how to launch ``lmp``) and its decks.

The same :class:`~harness.dem.spec.Spec` renders to a LAMMPS deck: the variable header of
:func:`harness.dem.deck.deck_variables` (one definition of every spec-derived number) plus
a few LAMMPS-only values (:func:`lammps_variables`), then the fixed body
``dem_inputs/templates/lammps/<scene>.in``. The phases, the ``DRUMRHEO`` marker lines, the
checkpoint names and the phase reference are those of the LIGGGHTS decks, so the runner,
results.h5, tracks and phase run unchanged.

Contact model, matched as far as the codes allow (harness/dem/DEM.md, "LAMMPS"):

* normal: ``hertz/material E e nu`` with ``damping coeff_restitution``: LAMMPS' Hertz
  damping is LIGGGHTS' (eta_n = 2 sqrt(5/6) |beta| (R* delta)^(1/4) sqrt(2 E* m*),
  beta = ln e / sqrt(ln^2 e + pi^2)), same E* = E/(2(1-nu^2)) between grains;
* tangential: ``mindlin NULL xgt mu`` (k_t = 8 G* a from E, nu as LIGGGHTS' S_t) with the
  damping ratio xgt = sqrt(S_t/S_n) = sqrt(2(1-nu)/(2-nu)) that LIGGGHTS' gamma_t implies;
  the Coulomb cap differs (LAMMPS caps spring + dashpot, LIGGGHTS the spring);
* rolling: LIGGGHTS' ``cdt`` is a constant torque mu_r R* F_n against the relative
  rotation; LAMMPS' ``sds`` is a spring-dashpot-slider with the same cap mu_r R* F_n, given
  a stiff spring so that it slides almost always (``rolling_model = "off"``: mu_r = 0);
* wall: a smooth cylinder region (LIGGGHTS: the 120-gon STL); the layer's base is made of
  grains in both.

Engine profile: ``DRUMRHEO_LAMMPS`` (path of ``lmp``) or ``lmp`` on PATH; the launching,
pty screen capture and PR_SET_PDEATHSIG are :class:`harness.dem.engine.Engine`'s.
"""
from __future__ import annotations

import hashlib
import math
import os
import re
import shutil
from dataclasses import dataclass
from pathlib import Path

from continuum.tools.errors import InputError
from harness.dem import deck as deckmod
from harness.dem import mesh as meshmod
from harness.dem.engine import MPI_ENV, Engine
from harness.dem.spec import Spec

TEMPLATES = deckmod.TEMPLATES / "lammps"
ENGINES = ("liggghts", "lammps")
BANNER_RE = re.compile(r"LAMMPS \(([^)]*)\)")
# stiffness of the rolling spring: the Hertz tangent stiffness 2 E* sqrt(R* delta) at an
# overlap of ROLL_OVERLAP d_min, so that the slider (the cdt torque) is reached after a
# roll of ~mu_r F_n / k_roll, a few nm for the specs here
ROLL_OVERLAP = 1e-3


@dataclass(frozen=True)
class LammpsEngine(Engine):
    """How to launch LAMMPS (``lmp``); everything else as :class:`Engine`."""
    name: str = "lammps"

    @classmethod
    def find(cls, executable: str | None = None) -> "LammpsEngine":
        """``DRUMRHEO_LAMMPS``, else the ``lammps`` wheel's binary (with the ``mpich`` wheel's
        libmpi and mpirun: the wheel is linked against MPICH), else ``lmp`` on PATH."""
        exe = executable or os.environ.get("DRUMRHEO_LAMMPS")
        env = dict(MPI_ENV, OMP_NUM_THREADS="1")      # the wheel has OPENMP: one thread
        from .engine import mpirun_from_env
        mpi = mpirun_from_env()
        if not exe:
            wheel = wheel_binary()
            if wheel is not None:
                exe, libdir, wheel_mpirun = wheel
                if libdir:
                    old = os.environ.get("LD_LIBRARY_PATH", "")
                    env["LD_LIBRARY_PATH"] = f"{libdir}:{old}" if old else libdir
                mpi = mpi or wheel_mpirun
        exe = exe or shutil.which("lmp")
        if not exe or not (Path(exe).is_file() and os.access(exe, os.X_OK)):
            raise InputError("engine.executable", exe or "lmp",
                             "an executable LAMMPS binary: the lammps wheel, lmp on PATH "
                             "or $DRUMRHEO_LAMMPS", "LAMMPS not found; `make setup` installs it")
        return cls(executable=str(exe), mpirun=mpi or shutil.which("mpirun"), env=env)

    def parse_version(self, text: str) -> str | None:
        return parse_version(text)

    def version(self) -> str:
        import subprocess
        import tempfile
        with tempfile.TemporaryDirectory(prefix="drumrheo-ver-") as d:
            out = subprocess.run([self.executable, "-h"], cwd=d, capture_output=True,
                                 text=True, timeout=60, env=self.environment())
        m = re.search(r"Molecular Massively Parallel Simulator - ([^\n]*)", out.stdout)
        return m.group(1).strip() if m else "unknown"

    def features(self) -> dict:
        """What the build offers that the decks need (from ``lmp -h``)."""
        import subprocess
        out = subprocess.run([self.executable, "-h"], capture_output=True, text=True,
                             timeout=60, env=self.environment()).stdout
        styles = set(out.split())
        pk = re.search(r"Installed packages:\s*\n(.*?)\n\s*\n", out, re.S)
        return {"version": self.version(),
                "packages": pk.group(1).split() if pk else [],
                "pair granular": "granular" in styles,
                "fix wall/gran/region": "wall/gran/region" in styles}


def wheel_binary() -> tuple[str, str | None, str | None] | None:
    """(lmp, libmpi folder, mpirun) of the PyPI ``lammps`` wheel in this interpreter, or None.

    The wheel's ``lmp`` console script is a Python wrapper that starts the real binary as a
    child; the profile starts the binary itself (so that PR_SET_PDEATHSIG and kill reach
    the engine) with the library path the wrapper would set."""
    try:
        import importlib.util
        from importlib import metadata
        spec = importlib.util.find_spec("lammps")
        if spec is None or not spec.origin:
            return None
        exe = Path(spec.origin).parent / "lmp"
        if not exe.is_file():
            return None
        libdir = mpirun = None
        try:
            files = metadata.files("mpich") or []
            libs = [p for p in files if "libmpi.so" in str(p)]
            if libs:
                libdir = str(Path(libs[0].locate()).resolve().parent)
            runs = [p for p in files if str(p).endswith("bin/mpirun")]
            if runs:
                mpirun = str(Path(runs[0].locate()).resolve())
        except metadata.PackageNotFoundError:
            pass
        return str(exe), libdir, mpirun
    except (ImportError, ValueError):
        return None


def parse_version(text: str) -> str | None:
    m = BANNER_RE.search(text or "")
    return m.group(1).strip() if m else None


def find_engine(name: str = "liggghts") -> Engine:
    """The engine profile called ``name`` (``liggghts`` | ``lammps``)."""
    if name == "liggghts":
        return Engine.find()
    if name == "lammps":
        return LammpsEngine.find()
    raise InputError("--engine", name, "liggghts or lammps")


# ----------------------------------------------------------------------------- deck
def check_supported(spec: Spec) -> None:
    """Refuse what the LAMMPS decks cannot express (before any engine starts)."""
    n = spec.numerics
    if n.contact_model != "hertz":
        raise InputError("numerics.contact_model", n.contact_model, "hertz (LAMMPS decks)")
    if n.tangential_model != "history":
        raise InputError("numerics.tangential_model", n.tangential_model,
                         "history (LAMMPS decks: mindlin)")
    if getattr(spec.scene, "end_caps", None):
        raise InputError("scene.end_caps", True, "false (the LAMMPS drum deck is a periodic slab)")
    if getattr(spec.scene, "start", None) not in (None, "mixed"):
        raise InputError("scene.start", spec.scene.start, '"mixed" (the LAMMPS drum deck pours '
                         "both sizes together)")


def tangential_damping_ratio(nu: float) -> float:
    """gamma_t / gamma_n of LIGGGHTS' Hertz model for equal materials: sqrt(S_t/S_n),
    S_t/S_n = 8 G*/(2 E*) = 2 (1 - nu)/(2 - nu)."""
    return math.sqrt(2.0 * (1.0 - nu) / (2.0 - nu))


def rolling_spring(spec: Spec) -> tuple[float, float]:
    """(k_roll N/m, gamma_roll N s/m) of LAMMPS' rolling sds (see the module doc): the
    Hertz tangent stiffness at ROLL_OVERLAP d_min, critically damped for the smallest
    pair's reduced mass."""
    g = spec.grains
    d = min(g.diameters)
    e_star = g.youngs_modulus / (2.0 * (1.0 - g.poisson ** 2))
    r_star = d / 4.0
    k = 2.0 * e_star * math.sqrt(r_star * ROLL_OVERLAP * d)
    m_star = 0.5 * g.density * math.pi * d ** 3 / 6.0
    return k, 2.0 * math.sqrt(k * m_star)


def lammps_variables(spec: Spec, resume: dict | None = None) -> dict:
    """The header entries only the LAMMPS bodies use."""
    g, sc = spec.grains, spec.scene
    d1 = g.diameters[0]
    d2 = g.diameters[1] if len(g.diameters) == 2 else d1
    kr, gr = rolling_spring(spec)
    v = {"xgt": tangential_damping_ratio(g.poisson), "kroll": kr, "groll": gr,
         "d1": d1, "d2": d2, "dins": g.d_max, "commcut": 2.0 * g.d_max + spec.skin,
         "spin_start_step": int((resume or {}).get("spin_start_step", -1))}
    if sc.kind == "drum":
        # create_atoms places centres: keep the sphere inside R (LIGGGHTS: all_in yes)
        v["rfill"] = sc.radius - 0.6 * g.d_max
    else:
        geo = meshmod.layer_geometry(spec)
        v["zcen_lo"] = g.d_max + 0.5 * g.d_max
        v["zcen_hi"] = geo["zhi"] - 2.5 * g.d_max
    return v


def _spin_start(run_dir: Path, info: dict) -> int:
    """The spin-up's first step for a record-phase resume: the settle checkpoint's step
    (the rotation angle is written on it, and the wall fix restores its last value)."""
    if info.get("phase") == 2:
        return int(info["step"])
    steps = [i["step"] for p in sorted((run_dir / "restart").glob("settle.*.restart"))
             if (i := deckmod.restart_info(p))]
    if not steps:
        raise InputError("restart_file", info.get("file"),
                         "a run folder that still holds its restart/settle.<step>.restart")
    return max(steps)


class LammpsTemplate(deckmod.DeckTemplate):
    """The LAMMPS decks: the shared header plus lammps_variables, the bodies in
    dem_inputs/templates/lammps/, text dumps, no contact or mesh dumps."""
    engine = "lammps"
    templates = TEMPLATES
    dump_pattern = "dump/dump.*.txt"
    contact_dumps = False

    def check(self, spec: Spec) -> None:
        check_supported(spec)

    def prepare_resume(self, spec: Spec, run_dir: Path, resume: dict) -> None:
        if spec.scene.kind == "drum":
            resume["spin_start_step"] = _spin_start(run_dir, resume)

    def add_variables(self, spec: Spec, variables: dict, resume: dict | None) -> None:
        variables.update(lammps_variables(spec, resume))
        variables["mesh_dump"] = 0

    def source(self, spec: Spec) -> str:
        return f"dem_inputs/templates/lammps/{spec.scene.kind}.in (LAMMPS)"

    def phase_reference(self, spec: Spec, n0: int | None) -> dict:
        pref = deckmod.phase_reference(spec, n0)
        pref["engine_fix"] = ("region cylinder move v_xd rotate v_rot + fix wall/gran/region"
                              if spec.scene.kind == "drum" else
                              "fix move variable on the frozen base") + \
            " with x_D(t) - x_D(t0) on the absolute step (LAMMPS)"
        return pref

    def extra(self) -> dict:
        return {"engine": "lammps"}

    def scene_attrs(self, spec: Spec) -> dict:
        return scene_attrs(spec)


LAMMPS = LammpsTemplate()


def scene_attrs(spec: Spec) -> dict:
    d = deckmod.scene_attrs(spec)
    kr, gr = rolling_spring(spec)
    d["engine"] = "lammps"
    d["numerics"].update({
        "engine": "lammps", "pair": "granular hertz/material + damping coeff_restitution",
        "tangential_lammps": "mindlin NULL xgt mu", "xgt":
            tangential_damping_ratio(spec.grains.poisson),
        "rolling_lammps": "sds", "k_roll": kr, "gamma_roll": gr,
        "wall": "smooth cylinder region" if spec.scene.kind == "drum" else "base grains"})
    return d


def render_deck(spec: Spec, out_dir, run_dir=None):
    """Write in.lammps (+ the geometry file) into out_dir (paths as harness.dem.deck)."""
    return deckmod.write_deck(LAMMPS, spec, out_dir, run_dir, None, "in.lammps")


def render_resume(spec: Spec, out_dir, restart_file, restart_step: int | None = None,
                  run_dir=None):
    """Write in.resume.lammps: continue from a checkpoint the deck wrote."""
    info = deckmod.restart_info(restart_file)
    if info is None:
        raise InputError("restart_file", str(restart_file),
                         "settle.<step>.restart or record-<n0>.<step>.restart")
    if restart_step is not None and restart_step != info["step"]:
        raise InputError("restart_step", restart_step, f"{info['step']} (from the file name)")
    return deckmod.write_deck(LAMMPS, spec, out_dir, run_dir, info, "in.resume.lammps")


# ----------------------------------------------------------------------------- runner
def engine_digest(spec: Spec, engine: str) -> str:
    """The run store's digest: the spec's own for LIGGGHTS (unchanged), the spec's and the
    engine's for LAMMPS, so the two runs of one spec never share a folder."""
    if engine == "liggghts":
        return spec.digest()
    return hashlib.sha256(f"{spec.digest()}\nengine = {engine}\n".encode()).hexdigest()


class LammpsRenderer:
    """The runner's renderer (harness.dem.runner.Renderer) for the LAMMPS decks."""
    engine = "lammps"

    def digest(self, spec) -> str:
        return engine_digest(spec, "lammps")

    def spec_text(self, spec) -> str:
        return spec.to_toml()

    def render(self, spec, deck_dir: Path):
        from harness.dem.runner import plan_from_rendered
        check_supported(spec)
        rdk = render_deck(spec, deck_dir)
        plan = plan_from_rendered(spec, rdk, deck_dir)
        run_dir = rdk.run_dir

        def resume(restart_file: Path, step: int) -> Path:
            r = render_resume(spec, deck_dir, Path(restart_file).resolve(), step,
                              run_dir=run_dir)
            return Path(r.input).resolve()
        plan.resume = resume
        return plan


def renderer_for(engine: str):
    from harness.dem.runner import SpecRenderer
    if engine == "liggghts":
        return SpecRenderer()
    if engine == "lammps":
        return LammpsRenderer()
    raise InputError("--engine", engine, "liggghts or lammps")


def default_run_name(spec: Spec, engine: str) -> str | None:
    """``<name>-lammps-<digest8>`` for LAMMPS; None (the runner's default) for LIGGGHTS."""
    if engine == "liggghts":
        return None
    return f"{spec.name}-{engine}-{engine_digest(spec, engine)[:8]}"
