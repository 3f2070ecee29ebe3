"""Options shared by the ``drumrheo continuum`` commands (the layer, --material), and their one JSON
printer."""
from __future__ import annotations

import argparse

from .tools.io import to_json
from .params import G


def emit(obj) -> None:
    """One JSON object on one line (NaN/inf as null)."""
    print(to_json(obj), flush=True)


LAYER_DEFAULTS = {"d": 2e-3, "theta": 23.0, "h": 10e-3, "mu_s": 0.38, "mu_2": 0.60, "i0": 0.279,
                  "rho_p": 2500.0, "phi": 0.6, "g": G}


def add_layer_args(p: argparse.ArgumentParser, theta_default: float | None = 23.0) -> None:
    """The layer's parameters, shared by every continuum command (SI units, theta in deg).
    Unset values come from --material (law, d, rho_p, phi), then --run / --spec (theta, h, d),
    then the reference layer's defaults (shown)."""
    g = p.add_argument_group("layer")
    g.add_argument("--d", type=float, default=None, help="grain diameter [m] (2e-3)")
    g.add_argument("--theta", type=float, default=None,
                   help=f"inclination [deg] ({theta_default if theta_default is not None else 'required'})")
    g.add_argument("--h", type=float, default=None, help="flowing-layer thickness [m] (10e-3)")
    g.add_argument("--mu-s", type=float, default=None, help="static friction mu_s (0.38)")
    g.add_argument("--mu-2", type=float, default=None, help="limiting friction mu_2 (0.60)")
    g.add_argument("--i0", type=float, default=None, help="I0 of the mu(I) law (0.279)")
    g.add_argument("--rho-p", type=float, default=None, help="grain density [kg/m^3] (2500)")
    g.add_argument("--phi", type=float, default=None,
                   help="solid fraction in P = phi rho_p g z cos(theta) (0.6; 1 = the paper's convention)")
    g.add_argument("--g", type=float, default=None, help=f"gravity [m/s^2] ({G})")
    g.add_argument("--material", metavar="FILE", default=None,
                   help="the DEM material's fitted law (TOML: mu_s, mu_2, I0, phi with CIs, d, rho_p); "
                        "gives the law and, where a solver runs, prediction bands")
    p.set_defaults(_theta_default=theta_default)


def layer_from_args(args, base: dict | None = None):
    """LayerParams from the command line; ``base`` (from a spec or run: theta, h, d) fills what the
    command line leaves unset, the material file the law, and LAYER_DEFAULTS the rest."""
    from .tools.errors import InputError
    from .params import LayerParams
    vals = dict(LAYER_DEFAULTS)
    vals["theta"] = getattr(args, "_theta_default", 23.0)
    mat = material_from_args(args)
    if mat is not None:
        vals.update({"d": mat.d, "rho_p": mat.rho_p, "mu_s": mat.mu_s, "mu_2": mat.mu_2, "i0": mat.I0,
                     "phi": mat.phi})
    for k, v in (base or {}).items():
        if v is not None:
            vals[k] = v
    for k in LAYER_DEFAULTS:
        v = getattr(args, k, None)
        if v is not None:
            vals[k] = v
    if vals["theta"] is None:
        raise InputError("theta", None, "--theta DEG", "no inclination given (a drum spec does not "
                         "state one: its surface angle is measured; use --run or --theta)")
    if mat is not None and mat.phi_of_I and getattr(args, "phi", None) is None:
        lay = mat.layer(vals["theta"], vals["h"], d=vals["d"], g=vals["g"],
                        law={"mu_s": vals["mu_s"], "mu_2": vals["mu_2"], "I0": vals["i0"]})
        vals["phi"] = lay.phi
    return LayerParams(d=vals["d"], theta_deg=vals["theta"], h=vals["h"], mu_s=vals["mu_s"],
                       mu_2=vals["mu_2"], i0=vals["i0"], rho_p=vals["rho_p"], phi=vals["phi"],
                       g=vals["g"])


def material_from_args(args):
    path = getattr(args, "material", None)
    if not path:
        return None
    cache = getattr(args, "_material_obj", None)
    if cache is None:
        from .material import load_material
        cache = load_material(path)
        args._material_obj = cache
    return cache
