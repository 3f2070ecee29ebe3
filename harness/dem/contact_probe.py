"""Single-contact probes: the contact model of each engine measured on one or two grains.

The two engines name their models differently (LIGGGHTS ``gran model hertz tangential
history rolling_friction cdt``; LAMMPS ``granular hertz/material ... damping
coeff_restitution tangential mindlin ... rolling sds``, see harness.dem.lammps). These probes
run both on the same grain parameters and measure what matters to the scenes:

* ``pair``: head-on collision of two equal grains at relative speed v (no gravity):
  restitution e = -v_out/v_in and contact duration t_c;
* ``wall``: a grain hitting a flat wall (LIGGGHTS: a primitive plane, the same contact code
  as its mesh walls; LAMMPS: a plane region with fix wall/gran/region, as its drum wall);
* ``roll``: a grain rolling without slip on the flat wall under gravity: the rolling
  friction's deceleration, -(5/7) mu_r g for a constant torque mu_r r F_n (cdt);
* ``oblique``: a grain without spin hitting the wall with normal speed v and tangential
  speed v_t: the tangential velocity after the contact. When it slides throughout
  (v_t > (7/2) mu (1 + e) v) Coulomb's law gives v_t' = v_t - mu (1 + e) v exactly; when
  it sticks, v_t' depends on the tangential spring and its cap, which the engines write
  differently (LIGGGHTS caps the spring, LAMMPS spring + dashpot): measured side by side.

:func:`hertz_reference` integrates the model as written in the docs (Hertz force
4/3 E* sqrt(R*) delta^(3/2), damping 2 sqrt(5/6) |beta| sqrt(2 E* m*) (R* delta)^(1/4),
beta = ln e / sqrt(ln^2 e + pi^2)) with an adaptive ODE solver: an independent reference for
both engines' e and t_c.
"""
from __future__ import annotations

import math
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from harness.dem import lammps as lmpmod
from continuum.params import G

PROBES = ("pair", "wall", "roll", "oblique")


@dataclass(frozen=True)
class Material:
    diameter: float = 0.004
    density: float = 2500.0
    youngs: float = 5e6
    poisson: float = 0.25
    restitution: float = 0.9
    friction: float = 0.5
    rolling: float = 0.1

    @classmethod
    def from_spec(cls, spec, wall: bool = False, rolling: float | None = None) -> "Material":
        g = spec.grains
        return cls(diameter=g.d_min, density=g.density, youngs=g.youngs_modulus,
                   poisson=g.poisson,
                   restitution=g.restitution_wall if wall else g.restitution,
                   friction=g.friction_wall if wall else g.friction,
                   rolling=(rolling if rolling is not None else
                            g.rolling_friction_wall if wall else g.rolling_friction))

    @property
    def mass(self) -> float:
        return self.density * math.pi * self.diameter ** 3 / 6.0

    @property
    def e_star(self) -> float:
        return self.youngs / (2.0 * (1.0 - self.poisson ** 2))


def beta(e: float) -> float:
    if e >= 1.0:
        return 0.0
    le = math.log(e)
    return le / math.sqrt(le * le + math.pi ** 2)


def hertz_reference(mat: Material, v: float, wall: bool) -> dict:
    """e and t_c of the documented Hertz model with e-damping (adaptive RK, rtol 1e-10)."""
    from scipy.integrate import solve_ivp
    r = mat.diameter / 2.0
    m_eff, r_eff = (mat.mass, r) if wall else (mat.mass / 2.0, r / 2.0)
    es = mat.e_star
    k = 4.0 / 3.0 * es * math.sqrt(r_eff)
    c = 2.0 * math.sqrt(5.0 / 6.0) * abs(beta(mat.restitution)) * math.sqrt(2.0 * es * m_eff)

    def rhs(_t, y):
        d, dd = y
        dp = max(d, 0.0)
        return [dd, -(k * dp ** 1.5 + c * (r_eff * dp) ** 0.25 * dd) / m_eff]

    def leave(_t, y):
        return y[0]
    leave.terminal, leave.direction = True, -1
    t_guess = 10.0 * (m_eff ** 2 / (r_eff * es ** 2 * v)) ** 0.2
    sol = solve_ivp(rhs, (0.0, t_guess), [0.0, v], events=leave, rtol=1e-10, atol=1e-16,
                    max_step=t_guess / 2000, first_step=t_guess * 1e-6)
    # leaving with the force back to zero: for damped Hertz the force vanishes slightly
    # before delta does; both engines stop the contact at delta = 0, as here
    t_c = float(sol.t_events[0][0])
    v_out = float(sol.y_events[0][0][1])
    return {"e": -v_out / v, "t_c": t_c}


# ----------------------------------------------------------------------------- decks
def _liggghts_deck(mat: Material, probe: str, v: float, dt: float, steps: int,
                   vt: float = 0.0) -> str:
    e, mu, mur = mat.restitution, mat.friction, mat.rolling
    L = 20 * mat.diameter
    lines = ["atom_style granular", "atom_modify map array", "boundary p p f",
             "newton off", "communicate single vel yes", "units si",
             f"region box block {-L} {L} {-L} {L} {-L} {L} units box", "create_box 3 box",
             f"neighbor {0.5 * mat.diameter} bin", "neigh_modify delay 0",
             f"timestep {dt!r}",
             f"fix m1 all property/global youngsModulus peratomtype {mat.youngs} {mat.youngs} {mat.youngs}",
             f"fix m2 all property/global poissonsRatio peratomtype {mat.poisson} {mat.poisson} {mat.poisson}",
             "fix m3 all property/global coefficientRestitution peratomtypepair 3 "
             + " ".join([str(e)] * 9),
             "fix m4 all property/global coefficientFriction peratomtypepair 3 "
             + " ".join([str(mu)] * 9),
             "fix m5 all property/global coefficientRollingFriction peratomtypepair 3 "
             + " ".join([str(mur)] * 9),
             "pair_style gran model hertz tangential history rolling_friction cdt",
             "pair_coeff * *"]
    lines += _atoms(mat, probe, v, vt)
    if probe != "pair":
        lines.append("fix wall all wall/gran model hertz tangential history rolling_friction "
                     "cdt primitive type 3 zplane 0.0")
    if probe == "roll":
        lines.append("fix grav all gravity 9.81 vector 0 0 -1")
    lines += ["fix integr all nve/sphere", *_thermo(probe), f"run {steps}"]
    return "\n".join(lines) + "\n"


def _lammps_deck(mat: Material, probe: str, v: float, dt: float, steps: int,
                 vt: float = 0.0) -> str:
    L = 20 * mat.diameter
    from types import SimpleNamespace
    fake = SimpleNamespace(grains=SimpleNamespace(diameters=(mat.diameter,),
                                                  youngs_modulus=mat.youngs,
                                                  poisson=mat.poisson, density=mat.density))
    kr, gr = lmpmod.rolling_spring(fake)
    xgt = lmpmod.tangential_damping_ratio(mat.poisson)
    model = (f"hertz/material {mat.youngs} {mat.restitution} {mat.poisson} tangential mindlin "
             f"NULL {xgt} {mat.friction} rolling sds {kr} {gr} {mat.rolling} "
             "damping coeff_restitution")
    lines = ["atom_style sphere", "atom_modify map array", "boundary p p f", "newton off",
             f"comm_modify vel yes cutoff {3 * mat.diameter}", "units si",
             f"region box block {-L} {L} {-L} {L} {-L} {L} units box", "create_box 3 box",
             f"neighbor {0.5 * mat.diameter} bin", "neigh_modify delay 0",
             f"timestep {dt!r}", "pair_style granular", f"pair_coeff * * {model}"]
    lines += _atoms(mat, probe, v, vt)
    if probe != "pair":
        lines += ["region floor plane 0 0 0 0 0 1 side in units box",
                  f"fix wall all wall/gran/region granular {model} region floor"]
    if probe == "roll":
        lines.append("fix grav all gravity 9.81 vector 0 0 -1")
    lines += ["fix integr all nve/sphere", *_thermo(probe), f"run {steps}"]
    return "\n".join(lines) + "\n"


def _atoms(mat: Material, probe: str, v: float, vt: float = 0.0) -> list[str]:
    r = mat.diameter / 2.0
    gap = 0.01 * r                       # contact starts within a few steps
    out = []
    if probe == "pair":
        out += [f"create_atoms 1 single {-(r + gap / 2)!r} 0 0 units box",
                f"create_atoms 1 single {(r + gap / 2)!r} 0 0 units box"]
    else:
        z0 = r + (0.0 if probe == "roll" else gap)
        out.append(f"create_atoms 1 single 0 0 {z0!r} units box")
    out.append(f"set type 1 diameter {mat.diameter!r} density {mat.density!r}")
    if probe == "pair":
        out += ["group a id 1", "group b id 2",
                f"velocity a set {v / 2!r} 0 0 units box",
                f"velocity b set {-v / 2!r} 0 0 units box"]
    elif probe in ("wall", "oblique"):
        out.append(f"velocity all set {vt!r} 0 {-v!r} units box")
    else:       # sliding along +x without spin: friction brings it to rolling (LIGGGHTS'
        out.append(f"velocity all set {v!r} 0 0 units box")     # set has no omega)
    return out


def _thermo(probe: str) -> list[str]:
    # every step, one line "PROBE step s u vx" (s: gap coordinate along the normal, u: its
    # rate); fix print writes equal-style values with %.15g in both engines (LIGGGHTS'
    # thermo keeps 6 digits of a variable whatever thermo_modify says)
    if probe == "pair":
        v = ["variable s equal x[2]-x[1]", "variable u equal vx[2]-vx[1]",
             "variable w equal 0.0"]
    else:
        v = ["variable s equal z[1]", "variable u equal vz[1]", "variable w equal vx[1]"]
    return v + ["variable sn equal step", "thermo 1000",
                'fix pr all print 1 "PROBE ${sn} ${s} ${u} ${w}" screen yes']


def _probe_rows(text: str) -> np.ndarray:
    rows = [ln.split()[1:5] for ln in text.splitlines() if ln.startswith("PROBE ")]
    return np.asarray(rows, dtype=float)


# ----------------------------------------------------------------------------- running
def run_probe(engine: str, mat: Material, probe: str, v: float = 0.5,
              steps_per_contact: int = 400, duration: float = 0.15,
              workdir: str | Path | None = None, vt: float = 0.0) -> dict:
    """Run one probe on ``engine`` (liggghts | lammps) and measure it.

    pair/wall: {"e", "t_c", "v_in"}; roll: {"decel", "v0", "v_end"} (first ``duration`` s);
    oblique (normal speed ``v``, tangential ``vt``): also {"vt_out", "sliding_closed_form"}.
    """
    r = mat.diameter / 2.0
    if probe in ("pair", "wall", "oblique"):
        ref = hertz_reference(mat, v, wall=probe != "pair")
        dt = ref["t_c"] / steps_per_contact
        steps = int(3 * steps_per_contact)
    else:
        ref = hertz_reference(mat, math.sqrt(2 * G * mat.diameter), wall=True)
        dt = ref["t_c"] / 50.0
        steps = int(duration / dt)
    eng = lmpmod.find_engine(engine)
    deck = (_lammps_deck if engine == "lammps" else _liggghts_deck)(mat, probe, v, dt, steps,
                                                                   vt)
    with tempfile.TemporaryDirectory(prefix=f"drumrheo-probe-{engine}-", dir=workdir) as d:
        (Path(d) / "in.probe").write_text(deck)
        out = subprocess.run(eng.argv("in.probe", "log.probe", 1), cwd=d, capture_output=True,
                             text=True, timeout=120, env=eng.environment())
        if out.returncode != 0:
            raise RuntimeError(f"{engine} probe {probe} failed: "
                               + (out.stdout + out.stderr)[-2000:])
        rows = _probe_rows(out.stdout)
    t, s, u, vx = rows[:, 0] * dt, rows[:, 1], rows[:, 2], rows[:, 3]
    if probe == "roll":
        # sliding (v' = -mu g, r w' = (mu - mu_r) g / 0.4) ends when v = r w, at
        # v0 / (g (mu + (mu - mu_r) / 0.4)); fit the rolling phase 10 ms after it
        t_slip = v / (G * (mat.friction + (mat.friction - mat.rolling) / 0.4))
        keep = t > t_slip + 0.01
        slope = np.polyfit(t[keep], vx[keep], 1)[0]
        return {"decel": float(-slope), "v0": float(vx[0]), "v_end": float(vx[-1]),
                "dt": dt, "closed_form": 5.0 / 7.0 * mat.rolling * G}
    contact = s < (2 * r if probe == "pair" else r)
    idx = np.flatnonzero(contact)
    if len(idx) == 0 or idx[-1] == len(s) - 1:
        raise RuntimeError(f"{engine} probe {probe}: the contact did not end")
    t_c = (idx[-1] - idx[0] + 1) * dt
    v_in, v_out = abs(u[0]), abs(u[-1])          # normal speed before and after
    e = v_out / v_in
    out = {"e": float(e), "t_c": float(t_c), "v_in": float(abs(v_in)), "dt": dt,
           "reference": ref}
    if probe == "oblique":
        out["vt_out"] = float(vx[-1])
        out["sliding_closed_form"] = vt - mat.friction * (1.0 + mat.restitution) * v
        out["slides_throughout"] = bool(vt > 3.5 * mat.friction * (1.0 + mat.restitution) * v)
    return out


def compare(mat: Material, v: float = 0.5, engines=lmpmod.ENGINES) -> dict:
    """Every probe on every engine with the reference: {probe: {engine: result}}."""
    return {p: {e: run_probe(e, mat, p, v, vt=2.0 * v if p == "oblique" else 0.0)
                for e in engines} for p in PROBES}
