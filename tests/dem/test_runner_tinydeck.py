"""A minimal, self-contained LIGGGHTS drum-slab deck for the run-store tests.

Written by the runs layer so that its engine tests do not depend on the deck layer's
templates: a 4 mm periodic slab of a 4 cm drum, ~150 grains of 2 mm, hertz/history, the
cylinder mesh rotating about x and wiggled along x. Real LIGGGHTS runs it (no mock).
The renderer follows harness.dem.runner.Renderer; its resume form re-reads a checkpoint and
re-issues every fix under the same ID.

This module holds no tests; test_dem_run*.py and test_dem_sweep*.py import it.
"""
from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path

import numpy as np

from harness.dem.runner import Plan

DEFAULT = dict(n=150, length=0.004, radius=0.02, d=0.002, dt=1e-5, settle_steps=1000,
               end_step=3000, dump_every=250, restart_every=500, thermo_every=100,
               rot_period=2.0, amp=1e-4, freq=20.0, facets=60, extra="")

FMT = '"%d %d %.17g %.17g %.17g %.17g %.17g %.17g %.17g"'


def write_stl(path: Path, radius: float, x0: float, x1: float, n: int) -> float:
    """Closed cylinder band along x; returns the mean x of its vertices (as written)."""
    th = np.linspace(0.0, 2 * np.pi, n + 1)
    xs = []
    out = ["solid drum"]
    for i in range(n):
        a, b = th[i], th[i + 1]
        p = [(x0, radius * np.cos(a), radius * np.sin(a)), (x1, radius * np.cos(a), radius * np.sin(a)),
             (x1, radius * np.cos(b), radius * np.sin(b)), (x0, radius * np.cos(b), radius * np.sin(b))]
        for tri in ((p[0], p[1], p[2]), (p[0], p[2], p[3])):
            out += [" facet normal 0 0 0", "  outer loop"]
            for v in tri:
                out.append("   vertex %.12e %.12e %.12e" % v)
                xs.append(float("%.12e" % v[0]))
            out += ["  endloop", " endfacet"]
    out.append("endsolid drum")
    path.write_text("\n".join(out) + "\n")
    return float(np.mean(xs))


class TinyRenderer:
    """spec = dict overriding DEFAULT."""

    def full(self, spec: dict) -> dict:
        d = dict(DEFAULT)
        d.update(spec or {})
        return d

    def digest(self, spec: dict) -> str:
        return hashlib.sha256(json.dumps(self.full(spec), sort_keys=True).encode()).hexdigest()

    def spec_text(self, spec: dict) -> str:
        import tomli_w
        return tomli_w.dumps({"tiny": self.full(spec)})

    def _common(self, s: dict) -> list[str]:
        return [
            "fix m1 all property/global youngsModulus peratomtype 1e7",
            "fix m2 all property/global poissonsRatio peratomtype 0.3",
            "fix m3 all property/global coefficientRestitution peratomtypepair 1 0.9",
            "fix m4 all property/global coefficientFriction peratomtypepair 1 0.5",
            "pair_style gran model hertz tangential history",
            "pair_coeff * *",
            f"timestep {s['dt']!r}",
            "fix gravi all gravity 9.81 vector 0 0 -1",
            "fix cad all mesh/surface file deck/drum.stl type 1",
            "fix wall all wall/gran model hertz tangential history mesh n_meshes 1 meshes cad",
            "fix integr all nve/sphere",
            f"fix tscheck all check/timestep/gran {s['thermo_every']} 0.2 0.2",
            "compute rke all erotate/sphere",
            "thermo_style custom step atoms ke c_rke f_tscheck[1] f_tscheck[2]",
            f"thermo {s['thermo_every']}",
            "thermo_modify lost ignore norm no",
        ]

    def _motion(self, s: dict) -> list[str]:
        return [
            f"fix rot all move/mesh mesh cad rotate origin 0 0 0 axis 1 0 0 period {s['rot_period']!r}",
            f"fix wig all move/mesh mesh cad wiggle amplitude {s['amp']!r} 0 0 period {1.0 / s['freq']!r}",
            f"dump dp all custom {s['dump_every']} post/dump.*.txt id type radius x y z vx vy vz",
            f"dump_modify dp sort id format {FMT}",
            f"dump ms all mesh/stl {s['dump_every']} post/mesh.*.stl cad",
        ]

    def _chunks(self, s: dict, start: int) -> list[str]:
        """run to every checkpoint step, then an exact checkpoint: ``run 0`` first, so that
        the contact history is synchronised into the per-atom arrays LIGGGHTS writes (a
        periodic ``restart`` written between neighbour builds stores stale history and the
        resumed run is not bitwise), then written to a temp name and renamed."""
        out = []
        k = (start // s["restart_every"] + 1) * s["restart_every"]
        while True:
            k = min(k, s["end_step"])
            out += [f"run {k} upto", "run 0 post no", "write_restart restart/tmp.restart",
                    f"shell mv restart/tmp.restart restart/ck.{k}.restart"]
            if k >= s["end_step"]:
                return out
            k += s["restart_every"]

    def _head(self) -> list[str]:
        return ["atom_style granular", "atom_modify map array sort 0 0", "boundary p f f",
                "newton off", "communicate single vel yes", "units si",
                "processors * 1 1"]

    def render(self, spec: dict, deck_dir: Path) -> Plan:
        s = self.full(spec)
        deck_dir = Path(deck_dir)
        deck_dir.mkdir(parents=True, exist_ok=True)
        (deck_dir.parent / "post").mkdir(exist_ok=True)
        L, R = s["length"], s["radius"]
        write_stl(deck_dir / "drum.stl", R, -0.25 * L, 1.25 * L, s["facets"])
        lines = self._head() + [
            f"region domain block 0 {L!r} {-R - 0.001!r} {R + 0.001!r} {-R - 0.001!r} {R + 0.001!r} units box",
            "create_box 1 domain",
            f"neighbor {0.25 * s['d']!r} bin", "neigh_modify delay 0",
        ] + self._common(s) + [
            f"fix pts all particletemplate/sphere 15485863 atom_type 1 density constant 2500 radius constant {s['d'] / 2!r}",
            "fix pdd all particledistribution/discrete 49979687 1 pts 1.0",
            f"region ins cylinder x 0 0 {R - s['d']!r} 0 {L!r} units box",
            f"fix ins all insert/pack seed 32452843 distributiontemplate pdd insert_every once overlapcheck yes all_in yes particles_in_region {s['n']} region ins",
            s["extra"],
            f"run {s['settle_steps']}",
            "unfix ins",
        ] + self._motion(s) + ['print "drumrheo: oscillation_start_step = $(step)"',
                               f'print "drumrheo: end_step = {s["end_step"]}"']
        lines += self._chunks(s, s["settle_steps"])
        inp = deck_dir / "in.tiny"
        inp.write_text("\n".join(lines) + "\n")
        t_ref = s["settle_steps"] * s["dt"]
        plan = Plan(
            input_file=inp.resolve(), dt=s["dt"],
            # wiggle: x = x0 + A sin(w (t - t_ref)) = A cos(w (t - t_ref) - pi/2)
            forcing=[(s["amp"], s["freq"], -math.pi / 2)],
            phase_reference={"law": "x = A cos(2 pi f (t - time) + phase)",
                             "fix": "wig (move/mesh wiggle)"},
            max_steps=s["end_step"],          # end_step and the law origin: deck markers
            scene="drum", scene_attrs={"radius": R, "slab_length": L, "axis": "x",
                                       "omega": 2 * math.pi / s["rot_period"]},
            mesh_file=(deck_dir / "drum.stl").resolve(),
            resume=lambda rf, step: self.render_resume(s, deck_dir, rf, step))
        return plan

    def render_resume(self, s: dict, deck_dir: Path, restart_file: Path, step: int) -> Path:
        rel = Path(restart_file).resolve()
        lines = self._head() + [f"read_restart {rel}", f"neighbor {0.25 * s['d']!r} bin",
                                "neigh_modify delay 0"] + self._common(s)
        if step < s["settle_steps"]:
            lines.append(f"run {s['settle_steps']} upto")
            lines += self._motion(s) + ['print "drumrheo: oscillation_start_step = $(step)"']
        else:
            lines += self._motion(s)
        lines += [f'print "drumrheo: end_step = {s["end_step"]}"'] + self._chunks(s, step)
        out = Path(deck_dir) / f"resume-{step}.in"
        out.write_text("\n".join(lines) + "\n")
        return out.resolve()
